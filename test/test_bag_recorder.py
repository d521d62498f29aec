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


# --- camera frames: episode windows, every k-th ------------------------------------------

def test_the_camera_filter_keeps_frames_inside_episode_windows_then_every_kth():
    from raed_ros.bag.camera import CameraFilter
    frames = [(t, f'frame {t}') for t in range(0, 100, 5)]
    windows = CameraFilter(every=1, window=True)
    windows.command(7, 10)          # episode 7: command at 10, observation at 30
    windows.command(8, 12)          # a batch: episode 8 opens with it ...
    windows.command(7, 20)          # (a re-sent command keeps the first time)
    windows.finished(7, 30)
    windows.finished(8, 40)         # ... and closes later
    windows.command(9, 60)          # episode 9 still open at the last frame
    kept = [t for t, _ in windows.select(frames)]
    assert kept == [10, 15, 20, 25, 30, 35, 40, 60, 65, 70, 75, 80, 85, 90, 95]
    assert (windows.kept, windows.dropped) == (15, 5)
    every = CameraFilter(every=3, window=True)
    every.command(1, 10)
    every.finished(1, 40)
    assert [t for t, _ in every.select(frames)] == [10, 25, 40]
    assert [t for t, _ in CameraFilter(every=4, window=False).select(frames)] == \
        [0, 20, 40, 60, 80]
    # The count goes on across batches (a recorder hands them over every 0.2 s).
    split = CameraFilter(every=4, window=False)
    assert [t for t, _ in split.select(frames[:7]) + split.select(frames[7:])] == \
        [0, 20, 40, 60, 80]
    assert CameraFilter(every=2).describe() == 'inside episode windows, every 2'
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match='camera_every'):
            CameraFilter(every=bad)


def test_the_camera_filter_applies_window_events_in_receive_order_whatever_order_given():
    # A recorder takes its topics one after another: an episode's observation (received
    # at 30) can be handed over before its command (received at 10).
    from raed_ros.bag.camera import CameraFilter
    from raed_ros.nodes import convert, recorder_node
    from rclpy.serialization import serialize_message
    import numpy as np
    frames = [(t, f'frame {t}') for t in range(0, 60, 5)]
    given = CameraFilter()
    given.tell([(30, 'finished', 4), (10, 'command', 4)])
    assert [t for t, _ in given.select(frames)] == [10, 15, 20, 25, 30]
    assert given.open == {}
    # The events of the messages themselves: the episode id from the header stamp.
    command = serialize_message(convert.controller_to_joint_state([0.5] * 4, 4))
    result = serialize_message(convert.observation_to_image(np.zeros((40, 40)), 4, 'c'))
    assert recorder_node.window_events(10, 'command', command) == [(10, 'command', 4)]
    assert recorder_node.window_events(30, 'result', result) == [(30, 'finished', 4)]
    assert recorder_node.window_events(5, 'result', b'junk') == []


def test_the_episode_id_is_read_from_the_raw_header_stamp():
    from raed_ros.bag import messages
    from raed_ros.nodes import convert
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image
    episode_id = 5 * 2 ** 33 + 1_234_567_891
    data = convert.controller_to_joint_state_bytes([0.25] * 4, episode_id)
    assert messages.header_stamp_id(data) == episode_id
    image = Image(height=1, width=1, encoding='mono8', step=1, data=b'\x00')
    image.header.stamp = convert.episode_stamp(episode_id)
    assert messages.header_stamp_id(serialize_message(image)) == episode_id
    for junk in (b'', b'\x00\x01\x00\x00' + b'\xff' * 8):
        with pytest.raises(ValueError):
            messages.header_stamp_id(junk)


# --- what a closed bag says: compression, every topic, ros_distro -----------------------

def _write_small_bag(path, storage, compression, count=40):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image
    bag = writer.BagWriter(path, storage, writer.run_identity('', 7), compression=compression)
    bag.add_topic('/image', graph.IMAGE, [graph.PROFILES['sensor']])
    bag.add_topic('/diagnostics', graph.DIAGNOSTIC_ARRAY, [graph.PROFILES['latched']])
    sent = []
    for index in range(count):
        frame = Image(height=48, width=64, encoding='rgb8', step=192,
                      data=bytes([index % 7]) * (48 * 192))
        sent.append((10 ** 18 + index, serialize_message(frame)))
        bag.write('/image', *sent[-1])
        if index % 16 == 15:
            bag.flush()
    bag.close()
    return sent


@pytest.mark.parametrize('storage, compression', [
    ('mcap', 'zstd'), ('mcap', 'lz4'), ('mcap', 'none'), ('sqlite3', 'zstd'),
    ('sqlite3', 'none')])
def test_a_closed_bag_is_compressed_lists_every_topic_and_says_jazzy(tmp_path, storage,
                                                                     compression):
    import yaml
    from rosbags.highlevel import AnyReader
    path = tmp_path / 'bag'
    sent = _write_small_bag(path, storage, compression)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['ros_distro'] == 'jazzy'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {'/image': len(sent), '/diagnostics': 0}
    per_message = storage == 'sqlite3' and compression == 'zstd'
    assert (info['compression_mode'], info['compression_format']) == \
        (('message', 'zstd') if per_message else ('', ''))
    with AnyReader([path]) as bag:
        assert {c.topic: c.msgcount for c in bag.connections} == counts
        assert [(stamp, bytes(data)) for _, stamp, data in bag.messages()] == sent
    if storage == 'mcap':
        from mcap.reader import make_reader
        with open(path / 'bag.mcap', 'rb') as stream:
            mcap = make_reader(stream)
            summary = mcap.get_summary()
            assert {c.compression for c in summary.chunk_indexes} == \
                {'' if compression == 'none' else compression}
            assert [m.data for _, _, m in mcap.iter_messages()] == [d for _, d in sent]
            embedded = [m.metadata['serialized_metadata'] for m in mcap.iter_metadata()]
            assert len(embedded) == 1 and 'ros_distro: jazzy' in embedded[0]
        if compression != 'none':    # 40 frames of one byte value: a few hundred bytes
            assert (path / 'bag.mcap').stat().st_size < sum(len(d) for _, d in sent) / 20
    else:
        import sqlite3
        with sqlite3.connect(path / 'bag.db3') as db:
            assert db.execute('SELECT ros_distro FROM schema').fetchall() == [('jazzy',)]


def test_sqlite3_refuses_lz4_and_unknown_compressions_are_refused(tmp_path):
    with pytest.raises(ValueError, match='sqlite3 bags compress message by message'):
        writer.BagWriter(tmp_path / 'a', 'sqlite3', compression='lz4')
    with pytest.raises(ValueError, match="expected one of \\['zstd', 'lz4', 'none'\\]"):
        writer.BagWriter(tmp_path / 'b', 'mcap', compression='gzip')
    assert not (tmp_path / 'a').exists() and not (tmp_path / 'b').exists()


# --- an observer never ends the run -------------------------------------------------------

def _observer_graph(tmp_path, optional):
    """Run a graph whose main exits 0 once the observer's death is warned about (5 at 60 s)."""
    import sys
    from raed_ros.nodes import launcher
    flag = tmp_path / 'warned'
    main = [sys.executable, '-c',
            'import pathlib, sys, time\n'
            'deadline = time.monotonic() + 60\n'
            'while not pathlib.Path(sys.argv[1]).exists() and time.monotonic() < deadline:\n'
            '    time.sleep(0.05)\n'
            'sys.exit(0 if pathlib.Path(sys.argv[1]).exists() else 5)\n', str(flag)]
    dies = [sys.executable, '-c', 'import sys; sys.exit(3)']
    lines = []

    def sink(line):
        lines.append(line)
        if 'WARNING' in line:
            flag.touch()
    graph = launcher.ProcessGraph({'recorder_node': dies, 'aurora_node': main}, sink=sink,
                                  respawn={'recorder_node': 1}, optional=optional)
    with graph:
        status = graph.wait(60)
    return status, lines


def test_a_recorder_that_dies_is_respawned_then_left_out_and_the_run_goes_on(tmp_path):
    status, lines = _observer_graph(tmp_path, optional=['recorder_node'])
    assert status == 0, lines
    assert sum('started recorder_node' in line for line in lines) == 2
    assert any('recorder_node exited with status 3; respawning it (0 respawn(s) left)' in line
               for line in lines)
    assert any('WARNING: recorder_node exited with status 3; the run goes on WITHOUT it'
               in line for line in lines)
    # A peer that is not an observer stops the graph once its respawns are spent.
    (tmp_path / 'peer').mkdir()
    status, lines = _observer_graph(tmp_path / 'peer', optional=())
    assert status == 1 and any('stopping the graph' in line for line in lines), lines


def test_the_record_flags_of_raed_cell_become_recorder_parameters(tmp_path):
    import argparse
    import pathlib
    from raed_ros.nodes import cell
    parser = argparse.ArgumentParser()
    cell.add_arguments(parser)

    def settings(*argv):
        return cell.recorder_parameters(parser.parse_args(list(argv)))
    args = parser.parse_args(['--record'])
    assert args.record_on_death == 'respawn' and settings('--record') == {}
    chosen = settings('--real-stand-in', '--record', '--record-camera', '--record-compression',
                      'lz4', '--record-camera-every', '5', '--no-record-camera-window')
    assert chosen == {'compression': 'lz4', 'camera_every': 5, 'camera_window': False}
    for argv, message in [(('--record', 'sqlite3', '--record-compression', 'lz4'), 'sqlite3'),
                          (('--record', '--record-camera-every', '2'), 'need --record-camera'),
                          (('--record', '--record-camera', '--record-camera-every', '0'),
                           'at least 1'),
                          (('--record-compression', 'zstd'), 'need --record')]:
        with pytest.raises(ValueError, match=message):
            settings(*argv)
    config = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'real_stand_in.yaml'
    commands = cell.stand_in_commands(str(config), tmp_path / 'run', record='mcap',
                                      record_camera=True,
                                      node_parameters={'recorder_node': chosen})
    rules = [a for a in commands['recorder_node'] if ':=' in a]
    for rule in ('compression:=lz4', 'camera_every:=5', 'camera_window:=false',
                 'camera_topic:=image'):
        assert any(r.endswith(rule) for r in rules), (rule, rules)
