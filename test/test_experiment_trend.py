"""
Trend tests over p and the paper's claims judged by them.

Student t slope intervals, the equivalence test behind 'stable', the seeded
bootstrap of RAED / AE diversity at the highest level, and the convergence note.
"""

import numpy as np
import pytest

from raed_ros.experiment import trend

LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)


def _rows(method, slope, noise, reps=5, seed=0, metric='diversity', base=1.0, converged=None):
    rng = np.random.default_rng(seed)
    return [{'scenario': 'air_hockey', 'method': method, 'level': p, 'rep': rep,
             metric: base + slope * p + noise * rng.standard_normal(), 'converged': converged}
            for rep in range(reps) for p in LEVELS]


def _verdict(rows, method, metric='diversity'):
    return trend.assess(rows, method, metric)['verdict']


def test_exact_line_gives_its_slope_and_a_point_interval():
    points = {rep: [(p, 2.0 - 0.4 * p) for p in LEVELS] for rep in range(3)}
    slope, low, high = trend.slope_interval(points)
    assert slope == pytest.approx(-0.4) and low == pytest.approx(-0.4)
    # Per-repetition slopes -0.3 / -0.5: mean -0.4, t(1) x sd / sqrt(2) = 12.706 x 0.1.
    points = {0: [(0.0, 1.0), (1.0, 0.7)], 1: [(0.0, 1.0), (1.0, 0.5)]}
    assert trend.slope_interval(points) == pytest.approx((-0.4, -1.6706, 0.8706))
    assert high == pytest.approx(-0.4)
    assert trend.verdict((slope, low, high)) == 'falling'


def test_verdicts_follow_the_interval_and_the_equivalence_test():
    # No change interval (or no margin): a slope interval containing 0 is undecided.
    assert trend.verdict((0.1, -0.05, 0.2)) == 'undecided'
    assert trend.verdict((0.1, -0.05, 0.2), (-0.04, 0.16), 0.0) == 'undecided'
    assert trend.verdict((0.1, 0.02, 0.2)) == 'rising'
    assert trend.verdict((-0.1, -0.2, -0.01)) == 'falling'
    assert trend.verdict(None) is None
    # Stable only when the whole 90% change interval is inside +-margin.
    assert trend.verdict((0.01, -0.05, 0.07), (-0.04, 0.06), 0.1) == 'stable'
    assert trend.verdict((0.01, -0.05, 0.07), (-0.04, 0.12), 0.1) == 'undecided'
    assert trend.verdict((0.01, -0.05, 0.07), (-0.11, 0.06), 0.1) == 'undecided'
    # Significant but inside the margin: stable (the margin is what 'stable' means).
    assert trend.verdict((-0.05, -0.08, -0.02), (-0.07, -0.03), 0.1) == 'stable'
    # Significant and beyond the margin: the trend.
    assert trend.verdict((-0.5, -0.6, -0.4), (-0.58, -0.42), 0.1) == 'falling'


def test_the_equivalence_test_reads_the_change_over_p_against_the_lowest_level():
    # Exact lines: the change interval is a point, slope x (max p - min p).
    rows = [{'scenario': 'air_hockey', 'method': 'raed', 'level': p, 'rep': rep,
             'diversity': 2.0 - 0.2 * p + 0.01 * rep} for rep in range(3) for p in (0.25, 0.75)]
    test = trend.assess(rows, 'raed', 'diversity')
    assert test['baseline'] == pytest.approx(1.96)  # the mean at p = 0.25 (at p = 0: 2.01)
    assert test['margin'] == pytest.approx(trend.EQUIVALENCE_MARGIN * 1.96)
    assert test['change'] == pytest.approx((-0.1, -0.1))
    assert test['verdict'] == 'stable' and len(test['rows']) == 6
    # The same fall from a baseline a third as high is beyond 15% of it.
    lower = [dict(r, diversity=r['diversity'] - 1.4) for r in rows]
    assert trend.assess(lower, 'raed', 'diversity')['verdict'] == 'falling'


def test_flat_sweeps_are_stable_only_when_measured_precisely():
    # The same flat truth: small noise shows it within +-15%, large noise cannot.
    assert _verdict(_rows('raed', 0.0, 0.03, seed=1), 'raed') == 'stable'
    assert _verdict(_rows('raed', 0.0, 0.5, seed=1), 'raed') == 'undecided'
    assert _verdict(_rows('ae', -0.4, 0.05), 'ae') == 'falling'
    assert _verdict(_rows('ae', 0.4, 0.05), 'ae') == 'rising'
    # A clear fall of 40% is never stable, however small the noise.
    assert _verdict(_rows('ae', -0.4, 0.001), 'ae') == 'falling'


def test_noisy_sweeps_are_classified_and_the_interval_is_deterministic():
    falling = _rows('ae', -0.4, 0.05)
    flat = _rows('raed', 0.0, 0.05, seed=1)
    assert trend.verdict(trend.trend(falling, 'ae', 'diversity')) == 'falling'
    assert _verdict(flat, 'raed') == 'stable'
    first = trend.trend(flat, 'raed', 'diversity')
    assert trend.trend(flat, 'raed', 'diversity') == first
    slope, low, high = first
    assert low < slope < high and high - low < 0.2
    # The 90% interval is narrower than the 95% one, around the same slope.
    points = {rep: [(r['level'], r['diversity']) for r in flat if r['rep'] == rep]
              for rep in range(5)}
    mean, low90, high90 = trend.slope_interval(points, trend.EQUIVALENCE_CONFIDENCE)
    assert mean == slope and low < low90 < slope < high90 < high


def test_flat_sweeps_show_a_trend_at_the_stated_rate():
    # 5 reps x 5 levels of pure noise: a 95% interval excludes 0 in ~5% of sweeps.
    called = 0
    for seed in range(400):
        _, low, high = trend.trend(_rows('raed', 0.0, 0.05, seed=seed), 'raed', 'diversity')
        called += low > 0 or high < 0
    assert 0.02 < called / 400 < 0.09


def test_a_change_at_the_margin_is_called_stable_at_most_at_the_tests_size():
    # A true fall of exactly 15% over p: the two one-sided 5% tests call it stable in
    # about 5% of sweeps (the margin is estimated too, so a little either way).
    stable = sum(_verdict(_rows('raed', -0.15, 0.05, seed=seed), 'raed') == 'stable'
                 for seed in range(400))
    assert 0.01 < stable / 400 < 0.09
    # Half the margin, measured precisely: stable nearly always.
    stable = sum(_verdict(_rows('raed', -0.075, 0.02, seed=seed), 'raed') == 'stable'
                 for seed in range(100))
    assert stable >= 95


def test_t_quantile():
    assert trend.t_quantile(4) == 2.776
    assert trend.t_quantile(60) == pytest.approx(2.000, abs=0.002)
    assert trend.t_quantile(4, 0.90) == 2.132
    assert trend.t_quantile(60, 0.90) == pytest.approx(1.671, abs=0.002)
    with pytest.raises(ValueError, match='0.95 or 0.90'):
        trend.t_quantile(4, 0.99)


def test_too_few_repetitions_or_levels_cannot_tell():
    one_rep = [r for r in _rows('ae', -0.4, 0.05) if r['rep'] == 0]
    assert trend.trend(one_rep, 'ae', 'diversity') is None
    one_level = [r for r in _rows('ae', -0.4, 0.05) if r['level'] == 0.0]
    assert trend.trend(one_level, 'ae', 'diversity') is None


def test_claims_say_reproduced_only_when_the_verdict_agrees():
    rows = (_rows('ae', -0.4, 0.05) + _rows('raed', 0.3, 0.02, seed=2)
            + _rows('ae', 0.2, 0.01, seed=3, metric='no_move', base=0.1)
            + _rows('raed', 0.0, 0.01, seed=4, metric='no_move', base=0.1))
    verdicts = {(m, k): (expected, measured)
                for m, k, expected, measured, _, _ in trend.claims(rows)}
    assert verdicts[('ae', 'diversity')] == ('falling', 'falling')
    assert verdicts[('raed', 'diversity')] == ('stable', 'rising')
    assert verdicts[('ae', 'no_move')] == ('rising', 'rising')
    body = trend.claims_table(rows).splitlines()[2:]
    assert sum('| reproduced |' in line for line in body) == 2
    assert sum('| not reproduced |' in line for line in body) == 2
    assert 'RAED' in trend.trends_table(rows)


def test_the_paper_says_stable_where_it_means_stable():
    stated = {(m, k): t for claims in trend.PAPER_TRENDS.values() for m, k, t, _ in claims}
    assert set(stated.values()) <= set(trend.VERDICTS) and 'flat' not in stated.values()
    assert stated[('raed', 'diversity')] == 'stable'
    # A flat RAED measured precisely reproduces "stable variance scores"; measured
    # noisily it is undecided, which does not.
    for noise, outcome in ((0.02, 'reproduced'), (0.5, 'not reproduced')):
        line = next(line for line in trend.claims_table(_rows('raed', 0.0, noise, seed=5))
                    .splitlines() if 'stable variance scores' in line)
        assert f'| {outcome} |' in line


def test_a_verdict_from_runs_not_all_converged_says_so():
    converged = _rows('ae', -0.4, 0.05, converged=True)
    line = trend.claims_table(converged).splitlines()[2]
    assert line.endswith('| falling | reproduced | 25 / 25 |')
    mixed = [dict(r, converged=r['rep'] != 0) for r in converged]
    mixed[0]['converged'] = None
    line = trend.claims_table(mixed).splitlines()[2]
    assert line.endswith('| falling | reproduced | 20 / 25 (1 ?): not all converged |')
    assert trend.trends_table(mixed).splitlines()[2].endswith(
        '| 20 / 25 (1 ?): not all converged |')
    assert trend.trends_table(converged).splitlines()[2].endswith('falling | 25 / 25 |')


def test_the_bootstrap_ratio_covers_a_known_ratio_and_is_deterministic():
    rng = np.random.default_rng(7)
    raed, ae = 1.2 + 0.1 * rng.standard_normal(40), 0.8 + 0.1 * rng.standard_normal(40)
    ratio, low, high = trend.ratio_interval(raed, ae, paired=False)
    assert ratio == pytest.approx(raed.mean() / ae.mean())
    assert low < 1.5 < high and high - low < 0.2 and not low < 1.3
    assert trend.ratio_interval(raed, ae, paired=False) == (ratio, low, high)
    assert trend.ratio_interval(raed, ae, paired=False, seed=1) != (ratio, low, high)
    # Paired by repetition, a shared per-repetition effect cancels: a narrower interval.
    shared = 0.3 * rng.standard_normal(10)
    raed, ae = 1.2 + shared + 0.02 * rng.standard_normal(10), 0.8 + shared
    _, paired_low, paired_high = trend.ratio_interval(raed, ae, paired=True)
    _, low, high = trend.ratio_interval(raed, ae, paired=False)
    assert paired_high - paired_low < (high - low) / 2
    with pytest.raises(ValueError, match='one value per repetition'):
        trend.ratio_interval(raed, ae[:5], paired=True)


def test_the_ratio_is_paired_where_the_methods_share_their_seeds():
    def rows(raed_offset):
        out = []
        for method, mean in (('ae', 0.8), ('raed', 1.2)):
            for rep in range(5):
                for level in (0.0, 1.0):
                    out.append({'scenario': 'air_hockey', 'method': method, 'level': level,
                                'rep': rep, 'seed': rep + (raed_offset if method == 'raed' else 0),
                                'diversity': mean + 0.01 * rep, 'converged': True})
        return out
    paired = trend.diversity_ratio(rows(0))
    assert paired['paired'] and paired['level'] == 1.0 and len(paired['rows']) == 10
    assert paired['ratio'] == pytest.approx(1.22 / 0.82)
    unpaired = trend.diversity_ratio(rows(100))
    assert not unpaired['paired'] and unpaired['ratio'] == paired['ratio']
    line = trend.ratio_line(rows(0))
    assert line.startswith('RAED / AE diversity at p = 1 (ratio of the means): 1.488 [')
    assert 'paired by repetition' in line and '1.08 / 0.78 = 1.385' in line
    assert line.endswith('runs converged: 10 / 10.')
    assert 'unpaired' in trend.ratio_line(rows(100))
    assert trend.ratio_line([r for r in rows(0) if r['method'] == 'ae']) == ''
