"""``raed bench search`` prints JSON lines ending with the issue's summary keys."""

import json

from raed_ros import cli


def test_bench_search_prints_its_summary_last(capsys):
    # A small collection and no preset run keep this a format check, not a benchmark.
    status = cli.main(['bench', 'search', '--size', '600', '--repeats', '1',
                       '--run-iterations', '0'])
    assert status == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    summary = lines[-1]['summary']
    assert set(summary) == {'add_256_into_8000_s', 'rebuild_8000_s', 'search_share'}
    assert summary['add_256_into_8000_s'] > 0 and summary['rebuild_8000_s'] > 0
    steps = {line.get('step'): line for line in lines}
    assert steps['rebuild']['collection'] == 600
    assert 0 < steps['rebuild']['kept'] <= 600
