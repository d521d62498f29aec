"""Distractions: drawn from (seed, episode id) only, at rate p, physically sensible."""

import math

import numpy as np
import pytest

from raed_ros import paper
from raed_ros.cell import draw_distraction, run_episode
from raed_ros.cell.distraction import FORCE_STEP_S
from raed_ros.cell.scenarios import object_mass, scenario_spec


@pytest.mark.parametrize('scenario', paper.SCENARIOS)
def test_draw_depends_only_on_seed_and_episode_id(scenario):
    ids = list(range(200))
    forward = [draw_distraction(scenario, 0.5, 7, i) for i in ids]
    backward = [draw_distraction(scenario, 0.5, 7, i) for i in reversed(ids)][::-1]
    assert forward == backward
    other_seed = [draw_distraction(scenario, 0.5, 8, i) for i in ids]
    assert forward != other_seed


@pytest.mark.parametrize('scenario', paper.SCENARIOS)
@pytest.mark.parametrize('p', [0.0, 0.25, 0.5, 1.0])
def test_empirical_distraction_rate_matches_p(scenario, p):
    count = 4000
    hits = sum(draw_distraction(scenario, p, 1, i) is not None for i in range(count))
    sigma = math.sqrt(count * p * (1 - p))
    assert abs(hits - count * p) <= 4 * sigma


def test_arrangement_force_is_bounded_and_random():
    spec = scenario_spec('object_arrangement')
    draws = [draw_distraction('object_arrangement', 1.0, 2, i) for i in range(500)]
    forces = np.array([d.force for d in draws])
    magnitudes = np.hypot(*forces.T)
    assert magnitudes.max() <= paper.ARRANGEMENT_MAX_FORCE
    assert magnitudes.max() > 0.9 * paper.ARRANGEMENT_MAX_FORCE
    assert {d.object_index for d in draws} == {0, 1}
    angles = np.arctan2(forces[:, 1], forces[:, 0])
    assert np.histogram(angles, bins=4, range=(-math.pi, math.pi))[0].min() > 80
    for d in draws[:20]:
        assert d.position == spec.object_starts[d.object_index]
        expected = np.array(d.force) * FORCE_STEP_S / object_mass(spec)
        assert np.allclose(d.velocity, expected)


def test_random_puck_starts_free_inside_the_table():
    spec = scenario_spec('air_hockey')
    for i in range(500):
        d = draw_distraction('air_hockey', 1.0, 3, i)
        x, y = d.position
        assert paper.OBJECT_RADIUS < x < paper.TABLE_SIZE[0] - paper.OBJECT_RADIUS
        assert paper.OBJECT_RADIUS < y < paper.TABLE_SIZE[1] - paper.OBJECT_RADIUS
        assert math.dist(d.position, paper.PUCK_START) > 2 * paper.OBJECT_RADIUS
        assert np.hypot(*d.force) <= paper.PUCK_MAX_RANDOM_FORCE
        speed = np.hypot(*d.velocity)
        assert speed == pytest.approx(np.hypot(*d.force) * FORCE_STEP_S / object_mass(spec))


def test_p0_gives_identical_observations_for_identical_controllers():
    rng = np.random.default_rng(4)
    for scenario, dim in (('air_hockey', 4), ('object_arrangement', 8)):
        controller = rng.random(dim)
        observations = [run_episode(scenario, controller,
                                    draw_distraction(scenario, 0.0, 5, i)).observation
                        for i in range(3)]
        assert all(np.array_equal(observations[0], o) for o in observations[1:])


def test_distraction_changes_the_observation_and_is_seen_by_the_camera():
    controller = [0.5] * 4   # no-move controller: only the random puck can show up
    clean = run_episode('air_hockey', controller).observation
    distraction = draw_distraction('air_hockey', 1.0, 0, 0)
    episode = run_episode('air_hockey', controller, distraction)
    assert episode.ground_truth.distraction == distraction
    assert episode.observation.sum() > clean.sum()
