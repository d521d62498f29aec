"""
The real-cell graph: aurora_node + episode_bridge_node + live_cell_node, and bad input.

End to end, a tiny AURORA run goes through the bridge onto the live stand-in
cell (camera frames, arm commands, reset service, /clock with use_sim_time)
for both scenarios and both arm interfaces, faster than real time, and writes
its run directory. The bridge alone, with a test as its camera and arm, is
test/test_real_bridge.py.
"""

import csv
import json
import pathlib

import numpy as np
import pytest
from raed_ros import run_config
from raed_ros.aurora.recorder import config_document
from raed_ros.nodes import cell
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

# Tiny budget, short episodes (2 s of sim time) at 10 x real time.
TINY = {'method': 'raed', 'stochasticity': 0.5, 'seed': 3,
        'aurora.iterations': 2, 'aurora.batch_size': 4,
        'aurora.first_training_iteration': 2, 'aurora.training_frequency': 2,
        'aurora.metrics_every': 1, 'aurora.figures': False, 'training.max_epochs': 2,
        'cell.duration_s': 2.0}
STAND_IN = {'image_width': 160, 'image_height': 120, 'clock_hz': 50.0}
# 2 s episodes turn joints 5 x faster than the paper's 10 s ones.
FAST_ARM = {'max_joint_speed': 10.0}
GRAPH_TIMEOUT_S = 150.0


@pytest.mark.parametrize('scenario, interface, camera_truth', [
    ('air_hockey', 'joint_trajectory', True),
    ('object_arrangement', 'forward_position', False)])
def test_aurora_runs_on_the_live_stand_in_through_the_bridge(ros_world, tmp_path, scenario,
                                                             interface, camera_truth):
    config = tmp_path / 'tiny.yaml'
    config.write_text(config_document(run_config.load(None, dict(TINY, scenario=scenario))))
    out = tmp_path / 'run'
    bridge = dict(FAST_ARM, ground_truth='camera' if camera_truth else 'none')
    # Cameras as labs have them: a usb_cam-like yuv422 stream, or the bridge on
    # image_transport's compressed topic (jpeg; the raw stream is recorded).
    stand_in = dict(STAND_IN, camera_encoding='rgb8' if camera_truth else 'yuv422',
                    camera_compressed='jpeg' if camera_truth else '')
    bridge['image_transport'] = 'compressed' if camera_truth else 'raw'
    # The air-hockey run is also recorded, camera stream included (raed cell --real-stand-in
    # --record --record-camera).
    commands = cell.stand_in_commands(
        str(config), out, arm_interface=interface, real_time_factor=10.0,
        node_parameters={'live_cell_node': stand_in, 'episode_bridge_node': bridge,
                         'aurora_node': {'ground_truth': camera_truth,
                                         'progress_every_s': 0.3}},
        record='mcap' if camera_truth else None, record_camera=camera_truth)
    graph = ros_world.launch(commands)
    status = graph.wait(GRAPH_TIMEOUT_S)
    # The run is over when aurora_node exits; its peers, the recorder among them, are
    # stopped (as raed cell does) before their files are read: the recorder completes its
    # bag only then (a bag read before held 7 of its 8 observations in a CI run).
    graph.stop()
    log = '\n'.join(ros_world.lines[-80:])
    assert status == 0, log
    for name in ('collection.npz', 'metrics.csv', 'summary.json', 'model.pt'):
        assert (out / name).is_file(), name
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['iterations'] == 2 and summary['collection_size'] >= 1
    assert summary['no_move'] is None                      # no clean re-runs: left empty
    with open(out / 'metrics.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [r['diversity'] for r in rows] == ['', '']
    with np.load(out / 'collection.npz') as arrays:
        assert arrays['observations'].max() > 0.5           # the objects are in them
        if camera_truth:
            starts = np.array([[3.55, 3.0]])
            unmoved = ~arrays['moved'].any(axis=1)
            # Camera ground truth: where the objects are, within a fraction of a unit.
            if unmoved.any():
                assert np.abs(arrays['final_positions'][unmoved] - starts).max() < 0.05
    if camera_truth:
        assert summary['no_move_as_happened'] is not None and rows[-1]['diversity_as_happened']
        assert ros_world.log_contains('clean_metrics: false')
    else:
        empty = ('diversity', 'no_move', 'no_move_both', 'diversity_as_happened')
        assert all(summary[k] is None for k in empty)
        assert rows[-1]['no_move_as_happened'] == ''
        assert ros_world.log_contains('ground_truth: false')
    if camera_truth:
        assert_recorded(out / 'bag', episodes=2 * 4)
        # Offline analysis of the real-cell bag: as-happened metrics equal metrics.csv,
        # the distraction-free ones are left empty as the run left them.
        from raed_ros.bag import analyze
        status, result = analyze.analyze(out, tmp_path / 'analysis', figures_on=False,
                                         log=lambda *a: None)
        assert status == 0 and result['matches_metrics_csv'], result['differences']
        assert result['metrics']['diversity'] is None
        assert result['metrics']['no_move_as_happened'] == summary['no_move_as_happened']
    # (An episode may fail under a heavy load, a camera timeout; it is re-sent.)
    assert not ros_world.log_contains('telling AURORA without it'), log
    assert ros_world.log_contains('/4 done in') and ros_world.log_contains('ETA'), log


def assert_recorded(bag, episodes):
    """Check the real-cell bag: every episode's target and observation, camera frames."""
    from raed_ros.bag import reader
    with reader.open_bag(bag) as opened:
        counts = {name: topic.count for name, topic in opened.topics.items()}
        assert opened.topics['/image'].msgtype == 'sensor_msgs/msg/Image'
        assert sum(1 for _ in opened.messages(['/observation'])) == episodes
    assert counts['/observation'] == episodes and counts['/controller_targets'] >= episodes
    assert counts['/image'] > episodes                 # the stream, not only the snapshots
    assert '/distractions' not in counts and '/clean_targets' not in counts


def test_refused_controllers_are_told_without_a_reset_or_a_resend(ros_world, tmp_path):
    # Joints turning at most 1.3 rad/s over a 2 s episode refuse about half of
    # the controllers (a joint value below 0.086 or above 0.914): each is
    # refused before any reset, on episode_status with retry false, and told
    # to AURORA without a result at once; the others run.
    config = tmp_path / 'tiny.yaml'
    config.write_text(config_document(run_config.load(None, dict(TINY, scenario='air_hockey'))))
    out = tmp_path / 'run'
    bridge = dict(FAST_ARM, max_joint_speed=1.3)
    commands = cell.stand_in_commands(
        str(config), out, real_time_factor=10.0,
        node_parameters={'live_cell_node': STAND_IN, 'episode_bridge_node': bridge,
                         'aurora_node': {'max_resends': 1}})
    status = ros_world.launch(commands).wait(GRAPH_TIMEOUT_S)
    log = '\n'.join(ros_world.lines[-80:])
    assert status == 0, log
    assert ros_world.log_contains('cannot run it: telling AURORA without it'), log
    assert ros_world.log_contains('(not sent, never re-sent)'), log
    refused = [line for line in ros_world.lines if 'refused: stage 1' in line
               and 'failed (' in line]
    assert refused == [], refused                       # never re-sent as a failure
    with open(out / 'metrics.csv', newline='') as stream:
        rejected = sum(int(row['rejected']) for row in csv.DictReader(stream))
    assert rejected >= 1


def test_live_cell_looks_like_hardware_and_drops_bad_commands(ros_world):
    from raed_ros.nodes.launcher import module_command, node_arguments
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    ros_world.launch({'live_cell_node': module_command('live_cell_node') + node_arguments(
        parameters={'scenario': 'air_hockey', 'stochasticity': 1.0, 'real_time_factor': 5.0})},
        main='live_cell_node')
    node = ros_world.node('hardware_client')
    seen = {}
    for msg_type, topic, profile in ((Image, 'image', qos_profile_sensor_data),
                                     (CameraInfo, 'camera_info', qos_profile_sensor_data),
                                     (JointState, 'joint_states', 10), (Clock, '/clock', 1)):
        node.create_subscription(msg_type, topic, lambda m, t=topic: seen.__setitem__(t, m),
                                 profile)
    trajectories = node.create_publisher(JointTrajectory,
                                         'joint_trajectory_controller/joint_trajectory', 10)
    positions = node.create_publisher(Float64MultiArray, 'forward_position_controller/commands',
                                      10)
    reset = node.create_client(Trigger, 'reset_scene')
    ros_world.spin_until(lambda: len(seen) == 4 and reset.service_is_ready()
                         and trajectories.get_subscription_count() > 0
                         and positions.get_subscription_count() > 0, 30.0, 'the live cell')
    image = seen['image']
    assert (image.width, image.height, image.encoding) == (640, 480, 'rgb8')
    assert seen['camera_info'].width == 640 and seen['camera_info'].k[0] > 0
    assert list(seen['joint_states'].name) == [f'joint_{i}' for i in range(1, 5)]
    future = reset.call_async(Trigger.Request())
    ros_world.spin_until(future.done, 10.0, 'reset_scene')
    assert future.result().success and 'puck' in future.result().message
    bad = JointTrajectory(joint_names=['a', 'b', 'c', 'd'],
                          points=[JointTrajectoryPoint(positions=[0.0] * 4)])
    trajectories.publish(bad)
    positions.publish(Float64MultiArray(data=[0.0, 0.1]))
    ros_world.spin_until(lambda: ros_world.log_contains('dropped joint trajectory')
                         and ros_world.log_contains('dropped position command'), 10.0,
                         'the bad commands logged')
    positions.publish(Float64MultiArray(data=[1.0, 0.0, 0.0, 0.0]))   # a good one: it turns
    ros_world.spin_until(lambda: seen['joint_states'].position[0] > 0.5, 20.0, 'the arm')


def test_the_camera_stream_is_recorded_only_from_the_real_cell(tmp_path):
    import subprocess
    import sys
    for extra in ([], ['--real-stand-in']):
        done = subprocess.run([sys.executable, '-m', 'raed_ros.cli', 'cell', '--record-camera',
                               '--out', str(tmp_path / 'run'), *extra],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, done.stdout + done.stderr
        assert ('is for --real-stand-in' in done.stdout if not extra
                else '--record-camera needs --record' in done.stdout)


def test_the_real_cell_template_runs_on_the_stand_in_with_an_operator(ros_world, tmp_path):
    # config/real_cell.yaml as a lab copies it (operator reset, joint limits of +-2.0
    # on joints 2-4): every controller fits the arm, an operator (this test, on
    # cell_state) resets each episode, and the command line's out_dir wins over
    # the file's aurora_node section (runs/real).
    from diagnostic_msgs.msg import DiagnosticArray
    from raed_ros.contract import topics
    from raed_ros.nodes import qos
    from std_msgs.msg import Empty
    out = tmp_path / 'run'
    template = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'real_cell.yaml'
    commands = cell.stand_in_commands(
        str(template), out, overrides={'aurora.iterations': 1, 'aurora.batch_size': 4},
        real_time_factor=10.0, node_parameters={'live_cell_node': STAND_IN})
    operator = ros_world.node('operator')
    ready = operator.create_publisher(Empty, 'scene_ready', 10)
    asked = []

    def on_state(msg):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        if values['state'] == 'waiting_for_reset' and values['episode'] not in asked:
            asked.append(values['episode'])
            ready.publish(Empty())
    operator.create_subscription(DiagnosticArray, topics.CELL_STATE, on_state, qos.LATCHED)
    graph = ros_world.launch(commands)
    ros_world.spin_until(lambda: graph.processes['aurora_node'].poll() is not None,
                         GRAPH_TIMEOUT_S, 'the run')
    log = '\n'.join(ros_world.lines[-60:])
    assert graph.wait(30.0) == 0, log
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['iterations'] == 1
    with open(out / 'metrics.csv', newline='') as stream:
        row, = list(csv.DictReader(stream))
    assert int(row['rejected']) == 0, log                  # every controller fits the arm
    assert len(asked) == 4                                  # one reset per episode
    assert not ros_world.log_contains('refused'), log


def test_raed_bench_real_compares_the_position_stream_with_the_simulator_driven_alike(
        ros_world):
    # The forward-position stream ramps each stage's line (at most max_joint_speed):
    # the arm takes another path than the stage schedule's, so the benchmark's
    # reference is the simulator driven by that stream. Through the graph at real
    # time the observations must match it (a median IoU of 0.56 while commands of the
    # last episode still moved the arm after the reset).
    import os
    import subprocess
    import sys
    done = subprocess.run(
        [sys.executable, '-m', 'raed_ros.cli', 'bench', 'real', '--scenario',
         'object_arrangement', '--arm-interface', 'forward_position', '--episodes', '2',
         '--real-time-factor', '1', '--timeout', '120'],
        env=dict(os.environ, **ros_world.env), capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.startswith('{')]
    episodes = [line for line in lines if 'episode' in line]
    assert [e['outcome'] for e in episodes] == ['ok', 'ok'], episodes
    assert min(e['iou_with_simulator'] for e in episodes) >= 0.8, episodes
    assert lines[-1]['summary']['episodes_per_s'] > 0
