"""
``raed cell --real-stand-in --record`` without ``--record-camera`` starts its recorder.

Its camera_topic is empty; ``-p camera_topic:=`` is no parameter rule ROS can
parse, so the launcher quotes every string ROS would not read back as itself.
"""

import pathlib

import pytest
from raed_ros.nodes import cell, launcher
from test_nodes_graph import GRAPH_TIMEOUT_S

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture
REPO = pathlib.Path(__file__).resolve().parents[1]


def test_strings_travel_as_strings_in_parameter_rules():
    arguments = launcher.node_arguments(None, {'empty': '', 'digits': '123', 'word': 'true',
                                               'path': '/tmp/x', 'run': '4-1234567'})
    rules = dict(a.split(':=', 1) for a in arguments if ':=' in a)
    assert rules == {'empty': "''", 'digits': "'123'", 'word': "'true'", 'path': '/tmp/x',
                     'run': '4-1234567'}


def test_command_line_settings_win_over_the_params_files_node_sections():
    # ROS gives a file's `aurora_node:` section precedence over a plain -p rule, so
    # the launcher names the node in each rule (a namespaced node's section of a
    # plain name does not apply, and neither does such a rule).
    arguments = launcher.node_arguments('cell.yaml', {'out_dir': '/tmp/x'}, node='aurora_node')
    assert arguments == ['--ros-args', '--params-file', 'cell.yaml',
                         '-p', 'aurora_node:out_dir:=/tmp/x']
    namespaced = launcher.node_arguments('cell.yaml', {'out_dir': '/tmp/x'}, namespace='lab',
                                         node='aurora_node')
    assert '-p' in namespaced and 'out_dir:=/tmp/x' in namespaced


@pytest.mark.ros
@pytest.mark.slow
def test_the_real_cell_recorder_starts_without_the_camera(ros_world, tmp_path):
    commands = cell.stand_in_commands(str(REPO / 'config' / 'real_stand_in.yaml'),
                                      tmp_path / 'run', record='mcap')
    assert "recorder_node:camera_topic:=''" in commands['recorder_node']
    graph = ros_world.launch({'recorder_node': commands['recorder_node']},
                             main='recorder_node')
    ros_world.spin_until(lambda: ros_world.log_contains('topic(s) into'), GRAPH_TIMEOUT_S,
                         'the recorder to open its bag')
    assert graph.processes['recorder_node'].poll() is None, '\n'.join(ros_world.lines[-20:])
    assert not ros_world.log_contains("Couldn't parse parameter override rule")
