"""Cell API: scenario specs, config and every bad input -> ValueError naming the field."""

import dataclasses
import math

import numpy as np
import pytest

from raed_ros import paper
from raed_ros.cell import (CellConfig, Distraction, draw_distraction, run_episode,
                           scenario_spec, Simulator)


def test_scenario_specs_follow_the_paper():
    arrangement = scenario_spec('object_arrangement')
    hockey = scenario_spec('air_hockey')
    assert (arrangement.controller_dim, arrangement.n_objects) == (8, 2)
    assert (hockey.controller_dim, hockey.n_objects) == (4, 1)
    assert arrangement.object_starts == paper.ARRANGEMENT_OBJECT_STARTS
    assert hockey.object_starts == (paper.PUCK_START,)


@pytest.mark.parametrize('scenario', ['air-hockey', '', None, 'box2d'])
def test_unknown_scenario_is_rejected(scenario):
    with pytest.raises(ValueError, match='scenario'):
        scenario_spec(scenario)
    with pytest.raises(ValueError, match='scenario'):
        run_episode(scenario, [0.5] * 4)
    with pytest.raises(ValueError, match='scenario'):
        draw_distraction(scenario, 0.5, 0, 0)
    with pytest.raises(ValueError, match='scenario'):
        Simulator(scenario, workers=0)


@pytest.mark.parametrize('controller', [
    [0.5] * 3, [0.5] * 5, [0.5] * 8, [], [[0.5] * 4] * 2,
    [0.5, 0.5, math.nan, 0.5], [0.5, math.inf, 0.5, 0.5], [0.5, 0.5, 0.5, -math.inf],
    [0.5, 1.0000001, 0.5, 0.5], [-1e-9, 0.5, 0.5, 0.5], ['a', 0.5, 0.5, 0.5]])
def test_bad_controller_is_rejected_not_clipped(controller):
    with pytest.raises(ValueError, match='controller'):
        run_episode('air_hockey', controller)


def test_bad_controllers_in_a_batch_name_the_row():
    controllers = np.full((3, 8), 0.5)
    controllers[2, 5] = 1.5
    with Simulator('object_arrangement', workers=0) as sim:
        with pytest.raises(ValueError, match=r'controllers\[2\]'):
            sim.evaluate(controllers)
        with pytest.raises(ValueError, match='controllers'):
            sim.evaluate(np.full((3, 4), 0.5))
        with pytest.raises(ValueError, match='distractions'):
            sim.evaluate(np.full((3, 8), 0.5), [None])


def test_controller_bounds_are_accepted():
    for value in (0.0, 1.0):
        episode = run_episode('air_hockey', [value] * 4)
        assert episode.observation.shape == paper.OBSERVATION_SHAPE


@pytest.mark.parametrize('p', [-0.01, 1.01, math.nan, math.inf, '0.5', None, True])
def test_stochasticity_outside_unit_interval_is_rejected(p):
    with pytest.raises(ValueError, match='stochasticity'):
        draw_distraction('air_hockey', p, 0, 0)


@pytest.mark.parametrize('field,seed,episode_id', [
    ('seed', -1, 0), ('seed', 1.5, 0), ('episode_id', 0, -3), ('episode_id', 0, '7')])
def test_bad_seed_or_episode_id_is_rejected(field, seed, episode_id):
    with pytest.raises(ValueError, match=field):
        draw_distraction('object_arrangement', 0.5, seed, episode_id)


def test_distraction_of_the_wrong_kind_is_rejected():
    puck = draw_distraction('air_hockey', 1.0, 0, 0)
    force = draw_distraction('object_arrangement', 1.0, 0, 0)
    with pytest.raises(ValueError, match='distraction.kind'):
        run_episode('object_arrangement', [0.5] * 8, puck)
    with pytest.raises(ValueError, match='distraction.kind'):
        run_episode('air_hockey', [0.5] * 4, force)
    with pytest.raises(ValueError, match='distraction.object_index'):
        run_episode('object_arrangement', [0.5] * 8, dataclasses.replace(force, object_index=2))
    with pytest.raises(ValueError, match='distraction.velocity'):
        run_episode('air_hockey', [0.5] * 4,
                    dataclasses.replace(puck, velocity=(math.nan, 0.0)))
    with pytest.raises(ValueError, match='distraction'):
        run_episode('air_hockey', [0.5] * 4, {'kind': 'puck'})


def test_distraction_round_trips_through_plain_dicts():
    for scenario in paper.SCENARIOS:
        distraction = draw_distraction(scenario, 1.0, 3, 11)
        data = distraction.to_dict()
        assert all(type(v) is float for v in data['force'] + data['position'] + data['velocity'])
        assert Distraction.from_dict(data) == distraction
    with pytest.raises(ValueError, match='distraction'):
        Distraction.from_dict({'kind': 'force'})


@pytest.mark.parametrize('field,value', [
    ('hz', 0), ('hz', 2.5), ('servo_gain', -1.0), ('servo_gain', 200.0),
    ('solver_iterations', 0), ('collision_slop', math.nan), ('trajectory_samples', 7),
    ('moved_threshold', 0.0), ('duration_s', 0.0), ('arm_self_collision', 1)])
def test_bad_cell_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f'cell.{field}'):
        CellConfig(**{field: value})


def test_cell_config_fields_map_onto_ros_parameters():
    allowed = (int, float, bool, str)
    for field in dataclasses.fields(CellConfig):
        assert field.type in allowed or field.type in ('int', 'float', 'bool', 'str'), field


def test_simulator_rejects_bad_workers_and_closes():
    with pytest.raises(ValueError, match='workers'):
        Simulator('air_hockey', workers=-1)
    sim = Simulator('air_hockey', workers=0)
    sim.close()
    with pytest.raises(ValueError, match='closed'):
        sim.evaluate(np.full((1, 4), 0.5))
