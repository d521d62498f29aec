"""
Arm commands as ros2_control's controllers accept them, as plain data.

A real arm's controller is configured with its own joint list
(``controller_joints``: six or seven joints, a gripper ...) and refuses a
command that does not name all of them: forward_command_controller drops a
``commands`` array of another length; joint_trajectory_controller, with its
default ``allow_partial_joints_goal: false``, drops a trajectory that names
fewer joints. :class:`ControllerJoints` therefore writes every configured
joint, in the controller's order: the four the controller drives
(``joint_names``) get the controller's angles, every other one its
``held_positions`` value.

joint_trajectory_controller (its ``validate_trajectory_msg``) also wants
``time_from_start`` strictly increasing, a positions entry per named joint,
no effort field, and a stamp of 0 (start on receipt) or a start time whose
trajectory does not end in the past: :func:`trajectory_points` gives that.

forward_position_controller passes each command to the hardware as it is: a
stage target sent at once would move the real joint at whatever speed the
hardware manages, so :class:`PositionStream` streams the stage as
``command_rate_hz`` small steps along the straight line to its target, none
longer than ``max_joint_speed / command_rate_hz``.
"""

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class ControllerJoints:
    """The joints the arm's controller is configured with; the undriven ones held."""

    names: tuple           # every joint of the controller, in its order
    driven: tuple          # the four AURORA drives (joint_names), controller joint i
    held: tuple = ()       # (name, position) of every other joint

    @classmethod
    def from_parameters(cls, driven, controller_joints=(), held_positions=()):
        """
        Build from the bridge's parameters; ValueError naming the parameter.

        ``controller_joints`` empty: the controller has exactly ``driven``.
        ``held_positions``: one value per controller joint not in ``driven``,
        in controller order.
        """
        driven = tuple(str(n) for n in driven)
        names = tuple(str(n) for n in controller_joints) or driven
        if len(set(names)) != len(names) or not all(names):
            raise ValueError(f'controller_joints: expected distinct names, got {list(names)}')
        missing = [n for n in driven if n not in names]
        if missing:
            raise ValueError(f'controller_joints: {missing} of joint_names are not among the '
                             f'controller joints {list(names)}')
        others = [n for n in names if n not in driven]
        values = [float(v) for v in held_positions]
        if len(values) != len(others) or not all(math.isfinite(v) for v in values):
            raise ValueError(f'held_positions: expected {len(others)} finite number(s), one '
                             f'for each of {others}, got {list(held_positions)}')
        return cls(names, driven, tuple(zip(others, values)))

    def full(self, angles):
        """Return every controller joint's position, in controller order, for driven ``angles``."""
        if len(angles) != len(self.driven):
            raise ValueError(f'expected {len(self.driven)} angles, got {len(angles)}')
        values = dict(self.held)
        values.update(zip(self.driven, (float(a) for a in angles)))
        return [values[name] for name in self.names]


def trajectory_points(points, joints):
    """
    Return ``[(time_from_start_s, positions)]`` for every controller joint.

    ``points``: the bridge's stage points (driven angles). Raises ValueError
    when the times are not strictly increasing or the first is not after 0.
    """
    previous = 0.0
    out = []
    for time_s, angles in points:
        if not time_s > previous:
            raise ValueError(f'trajectory point times must increase: {time_s} after {previous}')
        out.append((float(time_s), joints.full(angles)))
        previous = time_s
    return out


class PositionStream:
    """One episode's forward-position commands: small steps along each stage's line."""

    def __init__(self, points, start_angles, rate_hz, max_speed):
        """``points``: stage points [(time_s, angles)] from the episode start; rad/s limit."""
        if not rate_hz > 0:
            raise ValueError(f'command_rate_hz: must be > 0, got {rate_hz}')
        self.points = [(0.0, [float(a) for a in start_angles])] + [
            (float(t), [float(a) for a in angles]) for t, angles in points]
        self.period_s = 1.0 / rate_hz
        self.max_step = max_speed * self.period_s
        self.last = list(self.points[0][1])
        self.next_s = 0.0

    @property
    def end_s(self):
        """Return when the last stage's target is due (from the episode start)."""
        return self.points[-1][0]

    def target(self, elapsed_s):
        """Return the driven joints' straight-line position ``elapsed_s`` into the episode."""
        for (t0, a0), (t1, a1) in zip(self.points, self.points[1:]):
            if elapsed_s <= t1:
                share = min(max((elapsed_s - t0) / (t1 - t0), 0.0), 1.0)
                return [x + (y - x) * share for x, y in zip(a0, a1)]
        return list(self.points[-1][1])

    def due(self, elapsed_s):
        """Return the next command's driven angles when one is due at ``elapsed_s``, else None."""
        if elapsed_s < self.next_s:
            return None
        self.next_s = max(self.next_s + self.period_s, elapsed_s)
        wanted = self.target(elapsed_s)
        self.last = [last + max(-self.max_step, min(self.max_step, want - last))
                     for last, want in zip(self.last, wanted)]
        return list(self.last)

    def finished(self, elapsed_s):
        """Return True once the stream stands at the last target after its time."""
        final = self.points[-1][1]
        return elapsed_s >= self.end_s and all(
            abs(a - b) < 1e-12 for a, b in zip(self.last, final))
