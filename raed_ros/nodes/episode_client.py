"""
The AURORA node's side of the episode topics: send a batch, gather its results.

:class:`EpisodeClient` publishes one JointState per controller and collects, by
episode id, each episode's observation Image and the ground-truth PointCloud2
and applied distractions (a chunk's worth per message each), decoding each
result as it arrives; a clean re-evaluation only gets ground truth back. Messages travel
serialized (:mod:`raed_ros.nodes.wire`). A result for an episode not
outstanding, or a second result for one, is logged and dropped. Episodes
still missing after ``result_timeout_s`` are sent again (up to
``max_resends`` times); what never comes back is reported missing, and AURORA
carries on without it.
"""

import dataclasses

from diagnostic_msgs.msg import DiagnosticArray
from raed_ros.nodes import convert, qos, runtime, topics
from sensor_msgs.msg import Image, JointState, PointCloud2

# Episode ids of distraction-free re-evaluations start here, far above any id
# AURORA gives out (15000 iterations x 256 = 3.84e6) and below the stamp limit.
CLEAN_EPISODE_IDS = 10 ** 15


class StopRequested(Exception):
    """A stop request arrived while episodes were out; the caller checkpoints and exits."""


class EpisodeClient:
    """Runs batches of episodes through the graph from inside a node."""

    def __init__(self, node, executor, stop, params):
        """Create the command publisher and result subscriptions on ``node``."""
        from raed_ros.cell import Distraction, GroundTruth
        self.node = node
        self.executor = executor
        self.stop = stop
        self.params = params
        self._ground_truth_cls, self._distraction_cls = GroundTruth, Distraction
        self.commands = node.create_publisher(JointState, topics.CONTROLLER_TARGETS,
                                              qos.EPISODE)
        self.clean_commands = node.create_publisher(JointState, topics.CLEAN_TARGETS,
                                                    qos.EPISODE)
        self._next_clean_id = CLEAN_EPISODE_IDS
        image_qos = qos.observation_qos(params['observation_reliability'])
        self.images = node.create_subscription(Image, topics.OBSERVATION, self.on_image,
                                               image_qos, raw=True)
        self.truths = node.create_subscription(PointCloud2, topics.GROUND_TRUTH, self.on_truth,
                                               qos.EPISODE, raw=True)
        self.applied = node.create_subscription(DiagnosticArray, topics.APPLIED_DISTRACTION,
                                                self.on_applied, qos.EPISODE, raw=True)
        self.subscriptions = (self.images, self.truths, self.applied)
        self._expect(())

    def _expect(self, episode_ids, clean=False):
        """Start collecting the results of ``episode_ids`` (only ground truth when ``clean``)."""
        self.outstanding = set(episode_ids)
        self.completed = set()
        self.observations, self.ground_truths, self.distractions = {}, {}, {}
        self.required = ((self.ground_truths,) if clean else
                         (self.observations, self.ground_truths, self.distractions))

    def wait_for_graph(self):
        """Wait (bounded by ``graph_wait_s``) until simulator and peers are matched."""
        def matched():
            return (self.commands.get_subscription_count()
                    >= self.params['expected_command_subscribers']
                    and self.clean_commands.get_subscription_count() > 0
                    and self.images.get_publisher_count() > 0
                    and self.truths.get_publisher_count() > 0
                    and self.applied.get_publisher_count() > 0)
        return runtime.spin_until(self.executor, matched, self.stop,
                                  self.params['graph_wait_s'])

    def on_image(self, msg):
        """Keep the observation of an outstanding episode; drop anything else."""
        try:
            episode_id, observation = convert.image_to_observation(msg)
        except ValueError as error:
            self.node.get_logger().warning(f'dropped observation: {error}')
            return
        self._keep('observation', self.observations, episode_id, observation)

    def on_truth(self, msg):
        """Keep the ground truths of outstanding episodes (a chunk's worth); drop the rest."""
        try:
            truths = convert.cloud_to_ground_truths(msg, self._ground_truth_cls)
        except ValueError as error:
            self.node.get_logger().warning(f'dropped ground truth: {error}')
            return
        for episode_id, truth in truths:
            self._keep('ground truth', self.ground_truths, episode_id, truth)

    def on_applied(self, msg):
        """Keep the distractions outstanding episodes ran with; drop anything else."""
        try:
            verdicts = convert.message_to_distractions(msg, self._distraction_cls)
        except ValueError as error:
            self.node.get_logger().warning(f'dropped applied distraction: {error}')
            return
        for episode_id, distraction in verdicts:
            self._keep('applied distraction', self.distractions, episode_id, distraction)

    def _keep(self, what, received, episode_id, value):
        """Store one result of an outstanding episode; log and drop an unknown or second one."""
        if episode_id not in self.outstanding:
            reason = f'unknown episode id {episode_id} (not outstanding)'
        elif episode_id in received:
            reason = f'duplicate result for episode id {episode_id}'
        else:
            received[episode_id] = value
            if self._has_result(episode_id):
                self.completed.add(episode_id)
            return
        self.node.get_logger().warning(f'dropped {what}: {reason}')

    def _has_result(self, episode_id):
        return all(episode_id in received for received in self.required)

    def _complete(self):
        return len(self.completed) == len(self.outstanding)

    def evaluate(self, episode_ids, controllers, clean=False):
        """
        Run the episodes through the graph; return ``(ids, observations, truths)``.

        Only complete results are returned, in the order of ``episode_ids``; a
        stop request returns what has arrived. ``clean``: send them on
        ``clean_targets`` (run distraction-free); only their ground truth comes
        back (observations None).
        """
        publisher = self.clean_commands if clean else self.commands
        stop = self.stop
        episode_ids = [int(e) for e in episode_ids]
        self._expect(episode_ids, clean)
        todo = list(zip(episode_ids, controllers))
        for attempt in range(self.params['max_resends'] + 1):
            for episode_id, controller in todo:
                publisher.publish(convert.controller_to_joint_state_bytes(controller, episode_id))
            self.node.get_logger().debug(f'sent {len(todo)} targets')
            if runtime.spin_until(self.executor, self._complete, stop,
                                  self.params['result_timeout_s'], self.subscriptions) or stop:
                break
            todo = [(e, c) for e, c in todo if not self._has_result(e)]
            self.node.get_logger().warning(
                f'{len(todo)} episode(s) without results after '
                f'{self.params["result_timeout_s"]} s (attempt {attempt + 1})'
                + ('; sending them again' if attempt < self.params['max_resends'] else ''))
        done = [e for e in episode_ids if self._has_result(e)]
        self.node.get_logger().debug(f'{len(done)} results in')
        result = (done, [self.observations.get(e) for e in done],
                  [dataclasses.replace(self.ground_truths[e],
                                       distraction=self.distractions.get(e))
                   for e in done])
        self._expect(())
        return result

    def clean_evaluate(self, controllers):
        """
        Return the ground truths of ``controllers`` run without distraction.

        The run recorder's ``clean_evaluator`` (the metrics' distraction-free
        re-evaluation): the episodes go to the simulator on ``clean_targets``
        under ids from ``CLEAN_EPISODE_IDS`` on, apart from AURORA's ids.
        """
        ids = range(self._next_clean_id, self._next_clean_id + len(controllers))
        self._next_clean_id += len(controllers)
        done, _, truths = self.evaluate(ids, controllers, clean=True)
        if self.stop:
            # The metrics need every episode; a stop leaves them for the resumed run.
            raise StopRequested('stop requested during the clean re-evaluation')
        if len(done) != len(controllers):
            raise RuntimeError(f'clean re-evaluation: {len(controllers) - len(done)} of '
                               f'{len(controllers)} episodes never came back')
        return truths
