"""Trend tests over p: bootstrap slope intervals and the paper's claims judged by them."""

import numpy as np
import pytest

from raed_ros.experiment import trend

LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _rows(method, slope, noise, reps=5, seed=0, metric='diversity', base=1.0):
    rng = np.random.default_rng(seed)
    return [{'scenario': 'air_hockey', 'method': method, 'level': p, 'rep': rep,
             metric: base + slope * p + noise * rng.standard_normal()}
            for rep in range(reps) for p in LEVELS]


def test_exact_line_gives_its_slope_and_a_point_interval():
    points = {rep: [(p, 2.0 - 0.4 * p) for p in LEVELS] for rep in range(3)}
    slope, low, high = trend.slope_interval(points)
    assert slope == pytest.approx(-0.4) and low == pytest.approx(-0.4)
    # Per-repetition slopes -0.3 / -0.5: mean -0.4, t(1) x sd / sqrt(2) = 12.706 x 0.1.
    points = {0: [(0.0, 1.0), (1.0, 0.7)], 1: [(0.0, 1.0), (1.0, 0.5)]}
    assert trend.slope_interval(points) == pytest.approx((-0.4, -1.6706, 0.8706))
    assert high == pytest.approx(-0.4)
    assert trend.verdict((slope, low, high)) == 'falling'


def test_verdicts_follow_the_interval():
    assert trend.verdict((0.1, -0.05, 0.2)) == 'flat'
    assert trend.verdict((0.1, 0.02, 0.2)) == 'rising'
    assert trend.verdict((-0.1, -0.2, -0.01)) == 'falling'
    assert trend.verdict(None) is None


def test_noisy_sweeps_are_classified_and_the_interval_is_deterministic():
    falling = _rows('ae', -0.4, 0.05)
    flat = _rows('raed', 0.0, 0.05, seed=1)
    assert trend.verdict(trend.trend(falling, 'ae', 'diversity')) == 'falling'
    assert trend.verdict(trend.trend(flat, 'raed', 'diversity')) == 'flat'
    first = trend.trend(flat, 'raed', 'diversity')
    assert trend.trend(flat, 'raed', 'diversity') == first
    slope, low, high = first
    assert low < slope < high and high - low < 0.2


def test_flat_sweeps_are_called_flat_at_the_stated_rate():
    # 5 reps x 5 levels of pure noise: a 95% interval excludes 0 in ~5% of sweeps.
    called = 0
    for seed in range(400):
        rows = _rows('raed', 0.0, 0.05, seed=seed)
        called += trend.verdict(trend.trend(rows, 'raed', 'diversity')) != 'flat'
    assert 0.02 < called / 400 < 0.09


def test_t_quantile():
    assert trend.t_quantile(4) == 2.776
    assert trend.t_quantile(60) == pytest.approx(2.000, abs=0.002)


def test_too_few_repetitions_or_levels_cannot_tell():
    one_rep = [r for r in _rows('ae', -0.4, 0.05) if r['rep'] == 0]
    assert trend.trend(one_rep, 'ae', 'diversity') is None
    one_level = [r for r in _rows('ae', -0.4, 0.05) if r['level'] == 0.0]
    assert trend.trend(one_level, 'ae', 'diversity') is None


def test_claims_say_reproduced_only_when_the_interval_agrees():
    rows = (_rows('ae', -0.4, 0.05) + _rows('raed', 0.3, 0.02, seed=2)
            + _rows('ae', 0.2, 0.01, seed=3, metric='no_move', base=0.1)
            + _rows('raed', 0.0, 0.01, seed=4, metric='no_move', base=0.1))
    verdicts = {(m, k): (expected, measured)
                for m, k, expected, measured, _, _ in trend.claims(rows)}
    assert verdicts[('ae', 'diversity')] == ('falling', 'falling')
    assert verdicts[('raed', 'diversity')] == ('flat', 'rising')
    assert verdicts[('ae', 'no_move')] == ('rising', 'rising')
    body = trend.claims_table(rows).splitlines()[2:]
    assert sum(line.endswith('| reproduced |') for line in body) == 2
    assert sum(line.endswith('| not reproduced |') for line in body) == 2
    assert 'RAED' in trend.trends_table(rows)
