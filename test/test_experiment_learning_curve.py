"""The learning-curve table: recorded as JSON lines, regenerated into its block."""

import json

import numpy as np

from raed_ros.experiment import learning_curve, recorded, report


def test_recorded_rows_rebuild_the_block(tmp_path, capsys):
    run_dir = tmp_path / 'sweep' / 'runs' / 'ae_p0.000_rep0'
    run_dir.mkdir(parents=True)
    (run_dir / 'summary.json').write_text(json.dumps(
        {'scenario': 'object_arrangement', 'method': 'ae'}))
    rng = np.random.default_rng(0)
    observations = (rng.random((80, 40, 40)) < 0.05).astype(np.float32)
    np.savez(run_dir / 'collection.npz', controllers=rng.random((80, 8)),
             observations=observations)
    rows_path = tmp_path / 'rows.jsonl'
    assert learning_curve.main([str(run_dir), '--epochs', '1,2', '--samples', '40',
                                '--held-out', '20', '--record', str(rows_path),
                                '--set', 'batch_size=32']) == 0
    printed = capsys.readouterr().out.splitlines()
    rows = recorded.read_rows(rows_path)
    assert [r['epochs'] for r in rows] == [1, 2]
    assert rows[0]['run'] == 'sweep: ae_p0.000_rep0' and rows[0]['batch_size'] == 32
    assert printed[2:] == [learning_curve.table_row(r) for r in rows]
    assert_report_rebuilds_block(learning_curve, 'learning_curve', rows_path, tmp_path)


def assert_report_rebuilds_block(tool, block, rows_path, tmp_path):
    """``tool.main(['--report', ROWS, '--results', PAGE])`` replaces a stale ``block``."""
    rows = recorded.read_rows(rows_path)
    page = tmp_path / 'RESULTS.md'
    page.write_text(f'intro\n\n<!-- begin generated: {block} -->\nSTALE TABLE\n'
                    f'<!-- end generated: {block} -->\n\nafter\n')
    assert tool.main(['--report', str(rows_path), '--results', str(page)]) == 0
    text = page.read_text()
    assert 'STALE TABLE' not in text and text.endswith('after\n')
    assert tool.table(rows) in text
    assert report.splice(text, block, tool.table(rows)) == text


def test_the_committed_rows_give_the_committed_table():
    # The learning-curve block (docs/investigations/cpu-preset.md) is exactly the table
    # of the committed rows.
    import pathlib
    root = pathlib.Path(__file__).resolve().parents[1]
    rows = recorded.read_rows(root / 'docs' / 'data' / 'learning_curve' / 'rows.jsonl')
    page = report.block_pages(root / 'docs')['learning_curve'].read_text()
    assert len(rows) == 48
    assert ('<!-- begin generated: learning_curve -->\n' + learning_curve.table(rows)
            + '\n<!-- end generated: learning_curve -->') in page
