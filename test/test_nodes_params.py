"""
Node parameters of the wrong type, and the two rclpy internals the nodes use.

Issue 12, defect 4: ``-p graph_wait_s:=15`` (the ROS parser reads an
integer) ended a node with an InvalidParameterTypeException traceback. An
integer is now taken for a float; any other wrong type is refused with one
line naming the parameter and the type. The adapter tests fail when an
rclpy upgrade breaks ``handle.take_message`` or ``Node._parameter_overrides``.
"""

import time

import pytest
from raed_ros.nodes import aurora_node, distraction_node, runtime, simulator_node
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from test_nodes_harness import node_command

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

ALL_PARAMETERS = {**aurora_node.NODE_PARAMETERS, **simulator_node.NODE_PARAMETERS,
                  **distraction_node.NODE_PARAMETERS}


def node_with(world, *arguments):
    """Return a node of ``world`` given ``-p`` ``arguments``."""
    cli = ['--ros-args'] + [part for argument in arguments for part in ('-p', argument)]
    node = rclpy.create_node('params_test', context=world.context, cli_args=cli)
    world.executor.add_node(node)
    return node


def test_an_integer_is_taken_for_a_float_parameter(ros_world):
    node = node_with(ros_world, 'graph_wait_s:=15', 'distraction_timeout_s:=3',
                     'chunk_size:=8', 'resume:=true', 'out_dir:=runs/x')
    values = runtime.declare_node_parameters(node, ALL_PARAMETERS)
    assert values['graph_wait_s'] == 15.0 and type(values['graph_wait_s']) is float
    assert values['distraction_timeout_s'] == 3.0
    assert values['chunk_size'] == 8 and values['resume'] is True
    assert values['out_dir'] == 'runs/x' and values['result_timeout_s'] == 120.0


@pytest.mark.parametrize('argument, message', [
    ('graph_wait_s:=soon', 'parameter graph_wait_s: expected a float, got a string'),
    ('chunk_size:=2.5', 'parameter chunk_size: expected an integer, got a float 2.5'),
    ('chunk_size:=true', 'parameter chunk_size: expected an integer, got a boolean'),
    ('resume:=1', 'parameter resume: expected a boolean (true / false), got an integer'),
    ('bd_frame:=[1, 2]', 'parameter bd_frame: expected a string'),
])
def test_another_wrong_type_is_refused_naming_the_parameter_and_type(
        ros_world, argument, message):
    node = node_with(ros_world, argument)
    with pytest.raises(ValueError, match=message.replace('(', r'\(').replace(')', r'\)')):
        runtime.declare_node_parameters(node, ALL_PARAMETERS)


@pytest.mark.ros
def test_a_node_started_with_an_integer_for_a_float_runs(ros_world):
    ros_world.launch({'distraction_node': node_command('distraction_node', {
        'scenario': 'air_hockey', 'stochasticity': 1, 'seed': 0})}, main='distraction_node')
    ros_world.launch({'simulator_node': node_command('simulator_node', {
        'scenario': 'air_hockey', 'workers': 1, 'distraction_wait_s': 20,
        'distraction_timeout_s': 7})}, main='simulator_node')
    ros_world.spin_until(lambda: ros_world.log_contains('ready: air_hockey'), 90,
                         'the simulator, given integers for float parameters, to be ready')
    assert not ros_world.log_contains('Traceback')
    assert all(graph.processes[name].poll() is None for graph in ros_world.graphs
               for name in graph.processes)


def test_parameter_overrides_adapter_sees_undeclared_parameters(ros_world):
    node = node_with(ros_world, 'graph_wait_s:=15', 'no_such_parameter:=3')
    overrides = runtime.parameter_overrides(node)
    assert set(overrides) >= {'graph_wait_s', 'no_such_parameter'}
    assert overrides['no_such_parameter'].value == 3
    assert not node.has_parameter('no_such_parameter')


def test_take_message_adapter_takes_typed_and_raw_messages(ros_world):
    # A node outside the executor: only take_message takes its messages.
    node = rclpy.create_node('take_test', context=ros_world.context)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    typed = node.create_subscription(String, 'take', lambda m: None, reliable)
    raw = node.create_subscription(String, 'take', lambda m: None, reliable, raw=True)
    publisher = node.create_publisher(String, 'take', reliable)
    wait_for(lambda: publisher.get_subscription_count() == 2, 'both subscriptions matched')
    assert runtime.take_message(typed) is None            # nothing queued yet
    publisher.publish(String(data='hello'))
    for subscription, expected in ((typed, String(data='hello')),
                                   (raw, serialize_message(String(data='hello')))):
        taken = []
        wait_for(lambda: taken.append(runtime.take_message(subscription)) or taken[-1],
                 'the message')
        assert taken[-1] == expected or deserialize_message(taken[-1], String) == \
            String(data='hello')
        assert type(taken[-1]) is type(expected)
    node.destroy_node()


def wait_for(predicate, what, timeout_s=10.0):
    """Poll ``predicate`` (no executor) until true; fail at the deadline."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}')
        time.sleep(0.01)


@pytest.mark.ros
def test_a_node_given_a_wrong_type_exits_with_one_line_and_no_traceback(ros_world):
    graph = ros_world.launch({'simulator_node': node_command('simulator_node', {
        'scenario': 'air_hockey', 'workers': 1, 'chunk_size': 2.5})}, main='simulator_node')
    assert graph.wait(90) == 2
    ros_world.spin_until(
        lambda: ros_world.log_contains('parameter chunk_size: expected an integer, got a float'),
        10, 'the refusal line')
    assert not ros_world.log_contains('Traceback')
