"""
simulator_node: runs the robot cell for every controller target it receives.

Commands are gathered into batches (a burst of targets followed by a short
quiet spell, ``batch_idle_s``) and run together on
:class:`raed_ros.cell.Simulator`, which spreads them over the cores; batching
never changes an episode's outcome. Each episode runs with the distraction the
distraction node announced for it. Without a distraction node (none appears
within ``distraction_wait_s``) the cell runs distraction-free and says so once.
"""

import collections
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from raed_ros.nodes import convert, qos, runtime, topics
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState, PointCloud2

NODE_PARAMETERS = {
    'camera_frame': 'camera',          # frame_id of the observation images
    'table_frame': 'table',            # frame_id of the ground truth (table coordinates)
    'observation_encoding': '32FC1',   # or mono8 (8-bit, lossy)
    'workers': 0,                      # Simulator worker processes; 0 = one per core
    # A batch runs when aurora.batch_size episodes are ready, or when no target or
    # verdict came for this long (smaller batches), or when it holds max_batch.
    # A burst's messages arrive well under 1 ms apart; every partial batch (the
    # metrics' re-evaluation ends with one) waits this long, so keep it short.
    'batch_idle_s': 0.05,
    'max_batch': 1024,
    # How long to look for a distraction node at start-up before running
    # distraction-free, and how long an episode waits for its verdict.
    'distraction_wait_s': 5.0,
    'distraction_timeout_s': 10.0,
}
# Episode ids remembered to reject duplicates (a few full batches).
REMEMBERED_EPISODES = 100_000


class SimulatorNode(Node):
    """Turns controller targets into observations and ground truth."""

    def __init__(self, stop):
        """Declare parameters, start the Simulator and settle the distraction source."""
        super().__init__('simulator_node')
        from raed_ros.cell import Distraction, scenario_spec, Simulator
        self.run = runtime.declare_run_parameters(self, sections=('cell', 'aurora'))
        self.params = runtime.declare_node_parameters(self, NODE_PARAMETERS)
        runtime.warn_undeclared(self)
        if self.params['observation_encoding'] not in convert.OBSERVATION_ENCODINGS:
            raise ValueError(f'observation_encoding: expected one of '
                             f'{convert.OBSERVATION_ENCODINGS}')
        self.stop = stop
        self.spec = scenario_spec(self.run.scenario)
        self._distraction_cls = Distraction
        workers = self.params['workers'] or None
        self.simulator = Simulator(self.run.scenario, config=self.run.cell, workers=workers)
        self.pending = {}          # episode id -> (controller, arrival time)
        self.verdicts = {}         # episode id -> Distraction | None
        self.done = collections.OrderedDict()
        self.last_arrival = 0.0
        self.free_logged = False
        self.observations = self.create_publisher(Image, topics.OBSERVATION, qos.EPISODE)
        self.truths = self.create_publisher(PointCloud2, topics.GROUND_TRUTH, qos.EPISODE)
        self.applied = self.create_publisher(DiagnosticArray, topics.APPLIED_DISTRACTION,
                                             qos.EPISODE)
        self.distraction_sub = self.create_subscription(
            DiagnosticArray, topics.DISTRACTIONS, self.on_distraction, qos.EPISODE)
        self.command_sub = None

    def settle(self, executor):
        """Wait (bounded) for a distraction node, then start taking commands."""
        found = runtime.spin_until(
            executor, lambda: self.distraction_sub.get_publisher_count() > 0, self.stop,
            self.params['distraction_wait_s'])
        if found:
            self.get_logger().info('distraction node found')
        self.command_sub = self.create_subscription(
            JointState, topics.CONTROLLER_TARGETS, self.on_command, qos.EPISODE)
        self.clean_sub = self.create_subscription(
            JointState, topics.CLEAN_TARGETS, self.on_clean_command, qos.EPISODE)
        self.get_logger().info(f'ready: {self.run.scenario}, {self.spec.controller_dim} '
                               f'joint targets per episode')

    def on_command(self, msg):
        """Queue a valid controller target; log and drop a bad one."""
        try:
            episode_id, controller = convert.joint_state_to_controller(
                msg, self.spec.controller_dim)
            if episode_id in self.pending or episode_id in self.done:
                raise ValueError(f'duplicate episode id {episode_id}')
        except ValueError as error:
            self.get_logger().warning(f'dropped controller target: {error}')
            return
        self.last_arrival = time.monotonic()
        if not self.pending:
            self.get_logger().debug('first target of a batch')
        self.pending[episode_id] = (controller, self.last_arrival)

    def on_clean_command(self, msg):
        """Queue a target to run distraction-free (the metrics' re-evaluation)."""
        before = len(self.pending)
        self.on_command(msg)
        if len(self.pending) > before:
            self.verdicts[next(reversed(self.pending))] = None

    def on_distraction(self, msg):
        """Remember an episode's distraction verdict."""
        try:
            episode_id, distraction = convert.message_to_distraction(
                msg, self._distraction_cls)
        except ValueError as error:
            self.get_logger().warning(f'dropped distraction: {error}')
            return
        if episode_id not in self.done:
            self.verdicts[episode_id] = distraction
            self.last_arrival = time.monotonic()

    def ready_batch(self):
        """
        Return the episode ids to run now (their verdict is known or not needed).

        A batch runs as soon as an AURORA batch (``aurora.batch_size``
        episodes) is ready, or once targets and verdicts stop arriving for
        ``batch_idle_s`` (a smaller batch: the last one, re-evaluations), or
        at ``max_batch``.
        """
        now = time.monotonic()
        quiet = now - self.last_arrival >= self.params['batch_idle_s']
        full = min(self.run.aurora.batch_size, self.params['max_batch'])
        if not quiet and len(self.pending) < full:
            return []
        with_distractions = self.distraction_sub.get_publisher_count() > 0
        if not with_distractions and not self.free_logged:
            self.get_logger().info('no distraction node: running distraction-free')
            self.free_logged = True
        ready = []
        for episode_id, (_, arrival) in self.pending.items():
            if episode_id in self.verdicts or not with_distractions:
                ready.append(episode_id)
            elif now - arrival > self.params['distraction_timeout_s']:
                self.get_logger().warning(f'episode {episode_id}: no distraction verdict '
                                          f'after {self.params["distraction_timeout_s"]} s, '
                                          'running it distraction-free')
                self.verdicts[episode_id] = None
                ready.append(episode_id)
        if not quiet and len(ready) < full:
            return []
        return ready[:self.params['max_batch']]

    def run_batch(self, episode_ids):
        """Evaluate the episodes and publish their observations and ground truth."""
        controllers = np.array([self.pending[e][0] for e in episode_ids])
        distractions = [self.verdicts.get(e) for e in episode_ids]
        self.get_logger().debug(f'running {len(episode_ids)} episodes')
        tick = time.perf_counter()
        episodes = self.simulator.evaluate(controllers, distractions)
        sim_s = time.perf_counter() - tick
        for episode_id, episode in zip(episode_ids, episodes):
            self.observations.publish(convert.observation_to_image(
                episode.observation, episode_id, self.params['camera_frame'],
                self.params['observation_encoding']))
            self.truths.publish(convert.ground_truth_to_cloud(
                episode.ground_truth, episode_id, self.params['table_frame']))
            self.applied.publish(convert.distraction_to_message(
                episode.ground_truth.distraction, episode_id, self.params['table_frame']))
            del self.pending[episode_id]
            self.verdicts.pop(episode_id, None)
            self.done[episode_id] = None
        while len(self.done) > REMEMBERED_EPISODES:
            self.done.popitem(last=False)
        self.get_logger().debug(f'ran {len(episode_ids)} episodes: simulation {sim_s:.3f} s, '
                                f'publishing {time.perf_counter() - tick - sim_s:.3f} s')

    def close(self):
        """Stop the Simulator's workers."""
        self.simulator.close()


def main(args=None):
    """Run the node until SIGINT / SIGTERM."""
    stop, executor = runtime.start(args)
    node = SimulatorNode(stop)
    executor.add_node(node)
    try:
        node.settle(executor)
        subscriptions = [node.command_sub, node.clean_sub, node.distraction_sub]
        while not stop:
            runtime.spin_slice(executor, subscriptions, node.params['batch_idle_s'] / 2)
            if node.pending:
                batch = node.ready_batch()
                if batch:
                    node.run_batch(batch)
    finally:
        node.close()
        runtime.finish(node, executor)
    return 0


if __name__ == '__main__':
    sys.exit(main())
