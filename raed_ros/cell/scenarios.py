"""
The two scenarios of the paper (Sections 4.1 and 4.2) and controller validation.

A controller is a vector in [0, 1]^D (Table 1, "controller Range of Possible
Values"); each value maps linearly onto a joint angle in [-pi, pi], the joint
limits, so 0.5 is the straight arm.
"""

import dataclasses
import math

import numpy as np

from raed_ros import paper


@dataclasses.dataclass(frozen=True)
class ScenarioSpec:
    """What a caller needs to know about a scenario without running it."""

    name: str
    controller_dim: int   # 8: two stages of 4 joint targets; 4: final joint angles
    n_objects: int        # objects of interest (the non-random puck counts once)
    object_starts: tuple  # start position of each object of interest
    object_density: float
    # Scenario tag mixed into the distraction seed so that the two scenarios
    # never share a stream for the same (seed, episode id).
    seed_tag: int


SPECS = {
    'object_arrangement': ScenarioSpec(
        name='object_arrangement',
        controller_dim=paper.CONTROLLER_DIM_OBJECT_ARRANGEMENT,
        n_objects=len(paper.ARRANGEMENT_OBJECT_STARTS),
        object_starts=paper.ARRANGEMENT_OBJECT_STARTS,
        object_density=paper.ARRANGEMENT_OBJECT_DENSITY,
        seed_tag=1),
    'air_hockey': ScenarioSpec(
        name='air_hockey',
        controller_dim=paper.CONTROLLER_DIM_AIR_HOCKEY,
        n_objects=1,
        object_starts=(paper.PUCK_START,),
        object_density=paper.PUCK_DENSITY,
        seed_tag=2),
}


def scenario_spec(scenario):
    """Return the :class:`ScenarioSpec` of ``scenario`` or raise ValueError naming it."""
    try:
        return SPECS[scenario]
    except (KeyError, TypeError):
        raise ValueError(f'scenario: unknown {scenario!r}; expected one of '
                         f'{tuple(SPECS)}') from None


def object_mass(spec):
    """Mass of one object: density x disc area (Box2D's rule for a circle fixture)."""
    return spec.object_density * math.pi * paper.OBJECT_RADIUS ** 2


def validate_controllers(scenario, controllers, field='controllers'):
    """
    Return ``controllers`` as a float64 (N, D) array, or raise ValueError naming the field.

    Accepts a single controller (D,) too, returned as (1, D). Values outside
    [0, 1], NaN and inf are errors: nothing is clipped.
    """
    spec = scenario_spec(scenario)
    try:
        array = np.array(controllers, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f'{field}: not a numeric array ({error})') from None
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != spec.controller_dim:
        raise ValueError(f'{field}: {scenario} needs controllers of length '
                         f'{spec.controller_dim}, got shape {np.shape(controllers)}')
    bad = ~np.isfinite(array)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(f'{field}[{row}]: contains NaN or inf: {array[row].tolist()}')
    outside = (array < paper.CONTROLLER_LOW) | (array > paper.CONTROLLER_HIGH)
    if outside.any():
        row = int(np.argwhere(outside)[0][0])
        raise ValueError(f'{field}[{row}]: values must lie in [{paper.CONTROLLER_LOW}, '
                         f'{paper.CONTROLLER_HIGH}], got {array[row].tolist()}')
    return array


def joint_targets(controller):
    """Map controller values in [0, 1] linearly onto joint angles in [-pi, pi]."""
    return [paper.JOINT_LIMIT * (2.0 * float(value) - 1.0) for value in controller]
