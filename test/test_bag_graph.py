"""
Recording the real graph: a bag per run, analysed offline, equal to the run's own records.

Each run is the tiny budget of test_nodes_graph (3 iterations of 16
episodes, one training) through the three nodes plus recorder_node
(``raed cell --record``'s commands). The bag must hold every message the run
counted, decode with two independent readers and rebuild to exactly the
run's metrics.csv; a second recorder killed with SIGKILL mid-run must leave a
bag holding every message the first one got more than a second before.
"""

import os
import signal
import time

import numpy as np
import pytest
from raed_ros import run_config
from raed_ros.aurora.recorder import config_document
from raed_ros.bag import analysis, analyze, graph, messages, reader
from raed_ros.nodes import cell, launcher
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

TINY = {'method': 'raed', 'stochasticity': 0.5, 'seed': 4,
        'aurora.iterations': 3, 'aurora.batch_size': 16,
        'aurora.first_training_iteration': 2, 'aurora.training_frequency': 2,
        'aurora.metrics_every': 1, 'aurora.figures': False, 'training.max_epochs': 1}
GRAPH_TIMEOUT_S = 240.0


def tiny_config(tmp_path, scenario, **changes):
    path = tmp_path / f'{scenario}.yaml'
    values = dict(TINY, scenario=scenario, **changes)
    path.write_text(config_document(run_config.load(None, values)))
    return path


def run_recorded_graph(world, config, out, storage, victim=None):
    """
    Run the graph with its recorder; return its status and the kill time of ``victim``.

    ``victim``: a bag path for a second recorder, started on its own and killed
    with SIGKILL mid-run (the run goes on; its own recorder is the reference).
    """
    commands = cell.graph_commands(config, out, record=storage)
    killed_ns = None
    if victim is None:
        graph_run = world.launch(commands)
    else:
        commands['aurora_node'] += ['-p', 'aurora_node:expected_command_subscribers:=4']
        recorder = launcher.module_command('recorder_node') + launcher.node_arguments(
            config, {'bag_path': str(victim)}) + ['-r', '__node:=victim_recorder']
        extra = world.launch({'victim_recorder': recorder}, main='victim_recorder')
        graph_run = world.launch(commands)
        world.spin_until(lambda: world.log_contains('iteration 2:'), GRAPH_TIMEOUT_S,
                         'iteration 2')
        # Freeze the run so that everything up to now is over a second old at the kill.
        aurora = graph_run.processes['aurora_node'].pid
        os.kill(aurora, signal.SIGSTOP)
        try:
            time.sleep(1.5)
            os.kill(extra.processes['victim_recorder'].pid, signal.SIGKILL)
            killed_ns = time.time_ns()
        finally:
            os.kill(aurora, signal.SIGCONT)
    status = graph_run.wait(GRAPH_TIMEOUT_S)
    graph_run.stop()
    return status, killed_ns


def decode_with_mcap(path):
    """Decode every message with the mcap package's reader; return ``{topic: [decoded]}``."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    decoded = {}
    with open(next(path.glob('*.mcap')), 'rb') as stream:
        for _, channel, _, message in make_reader(
                stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(message)
    return decoded


@pytest.mark.parametrize('scenario, storage', [('air_hockey', 'mcap'),
                                               ('object_arrangement', 'sqlite3')])
def test_a_recorded_graph_run_analyses_to_its_own_metrics(ros_world, tmp_path, scenario,
                                                          storage):
    out = tmp_path / 'run'
    victim = tmp_path / 'killed' if storage == 'mcap' else None
    status, killed_ns = run_recorded_graph(ros_world, tiny_config(tmp_path, scenario), out,
                                           storage, victim)
    assert status == 0, '\n'.join(ros_world.lines[-60:])
    bag_dir = out / 'bag'
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == storage
    custom = info['custom_data']
    assert custom['raed_ros.seed'] == '4' and custom['raed_ros.recording_start'] == 'start'
    assert custom['raed_ros.git_describe'] and custom['raed_ros.version']
    assert yaml.safe_load(custom['raed_ros.config'])['/**']['ros__parameters']['scenario'] \
        == scenario
    by_topic = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(by_topic) == {'/' + t for t in graph.DEFAULT_TOPICS}
    for name, entry in by_topic.items():
        assert entry['topic_metadata']['serialization_format'] == 'cdr'
        offered = entry['topic_metadata']['offered_qos_profiles']
        assert offered and offered[0]['reliability'] == 'reliable', name
        durability = 'transient_local' if name in ('/collection/bds', '/diagnostics') \
            else 'volatile'
        assert offered[0]['durability'] == durability, name

    # No message lost: count against the run's own records.
    with reader.open_bag(bag_dir) as bag:
        assert not bag.recovered
        episodes = analysis.episodes_io.index(bag)
    with np.load(out / 'collection.npz') as collection:
        distracted = int(np.sum(collection['distractions'][:, 0] != 0))
    asked = TINY['aurora.iterations'] * TINY['aurora.batch_size']
    assert sorted(episodes.commands) == list(range(asked))
    assert sorted(episodes.observations) == list(range(asked))
    assert set(episodes.applied) == set(range(asked)) == set(episodes.verdicts)
    assert len(episodes.diagnostics) == len(episodes.bds) == TINY['aurora.iterations']
    assert len(episodes.clean_commands) >= distracted
    assert set(episodes.truths) == set(range(asked)) | set(episodes.clean_commands)

    status, summary = analyze.analyze(out, tmp_path / 'analysis', figures_on=False,
                                      log=lambda line: None)
    assert status == 0 and summary['matches_metrics_csv'], summary['differences']
    assert (tmp_path / 'analysis' / 'analysis.csv').is_file()

    if storage == 'mcap':
        # A second, independent reader decodes every message as rosbags does.
        decoded = decode_with_mcap(bag_dir)
        assert {t: len(m) for t, m in decoded.items()} == \
            {n: e['message_count'] for n, e in by_topic.items()}
        with reader.open_bag(bag_dir) as bag:
            seen = {}
            for topic, _, data in bag.messages():
                index = seen.setdefault(topic, 0)
                seen[topic] += 1
                theirs = decoded[topic][index]
                ours = messages.deserialize(data, bag.topics[topic].msgtype)
                assert (theirs.header.stamp.sec, theirs.header.stamp.nanosec) == \
                    (ours.header.stamp.sec, ours.header.stamp.nanosec)
                if topic == '/observation':
                    assert bytes(theirs.data) == bytes(ours.data)
                if topic == '/controller_targets':
                    assert list(theirs.position) == ours.position.tolist()

    if victim is not None:
        check_killed_recorder(victim, bag_dir, killed_ns, tmp_path)


def check_killed_recorder(victim, reference, killed_ns, tmp_path):
    """Check that the killed recorder's bag opens and holds every message over a second old."""
    assert not (victim / 'metadata.yaml').exists()    # it never closed its bag
    with reader.open_bag(reference) as bag:
        expected = [(t, bytes(d)) for t, stamp, d in bag.messages() if stamp < killed_ns - 10 ** 9]
    with reader.open_bag(victim) as bag:
        assert bag.recovered and bag.custom_data['raed_ros.seed'] == '4'
        kept = {(t, bytes(d)) for t, _, d in bag.messages()}
        assert bag.topics['/controller_targets'].offered_qos
        recorded_iterations = len(analysis.episodes_io.index(bag).diagnostics)
    assert len(expected) > 50
    assert [m for m in expected if m not in kept] == []
    # The analysis reads the recovered bag, says so, and rebuilds what it covers.
    status, summary = analyze.analyze(victim, tmp_path / 'killed_analysis', figures_on=False,
                                      log=lambda line: None)
    assert status == 0
    assert any('recovered' in w for w in summary['warnings'])
    assert summary['iterations'] == recorded_iterations >= 1, summary['warnings']
