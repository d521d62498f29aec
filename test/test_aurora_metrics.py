"""The Sec. 4.3 metrics on hand-made ground truth."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from raed_ros.aurora import ground_truth, metrics


def test_arrangement_diversity_averages_object_variances():
    # Object 1 sits at x in {0, 2} (var_x 1, var_y 0 -> 0.5); object 2 at y in {1, 5}
    # (var_x 0, var_y 4 -> 2). Mean over objects: 1.25.
    final = np.array([[[0.0, 3.0], [1.0, 1.0]],
                      [[2.0, 3.0], [1.0, 5.0]]])
    moved = np.array([[True, False], [False, False]])
    values = metrics.compute('object_arrangement', final, moved)
    assert values == {'diversity': 1.25, 'no_move': 0.5, 'no_move_both': 1.0}


def test_air_hockey_diversity_averages_over_trajectory_elements():
    # Three members, two elements. Element 0: x in {0, 0, 3} (var 2), y constant;
    # element 1: x constant, y in {1, 2, 3} (var 2/3). Scores 1 and 1/3, mean 2/3.
    trajectories = np.array([[[0.0, 1.0], [4.0, 1.0]],
                             [[0.0, 1.0], [4.0, 2.0]],
                             [[3.0, 1.0], [4.0, 3.0]]])
    moved = np.array([[True], [False], [True]])
    final = trajectories[:, -1:, :]
    values = metrics.compute('air_hockey', final, moved, trajectories, suffix='_as_happened')
    assert values['diversity_as_happened'] == pytest.approx(2 / 3)
    assert values['no_move_as_happened'] == pytest.approx(1 / 3)
    assert set(values) == {'diversity_as_happened', 'no_move_as_happened'}


def test_empty_or_single_collections():
    assert math.isnan(metrics.diversity(np.zeros((0, 2, 2))))
    assert metrics.diversity(np.ones((1, 2, 2))) == 0.0
    assert math.isnan(metrics.no_move_share(np.zeros((0, 1), dtype=bool)))
    with pytest.raises(ValueError, match='trajectories'):
        metrics.compute('air_hockey', np.zeros((1, 1, 2)), np.zeros((1, 1), bool))


def test_metric_names_list_clean_then_as_happened():
    assert metrics.metric_names('air_hockey') == (
        'diversity', 'no_move', 'diversity_as_happened', 'no_move_as_happened')


class _Truth:
    """A ground-truth record with the cell's fields."""

    def __init__(self, final_positions, moved, trajectory=None, distraction=None):
        self.final_positions = final_positions
        self.moved = moved
        self.trajectory = trajectory
        self.distraction = distraction


def test_ground_truth_checks_and_stacking():
    good = _Truth(np.zeros((1, 2)), np.array([True]), np.zeros((5, 2)))
    assert ground_truth.problem('air_hockey', good) is None
    assert 'missing' in ground_truth.problem('air_hockey', None)
    assert 'final_positions' in ground_truth.problem(
        'object_arrangement', good)  # two objects expected
    assert 'trajectory' in ground_truth.problem(
        'air_hockey', _Truth(np.zeros((1, 2)), np.array([True]), np.full((5, 2), np.nan)))
    assert 'samples' in ground_truth.problem('air_hockey', good, trajectory_length=6)
    arrays = ground_truth.stack('air_hockey', [good, good])
    assert arrays['trajectories'].shape == (2, 5, 2)
    assert arrays['distractions'][:, 0].tolist() == [0, 0]


def test_observation_checks():
    assert ground_truth.observation_problem(np.zeros((40, 40))) is None
    assert 'shape' in ground_truth.observation_problem(np.zeros((40, 39)))
    image = np.zeros((40, 40))
    image[3, 3] = np.nan
    assert 'NaN' in ground_truth.observation_problem(image)
    assert '[0, 1]' in ground_truth.observation_problem(np.full((40, 40), 1.5))
    assert 'numeric' in ground_truth.observation_problem([['a']])


def _curve(final, early_slope, iterations=60, settle_at=None):
    """Return a synthetic curve that rises linearly, then (optionally) stays flat."""
    it = np.arange(1, iterations + 1)
    settle_at = iterations if settle_at is None else settle_at
    return it, np.where(it < settle_at, final - early_slope * (settle_at - it), final)


def test_a_run_that_settled_before_its_last_fifth_has_converged():
    it, diversity = _curve(1.2, 0.01, settle_at=40)
    _, size = _curve(1000.0, 20.0, settle_at=45)
    diversity = [d if i % 10 == 0 else None for i, d in zip(it, diversity)]
    result = metrics.convergence(it, {'diversity': diversity, 'collection_size': size})
    assert result['converged'] is True and result['window'] == [48, 60]
    assert result['diversity_change'] == 0.0 and result['collection_size_change'] == 0.0
    # Measured only every 10 iterations, the value at 40 anchors the window: a run
    # that settled at 45 still counts, one measured 3.5% low at 40 does not.
    diversity[39] = 1.2 * 0.965
    assert metrics.convergence(it, {'diversity': diversity,
                                    'collection_size': size})['converged'] is False


def test_a_run_still_rising_in_its_last_fifth_has_not_converged():
    # Diversity rising 1.11 -> 1.18 between iterations 40 and 60 (issue 15's probe):
    # the window [48, 60] holds 50 and 60 and is anchored by 40, the last value
    # measured before it: 1.11 is 5.9% below the final 1.18.
    it = np.arange(1, 61)
    diversity = np.where(it % 10 == 0, 1.11 + (it - 40) * 0.0035, np.nan)
    size = np.full(60, 1000.0)
    result = metrics.convergence(it, {'diversity': diversity, 'collection_size': size})
    assert result['diversity_change'] == pytest.approx(0.07 / 1.18, abs=1e-5)
    assert result['converged'] is False
    # The tolerance is a parameter: at 6% the same run counts as converged.
    assert metrics.convergence(it, {'diversity': diversity, 'collection_size': size},
                               tolerance=0.06)['converged'] is True
    # A wandering collection size alone also fails (a dip to 900 in the window).
    size[52] = 900.0
    result = metrics.convergence(it, {'diversity': np.full(60, 1.0), 'collection_size': size})
    assert result['collection_size_change'] == pytest.approx(0.1)
    assert result['converged'] is False


def test_too_short_a_curve_cannot_tell():
    result = metrics.convergence([1, 2], {'diversity': [None, 1.0], 'collection_size': [5, 5]})
    assert result['converged'] is None and result['diversity_change'] is None
    assert metrics.convergence([], {'diversity': []})['converged'] is None


def test_a_run_says_when_it_settled():
    # Diversity measured every 10 iterations reaches its final 1.2 at 40 (at 30 it is
    # 8% below); the size climbs 20 per iteration to 1000 at 45, so it is inside 3%
    # from 44 (980) on: the run settled at 44, the later of the two.
    it, diversity = _curve(1.2, 0.01, settle_at=40)
    _, size = _curve(1000.0, 20.0, settle_at=45)
    diversity = [d if i % 10 == 0 else None for i, d in zip(it, diversity)]
    assert metrics.convergence(it, {'diversity': diversity,
                                    'collection_size': size})['settled_at'] == 44
    # A dip outside the band late in the run moves the settling point past it.
    size[55] = 900.0
    assert metrics.convergence(it, {'diversity': diversity,
                                    'collection_size': size})['settled_at'] == 57
    # A curve that never leaves the band settled at its first measurement.
    assert metrics.convergence(it, {'diversity': np.full(60, 1.0)})['settled_at'] == 1
    assert metrics.convergence([1, 2], {'diversity': [None, 1.0]})['settled_at'] is None


@settings(max_examples=200, deadline=None)
@given(values=st.lists(st.floats(0.5, 1.5), min_size=2, max_size=40),
       every=st.integers(1, 7))
def test_a_run_converged_exactly_when_it_settled_before_its_window(values, every):
    # The two views of one rule: converged <=> settled at or before the last
    # measurement ahead of the window (or at the first one when none is ahead).
    iterations = np.arange(1, len(values) * every + 1)
    curve = np.full(len(iterations), np.nan)
    curve[every - 1::every] = values
    result = metrics.convergence(iterations, {'diversity': curve})
    measured = iterations[np.isfinite(curve)]
    ahead = measured[measured < result['window'][0]]
    anchor = ahead.max() if len(ahead) else measured.min()
    assert result['converged'] == (result['settled_at'] <= anchor)
