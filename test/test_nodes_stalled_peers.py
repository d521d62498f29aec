"""
Peers that stop finishing episodes: real processes, real DDS, real signals.

A simulator whose worker processes are stopped (SIGSTOP) while the node itself
keeps asking for work restarts its workers and the run ends with the
undisturbed collection. A peer that announces capacity on work_requests and
never answers is dropped after its misses while a real simulator carries the
run to the same collection; alone, it ends the run with exit status 5 and a
checkpoint instead of a wait without end.
"""

import os
import signal
import socket

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import pytest
from raed_ros.contract import topics
from raed_ros.nodes import cell, qos
from test_nodes_graph import assert_same_collection, GRAPH_TIMEOUT_S, inprocess, tiny_config

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture
__all__ = ['inprocess', 'tiny_config']     # fixtures, used by name


def children(pid):
    """Return the pids of the processes a process started (its pool workers)."""
    found = []
    for task in os.listdir(f'/proc/{pid}/task'):
        with open(f'/proc/{pid}/task/{task}/children') as stream:
            found += [int(p) for p in stream.read().split()]
    return found


def wait_spinning(world, graph):
    """Wait for the graph's end while this test's peers (timers) keep running."""
    world.spin_until(lambda: graph.processes[graph.main].poll() is not None, GRAPH_TIMEOUT_S,
                     'the run to end')
    return graph.wait(30.0)


def started_pid(world, name):
    return next(int(line.rsplit('pid ', 1)[1].rstrip(')')) for line in world.lines
                if f'[raed cell] started {name} (pid ' in line)


def test_stopped_simulator_workers_are_restarted_and_the_collection_is_unchanged(
        ros_world, tmp_path, tiny_config, inprocess):
    out = tmp_path / 'run'
    graph = ros_world.launch(cell.graph_commands(
        tiny_config, out, node_parameters={'simulator_node': {
            'workers': 2, 'chunk_size': 4, 'worker_stall_s': 3.0}}))
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                         'the first iteration')
    workers = [p for p in children(started_pid(ros_world, 'simulator_node'))
               if open(f'/proc/{p}/cmdline').read().find('multiprocessing') >= 0]
    assert len(workers) >= 2, workers
    for pid in workers:
        os.kill(pid, signal.SIGSTOP)
    try:
        ros_world.spin_until(lambda: ros_world.log_contains('workers stopped answering'),
                             GRAPH_TIMEOUT_S, 'the simulator to notice its stopped workers')
        status = graph.wait(GRAPH_TIMEOUT_S)
    finally:
        for pid in workers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert status == 0, '\n'.join(ros_world.lines[-60:])
    assert_same_collection(out, inprocess)


class SilentSimulator:
    """A peer with a simulator's endpoints that asks for 128 episodes every 0.5 s, runs none."""

    def __init__(self, world):
        from sensor_msgs.msg import Image, JointState, PointCloud2
        self.node = world.node('simulator_node_silent')
        self.identity = f'/simulator_node_silent#{socket.gethostname()}:{os.getpid()}'
        self.requests = self.node.create_publisher(DiagnosticArray, topics.WORK_REQUESTS,
                                                   qos.EPISODE)
        self.endpoints = [
            self.node.create_publisher(Image, topics.OBSERVATION, qos.EPISODE),
            self.node.create_publisher(PointCloud2, topics.GROUND_TRUTH, qos.EPISODE),
            self.node.create_publisher(DiagnosticArray, topics.APPLIED_DISTRACTION,
                                       qos.EPISODE),
            self.node.create_subscription(JointState, topics.CONTROLLER_TARGETS,
                                          lambda m: None, qos.EPISODE),
            self.node.create_subscription(JointState, topics.CLEAN_TARGETS, lambda m: None,
                                          qos.EPISODE)]
        self.node.create_timer(0.5, self.ask)

    def ask(self):
        values = [KeyValue(key='taken', value='0'), KeyValue(key='capacity', value='128'),
                  KeyValue(key='chunk_size', value='32'), KeyValue(key='chunk_s', value='0.1')]
        self.requests.publish(DiagnosticArray(status=[DiagnosticStatus(
            name=self.identity, hardware_id='simulator_node_silent', values=values)]))


def test_a_peer_that_takes_work_and_never_answers_is_dropped(ros_world, tmp_path,
                                                             tiny_config, inprocess):
    out = tmp_path / 'run'
    silent = SilentSimulator(ros_world)
    aurora = {'lost_floor_s': 2.0}
    graph = ros_world.launch(cell.graph_commands(
        tiny_config, out, node_parameters={'aurora_node': aurora,
                                           'simulator_node': {'workers': 1,
                                                              'chunk_size': 4}}))
    status = wait_spinning(ros_world, graph)
    log = '\n'.join(ros_world.lines[-60:])
    assert status == 0, log
    assert_same_collection(out, inprocess)
    # It asked from before the run started, so it had its share of the first batch.
    assert ros_world.log_contains(f'simulator {silent.identity} asks for work'), log
    assert ros_world.log_contains(f'simulator {silent.identity} dropped for the run'), log


def test_a_lone_peer_that_never_answers_ends_the_run_with_a_checkpoint(ros_world, tmp_path,
                                                                       tiny_config):
    out = tmp_path / 'run'
    SilentSimulator(ros_world)
    commands = cell.graph_commands(tiny_config, out, node_parameters={'aurora_node': {
        'lost_floor_s': 1.0, 'no_simulator_timeout_s': 2.0}})
    del commands['simulator_node']
    graph = ros_world.launch(commands)
    status = wait_spinning(ros_world, graph)
    log = '\n'.join(ros_world.lines[-60:])
    assert status == 5, log
    assert ros_world.log_contains('dropped for the run'), log
    assert ros_world.log_contains('every simulator was dropped for not finishing episodes'), log
    assert (out / 'checkpoint.pt').is_file(), log


def test_a_stopped_simulator_is_named_and_its_work_goes_to_the_other(
        ros_world, tmp_path, tiny_config, inprocess, monkeypatch):
    from raed_ros.nodes import launcher
    monkeypatch.setattr(launcher, 'STOPPED_REPORT_S', 2.0)
    out = tmp_path / 'run'
    small = {'workers': 1, 'chunk_size': 4}
    graph = ros_world.launch(cell.graph_commands(
        tiny_config, out, simulators=2, node_parameters={
            'aurora_node': {'lost_floor_s': 2.0},
            **{name: dict(small) for name in cell.simulator_names(2)}}))
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                         'the first iteration')
    name = cell.simulator_names(2)[1]
    pid = started_pid(ros_world, name)
    os.killpg(pid, signal.SIGSTOP)
    try:
        status = graph.wait(GRAPH_TIMEOUT_S)
    finally:
        os.killpg(pid, signal.SIGCONT)
    log = '\n'.join(ros_world.lines[-60:])
    assert status == 0, log
    assert_same_collection(out, inprocess)
    assert ros_world.log_contains(f'WARNING: {name} (pid {pid}) has been stopped'), log


def test_a_stopped_aurora_node_ends_the_graph_with_its_checkpoint(ros_world, tmp_path,
                                                                  tiny_config, monkeypatch):
    from raed_ros.aurora import checkpoint
    from raed_ros.nodes import launcher
    monkeypatch.setattr(launcher, 'STOPPED_REPORT_S', 1.0)
    out = tmp_path / 'run'
    graph = ros_world.launch(cell.graph_commands(tiny_config, out))
    graph.main_stopped_s = 3.0
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                         'the first iteration')
    pid = started_pid(ros_world, 'aurora_node')
    os.kill(pid, signal.SIGSTOP)
    status = graph.wait(GRAPH_TIMEOUT_S)
    graph.stop()
    log = '\n'.join(ros_world.lines[-60:])
    assert status == 1, log
    assert ros_world.log_contains('WARNING: aurora_node'), log
    assert ros_world.log_contains('aurora_node stopped for 3 s: ending the graph'), log
    assert graph.processes['aurora_node'].returncode == 0, log      # it checkpointed
    saved = checkpoint.load(out / 'checkpoint.pt')
    assert saved['recorder']['iteration'] >= 1, log
