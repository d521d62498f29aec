"""Node run-time helpers on a real rclpy context: draining queues."""

from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture


def test_drain_takes_topics_in_turn_so_a_burst_does_not_hold_back_another(ros_world):
    from raed_ros.nodes import runtime
    from std_msgs.msg import String
    node = ros_world.node('drain_test')
    order = []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    burst = node.create_subscription(String, 'burst', lambda m: order.append(m.data),
                                     reliable)
    other = node.create_subscription(String, 'other', lambda m: order.append(m.data),
                                     reliable)
    publishers = {name: node.create_publisher(String, name, reliable)
                  for name in ('burst', 'other')}
    ros_world.spin_until(lambda: all(p.get_subscription_count() for p in publishers.values()),
                         10, 'matched endpoints')
    for index in range(40):
        publishers['burst'].publish(String(data=f'b{index}'))
    for index in range(3):
        publishers['other'].publish(String(data=f'o{index}'))
    # Reliable: once every message is acknowledged, all 43 wait in the reader.
    for publisher in publishers.values():
        assert publisher.wait_for_all_acked(Duration(seconds=10))
    taken = runtime.drain([burst, other], round_size=8)
    assert taken == 43 and sorted(order) == sorted([f'b{i}' for i in range(40)]
                                                   + ['o0', 'o1', 'o2'])
    assert order.index('o0') == 8         # after the first round of the burst
    assert order[:8] == [f'b{i}' for i in range(8)]
