"""`raed render` writes the Fig. 2 style PNGs; `raed bench sim` ends with its summary line."""

import json

from raed_ros import cli


def test_render_writes_every_png(tmp_path, capsys):
    for scenario in ('object_arrangement', 'air_hockey'):
        assert cli.main(['render', '--scenario', scenario, '--out', str(tmp_path)]) == 0
        for suffix in ('start', 'pushing', 'observation', 'observation_distraction', 'figure'):
            path = tmp_path / f'{scenario}_{suffix}.png'
            assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
            assert path.stat().st_size > 2000


def test_bench_sim_prints_json_lines_ending_with_the_summary(capsys):
    assert cli.main(['bench', 'sim', '--episodes', '8', '--single', '4', '--workers', '2']) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    summary = lines[-1]['summary']
    assert set(summary) == {'air_hockey', 'object_arrangement', 'hz', 'cores'}
    for scenario in ('air_hockey', 'object_arrangement'):
        assert set(summary[scenario]) == {'episodes_per_s', 'single_episodes_per_s'}
        assert summary[scenario]['episodes_per_s'] > 0
    assert summary['hz'] == 100
    assert all(line['identical_outcomes'] for line in lines[:-1])
