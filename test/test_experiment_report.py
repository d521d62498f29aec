"""Summary rows, statistics, report splicing and the progress bar, on hand-made runs."""

import io
import json

import numpy as np
import pytest

from raed_ros.aurora import metrics
from raed_ros.experiment import figures, progress, report, summary


def _write_run(out, name, method, level, seed, diversity, no_move, wall_s=10.0):
    run_dir = summary.runs_dir(out) / name
    run_dir.mkdir(parents=True)
    record = {'scenario': 'object_arrangement', 'method': method, 'stochasticity': level,
              'seed': seed, 'iterations': 20, 'collection_size': 100, 'wall_s': wall_s,
              'diversity': diversity, 'no_move': no_move, 'no_move_both': no_move * 2,
              'diversity_as_happened': diversity / 2, 'no_move_as_happened': no_move,
              'no_move_both_as_happened': no_move}
    (run_dir / 'summary.json').write_text(json.dumps(record))
    return run_dir


def test_rows_come_from_finished_runs_only_and_survive_csv(tmp_path):
    _write_run(tmp_path, 'raed_p1.000_rep0', 'raed', 1.0, 11, 0.5, 0.02)
    _write_run(tmp_path, 'ae_p1.000_rep1', 'ae', 1.0, 12, 0.3, 0.01)
    (summary.runs_dir(tmp_path) / 'ae_p1.000_rep0').mkdir()  # still running: no summary.json
    rows = summary.collect_rows(tmp_path)
    assert [(r['method'], r['rep']) for r in rows] == [('ae', 1), ('raed', 0)]
    path = summary.write_csv(rows, tmp_path / 'summary.csv')
    back = summary.read_csv(path)
    assert back == rows
    assert list(back[0]) == list(summary.COLUMNS)


def test_a_run_whose_summary_disagrees_with_its_name_is_an_error(tmp_path):
    _write_run(tmp_path, 'raed_p0.500_rep0', 'ae', 0.5, 1, 0.5, 0.0)
    with pytest.raises(ValueError, match='says ae'):
        summary.collect_rows(tmp_path)


def _rows(values_by_method):
    rows = []
    for method, values in values_by_method.items():
        for level in (0.0, 1.0):
            for rep, value in enumerate(values):
                rows.append({'scenario': 'object_arrangement', 'method': method, 'level': level,
                             'rep': rep, 'seed': rep, 'diversity': value * (1 + level),
                             'no_move': value / 100, 'no_move_both': None,
                             'diversity_as_happened': value, 'no_move_as_happened': None,
                             'no_move_both_as_happened': None, 'collection_size': 100,
                             'iterations': 10, 'wall_s': 60.0 + rep, 'run': f'{method}{rep}'})
    return rows


def test_quartiles_and_tables_match_numpy():
    values = [0.1, 0.4, 0.2, 0.9, 0.3]
    rows = _rows({'ae': values, 'raed': [0.5, 0.6, 0.7]})
    levels, q1, median, q3 = figures.quartiles(rows, 'ae', 'diversity')
    assert list(levels) == [0.0, 1.0]
    expected = np.percentile(np.array(values) * 2, [25, 50, 75])
    assert np.allclose([q1[1], median[1], q3[1]], expected)
    table = report.paper_table(rows)
    cell = f'{expected[1]:.3f} [{expected[0]:.3f}, {expected[2]:.3f}]'
    assert f'| diversity | AE | 1 | {cell} | 5 |' in table
    assert '| 0.31 |' in table and '| 0.55 |' in table  # Sec. 4.4 next to the measurement
    # no-move at p=0 in percentage points: median of values (in %) for RAED = 0.6 pp
    assert '| no-move, any object (pp) | RAED | 0 | 0.60 [0.55, 0.65] | 3 | 2.53 |' in table
    assert figures.typical_run(rows, 'ae', 1.0)['rep'] == 4  # median of 5 = 0.3 at rep 4


def test_estimate_scales_measured_time_per_iteration():
    rows = _rows({'ae': [0.1, 0.2]})  # 60 s and 61 s for 10 iterations
    table = report.estimate_table(rows, jobs=2, iterations=100)
    # 6.05 s / iteration x 100 iterations = 605 s per run; x 25 runs / 2 jobs = 7562 s
    assert '| AE | 4 | 10m05s | 100 | 2h06m |' in table
    # The paper's other arrangement methods, not run, are priced like what was measured.
    assert '| RAED-KLPENALTY | 0 (priced as the mean) | 10m05s | 100 | 2h06m |' in table
    assert table.endswith('| all (4 methods) | | | | 8h24m (336% of the 2h30m target) |')


def test_estimate_is_not_set_by_a_few_slowed_runs():
    rows = _rows({'ae': [0.1, 0.2, 0.3]})   # 60, 61, 62 s for 10 iterations, at 2 levels
    rows[0]['wall_s'] = 600.0               # one run shared the machine with a benchmark
    table = report.estimate_table(rows, jobs=2, iterations=10)
    # median of 600, 61, 62, 60, 61, 62 s: 61.5 s (the mean would be 151 s)
    assert f'| AE | 6 | {report.format_duration(61.5)} | 10 |' in table


def test_splice_replaces_only_its_block():
    page = 'intro\n\n<!-- begin generated: a -->\nold\n<!-- end generated: a -->\n\noutro\n'
    page = report.splice(page, 'a', 'new table')
    assert 'old' not in page and 'new table' in page and page.startswith('intro')
    assert page.rstrip().endswith('outro')
    page = report.splice(page, 'b', 'second')
    assert report.splice(page, 'b', 'second') == page
    assert page.index('new table') < page.index('second')


def test_progress_bar_reports_eta_from_this_sessions_rate():
    now = [0.0]
    stream = io.StringIO()
    bar = progress.ProgressBar(4, 400, stream=stream, clock=lambda: now[0])
    assert bar.line(1, 0, 100).endswith('ETA ?')  # 100 iterations were done before
    now[0] = 60.0
    line = bar.line(2, 1, 200)  # 100 new iterations in 60 s, 200 left -> 2 minutes
    assert 'runs 2/4 (1 failed)' in line and 'iterations 200/400' in line
    assert line.endswith('1m00s ETA 2m00s')
    bar.update(2, 1, 200)
    assert stream.getvalue().count('\n') == 1


def test_settings_table_states_every_departure_from_the_defaults():
    defaults = {'aurora.iterations': 15000, 'aurora.target_size': 8000,
                'aurora.batch_size': 256, 'training.max_epochs': 5000,
                'training.max_train_samples': None, 'cell.hz': 100, 'seed': 0}
    used = dict(defaults, **{'aurora.iterations': 300, 'training.max_train_samples': 2000,
                             'seed': 7})
    table = report.settings_table(used, defaults)
    assert '| `aurora.iterations` | 300 | 15000 |' in table
    assert '| `aurora.batch_size` | 256 | 256 |' in table  # key setting, kept
    assert '| `training.max_train_samples` | 2000 | None |' in table
    assert 'cell.hz' not in table and 'seed' not in table  # unchanged / per run


def test_the_table_says_when_runs_settled_once_they_record_it(tmp_path):
    # A run with curves in metrics.csv and no settling point in its summary.json
    # (a run made before the field existed) gets it from its curves.
    run_dir = _write_run(tmp_path, 'raed_p1.000_rep0', 'raed', 1.0, 11, 0.5, 0.02)
    lines = ['iteration,collection_size,diversity']
    lines += [f'{i},{min(100, 10 * i)},{"" if i % 2 else min(1.0, 0.1 * i)}'
              for i in range(1, 21)]
    (run_dir / 'metrics.csv').write_text('\n'.join(lines) + '\n')
    rows = summary.collect_rows(tmp_path)
    # Diversity reaches 1.0 at 10 and the size 100 at 10: both inside 3% from 10 on.
    assert rows[0]['settled_at'] == 10
    assert summary.read_csv(summary.write_csv(rows, tmp_path / 'summary.csv')) == rows
    assert 'settled at' in report.cells_table(rows).splitlines()[0]
    assert '| 10 |' in report.cells_table(rows)
    # Older sweeps (no settling points recorded) keep their columns.
    assert 'settled at' not in report.cells_table(_rows({'ae': [0.1, 0.2]}))


def test_the_stopping_table_says_how_the_runs_stood_at_shorter_lengths():
    # Two runs measured every 10 iterations up to 60: run 0's diversity rises to
    # iteration 40 and then stays, run 1's rises to the end; both sizes stay at 100.
    iterations = list(range(10, 61, 10))
    curves = {}
    for rep, plateau in enumerate((40, 60)):
        curves[f'raed{rep}'] = {'iteration': iterations, 'collection_size': [100.0] * 6,
                                'diversity': [0.1 * min(it, plateau) / 10 for it in iterations],
                                'no_move': [0.5 - it / 200 + 0.1 * rep for it in iterations]}
    assert report.stopping_points(curves) == iterations
    # At its own end a run's verdict is its convergence over the whole curve.
    whole = metrics.convergence(iterations, {k: curves['raed0'][k] for k in metrics.CURVE_KEYS})
    verdict, diversity, no_move = report.stopped_at(curves['raed0'], 60)
    assert verdict == whole and verdict['converged'] is True
    assert diversity == pytest.approx(0.4) and no_move == pytest.approx(0.2)
    # Cut at 30, run 0 was still rising (0.2 at 20, 0.3 at 30), so not converged.
    verdict, diversity, _ = report.stopped_at(curves['raed0'], 30)
    assert verdict['converged'] is False and diversity == pytest.approx(0.3)
    assert report.stopped_at(curves['raed1'], 60)[0]['converged'] is False
    rows = [{'scenario': 'air_hockey', 'method': 'raed', 'level': 1.0, 'rep': rep,
             'run': f'raed{rep}', 'settled_at': 40 if rep == 0 else 60} for rep in (0, 1)]
    table = report.stopping_table(rows, curves).splitlines()
    assert len(table) == 2 + 6
    assert table[-1] == '| RAED | 1 | 60 | 2 | 1 / 2 | 0.500 [0.450, 0.550] | 25.0 [22.5, 27.5] |'
    assert table[4].startswith('| RAED | 1 | 30 | 2 | 0 / 2 | 0.300 ')


def test_the_curves_figure_adds_a_no_move_row_where_runs_record_it(tmp_path):
    import matplotlib.image
    rows = [{'scenario': 'air_hockey', 'method': 'raed', 'level': 0.0, 'run': 'raed0',
             'converged': True}]
    curve = {'iteration': [10, 20], 'collection_size': [50.0, 100.0], 'diversity': [0.5, 0.6]}
    heights = []
    for name, extra in (('two', {}), ('three', {'no_move': [0.4, None]})):
        path = figures.curves_figure(rows, {'raed0': {**curve, **extra}}, tmp_path / f'{name}.png')
        heights.append(matplotlib.image.imread(str(path)).shape[0])
    assert heights[1] / heights[0] == pytest.approx(1.5, rel=0.02)
