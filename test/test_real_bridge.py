"""
episode_bridge_node alone, this test as its camera, arm and controller.

Each failure mode fails its episode clearly and the next one runs; a
deterministic refusal is decided before any reset and marked not to be
re-sent; a persistent fault halts the cell (no further arm command); a
configuration error stops the node at its preflight before any arm command,
naming the parameter; an operator's early scene_ready is kept and cell_state
says what to do; a ROS clock that jumps back costs at most one episode.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from raed_ros.contract import topics
from raed_ros.nodes import convert, qos
from rclpy.duration import Duration
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Empty, Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

BRIDGE = {'scenario': 'air_hockey', 'cell.duration_s': 1.0, 'reset': 'service',
          'reset_timeout_s': 1.0, 'preflight_timeout_s': 20.0,
          'arm_interface': 'forward_position', 'camera_timeout_s': 1.0, 'arm_timeout_s': 1.0,
          'joint_lower': [-3.0] * 4, 'joint_upper': [3.0] * 4,
          'max_consecutive_failures': 0}
# 0.9999 maps to 2.9994 rad: 3 rad/s over a 1 s episode, above 2 rad/s.
TOO_FAST = (0.9999, 0.5, 0.5, 0.5)


class FakeCell:
    """This test's camera (any encoding / size), arm (joint_states) and controller, on timers."""

    def __init__(self, world, size=(320, 240), sim_time=None):
        from rosgraph_msgs.msg import Clock
        self.node = world.node('fake_cell')
        self.images = self.node.create_publisher(Image, 'image', qos_profile_sensor_data)
        self.infos = self.node.create_publisher(CameraInfo, 'camera_info',
                                                qos_profile_sensor_data)
        self.joints = self.node.create_publisher(JointState, 'joint_states', 10)
        self.clock = self.node.create_publisher(Clock, '/clock', 10)
        self.commands = self.node.create_publisher(JointState, topics.CONTROLLER_TARGETS,
                                                   qos.EPISODE)
        self.statuses, self.retry, self.observations, self.states = {}, {}, {}, []
        self.arm_commands = []
        self.node.create_subscription(DiagnosticArray, topics.EPISODE_STATUS, self.on_status,
                                      qos.EPISODE)
        self.node.create_subscription(DiagnosticArray, topics.CELL_STATE, self.on_state,
                                      qos.LATCHED)
        self.node.create_subscription(Image, topics.OBSERVATION, self.on_observation,
                                      qos.EPISODE)
        self.node.create_subscription(Float64MultiArray, 'forward_position_controller/commands',
                                      lambda m: self.arm_commands.append(list(m.data)), 100)
        self.resize(size)
        self.encoding, self.info_size, self.moving = 'rgb8', size, True
        self.grey = False
        self.reset_answer, self.resets = True, 0
        self.stamp_offset_s = 0.0                     # a camera on another clock
        self.joint_offset_s = 0.0                     # joint_states stamped this far off
        self.sim_time = sim_time                      # publish /clock from here when set
        self.service = self.node.create_service(Trigger, 'reset_scene', self.on_reset)
        self.node.create_timer(0.03, self.tick)

    def resize(self, size, info_too=False):
        from raed_ros.cell import live, stand_in_camera
        scene = live.LiveCell('air_hockey')
        self.camera = stand_in_camera.CameraModel(width=size[0], height=size[1])
        self.rgb = stand_in_camera.render(self.camera, *scene.scene(), 1)
        scene.close()
        self.size = size
        if info_too:
            self.info_size = size

    def on_reset(self, request, response):
        self.resets += 1
        response.success, response.message = self.reset_answer, 'gripper stuck'
        return response

    def now(self):
        from rclpy.time import Time
        if self.sim_time is None:
            return self.node.get_clock().now()
        return Time(nanoseconds=int(self.sim_time * 1e9))

    def tick(self):
        from rosgraph_msgs.msg import Clock
        if self.sim_time is not None:
            self.sim_time += 0.03
            self.clock.publish(Clock(clock=self.now().to_msg()))
        stamp = self.now().to_msg()
        if self.moving:
            angle = math.sin(time.monotonic())
            state = JointState(name=[f'joint_{i}' for i in range(1, 5)],
                               position=[angle, 0.0, 0.0, 0.0])
            state.header.stamp = (self.now() + Duration(seconds=self.joint_offset_s)).to_msg()
            self.joints.publish(state)
        if self.encoding is None:
            return
        info = CameraInfo(width=self.info_size[0], height=self.info_size[1])
        info.header.stamp = stamp
        self.infos.publish(info)
        width, height = self.size
        image = Image(height=height, width=width, encoding=self.encoding, step=width * 3)
        image.header.stamp = (self.now() + Duration(seconds=self.stamp_offset_s)).to_msg()
        rgb = self.rgb
        if self.grey:
            rgb = np.repeat(rgb.mean(axis=2, keepdims=True).astype(np.uint8), 3, axis=2)
        image.data = rgb.tobytes()
        self.images.publish(image)

    def on_status(self, msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.statuses[int(values['episode'])] = status.message
            self.retry[int(values['episode'])] = values.get('retry')

    def on_state(self, msg):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        self.states.append(dict(values, message=msg.status[0].message))

    def on_observation(self, msg):
        episode_id, observation = convert.image_to_observation(msg)
        self.observations[episode_id] = observation

    def send(self, episode_id, controller=(0.5, 0.6, 0.5, 0.5)):
        self.commands.publish(convert.controller_to_joint_state(list(controller), episode_id))


def start_bridge(world, **parameters):
    from raed_ros.nodes.launcher import module_command, node_arguments
    return world.launch({'episode_bridge_node': module_command('episode_bridge_node')
                         + node_arguments(parameters=dict(BRIDGE, **parameters))},
                        main='episode_bridge_node')


def connect(world, fake, *more):
    world.spin_until(lambda: fake.commands.get_subscription_count() > 0
                     and fake.images.get_subscription_count() > 0
                     and all(p.get_subscription_count() > 0 for p in more), 30.0, 'the bridge')


def outcome(world, fake, episode_id, timeout_s=20.0):
    world.spin_until(lambda: episode_id in fake.statuses or episode_id in fake.observations,
                     timeout_s, f'episode {episode_id}')
    return fake.statuses.get(episode_id)


def test_bridge_fails_bad_episodes_clearly_and_goes_on(ros_world):
    start_bridge(ros_world)
    fake = FakeCell(ros_world)
    connect(ros_world, fake)
    fake.send(1, TOO_FAST)
    assert outcome(ros_world, fake, 1).startswith('refused') and 'joint_1' in fake.statuses[1]
    assert fake.retry[1] == 'false' and fake.resets == 0       # decided before any reset
    assert ros_world.log_contains('preflight passed')
    fake.send(2)
    assert outcome(ros_world, fake, 2) is None and fake.resets == 1
    assert fake.arm_commands and all(len(c) == 4 for c in fake.arm_commands)
    fake.encoding = 'no_such_encoding'
    fake.send(3)
    fake.send(4)
    assert 'unsupported encoding' in outcome(ros_world, fake, 3)
    assert 'unsupported encoding' in outcome(ros_world, fake, 4)
    assert fake.retry[3] == 'true'
    said = [line for line in ros_world.lines if 'unsupported image encoding' in line]
    assert len([line for line in said if 'not shown' not in line]) == 1     # once, counted
    fake.encoding = None                                # no frames at all
    fake.send(5)
    assert outcome(ros_world, fake, 5).startswith('camera timeout')
    fake.encoding = 'rgb8'
    fake.resize((160, 120))                             # another mode: camera_info lags
    fake.send(6)
    ros_world.spin_until(lambda: ros_world.log_contains('until camera_info matches'), 20.0,
                         'the size warning')
    fake.info_size = fake.size                          # camera_info agrees again
    assert outcome(ros_world, fake, 6) is None
    assert fake.observations[6].max() > 0.99             # the puck, through the corners
    fake.moving = False                                  # the arm stands still
    fake.send(7)
    assert outcome(ros_world, fake, 7).startswith('arm timeout')
    fake.moving = True
    fake.send(8)
    assert outcome(ros_world, fake, 8) is None          # and the bridge goes on
    fake.stamp_offset_s = 1000.0                        # frames from another clock, ahead
    fake.send(9)
    assert 'far after the episode window' in outcome(ros_world, fake, 9)
    fake.stamp_offset_s = -1000.0                       # ... or behind
    fake.send(10)
    assert outcome(ros_world, fake, 10).startswith('camera timeout')
    fake.stamp_offset_s = 0.0                           # ... and right again: recovered
    fake.send(11)
    assert outcome(ros_world, fake, 11) is None
    fake.reset_answer = False                           # the reset service says no
    fake.send(12)
    assert outcome(ros_world, fake, 12) == 'reset: reset_scene failed (gripper stuck)'
    fake.node.destroy_service(fake.service)             # ... or is gone
    fake.send(13)
    assert outcome(ros_world, fake, 13).startswith('reset timeout: service reset_scene')


def test_a_persistent_fault_halts_the_cell(ros_world):
    start_bridge(ros_world, max_consecutive_failures=2)
    fake = FakeCell(ros_world)
    connect(ros_world, fake)
    fake.send(1)
    assert outcome(ros_world, fake, 1) is None
    fake.encoding = None                                # the camera dies
    for episode_id in (2, 3, 4):
        fake.send(episode_id)
    assert outcome(ros_world, fake, 2).startswith('camera timeout')
    assert outcome(ros_world, fake, 3).startswith('camera timeout')
    assert outcome(ros_world, fake, 4).startswith('halted: 2 episodes in a row failed with '
                                                  '"camera timeout"')
    assert fake.retry[4] == 'false'
    ros_world.spin_until(lambda: fake.states and fake.states[-1]['state'] == 'halted', 10.0,
                         'cell_state halted')
    assert 'resume' in fake.states[-1]['action']
    commands_then, resets_then = len(fake.arm_commands), fake.resets
    fake.encoding = 'rgb8'
    fake.send(5)                                        # no arm command any more
    assert outcome(ros_world, fake, 5).startswith('halted')
    assert fake.resets == resets_then and len(fake.arm_commands) == commands_then
    assert ros_world.log_contains('No more arm commands')


@pytest.mark.parametrize('case', ['no controller', 'aspect', 'encoding', 'mono', 'mapping'])
def test_the_preflight_stops_a_misconfigured_cell_before_any_arm_command(ros_world, case):
    parameters, size, expected = {}, (320, 240), ''
    if case == 'no controller':
        parameters, expected = {'controller': 'other_controller',
                                'preflight_timeout_s': 2.0}, 'set controller'
    elif case == 'aspect':                                 # a 16:9 mode, 4:3 calibration
        size, expected = (320, 180), 'corners_image_size'
    elif case == 'mapping':
        parameters, expected = {'controller_mapping': 'paper'}, 'controller_mapping'
    graph = start_bridge(ros_world, **parameters)
    fake = FakeCell(ros_world, size=size)
    if case == 'encoding':
        fake.encoding, expected = 'no_such_encoding', "encoding 'no_such_encoding' is not"
    elif case == 'mono':
        fake.grey, expected = True, 'saturation from 0'
    connect(ros_world, fake)
    fake.send(1)
    ros_world.spin_until(lambda: graph.processes['episode_bridge_node'].poll() is not None,
                         30.0, 'the bridge to stop')
    log = '\n'.join(ros_world.lines[-30:])
    assert graph.processes['episode_bridge_node'].returncode == 2, log
    assert ros_world.log_contains(expected) and ros_world.log_contains('No arm command was '
                                                                       'sent'), log
    assert fake.arm_commands == [], log
    assert fake.resets == (1 if case == 'mono' else 0)      # the scene check needs a reset
    ros_world.spin_until(lambda: fake.states and fake.states[-1]['state'] == 'failed', 10.0,
                         'cell_state failed')


def test_operator_reset_keeps_an_early_scene_ready_and_says_what_to_do(ros_world):
    start_bridge(ros_world, reset='operator', operator_timeout_s=1.5)
    fake = FakeCell(ros_world)
    ready = fake.node.create_publisher(Empty, 'scene_ready', 10)
    connect(ros_world, fake, ready)
    fake.send(1)                                        # nobody resets the scene
    assert outcome(ros_world, fake, 1) == ('reset timeout: no scene_ready from the operator '
                                           'in time')
    assert any(s['state'] == 'waiting_for_reset' and 'scene_ready' in s['action']
               and s['episode'] == '1' for s in fake.states)
    ready.publish(Empty())                              # before the request: kept
    ros_world.spin_until(lambda: fake.states[-1]['state'] == 'idle', 10.0, 'idle')
    fake.send(2)
    assert outcome(ros_world, fake, 2) is None
    assert not ros_world.log_contains('episode 2: reset the scene')   # nobody was asked
    fake.send(3)
    ros_world.spin_until(lambda: ros_world.log_contains('episode 3: reset the scene'), 20.0,
                         'the request to the operator')
    ready.publish(Empty())
    assert outcome(ros_world, fake, 3) is None


def test_a_clock_that_jumps_back_costs_at_most_one_episode(ros_world):
    start_bridge(ros_world, use_sim_time=True)
    fake = FakeCell(ros_world, sim_time=1000.0)
    connect(ros_world, fake)
    fake.send(1)
    assert outcome(ros_world, fake, 1) is None
    fake.sim_time = 5.0                                 # the cell restarted: /clock from ~0
    ros_world.spin_until(lambda: ros_world.log_contains('the ROS clock jumped back'), 20.0,
                         'the jump noticed')
    fake.send(2)
    fake.send(3)
    outcome(ros_world, fake, 2)
    assert outcome(ros_world, fake, 3) is None          # at most one episode lost
    assert sum('jumped back' in line for line in ros_world.lines) == 1


def test_raed_operator_shows_the_state_sends_scene_ready_and_saves_a_frame(
        ros_world, tmp_path):
    import os
    import subprocess
    import sys
    import threading
    import cv2
    start_bridge(ros_world, reset='operator', operator_timeout_s=60.0)
    fake = FakeCell(ros_world)
    connect(ros_world, fake)
    operator = subprocess.Popen([sys.executable, '-m', 'raed_ros.cli', 'operator'],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True,
                                env=dict(os.environ, **ros_world.env))
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(operator.stdout.readline, '')),
                              daemon=True)
    reader.start()

    def said(text, what):
        ros_world.spin_until(lambda: any(text in line for line in lines), 30.0,
                             f'{what}; the operator printed {lines}')
    try:
        fake.send(1)
        said('[waiting_for_reset] episode 1', 'the state')
        said('-> reset the scene', 'what to do')
        operator.stdin.write('\n')                       # Enter: the scene is ready
        operator.stdin.flush()
        assert outcome(ros_world, fake, 1) is None
        frame = tmp_path / 'frame.png'
        operator.stdin.write(f's {frame}\n')
        operator.stdin.flush()
        said('saved', 'the frame saved')
        saved = cv2.cvtColor(cv2.imread(str(frame)), cv2.COLOR_BGR2RGB)
        assert np.array_equal(saved, fake.rgb)
        operator.stdin.write('q\n')
        operator.stdin.flush()
        assert operator.wait(timeout=20) == 0
    finally:
        if operator.poll() is None:
            operator.kill()
            operator.wait(timeout=10)


def test_the_bridge_acts_only_on_a_pose_stamped_after_the_reset(ros_world):
    # A joint_states published before a fast reset can arrive after its answer: a
    # position stream starting from that pose would first drive the arm back to
    # where the last episode left it. Poses stamped before the reset are not acted on.
    fake = FakeCell(ros_world, sim_time=100.0)
    fake.joint_offset_s = -50.0            # every pose stamped long before any reset
    start_bridge(ros_world, use_sim_time=True)
    connect(ros_world, fake)
    fake.send(0)
    status = outcome(ros_world, fake, 0)
    assert status and 'joint_states stamped after it' in status, status
    assert "is the arm's clock behind ours?" in status
    assert fake.arm_commands == []          # nothing was sent from the old pose
    fake.joint_offset_s = 0.0
    fake.send(1)
    assert outcome(ros_world, fake, 1) is None, fake.statuses[1]   # an observation
    assert fake.arm_commands
