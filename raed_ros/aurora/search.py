"""
AURORA (Algorithm 1) as an ask / tell loop that does not know how episodes run.

``ask()`` returns the next batch of controllers with unique episode ids;
``tell()`` takes the observations (and ground truth) of those episodes, gives
them BDs with the representation, adds them to the collection, trains on
schedule (Algorithm 1 lines 9-14) and steers the threshold L. The in-process
runner and the ROS ``aurora_node`` both drive this class, so for one seed they
build the same collection.

Before the first training (iteration 10) the BDs come from the untrained
network, seeded by the run seed: the paper's Algorithm 1 calls generate_BD on
the initial controllers before any training, so it does the same.

The search depends on three objects it is given, and on no method name:
the representation (:class:`raed_ros.models.Representation`: fit, encode,
state_dict, load_state_dict), the container (:class:`~raed_ros.aurora.collection.Container`)
and the L control (:class:`~raed_ros.aurora.threshold.ThresholdControl`). Left
out, they are the paper's: the network of ``method``, the unstructured
:class:`~raed_ros.aurora.collection.Collection` and the lab's adaptive L.
"""

import dataclasses
import time
from typing import Optional

import numpy as np

from raed_ros import paper
from raed_ros.aurora import ground_truth as gt
from raed_ros.aurora import threshold as l_control
from raed_ros.aurora import variation
from raed_ros.aurora.collection import Collection
from raed_ros.models.protocol import missing_methods
from raed_ros.models.registry import LEARNERS
from raed_ros.search_config import AuroraConfig

CONTROLLER_DIMS = {'object_arrangement': paper.CONTROLLER_DIM_OBJECT_ARRANGEMENT,
                   'air_hockey': paper.CONTROLLER_DIM_AIR_HOCKEY}
STATE_FORMAT = 'raed_ros.aurora/1'
# Variation draws come from their own stream of the run seed, so they never
# share numbers with the distraction draws (seeded from (seed, episode id)).
VARIATION_STREAM = 0xA0404A


@dataclasses.dataclass
class Batch:
    """Controllers to evaluate: ``controllers[i]`` is episode ``episode_ids[i]``."""

    iteration: int
    episode_ids: np.ndarray
    controllers: np.ndarray


@dataclasses.dataclass
class TellReport:
    """What ``tell`` did with a batch of results."""

    iteration: int
    received: int
    added: int
    rejected: list            # [(episode_id, reason)] for every result not used
    missing: list             # episode ids asked for but never told
    trained: bool
    training: object          # the representation's fit report, or None
    rebuild_kept: Optional[int]  # members kept by a rebuild (training or container update)
    collection_size: int
    threshold: float
    network_s: float          # training + encoding
    search_s: float           # validation, adding, rebuild, L control

    @property
    def clean(self):
        """Return True when every asked episode came back valid."""
        return not self.rejected and not self.missing


def is_training_iteration(iteration, config):
    """Return True on the iterations that train: first, then every ``frequency``."""
    first = config.first_training_iteration
    return iteration >= first and (iteration - first) % config.training_frequency == 0


class Aurora:
    """One AURORA search: the collection, L, the variation RNG and the representation."""

    def __init__(self, scenario, method, seed=0, config=None, training=None,
                 representation=None, container=None, threshold_control=None):
        """
        Set up an empty search.

        ``representation`` is any :class:`raed_ros.models.Representation` (the
        search calls fit, encode, state_dict, load_state_dict); by default the
        learner registered as ``method`` (:data:`raed_ros.models.registry.LEARNERS`:
        the paper's networks, or a plugin's learner) for ``scenario``, seeded
        with ``seed``. With a representation given,
        ``method`` is only its name in the run's records. ``container`` is an
        empty :class:`~raed_ros.aurora.collection.Container` (default: a
        :class:`Collection`), ``threshold_control`` a
        :class:`~raed_ros.aurora.threshold.ThresholdControl` (default:
        :class:`~raed_ros.aurora.threshold.AdaptiveThreshold`).
        """
        if scenario not in CONTROLLER_DIMS:
            raise ValueError(f'scenario: unknown {scenario!r}; expected one of {paper.SCENARIOS}')
        if representation is None:
            LEARNERS.check(method, 'method')
        if not isinstance(method, str) or not method:
            raise ValueError(f'method: expected a non-empty name, got {method!r}')
        self.scenario = scenario
        self.method = method
        self.seed = int(seed)
        self.config = config or AuroraConfig()
        if representation is None:
            from raed_ros.models import make_representation, TrainingConfig
            training = training or TrainingConfig()
            representation = make_representation(method, scenario=scenario,
                                                 config=training, seed=self.seed)
        missing = missing_methods(representation)
        if missing:
            raise ValueError(f'representation: {type(representation).__name__} has no '
                             f'{", ".join(missing)} (see raed_ros.models.Representation)')
        self.training = training
        self.representation = representation
        self.controller_dim = CONTROLLER_DIMS[scenario]
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed, VARIATION_STREAM]))
        self.collection = Collection() if container is None else container
        if len(self.collection):
            raise ValueError(f'container: must start empty, has {len(self.collection)} members')
        self.threshold_control = (l_control.AdaptiveThreshold() if threshold_control is None
                                  else threshold_control)
        self.threshold = None
        self.iteration = 0
        self.last_training = None
        self._next_episode_id = 0
        self._pending = None
        self._trajectory_length = None

    @property
    def iterations(self):
        """Return the iteration budget of this search (Table 1 unless configured)."""
        return self.config.resolved_iterations(self.scenario)

    @property
    def done(self):
        """Return True once the budget of iterations has been completed."""
        return self.iteration >= self.iterations

    @property
    def pending(self):
        """Return the batch asked for and not yet told, or None."""
        return self._pending

    def ask(self):
        """
        Return the next batch; the same one again while it has not been told.

        The first batch (and any batch while the collection is empty) samples
        random controllers; later ones breed from the collection.
        """
        if self._pending is not None:
            return self._pending
        count = self.config.batch_size
        if len(self.collection) == 0:
            controllers = variation.random_controllers(count, self.controller_dim, self.rng)
        else:
            controllers = variation.offspring(self.collection['controllers'], count, self.rng,
                                              self.config)
        ids = np.arange(self._next_episode_id, self._next_episode_id + count, dtype=np.int64)
        self._next_episode_id += count
        self._pending = Batch(self.iteration + 1, ids, controllers)
        return self._pending

    def tell(self, episode_ids, observations, ground_truths):
        """
        Complete the pending iteration with its results; return a :class:`TellReport`.

        Results are matched to the batch by episode id (arrival order does not
        matter). Invalid ones (unknown or duplicate id, wrong shape, NaN, no
        ground truth) are rejected with a reason; the others are used. Nothing
        already in the collection is touched until every result is checked.
        """
        if self._pending is None:
            raise RuntimeError('tell: no batch outstanding; call ask() first')
        if not len(episode_ids) == len(observations) == len(ground_truths):
            raise ValueError(f'tell: {len(episode_ids)} episode ids, {len(observations)} '
                             f'observations and {len(ground_truths)} ground truths')
        start = time.perf_counter()
        batch = self._pending
        positions, observations, ground_truths, rejected = self._validate(
            batch, episode_ids, observations, ground_truths)
        answered = {int(i) for i, _ in rejected if isinstance(i, (int, np.integer))}
        order = np.argsort(positions, kind='stable')
        positions = np.asarray(positions, dtype=np.int64)[order]
        observations = [observations[i] for i in order]
        ground_truths = [ground_truths[i] for i in order]
        told = set(positions.tolist())
        missing = [int(i) for n, i in enumerate(batch.episode_ids)
                   if n not in told and int(i) not in answered]
        network_s = 0.0
        added = 0
        if len(positions):
            controllers = batch.controllers[positions]
            images = np.stack(observations).astype(np.float32)
            tick = time.perf_counter()
            bds = np.asarray(self.representation.encode(controllers.astype(np.float32), images),
                             dtype=np.float64)
            network_s += time.perf_counter() - tick
            if self.config.oracle_no_move_bd:
                bds = self._oracle_bds(bds, _unmoved(ground_truths))
            finite = np.isfinite(bds).all(axis=1)
            for n in np.flatnonzero(~finite):
                rejected.append((int(batch.episode_ids[positions[n]]), 'BD not finite'))
            members = {'controllers': controllers, 'observations': images, 'bds': bds,
                       'episode_ids': batch.episode_ids[positions]}
            members.update(gt.stack(self.scenario, ground_truths))
            members = {name: value[finite] for name, value in members.items()}
            if self.threshold is None and len(members['bds']):
                # Algorithm 1 line 3: L from the BDs of the initial controllers.
                self.threshold = float(self.threshold_control.initial(members['bds'],
                                                                      self.config))
            if len(members['bds']):
                added = int(self.collection.add(self.threshold, members).sum())
        trained, training, kept = False, None, None
        if is_training_iteration(batch.iteration, self.config) and len(self.collection):
            tick = time.perf_counter()
            training = self.train()
            network_s += time.perf_counter() - tick
            trained, kept = True, len(self.collection)
        elif self._container_update_due(batch.iteration):
            self.update_container()
            kept = len(self.collection)
        if self.threshold is not None:
            self.threshold = float(self.threshold_control.after_iteration(
                self.threshold, self.collection.get('bds', np.zeros((0, 1))), self.config))
        self.iteration = batch.iteration
        self._pending = None
        total = time.perf_counter() - start
        return TellReport(
            iteration=batch.iteration, received=len(episode_ids), added=added,
            rejected=rejected, missing=missing, trained=trained, training=training,
            rebuild_kept=kept, collection_size=len(self.collection),
            threshold=float('nan') if self.threshold is None else self.threshold,
            network_s=network_s, search_s=total - network_s)

    def train(self):
        """
        Train on the collection, re-encode every member and rebuild (Alg. 1, 10-13).

        The L control says at which L the members are re-added (the default: at
        L (1 - eps), so a retrained space that is slightly denser does not throw
        away much of the collection; L is then restored) and whether L first
        follows the BD cloud's new scale (``l_rescale_on_training``).
        """
        controllers = self.collection['controllers'].astype(np.float32)
        observations = self.collection['observations']
        report = self.representation.fit(controllers, observations)
        bds = np.asarray(self.representation.encode(controllers, observations), dtype=np.float64)
        bds = np.where(np.isfinite(bds), bds, 0.0)
        if self.config.oracle_no_move_bd:
            bds = self._oracle_bds(bds, ~self.collection['moved'].any(axis=1), fresh=True)
        self._rebuild(self.collection['bds'], bds)
        self.last_training = report
        return report

    def _oracle_bds(self, bds, unmoved, fresh=False):
        """
        Return ``bds`` with every unmoved member at one shared BD (the oracle diagnostic).

        The shared point is the one the collection's unmoved members already
        hold, so a new unmoved controller is never novel (as with the AE, whose
        unmoved members all see the same image); with none yet, or after a
        training (``fresh``: every BD re-encoded), the mean of the unmoved BDs.
        """
        unmoved = np.asarray(unmoved, dtype=bool)
        if not unmoved.any():
            return bds
        bds = bds.copy()
        shared = None
        if not fresh and len(self.collection):
            held = ~self.collection['moved'].any(axis=1)
            if held.any():
                shared = self.collection['bds'][np.flatnonzero(held)[0]]
        if shared is None:
            shared = bds[unmoved].mean(axis=0)
        bds[unmoved] = shared
        return bds

    def update_container(self):
        """
        Rebuild the collection with its current BDs, as a training's rebuild would.

        The container update between trainings (``aurora.container_update_period``):
        the L control treats it as a training that did not move the BDs, so with
        ``l_keep_size_on_training`` the rebuild keeps exactly the target size, and
        otherwise it re-adds the members at the current ``L (1 - eps)``.
        """
        bds = self.collection['bds']
        self._rebuild(bds, bds)

    def _rebuild(self, old_bds, new_bds):
        """Set L for the members' new BDs (the L control's rule) and re-add them at it."""
        self.threshold = float(self.threshold_control.after_training(
            self.threshold, old_bds, new_bds, self.config))
        rebuild_at = self.threshold_control.rebuild_threshold(self.threshold, self.config)
        self.collection.rebuild(new_bds, rebuild_at)

    def _container_update_due(self, iteration):
        period = self.config.container_update_period
        return (period > 0 and iteration % period == 0 and self.threshold is not None
                and len(self.collection) > self.config.target_size)

    def _validate(self, batch, episode_ids, observations, ground_truths):
        index = {int(i): n for n, i in enumerate(batch.episode_ids)}
        seen = set()
        positions, kept_obs, kept_gt, rejected = [], [], [], []
        for episode_id, observation, truth in zip(episode_ids, observations, ground_truths):
            try:
                key = int(episode_id)
            except (TypeError, ValueError):
                rejected.append((episode_id, 'episode id: not an integer'))
                continue
            reason = None
            if key not in index:
                reason = f'episode id {key}: not in the batch of iteration {batch.iteration}'
            elif key in seen:
                reason = f'episode id {key}: duplicate result'
            else:
                reason = gt.observation_problem(observation) or gt.problem(
                    self.scenario, truth, self._trajectory_length)
            if reason is not None:
                rejected.append((key, reason))
                continue
            seen.add(key)
            if self.scenario == 'air_hockey' and self._trajectory_length is None:
                self._trajectory_length = len(truth.trajectory)
            positions.append(index[key])
            kept_obs.append(np.asarray(observation, dtype=np.float32))
            kept_gt.append(truth)
        return positions, kept_obs, kept_gt, rejected

    def state_dict(self):
        """Return everything needed to continue this search exactly (numpy + builtins)."""
        pending = None
        if self._pending is not None:
            pending = {'iteration': self._pending.iteration,
                       'episode_ids': self._pending.episode_ids.copy(),
                       'controllers': self._pending.controllers.copy()}
        training = self.training
        if dataclasses.is_dataclass(training):
            training = dataclasses.asdict(training)
        return {
            'format': STATE_FORMAT, 'scenario': self.scenario, 'method': self.method,
            'seed': self.seed, 'config': dataclasses.asdict(self.config),
            'training': training, 'iteration': self.iteration,
            'threshold': self.threshold, 'next_episode_id': self._next_episode_id,
            'trajectory_length': self._trajectory_length,
            'rng': self.rng.bit_generator.state, 'pending': pending,
            'collection': self.collection.arrays(),
            'representation': self.representation.state_dict(),
        }

    @classmethod
    def from_state_dict(cls, state, representation=None, container=None,
                        threshold_control=None):
        """
        Rebuild a search from :meth:`state_dict` output; it continues identically.

        A search built with its own representation, container or L control needs
        them again here (fresh ones; their states come from ``state``). The
        members are restored with ``container.from_arrays`` called on the given
        (empty) container, so a configured container may keep its settings.
        """
        if state.get('format') != STATE_FORMAT:
            raise ValueError(f'not an AURORA state (format {state.get("format")!r})')
        training = state['training']
        if representation is None and isinstance(training, dict):
            from raed_ros.models import TrainingConfig
            training = TrainingConfig(**training)
        search = cls(state['scenario'], state['method'], state['seed'],
                     AuroraConfig(**state['config']), training, representation, container,
                     threshold_control)
        search.representation.load_state_dict(state['representation'])
        search.iteration = int(state['iteration'])
        search.threshold = None if state['threshold'] is None else float(state['threshold'])
        search._next_episode_id = int(state['next_episode_id'])
        search._trajectory_length = state['trajectory_length']
        search.rng.bit_generator.state = state['rng']
        if state['pending'] is not None:
            pending = state['pending']
            search._pending = Batch(int(pending['iteration']),
                                    np.asarray(pending['episode_ids'], dtype=np.int64),
                                    np.asarray(pending['controllers'], dtype=np.float64))
        search.collection = search.collection.from_arrays(state['collection'])
        return search


def _unmoved(ground_truths):
    """Return, per ground truth, True when its episode moved no object of interest."""
    return np.array([not np.asarray(truth.moved, dtype=bool).any() for truth in ground_truths],
                    dtype=bool)
