"""
One episode: controller (+ distraction) in, observation and ground truth out.

The outcome is a pure function of (scenario, config, controller, distraction):
each episode builds its own world, so batching, ordering and processes never
change it.
"""

import dataclasses
from typing import Optional

import numpy as np

from raed_ros.cell import camera
from raed_ros.cell.config import CellConfig
from raed_ros.cell.distraction import Distraction, validate_distraction
from raed_ros.cell.physics import cp, World
from raed_ros.cell.scenarios import scenario_spec, validate_controllers


# How often (in steps) to test whether an episode has settled for good; a
# test costs ~5 us, so every 0.25 s at 100 Hz keeps it under 1% of an episode.
SETTLE_CHECK_STEPS = 25


@dataclasses.dataclass
class GroundTruth:
    """What happened, for the metrics; never shown to the learner."""

    final_positions: np.ndarray        # (n_objects, 2) objects of interest at the end
    trajectory: Optional[np.ndarray]   # (T, 2) non-random puck (air hockey), else None
    moved: np.ndarray                  # (n_objects,) bool: largest displacement > threshold
    distraction: Optional[Distraction]


@dataclasses.dataclass
class Episode:
    """The result of running one controller: what the camera saw and what happened."""

    observation: np.ndarray            # float32 (40, 40) in [0, 1]
    ground_truth: GroundTruth


def _record_until_settled(world, steps):
    """
    Record every body after each of ``steps`` steps, stopping early once settled.

    After :meth:`World.settled` no object moves again, so the remaining rows
    repeat the last one: bit for bit what stepping on would record for the
    objects (the arm's rows are then frozen too, but the arm is never observed).
    """
    chunks, done = [], 0
    while done < steps:
        count = min(SETTLE_CHECK_STEPS, steps - done)
        chunks.append(world.step_recording(count))
        done += count
        if done < steps and world.settled():
            chunks.append(np.repeat(chunks[-1][-1:], steps - done, axis=0))
            break
    return np.concatenate(chunks)


def _record_every(world, steps, stride, paths):
    """Step ``steps`` times, appending each object's position every ``stride`` steps."""
    step, get, space, dt = cp.cpSpaceStep, cp.cpBodyGetPosition, world.space, world.config.dt
    pairs = list(zip(world.objects, paths))
    for _ in range(steps // stride):
        for _ in range(stride):
            step(space, dt)
        for body, out in pairs:
            out.append(get(body))


def _as_array(path):
    return np.array([(p.x, p.y) for p in path], dtype=np.float64)


def simulate(scenario, controller, distraction, config):
    """
    Run one validated episode; return (per-object paths, stride between path points).

    Paths start with the start positions; air hockey records every step (for
    the long exposure), object arrangement every ``stride`` steps.
    """
    spec = scenario_spec(scenario)
    steps = config.steps
    stride = steps // config.trajectory_samples
    with World(scenario, config, distraction) as world:
        starts = world.object_positions()
        if scenario == 'air_hockey':
            world.set_targets(controller)
            recorded = _record_until_settled(world, steps)[:, len(world.links):]
            return [np.concatenate([starts[i:i + 1], recorded[:, i]])
                    for i in range(len(starts))], 1
        paths = [[cp.cpBodyGetPosition(body)] for body in world.objects]
        half = steps // 2
        dim = spec.controller_dim // 2
        world.set_targets(controller[:dim])
        _record_every(world, half, stride, paths)
        world.set_targets(controller[dim:])
        _record_every(world, steps - half, stride, paths)
        return [_as_array(p) for p in paths], stride


def _outcome(scenario, paths, path_stride, distraction, config):
    spec = scenario_spec(scenario)
    ours = paths[:spec.n_objects]
    final = np.array([p[-1] for p in ours])
    moved = np.array([np.hypot(*(p - p[0]).T).max() > config.moved_threshold for p in ours])
    trajectory = None
    if scenario == 'air_hockey':
        stride = config.steps // config.trajectory_samples // path_stride
        trajectory = ours[0][stride::stride].copy()
        observation = camera.long_exposure(paths)
    else:
        observation = camera.snapshot(np.array([p[-1] for p in paths]))
    truth = GroundTruth(final_positions=final, trajectory=trajectory, moved=moved,
                        distraction=distraction)
    return Episode(observation=observation, ground_truth=truth)


def run_validated(scenario, controller, distraction, config):
    """Run an episode whose inputs are already validated (the batched path)."""
    paths, stride = simulate(scenario, controller, distraction, config)
    return _outcome(scenario, paths, stride, distraction, config)


def run_episode(scenario, controller, distraction=None, config=None):
    """
    Run one episode of ``scenario`` with ``controller`` and an optional distraction.

    Bad input raises ValueError naming the field; nothing is clipped.
    """
    scenario_spec(scenario)
    config = CellConfig() if config is None else config
    if not isinstance(config, CellConfig):
        raise ValueError(f'config: expected a CellConfig, got {type(config).__name__}')
    array = validate_controllers(scenario, controller, field='controller')
    if array.shape[0] != 1:
        raise ValueError(f'controller: expected one controller, got shape {array.shape}')
    validate_distraction(scenario, distraction)
    return run_validated(scenario, array[0], distraction, config)
