"""Cell physics: the servo arm, heavy damped objects, bouncing pucks, materials."""

import math

import numpy as np
import pytest

from raed_ros import paper
from raed_ros.cell import CellConfig, Distraction, run_episode
from raed_ros.cell.physics import cp, ffi, SHAPE_ELASTICITY, SHAPE_FRICTION, World

CONFIG = CellConfig()
# Free-space servo tolerance: every joint within 1e-4 rad of its target 3 s
# after the targets are set (gain 5 leaves < 1e-5 in practice) and within 1 %
# of its starting error after 1 s.
SETTLED_TOLERANCE = 1e-4


def _object_clearance(world):
    """Smallest gap between any arm link and any object surface."""
    gaps = []
    for body in world.objects:
        centre = cp.cpBodyGetPosition(body)
        for shape in world.link_shapes:
            gaps.append(cp.cpShapePointQuery(shape, centre, ffi.NULL) - paper.OBJECT_RADIUS)
    return min(gaps)


def test_materials_give_the_paper_pairwise_values():
    # Chipmunk multiplies per-shape values; Box2D's pairs are all 0.8 (Table 5).
    assert SHAPE_FRICTION ** 2 == pytest.approx(paper.OBJECT_FRICTION)
    assert SHAPE_ELASTICITY ** 2 == pytest.approx(paper.OBJECT_RESTITUTION)


def test_arm_reaches_free_space_targets():
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(12):
        controller = rng.random(4)
        with World('air_hockey', CONFIG) as world:
            world.set_targets(controller)
            targets = np.array(world.targets)
            start_error = np.abs(np.array(world.joint_angles()) - targets)
            world.step(CONFIG.hz)
            one_second = np.abs(np.array(world.joint_angles()) - targets)
            world.step(2 * CONFIG.hz)
            three_seconds = np.abs(np.array(world.joint_angles()) - targets)
            touched = np.any(world.object_positions()[0] != paper.PUCK_START)
        if touched:
            continue
        checked += 1
        assert np.all(one_second <= 0.01 * start_error + 1e-9)
        assert np.all(three_seconds < SETTLED_TOLERANCE)
    assert checked >= 6


def test_joint_targets_span_the_joint_limits():
    with World('air_hockey', CONFIG) as world:
        world.set_targets([0.0, 0.25, 0.5, 1.0])
        assert world.targets == pytest.approx([-math.pi, -math.pi / 2, 0.0, math.pi])


def test_no_move_controller_leaves_objects_exactly_in_place():
    for scenario, dim in (('object_arrangement', 8), ('air_hockey', 4)):
        episode = run_episode(scenario, [0.5] * dim)   # the straight arm never moves
        truth = episode.ground_truth
        assert not truth.moved.any()
        starts = np.array(paper.ARRANGEMENT_OBJECT_STARTS if dim == 8 else [paper.PUCK_START])
        assert np.array_equal(truth.final_positions, starts)


def test_heavy_objects_move_only_when_pushed():
    rng = np.random.default_rng(11)
    outcomes = set()
    for _ in range(10):
        controller = rng.random(8)
        with World('object_arrangement', CONFIG) as world:
            world.set_targets(controller[:4])
            closest = math.inf
            for step in range(CONFIG.steps):
                if step == CONFIG.steps // 2:
                    world.set_targets(controller[4:])
                world.step()
                if step % 5 == 0:
                    closest = min(closest, _object_clearance(world))
            moved = np.any(world.object_positions() != np.array(
                paper.ARRANGEMENT_OBJECT_STARTS))
        if closest > 0.05:   # never near: not one bit of movement
            assert not moved
        outcomes.add(bool(moved))
    assert outcomes == {True, False}


@pytest.mark.parametrize('native_stepping', [True, False])
def test_linear_damping_matches_box2d_per_step_factor(native_stepping):
    # Table 5 linear damping 1.8: Box2D scales velocity by 1 / (1 + 1.8 dt) each step.
    distraction = Distraction('force', 1, (0.0, 10.0), paper.ARRANGEMENT_OBJECT_STARTS[1],
                              (-0.5, 0.0))
    config = CellConfig(native_stepping=native_stepping)
    with World('object_arrangement', config, distraction) as world:
        body = world.objects[1]
        world.step(1)
        before = cp.cpBodyGetVelocity(body).x
        world.step(50)
        after = cp.cpBodyGetVelocity(body).x
    factor = 1.0 / (1.0 + paper.ARRANGEMENT_LINEAR_DAMPING * CONFIG.dt)
    assert after == pytest.approx(before * factor ** 50, rel=1e-12)


@pytest.mark.parametrize('speed', [0.05, 0.01])
def test_pucks_bounce_off_walls_at_low_speed(speed):
    # Box2D was patched to b2_velocityThreshold = 0 (Appendix C): no sliding along walls.
    start = (paper.TABLE_SIZE[0] - paper.OBJECT_RADIUS - 0.05, 1.0)
    distraction = Distraction('puck', -1, (0.0, 0.0), start, (speed, 0.4 * speed))
    with World('air_hockey', CONFIG, distraction) as world:
        world.step(int(0.15 / speed * CONFIG.hz))   # 1 s to the wall, 2 s back
        velocity = cp.cpBodyGetVelocity(world.objects[1])
        x = world.position(world.objects[1])[0]
    assert velocity.x == pytest.approx(-paper.OBJECT_RESTITUTION * speed, rel=1e-6)
    assert x < start[0]


def test_puck_glides_without_losing_speed():
    distraction = Distraction('puck', -1, (0.0, 0.0), (1.0, 4.0), (0.3, -0.1))
    with World('air_hockey', CONFIG, distraction) as world:
        world.step(200)
        velocity = cp.cpBodyGetVelocity(world.objects[1])
    assert (velocity.x, velocity.y) == pytest.approx((0.3, -0.1), rel=1e-12)
