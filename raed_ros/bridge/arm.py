"""
A controller -> the arm's joint targets at the stage times, checked against the arm's limits.

The controller's joint ``i`` (``joint_1`` .. ``joint_4`` of the episode
contract) drives the arm joint ``joint_names[i]``. Each stage's angles are
``pi * (2 c - 1)`` (the simulator's mapping); a stage's target is reached by
the stage's end: at half time and at the end for the arrangement's two-stage
controller, at the end for air hockey (the simulator's stage schedule). A
target outside a joint's limits, or one that needs a joint to turn faster than
``max_joint_speed`` (rad/s, averaged over its stage) is refused: nothing is
sent.
"""

import dataclasses
import math

from raed_ros import paper
from raed_ros.cell.live import stage_points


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


def plan(scenario, controller, limits, config, start_angles=None):
    """
    Return the stage points [(time_from_start_s, angles)] of a controller, or raise ValueError.

    ``start_angles``: where the arm is (home, all 0, when unknown), for the
    first stage's speed check. The error names the joint, stage and limit.
    """
    points = stage_points(scenario, controller, config)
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
