"""A sweep's committed data folder rebuilds the report's blocks and figures alone."""

import csv
import json

import numpy as np
import pytest

from raed_ros import cli
from raed_ros.experiment import data, report, summary, sweep
from raed_ros.models import make_representation, TrainingConfig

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
    if level == 1.0:
        # What the Appendix A grid needs: the saved model and the collection.
        observations = np.zeros((12, 40, 40), dtype=np.float32)
        observations[:, 10:14, 5:30] = 1.0
        observations[np.arange(12), 30, np.arange(12)] = 1.0
        moved = (np.arange(12) % 3 != 0)[:, None]
        np.savez(run_dir / 'collection.npz', controllers=rng.random((12, 4)),
                 observations=observations, clean_moved=moved,
                 clean_trajectories=rng.uniform(1, 4, (12, 100, 2)))
        make_representation(method, 'air_hockey', TrainingConfig(device='cpu'),
                            seed=rep).save(run_dir / 'model.pt')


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
    assert cli.main(['experiment', '--report', str(out), '--results', str(full_page),
                     '--export', str(dest)]) == 0
    assert data.is_data_folder(dest) and not data.is_data_folder(out)
    assert sorted(p.name for p in (dest / 'runs').iterdir())[0] == 'ae_p0.000_rep0.json'
    # Only the committed folder from now on: the sweep directory is gone.
    for path in sorted(out.rglob('*'), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()
    assert sweep.write_report(dest, data_page, tmp_path / 'docs' / 'figures', 'air_hockey') == 0
    # The same block, but for the behaviour figure (it needs the collections).
    full = _generated(full_page)
    assert '![trajectories](figures/trajectories.png)\n\n' in full
    assert _generated(data_page).replace('figures/', 'figures/') == \
        full.replace('![trajectories](figures/trajectories.png)\n\n', '')
    # The grid's runs: AE's and RAED's median-diversity run at p = 1.
    appendix = sorted(p.name.split('_rep')[0] for p in (dest / 'runs').glob('*.appendix.npz'))
    assert appendix == ['ae_p1.000', 'raed_p1.000']
    examples = data.data_examples(dest, summary.read_csv(dest / 'summary.csv'))
    predictions = examples['raed'][1]
    assert predictions.shape == (4, 40, 40) and predictions.dtype == np.uint8
    assert examples['ae'][2][:, 10:14, 5:30].all() and examples['ae'][2].sum() == 4 * 101
    for name in ('diversity.png', 'no_move.png', 'curves.png', 'appendix_a.png'):
        assert (dest / 'figures' / name).is_file()
        assert (tmp_path / 'docs' / 'figures' / name).is_file()
    text = data_page.read_text()
    # Converged: rep 0 settled at 30, reps 1 and 2 still rise 1% per iteration.
    assert '| 1 / 3 |' in text
    assert 'bfloat16, 1 torch thread(s), Intel(R) Xeon(R) Platinum 8480C' in text
    assert '| Fig. 3b: "stable variance scores" | RAED | diversity | stable |' in text
    raed_claim = next(line for line in text.splitlines() if 'stable variance' in line)
    assert raed_claim.endswith('| stable | reproduced | 3 / 9: not all converged |')
    ae_claim = next(line for line in text.splitlines() if 'decreasing trends' in line)
    assert ae_claim.endswith('| falling | reproduced | 3 / 9: not all converged |')
    # Both methods' repetition r ran with seed r: the ratio at p = 1 is paired.
    assert 'RAED / AE diversity at p = 1 (ratio of the means): ' in text
    assert 'paired by repetition (the methods share their seeds), 3 + 3 runs' in text


def test_rows_carry_convergence_from_metrics_when_the_summary_lacks_it(tmp_path):
    out = _sweep(tmp_path)
    rows = summary.collect_rows(out)
    by_rep = {r['rep']: r['converged'] for r in rows if r['method'] == 'ae'}
    assert by_rep == {0: True, 1: False, 2: False}
    back = summary.read_csv(summary.write_csv(rows, tmp_path / 'summary.csv'))
    assert back == rows and back[0]['cpu_bf16'] == 'amx' and back[0]['threads'] == 1


def _blocks(page):
    """Return {name: text} of the page's generated blocks."""
    import re
    pattern = r'<!-- begin generated: (\S+) -->(.*?)<!-- end generated: \1 -->'
    return {m[1]: m[2] for m in re.finditer(pattern, page.read_text(), re.S)}


@pytest.mark.slow
def test_every_committed_sweep_rebuilds_its_block_of_results_md(tmp_path):
    # docs/data/<sweep>/ is what backs the blocks of docs/RESULTS.md and
    # docs/investigations/*.md: rebuilt from the folder alone into a copy of the page that
    # holds it (at the same place under docs/, so its figure links are the same), each
    # block is what the page holds, but for the behaviour figure (it needs the
    # collections, which are not committed).
    import pathlib
    import shutil
    root = pathlib.Path(__file__).resolve().parents[1]
    folders = [f for f in sorted((root / 'docs' / 'data').iterdir())
               if (f / 'summary.csv').is_file() and (f / 'sweep.json').is_file()]
    assert folders, 'no committed sweep under docs/data'
    pages = report.block_pages(root / 'docs')
    for folder in folders:
        assert folder.name in pages, f'{folder.name}: no page under docs/ holds its block'
        committed = _blocks(pages[folder.name])
        copy = tmp_path / folder.name
        shutil.copytree(folder, copy)
        page = tmp_path / pages[folder.name].relative_to(root)
        page.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(pages[folder.name], page)
        assert cli.main(['experiment', '--report', str(copy), '--results', str(page),
                         '--figures-to', str(tmp_path / 'docs' / 'figures' / folder.name),
                         '--block', folder.name]) == 0
        rebuilt = _blocks(page)[folder.name]
        behaviour = {'![trajectories]', '![positions]'}
        expected = '\n'.join(line for line in committed[folder.name].splitlines()
                             if not any(line.startswith(b) for b in behaviour))
        rebuilt = '\n'.join(line for line in rebuilt.splitlines()
                            if not any(line.startswith(b) for b in behaviour))
        assert rebuilt.split() == expected.split(), folder.name
