"""The recorder's cheap paths: whole queues taken at once, message definitions cached."""

import time

import pytest
from raed_ros.bag import graph, writer
from rclpy.duration import Duration

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture


@pytest.mark.ros
def test_take_batch_takes_a_queue_in_order_with_its_receive_times(ros_world):
    from raed_ros.nodes import qos, runtime
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    node = ros_world.node('take_batch_test')
    subscription = node.create_subscription(String, 'batch', lambda m: None, qos.EPISODE,
                                            raw=True)
    publisher = node.create_publisher(String, 'batch', qos.EPISODE)
    ros_world.spin_until(lambda: publisher.get_subscription_count(), 10, 'matched endpoints')
    sent = [String(data=f'message {index}') for index in range(40)]
    before_ns = time.time_ns()
    for message in sent:
        publisher.publish(message)
    # Reliable: once every message is acknowledged, all 40 wait in the reader.
    assert publisher.wait_for_all_acked(Duration(seconds=10))
    after_ns = time.time_ns()
    taken = runtime.take_batch(subscription, 25) + runtime.take_batch(subscription, 25)
    assert [data for data, _ in taken] == [serialize_message(m) for m in sent]
    stamps = [stamp for _, stamp in taken]
    assert before_ns <= stamps[0] and stamps == sorted(stamps) and stamps[-1] <= after_ns
    assert runtime.take_batch(subscription, 25) == []


def test_message_definitions_are_rosbags_own_and_cached_per_rosbags_version(tmp_path,
                                                                            monkeypatch):
    cache = tmp_path / 'definitions.json'
    monkeypatch.setattr(writer, 'definitions_cache', lambda: cache)
    monkeypatch.setattr(writer, '_DEFINITIONS', {})
    store = writer.typestore()
    recorded = sorted({msgtype for msgtype, _ in graph.TOPICS.values()})
    expected = {t: (store.generate_msgdef(t, ros_version=2)[0], store.hash_rihs01(t))
                for t in recorded}
    assert {t: writer.message_definition(t) for t in recorded} == expected
    assert cache.is_file()
    # A new process (an empty memory) reads them back without the type store.
    monkeypatch.setattr(writer, '_DEFINITIONS', {})
    with monkeypatch.context() as patched:
        patched.setattr(writer, 'typestore', lambda: pytest.fail('the cache was not used'))
        assert {t: writer.message_definition(t) for t in recorded} == expected
    # An unreadable cache is rebuilt from the type store.
    cache.write_text('{not json')
    monkeypatch.setattr(writer, '_DEFINITIONS', {})
    assert writer.message_definition(graph.IMAGE) == expected[graph.IMAGE]
    assert 'sensor_msgs/msg/Image' in cache.read_text()
