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
from raed_ros.cell.physics import World
from raed_ros.cell.scenarios import scenario_spec, validate_controllers


# How often (in steps) to test whether an episode has settled for good; a
# test costs ~5 us, so every 0.2 s at 100 Hz keeps it under 1% of an episode.
# A multiple of the default trajectory stride (10 steps).
SETTLE_CHECK_STEPS = 20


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


def _run_stage(world, steps, stride, final):
    """
    Step one controller stage, recording object positions every ``stride`` steps.

    In the ``final`` stage, while every object is still at exact rest, the
    world is checked every SETTLE_CHECK_STEPS: once settled
    (:meth:`World.settled`) no object moves again, so the caller pads the
    records with the last one, bit for bit what stepping on would record. Once
    an object moves it never returns to exactly zero velocity (no friction
    stops a puck, damping only shrinks a speed), so the rest runs in one go; an
    earlier stage always runs in full, so the next starts from the arm's exact
    state. Returns the number of records skipped.
    """
    done = 0
    every = stride * max(1, SETTLE_CHECK_STEPS // stride)
    while final and done < steps:
        chunk = min(every, steps - done)
        world.step_recording(chunk, stride)
        done += chunk
        if done >= steps or world.objects_moving():
            break
        if world.settled():
            return (steps - done) // stride
    if done < steps:
        world.step_recording(steps - done, stride)
    return 0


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
        starts = world.object_positions()[None]
        stages = [controller]
        if scenario == 'object_arrangement':
            dim = spec.controller_dim // 2
            stages = [controller[:dim], controller[dim:]]
        else:
            stride = 1
        done, skipped = 0, 0
        for index, stage in enumerate(stages):
            world.set_targets(stage)
            stage_steps = steps // len(stages) if index < len(stages) - 1 else steps - done
            skipped = _run_stage(world, stage_steps, stride, final=index == len(stages) - 1)
            done += stage_steps
        recorded = world.recorded_positions()
    parts = [starts, recorded]
    if skipped:
        parts.append(np.repeat(recorded[-1:], skipped, axis=0))
    recorded = np.concatenate(parts)
    return [recorded[:, i] for i in range(recorded.shape[1])], stride


def observation_of(scenario, paths):
    """
    Return the observation of an episode from every object's path, a list of (M, 2) arrays.

    Air hockey's long exposure of the whole paths (start, then every physics
    step), the arrangement's snapshot of where the objects end.
    """
    if scenario == 'air_hockey':
        return camera.long_exposure(paths)
    return camera.snapshot(np.array([p[-1] for p in paths]))


def _outcome(scenario, paths, path_stride, distraction, config):
    spec = scenario_spec(scenario)
    ours = paths[:spec.n_objects]
    final = np.array([p[-1] for p in ours])
    moved = np.array([np.hypot(*(p - p[0]).T).max() > config.moved_threshold for p in ours])
    trajectory = None
    if scenario == 'air_hockey':
        stride = config.steps // config.trajectory_samples // path_stride
        trajectory = ours[0][stride::stride].copy()
    observation = observation_of(scenario, paths)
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
