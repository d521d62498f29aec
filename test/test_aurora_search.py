"""Ask / tell: batches, the training schedule, bad results, determinism, state."""

import numpy as np
import pytest

from raed_ros.aurora import Aurora, AuroraConfig, checkpoint, threshold
from raed_ros.aurora.collection import rebuild_mask
from raed_ros.aurora.search import is_training_iteration


class PrincipalComponents:
    """
    A linear representation: BDs are the top-2 principal components of the images.

    It learns (fit recomputes the components of the collection's observations)
    and starts from a seeded random projection, as an untrained network would.
    """

    def __init__(self, seed=0):
        """Start from a random projection of the 1600 pixels."""
        rng = np.random.default_rng(seed)
        self.axes = rng.normal(size=(1600, 2)) / 40.0
        self.centre = np.zeros(1600)
        self.fitted_sizes = []

    def fit(self, controllers, observations):
        """Recompute the two leading principal axes of ``observations``."""
        flat = observations.reshape(len(observations), -1).astype(np.float64)
        self.centre = flat.mean(axis=0)
        centred = flat - self.centre
        # Principal axes from the small (N x N) Gram matrix: cheaper than an SVD.
        values, vectors = np.linalg.eigh(centred @ centred.T)
        top = vectors[:, ::-1][:, :2] / np.sqrt(np.maximum(values[::-1][:2], 1e-12))
        self.axes = centred.T @ top
        self.fitted_sizes.append(len(flat))
        return {'samples': len(flat)}

    def encode(self, controllers, observations):
        """Project the images on the axes."""
        flat = observations.reshape(len(observations), -1).astype(np.float64)
        return ((flat - self.centre) @ self.axes).astype(np.float32)

    def state_dict(self):
        """Return the learned axes."""
        return {'axes': self.axes.copy(), 'centre': self.centre.copy(),
                'fitted_sizes': list(self.fitted_sizes)}

    def load_state_dict(self, state):
        """Restore the learned axes."""
        self.axes, self.centre = state['axes'].copy(), state['centre'].copy()
        self.fitted_sizes = list(state['fitted_sizes'])


class ShrinkingProjection(PrincipalComponents):
    """A fixed random projection whose scale each training multiplies by ``factor``."""

    def __init__(self, seed=0, factor=0.1):
        """Start from the random projection; ``factor`` rescales it at every fit."""
        super().__init__(seed)
        self.factor = factor

    def fit(self, controllers, observations):
        """Change nothing but the scale of the BD space."""
        self.axes = self.axes * self.factor
        self.fitted_sizes.append(len(observations))
        return {'samples': len(observations)}


class Truth:
    """Ground truth in the cell's layout for the toy task below."""

    def __init__(self, position, moved):
        """Air-hockey-like: one object of interest with a 3-sample trajectory."""
        self.final_positions = np.array([position])
        self.moved = np.array([moved])
        self.trajectory = np.array([[3.55, 3.0], position, position])
        self.distraction = None


def toy_episodes(controllers):
    """
    Deterministic toy episodes: a blob whose place depends on two controller values.

    Controllers with first value below 0.3 'miss the puck': the image is empty.
    """
    observations, truths = [], []
    for controller in controllers:
        image = np.zeros((40, 40), dtype=np.float32)
        moved = controller[0] >= 0.3
        position = (1 + 3 * controller[1], 1 + 3 * controller[2]) if moved else (3.55, 3.0)
        if moved:
            row, column = int(39 * controller[2]), int(39 * controller[1])
            image[max(row - 1, 0):row + 2, max(column - 1, 0):column + 2] = 1.0
        observations.append(image)
        truths.append(Truth(np.array(position), moved))
    return np.stack(observations), truths


def make_search(seed=0, **config):
    """Return a small air-hockey search with the PCA representation."""
    settings = {'batch_size': 32, 'target_size': 60, 'iterations': 40,
                'l_alpha': 5e-6 * 8000 / 60}
    settings.update(config)
    return Aurora('air_hockey', 'ae', seed=seed, config=AuroraConfig(**settings),
                  representation=PrincipalComponents(seed))


def step(search):
    """One iteration on the toy task; returns the tell report."""
    batch = search.ask()
    observations, truths = toy_episodes(batch.controllers)
    return search.tell(batch.episode_ids, observations, truths)


def test_ask_gives_unique_ids_and_repeats_an_untold_batch():
    search = make_search()
    first = search.ask()
    assert first.iteration == 1 and first.controllers.shape == (32, 4)
    assert first.episode_ids.dtype == np.int64
    assert search.ask() is first
    step(search)
    second = search.ask()
    assert second.iteration == 2
    assert not set(first.episode_ids) & set(second.episode_ids)
    with pytest.raises(RuntimeError, match='ask'):
        make_search().tell([], [], [])


def test_training_fires_at_10_then_every_10():
    fires = [i for i in range(1, 41) if is_training_iteration(i, AuroraConfig())]
    assert fires == [10, 20, 30, 40]
    search = make_search()
    reports = []
    search = make_search()
    for _ in range(35):
        reports.append(step(search))
    assert [r.iteration for r in reports if r.trained] == [10, 20, 30]
    assert len(search.representation.fitted_sizes) == 3
    assert not search.done


def test_l_steers_the_collection_toward_the_target():
    search = make_search(iterations=80)
    sizes = [step(search).collection_size for _ in range(80)]
    # The toy task has few distinct images, so only a loose band is meaningful
    # here; test_aurora_collection checks convergence on a continuous stream.
    assert 0.5 * 60 < np.mean(sizes[-20:]) < 2.0 * 60
    assert search.done


def _kept_at_first_training(factor, rescale):
    config = AuroraConfig(batch_size=32, target_size=60, iterations=10,
                          l_alpha=5e-6 * 8000 / 60, l_rescale_on_training=rescale)
    search = Aurora('air_hockey', 'ae', seed=0, config=config,
                    representation=ShrinkingProjection(0, factor))
    for _ in range(9):
        step(search)
    before = search.threshold
    report = step(search)
    assert report.trained
    return report.rebuild_kept, search.threshold / before


def test_l_follows_a_retrained_bd_scale_when_asked():
    # Same geometry at a tenth of the scale: with the rescale the rebuild keeps
    # exactly what an unchanged space keeps; without it the collection collapses.
    same_kept, same_ratio = _kept_at_first_training(1.0, rescale=True)
    kept, ratio = _kept_at_first_training(0.1, rescale=True)
    collapsed, _ = _kept_at_first_training(0.1, rescale=False)
    assert kept == same_kept
    assert ratio == pytest.approx(0.1 * same_ratio)
    assert collapsed < 0.5 * kept


class FoldingProjection(PrincipalComponents):
    """
    A fixed random projection that each training folds in two along its first axis.

    The toy task has few distinct images, so the folds drop few members here; the
    geometry test below is the one that shows why L must be chosen by size.
    """

    def __init__(self, seed=0):
        """Start from the random projection, unfolded."""
        super().__init__(seed)
        self.folds = []

    def fit(self, controllers, observations):
        """Fold at the members' median: they move relative to each other, not in scale."""
        self.folds.append(float(np.median(self.encode(controllers, observations)[:, 0])))
        self.fitted_sizes.append(len(observations))
        return {'samples': len(observations)}

    def encode(self, controllers, observations):
        """Project, then apply every fold so far."""
        bds = super().encode(controllers, observations).astype(np.float64)
        for fold in self.folds:
            bds[:, 0] = np.abs(bds[:, 0] - fold)
        return bds.astype(np.float32)


def _sizes_around_trainings(keep_size, target_size):
    config = AuroraConfig(batch_size=32, target_size=target_size, iterations=20,
                          l_alpha=5e-6 * 8000 / 60, l_rescale_on_training=True,
                          l_keep_size_on_training=keep_size)
    search = Aurora('air_hockey', 'ae', seed=0, config=config,
                    representation=FoldingProjection(0))
    before, after = [], []
    for _ in range(20):
        size = len(search.collection)
        report = step(search)
        if report.trained:
            before.append(size + report.added)
            after.append(report.rebuild_kept)
    return before, after


def test_a_size_keeping_l_keeps_the_collection_through_a_training():
    # The search: every rebuild keeps min(N, target) of its N members.
    for target in (1000, 60, 40):
        before, after = _sizes_around_trainings(keep_size=True, target_size=target)
        assert all(min(b, target) <= a <= min(b, target) + 2 for b, a in zip(before, after))


def test_a_rescaled_l_cannot_undo_a_fold_and_the_size_keeping_l_does():
    # A packing at L = 1 (a grid), then folded in two: the BD cloud's spread halves
    # along one axis, members from both halves land on each other.
    grid = np.stack(np.meshgrid(np.arange(20.0), np.arange(20.0)), -1).reshape(-1, 2) * 1.01
    folded = grid + np.random.default_rng(0).uniform(-0.05, 0.05, grid.shape)
    folded[:, 0] = np.abs(folded[:, 0] - 9.6)
    control = threshold.AdaptiveThreshold()
    for target in (1000, 300):
        config = AuroraConfig(target_size=target, l_rescale_on_training=True)
        rescaled = control.after_training(1.0, grid, folded, config)
        kept = rebuild_mask(folded, control.rebuild_threshold(rescaled, config)).sum()
        assert kept < 0.9 * min(len(grid), target)
        config = AuroraConfig(target_size=target, l_rescale_on_training=True,
                              l_keep_size_on_training=True)
        keeping = control.after_training(1.0, grid, folded, config)
        kept = rebuild_mask(folded, control.rebuild_threshold(keeping, config)).sum()
        assert min(len(grid), target) <= kept <= min(len(grid), target) + 5


def test_the_size_keeping_l_is_the_largest_that_keeps_the_members():
    bds = np.random.default_rng(3).normal(size=(300, 2))
    for keep in (1, 20, 150, 299):
        found = threshold.size_keeping_threshold(bds, keep)
        assert rebuild_mask(bds, found).sum() >= keep
        assert rebuild_mask(bds, found * (1 + 1e-6)).sum() < keep or keep == 1
    duplicates = np.zeros((5, 2))
    assert threshold.size_keeping_threshold(duplicates, 3) == 0.0


def _sizes_after_each_iteration(period, keep_size=True):
    search = make_search(seed=5, iterations=40, container_update_period=period,
                         l_rescale_on_training=True, l_keep_size_on_training=keep_size)
    return [(report.iteration, report.collection_size, report.trained, report.rebuild_kept)
            for report in (step(search) for _ in range(40))]


def test_container_updates_between_trainings_hold_the_collection_at_its_target():
    # Without them the collection overshoots between trainings; with a period of 2
    # every even iteration that finds it oversized rebuilds it to the target.
    target = 60
    between = _sizes_after_each_iteration(period=0)
    assert max(size for i, size, _, _ in between if i > 20) > 1.2 * target
    assert all(kept is None for i, _, trained, kept in between if not trained)
    held = _sizes_after_each_iteration(period=2)
    for iteration, size, trained, kept in held:
        if iteration > 20 and iteration % 2 == 0:
            assert size <= target + 2, (iteration, size)
        if kept is not None and not trained:
            assert iteration % 2 == 0 and kept == size
    assert any(kept is not None and not trained for _, _, trained, kept in held)
    assert max(size for i, size, _, _ in held if i > 20) < max(
        size for i, size, _, _ in between if i > 20)


def test_a_container_update_without_size_keeping_re_adds_at_the_current_l():
    # The lab's container update: the same BDs re-added at L (1 - eps), L unchanged;
    # it keeps exactly the members that rebuild_mask keeps, in their order.
    search = make_search(seed=5, iterations=40)
    for _ in range(25):
        step(search)
    before = {name: value.copy() for name, value in search.collection.arrays().items()}
    threshold_before = search.threshold
    search.update_container()
    kept = rebuild_mask(before['bds'], threshold_before * (1 - search.config.l_rebuild_eps))
    assert search.threshold == threshold_before
    assert np.array_equal(search.collection['episode_ids'], before['episode_ids'][kept])


def test_bad_results_are_rejected_with_reasons_and_nothing_is_lost():
    search = make_search()
    for _ in range(3):
        step(search)
    before = search.collection.arrays()
    batch = search.ask()
    observations, truths = toy_episodes(batch.controllers)
    ids = list(batch.episode_ids)
    observations = list(observations)
    observations[1] = np.full((40, 40), np.nan, dtype=np.float32)
    observations[2] = np.zeros((39, 40), dtype=np.float32)
    truths[3] = None
    ids = ids + [ids[0], 10 ** 9]
    observations = observations + [observations[0], observations[0]]
    truths = truths + [truths[0], truths[0]]
    report = search.tell(ids, observations, truths)
    reasons = {int(i): r for i, r in report.rejected if i != ids[0]}
    assert 'NaN' in reasons[int(ids[1])]
    assert 'shape' in reasons[int(ids[2])]
    assert 'ground truth' in reasons[int(ids[3])]
    assert 'not in the batch' in reasons[10 ** 9]
    assert any('duplicate' in r for i, r in report.rejected if i == ids[0])
    assert len(report.rejected) == 5 and report.missing == [] and not report.clean
    # Every member from before is still there, unchanged, in order (no training here).
    for name, value in before.items():
        assert np.array_equal(search.collection[name][:len(value)], value,
                              equal_nan=True)
    assert search.iteration == 4
    search.ask()
    with pytest.raises(ValueError, match='episode ids'):
        search.tell([1], [], [])


def test_missing_results_are_reported_and_the_run_goes_on():
    search = make_search()
    batch = search.ask()
    observations, truths = toy_episodes(batch.controllers)
    report = search.tell(batch.episode_ids[:20], observations[:20], truths[:20])
    assert report.missing == [int(i) for i in batch.episode_ids[20:]]
    assert search.iteration == 1 and search.ask().iteration == 2


def test_arrival_order_does_not_change_the_collection():
    ordered, shuffled = make_search(seed=3), make_search(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(12):
        step(ordered)
        batch = shuffled.ask()
        observations, truths = toy_episodes(batch.controllers)
        order = rng.permutation(len(truths))
        shuffled.tell(batch.episode_ids[order], observations[order], [truths[i] for i in order])
    assert np.array_equal(ordered.collection['episode_ids'], shuffled.collection['episode_ids'])


def test_same_seed_same_collection_and_different_seed_differs():
    runs = []
    for seed in (5, 5, 6):
        search = make_search(seed=seed)
        for _ in range(15):
            step(search)
        runs.append(search.collection.arrays())
    assert all(np.array_equal(runs[0][k], runs[1][k], equal_nan=True) for k in runs[0])
    assert not np.array_equal(runs[0]['controllers'][:5], runs[2]['controllers'][:5])


def test_state_round_trip_continues_identically(tmp_path):
    straight = make_search(seed=7)
    resumed = make_search(seed=7)
    for _ in range(13):
        step(straight)
        step(resumed)
    resumed.ask()  # an outstanding batch travels with the state
    path = tmp_path / 'state.pt'
    checkpoint.save(path, resumed.state_dict())
    state = checkpoint.load(path)
    resumed = Aurora.from_state_dict(state, representation=PrincipalComponents(123))
    for _ in range(12):
        step(straight)
        step(resumed)
    for name, value in straight.collection.arrays().items():
        assert np.array_equal(resumed.collection[name], value, equal_nan=True), name
    assert resumed.threshold == straight.threshold


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match='batch_size'):
        AuroraConfig(batch_size=3)
    with pytest.raises(ValueError, match='mutation_rate'):
        AuroraConfig(mutation_rate=2.0)
    with pytest.raises(ValueError, match='container_update_period'):
        AuroraConfig(container_update_period=-1)
    assert AuroraConfig().resolved_iterations('air_hockey') == 15000
    assert AuroraConfig().resolved_iterations('object_arrangement') == 4000


class ControllerProjection(PrincipalComponents):
    """A RAED-like toy: the BD is a projection of the controller, never of the image."""

    def fit(self, controllers, observations):
        """Nothing to learn; the BD scale stays."""
        self.fitted_sizes.append(len(controllers))
        return {'samples': len(controllers)}

    def encode(self, controllers, observations):
        """Return the first two controller values as the BD."""
        return np.asarray(controllers, dtype=np.float32)[:, :2] * 3.0


def _unmoved_counts(oracle):
    settings = {'batch_size': 32, 'target_size': 60, 'iterations': 25,
                'l_alpha': 5e-6 * 8000 / 60, 'oracle_no_move_bd': oracle}
    search = Aurora('air_hockey', 'raed', seed=3, config=AuroraConfig(**settings),
                    representation=ControllerProjection(3))
    counts = []
    while not search.done:
        report = step(search)
        counts.append((report.trained, int((~search.collection['moved'].any(axis=1)).sum())))
    return counts, search


def test_the_oracle_diagnostic_gives_every_unmoved_member_one_shared_bd():
    # Without it, a controller-based BD spreads the controllers that miss the puck
    # over their own region (the no-move fill); with it, they share one point, as
    # the AE's identical images do, so the collection keeps one of them, trainings too.
    plain, _ = _unmoved_counts(False)
    oracle, search = _unmoved_counts(True)
    assert max(n for _, n in plain) > 3
    assert all(n <= 1 for _, n in oracle) and any(trained for trained, _ in oracle)
    unmoved = ~search.collection['moved'].any(axis=1)
    assert unmoved.sum() == 1
    with pytest.raises(ValueError):
        AuroraConfig(oracle_no_move_bd='yes')
