"""The no-move training study: its size-matched fill, its rows, its generated block."""

import pathlib

import numpy as np
import pytest

from raed_ros.experiment import no_move_training, recorded, report
from test_experiment_learning_curve import assert_report_rebuilds_block


def test_the_fill_takes_the_largest_l_that_keeps_the_size():
    # Points 0, 1, ..., 9 on a line, tried in order: below L = 1 all ten are kept,
    # from 1 up to (not including) 2 every other one, so the largest L keeping five is 2.
    bds = np.arange(10, dtype=float)[:, None]
    kept, threshold = no_move_training.size_matched_fill(bds, np.arange(10), 5)
    assert list(kept) == [0, 2, 4, 6, 8]
    assert threshold == pytest.approx(2.0, abs=1e-9)
    # The order decides which members: the same fill tried backwards.
    kept, _ = no_move_training.size_matched_fill(bds, np.arange(10)[::-1], 5)
    assert list(kept) == [9, 7, 5, 3, 1]


def test_a_fill_larger_than_the_candidates_keeps_every_distinct_bd():
    bds = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    kept, threshold = no_move_training.size_matched_fill(bds, np.array([2, 0, 1]), 5)
    assert list(kept) == [2, 0] and threshold == 0.0


def test_recorded_rows_rebuild_the_block(tmp_path, capsys):
    rows_path = tmp_path / 'rows.jsonl'
    assert no_move_training.main(['--controllers', '30', '--fill', '5', '--epochs', '2,1',
                                  '--seed', '3', '--record', str(rows_path)]) == 0
    printed = capsys.readouterr().out.splitlines()
    rows = recorded.read_rows(rows_path)
    assert [r['epochs'] for r in rows] == [1, 2]
    assert printed[2:] == [no_move_training.table_row(r) for r in rows]
    first = rows[0]
    assert (first['method'], first['stochasticity'], first['seed']) == ('raed', 0.0, 3)
    # The preset's training settings, on every controller.
    assert (first['batch_size'], first['learning_rate']) == (32, 1e-3)
    assert rows[0]['share_no_move'] == rows[1]['share_no_move']
    assert first['trained_on'] == 24 and first['held_out_relative_error'] > 0
    for row in rows:
        assert row['fill_size'] >= 5 and 0.0 <= row['fill_no_move'] <= 1.0
        assert row['precision']['device'] == 'cpu' and row['precision']['cpu_model']
    assert_report_rebuilds_block(no_move_training, 'no_move_training', rows_path, tmp_path)


def test_a_penalty_weight_other_than_the_papers_is_recorded_and_named(tmp_path, capsys):
    rows_path = tmp_path / 'rows.jsonl'
    assert no_move_training.main(['--method', 'raed-lin', '--controllers', '10', '--fill', '3',
                                  '--epochs', '1', '--set', 'training.penalty_weight=1600',
                                  '--record', str(rows_path)]) == 0
    capsys.readouterr()
    row, = recorded.read_rows(rows_path)
    assert row['penalty_weight'] == 1600
    assert no_move_training.table_row(row).startswith('| raed-lin (P x 1600) | 0 | 0 |')
    # The paper's weight, and a method without P, keep their plain names.
    assert no_move_training.table_row(dict(row, penalty_weight=1.0)).startswith('| raed-lin |')
    assert no_move_training.table_row(dict(row, method='raed')).startswith('| raed |')


def test_bad_arguments_are_refused_with_the_reason(capsys):
    with pytest.raises(SystemExit) as exit_info:
        no_move_training.main(['--epochs', '0,3'])
    assert exit_info.value.code == 2
    assert '--epochs: every entry must be >= 1' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        no_move_training.main(['--controllers', '5'])
    assert '--controllers must be >= 10' in capsys.readouterr().err


def test_the_committed_rows_give_the_committed_table():
    root = pathlib.Path(__file__).resolve().parents[1]
    rows = recorded.read_rows(root / 'docs' / 'data' / 'no_move_training' / 'rows.jsonl')
    page = report.block_pages(root / 'docs')['no_move_training'].read_text()
    assert {r['method'] for r in rows} == {'ae', 'raed', 'raed-lin'}
    assert ('<!-- begin generated: no_move_training -->\n' + no_move_training.table(rows)
            + '\n<!-- end generated: no_move_training -->') in page
