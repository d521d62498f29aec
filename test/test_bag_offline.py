"""
Bags without ROS: ``raed run --record``, ``raed analyze``, recovery after a kill, bad bags.

The in-process run records the graph's messages through the nodes' encoders;
its analysis (pure Python on rosbags, no rclpy) must rebuild the run's own
metrics.csv to the last digit. A writer killed with SIGKILL must leave a bag
that opens with every message written before its last flush.
"""

import csv
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from raed_ros import cli
from raed_ros.bag import analyze, reader, writer

TINY = ['--scenario', 'object_arrangement', '--method', 'raed', '--stochasticity', '0.5',
        '--seed', '2', '--set', 'aurora.iterations=3', '--set', 'aurora.batch_size=12',
        '--set', 'aurora.first_training_iteration=2', '--set', 'aurora.training_frequency=2',
        '--set', 'aurora.metrics_every=1', '--set', 'aurora.figures=false',
        '--set', 'training.max_epochs=1', '--quiet']


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('inprocess') / 'run'
    assert cli.main(['run', *TINY, '--out', str(out), '--record']) == 0
    return out


def test_an_in_process_recording_analyses_to_its_metrics_without_rclpy(recorded_run, tmp_path):
    script = ('import json, sys\n'
              'from raed_ros.bag import analyze\n'
              'status, summary = analyze.analyze(sys.argv[1], sys.argv[2], ["ae"], True,\n'
              '                                  log=lambda line: None)\n'
              'summary["rclpy"] = sorted(m for m in sys.modules if m.startswith("rclpy"))\n'
              'print(json.dumps(summary))\n'
              'sys.exit(status)\n')
    done = subprocess.run([sys.executable, '-c', script, str(recorded_run), str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(done.stdout.splitlines()[-1])
    assert summary['rclpy'] == []
    assert summary['matches_metrics_csv'] and summary['differences'] == []
    assert summary['iterations'] == 3
    with open(tmp_path / 'analysis.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    with open(recorded_run / 'metrics.csv', newline='') as stream:
        recorded = list(csv.DictReader(stream))
    for ours, theirs in zip(rows, recorded):
        for name in ('collection_size', 'diversity', 'no_move', 'no_move_both',
                     'diversity_as_happened'):
            assert ours[name] == theirs[name], name       # the same text: every digit
    assert [int(r['episodes']) for r in rows] == [12, 12, 12]
    with open(tmp_path / 'episodes.csv', newline='') as stream:
        episodes = list(csv.DictReader(stream))
    assert [int(e['episode_id']) for e in episodes] == list(range(36))
    assert summary['verdict_mismatches'] == 0
    assert all(e['verdict'] == e['applied'] in ('none', 'force') for e in episodes)
    assert sum(int(e['kept']) for e in episodes) == summary['collection_size']
    names = {pathlib_name(p) for p in summary['figures']}
    assert names == {'metrics.png', 'object_positions.png', 'bd_space.png', 'predictions.png'}
    (retrained,) = summary['retrain']
    assert retrained['method'] == 'ae' and retrained['members'] == summary['collection_size']
    bds = np.load(tmp_path / 'retrain_ae_bds.npy')
    assert bds.shape == (summary['collection_size'], 2) and np.isfinite(bds).all()


def test_a_late_or_restarted_recorder_says_so(tmp_path):
    from raed_ros.nodes.recorder_node import recording_start
    assert recording_start(tmp_path, restarted=False) == 'start'
    assert recording_start(tmp_path, restarted=True) == 'restart: an earlier bag exists'
    (tmp_path / 'metrics.csv').write_text('iteration,collection_size\n1,16\n2,21\n')
    assert recording_start(tmp_path, restarted=True) == \
        'late: the run directory already had 2 iteration(s)'


def pathlib_name(path):
    return os.path.basename(path)


def test_the_recorded_bag_says_what_it_is(recorded_run):
    with reader.open_bag(recorded_run / 'bag') as bag:
        assert bag.storage == 'mcap' and not bag.recovered
        custom = bag.custom_data
        assert custom['raed_ros.format'] == writer.BAG_FORMAT
        assert custom['raed_ros.seed'] == '2' and custom['raed_ros.recording_start'] == 'start'
        assert 'object_arrangement' in custom['raed_ros.config']
        episode = bag.topics['/controller_targets'].offered_qos[0]
        assert episode.reliability.name == 'RELIABLE' and episode.history.name == 'KEEP_ALL'
        latched = bag.topics['/diagnostics'].offered_qos[0]
        assert latched.durability.name == 'TRANSIENT_LOCAL'


def test_a_resumed_run_records_a_second_bag_that_says_so_and_analyses_across_both(tmp_path):
    out = tmp_path / 'run'
    command = ['run', *TINY, '--out', str(out), '--record', '--set', 'aurora.checkpoint_every=1']
    assert cli.main(command + ['--set', 'aurora.iterations=1']) == 0
    assert cli.main(command + ['--set', 'aurora.iterations=3', '--resume']) == 0
    with reader.open_bag(out / 'bag.1') as bag:
        assert bag.custom_data['raed_ros.recording_start'] == 'late: after iteration 1'
    status, summary = analyze.analyze(out, tmp_path / 'analysis', figures_on=False,
                                      log=lambda line: None)
    assert status == 0 and summary['matches_metrics_csv'], summary['differences']
    assert summary['iterations'] == 3 and len(summary['bags']) == 2
    assert any('started late' in w for w in summary['warnings'])


KILLED_WRITER = """
import os, signal, sys
from raed_ros.bag.writer import BagWriter
bag = BagWriter(sys.argv[1], sys.argv[2], {"raed_ros.seed": "9"}, flush_s=3600)
bag.add_topic("/t", "std_msgs/msg/String")
for i in range(300):
    bag.write("/t", i, b"\\x00\\x01\\x00\\x00" + i.to_bytes(4, "little") + bytes(500))
bag.flush()
for i in range(300, 340):      # written, never flushed: lost with the process
    bag.write("/t", i, b"\\x00\\x01\\x00\\x00" + i.to_bytes(4, "little") + bytes(500))
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_writer_killed_with_sigkill_leaves_every_flushed_message(tmp_path, storage):
    path = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-c', KILLED_WRITER, str(path), storage],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == -9, done.stderr
    assert not (path / 'metadata.yaml').exists()
    with reader.open_bag(path) as bag:
        assert bag.recovered and bag.custom_data['raed_ros.seed'] == '9'
        stamps = [stamp for _, stamp, _ in bag.messages()]
        assert bag.topics['/t'].msgtype == 'std_msgs/msg/String'
    assert stamps == list(range(300))


def test_an_mcap_cut_anywhere_without_its_summary_is_recovered_up_to_the_cut(tmp_path):
    path = tmp_path / 'bag'
    with writer.BagWriter(path, 'mcap', {'raed_ros.seed': '1'}) as bag:
        bag.add_topic('/t', 'std_msgs/msg/String')
        sizes = []
        for i in range(40):
            bag.write('/t', i, b'\x00\x01\x00\x00' + bytes(100 + i))
            if i % 10 == 9:
                bag.flush()
                sizes.append((i + 1, (path / 'bag.mcap').stat().st_size))
    for kept, size in sizes:
        for cut in (size, size + 7):          # at a chunk's end, and into the next one
            copy = tmp_path / f'cut_{kept}_{cut}'
            copy.mkdir()
            shutil.copy(path / writer.SIDECAR, copy / writer.SIDECAR)
            (copy / 'bag.mcap').write_bytes((path / 'bag.mcap').read_bytes()[:cut])
            with reader.open_bag(copy) as recovered:
                assert recovered.recovered
                assert [s for _, s, _ in recovered.messages()] == list(range(kept))


@pytest.mark.parametrize('make, message', [
    ('empty', 'neither a bag nor a run directory'),
    ('foreign', 'not a bag recorded by raed_ros'),
    ('old', 'this package reads'),
])
def test_bags_it_cannot_analyse_give_a_clear_error(tmp_path, capsys, make, message):
    path = tmp_path / 'bag'
    if make == 'empty':
        path.mkdir()
    else:
        custom = {} if make == 'foreign' else {'raed_ros.format': 'raed_ros.bag/0',
                                               'raed_ros.config': '/**: {}'}
        with writer.BagWriter(path, 'mcap', custom) as bag:
            bag.add_topic('/chatter', 'std_msgs/msg/String')
            bag.write('/chatter', 1, b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00\x00')
    assert cli.main(['analyze', str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


def cut_run(source, target, before_diagnostics, keep_rows):
    """
    Copy a recorded run as if it had stopped mid-iteration.

    The bag keeps its messages up to half-way between the diagnostics of
    iteration ``before_diagnostics - 1`` and those of ``before_diagnostics``
    (the commands and some results of the unfinished iteration, none of its
    diagnostics), metrics.csv its first ``keep_rows`` rows, as the run wrote them.
    """
    target.mkdir()
    shutil.copy(source / 'config.yaml', target / 'config.yaml')
    lines = (source / 'metrics.csv').read_text().splitlines()
    (target / 'metrics.csv').write_text('\n'.join(lines[:1 + keep_rows]) + '\n')
    with reader.open_bag(source / 'bag') as bag:
        messages = list(bag.messages())
        topics, custom = bag.topics, bag.custom_data
    diagnostics = [i for i, (topic, _, _) in enumerate(messages) if topic == '/diagnostics']
    start = diagnostics[before_diagnostics - 2] + 1 if before_diagnostics > 1 else 0
    end = diagnostics[before_diagnostics - 1]
    cut = start + (end - start) // 2
    assert sum(t == '/controller_targets' for t, _, _ in messages[start:cut]) == 12
    with writer.BagWriter(target / 'bag', 'mcap', custom, compression='zstd') as copy:
        for topic in topics.values():
            copy.add_topic(topic.name, topic.msgtype, topic.offered_qos)
        for topic, stamp, data in messages[:cut]:
            copy.write(topic, stamp, data)


@pytest.mark.parametrize('stopped_in', [3, 1])
def test_a_run_stopped_mid_iteration_reports_its_complete_iterations_only(recorded_run,
                                                                          tmp_path, stopped_in):
    run = tmp_path / 'stopped'
    cut_run(recorded_run, run, stopped_in, keep_rows=stopped_in - 1)
    assert cli.main(['analyze', str(run), '--no-figures']) == 0
    summary = json.loads((run / 'analysis' / 'analysis.json').read_text())
    assert summary['iterations'] == stopped_in - 1 and summary['matches_metrics_csv']
    assert any(f'the bag ends during iteration {stopped_in}' in w for w in summary['warnings'])
    with open(run / 'analysis' / 'analysis.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [int(r['iteration']) for r in rows] == list(range(1, stopped_in))
    with open(recorded_run / 'metrics.csv', newline='') as stream:
        recorded = list(csv.DictReader(stream))
    if rows:
        assert rows[-1]['diversity'] == recorded[stopped_in - 2]['diversity']
        assert summary['collection_size'] == int(recorded[stopped_in - 2]['collection_size'])
    else:      # stopped in the first iteration: nothing complete, every metric null
        assert summary['collection_size'] == 0
        assert summary['metrics'] and set(summary['metrics'].values()) == {None}


def test_a_killed_recorder_without_a_run_id_keeps_results_written_before_their_command(
        recorded_run, tmp_path):
    # A recorder started by hand (no run_id in its bag) writes what one poll took topic
    # by topic: an episode's observation can precede its command in the file, even with
    # the same stamp. The run is still the one of the earliest command, and nothing of
    # it is dropped as another run's.
    run = tmp_path / 'hand_recorded'
    run.mkdir()
    for name in ('config.yaml', 'metrics.csv'):
        shutil.copy(recorded_run / name, run / name)
    with reader.open_bag(recorded_run / 'bag') as bag:
        messages = list(bag.messages())
        topics, custom = bag.topics, dict(bag.custom_data)
    custom.pop('raed_ros.run_id', None)
    first_command = next(i for i, m in enumerate(messages) if m[0] == '/controller_targets')
    first_observation = next(i for i, m in enumerate(messages) if m[0] == '/observation')
    observation = messages.pop(first_observation)
    messages.insert(first_command, (observation[0], messages[first_command][1], observation[2]))
    with writer.BagWriter(run / 'bag', 'mcap', custom) as copy:
        for topic in topics.values():
            copy.add_topic(topic.name, topic.msgtype, topic.offered_qos)
        for topic, stamp, data in messages:
            copy.write(topic, stamp, data)
    (run / 'bag' / 'metadata.yaml').unlink()       # as a recorder killed with SIGKILL
    with reader.open_bag(run / 'bag') as bag:
        assert bag.recovered and 'raed_ros.run_id' not in bag.custom_data
        assert next(t for t, _, _ in bag.messages()) == '/observation'
    status, summary = analyze.analyze(run, tmp_path / 'analysis', figures_on=False,
                                      log=lambda line: None)
    assert status == 0 and summary['matches_metrics_csv'], summary['differences']
    assert summary['iterations'] == 3 and summary['messages'].get('other_run', 0) == 0


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_recovered_bag_gives_its_messages_in_the_order_the_closed_one_does(tmp_path, storage):
    path = tmp_path / 'bag'
    written = [('/a', 5), ('/b', 3), ('/a', 3), ('/b', 1), ('/a', 9), ('/b', 9)]
    with writer.BagWriter(path, storage, {'raed_ros.seed': '1'}) as bag:
        for topic in ('/a', '/b'):
            bag.add_topic(topic, 'std_msgs/msg/String')
        for i, (topic, stamp) in enumerate(written):
            bag.write(topic, stamp, b'\x00\x01\x00\x00\x02\x00\x00\x00' + bytes([65 + i, 0]))
    copy = tmp_path / 'killed'
    shutil.copytree(path, copy)
    (copy / 'metadata.yaml').unlink()
    with reader.open_bag(path) as closed, reader.open_bag(copy) as recovered:
        assert not closed.recovered and recovered.recovered
        order = list(closed.messages())
        assert list(recovered.messages()) == order
    # By receive time, ties in the order written.
    assert [(t, s) for t, s, _ in order] == [('/b', 1), ('/b', 3), ('/a', 3), ('/a', 5),
                                             ('/a', 9), ('/b', 9)]
