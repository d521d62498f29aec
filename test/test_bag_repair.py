"""
Bags cut by SIGKILL, repaired with ``raed repair-bag``, then read by every reader.

A killed writer leaves no metadata.yaml and, for MCAP, no summary or footer.
After the repair rosbags' ``AnyReader`` and the ``mcap`` package's indexed
reader (``make_reader``, summary present) read every message written before
the last flush, every recorded topic is listed (with 0 messages too), and the
cut MCAP file is kept beside the repaired one. First a writer process, then a
real recorder_node recording a small graph (commands, observations, camera
frames), then a ``raed cell`` run whose recorder is killed mid-run: it is
respawned into ``bag.1``, the run exits 0 with the collection an unrecorded
run builds, and both bags read back after the repair.
"""

import json
import os
import signal
import subprocess
import sys

import pytest
from raed_ros import cli
from raed_ros.bag import graph, reader

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

KILLED_WRITER = """
import json, os, pathlib, signal, sys
from raed_ros.bag import graph, writer
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
storage, compression, path = sys.argv[1:4]
topics = {'/image': graph.IMAGE, '/diagnostics': graph.DIAGNOSTIC_ARRAY}
bag = writer.BagWriter(pathlib.Path(path), storage,
                       writer.run_identity('', 3, topics=json.dumps(topics)),
                       compression=compression)
bag.add_topic('/image', graph.IMAGE, [graph.PROFILES['sensor']])
for index in range(120):
    frame = Image(height=32, width=32, encoding='mono8', step=32, data=bytes([index]) * 1024)
    frame.header.frame_id = str(index)
    bag.write('/image', 10 ** 18 + index, serialize_message(frame))
    if index == 79:
        bag.flush()        # 80 messages durable; the 40 after it may or may not be
print('flushed', flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def read_back(path):
    """Read a repaired bag with AnyReader and (MCAP) make_reader; return {topic: [(t, bytes)]}."""
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as bag:
        listed = {c.topic: c.msgcount for c in bag.connections}
        messages = {topic: [] for topic in listed}
        for connection, stamp, data in bag.messages():
            messages[connection.topic].append((stamp, bytes(data)))
    assert {t: len(m) for t, m in messages.items()} == listed
    mcap_files = list(path.glob('*.mcap'))
    if mcap_files:
        from mcap.reader import make_reader
        with open(mcap_files[0], 'rb') as stream:
            mcap = make_reader(stream)
            summary = mcap.get_summary()
            assert summary is not None and summary.statistics.message_count == \
                sum(listed.values())
            theirs = {}
            for _, channel, message in mcap.iter_messages():
                theirs.setdefault(channel.topic, []).append((message.log_time,
                                                             bytes(message.data)))
        assert {t: m for t, m in messages.items() if m} == theirs
    return messages


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_bag_cut_by_sigkill_is_repaired_into_one_every_reader_reads(tmp_path, storage):
    path = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-c', KILLED_WRITER, storage, 'zstd', str(path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == -signal.SIGKILL and 'flushed' in done.stdout, done.stderr
    assert not (path / 'metadata.yaml').exists()
    cut = sorted(p.name for p in path.iterdir())
    assert cli.main(['repair-bag', str(path)]) == 0
    messages = read_back(path)
    assert set(messages) == {'/image', '/diagnostics'} and messages['/diagnostics'] == []
    frames = messages['/image']
    assert 80 <= len(frames) <= 120
    assert [t for t, _ in frames] == [10 ** 18 + i for i in range(len(frames))]
    import yaml
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['ros_distro'] == 'jazzy' and info['message_count'] == len(frames)
    assert info['custom_data']['raed_ros.seed'] == '3'
    assert 'cut' in info['custom_data']['raed_ros.repaired']
    if storage == 'mcap':
        assert (path / 'bag.mcap.cut').is_file()        # the cut file is kept
        assert cut == ['bag.mcap', 'recording.json']
    # The analysis' reader takes the repaired bag as a closed one, and a second repair
    # leaves it as it is.
    with reader.open_bag(path) as bag:
        assert not bag.recovered and bag.topics['/image'].count == len(frames)
    before = {p.name: p.stat().st_mtime_ns for p in path.iterdir()}
    assert cli.main(['repair-bag', str(path)]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in path.iterdir()} == before


SPILLED_SQLITE = """
import os, signal, sys
from raed_ros.bag import writer
bag = writer.BagWriter(sys.argv[1], 'sqlite3', {'raed_ros.seed': '1'}, flush_s=3600)
bag.add_topic('/t', 'std_msgs/msg/String')
for i in range(400):    # 50 committed, then ~17 MB more: sqlite spills them into the file
    bag.write('/t', i, b'\\x00\\x01\\x00\\x00' + os.urandom(50000))
    if i == 49:
        bag.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_cut_sqlite3_bag_is_rolled_back_to_its_last_commit(tmp_path):
    path = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-c', SPILLED_SQLITE, str(path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == -signal.SIGKILL, done.stderr
    assert (path / 'bag.db3-journal').is_file()       # the interrupted transaction
    assert cli.main(['repair-bag', str(path)]) == 0
    assert not (path / 'bag.db3-journal').exists()    # rolled back by sqlite
    assert [t for t, _ in read_back(path)['/t']] == list(range(50))


def test_repair_bag_refuses_what_is_no_bag(tmp_path, capsys):
    assert cli.main(['repair-bag', str(tmp_path / 'none')]) == 2
    (tmp_path / 'empty').mkdir()
    assert cli.main(['repair-bag', str(tmp_path / 'empty')]) == 2
    assert 'neither a bag nor a run directory' in capsys.readouterr().err


# --- a real recorder_node, killed -----------------------------------------------------------

RECORDED = ['controller_targets', 'observation', 'ground_truth', 'diagnostics']
EPISODES = 3
FRAMES = 5          # camera frames before each command, inside each episode, after the last


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_killed_recorder_node_leaves_a_bag_that_repairs_into_a_readable_one(
        ros_world, tmp_path, storage):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    import numpy as np
    from raed_ros.nodes import convert, launcher, qos
    from rclpy.duration import Duration
    from sensor_msgs.msg import Image, JointState, PointCloud2
    bag_path = tmp_path / 'bag'
    command = launcher.module_command('recorder_node') + launcher.node_arguments(None, {
        'bag_path': str(bag_path), 'storage': storage, 'topics': RECORDED,
        'camera_topic': 'image', 'flush_s': 0.2})
    node = ros_world.node('small_cell')
    commands = node.create_publisher(JointState, 'controller_targets', qos.EPISODE)
    observations = node.create_publisher(Image, 'observation', qos.EPISODE)
    node.create_publisher(PointCloud2, 'ground_truth', qos.EPISODE)     # never publishes
    diagnostics = node.create_publisher(DiagnosticArray, 'diagnostics', qos.LATCHED)
    camera = node.create_publisher(Image, 'image', qos.SENSOR)
    recorder = ros_world.launch({'recorder_node': command}, main='recorder_node')
    # It takes commands once every other recorded topic has a publisher.
    ros_world.spin_until(lambda: commands.get_subscription_count() > 0, 60,
                         'the recorder to subscribe to controller_targets')
    ros_world.spin_until(lambda: camera.get_subscription_count() > 0, 10, 'the camera match')

    def frames(tag):
        for index in range(FRAMES):
            frame = Image(height=4, width=4, encoding='mono8', step=4, data=bytes(16))
            frame.header.frame_id = f'{tag} {index}'
            camera.publish(frame)

    frames('before')
    for episode_id in range(EPISODES):
        commands.publish(convert.controller_to_joint_state([0.5] * 4, episode_id))
        assert commands.wait_for_all_acked(Duration(seconds=10))   # the recorder has it
        frames('inside')
        observations.publish(convert.observation_to_image(
            np.full((40, 40), 0.5), episode_id, 'camera'))
        assert observations.wait_for_all_acked(Duration(seconds=10))
        frames('after')
    diagnostics.publish(convert.metrics_to_diagnostics({'iteration': 1}, Time()))

    def flushed():
        try:
            with reader.open_bag(bag_path) as bag:
                return bag.topics.get('/diagnostics') is not None and \
                    bag.topics['/observation'].count == EPISODES
        except (reader.BagError, KeyError):
            return False
    ros_world.spin_until(flushed, 30, 'the recorder to flush every episode')
    process = recorder.processes['recorder_node']
    process.send_signal(signal.SIGKILL)
    assert process.wait(timeout=30) == -signal.SIGKILL
    assert not (bag_path / 'metadata.yaml').exists()

    assert cli.main(['repair-bag', str(bag_path)]) == 0
    messages = read_back(bag_path)
    assert set(messages) == {'/' + t for t in RECORDED} | {'/image'}
    assert messages['/ground_truth'] == []                      # listed, 0 messages
    assert len(messages['/controller_targets']) == len(messages['/observation']) == EPISODES
    # Camera frames: only those received inside an episode window (command .. observation).
    from rosbags.highlevel import AnyReader
    windows = list(zip([t for t, _ in messages['/controller_targets']],
                       [t for t, _ in messages['/observation']]))
    with AnyReader([bag_path]) as bag:
        tags = [bag.deserialize(data, connection.msgtype).header.frame_id
                for connection, _, data in bag.messages()
                if connection.topic == '/image']
    stamps = [t for t, _ in messages['/image']]
    outside = [(tag, t) for tag, t in zip(tags, stamps)
               if not any(a <= t <= b for a, b in windows)]
    assert stamps and not outside, (outside, windows)
    assert any(tag.startswith('inside') for tag in tags)
    assert len(tags) < FRAMES * (2 * EPISODES + 1)    # the frames outside were dropped
    custom = json.loads(reader.sidecar_data(bag_path)['raed_ros.topics'])
    assert set(custom) == set(messages)


# --- raed cell: the recorder is killed mid-run ---------------------------------------------

def iterations_flushed(path):
    """Return how many iterations' diagnostics the (open) bag at ``path`` holds on disk."""
    try:
        with reader.open_bag(path) as bag:
            return sum(1 for _ in bag.messages(['/diagnostics']))
    except reader.BagError:
        return 0


@pytest.mark.ros
@pytest.mark.slow
def test_raed_cell_respawns_a_killed_recorder_and_the_run_is_the_unrecorded_one(
        ros_world, tmp_path):
    import numpy as np
    from raed_ros import run_config
    from raed_ros.aurora.recorder import config_document
    from raed_ros.aurora.runner import run_inprocess
    from raed_ros.bag import analyze
    from test_nodes_graph import assert_same_collection, COMPARED, GRAPH_TIMEOUT_S, TINY
    # The batch size comes from --set: the bag must hold the run's config, overrides too.
    config = tmp_path / 'tiny.yaml'
    config.write_text(config_document(run_config.load(None, dict(TINY,
                                                                 **{'aurora.batch_size': 12}))))
    unrecorded = tmp_path / 'unrecorded'
    run_inprocess(run_config.load(config, {'aurora.batch_size': TINY['aurora.batch_size']}),
                  unrecorded, progress=False)
    with np.load(unrecorded / 'collection.npz') as arrays:
        expected = {name: arrays[name] for name in COMPARED}

    out = tmp_path / 'run'
    # The respawned recorder waits match_wait_s for publishers of aurora_node, which is
    # frozen then, before it takes commands; 5 s keep the test short.
    raed_cell = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(config),
                 '--out', str(out), '--record', '--set', 'match_wait_s=5',
                 '--set', f'aurora.batch_size={TINY["aurora.batch_size"]}']
    world = ros_world
    watcher = world.node('watcher')
    run = world.launch({'raed_cell': raed_cell}, main='raed_cell')
    # Printed once iteration 1 is published and told (its diagnostics out), while iteration
    # 2 trains: mid-run.
    world.spin_until(lambda: world.log_contains('iteration 2: training'), GRAPH_TIMEOUT_S,
                     'the second iteration')

    def pid(node, nth=0):
        found = [int(line.rsplit('pid ', 1)[1].rstrip(')')) for line in list(world.lines)
                 if f'started {node} (pid ' in line]
        return found[nth] if len(found) > nth else None

    def recorders():
        return {bytes(info.endpoint_gid) for info in
                watcher.get_subscriptions_info_by_topic('/controller_targets')
                if info.node_name == 'recorder_node'}
    # Freeze the run while the recorder dies and comes back, so it comes back mid-run
    # and takes the commands of the batches after it.
    os.kill(pid('aurora_node'), signal.SIGSTOP)
    try:
        world.spin_until(lambda: iterations_flushed(out / 'bag') >= 1, 60,
                         'the first iteration in the bag')
        first = recorders()
        os.kill(pid('recorder_node'), signal.SIGKILL)
        world.spin_until(lambda: recorders() - first, 60,
                         'the respawned recorder to subscribe to the commands')
    finally:
        os.kill(pid('aurora_node'), signal.SIGCONT)
    world.spin_until(lambda: run.processes['raed_cell'].poll() is not None, GRAPH_TIMEOUT_S,
                     'the run to finish')
    log = '\n'.join(world.lines[-60:])
    assert run.processes['raed_cell'].returncode == 0, log
    assert world.log_contains('recorder_node was killed by SIGKILL; respawning it')
    assert world.log_contains('WARNING: recorder_node died during the run (1 respawn(s))')
    assert not world.log_contains('stopping the graph')
    assert_same_collection(out, expected)

    assert sorted(p.name for p in out.glob('bag*')) == ['bag', 'bag.1']
    assert not (out / 'bag' / 'metadata.yaml').exists()        # cut by the kill
    assert (out / 'bag.1' / 'metadata.yaml').is_file()         # closed at the end
    assert cli.main(['repair-bag', str(out)]) == 0
    for bag in ('bag', 'bag.1'):
        messages = read_back(out / bag)
        assert set(messages) == {'/' + t for t in graph.DEFAULT_TOPICS}, bag
    with reader.open_bag(out / 'bag.1') as bag:
        assert bag.custom_data['raed_ros.recording_start'] != 'start'
    # The analysis takes both bags as one session and reports what they hold whole.
    status, summary = analyze.analyze(out, tmp_path / 'analysis', figures_on=False,
                                      log=lambda line: None)
    assert status == 0, summary['differences']
    assert 1 <= summary['iterations'] <= TINY['aurora.iterations']
