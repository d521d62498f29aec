"""
simulator_node: runs the robot cell for every controller target it receives.

Episodes run in chunks on the workers of :class:`raed_ros.cell.Simulator` as
soon as their target and distraction verdict are in (``chunk_size`` at a
time, or fewer when a worker would otherwise wait), and each chunk's results
are published as soon as it finishes, while later chunks still run: the
messaging overlaps the simulation. How a batch is chunked never changes an
episode's outcome. Each episode runs with the distraction the distraction node
announced for it. Without a distraction node (none appears within
``distraction_wait_s``) the cell runs distraction-free and says so once.
Messages travel serialized (:mod:`raed_ros.nodes.wire`): no Python message
objects on the hot path.

Several simulators share a batch by pulling work (docs/DESIGN.md "Many
simulators"): each announces on ``work_requests`` its name (node name, host
and pid: a respawned simulator is a new one), how many commands addressed to
it it has taken and how many more it can take (``chunk_size`` x workers x 2,
less what it holds), after every chunk and every ``HEARTBEAT_S``. aurora_node
then addresses each command to one simulator (its name as the JointState's
frame_id); a command with an empty frame_id is for any simulator. Once a
distraction node was seen, an episode never runs without its verdict: it
waits (logged every ``distraction_timeout_s``) for the restarted node, which
answers aurora_node's re-sent command. Workers that stop answering (hung, or
stopped) are noticed by the chunk they hold: past ``worker_stall_s`` the node
says so, kills them, starts fresh ones and runs their chunks again.

A simulator serves one run (:mod:`raed_ros.run_identity`): the one its
``run_id`` names, or, with none, the run of the first tagged command it takes.
Commands of another run sharing the domain are ignored (said once per run),
untagged ones are served; its work requests name the run it serves.
"""

import collections
import os
import socket
import statistics
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from raed_ros import run_identity
from raed_ros.contract import topics
from raed_ros.nodes import convert, droplog, qos, runtime, wire
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState, PointCloud2

NODE_PARAMETERS = {
    'camera_frame': 'camera',          # frame_id of the observation images
    'table_frame': 'table',            # frame_id of the ground truth (table coordinates)
    'observation_encoding': '32FC1',   # or mono8 (8-bit, lossy)
    'workers': 0,                      # Simulator worker processes; 0 = one per core
    # Ready episodes (target and verdict in) run in chunks of this many; fewer
    # run at once when a worker would otherwise be idle. A chunk's results are
    # published when it finishes, while the next chunks run.
    'chunk_size': 32,
    # How long to look for a distraction node at start-up before running
    # distraction-free, and how long an episode waits for its verdict.
    'distraction_wait_s': 5.0,
    'distraction_timeout_s': 10.0,
    # A chunk running longer than this means the workers stopped answering: they
    # are restarted and the chunk runs again. 0: max(10 s, 5 x the median chunk),
    # 120 s before a chunk has finished (workers boot, native code loads).
    'worker_stall_s': 0.0,
    # The run served, <seed>-<hex tag> (raed cell sets it); empty: the run of the
    # first tagged command taken.
    'run_id': '',
}
# Episode ids remembered to reject duplicates (a few full batches).
REMEMBERED_EPISODES = 100_000
# Verdicts for episodes whose command has not (yet) come are kept this many
# at most, and this long at most: a verdict normally arrives within
# milliseconds of its command (both answer the same burst), so these bounds
# only ever drop verdicts for commands this node refused or never got (junk,
# a foreign publisher), which would otherwise be kept forever.
UNCLAIMED_VERDICTS = 2048
UNCLAIMED_VERDICT_S = 60.0
# A work request goes out at least this often (the simulator's heartbeat).
HEARTBEAT_S = 0.5
# Chunks a simulator asks for per worker: one running, one waiting.
CHUNKS_PER_WORKER = 2
# Chunk wall times kept for the median announced with each work request.
CHUNK_TIMES = 32
# worker_stall_s 0: a chunk stalls after the larger of these and STALL_FACTOR x
# the median chunk time; before any chunk finished, after STALL_FIRST_S.
STALL_FLOOR_S = 10.0
STALL_FACTOR = 5.0
STALL_FIRST_S = 120.0


class UnclaimedVerdicts:
    """
    Distraction verdicts that arrived before (or without) their command, bounded.

    Bounded by count (the oldest go first) and by age, so junk verdicts
    cannot grow the node: what was never claimed expires.
    """

    def __init__(self, max_count=UNCLAIMED_VERDICTS, max_age_s=UNCLAIMED_VERDICT_S,
                 clock=time.monotonic):
        """Keep at most ``max_count`` verdicts, none older than ``max_age_s``."""
        self.max_count, self.max_age_s, self.clock = max_count, max_age_s, clock
        self._verdicts = collections.OrderedDict()   # episode id -> (arrival, verdict)
        self.expired = 0

    def put(self, episode_id, verdict):
        """Keep ``verdict`` for ``episode_id`` (a second one replaces the first)."""
        self._verdicts.pop(episode_id, None)
        self._verdicts[episode_id] = (self.clock(), verdict)
        self.expire()

    def claim(self, episode_id):
        """Return ``(True, verdict)`` and forget it, or ``(False, None)`` if none is kept."""
        entry = self._verdicts.pop(episode_id, None)
        return (False, None) if entry is None else (True, entry[1])

    def expire(self):
        """Drop the verdicts beyond the count bound and those older than the age bound."""
        oldest = self.clock() - self.max_age_s
        verdicts = self._verdicts
        while verdicts and (len(verdicts) > self.max_count
                            or next(iter(verdicts.values()))[0] < oldest):
            verdicts.popitem(last=False)
            self.expired += 1

    def __len__(self):
        """Return how many verdicts are kept."""
        return len(self._verdicts)


class SimulatorNode(Node):
    """Turns controller targets into observations and ground truth."""

    def __init__(self, stop):
        """Declare parameters, start the Simulator and settle the distraction source."""
        super().__init__('simulator_node')
        from raed_ros.cell import Distraction, scenario_spec, Simulator
        from raed_ros.cell.distraction import validate_distraction
        self._validate_distraction = validate_distraction
        self.run = runtime.declare_run_parameters(self, sections=('cell', 'aurora'))
        self.params = runtime.declare_node_parameters(self, NODE_PARAMETERS, 'simulator_node')
        runtime.warn_undeclared(self)
        if self.params['observation_encoding'] not in convert.OBSERVATION_ENCODINGS:
            raise ValueError(f'observation_encoding: expected one of '
                             f'{convert.OBSERVATION_ENCODINGS}')
        self.stop = stop
        self.spec = scenario_spec(self.run.scenario)
        self._distraction_cls = Distraction
        if self.params['chunk_size'] < 1:
            raise ValueError('chunk_size: must be at least 1')
        workers = self.params['workers'] or None
        self.simulator = Simulator(self.run.scenario, config=self.run.cell, workers=workers)
        self.pending = {}          # episode id -> (controller, arrival time), not yet running
        self.verdicts = {}         # pending episode id -> Distraction | None
        self.unclaimed = UnclaimedVerdicts()   # verdicts without a pending command (yet)
        self.running = []          # (episode ids, start time, Submitted, inputs) in order
        self.in_flight = set()     # episode ids of the running chunks
        self.done = collections.OrderedDict()
        self.clean = set()         # ids of clean_targets episodes: only ground truth goes out
        self.free_logged = False
        self.drops = droplog.DropLog(self.get_logger())
        self.observations = self.create_publisher(Image, topics.OBSERVATION, qos.EPISODE)
        self.truths = self.create_publisher(PointCloud2, topics.GROUND_TRUTH, qos.EPISODE)
        self.applied = self.create_publisher(DiagnosticArray, topics.APPLIED_DISTRACTION,
                                             qos.EPISODE)
        self.distraction_sub = self.create_subscription(
            DiagnosticArray, topics.DISTRACTIONS, self.on_distraction, qos.EPISODE, raw=True)
        self.command_sub = None
        # Triggered from the pool's result thread when a chunk finishes: wakes
        # the executor so the results go out at once.
        self.chunk_finished = self.create_guard_condition(lambda: None)
        self.identity = (f'{self.get_fully_qualified_name()}#{socket.gethostname()}:'
                         f'{os.getpid()}')
        self.work = self.create_publisher(DiagnosticArray, topics.WORK_REQUESTS, qos.EPISODE)
        self.taken = 0             # commands addressed to this simulator, so far
        self.chunk_times = collections.deque(maxlen=CHUNK_TIMES)
        self.restarts = 0          # times the workers were restarted
        self.last_request = 0.0
        self.distraction_seen = False   # once true, no episode runs without its verdict
        self.last_wait_log = 0.0
        self.binding = run_identity.RunBinding(self.params['run_id'])

    def waiting_for_verdicts(self):
        """Return how many held episodes wait for their distraction verdict."""
        if not self.distraction_seen:
            return 0
        return sum(1 for e in self.pending if e not in self.verdicts)

    def capacity(self):
        """Return how many more episodes this simulator asks for."""
        wanted = self.params['chunk_size'] * max(self.simulator.workers, 1) * CHUNKS_PER_WORKER
        return max(0, wanted - len(self.pending) - len(self.in_flight))

    def request_work(self, force=False):
        """Announce name, commands taken and free capacity (at least every HEARTBEAT_S)."""
        now = time.monotonic()
        if not force and now - self.last_request < HEARTBEAT_S:
            return
        self.last_request = now
        chunk_s = statistics.median(self.chunk_times) if self.chunk_times else 0.0
        self.work.publish(wire.diagnostic_array(
            (0, 0), '', [(0, self.identity, 'work request', self.get_name(),
                          [('taken', str(self.taken)), ('capacity', str(self.capacity())),
                           ('chunk_size', str(self.params['chunk_size'])),
                           ('chunk_s', f'{chunk_s:.6f}'),
                           ('waiting', str(self.waiting_for_verdicts())),
                           ('run_tag', f'{self.binding.tag:x}' if self.binding.tag else '')])]))

    def settle(self, executor):
        """Wait (bounded) for a distraction node, then start taking commands."""
        found = runtime.spin_until(
            executor, lambda: self.distraction_sub.get_publisher_count() > 0, self.stop,
            self.params['distraction_wait_s'])
        if found:
            self.distraction_seen = True
            self.get_logger().info('distraction node found')
        self.command_sub = self.create_subscription(
            JointState, topics.CONTROLLER_TARGETS, self.on_command, qos.EPISODE, raw=True)
        self.clean_sub = self.create_subscription(
            JointState, topics.CLEAN_TARGETS, self.on_clean_command, qos.EPISODE, raw=True)
        self.get_logger().info(f'ready: {self.run.scenario}, {self.spec.controller_dim} '
                               f'joint targets per episode; taking work as {self.identity}')
        self.request_work(force=True)

    def on_command(self, msg):
        """Queue a valid controller target for this simulator; log and drop a bad one."""
        addressee = convert.command_addressee(msg)
        if addressee and addressee != self.identity:
            return False   # another simulator's episode
        try:
            episode_id, controller = convert.joint_state_to_controller(
                msg, self.spec.controller_dim, addressee or '')
            if not self.serves(episode_id):
                return False
            if addressee:
                self.taken += 1
            if episode_id in self.pending or episode_id in self.in_flight \
                    or episode_id in self.done:
                if addressee:
                    return False   # re-sent to us: it still runs (or ran) once
                raise ValueError(f'duplicate episode id {episode_id}')
        except ValueError as error:
            self.drops.drop('controller target', error)
            return False
        self.pending[episode_id] = (controller, time.monotonic())
        known, verdict = self.unclaimed.claim(episode_id)
        if known:
            self.verdicts[episode_id] = verdict
        return True

    def serves(self, episode_id):
        """Return True for an episode of the run served (binding to the first run seen)."""
        tag, _ = run_identity.split_id(episode_id)
        served, event = self.binding.admit(tag)
        if event == 'bound':
            self.get_logger().info(f'serving {run_identity.describe_tag(tag)}')
            self.request_work(force=True)
        elif event == 'foreign':
            self.get_logger().warning(
                f'commands of another run ({run_identity.describe_tag(tag)}) on this ROS '
                f'domain are ignored: this simulator serves '
                f'{run_identity.describe_tag(self.binding.tag)}')
        return served

    def on_clean_command(self, msg):
        """Queue a target to run distraction-free (the metrics' re-evaluation)."""
        if self.on_command(msg):
            episode_id = next(reversed(self.pending))
            self.verdicts[episode_id] = None
            self.clean.add(episode_id)

    def on_distraction(self, msg):
        """Remember the distraction verdicts of a message's episodes."""
        try:
            verdicts = convert.message_to_distractions(msg, self._distraction_cls)
            for episode_id, distraction in verdicts:
                # What the Simulator would refuse (a puck in the arrangement)
                # must not reach it: it would end the node there.
                self._validate_distraction(self.run.scenario, distraction,
                                           field=f'episode {episode_id}')
        except ValueError as error:
            self.drops.drop('distraction', error)
            return
        self.distraction_seen = True
        for episode_id, distraction in verdicts:
            if episode_id in self.pending:
                self.verdicts[episode_id] = distraction
            elif episode_id not in self.done and episode_id not in self.in_flight:
                self.unclaimed.put(episode_id, distraction)
        # Start what these verdicts made ready now rather than after the
        # rest of the queues (the commands of the batch) are taken.
        self.submit_ready()

    def ready_episodes(self):
        """Return the pending episode ids whose verdict is known or not needed, in order."""
        now = time.monotonic()
        self.unclaimed.expire()
        if self.distraction_sub.get_publisher_count() > 0:
            self.distraction_seen = True
        with_distractions = self.distraction_seen
        if not with_distractions and not self.free_logged:
            self.get_logger().info('no distraction node: running distraction-free')
            self.free_logged = True
        ready, late = [], []
        timeout = self.params['distraction_timeout_s']
        for episode_id, (_, arrival) in self.pending.items():
            if episode_id in self.verdicts or not with_distractions:
                ready.append(episode_id)
            elif now - arrival > timeout:
                late.append(episode_id)
        if late and now - self.last_wait_log > timeout:
            # A run at p > 0 whose episodes ran without their draw would be
            # another experiment: they wait for the (restarted) distraction node.
            self.last_wait_log = now
            self.get_logger().warning(
                f'{len(late)} episode(s) without a distraction verdict after {timeout} s '
                f'(first {late[0]}; distraction publishers: '
                f'{self.distraction_sub.get_publisher_count()}): the distraction node is '
                'lost? they wait for its verdicts, never run distraction-free')
        return ready

    def step(self):
        """Publish the chunks that finished, then start the episodes that are ready."""
        self.check_workers()
        self.publish_finished()
        self.submit_ready()
        self.request_work()
        self.drops.flush()

    def submit_ready(self):
        """Start the ready episodes: full chunks, or smaller ones while a worker is idle."""
        if not self.pending:
            return
        ready = self.ready_episodes()
        size = self.params['chunk_size']
        workers = max(self.simulator.workers, 1)
        while ready and (len(ready) >= size or len(self.running) < workers):
            self.submit(ready[:size])
            ready = ready[size:]
            self.publish_finished()   # without workers a chunk is done when submitted

    def submit(self, episode_ids):
        """Start a chunk of episodes on the Simulator."""
        controllers = np.array([self.pending.pop(e)[0] for e in episode_ids])
        distractions = [self.verdicts.pop(e, None) for e in episode_ids]
        self.in_flight.update(episode_ids)
        self._start(episode_ids, controllers, distractions)

    def _start(self, episode_ids, controllers, distractions):
        self.running.append((episode_ids, time.monotonic(), self.simulator.submit(
            controllers, distractions, callback=self.chunk_finished.trigger),
            (controllers, distractions)))

    def stall_limit_s(self):
        """Return how long a chunk may run before the workers count as stopped."""
        if self.params['worker_stall_s'] > 0:
            return self.params['worker_stall_s']
        if not self.chunk_times:
            return STALL_FIRST_S
        return max(STALL_FLOOR_S, STALL_FACTOR * statistics.median(self.chunk_times))

    def check_workers(self):
        """
        Restart the workers when the oldest running chunk has run past the stall limit.

        A hung or stopped worker never finishes its chunk, while this node
        keeps asking for work: aurora_node would see a live simulator that
        finishes nothing. The chunks out are run again on fresh workers.
        """
        if not self.running or self.simulator.workers < 2:
            return
        now = time.monotonic()
        oldest = min(started for _, started, _, _ in self.running)
        limit = self.stall_limit_s()
        if now - oldest <= limit:
            return
        chunks = self.running
        self.running = []
        episodes = sum(len(ids) for ids, _, _, _ in chunks)
        self.get_logger().warning(
            f'the simulator workers stopped answering: a chunk has run {now - oldest:.0f} s '
            f'(limit {limit:.0f} s); restarting the {self.simulator.workers} workers and '
            f'running the {episodes} episode(s) they held again')
        self.simulator.restart_workers()
        self.restarts += 1
        for episode_ids, _, _, (controllers, distractions) in chunks:
            self._start(episode_ids, controllers, distractions)

    def publish_finished(self):
        """Publish the observations and ground truth of every finished chunk."""
        while self.running and any(chunk.ready() for _, _, chunk, _ in self.running):
            index = next(i for i, (_, _, chunk, _) in enumerate(self.running) if chunk.ready())
            episode_ids, started, chunk, _ = self.running.pop(index)
            self.publish(episode_ids, chunk.episodes())
            self.chunk_times.append(time.monotonic() - started)
            self.request_work(force=True)
            self.get_logger().debug(f'published a chunk of {len(episode_ids)} episodes '
                                    f'({chunk.cpu_s:.3f} s of simulation)')

    def publish(self, episode_ids, episodes):
        """
        Publish each episode's observation, and the chunk's ground truth and distractions.

        Ground truth and the distractions applied go out as one message per
        chunk each. A clean re-evaluation (``clean_targets``) only needs its
        ground truth.
        """
        camera, table = self.params['camera_frame'], self.params['table_frame']
        encoding = self.params['observation_encoding']
        truths, applied = [], []
        for episode_id, episode in zip(episode_ids, episodes):
            truth = episode.ground_truth
            if episode_id in self.clean:
                self.clean.discard(episode_id)
            else:
                self.observations.publish(convert.observation_to_image_bytes(
                    episode.observation, episode_id, camera, encoding))
                applied.append((episode_id, truth.distraction))
            truths.append((episode_id, truth))
            self.in_flight.discard(episode_id)
            self.done[episode_id] = None
        self.truths.publish(convert.ground_truths_to_cloud_bytes(truths, table))
        if applied:
            self.applied.publish(convert.distractions_to_message_bytes(applied, table,
                                                                       self.identity))
        while len(self.done) > REMEMBERED_EPISODES:
            self.done.popitem(last=False)

    def close(self):
        """Stop the Simulator's workers."""
        self.simulator.close()


def main(args=None):
    """Run the node until SIGINT / SIGTERM."""
    stop, executor = runtime.start(args)
    node = runtime.create_or_refuse(SimulatorNode, stop)
    executor.add_node(node)
    try:
        node.settle(executor)
        subscriptions = [node.distraction_sub, node.command_sub, node.clean_sub]
        while not stop:
            if runtime.drain(subscriptions):
                # Work arrived while a chunk ran: the burst is in, so no
                # waiting for it; one non-blocking spin serves the rest.
                executor.spin_once(timeout_sec=0)
            else:
                runtime.spin_slice(executor, subscriptions, timeout_s=runtime.SERVE_SLICE_S)
            node.step()
    finally:
        node.close()
        runtime.finish(node, executor)
    return 0


if __name__ == '__main__':
    sys.exit(main())
