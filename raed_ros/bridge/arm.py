"""
A controller -> the arm's joint targets at the stage times, checked against the arm's limits.

The controller's joint ``i`` (``joint_1`` .. ``joint_4`` of the episode
contract) drives the arm joint ``joint_names[i]``. A stage's target is reached
by the stage's end: at half time and at the end for the arrangement's
two-stage controller, at the end for air hockey (the simulator's stage schedule).

Two mappings of a controller value ``c`` in [0, 1] to an angle
(``controller_mapping``):

* ``joint_limits`` (the real-cell mapping, the default): ``lower + c (upper -
  lower)`` of that joint's own limits, so every controller is feasible on an
  arm whose joints do not turn a full circle. With limits of +-pi it is the
  paper's mapping exactly.
* ``paper``: ``pi (2 c - 1)``, the simulator's; a target outside a joint's
  limits is refused.

A stage that needs a joint to turn faster than ``max_joint_speed`` (rad/s,
averaged over its stage) is refused too: nothing is sent. Both refusals depend
on the controller alone (the first stage starts from the arm's home pose), so
they are decided before any reset and never change on a re-send.
"""

import dataclasses
import math

from raed_ros import paper
from raed_ros.cell.live import stage_points

MAPPINGS = ('joint_limits', 'paper')


@dataclasses.dataclass(frozen=True)
class ArmLimits:
    """The arm's joints as the bridge drives them."""

    joint_names: tuple = tuple(f'joint_{i + 1}' for i in range(paper.NUM_JOINTS))
    lower: tuple = (-paper.JOINT_LIMIT,) * paper.NUM_JOINTS
    upper: tuple = (paper.JOINT_LIMIT,) * paper.NUM_JOINTS
    # The paper's controllers turn a joint by up to 2 pi within a 5 s stage
    # (1.26 rad/s on average); the default leaves room above that.
    max_joint_speed: float = 2.0

    def __post_init__(self):
        """Reject limits that do not describe four joints, naming the parameter."""
        joints = paper.NUM_JOINTS
        if len(self.joint_names) != joints or len(set(self.joint_names)) != joints \
                or not all(isinstance(n, str) and n for n in self.joint_names):
            raise ValueError(f'joint_names: expected {joints} distinct names, '
                             f'got {list(self.joint_names)}')
        for field in ('lower', 'upper'):
            values = getattr(self, field)
            if len(values) != joints or not all(math.isfinite(v) for v in values):
                raise ValueError(f'joint_{field}: expected {joints} finite numbers, '
                                 f'got {list(values)}')
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper)):
            raise ValueError(f'joint limits: lower {list(self.lower)} must lie below '
                             f'upper {list(self.upper)}')
        if not self.max_joint_speed > 0:
            raise ValueError(f'max_joint_speed: must be > 0, got {self.max_joint_speed}')


def plan(scenario, controller, limits, config, start_angles=None, mapping='joint_limits'):
    """
    Return the stage points [(time_from_start_s, angles)] of a controller, or raise ValueError.

    ``start_angles``: where the arm is (home, all 0, when unknown), for the
    first stage's speed check. ``mapping``: one of :data:`MAPPINGS`. The
    error names the joint, stage and limit.
    """
    if mapping not in MAPPINGS:
        raise ValueError(f'controller_mapping: expected one of {MAPPINGS}, got {mapping!r}')
    points = stage_points(scenario, controller, config)
    if mapping == 'joint_limits':
        # stage_points gives pi (2 c - 1); the same c on this joint's own range.
        points = [(time_s, [low + (high - low) * (angle / paper.JOINT_LIMIT + 1.0) / 2.0
                            for angle, low, high in zip(angles, limits.lower, limits.upper)])
                  for time_s, angles in points]
    previous, previous_time = list(start_angles or [0.0] * paper.NUM_JOINTS), 0.0
    for stage, (time_s, angles) in enumerate(points, start=1):
        for name, angle, low, high, before in zip(limits.joint_names, angles, limits.lower,
                                                  limits.upper, previous):
            if not low <= angle <= high:
                raise ValueError(f'stage {stage}: {name} target {angle:.4f} rad outside '
                                 f'its limits [{low:.4f}, {high:.4f}]')
            speed = abs(angle - before) / (time_s - previous_time)
            if speed > limits.max_joint_speed:
                raise ValueError(f'stage {stage}: {name} would turn at {speed:.3f} rad/s, '
                                 f'above max_joint_speed {limits.max_joint_speed}')
        previous, previous_time = angles, time_s
    return points
