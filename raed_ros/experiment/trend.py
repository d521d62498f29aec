"""
Trend tests over the stochasticity p, and the paper's claims judged by them.

For a method and a metric, each repetition's least-squares slope of the metric
over p is one paired observation (seeds are paired across levels,
:mod:`raed_ros.experiment.plan`); the slope is their mean and its intervals
Student's t intervals over repetitions. The verdict (:func:`verdict`):

* ``stable`` when an equivalence test passes (two one-sided tests at 5% each):
  both ends of the 90% interval of the change over the whole p range (slope x
  (max p - min p)) lie inside +-15% of the method's mean at the lowest level. A
  slope interval that merely contains 0 is absence of evidence, not stability:
  a noisy sweep is not called stable. Stability is judged first, so a change
  that is significant but inside the margin is ``stable`` (the margin is what
  "stable" means here);
* ``falling`` / ``rising`` when the 95% slope interval lies below / above 0;
* ``undecided`` otherwise: neither a trend nor stability was shown.

Why Student's t for the slopes and not a bootstrap over repetitions: a mean of
per-repetition slopes is a plain mean, for which t is exact under normality,
while with 5 repetitions a bootstrap percentile interval is too narrow; on
synthetic flat sweeps (5 reps x 5 levels, Gaussian noise, 200 seeds) it called
17% of them a trend instead of 5%.

The ratio RAED / AE of diversity at the highest level (the paper's Sec. 4.4
numbers are medians at p = 1) gets a percentile bootstrap interval instead
(:func:`ratio_interval`): a ratio of two means has no t interval (Fieller's
interval needs normal means and is unbounded when the denominator's may be near
0), and the bootstrap follows the ratio's skew. It is paired by repetition when
the two methods' repetitions share seeds (the paired seed rule), unpaired
otherwise, from a seeded generator, so a report regenerates byte for byte. With
5 repetitions per method its coverage is below the nominal 95% (about 85% on
synthetic Gaussian sweeps), so it is shown next to the claims as a description
and decides no verdict.

A verdict drawn from runs that did not all converge says so in its row
(:func:`convergence_cell`). "Reproduced" in the report means the measured
verdict is the one Sec. 4.4 states; it is never read off the bands of a figure.
"""

import numpy as np

from raed_ros import paper
from raed_ros.experiment import figures

CONFIDENCE = 0.95
# Student's t, two-sided 95% (0.975 quantile), for 1..30 degrees of freedom.
T_975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
         2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
         2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)
# Student's t, two-sided 90% (0.95 quantile), for 1..30 degrees of freedom.
T_95 = (6.314, 2.920, 2.353, 2.132, 2.015, 1.943, 1.895, 1.860, 1.833, 1.812,
        1.796, 1.782, 1.771, 1.761, 1.753, 1.746, 1.740, 1.734, 1.729, 1.725,
        1.721, 1.717, 1.714, 1.711, 1.708, 1.706, 1.703, 1.701, 1.699, 1.697)
# The equivalence test of 'stable': the change over the p range must lie, with 90%
# confidence (two one-sided 5% tests, TOST), within +-EQUIVALENCE_MARGIN of the method's
# mean at the lowest level. 15% is the project's bound on how far a stable score may move
# (docs/RESULTS.md, "What remains": "the +-15% band").
EQUIVALENCE_MARGIN = 0.15
EQUIVALENCE_CONFIDENCE = 0.90
# The percentile bootstrap of RAED / AE diversity at the highest level: resamples, the
# seed of its generator (a report regenerates identically) and the interval's level.
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
BOOTSTRAP_CONFIDENCE = 0.95
VERDICTS = ('stable', 'falling', 'rising', 'undecided')
# The trends Sec. 4.4 states, per scenario: (method, metric, trend, where it says so).
PAPER_TRENDS = {
    'object_arrangement': (
        ('ae', 'diversity', 'falling', 'Fig. 3a: "decreasing trends in the variance scores"'),
        ('raed', 'diversity', 'stable', 'Fig. 3a: "stable variance scores"'),
        ('raed-lin', 'diversity', 'stable', 'Figs. 3a, 6a: RAED-LIN ~ RAED'),
        ('raed-kl', 'diversity', 'falling', 'Figs. 3a, 6a: "rapid deterioration"'),
        ('raed', 'no_move', 'stable', 'Fig. 6a: "a stable score"'),
        ('ae', 'no_move_both', 'rising', 'Fig. 6b: "a rising proportion"'),
        ('raed-kl', 'no_move', 'rising', 'Figs. 3a, 6a: "rapid deterioration in both"'),
    ),
    'air_hockey': (
        ('ae', 'diversity', 'falling', 'Fig. 3b: "decreasing trends in the variance scores"'),
        ('raed', 'diversity', 'stable', 'Fig. 3b: "stable variance scores"'),
        ('ae', 'no_move', 'rising', 'Fig. 6c: "a rapidly increasing proportion"'),
        ('raed', 'no_move', 'rising', 'Fig. 6c: "a slightly positive trend"'),
    ),
}


def _slope(levels, values):
    levels = np.asarray(levels, dtype=float)
    values = np.asarray(values, dtype=float)
    centred = levels - levels.mean()
    denominator = float(np.sum(centred ** 2))
    return float(np.sum(centred * (values - values.mean())) / denominator)


def _rep_slopes(points_by_rep):
    slopes = []
    for points in points_by_rep.values():
        points = [(p, v) for p, v in points if v is not None and np.isfinite(v)]
        if len({p for p, _ in points}) >= 2:
            slopes.append(_slope(*zip(*points)))
    return slopes


def slope_interval(points_by_rep, confidence=CONFIDENCE):
    """
    Return (slope, low, high) of a metric over p, or None when it cannot be told.

    ``points_by_rep`` maps a repetition to its ``[(level, value), ...]``. Each
    repetition gives its own least-squares slope over p (seeds are paired across
    levels, so a repetition is one paired curve); the slope is their mean and the
    interval Student's t interval of that mean at ``confidence`` (0.95 or 0.90).
    None when fewer than two repetitions have values at two levels or more.
    """
    slopes = _rep_slopes(points_by_rep)
    if len(slopes) < 2:
        return None
    slopes = np.asarray(slopes)
    mean = float(slopes.mean())
    half = (t_quantile(len(slopes) - 1, confidence) * float(slopes.std(ddof=1))
            / np.sqrt(len(slopes)))
    return mean, mean - half, mean + half


def t_quantile(degrees, confidence=CONFIDENCE):
    """Return Student's t quantile of a two-sided ``confidence`` (0.95 or 0.90) interval."""
    if confidence == CONFIDENCE:
        table, normal, tail = T_975, 1.960, 2.4
    elif confidence == EQUIVALENCE_CONFIDENCE:
        table, normal, tail = T_95, 1.645, 1.56
    else:
        raise ValueError(f'confidence: 0.95 or 0.90, got {confidence!r}')
    if degrees <= len(table):
        return table[degrees - 1]
    return normal + tail / degrees  # within 0.002 of the exact value above 30


def verdict(interval, change=None, margin=None):
    """
    Return the verdict of a trend: 'stable', 'falling', 'rising' or 'undecided'.

    ``interval``: (slope, low, high), the 95% slope interval (None: None).
    ``change``: (low, high), the 90% interval of the change over the p range, and
    ``margin`` the equivalence margin (EQUIVALENCE_MARGIN of the mean at the lowest
    level): 'stable' when the change interval lies strictly inside +-margin; else
    'falling' / 'rising' when the slope interval lies below / above 0; else 'undecided'.
    Without ``change`` or a positive ``margin`` stability cannot be shown.
    """
    if interval is None:
        return None
    _, low, high = interval
    if change is not None and margin is not None and margin > 0:
        if -margin < change[0] and change[1] < margin:
            return 'stable'
    if high < 0:
        return 'falling'
    if low > 0:
        return 'rising'
    return 'undecided'


def _points(rows, method, metric):
    points = {}
    for row in rows:
        if row['method'] == method and row.get(metric) is not None:
            points.setdefault(row['rep'], []).append((row['level'], row[metric]))
    return points


def trend(rows, method, metric):
    """Return the (slope, low, high) of ``metric`` over p for ``method``'s rows (95%)."""
    return slope_interval(_points(rows, method, metric))


def assess(rows, method, metric):
    """
    Return the trend test of ``metric`` over p for ``method``'s rows, or None.

    A dict: ``interval`` (slope, low, high; 95%), ``change`` (low, high: the 90%
    slope interval times the p range), ``baseline`` (the mean at the lowest level),
    ``margin`` (EQUIVALENCE_MARGIN x |baseline|), ``verdict`` and ``rows`` (the
    runs it was drawn from).
    """
    points = _points(rows, method, metric)
    interval = slope_interval(points)
    if interval is None:
        return None
    _, low90, high90 = slope_interval(points, EQUIVALENCE_CONFIDENCE)
    used = [r for r in rows if r['method'] == method and r.get(metric) is not None
            and np.isfinite(r[metric])]
    levels = [r['level'] for r in used]
    span = max(levels) - min(levels)
    lowest = [r[metric] for r in used if r['level'] == min(levels)]
    baseline = float(np.mean(lowest))
    margin = EQUIVALENCE_MARGIN * abs(baseline)
    change = (low90 * span, high90 * span)
    return {'interval': interval, 'change': change, 'baseline': baseline, 'margin': margin,
            'verdict': verdict(interval, change, margin), 'rows': used}


def convergence_cell(rows):
    """Return 'k / n' of ``rows`` converged, saying so when not all did (``?``: not told)."""
    told = [r.get('converged') for r in rows]
    converged, unknown = sum(v is True for v in told), sum(v is None for v in told)
    text = f'{converged} / {len(rows)}' + (f' ({unknown} ?)' if unknown else '')
    return text if converged == len(rows) else text + ': not all converged'


def _format(interval, scale):
    if interval is None:
        return 'n/a'
    slope, low, high = (v * scale for v in interval)
    return f'{slope:+.3f} [{low:+.3f}, {high:+.3f}]'


def _format_change(test, scale):
    if test is None:
        return 'n/a'
    low, high = (v * scale for v in test['change'])
    return f'[{low:+.3f}, {high:+.3f}] vs +-{test["margin"] * scale:.3f}'


def _scale(metric):
    return 1.0 if metric == 'diversity' else 100.0


def trends_table(rows, metrics=('diversity', 'no_move', 'no_move_both')):
    """Return the markdown table of every method's trend for each metric it has."""
    metrics = [m for m in metrics if any(r.get(m) is not None for r in rows)]
    header = ['method'] + [f'{m}: slope per unit p [95% CI]; change over p [90% CI] vs '
                           f'+-{EQUIVALENCE_MARGIN:.0%} of p = min mean (no-move in pp)'
                           for m in metrics] + ['runs converged']
    lines = ['| ' + ' | '.join(header) + ' |', '|' + ' --- |' * len(header)]
    for method in figures.methods_in(rows):
        cells = [figures.label(method)]
        for metric in metrics:
            test = assess(rows, method, metric)
            scale = _scale(metric)
            cells.append(f'{_format(test and test["interval"], scale)}; '
                         f'{_format_change(test, scale)}: {(test or {}).get("verdict") or "n/a"}')
        cells.append(convergence_cell([r for r in rows if r['method'] == method]))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def claims(rows):
    """Return [(method, metric, expected, measured verdict, test, source)] of the sweep."""
    scenario = rows[0]['scenario']
    methods = set(figures.methods_in(rows))
    out = []
    for method, metric, expected, source in PAPER_TRENDS.get(scenario, ()):
        if method in methods:
            test = assess(rows, method, metric)
            out.append((method, metric, expected, test and test['verdict'], test, source))
    return out


def claims_table(rows):
    """Return the markdown table of the paper's trend claims, reproduced or not."""
    lines = ['| claim (Sec. 4.4) | method | metric | paper | measured slope [95% CI] | '
             f'change over p [90% CI] vs +-{EQUIVALENCE_MARGIN:.0%} | measured | reproduced | '
             'runs converged |', '|' + ' --- |' * 9]
    for method, metric, expected, measured, test, source in claims(rows):
        scale = _scale(metric)
        outcome = 'n/a' if measured is None else (
            'reproduced' if measured == expected else 'not reproduced')
        converged = convergence_cell(test['rows']) if test else 'n/a'
        lines.append(f'| {source} | {figures.label(method)} | {metric} | {expected} | '
                     f'{_format(test and test["interval"], scale)} | '
                     f'{_format_change(test, scale)} | {measured or "n/a"} | {outcome} | '
                     f'{converged} |')
    return '\n'.join(lines)


def ratio_interval(numerator, denominator, paired, resamples=BOOTSTRAP_RESAMPLES,
                   seed=BOOTSTRAP_SEED, confidence=BOOTSTRAP_CONFIDENCE):
    """
    Return (ratio, low, high): mean(numerator) / mean(denominator), percentile bootstrap.

    ``paired``: the two lists are aligned by repetition (shared seeds) and resampled
    together, one set of repetition indices per resample; else each is resampled on
    its own. ``resamples`` draws from ``numpy.random.default_rng(seed)``, so the
    interval is a function of its inputs and seed.
    """
    top = np.asarray(numerator, dtype=float)
    bottom = np.asarray(denominator, dtype=float)
    if paired and len(top) != len(bottom):
        raise ValueError('paired: numerator and denominator must have one value per repetition')
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(top), (resamples, len(top)))
    other = picks if paired else rng.integers(0, len(bottom), (resamples, len(bottom)))
    with np.errstate(divide='ignore', invalid='ignore'):
        ratios = top[picks].mean(axis=1) / bottom[other].mean(axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(ratios, [tail, 100.0 - tail])
    return float(top.mean() / bottom.mean()), float(low), float(high)


def diversity_ratio(rows, numerator='raed', denominator='ae', metric='diversity'):
    """
    Return the bootstrap of ``numerator`` / ``denominator`` ``metric`` at the highest level.

    The highest level both methods have (p = 1 in a full sweep). Paired by repetition
    when every repetition both have ran with one seed for both (the paired seed rule:
    then only those repetitions), unpaired otherwise. A dict (``level``, ``ratio``,
    ``low``, ``high``, ``paired``, ``rows``), or None with fewer than 2 runs a side.
    """
    def values(method):
        return [r for r in rows if r['method'] == method
                and r.get(metric) is not None and np.isfinite(r[metric])]
    levels = {r['level'] for r in values(numerator)} & {r['level'] for r in values(denominator)}
    if not levels:
        return None
    level = max(levels)
    top = {r['rep']: r for r in values(numerator) if r['level'] == level}
    bottom = {r['rep']: r for r in values(denominator) if r['level'] == level}
    common = sorted(set(top) & set(bottom))
    paired = len(common) >= 2 and all(
        top[rep].get('seed') is not None and top[rep].get('seed') == bottom[rep].get('seed')
        for rep in common)
    if paired:
        top = {rep: top[rep] for rep in common}
        bottom = {rep: bottom[rep] for rep in common}
    if len(top) < 2 or len(bottom) < 2:
        return None
    reps_top, reps_bottom = sorted(top), sorted(bottom)
    ratio, low, high = ratio_interval([top[rep][metric] for rep in reps_top],
                                      [bottom[rep][metric] for rep in reps_bottom], paired)
    return {'level': level, 'ratio': ratio, 'low': low, 'high': high, 'paired': paired,
            'rows': [top[rep] for rep in reps_top] + [bottom[rep] for rep in reps_bottom]}


def ratio_line(rows, numerator='raed', denominator='ae'):
    """Return the report's line on ``numerator`` / ``denominator`` diversity, or ''."""
    result = diversity_ratio(rows, numerator, denominator)
    if result is None:
        return ''
    top, bottom = figures.label(numerator), figures.label(denominator)
    how = ('paired by repetition (the methods share their seeds)' if result['paired']
           else 'unpaired (the methods ran with different seeds)')
    counts = [sum(r['method'] == m for r in result['rows']) for m in (numerator, denominator)]
    text = (f'{top} / {bottom} diversity at p = {result["level"]:g} (ratio of the means): '
            f'{result["ratio"]:.3f} [{result["low"]:.3f}, {result["high"]:.3f}], '
            f'{BOOTSTRAP_CONFIDENCE:.0%} percentile bootstrap, {BOOTSTRAP_RESAMPLES:,} resamples '
            f'(seed {BOOTSTRAP_SEED}), {how}, {counts[0]} + {counts[1]} runs')
    stated = paper.PAPER_DIVERSITY_AT_P1.get(rows[0]['scenario'], {})
    if result['level'] == 1.0 and numerator in stated and denominator in stated:
        text += (f'; paper (medians): {stated[numerator]} / {stated[denominator]} = '
                 f'{stated[numerator] / stated[denominator]:.3f}')
    return text + f'; runs converged: {convergence_cell(result["rows"])}.'
