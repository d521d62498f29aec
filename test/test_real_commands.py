"""
The bridge's arm commands against what ros2_control's controllers accept.

:func:`jtc_accepts` restates joint_trajectory_controller's documented checks
of an incoming trajectory (its ``validate_trajectory_msg``), and
:func:`forward_command_accepts` forward_command_controller's (one value per
configured joint): a second implementation of the receiving end, independent
of the bridge's code. The bridge's messages are built by the node's own
functions from the node's own parameters, for a 4-joint arm and for a 7-joint
arm whose three other joints are held.
"""

import math

import numpy as np
import pytest
from raed_ros.bridge import arm, commands
from raed_ros.cell.config import CellConfig


def jtc_accepts(msg, configured, now_s, allow_partial_joints_goal=False):
    """Return '' when joint_trajectory_controller takes ``msg``, else why it drops it."""
    names = list(msg.joint_names)
    if not allow_partial_joints_goal and len(names) != len(configured):
        return "joints on incoming trajectory don't match the controller joints"
    if not names:
        return 'empty joint names'
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    if stamp != 0.0:
        end = stamp + sum(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                          for p in msg.points)
        if end < now_s:
            return 'non-zero start time that ends in the past'
    if any(name not in configured for name in names):
        return "incoming joint doesn't match the controller's joints"
    if msg.points and any(abs(v) > 1e-7 for v in msg.points[-1].velocities):
        return 'velocity of the last point is not zero'
    previous = None
    for point in msg.points:
        time_s = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        if previous is not None and time_s <= previous:
            return 'time between points is not strictly increasing'
        previous = time_s
        if len(point.positions) != len(names):
            return 'mismatch between joint_names size and positions'
        for field in (point.velocities, point.accelerations):
            if len(field) and len(field) != len(names):
                return 'mismatch between joint_names size and velocities / accelerations'
        if len(point.effort):
            return 'effort fields are not supported'
    return ''


def forward_command_accepts(msg, configured):
    """Return '' when forward_command_controller takes ``msg``, else why it drops it."""
    if len(msg.data) != len(configured):
        return 'command size does not match the number of interfaces'
    return ''


SEVEN = ('shoulder_pan', 'shoulder_lift', 'elbow', 'wrist_1', 'wrist_2', 'wrist_3', 'gripper')


def seven_joint_arm():
    # AURORA drives four of the arm's seven joints (not in controller order).
    return commands.ControllerJoints.from_parameters(
        ('shoulder_pan', 'elbow', 'shoulder_lift', 'wrist_2'), SEVEN, (0.1, -0.2, 0.04))


def test_controller_joints_write_every_joint_in_controller_order():
    joints = seven_joint_arm()
    assert joints.full([1.0, 2.0, 3.0, 4.0]) == [1.0, 3.0, 2.0, 0.1, 4.0, -0.2, 0.04]
    four = commands.ControllerJoints.from_parameters(('a', 'b', 'c', 'd'))
    assert four.names == ('a', 'b', 'c', 'd') and four.full([1, 2, 3, 4]) == [1, 2, 3, 4]
    with pytest.raises(ValueError, match='held_positions'):
        commands.ControllerJoints.from_parameters(('a', 'b', 'c', 'd'), ('a', 'b', 'c', 'd',
                                                                         'e'))
    with pytest.raises(ValueError, match='controller_joints'):
        commands.ControllerJoints.from_parameters(('a', 'b', 'c', 'x'), ('a', 'b', 'c', 'd'))
    with pytest.raises(ValueError, match='controller_joints'):
        commands.ControllerJoints.from_parameters(('a', 'b', 'c', 'd'), ('a', 'a', 'b', 'c',
                                                                         'd'), (0.0,))


@pytest.mark.parametrize('scenario, controller', [
    ('air_hockey', [0.2, 0.9, 0.5, 0.7]),
    ('object_arrangement', [0.1, 0.35, 0.8, 0.95, 0.0, 1.0, 0.5, 0.25])])
@pytest.mark.parametrize('stamped', [False, True])
def test_joint_trajectory_controller_accepts_the_bridges_trajectory(scenario, controller,
                                                                    stamped):
    from raed_ros.nodes import episode_bridge_node
    from raed_ros.nodes.episode_bridge_node import Episode
    joints = seven_joint_arm()
    limits = arm.ArmLimits(joints.driven, max_joint_speed=2.0)
    points = arm.plan(scenario, controller, limits, CellConfig())
    episode = Episode(1, controller, points)
    episode.start_s = 100.0

    class Bridge:                     # the node's state its message builder reads
        pass
    bridge = Bridge()
    bridge.joints = joints
    msg = episode_bridge_node.EpisodeBridgeNode._trajectory(bridge, episode, stamped)
    assert jtc_accepts(msg, SEVEN, now_s=100.0) == ''
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert stamp == (100.0 if stamped else 0.0)          # 0: start on receipt
    # The same trajectory with only AURORA's four joints: refused by default.
    msg.joint_names = list(joints.driven)
    for point in msg.points:
        point.positions = point.positions[:4]
    assert 'match the controller joints' in jtc_accepts(msg, SEVEN, now_s=100.0)


def test_the_checker_refuses_what_the_controller_refuses():
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from builtin_interfaces.msg import Duration
    msg = JointTrajectory(joint_names=['a', 'b'], points=[
        JointTrajectoryPoint(positions=[0.0, 0.0], time_from_start=Duration(sec=2)),
        JointTrajectoryPoint(positions=[0.0, 0.0], time_from_start=Duration(sec=2))])
    assert 'strictly increasing' in jtc_accepts(msg, ('a', 'b'), now_s=0.0)
    msg.points[1].time_from_start = Duration(sec=3)
    assert jtc_accepts(msg, ('a', 'b'), now_s=0.0) == ''
    msg.header.stamp.sec = 10
    assert 'in the past' in jtc_accepts(msg, ('a', 'b'), now_s=100.0)
    with pytest.raises(ValueError, match='increase'):
        commands.trajectory_points([(5.0, [0.0] * 4), (5.0, [0.0] * 4)],
                                   commands.ControllerJoints.from_parameters('abcd'))


def test_forward_position_streams_small_steps_within_the_speed_limit():
    from std_msgs.msg import Float64MultiArray
    joints = seven_joint_arm()
    limits = arm.ArmLimits(joints.driven, lower=(-2.0,) * 4, upper=(2.0,) * 4,
                           max_joint_speed=1.5)
    controller = [0.1, 0.35, 0.8, 0.95, 0.9, 0.0, 0.5, 0.25]
    points = arm.plan('object_arrangement', controller, limits, CellConfig())
    rate = 50.0
    stream = commands.PositionStream(points, [0.0] * 4, rate, limits.max_joint_speed)
    sent, elapsed = [[0.0] * 4], 0.0
    while not stream.finished(elapsed):
        angles = stream.due(elapsed)
        if angles is not None:
            msg = Float64MultiArray(data=joints.full(angles))
            assert forward_command_accepts(msg, SEVEN) == ''
            assert list(msg.data)[3] == 0.1 and list(msg.data)[6] == 0.04   # held
            sent.append(angles)
        elapsed += 1.0 / (rate * 3)      # the node's loop runs faster than the rate
        assert elapsed < 60.0
    steps = np.abs(np.diff(np.array(sent), axis=0))
    assert steps.max() <= limits.max_joint_speed / rate + 1e-12
    assert len(sent) > rate * 9                    # ~50 commands a second over 10 s
    assert sent[-1] == pytest.approx(points[-1][1])
    # Each stage's target is reached at its end (the plan's speed check leaves room).
    halfway = stream.target(points[0][0])
    assert halfway == pytest.approx(points[0][1])
    assert not math.isnan(stream.end_s) and stream.end_s == points[-1][0]
    with pytest.raises(ValueError, match='command_rate_hz'):
        commands.PositionStream(points, [0.0] * 4, 0.0, 1.0)
