"""raed bench scene: bounce counting, trail contact and the per-gain scene statistics."""

import json

import numpy as np
import pytest

from raed_ros import cli, paper
from raed_ros.bench import scene

DT = 0.01


def _straight(start, velocity, steps):
    return np.asarray(start) + np.outer(np.arange(steps), velocity) * DT


def test_wall_bounces_count_reversals_at_walls_only():
    # A puck hitting the right wall (x = 4.75 at contact) once, then gliding left.
    low, high = paper.OBJECT_RADIUS, paper.TABLE_SIZE[0] - paper.OBJECT_RADIUS
    inbound = _straight((4.0, 2.0), (1.0, 0.0), 76)            # reaches x = 4.75
    outbound = _straight((high, 2.0), (-0.8, 0.0), 100)[1:]
    assert scene.wall_bounces(np.concatenate([inbound, outbound]), DT) == 1
    # The same reversal in mid-table (an arm strike) is no wall bounce.
    inbound = _straight((1.5, 2.0), (1.0, 0.0), 50)
    outbound = _straight(inbound[-1], (-0.8, 0.0), 50)[1:]
    assert scene.wall_bounces(np.concatenate([inbound, outbound]), DT) == 0
    # A corner bounce reverses both components: two bounces.
    inbound = _straight((low + 0.5, low + 0.5), (-1.0, -1.0), 51)
    outbound = _straight(inbound[-1], (0.8, 0.8), 20)[1:]
    assert scene.wall_bounces(np.concatenate([inbound, outbound]), DT) == 2
    assert scene.wall_bounces(np.zeros((2, 2)), DT) == 0


def test_trails_touch_when_they_overlap_or_are_neighbours():
    first = np.zeros((40, 40), dtype=bool)
    first[10, 5:20] = True
    second = np.zeros((40, 40), dtype=bool)
    second[12, 5:20] = True                       # one empty row between: apart
    assert not scene.trails_touch(first, second)
    second[11, 20] = True                         # diagonal neighbour of (10, 19)
    assert scene.trails_touch(first, second) and scene.trails_touch(second, first)
    assert scene.trails_touch(first, first)


def test_a_slower_servo_gives_shorter_trails_on_the_same_controllers():
    controllers = np.random.default_rng(3).random((24, paper.CONTROLLER_DIM_AIR_HOCKEY))
    slow = scene.measure_gain(0.3, controllers, seed=1)
    fast = scene.measure_gain(5.0, controllers, seed=1)
    for record in (slow, fast):
        assert record['controllers'] == 24
        for key in ('struck_share', 'lit_pixel_share', 'table_share_visited',
                    'trails_touch_share', 'random_dominated_share'):
            assert 0.0 <= record[key] <= 1.0
    assert slow['struck_share'] > 0.2 and fast['struck_share'] > 0.2
    assert slow['lit_pixel_share'] < fast['lit_pixel_share']
    assert slow['wall_bounces'] < fast['wall_bounces']


def test_cli_prints_records_and_the_summary(capsys):
    assert cli.main(['bench', 'scene', '--controllers', '3', '--gains', '0.3,1']) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r['gain'] for r in lines[:-1]] == [0.3, 1.0]
    summary = lines[-1]['summary']
    assert set(summary['gains']) == {'0.3', '1'}
    assert set(summary['gains']['1']) == {'struck_share', 'lit_pixel_share', 'wall_bounces',
                                          'table_share_visited', 'trails_touch_share'}


@pytest.mark.parametrize('gains', ['0.3,x', '0,1', ''])
def test_bad_gains_are_refused(gains, capsys):
    assert cli.main(['bench', 'scene', '--controllers', '3', '--gains', gains]) == 2
    assert '--gains' in capsys.readouterr().err
