"""The search's seams: a learner, a container and an L control of one's own plug in."""

import dataclasses
import pathlib

import numpy as np
import pytest

from raed_ros.aurora import (AdaptiveThreshold, Aurora, AuroraConfig, Collection, Container,
                             FixedThreshold, ThresholdControl)
from raed_ros.aurora.collection import novel_mask
from raed_ros.cell import draw_distraction, Simulator
from raed_ros.models import FitReport, Representation

CONFIG = AuroraConfig(batch_size=16, target_size=30, iterations=6, first_training_iteration=3,
                      training_frequency=3, l_alpha=5e-6 * 8000 / 30)


@dataclasses.dataclass
class PCAReport:
    """The report of a closed-form fit (one 'epoch', no validation)."""

    epochs: int = 1
    train_loss: float = float('nan')
    val_loss: float = float('nan')
    stopped_early: bool = False
    seconds: float = 0.0

    def to_dict(self):
        """Return the fields."""
        return dataclasses.asdict(self)


class ImagePCA:
    """
    A learner of one's own: BDs are the two leading principal components of the images.

    Before its first fit it projects on a seeded random basis, as an untrained
    network would. Implements the whole Representation protocol.
    """

    def __init__(self, seed=0):
        """Start from a random projection of the 1600 pixels."""
        self.axes = np.random.default_rng(seed).normal(size=(1600, 2)) / 40.0
        self.centre = np.zeros(1600)
        self.fits = 0

    def fit(self, controllers, observations):
        """Recompute the principal axes of ``observations``."""
        flat = observations.reshape(len(observations), -1).astype(np.float64)
        self.centre = flat.mean(axis=0)
        _, _, rows = np.linalg.svd(flat - self.centre, full_matrices=False)
        self.axes = rows[:2].T
        self.fits += 1
        error = float(np.square((flat - self.centre) @ rows[2:].T).sum(1).mean())
        return PCAReport(train_loss=error)

    def encode(self, controllers, observations):
        """Project each image on the axes."""
        flat = observations.reshape(len(observations), -1).astype(np.float64)
        return ((flat - self.centre) @ self.axes).astype(np.float32)

    def predict(self, controllers, observations):
        """Return each image's reconstruction from its two components, clipped to [0, 1]."""
        flat = observations.reshape(len(observations), -1).astype(np.float64)
        back = (flat - self.centre) @ self.axes @ self.axes.T + self.centre
        return np.clip(back, 0.0, 1.0).reshape(observations.shape).astype(np.float32)

    def state_dict(self):
        """Return the axes."""
        return {'axes': self.axes.copy(), 'centre': self.centre.copy(), 'fits': self.fits}

    def load_state_dict(self, state):
        """Restore the axes."""
        self.axes, self.centre = state['axes'].copy(), state['centre'].copy()
        self.fits = int(state['fits'])

    def save(self, path):
        """Write the axes to an npz file."""
        with open(path, 'wb') as stream:
            np.savez(stream, **self.state_dict())

    @classmethod
    def load(cls, path):
        """Read a file written by :meth:`save`."""
        learner = cls()
        with np.load(pathlib.Path(path)) as data:
            learner.load_state_dict({key: data[key] for key in data.files})
        return learner


class CappedCollection(Collection):
    """A container of one's own: the paper's collection that never holds more than ``cap``."""

    def __init__(self, cap):
        """Hold at most ``cap`` members."""
        super().__init__()
        self.cap = cap

    def add(self, threshold, members):
        """Accept the novel candidates, in order, while there is room."""
        bds = np.asarray(members['bds'], dtype=np.float64)
        mask = novel_mask(bds, self.get('bds', np.zeros((0, bds.shape[1]))), threshold)
        mask &= np.cumsum(mask) <= self.cap - len(self)
        self._append({name: np.asarray(value)[mask] for name, value in members.items()})
        return mask

    def from_arrays(self, arrays):
        """Restore members into a container with this one's cap."""
        restored = CappedCollection(self.cap)
        restored._append({name: np.asarray(value) for name, value in arrays.items()})
        return restored


def run(search, iterations=None):
    """Run ``search`` on the real air-hockey cell (p = 0.5); return the tell reports."""
    reports = []
    with Simulator('air_hockey', workers=1) as simulator:
        for _ in range(iterations or search.iterations - search.iteration):
            batch = search.ask()
            distractions = [draw_distraction('air_hockey', 0.5, search.seed, int(i))
                            for i in batch.episode_ids]
            episodes = simulator.evaluate(batch.controllers, distractions)
            reports.append(search.tell(batch.episode_ids, [e.observation for e in episodes],
                                       [e.ground_truth for e in episodes]))
    return reports


def test_a_learner_of_ones_own_runs_a_search_unchanged(tmp_path):
    learner = ImagePCA(seed=1)
    assert isinstance(learner, Representation)
    search = Aurora('air_hockey', 'image-pca', seed=1, config=CONFIG, representation=learner)
    reports = run(search)
    assert search.done and [r.iteration for r in reports if r.trained] == [3, 6]
    assert learner.fits == 2 and isinstance(reports[-1].training, FitReport)
    # Every member's BD is what the learner gives it now (re-encoded after training).
    collection = search.collection
    np.testing.assert_allclose(
        collection['bds'], learner.encode(collection['controllers'],
                                          collection['observations']), rtol=1e-6)
    assert 5 <= len(collection) and np.ptp(collection['bds'], axis=0).min() > 0
    learner.save(tmp_path / 'model.npz')
    loaded = ImagePCA.load(tmp_path / 'model.npz')
    np.testing.assert_array_equal(loaded.encode(None, collection['observations']),
                                  learner.encode(None, collection['observations']))
    # A checkpoint continues with the learner given again.
    state = search.state_dict()
    resumed = Aurora.from_state_dict(state, representation=ImagePCA(seed=99))
    np.testing.assert_array_equal(resumed.collection['bds'], collection['bds'])
    assert resumed.method == 'image-pca' and resumed.representation.fits == 2


def test_a_learner_without_the_search_methods_is_refused():
    class EncodeOnly:
        def encode(self, controllers, observations):
            return np.zeros((len(controllers), 2))

    with pytest.raises(ValueError, match='fit, state_dict, load_state_dict'):
        Aurora('air_hockey', 'mine', representation=EncodeOnly())
    with pytest.raises(ValueError, match='method'):
        Aurora('air_hockey', 'mine')    # no learner given: a paper method is needed


def test_a_fixed_l_control_keeps_l_through_iterations_and_trainings():
    control = FixedThreshold(0.05)
    assert isinstance(control, ThresholdControl) and isinstance(AdaptiveThreshold(),
                                                                ThresholdControl)
    fixed = Aurora('air_hockey', 'image-pca', seed=2, config=CONFIG,
                   representation=ImagePCA(2), threshold_control=control)
    adaptive = Aurora('air_hockey', 'image-pca', seed=2, config=CONFIG,
                      representation=ImagePCA(2))
    fixed_reports, adaptive_reports = run(fixed), run(adaptive)
    assert [r.threshold for r in fixed_reports] == [0.05] * len(fixed_reports)
    assert any(r.trained for r in fixed_reports)
    # The default control moves L (it may rest an iteration whose collection is on target).
    assert len({r.threshold for r in adaptive_reports}) > 1
    # No two members closer than the fixed L after the last rebuild.
    bds = fixed.collection['bds']
    distances = np.sqrt(np.square(bds[:, None] - bds[None]).sum(-1))
    assert distances[np.triu_indices(len(bds), 1)].min() > 0.05
    state = fixed.state_dict()
    resumed = Aurora.from_state_dict(state, representation=ImagePCA(0),
                                     threshold_control=FixedThreshold(0.05))
    assert resumed.threshold == 0.05 and isinstance(resumed.threshold_control, FixedThreshold)
    with pytest.raises(ValueError, match='threshold'):
        FixedThreshold(0.0)


def test_a_container_of_ones_own_is_used_and_restored():
    container = CappedCollection(cap=12)
    assert isinstance(container, Container)
    search = Aurora('air_hockey', 'image-pca', seed=3, config=CONFIG,
                    representation=ImagePCA(3), container=container,
                    threshold_control=FixedThreshold(1e-6))
    reports = run(search, iterations=3)
    assert search.collection is container and len(container) == 12
    assert all(r.collection_size <= 12 for r in reports)
    assert sum(r.added for r in reports) == 12
    plain = Aurora('air_hockey', 'image-pca', seed=3, config=CONFIG,
                   representation=ImagePCA(3), threshold_control=FixedThreshold(1e-6))
    run(plain, iterations=3)
    assert len(plain.collection) > 12    # the cap, not novelty, stopped the first one
    resumed = Aurora.from_state_dict(search.state_dict(), representation=ImagePCA(3),
                                     container=CappedCollection(cap=12),
                                     threshold_control=FixedThreshold(1e-6))
    assert isinstance(resumed.collection, CappedCollection) and len(resumed.collection) == 12
    np.testing.assert_array_equal(resumed.collection['bds'], container['bds'])
    with pytest.raises(ValueError, match='empty'):
        Aurora('air_hockey', 'image-pca', representation=ImagePCA(), container=container)
