"""A sweep's committed data folder rebuilds the report's blocks and figures alone."""

import csv
import json

import numpy as np

from raed_ros.experiment import data, summary, sweep

PRECISION = {'device': 'cpu', 'dtype': 'bfloat16', 'threads': 1,
             'cpu_model': 'Intel(R) Xeon(R) Platinum 8480C', 'cpu_bf16': 'amx', 'torch': '2'}


def _write_run(out, method, level, rep, rng):
    name = f'{method}_p{level:.3f}_rep{rep}'
    run_dir = summary.runs_dir(out) / name
    run_dir.mkdir(parents=True)
    final = (1.2 if method == 'raed' else 1.2 - 0.4 * level) + 0.02 * rng.standard_normal()
    settle = 30 if rep == 0 else 60          # rep 1 is still rising at its end
    with open(run_dir / 'metrics.csv', 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['iteration', 'collection_size', 'l', 'diversity', 'no_move'])
        for it in range(1, 61):
            value = final - 0.01 * max(0, settle - it)
            measured = it % 10 == 0
            writer.writerow([it, min(1000, 40 * it), 0.1, value if measured else '',
                             0.1 * level if measured else ''])
    record = {'scenario': 'air_hockey', 'method': method, 'stochasticity': level,
              'seed': rep, 'iterations': 60, 'collection_size': 1000, 'wall_s': 60.0,
              'diversity': final, 'no_move': 0.1 * level + 0.01 * rep,
              'diversity_as_happened': final, 'no_move_as_happened': 0.1,
              'precision': PRECISION}
    (run_dir / 'summary.json').write_text(json.dumps(record))


def _sweep(tmp_path):
    out = tmp_path / 'ah_sweep'
    rng = np.random.default_rng(0)
    for method in ('ae', 'raed'):
        for level in (0.0, 0.5, 1.0):
            for rep in range(3):
                _write_run(out, method, level, rep, rng)
    return out


def _generated(page):
    text = page.read_text()
    return text[text.index('<!-- begin generated'):]


def test_the_data_folder_alone_rebuilds_the_same_tables(tmp_path):
    out = _sweep(tmp_path)
    dest = tmp_path / 'docs' / 'data' / 'ah_sweep'
    full_page, data_page = tmp_path / 'full.md', tmp_path / 'docs' / 'RESULTS.md'
    assert sweep.write_report(out, full_page, export=dest) == 0
    assert data.is_data_folder(dest) and not data.is_data_folder(out)
    assert sorted(p.name for p in (dest / 'runs').iterdir())[0] == 'ae_p0.000_rep0.json'
    # Only the committed folder from now on: the sweep directory is gone.
    for path in sorted(out.rglob('*'), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()
    assert sweep.write_report(dest, data_page, tmp_path / 'docs' / 'figures', 'air_hockey') == 0
    assert _generated(data_page).replace('docs/figures', 'figures') == \
        _generated(full_page).replace('figures', 'figures')
    for name in ('diversity.png', 'no_move.png', 'curves.png'):
        assert (dest / 'figures' / name).is_file()
        assert (tmp_path / 'docs' / 'figures' / name).is_file()
    text = data_page.read_text()
    # Converged: rep 0 settled at 30, reps 1 and 2 still rise 1% per iteration.
    assert '| 1 / 3 |' in text
    assert 'bfloat16, 1 torch thread(s), Intel(R) Xeon(R) Platinum 8480C' in text
    assert '| Fig. 3b: "stable variance scores" | RAED | diversity | flat |' in text
    ae_claim = next(line for line in text.splitlines() if 'decreasing trends' in line)
    assert ae_claim.endswith('| falling | reproduced |')


def test_rows_carry_convergence_from_metrics_when_the_summary_lacks_it(tmp_path):
    out = _sweep(tmp_path)
    rows = summary.collect_rows(out)
    by_rep = {r['rep']: r['converged'] for r in rows if r['method'] == 'ae'}
    assert by_rep == {0: True, 1: False, 2: False}
    back = summary.read_csv(summary.write_csv(rows, tmp_path / 'summary.csv'))
    assert back == rows and back[0]['cpu_bf16'] == 'amx' and back[0]['threads'] == 1
