"""
A flood on every topic aurora_node takes neither grows it without bound nor changes its run.

An outside tester answered each command with a 1000 x 1000 float image: the
subscriptions were KEEP_ALL, so the middleware kept every image aurora_node had
not taken yet (it takes nothing while it trains), and its memory grew by 1.6 GB.
Now its queues are bounded (``qos.RESULTS``), taken while it trains too
(``busy_drain``), and each message is measured on its bytes before it is
decoded. Here a ``raed cell`` run of the tiny config runs twice: undisturbed,
then while this test floods each topic aurora_node subscribes with messages far
over the contract's sizes (GBs in all). The flooded run must end with the same
collection, its aurora_node's peak resident memory within a bound of the
undisturbed one's set by the flood's message sizes (not by how much is sent),
and its drop log must be a bounded number of lines, with counts. The other
tests here check the parts without ROS: the size checks on the bytes, the
bounded queues' profiles, the drop log and the background drain.
"""

import collections
import os
import re
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest
from raed_ros.contract import topics
from raed_ros.nodes import busy_drain, convert, droplog, qos, wire, work_pool
import rclpy.logging
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_check_compatible, QoSCompatibility,
                       QoSProfile, ReliabilityPolicy)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image, PointCloud2, PointField
from test_nodes_graph import COMPARED, RUN_FILES, tiny_config  # noqa: F401 (a fixture)

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

# The bound on the flooded aurora_node's peak RSS over the undisturbed run's: 150 MB,
# plus the buffers of what it is receiving. Fast DDS reassembles every sample whole
# and keeps each queue slot at the largest sample it held, rclpy copies a taken
# sample twice: a few of each topic's messages are in memory at once, however long
# the flood (measured here: 150-175 MB in all at 2 rounds of 30 MB a second,
# 210-400 MB at 4 rounds a second).
ALLOWED_MB = 150
IN_FLIGHT_ROUNDS = 6
# Past this the flood stops at once and the test fails (protects the machine).
ABORT_GROWTH_MB = 2000
FLOOD_S = 20.0           # the flood lasts this long, or until the run ends
# Rounds of oversized messages (one per topic, 30 MB) per second: 2 is a flood
# aurora_node takes as it comes on 2 cores, during a training too (alone it keeps
# up with ~5 rounds/s; a faster sender fills each queue to its depth, see qos.py).
ROUNDS_PER_S = float(os.environ.get('RAED_FLOOD_ROUNDS_PER_S', 2))
# Small junk observations (the wrong size) per round: enough to pass the drop log's
# burst (20 lines per kind and 5 s), so its counts show.
SMALL_PER_ROUND = 10
RUN_TIMEOUT_S = 150.0
# Of each window (droplog: 5 s) a kind shows at most burst + sorts lines, and one count.
LINES_PER_KIND_AND_WINDOW = 20 + 16 + 1
STATUSES = 100_000
# Over the most points a ground-truth cloud of the tiny config holds (4096 x 102).
HUGE_CLOUD_POINTS = 450_000


def flood_messages():
    """Return ``{topic: bytes}``: for each topic aurora_node takes, one far over its bounds."""
    big_image = wire.image((1, 0), 'camera', 1000, 1000, '32FC1', 0, 4000, bytes(4_000_000))
    fields = [('x', 0, 8, 1), ('y', 8, 8, 1), ('object', 16, 5, 1), ('moved', 20, 2, 1),
              ('episode_sec', 24, 5, 1), ('episode_nanosec', 28, 6, 1)]   # a chunk's
    huge_cloud = wire.point_cloud((1, 0), 'table', 1, HUGE_CLOUD_POINTS, fields, False, 32,
                                  32 * HUGE_CLOUD_POINTS, bytes(32 * HUGE_CLOUD_POINTS), True)
    many = wire.diagnostic_array((1, 0), '', [(2, '', '', '', [])] * STATUSES)
    return {topics.OBSERVATION: big_image, topics.GROUND_TRUTH: huge_cloud,
            topics.APPLIED_DISTRACTION: many, topics.EPISODE_STATUS: many,
            topics.WORK_REQUESTS: many, topics.CELL_STATE: many}


SMALL_IMAGE = wire.image((1, 0), 'camera', 39, 40, '32FC1', 0, 160, bytes(39 * 160))
# What each topic's drops are called in aurora_node's log.
KINDS = {topics.OBSERVATION: 'observation', topics.GROUND_TRUTH: 'ground truth',
         topics.APPLIED_DISTRACTION: 'applied distraction',
         topics.EPISODE_STATUS: 'episode_status', topics.WORK_REQUESTS: 'work request',
         topics.CELL_STATE: 'cell_state'}


def flood_qos(topic):
    """Reliable (aurora_node's readers are), shallow: the flooder's own memory stays small."""
    latched = topic == topics.CELL_STATE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if latched else 4,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def rss_mb(pid):
    """Return a live process's resident set size in MB (Linux /proc), None once it is gone."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


SUMMARY = re.compile(r'dropped (\d+) more (.+?)\(s\) in [0-9.]+ s; the last: ')


def drop_counts(lines):
    """Return ``{kind: messages dropped}`` from log lines: a line each, or one line for many."""
    counts = collections.Counter()
    for line in lines:
        summary = SUMMARY.search(line)
        if summary:
            counts[summary.group(2)] += int(summary.group(1))
        else:
            counts[line.split('dropped ', 1)[1].split(':')[0]] += 1
    return counts


class Run:
    """One ``raed cell`` run of the tiny config: its aurora_node's pid and RSS samples."""

    def __init__(self, world, config, out):
        self.world, self.out, self.first_line = world, out, len(world.lines)
        command = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(config),
                   '--out', str(out)]
        self.process = world.launch({'raed_cell': command},
                                    main='raed_cell').processes['raed_cell']
        self.pid, self.samples = None, []

    def lines(self):
        return self.world.lines[self.first_line:]

    def sample(self):
        """Note aurora_node's RSS now (once raed cell logged its pid); return it (MB) or None."""
        if self.pid is None:
            found = [line for line in self.lines() if 'started aurora_node (pid ' in line]
            if not found:
                return None
            self.pid = int(re.search(r'\(pid (\d+)\)', found[0]).group(1))
        rss = rss_mb(self.pid)
        if rss is not None:
            self.samples.append(rss)
        return rss

    def peak(self):
        return max(self.samples)

    def wait(self, timeout_s, what, busy=None):
        """Sample until the run ends; ``busy()`` (the flood) runs between samples."""
        deadline = time.monotonic() + timeout_s
        while self.process.poll() is None:
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout_s} s waiting for {what}\n'
                            + '\n'.join(self.lines()[-60:]))
            self.sample()
            if busy is None or not busy():
                self.world.executor.spin_once(timeout_sec=0.05)
        assert self.process.returncode == 0, '\n'.join(self.lines()[-60:])

    def collection(self):
        for name in RUN_FILES:
            assert (self.out / name).is_file(), name
        with np.load(self.out / 'collection.npz') as arrays:
            return {name: arrays[name] for name in COMPARED}


class Flood:
    """Publishes :func:`flood_messages` at ROUNDS_PER_S from when aurora_node matches them."""

    def __init__(self, world, run, limit_mb):
        self.node = world.node('flood')
        self.run, self.limit_mb = run, limit_mb
        self.messages = flood_messages()
        types = {topics.OBSERVATION: Image, topics.GROUND_TRUTH: PointCloud2}
        self.publishers = {topic: self.node.create_publisher(
            types.get(topic, DiagnosticArray), topic, flood_qos(topic))
            for topic in self.messages}
        self.sent = dict.fromkeys(self.messages, 0)
        self.small = 0
        self.started = self.ended = self.aborted = None
        self.rounds = 0

    def __call__(self):
        """Send a round if one is due; return False when none was (not begun, or over)."""
        now = time.monotonic()
        if self.ended is not None:
            return False
        if self.started is None:
            if not all(p.get_subscription_count() for p in self.publishers.values()):
                return False
            self.started = now
        rss = self.run.sample()
        if rss is not None and rss > self.limit_mb:
            self.aborted = rss
        if now - self.started > FLOOD_S or self.aborted is not None:
            self.ended = now
            return False
        if self.rounds >= (now - self.started) * ROUNDS_PER_S:
            return False
        self.rounds += 1
        for topic, data in self.messages.items():
            self.publishers[topic].publish(data)
            self.sent[topic] += 1
        for _ in range(SMALL_PER_ROUND):
            self.publishers[topics.OBSERVATION].publish(SMALL_IMAGE)
        self.small += SMALL_PER_ROUND
        return True

    def seconds(self):
        return (self.ended or time.monotonic()) - self.started


@pytest.mark.ros
@pytest.mark.slow
def test_a_flood_on_every_topic_leaves_aurora_node_bounded_and_its_collection_unchanged(
        ros_world, tmp_path, tiny_config):  # noqa: F811 (the fixture)
    world = ros_world
    calm = Run(world, tiny_config, tmp_path / 'calm')
    calm.wait(RUN_TIMEOUT_S, 'the undisturbed run')
    expected = calm.collection()

    flooded = Run(world, tiny_config, tmp_path / 'flooded')
    flood = Flood(world, flooded, calm.peak() + ABORT_GROWTH_MB)
    flooded.wait(RUN_TIMEOUT_S, 'the flooded run', busy=flood)
    assert flood.started is not None, 'aurora_node never matched the flood publishers'
    round_mb = sum(map(len, flood.messages.values())) / 2 ** 20
    sent_mb = flood.rounds * round_mb
    bound = calm.peak() + ALLOWED_MB + IN_FLIGHT_ROUNDS * round_mb
    print(f'aurora_node peak RSS: undisturbed {calm.peak():.0f} MB, flooded '
          f'{flooded.peak():.0f} MB (bound {bound:.0f} MB); {flood.seconds():.1f} s of flood, '
          f'{flood.rounds} rounds of {round_mb:.0f} MB')
    assert flood.aborted is None, f'aurora_node grew to {flood.aborted:.0f} MB'
    assert flooded.peak() <= bound, (calm.peak(), flooded.peak(), bound)
    # A real flood came, at its pace for the whole run (how long that is depends on the
    # machine: 3.3-10 s measured), and the bound above held through it. With a long
    # enough flood, what aurora_node kept is also a small part of what was sent: it does
    # not grow with the flood (2x asserted, 4.9-8x measured; a short flood is mostly the
    # fixed in-flight buffers the bound allows, so the ratio says nothing there).
    assert flood.rounds >= max(4, 0.5 * flood.seconds() * ROUNDS_PER_S), \
        (flood.rounds, flood.seconds())
    if flood.rounds >= 2 * IN_FLIGHT_ROUNDS:
        assert sent_mb > 2 * (flooded.peak() - calm.peak()), (sent_mb, flooded.peak())

    got = flooded.collection()
    for name in COMPARED:
        assert np.array_equal(got[name], expected[name], equal_nan=True), name

    # Every kind was dropped and logged, a line each, then one count per window.
    lines = [line for line in flooded.lines() if '[aurora_node]' in line and 'dropped' in line]
    counted = drop_counts(lines)
    for topic, kind in KINDS.items():
        sent = flood.sent[topic] + (flood.small if topic == topics.OBSERVATION else 0)
        assert 0 < counted[kind] <= sent, (kind, counted[kind], sent)
    assert counted['observation'] > flood.small / 2
    summaries = [line for line in lines if SUMMARY.search(line)]
    assert any('more observation(s)' in line for line in summaries), lines[-40:]
    assert any('dropped observation: Image of 4000052 bytes refused unread' in line
               for line in lines)
    assert any('dropped observation: Image is 39x40' in line for line in lines)
    assert any(f'dropped cell_state: DiagnosticArray of {len(flood.messages[topics.CELL_STATE])}'
               ' bytes refused unread' in line for line in lines)
    windows = int(flood.seconds() // 5) + 2
    assert len(lines) <= len(KINDS) * LINES_PER_KIND_AND_WINDOW * windows, len(lines)
    assert not any('Traceback' in line for line in flooded.lines())


# --- the parts, without ROS -------------------------------------------------------------

def refuse_unread(monkeypatch, decode, data, reason):
    """Assert that ``decode(data)`` refuses with ``reason`` and never reaches a deserializer."""
    def no(*_):   # (a decoder would turn this into a DecodeError of another reason)
        raise AssertionError('deserialized')
    monkeypatch.setattr(wire, 'deserialize', no)
    monkeypatch.setattr('rclpy.serialization.deserialize_message', no)
    with pytest.raises(wire.DecodeError, match=reason):
        decode(data)
    monkeypatch.undo()


def test_messages_over_their_topics_bounds_are_refused_from_the_header_unread(monkeypatch):
    from raed_ros.cell import Distraction, GroundTruth
    messages = flood_messages()
    refuse_unread(monkeypatch, convert.image_to_observation, messages[topics.OBSERVATION],
                  'Image of 4000052 bytes refused unread')
    # Within the byte bound, the header fields alone refuse it.
    for height, width, encoding, step, size, reason in (
            (1000, 1, '32FC1', 4, 4000, 'Image is 1000x1'),
            (40, 40, 'rgb8', 120, 4800, "Image encoding 'rgb8'"),
            (40, 40, '32FC1', 100, 4000, 'Image step 100 / 4000 bytes')):
        refuse_unread(monkeypatch, convert.image_to_observation,
                      wire.image((1, 0), 'c', height, width, encoding, 0, step, bytes(size)),
                      reason)
    refuse_unread(monkeypatch, lambda d: convert.cloud_to_ground_truths(d, GroundTruth),
                  messages[topics.GROUND_TRUTH], 'PointCloud2 of 14400201 bytes refused unread')
    fields = [(n, o, t, 1) for n, o, t in convert._GROUND_TRUTH_CHUNK_FIELDS]
    many_points = wire.point_cloud((1, 0), 't', 1, 1000, fields, False, 32, 32000,
                                   bytes(32000), True)
    refuse_unread(monkeypatch,
                  lambda d: convert.cloud_to_ground_truths(d, GroundTruth, max_points=999),
                  many_points, 'cloud of 1000 points refused unread')
    many = messages[topics.WORK_REQUESTS]
    for topic, limits in convert.DIAGNOSTIC_LIMITS.items():
        refuse_unread(monkeypatch, lambda d, limits=limits: convert.diagnostics(d, limits), many,
                      f'DiagnosticArray of {len(many)} bytes refused unread')
    # Under the byte bound, the counts and string lengths, read at their offsets.
    statuses = wire.diagnostic_array((0, 0), '', [(0, 'x', '', '', [])] * 65)
    refuse_unread(monkeypatch, lambda d: convert.diagnostics(
        d, convert.DIAGNOSTIC_LIMITS[topics.WORK_REQUESTS]), statuses,
        'with 65 statuses refused unread')
    values = wire.diagnostic_array((0, 0), '', [(0, 'x', '', '', [('k', 'v')] * 5000)])
    refuse_unread(monkeypatch, lambda d: convert.message_to_distractions(d, Distraction),
                  values, 'with 5000 values in a status refused unread')
    long = wire.diagnostic_array((0, 0), '', [(0, 'x' * 1025, '', '', [])])
    refuse_unread(monkeypatch, lambda d: convert.diagnostics(
        d, convert.DIAGNOSTIC_LIMITS[topics.WORK_REQUESTS]), long,
        'a name of 1025 bytes refused unread')


def test_the_layouts_read_off_the_bytes_are_the_serializers_in_either_byte_order():
    image = wire.TYPESTORE.types[wire.IMAGE](
        header=wire._header((3, 4), 'camera_frame'), height=40, width=40, encoding='mono8',
        is_bigendian=0, step=48, data=np.zeros(48 * 40, dtype=np.uint8))
    point = wire.TYPESTORE.types['sensor_msgs/msg/PointField']
    cloud = wire.TYPESTORE.types[wire.POINT_CLOUD](
        header=wire._header((5, 6), 'tab'), height=1, width=3,
        fields=[point(name=n, offset=o, datatype=t, count=1)
                for n, o, t in convert._GROUND_TRUTH_FIELDS],
        is_bigendian=False, point_step=24, row_step=72, data=np.zeros(72, dtype=np.uint8),
        is_dense=True)
    for little in (True, False):
        raw = bytes(wire.TYPESTORE.serialize_cdr(image, wire.IMAGE, little_endian=little))
        layout = wire.image_layout(raw, 1 << 16)
        assert (layout.height, layout.width, layout.encoding, layout.step, layout.size) == \
            (40, 40, 'mono8', 48, 48 * 40)
        raw = bytes(wire.TYPESTORE.serialize_cdr(cloud, wire.POINT_CLOUD, little_endian=little))
        layout = wire.point_cloud_layout(raw, 1 << 16)
        assert layout.fields == tuple((n, o, t, 1) for n, o, t in convert._GROUND_TRUTH_FIELDS)
        assert (layout.width, layout.point_step, layout.size) == (3, 24, 72)
    typed = DiagnosticArray(status=[DiagnosticStatus(
        level=b'\x01', name='n' * 7, message='m', hardware_id='hw',
        values=[KeyValue(key='k' * i, value='v' * (9 - i)) for i in range(9)])] * 3)
    raw = serialize_message(typed)   # with rclpy's junk after the end
    assert wire.check_diagnostic_array(raw, wire.DiagnosticLimits(1 << 16, 3, 9, 9)) == raw
    assert convert.diagnostics(raw, wire.DiagnosticLimits(1 << 16, 3, 9, 9)) == typed
    for limits, reason in ((wire.DiagnosticLimits(1 << 16, 2, 9, 9), '3 statuses'),
                           (wire.DiagnosticLimits(1 << 16, 3, 8, 9), '9 values'),
                           (wire.DiagnosticLimits(1 << 16, 3, 9, 8), 'a value of 9 bytes'),
                           (wire.DiagnosticLimits(100, 3, 9, 9), 'bytes refused unread')):
        with pytest.raises(wire.DecodeError, match=reason):
            convert.diagnostics(raw, limits)
    with pytest.raises(wire.DecodeError, match='3 statuses'):
        convert.diagnostics(typed, wire.DiagnosticLimits(1 << 16, 2, 9, 9))   # typed, too
    for cut in (3, 9, 30, len(raw) // 2):
        with pytest.raises(wire.DecodeError):
            wire.check_diagnostic_array(raw[:cut])


def test_messages_of_the_contract_pass_the_checks():
    from raed_ros.cell import Distraction, GroundTruth
    observation = np.linspace(0, 1, 1600, dtype=np.float32).reshape(40, 40)
    for encoding in convert.OBSERVATION_ENCODINGS:
        raw = convert.observation_to_image_bytes(observation, 9, 'camera', encoding)
        assert convert.image_to_observation(raw)[0] == 9
    # The largest chunk of a run of 100 trajectory samples: 4096 episodes of 101 rows.
    truth = GroundTruth(final_positions=np.zeros((1, 2)), moved=np.zeros(1, dtype=bool),
                        trajectory=np.zeros((100, 2)), distraction=None)
    raw = convert.ground_truths_to_cloud_bytes(
        [(e, truth) for e in range(convert.MAX_CHUNK_EPISODES)], 'table')
    assert len(convert.cloud_to_ground_truths(raw, GroundTruth,
                                              convert.max_ground_truth_points(100))) == 4096
    verdicts = [(e, None) for e in range(convert.MAX_CHUNK_EPISODES)]
    raw = convert.distractions_to_message_bytes(verdicts, 'table', 'simulator_node')
    assert convert.message_to_distractions(raw, Distraction) == verdicts
    request = wire.diagnostic_array((0, 0), '', [(0, 'n' * work_pool.MAX_IDENTITY, 'work request',
                                                  'simulator_node', [('taken', '1')] * 8)])
    assert convert.diagnostics(request, convert.DIAGNOSTIC_LIMITS[topics.WORK_REQUESTS])


def test_the_bounds_are_the_contracts():
    from raed_ros.cell import CellConfig
    assert convert.DEFAULT_TRAJECTORY_SAMPLES == CellConfig().trajectory_samples
    assert convert.MAX_CHUNK_EPISODES == work_pool.LIMITS['chunk_size'][1]
    assert convert.MAX_OBSERVATION_BYTES > len(convert.observation_to_image_bytes(
        np.zeros((40, 40)), 0, 'c' * 256))
    assert convert.MAX_GROUND_TRUTH_POINTS == 4096 * 102
    assert PointField.FLOAT64 == 8


def test_aurora_nodes_queues_are_bounded_and_match_the_publishers():
    from raed_ros import paper
    assert qos.inbound(qos.EPISODE) is qos.RESULTS
    assert qos.RESULTS.history == HistoryPolicy.KEEP_LAST
    assert qos.RESULTS.depth == 2 * paper.BATCH_SIZE_CONTROLLERS
    assert qos.inbound(qos.EPISODE, 256) is qos.RESULTS
    assert qos.inbound(qos.EPISODE, 1000).depth == 2000      # twice any larger batch
    assert qos.inbound(qos.LATCHED) is qos.LATCHED
    assert qos.observation_qos('reliable') is qos.RESULTS
    assert qos.observation_qos('best_effort') is qos.SENSOR
    for published, taken in ((qos.EPISODE, qos.RESULTS), (qos.EPISODE, qos.inbound(
            qos.EPISODE, 4096)), (qos.LATCHED, qos.LATCHED), (qos.EPISODE, qos.SENSOR)):
        assert qos_check_compatible(published, taken)[0] != QoSCompatibility.ERROR


class Logger:
    """A logger that keeps its lines."""

    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('warning', text))

    def info(self, text):
        self.lines.append(('info', text))

    def error(self, text):
        self.lines.append(('error', text))


def test_the_drop_log_shows_each_sort_of_reason_once_a_window_and_counts_the_rest():
    now, logger = [0.0], Logger()
    drops = droplog.DropLog(logger, burst=3, window_s=5.0, clock=lambda: now[0], causes=4)
    for size in range(10):
        drops.drop('observation', ValueError(f'Image of {1000 + size} bytes refused unread'))
    drops.drop('observation', 'duplicate result for episode id 7')       # another sort: shown
    drops.drop('observation', 'duplicate result for episode id 8')       # the same: counted
    for name in range(10):                                               # names are no sort
        drops.drop('observation', f'status 0: named {"x" * name!r}, expected ...')
    shown = [text for _, text in logger.lines]
    assert len(shown) == 5 and shown[3] == 'dropped observation: duplicate result for ' \
        'episode id 7' and shown[4].startswith('dropped observation: status 0: named')
    now[0] = 5.0
    drops.flush()
    assert logger.lines[-1] == ('warning', 'dropped 17 more observation(s) in 5 s; the last: '
                                           "status 0: named 'xxxxxxxxx', expected ...")
    for index in range(40):   # at most burst + causes lines of a kind per window
        drops.drop('ground truth', f'sort {"ab"[index % 2] * (index + 1)}')
    assert sum('ground truth' in text for _, text in logger.lines) == 3 + 4


def test_the_drop_log_reports_its_open_windows_when_the_node_shuts_down():
    # A run shorter than a window must still say how much it dropped.
    now, logger = [0.0], Logger()
    drops = droplog.DropLog(logger, burst=2, window_s=5.0, clock=lambda: now[0])
    quiet = droplog.DropLog(Logger(), burst=2, window_s=5.0, clock=lambda: now[0])
    for _ in range(7):
        drops.drop('observation', 'duplicate result for episode id 3')
    now[0] = 3.25
    drops.flush()
    assert len(logger.lines) == 2            # the window is not over: nothing reported yet
    droplog.close_all()                       # what runtime.finish calls
    assert logger.lines[-1] == ('warning', 'dropped 5 more observation(s) in 3.2 s; the last: '
                                           'duplicate result for episode id 3')
    assert quiet.logger.lines == []          # nothing dropped, nothing said
    droplog.close_all()
    assert len(logger.lines) == 3            # reported once


def test_the_drop_log_says_and_drops_through_an_rclpy_logger():
    # rclpy refuses two severities from one line of code: say() and drop() each have theirs.
    drops = droplog.DropLog(rclpy.logging.get_logger('drop_log_test'))
    for index in range(3):
        drops.say('new simulator', f'simulator {index} asks for work')
        drops.drop('work request', ValueError(f'bad {index}'))
        drops.drop('work request', f'reason text {index}')
    assert wire.reason('reason text') == 'reason text'


class FakeSubscription:
    """What runtime.take_message and BusyDrain use of an rclpy subscription."""

    def __init__(self, messages):
        self.queue, self.taken, self.raw, self.msg_type = list(messages), [], True, bytes
        self.handle = self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        return (self.queue.pop(0), {}) if self.queue else None

    def callback(self, message):
        self.taken.append((message, threading.current_thread().name))


def wait_for(predicate, what, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.005)


def test_the_busy_drain_takes_the_queues_only_while_the_loop_is_outside():
    subscriptions = [FakeSubscription(range(30)), FakeSubscription(['a', 'b'])]
    rounds = []
    drain = busy_drain.BusyDrain(subscriptions, Logger(), lambda: rounds.append(1),
                                 period_s=0.005, round_size=4)

    exclusive = busy_drain.exclusive

    class Client:
        busy_drain = drain   # what exclusive() holds

        @exclusive
        def evaluate(self, more):
            subscriptions[0].queue += more       # arrives while the loop is inside
            time.sleep(0.05)
            return len(subscriptions[0].taken)

    drain.start()
    try:
        wait_for(lambda: drain.taken == 32, 'the queued messages')
        assert [m for m, _ in subscriptions[0].taken] == list(range(30))
        assert {thread for s in subscriptions for _, thread in s.taken} == {'busy_drain'}
        assert Client().evaluate(['late']) == 30     # nothing taken while held
        wait_for(lambda: drain.taken == 33, 'the message that came meanwhile')
        assert rounds
    finally:
        drain.stop()
    assert not drain._thread.is_alive()


def test_a_failing_callback_does_not_end_the_busy_drain():
    logger = Logger()
    subscription = FakeSubscription([1, 2, 3])
    subscription.callback = lambda message: 1 / (message - 2)
    drain = busy_drain.BusyDrain([subscription], logger, period_s=0.005).start()
    try:
        wait_for(lambda: not subscription.queue, 'every message taken')
    finally:
        drain.stop()
    assert logger.lines == [('error', 'taking messages while busy: ZeroDivisionError: '
                                      'division by zero')]
