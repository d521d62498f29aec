"""``raed bench train`` prints JSON lines ending with the summary the issue names."""

import json

import pytest
from raed_ros import cli


def test_bench_train_prints_json_lines_and_the_summary(capsys):
    assert cli.main(['bench', 'train', '--samples', '40', '--threads', '1']) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    summary = lines[-1]['summary']
    assert set(summary) == {'raed_epoch_s', 'ae_epoch_s', 'baseline_raed_epoch_s', 'speedup',
                            'threads'}
    assert summary['threads'] == 1 and summary['raed_epoch_s'] > 0
    assert summary['speedup'] == pytest.approx(
        summary['baseline_raed_epoch_s'] / summary['raed_epoch_s'], rel=1e-2)
    paths = {(r['method'], r['path']) for r in lines if 'method' in r}
    assert paths == {('raed', 'baseline'), ('raed', 'fast'), ('ae', 'fast')}
    assert all(r['samples'] == 40 for r in lines if 'method' in r)
