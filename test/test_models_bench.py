"""``raed bench train`` prints JSON lines ending with the summary the issue names."""

import json

from raed_ros import cli


def test_bench_train_prints_json_lines_and_the_summary(capsys):
    assert cli.main(['bench', 'train', '--samples', '40', '--threads', '1']) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    summary = lines[-1]['summary']
    assert set(summary) == {'raed_epoch_s', 'ae_epoch_s', 'baseline_raed_epoch_s', 'speedup',
                            'threads'}
    assert summary['threads'] == 1 and summary['raed_epoch_s'] > 0
    # The printed times are rounded to 1 ms (the speedup is taken before rounding), so
    # the ratio of the printed times only bounds it; with 40 samples an epoch is ~20 ms.
    half_ms = 0.0005
    baseline, fast = summary['baseline_raed_epoch_s'], summary['raed_epoch_s']
    low = (baseline - half_ms) / (fast + half_ms)
    high = (baseline + half_ms) / max(fast - half_ms, 1e-9)
    assert low - 1e-3 <= summary['speedup'] <= high + 1e-3
    paths = {(r['method'], r['path']) for r in lines if 'method' in r}
    assert paths == {('raed', 'baseline'), ('raed', 'fast'), ('ae', 'fast')}
    assert all(r['samples'] == 40 for r in lines if 'method' in r)
