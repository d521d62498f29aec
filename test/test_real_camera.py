"""
The live stand-in's camera as labs' cameras send frames: other encodings, compressed.

live_cell_node with ``camera_encoding`` (Bayer, YUV 4:2:2, BGR) and
``camera_compressed`` (image_transport's ``image/compressed``, with and without
the raw ``image``) in a private ROS domain; this test takes the frames off the
wire, decodes them with :mod:`raed_ros.bridge.frames` and finds the objects
where the same scene rendered here has them. Bad camera parameters stop the
node in one line.
"""

import numpy as np
import pytest
from raed_ros.bridge import frames, stand_in
from raed_ros.nodes import wire
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CompressedImage, Image
from test_nodes_harness import node_command

pytestmark = [pytest.mark.ros]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

SCENARIO = 'object_arrangement'
CELL = {'scenario': SCENARIO, 'stochasticity': 0.0, 'seed': 3, 'image_width': 160,
        'image_height': 120, 'fps': 10.0, 'clock_hz': 10.0, 'joint_state_hz': 10.0}
FRAME_WAIT_S = 90.0
EXIT_WAIT_S = 90.0


@pytest.fixture(scope='module')
def expected():
    """Return the stand-in view and the objects' centroids in the start scene, rendered here."""
    from raed_ros.cell import live, stand_in_camera
    camera = stand_in_camera.CameraModel(width=CELL['image_width'],
                                         height=CELL['image_height'])
    cell = live.LiveCell(SCENARIO, stochasticity=0.0, seed=CELL['seed'])
    rgb = stand_in_camera.render(camera, *cell.scene(), cell.spec.n_objects)
    cell.close()
    view = stand_in.default_view(SCENARIO, camera)
    return view, view.centroids(view.top_view(rgb))


def assert_objects_where_expected(rgb, expected):
    view, centroids = expected
    assert rgb.shape == (CELL['image_height'], CELL['image_width'], 3)
    seen = view.centroids(view.top_view(rgb))
    assert np.abs(seen - centroids).max() < 0.05, (seen, centroids)


@pytest.mark.parametrize('encoding, compressed, raw, expected_format', [
    ('bayer_rggb8', 'png', True, 'bayer_rggb8; png compressed '),
    ('yuv422', 'jpeg', True, 'yuv422; jpeg compressed mono8'),
    ('bgr8', 'jpeg', False, 'bgr8; jpeg compressed bgr8')])
def test_the_stand_in_camera_sends_other_encodings_and_compressed_frames(
        ros_world, expected, encoding, compressed, raw, expected_format):
    parameters = dict(CELL, camera_encoding=encoding, camera_compressed=compressed,
                      camera_raw=raw)
    ros_world.launch({'live_cell_node': node_command('live_cell_node', parameters)},
                     main='live_cell_node')
    node = ros_world.node('camera_test')
    images, packed = [], []
    node.create_subscription(Image, 'image', images.append, qos_profile_sensor_data, raw=True)
    node.create_subscription(CompressedImage, 'image/compressed', packed.append,
                             qos_profile_sensor_data)
    ros_world.spin_until(lambda: len(packed) >= 2 and (len(images) >= 2 or not raw),
                         FRAME_WAIT_S, 'camera frames')
    if raw:
        image = wire.read_image(images[-1])
        assert image.encoding == encoding and image.is_bigendian == 0
        rgb = frames.to_rgb(image.height, image.width, image.encoding, image.is_bigendian,
                            image.step, image.data)
        assert_objects_where_expected(rgb, expected)
    else:
        assert node.count_publishers('/image') == 0
        assert not images
    message = packed[-1]
    assert message.format == expected_format and message.header.frame_id == 'camera'
    assert message.header.stamp.sec > 0 or message.header.stamp.nanosec > 0     # sim time
    decoded = frames.compressed_to_rgb(message.format, bytes(message.data))
    if expected_format.endswith('mono8'):
        assert (np.ptp(decoded, axis=2) == 0).all()       # the plugin sends YUV as grey
    else:
        assert_objects_where_expected(decoded, expected)
    assert ros_world.log_contains('image/compressed (' + compressed + ')')


@pytest.mark.parametrize('parameters, message', [
    ({'camera_encoding': 'nv21'}, 'camera_encoding: expected one of rgb8'),
    ({'camera_compressed': 'h264'}, "camera_compressed: expected '', jpeg or png"),
    ({'camera_raw': False}, 'camera_raw: false needs camera_compressed'),
    ({'camera_encoding': '32FC1', 'camera_compressed': 'png'},
     'camera_compressed png: png compression of 32FC1'),
    ({'camera_encoding': 'yuyv', 'image_width': 161}, 'YUV 4:2:2 needs an even image_width')])
def test_bad_camera_parameters_stop_the_node_naming_them(ros_world, parameters, message):
    graph = ros_world.launch({'live_cell_node': node_command('live_cell_node',
                                                             dict(CELL, **parameters))},
                             main='live_cell_node')
    assert graph.wait(EXIT_WAIT_S) == 2, '\n'.join(ros_world.lines[-20:])
    assert ros_world.log_contains(message), '\n'.join(ros_world.lines[-20:])


def test_the_stand_in_drops_arm_commands_sent_before_its_reset(ros_world):
    # The stand-in's reset is instant; a real cell's is a homing routine that owns the
    # arm, so commands of the last episode still queued when it starts never move the
    # arm afterwards. Here three position commands queue while the cell is stopped, the
    # reset is asked for behind them, and the cell goes on: whatever its executor takes
    # first, the arm must stay home after the reset.
    import os
    import signal
    import time
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from sensor_msgs.msg import JointState
    graph = ros_world.launch({'live_cell_node': node_command(
        'live_cell_node', dict(CELL, real_time_factor=1.0, joint_state_hz=50.0))},
        main='live_cell_node')
    node = ros_world.node('stale_commands_test')
    commands = node.create_publisher(Float64MultiArray, 'forward_position_controller/commands',
                                     10)
    reset = node.create_client(Trigger, 'reset_scene')
    states = []
    node.create_subscription(JointState, 'joint_states', states.append, 10)
    ros_world.spin_until(lambda: commands.get_subscription_count() > 0
                         and reset.service_is_ready() and states, FRAME_WAIT_S, 'the cell')
    cell = graph.processes['live_cell_node'].pid
    os.kill(cell, signal.SIGSTOP)
    try:
        for angle in (0.5, 1.0, 1.5):
            commands.publish(Float64MultiArray(data=[angle, -angle, angle, -angle]))
        answer = reset.call_async(Trigger.Request())
        out = time.monotonic() + 0.3       # let the middleware put them on the wire
        while time.monotonic() < out:
            ros_world.executor.spin_once(timeout_sec=0.05)
    finally:
        os.kill(cell, signal.SIGCONT)
    ros_world.spin_until(answer.done, 30.0, 'the reset')
    assert answer.result().success
    after = len(states)
    ros_world.spin_until(lambda: len(states) >= after + 40, 60.0, 'joint_states after it')
    # 0.8 s of sim time after the reset: a stale command would have turned the arm by now.
    assert np.abs(np.array(states[-1].position)).max() < 0.02, states[-1].position
    commands.publish(Float64MultiArray(data=[0.5, -0.5, 0.5, -0.5]))
    ros_world.spin_until(lambda: abs(states[-1].position[0]) > 0.1, 60.0,
                         'the arm following a command sent after the reset')
