"""
recorder_node: the graph's topics into a rosbag2 bag, written as received.

Every subscription is raw (``raw=True``): a message's bytes go into the bag
as they came off the wire, never deserialised and re-serialised, so
recording costs a copy per message and the bag holds exactly what the nodes
exchanged. Storage is MCAP (default) or sqlite3, rosbag2 metadata version 9;
each topic's connection carries the QoS its publishers offer (asked from the
graph when its first message arrives) and the bag's custom data the run's
config, seed, package version and ``git describe``
(:mod:`raed_ros.bag.writer`). The bag is flushed at least once a second, so
a recorder killed with SIGKILL loses at most the last second. A recorder that
starts after the run did (the run directory already has iterations) or
restarts (a bag exists: it writes ``bag.1`` ...) says so in ``custom_data``
(``raed_ros.recording_start``); ``raed cell`` respawns a recorder that dies
(``--record-on-death``). SIGINT / SIGTERM: it takes what is queued,
closes the bag and exits 0. Every recorded topic is listed in the bag, with
0 messages too (and in ``recording.json``, ``raed_ros.topics``, for a bag
cut by a kill: ``raed repair-bag``).

A camera stream (``camera_topic``) is large: MCAP chunks are compressed
(``compression``, zstd by default) and the frames filtered
(:class:`raed_ros.bag.camera.CameraFilter`): with ``camera_window`` only those
received while an episode is open (command received, observation not yet),
of those every ``camera_every``-th.

Recording shares the cores with the run it records, so every CPU-second it
spends slows the run. It therefore does not wake up per message: every
``POLL_S`` it takes each subscription's whole queue directly
(:func:`raed_ros.nodes.runtime.take_batch`, ~10 us a message, where the
executor costs ~0.25 ms a wake-up) and writes it in one go, stamped with the
middleware's receive time, so a message taken up to ``POLL_S`` late keeps
the time it arrived. Nobody waits for the recorder, so the delay costs
nothing, while every wake-up costs CPU (~0.3 ms on a busy machine); the
executor runs every ``EXECUTOR_S``, for QoS events and parameter services.
"""

import csv
import importlib
import json
import pathlib
import sys
import threading
import time

from raed_ros.bag import camera as bag_camera
from raed_ros.bag import graph as bag_graph
from raed_ros.bag import messages as bag_messages
from raed_ros.bag import writer as bag_writer
from raed_ros.contract import topics
from raed_ros.nodes import qos, runtime
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)

NODE_PARAMETERS = {
    'out_dir': 'runs/cell',      # the bag goes to out_dir/bag (bag.1 ... when one exists)
    'bag_path': '',              # or exactly here
    'storage': 'mcap',           # mcap | sqlite3
    'compression': 'zstd',       # zstd | lz4 (MCAP chunks; sqlite3: zstd per message) | none
    'topics': list(bag_graph.DEFAULT_TOPICS),
    'camera_topic': '',          # a real cell's camera stream (sensor_msgs/Image): opt-in
    'camera_every': 1,           # of the camera frames, keep every k-th
    'camera_window': True,       # only frames received while an episode is open
    'flush_s': bag_writer.FLUSH_S,
    'match_wait_s': 30.0,        # wait this long for publishers before taking commands
    # The run recorded (raed cell sets it; raed_ros.run_identity): kept in the bag, so
    # the analysis takes that run's messages only when another run shared the domain.
    'run_id': '',
}
# Latched topics: transient local like their publishers (a late recorder still gets
# the latest state) but keeping every message, should the recorder fall behind.
LATCHED_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
IMPORT_WAIT_S = 120.0   # a stop before the run config was resolved waits this long for it
SUBSCRIPTION_QOS = {'episode': qos.EPISODE, 'latched': LATCHED_ALL, 'sensor': qos.SENSOR}
# Queues are taken this often. The KEEP_ALL queues hold any backlog; the opt-in camera
# stream (KEEP_LAST 1024) holds 30 s of a 30 Hz camera. A kill loses what arrived in
# the last POLL_S + flush_s (0.7 s by default; crash safety asks for at most 1 s).
POLL_S = 0.2
EXECUTOR_S = 2.0   # a spin of the executor costs ~0.25 ms: not on every poll
# At most this many messages of one topic per turn, then the next topic's.
TAKE_ROUND = 256


def message_class(msgtype):
    """Return the Python message class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _qos_time(duration):
    nanoseconds = int(duration.nanoseconds)
    return QosTime(nanoseconds // 10 ** 9, nanoseconds % 10 ** 9)


def offered_qos(profile):
    """Return an rclpy QoSProfile (what a publisher offers) as a rosbags ``Qos``."""
    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               _qos_time(profile.deadline), _qos_time(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               _qos_time(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def _import_run_sections():
    import raed_ros.aurora  # noqa: F401
    import raed_ros.models  # noqa: F401


def recording_start(out_dir, restarted):
    """Say whether recording starts with the run, after it started, or after a restart."""
    metrics = pathlib.Path(out_dir) / 'metrics.csv'
    done = 0
    if metrics.is_file():
        with open(metrics, newline='') as stream:
            done = sum(1 for _ in csv.DictReader(stream))
    if done:
        return f'late: the run directory already had {done} iteration(s)'
    return 'restart: an earlier bag exists' if restarted else 'start'


class RecorderNode(Node):
    """Raw subscriptions to the recorded topics, written into one bag."""

    def __init__(self):
        """Declare parameters, open the bag and subscribe."""
        super().__init__('recorder_node')
        # The top level only: the whole run config (its training section imports
        # torch, ~2 s of CPU) is resolved once recording runs (resolve_run_config).
        self.run = runtime.declare_run_parameters(self, sections=())
        self.params = runtime.declare_node_parameters(self, NODE_PARAMETERS, 'recorder_node')
        runtime.warn_undeclared(self)
        wanted = [t for t in self.params['topics'] if t]
        unknown = [t for t in wanted if t not in bag_graph.TOPICS]
        if unknown:
            raise ValueError(f'topics: not topics of the graph: {unknown}; '
                             f'known: {list(bag_graph.TOPICS)}')
        recorded = {t: bag_graph.TOPICS[t] for t in wanted}
        bag_writer.check_compression(self.params['storage'], self.params['compression'])
        self.camera_topic = self.params['camera_topic']
        self.camera = None
        if self.camera_topic:
            recorded[self.camera_topic] = (bag_graph.CAMERA_TYPE, 'sensor')
            self.camera = bag_camera.CameraFilter(self.params['camera_every'],
                                                  self.params['camera_window'])
            if self.camera.window and not {topics.CONTROLLER_TARGETS,
                                           topics.OBSERVATION} <= set(wanted):
                raise ValueError('camera_window: the episode windows need controller_targets '
                                 'and observation among the recorded topics (or set '
                                 'camera_window false)')
        base = pathlib.Path(self.params['bag_path'] or
                            pathlib.Path(self.params['out_dir']) / 'bag')
        path = bag_writer.free_path(base)
        start = recording_start(self.params['out_dir'], path != base)
        base.parent.mkdir(parents=True, exist_ok=True)
        identity = bag_writer.run_identity(
            '', self.run.seed, recording_start=start, source='recorder_node',
            namespace=self.get_namespace(), run_id=self.params['run_id'],
            topics=json.dumps({self.resolve_topic_name(t): msgtype
                               for t, (msgtype, _) in recorded.items()}))
        if self.camera is not None:
            identity['raed_ros.camera'] = f'{self.resolve_topic_name(self.camera_topic)}: ' \
                + self.camera.describe()
        self.bag = bag_writer.BagWriter(path, self.params['storage'], identity,
                                        flush_s=self.params['flush_s'],
                                        compression=self.params['compression'])
        self.run_config_resolved = False
        # The run config's sections import torch: on a thread, while recording goes on.
        self._imports = threading.Thread(target=_import_run_sections, daemon=True)
        self._imports.start()
        self.types = {}
        self.subscriptions_ = []
        self.pending = {}  # fully qualified topic -> [(bytes, received_ns)] the executor took
        self.takers = []   # (subscription, fully qualified topic)
        self.camera_taker = None
        self.recorded = recorded
        self.windows = {}   # fully qualified topic -> what it tells the camera filter
        if self.camera is not None and self.camera.window:
            self.windows = {self.resolve_topic_name(topics.CONTROLLER_TARGETS): 'command',
                            self.resolve_topic_name(topics.OBSERVATION): 'result',
                            self.resolve_topic_name(topics.EPISODE_STATUS): 'failure'}
        for topic in recorded:
            if topic != topics.CONTROLLER_TARGETS:
                self._subscribe(topic)
        self.received = 0
        camera = f', camera {self.camera.describe()}' if self.camera is not None else ''
        self.get_logger().info(f'recording {len(recorded)} topic(s) into {path} '
                               f'({self.params["storage"]}, compression '
                               f'{self.params["compression"]}{camera}, recording {start})')

    def _subscribe(self, topic):
        msgtype, profile = self.recorded[topic]
        name = self.resolve_topic_name(topic)
        self.types[name] = (msgtype, profile)
        subscription = self.create_subscription(
            message_class(msgtype), topic, self._callback(name), SUBSCRIPTION_QOS[profile],
            raw=True)
        self.subscriptions_.append(subscription)
        if topic == self.camera_topic:
            self.camera_taker = (subscription, name)
        else:
            self.takers.append((subscription, name))

    def subscribe_commands(self, executor, stop):
        """
        Subscribe to the commands once every other recorded topic has its publishers.

        The AURORA node sends no batch before every expected subscriber of
        ``controller_targets`` is there (``raed cell --record`` counts this
        recorder), so nothing a batch causes is published before this
        recorder listens to it: a volatile topic matched late would lose its
        first messages. Topics still without a publisher after
        ``match_wait_s`` are logged and the commands subscribed anyway.
        """
        def matched():
            self.record_queued()   # what came meanwhile, taken with its receive time
            return all(s.get_publisher_count() > 0 for s in self.subscriptions_)
        if not runtime.spin_until(executor, matched, stop,
                                  self.params['match_wait_s']) and not stop:
            lonely = [s.topic_name for s in self.subscriptions_ if not s.get_publisher_count()]
            self.get_logger().warning(f'no publisher yet on {lonely} after '
                                      f'{self.params["match_wait_s"]} s; recording anyway')
        if topics.CONTROLLER_TARGETS in self.recorded:
            self._subscribe(topics.CONTROLLER_TARGETS)

    def resolve_run_config(self):
        """
        Put the whole resolved run config into the bag's custom data.

        A helper node in this process reads the same parameters (params file,
        ``-p``) with the AURORA node's own rules, so the bag holds the config
        the run used. Done once the subscriptions are up and torch imported on
        a thread, so the graph (which waits for this recorder) does not wait
        for torch, and messages are taken (and stamped) as they arrive.
        """
        from raed_ros import config as config_io
        # The helper gets every setting given to this node (a params file's
        # recorder_node section, ``-p recorder_node:...`` rules of raed cell).
        helper = rclpy.create_node(
            'recorder_node_config', context=self.context, namespace=self.get_namespace(),
            parameter_overrides=list(runtime.parameter_overrides(self).values()))
        self.run_config_resolved = True
        try:
            resolved = runtime.declare_run_parameters(helper)
        except ValueError as error:
            self.get_logger().error(f'run config: {error}; the bag will not hold it')
            return
        finally:
            helper.destroy_node()
        self.bag.update_custom_data({'raed_ros.config': config_io.parameter_file(
            resolved.to_parameters())})

    def _callback(self, name):
        def record(data, info):
            # The executor's path (its spin_once for the QoS events and parameter
            # services can take a message): queued with the middleware's receive
            # time for record_queued, so every message is stamped on one clock and
            # the camera filter sees it in the same order as one taken directly.
            self.pending.setdefault(name, []).append(
                (data, info.get('received_timestamp') or time.time_ns()))
        return record

    def camera_taker_name(self):
        """Return the camera's fully qualified topic, or None."""
        return self.camera_taker[1] if self.camera_taker else None

    def record_queued(self):
        """
        Write every message queued on the subscriptions, topic by topic in turns.

        The camera's queue is taken first and written last: every command and
        result received before one of its frames is then known to the camera
        filter when it decides on that frame. The filter is told them in the
        order they were received, across topics: taken topic by topic, an
        episode's observation could reach it before its command.
        """
        events = []
        pending, self.pending = self.pending, {}
        for name, batch in pending.items():
            if name != self.camera_taker_name():
                events += self._write(name, batch)
        frames = pending.get(self.camera_taker_name(), [])
        if self.camera_taker is not None:
            while True:
                batch = runtime.take_batch(self.camera_taker[0], TAKE_ROUND)
                frames += batch
                if len(batch) < TAKE_ROUND:
                    break
        active = list(self.takers)
        while active:
            for taker in list(active):
                subscription, name = taker
                batch = runtime.take_batch(subscription, TAKE_ROUND)
                if len(batch) < TAKE_ROUND:
                    active.remove(taker)
                if batch:
                    events += self._write(name, batch)
        if self.camera is not None:
            self.camera.tell([told for event in events for told in window_events(*event)])
        if frames:
            self._write_frames(frames)

    def _write(self, name, batch):
        """
        Write ``[(bytes, received_ns)]`` of topic ``name``; 0 stamps are now.

        Return what the camera filter is to be told of it: ``[(received_ns,
        role, bytes)]`` (none for a topic that opens or closes no window).
        """
        if name not in self.bag.connections:
            self._add_connection(name)
        now = time.time_ns()
        stamped = [(stamp or now, data) for data, stamp in batch]
        self.bag.write_batch(name, stamped)
        self.received += len(batch)
        role = self.windows.get(name)
        return [] if role is None else [(stamp, role, data) for stamp, data in stamped]

    def _write_frames(self, batch):
        """Write the camera frames of ``[(bytes, received_ns)]`` that the filter keeps."""
        now = time.time_ns()
        self.received += len(batch)
        kept = self.camera.select([(stamp or now, data) for data, stamp in batch])
        if kept:
            name = self.camera_taker[1]
            if name not in self.bag.connections:
                self._add_connection(name)
            self.bag.write_batch(name, kept)

    def _add_connection(self, name, msgtype=None, profile=None):
        if msgtype is None:
            msgtype, profile = self.types[name]
        offered = [offered_qos(info.qos_profile)
                   for info in self.get_publishers_info_by_topic(name)]
        self.bag.add_topic(name, msgtype, offered or [bag_graph.PROFILES[profile]])

    def close(self):
        """Take what is still queued and complete the bag (every recorded topic listed)."""
        self.record_queued()
        # Every message on disk first: resolving the run config can wait for torch's
        # import (seconds on a loaded machine), past the launcher's grace, and a SIGKILL
        # then would lose the messages since the last flush (raed repair-bag restores
        # what was flushed, never what was not).
        self.bag.flush()
        if not self.run_config_resolved:
            self._imports.join(timeout=IMPORT_WAIT_S)
            self.resolve_run_config()
        for topic, (msgtype, profile) in self.recorded.items():
            name = self.resolve_topic_name(topic)
            if name not in self.bag.connections:   # no message came: listed with 0
                self._add_connection(name, msgtype, profile)
        self.bag.close()
        camera = ''
        if self.camera is not None:
            camera = f'; camera frames kept {self.camera.kept}, dropped {self.camera.dropped}'
        self.get_logger().info(f'bag closed: {self.received} message(s), recorder CPU '
                               f'{time.process_time():.2f} s{camera}; '
                               + ', '.join(f'{t} {n}' for t, n in self.bag.counts.items()))


def window_events(received_ns, role, data):
    """
    Return the camera filter's events of one message: ``[(received_ns, kind, episode)]``.

    A command opens its episode's window; an observation or a failure naming
    episodes closes theirs. An undecodable message gives none (the analysis
    reports it; a frame filter need not).
    """
    try:
        ids = failed_episodes(data) if role == 'failure' else [bag_messages.header_stamp_id(data)]
    except ValueError:
        return []
    kind = 'command' if role == 'command' else 'finished'
    return [(received_ns, kind, episode_id) for episode_id in ids]


def failed_episodes(data):
    """Return the episode ids an ``episode_status`` message (DiagnosticArray) names."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    try:
        message = deserialize_message(bytes(data), DiagnosticArray)
    except Exception as error:   # noqa: B902 - any parse failure means a bad message
        raise ValueError(f'episode_status: {error}') from None
    ids = []
    for status in message.status:
        for pair in status.values:
            if pair.key == 'episode' and pair.value.isdigit():
                ids.append(int(pair.value))
    return ids


def main(args=None):
    """Record until SIGINT / SIGTERM, then close the bag; exit 0 (2 on bad parameters)."""
    stop, executor = runtime.start(args)
    node = runtime.create_or_refuse(RecorderNode)   # bad parameters: one line, exit 2
    executor.add_node(node)
    try:
        node.subscribe_commands(executor, stop)
        spun = time.monotonic()
        while not stop:
            time.sleep(POLL_S)
            node.record_queued()
            if not node.run_config_resolved and not node._imports.is_alive():
                node.resolve_run_config()
            node.bag.maybe_flush()
            if time.monotonic() - spun >= EXECUTOR_S:
                executor.spin_once(timeout_sec=0)   # QoS events, parameter services
                spun = time.monotonic()
        node.close()
    finally:
        runtime.finish(node, executor)
    return 0


if __name__ == '__main__':
    sys.exit(main())
