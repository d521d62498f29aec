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
carries on without it. An episode a real cell reports failed on
``episode_status`` (diagnostic_msgs/DiagnosticArray, level ERROR, the id in a
value ``episode``; see episode_bridge_node) is re-sent at once, within the
same ``max_resends``, unless the cell says ``retry`` false (a refusal that
depends on the controller alone): that one is told without a result at once.

A real cell's ``cell_state`` (latched) says how many of the episodes it holds
and at what pace it works: while it holds some, its batch's timeout does not
run, so an episode queued in the bridge is not sent again just because the
batch takes longer than planned; once it holds none, what is missing is sent
again after ``result_timeout_s``. A cell that says ``halted`` ends the batch:
:class:`CellHalted`, and aurora_node stops the run with its checkpoint.

Without a simulator's extras (``ground_truth: false``, ``clean_metrics:
false``) only what the cell publishes is waited for: observations (and the
camera's ground truth when there is one); episodes without ground truth are
told with a placeholder that the metrics never read (aurora_node leaves them
empty). While a batch is out, a progress line every ``progress_every_s`` gives
episodes done / batch and an ETA.

When simulators announce themselves on ``work_requests`` (simulator_node
does; a real cell's bridge does not), the batch is pulled instead of
broadcast (:mod:`raed_ros.nodes.work_pool`): each command goes to one
simulator by name (its JointState frame_id), as much as each asks for, so N
simulators share a batch and every episode runs once. A lost simulator's
episodes are re-sent to the others after its deadline (``lost_factor`` x its
median chunk time or its measured wait, at least ``lost_floor_s``), not after
``result_timeout_s``; so are the episodes a simulator that still asks for work
holds past that deadline, and after ``max_misses`` such misses in a row it is
dropped for the run. With no simulator left the node waits, saying so every
``LONELY_LOG_S``, and goes on when one (re)appears; when every simulator it
knew was dropped and none comes within ``no_simulator_timeout_s``,
:class:`NoSimulatorLeft` ends the run (aurora_node keeps its checkpoint).

Every episode id on the wire carries this run's tag (:mod:`raed_ros.run_identity`):
results of another run sharing the domain are ignored, and said once per run,
with the simulators that serve it; a simulator that announces another run is
not sent work (one that took this run's episodes and then turned to another
run is lost, its episodes go to the others).
"""

import collections
import dataclasses
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from raed_ros import run_identity
from raed_ros.contract import topics
from raed_ros.nodes import busy_drain, convert, droplog, qos, runtime, work_pool
from sensor_msgs.msg import Image, JointState, PointCloud2

# Local ids of distraction-free re-evaluations start here (apart from AURORA's).
CLEAN_EPISODE_IDS = run_identity.CLEAN_EPISODE_IDS


# How long after the graph is matched to look for a simulator's work requests.
WORK_REQUEST_WAIT_S = 2.0
# With episodes to send and no simulator alive, a line this often.
LONELY_LOG_S = 10.0
# With every simulator dropped, the run stops after this long without a new one.
NO_SIMULATOR_TIMEOUT_S = 60.0


class _Progress:
    """Logs episodes done / batch and an ETA every ``every_s`` seconds while a batch is out."""

    def __init__(self, logger, total, every_s):
        self.logger, self.total, self.every_s = logger, total, every_s
        self.started = self.last = time.monotonic()

    def update(self, done, waiting_for=None):
        """Log the line when due; ``waiting_for()`` says who holds the episodes not done."""
        now = time.monotonic()
        if not self.every_s or now - self.last < self.every_s or done >= self.total:
            return
        self.last = now
        elapsed = now - self.started
        eta = (f'ETA {_clock(elapsed / done * (self.total - done))}' if done
               else 'ETA unknown (no episode done yet)')
        holders = f'; waiting for {waiting_for()}' if waiting_for else ''
        self.logger.info(f'episodes {done}/{self.total} done in {_clock(elapsed)}, {eta}'
                         f'{holders}')


def _clock(seconds):
    seconds = int(seconds)
    return f'{seconds // 3600}h{seconds // 60 % 60:02d}m{seconds % 60:02d}s'


def _kind(distraction):
    return 'no distraction' if distraction is None else f'a {distraction.kind} distraction'


# Results that ran with another distraction than the run's own draw, over the run,
# after which it stops: a few are a race with a stray publisher, this many a fault.
INCONSISTENT_LIMIT = 16


class InconsistentResults(RuntimeError):
    """Too many results disagree with the run's own distraction draw; the run stops."""


class NoSimulatorLeft(RuntimeError):
    """Every simulator was dropped for not finishing its episodes, and none came; the run stops."""


class CellHalted(RuntimeError):
    """The real cell stopped commanding its arm (a persistent fault); the run stops."""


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
        # Bounded queues (qos.RESULTS), raw bytes measured before they are decoded.
        batch = params.get('batch_size', 0)
        image_qos = qos.observation_qos(params['observation_reliability'], batch)
        self.max_truth_points = convert.max_ground_truth_points(params.get('trajectory_samples'))
        self.images = node.create_subscription(Image, topics.OBSERVATION, self.on_image,
                                               image_qos, raw=True)
        self.truths = node.create_subscription(PointCloud2, topics.GROUND_TRUTH, self.on_truth,
                                               qos.inbound(qos.EPISODE, batch), raw=True)
        self.applied = node.create_subscription(DiagnosticArray, topics.APPLIED_DISTRACTION,
                                                self.on_applied, qos.inbound(qos.EPISODE, batch),
                                                raw=True)
        self.status = node.create_subscription(
            DiagnosticArray, topics.EPISODE_STATUS,
            self._checked(topics.EPISODE_STATUS, 'episode_status', self.on_status),
            qos.inbound(qos.EPISODE, batch), raw=True)
        self.work_requests = node.create_subscription(
            DiagnosticArray, topics.WORK_REQUESTS,
            self._checked(topics.WORK_REQUESTS, 'work request', self.on_work_request),
            qos.inbound(qos.EPISODE, batch), raw=True)
        self.cell_states = node.create_subscription(
            DiagnosticArray, topics.CELL_STATE,
            self._checked(topics.CELL_STATE, 'cell_state', self.on_cell_state), qos.LATCHED,
            raw=True)
        self.cell_state = None     # (wall clock, values, message, node) of a real cell
        self.pool = work_pool.WorkPool(params.get('lost_floor_s', 5.0),
                                       params.get('lost_factor', 10.0),
                                       max_misses=params.get('max_misses', work_pool.MAX_MISSES))
        self.drops = droplog.DropLog(node.get_logger())   # rate-limited, with counts
        # Takes the queues while the node trains or records (aurora_node starts it).
        self.busy_drain = busy_drain.BusyDrain(
            (self.images, self.truths, self.applied, self.status, self.work_requests,
             self.cell_states), node.get_logger(), self.drops.flush)
        self.pull = False          # True once simulators announce: commands are addressed
        self.losses = []           # (simulator, episodes) lost since the last look
        self.subscriptions = (self.images, self.truths, self.applied)
        self.failed = {}          # episode id -> reason, reported by the cell, not yet re-sent
        self.tag = int(params.get('run_tag', run_identity.UNTAGGED))
        self.foreign = collections.Counter()   # tag of another run -> messages ignored
        # local id -> the distraction this run draws for it (aurora_node sets it);
        # None: no check (no distraction node in the graph).
        self.expected_distraction = None
        self.inconsistent = collections.Counter()   # simulator -> results off the draw
        self.foreign_simulators = {}   # tag -> simulator identities that serve that run
        self._expect(())

    @property
    def with_ground_truth(self):
        """Return True when the cell publishes ground truth (a simulator, or a camera)."""
        return self.params.get('ground_truth', True)

    @property
    def with_clean(self):
        """Return True when the cell re-runs clean_targets and names its applied distractions."""
        return self.params.get('clean_metrics', True)

    def result_timeout_s(self, episodes):
        """
        Return how long to wait for a batch of ``episodes`` before re-sending.

        With ``episode_time_s`` (a real cell's seconds per episode, reset
        included, one episode at a time) the wait grows with the batch:
        twice the batch's expected time, and never less than ``result_timeout_s``.
        """
        per_episode = self.params.get('episode_time_s', 0.0)
        return max(self.params['result_timeout_s'], 2.0 * episodes * per_episode)

    def placeholder_truth(self):
        """Return the ground truth told for an episode of a cell without any (never measured)."""
        import numpy as np
        objects = 2 if self.params.get('scenario') == 'object_arrangement' else 1
        samples = self.params.get('trajectory_samples', 0)
        return self._ground_truth_cls(
            final_positions=np.zeros((objects, 2)), moved=np.zeros(objects, dtype=bool),
            trajectory=np.zeros((samples, 2)) if objects == 1 else None, distraction=None)

    def _resend_failed(self, publisher, controllers, sends):
        """Re-send each episode the cell reported failed, or give up on it after max_resends."""
        for episode_id, reason in list(self.failed.items()):
            del self.failed[episode_id]
            if self._has_result(episode_id) or episode_id in self.gave_up:
                continue
            if sends[episode_id] > self.params['max_resends']:
                self.gave_up.add(episode_id)
                self.node.get_logger().warning(
                    f'episode {episode_id} failed {sends[episode_id]} time(s) ({reason}); '
                    'telling AURORA without it')
                continue
            self.node.get_logger().info(f'episode {episode_id} failed ({reason}); sending it '
                                        'again')
            publisher.publish(convert.controller_to_joint_state_bytes(
                controllers[episode_id], self.wire_id(episode_id)))
            sends[episode_id] += 1

    def _expect(self, episode_ids, clean=False):
        """Start collecting the results of ``episode_ids`` (only ground truth when ``clean``)."""
        self.outstanding = set(episode_ids)
        self.completed = set()
        self.gave_up = set()
        self.observations, self.ground_truths, self.distractions = {}, {}, {}
        self.required = ((self.ground_truths,) if clean else
                         (self.observations, self.ground_truths, self.distractions))
        if not clean:
            self.required = tuple(r for r, wanted in (
                (self.observations, True), (self.ground_truths, self.with_ground_truth),
                (self.distractions, self.with_clean)) if wanted)
        self.failed = {}

    def _checked(self, topic, what, callback):
        """Return a raw subscription's callback: bytes within ``topic``'s bounds, typed."""
        limits = convert.DIAGNOSTIC_LIMITS[topic]

        def take(data):
            try:
                msg = convert.diagnostics(data, limits)
            except ValueError as error:
                self.drops.drop(what, error)
                return
            callback(msg)
        return take

    @busy_drain.exclusive
    def wait_for_graph(self):
        """Wait (bounded by ``graph_wait_s``) until simulator and peers are matched."""
        def matched():
            return (self.commands.get_subscription_count()
                    >= self.params['expected_command_subscribers']
                    and self.images.get_publisher_count() > 0
                    and (not self.with_ground_truth or self.truths.get_publisher_count() > 0)
                    and (not self.with_clean
                         or (self.clean_commands.get_subscription_count() > 0
                             and self.applied.get_publisher_count() > 0)))
        if not runtime.spin_until(self.executor, matched, self.stop,
                                  self.params['graph_wait_s']):
            return False
        # A simulator's endpoints are discovered together: its work requests
        # follow its results' publishers within moments, a bridge has none.
        runtime.spin_until(self.executor,
                           lambda: self.pool.simulators
                           or self.work_requests.get_publisher_count() > 0,
                           self.stop, WORK_REQUEST_WAIT_S)
        self.pull = bool(self.pool.simulators) or self.work_requests.get_publisher_count() > 0
        if self.pull:
            self.node.get_logger().info('simulators pull work (work_requests): each episode '
                                        'goes to one simulator')
        return True

    def on_work_request(self, msg):
        """Record a simulator's work request (its heartbeat); note a respawned one as lost."""
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            try:
                if not status.name or len(status.name) > work_pool.MAX_IDENTITY:
                    raise ValueError(f'a name of 1-{work_pool.MAX_IDENTITY} characters is '
                                     'required')
                taken, capacity, chunk_size, chunk_s = work_pool.clamp_request(
                    int(values['taken']), int(values['capacity']),
                    int(values.get('chunk_size', 1)), float(values.get('chunk_s', 0.0)))
                waiting = work_pool.clamp_waiting(int(values.get('waiting') or 0))
            except (KeyError, ValueError) as error:
                self.drops.drop('work request', f'{status.name[:64]!r}: {error!r}')
                continue
            tag = self._announced_tag(values, status.name)
            if tag is None:
                continue
            if tag not in (run_identity.UNTAGGED, self.tag):
                self._foreign_simulator(tag, status.name)
                continue
            known = status.name in self.pool.simulators
            self.losses += self.pool.announce(status.name, status.hardware_id, taken, capacity,
                                              chunk_size, chunk_s, waiting)
            if status.name not in self.pool.simulators:
                self.drops.drop('work request', f'{status.name[:64]!r}: already '
                                f'{len(self.pool.simulators)} simulators known (the most)')
            elif not known:
                self.drops.say('new simulator', f'simulator {status.name} asks for work '
                               f'({capacity} episodes)')

    def wire_id(self, episode_id):
        """Return the id ``episode_id`` (local) travels under: tagged with this run."""
        return run_identity.tag_id(self.tag, episode_id)

    def _local(self, wire_id):
        """Return the local id of a result's ``wire_id``, or None if another run's."""
        tag, local = run_identity.split_id(wire_id)
        if tag == self.tag:
            return local
        self._foreign_message(tag)
        return None

    def _foreign_message(self, tag):
        """Count a message of another run; say once that it shares the domain."""
        self.foreign[tag] += 1
        if self.foreign[tag] == 1:
            simulators = sorted(self.foreign_simulators.get(tag, ())) or ['none announced yet']
            self.node.get_logger().warning(
                f'another run ({run_identity.describe_tag(tag)}) shares this ROS domain: its '
                f'messages are ignored (this run: {run_identity.describe_tag(self.tag)}); '
                f'its simulators: {", ".join(simulators)}. Give each run its own '
                'ROS_DOMAIN_ID to keep their traffic apart')

    def _announced_tag(self, values, name):
        """Return the run tag a work request announces (0: any run), None if unreadable."""
        text = values.get('run_tag', '')
        try:
            return int(text, 16) if text else run_identity.UNTAGGED
        except ValueError:
            self.drops.drop('work request', f'{name[:64]!r}: run_tag {text[:64]!r} is not hex')
            return None

    def _foreign_simulator(self, tag, identity):
        """Send no work to a simulator of another run; lose it if it held ours."""
        served = self.foreign_simulators.setdefault(tag, set())
        if identity not in served:
            served.add(identity)
            self.node.get_logger().warning(
                f'simulator {identity} serves another run ({run_identity.describe_tag(tag)}) '
                'on this ROS domain: it gets no work from this run')
        simulator = self.pool.simulators.get(identity)
        if simulator is not None and not simulator.lost:
            self.losses.append(self.pool.lose(simulator))

    def on_image(self, msg):
        """Keep the observation of an outstanding episode; drop anything else."""
        try:
            episode_id, observation = convert.image_to_observation(msg)
        except ValueError as error:
            self.drops.drop('observation', error)
            return
        self._keep('observation', self.observations, episode_id, observation)

    def on_truth(self, msg):
        """Keep the ground truths of outstanding episodes (a chunk's worth); drop the rest."""
        try:
            truths = convert.cloud_to_ground_truths(msg, self._ground_truth_cls,
                                                    self.max_truth_points)
        except ValueError as error:
            self.drops.drop('ground truth', error)
            return
        for episode_id, truth in truths:
            self._keep('ground truth', self.ground_truths, episode_id, truth)

    def on_applied(self, msg):
        """
        Keep the distractions outstanding episodes ran with; drop anything else.

        Each is checked against this run's own draw (``expected_distraction``):
        an episode that ran with another distraction (a second verdict publisher
        on the domain, a simulator of other settings) is no sample of this
        experiment. Its results are dropped and AURORA is told without it (a
        simulator runs an episode id once, so it is not re-run); the first such
        result of each simulator is logged, and past ``INCONSISTENT_LIMIT`` the
        run stops (:class:`InconsistentResults`), naming the simulators.
        """
        try:
            source, verdicts = convert.message_to_sourced_distractions(
                msg, self._distraction_cls)
        except ValueError as error:
            self.drops.drop('applied distraction', error)
            return
        for episode_id, distraction in verdicts:
            local = self._local(episode_id)
            if local is None:
                continue
            if self.expected_distraction is not None and local in self.outstanding \
                    and local not in self.completed and local not in self.gave_up:
                expected = self.expected_distraction(local)
                if distraction != expected:
                    self._inconsistent(local, source or 'an unnamed publisher', distraction,
                                       expected)
                    continue
            self._store('applied distraction', self.distractions, local, distraction)

    def _inconsistent(self, episode_id, source, applied, expected):
        """Drop an episode that ran with another distraction than this run draws."""
        self.inconsistent[source] += 1
        self.observations.pop(episode_id, None)
        self.ground_truths.pop(episode_id, None)
        self.gave_up.add(episode_id)
        self.pool.finished(episode_id)
        if self.inconsistent[source] == 1:
            self.node.get_logger().warning(
                f'{source} ran episode {episode_id} with {_kind(applied)} where this run '
                f'draws {_kind(expected)}: its results are dropped and AURORA is told '
                'without it (is a second node publishing on distractions?)')
        total = sum(self.inconsistent.values())
        if total >= INCONSISTENT_LIMIT:
            raise InconsistentResults(
                f'{total} results ran with other distractions than this run draws ('
                + ', '.join(f'{name}: {n}' for name, n in sorted(self.inconsistent.items()))
                + '); the run stops: another node publishes distraction verdicts, or a '
                'simulator runs other settings')

    def on_status(self, msg):
        """Note the episodes a cell reports failed (re-sent by :meth:`evaluate`, or given up)."""
        for status in msg.status:
            if status.level != status.ERROR:
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:
                episode_id = int(values.get('episode', ''))
            except ValueError:
                self.drops.drop('episode_status', f'no episode id: {status.message[:200]!r}')
                continue
            episode_id = self._local(episode_id)
            if episode_id not in self.outstanding or episode_id in self.completed:
                continue
            if values.get('retry') == 'false':
                if episode_id not in self.gave_up:
                    self.gave_up.add(episode_id)
                    self.drops.say(f'final {status.message.split(":")[0]}',
                                   f'episode {episode_id}: {status.message[:300]}; the cell '
                                   'cannot run it: telling AURORA without it')
            else:
                self.failed[episode_id] = status.message

    def on_cell_state(self, msg):
        """Keep a real cell's latest state (held episodes, pace, halted)."""
        for status in msg.status[:1]:
            values = {kv.key: kv.value for kv in status.values}
            self.cell_state = (time.monotonic(), values, status.message, status.hardware_id)

    def cell_holds_work(self):
        """Return True while a real cell says, recently, that it holds episodes."""
        if self.cell_state is None:
            return False
        received, values, _, _ = self.cell_state
        try:
            period = float(values.get('period_s') or 2.0)
            held = int(values.get('held') or 0)
        except ValueError:
            return False
        return held > 0 and time.monotonic() - received <= 3.0 * period + 1.0

    def _cell_holders(self):
        """Return who holds a broadcast batch's missing episodes, for the progress line."""
        missing = len(self.outstanding) - len(self.completed) - len(self.gave_up)
        if self.cell_state is None:
            return f'{missing} episode(s) from whoever runs them (no cell_state heard)'
        received, values, message, name = self.cell_state
        return (f'{missing} episode(s) from {name or "the cell"} ({values.get("state")}, '
                f'holds {values.get("held")}; {message}; said {time.monotonic() - received:.0f} '
                's ago)')

    def check_cell(self):
        """Raise :class:`CellHalted` when the real cell said it halted."""
        if self.cell_state is not None and self.cell_state[1].get('state') == 'halted':
            _, _, message, name = self.cell_state
            raise CellHalted(f'{name or "the cell"} halted: {message}')

    def _keep(self, what, received, wire_id, value):
        """Store one result (by its wire id) unless it is another run's (counted, said once)."""
        episode_id = self._local(wire_id)
        if episode_id is not None:
            self._store(what, received, episode_id, value)

    def _store(self, what, received, episode_id, value):
        """Store one result of an outstanding episode; log and drop an unknown or second one."""
        if episode_id not in self.outstanding:
            reason = f'unknown episode id {episode_id} (not outstanding)'
        elif episode_id in received:
            reason = f'duplicate result for episode id {episode_id}'
        else:
            received[episode_id] = value
            if self._has_result(episode_id):
                self.completed.add(episode_id)
                self.pool.finished(episode_id)
            return
        self.drops.drop(what, reason)

    def _has_result(self, episode_id):
        return all(episode_id in received for received in self.required)

    def _settled(self):
        # Every outstanding episode has its results or was given up on; counted,
        # not scanned: this runs after every spin slice of a batch.
        return len(self.completed) + len(self.gave_up - self.completed) >= len(self.outstanding)

    @busy_drain.exclusive
    def evaluate(self, episode_ids, controllers, clean=False):
        """
        Run the episodes through the graph; return ``(ids, observations, truths)``.

        Only complete results are returned, in the order of ``episode_ids``; a
        stop request returns what has arrived. ``clean``: send them on
        ``clean_targets`` (run distraction-free); only their ground truth comes
        back (observations None).
        """
        publisher = self.clean_commands if clean else self.commands
        episode_ids = [int(e) for e in episode_ids]
        self._expect(episode_ids, clean)
        controllers = dict(zip(episode_ids, controllers))
        todo = list(controllers.items())
        sends = dict.fromkeys(episode_ids, 0)
        progress = _Progress(self.node.get_logger(), len(episode_ids),
                             self.params.get('progress_every_s', 0.0))
        if self.pull:
            self._pull(publisher, episode_ids, controllers, sends, progress)
        else:
            self._broadcast(publisher, episode_ids, controllers, todo, sends, progress)
        done = [e for e in episode_ids if self._has_result(e)]
        self.node.get_logger().debug(f'{len(done)} results in')
        result = (done, [self.observations.get(e) for e in done],
                  [dataclasses.replace(self.ground_truths.get(e) or self.placeholder_truth(),
                                       distraction=self.distractions.get(e))
                   for e in done])
        self._expect(())
        self.pool.clear()
        return result

    def _pull(self, publisher, episode_ids, controllers, sends, progress):
        """Hand the batch out to the simulators that ask, re-sending what a lost one held."""
        logger = self.node.get_logger()
        queue = list(episode_ids)
        lonely = [time.monotonic()]
        abandoned = [time.monotonic()]    # since when every simulator known is dropped
        shares = collections.Counter()    # episodes handed to each simulator (node name)

        def send(episode_id, simulator):
            publisher.publish(convert.controller_to_joint_state_bytes(
                controllers[episode_id], self.wire_id(episode_id), frame_id=simulator.identity))
            sends[episode_id] += 1

        def step():
            losses = self.losses + self.pool.check_lost()
            self.losses = []
            for simulator, episodes in losses:
                episodes = [e for e in episodes if e in controllers and not self._has_result(e)]
                silent = time.monotonic() - simulator.last_seen
                logger.warning(f'simulator {simulator.identity} lost (silent {silent:.1f} s, '
                               f'deadline {self.pool.deadline(simulator):.1f} s): re-sending '
                               f'its {len(episodes)} outstanding episode(s)')
                queue[:0] = [e for e in episodes if e not in queue]
            for simulator, episodes, dropped in self.pool.overdue():
                episodes = [e for e in episodes if e in controllers and not self._has_result(e)]
                deadline = self.pool.deadline(simulator)
                if dropped:
                    logger.warning(
                        f'simulator {simulator.identity} dropped for the run: it held episodes '
                        f'past its deadline ({deadline:.1f} s) {simulator.misses} times in a '
                        f'row without finishing any; its {len(episodes)} episode(s) go to the '
                        'others')
                    queue[:0] = [e for e in episodes if e not in queue]
                    continue
                others = [s for s in self.pool.live() if s is not simulator and s.credit()]
                why = (f'it waits for {simulator.waiting} distraction verdict(s)'
                       if simulator.waiting else
                       f'miss {simulator.misses} of {self.pool.max_misses}')
                logger.info(f'{len(episodes)} episode(s) out at {simulator.identity} for over '
                            f'{deadline:.1f} s ({why}): sending them '
                            + ('to whoever has room' if others else 'to it again'))
                if others:
                    queue[:0] = [e for e in episodes if e not in queue]
                else:
                    # Nobody else has room: the copies go to it (it ignores a copy of
                    # what it holds; the distraction node answers them).
                    for episode_id in episodes:
                        send(episode_id, simulator)
                        self.pool.sent(simulator, episode_id)
            for episode_id, simulator in self.pool.assign(queue):
                send(episode_id, simulator)
                shares[simulator.node] += 1
            now = time.monotonic()
            if not self.pool.live() and not self._settled():
                if now - lonely[0] >= LONELY_LOG_S:
                    lonely[0] = now
                    dropped = [s.identity for s in self.pool.simulators.values() if s.dropped]
                    said = f' ({", ".join(dropped)} dropped)' if dropped else ''
                    logger.warning(f'no simulator left{said}: waiting for one, {len(queue)} '
                                   f'episode(s) to send, {len(self.completed)} of '
                                   f'{len(episode_ids)} done (state kept)')
                if self.pool.all_dropped():
                    limit = self.params.get('no_simulator_timeout_s', NO_SIMULATOR_TIMEOUT_S)
                    if now - abandoned[0] > limit:
                        raise NoSimulatorLeft(
                            'every simulator was dropped for not finishing episodes ('
                            + ', '.join(sorted(self.pool.simulators)) + f') and none came in '
                            f'{limit:g} s')
                else:
                    abandoned[0] = now
            else:
                lonely[0] = abandoned[0] = now
            progress.update(len(self.completed), lambda: self._holders(queue))
            self.drops.flush()
            return self._settled()
        subscriptions = self.subscriptions + (self.work_requests,)
        while not runtime.spin_until(self.executor, step, self.stop, LONELY_LOG_S,
                                     subscriptions):
            if self.stop:
                return
        logger.info(f'{len(episode_ids)} episodes sent to: '
                    + ', '.join(f'{node} {count}' for node, count in sorted(shares.items())))

    def _holders(self, queue):
        """Return who holds the outstanding episodes: each simulator's count, the unsent."""
        held = [f'{s.identity} {len(s.out)}' + (' (lost)' if s.lost else '')
                for s in self.pool.simulators.values() if s.out]
        if queue:
            held.append(f'{len(queue)} not sent yet')
        return ', '.join(held) or 'the last results in transit'

    def _broadcast(self, publisher, episode_ids, controllers, todo, sends, progress):
        """Send every command to whoever listens; re-send what is missing after the timeout."""
        stop = self.stop
        timeout = self.result_timeout_s(len(episode_ids))
        for attempt in range(self.params['max_resends'] + 1):
            for episode_id, controller in todo:
                publisher.publish(convert.controller_to_joint_state_bytes(
                    controller, self.wire_id(episode_id)))
                sends[episode_id] += 1
            self.node.get_logger().debug(f'sent {len(todo)} targets')

            deadline = [time.monotonic() + timeout]

            def finished():
                self.drops.flush()
                self.check_cell()
                self._resend_failed(publisher, controllers, sends)
                progress.update(len(self.completed), self._cell_holders)
                if self.cell_holds_work():
                    # The cell works through what it holds: wait on its pace.
                    deadline[0] = max(deadline[0],
                                      time.monotonic() + self.params['result_timeout_s'])
                return self._settled() or time.monotonic() > deadline[0]
            subscriptions = self.subscriptions + (self.status, self.cell_states)
            if runtime.spin_until(self.executor, finished, stop, math.inf,
                                  subscriptions) and self._settled() or stop:
                break
            todo = [(e, c) for e, c in todo if not self._has_result(e) and e not in self.gave_up]
            self.node.get_logger().warning(
                f'{len(todo)} episode(s) without results after '
                f'{timeout:.0f} s (attempt {attempt + 1})'
                + ('; sending them again' if attempt < self.params['max_resends'] else ''))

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
