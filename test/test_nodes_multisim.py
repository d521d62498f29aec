"""
Many simulators share a batch (pulled work); losing one loses no episode.

Every graph run here must end with the collection ``raed run`` builds for the
same tiny config (test_nodes_graph's), whatever the number of simulators and
whichever of them dies.
"""

import csv
import os
import signal
import sys
import time

import pytest
from raed_ros import run_config
from raed_ros.aurora.recorder import config_document
from raed_ros.nodes import cell, work_pool
from test_nodes_graph import (assert_same_collection, GRAPH_TIMEOUT_S, inprocess, TINY,
                              tiny_config)

pytest_plugins = ['test_nodes_harness']   # the ros_world fixture
__all__ = ['inprocess', 'tiny_config']     # fixtures, used by name
SMALL_CHUNKS = {'workers': 1, 'chunk_size': 4}


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_work_pool_shares_by_credit_and_hands_back_a_lost_simulators_episodes():
    clock = Clock()
    pool = work_pool.WorkPool(floor_s=5.0, factor=10.0, clock=clock)
    pool.announce('a#h:1', 'a', taken=0, capacity=8, chunk_size=4, chunk_s=0.1)
    pool.announce('b#h:2', 'b', taken=0, capacity=8, chunk_size=4, chunk_s=1.0)
    queue = list(range(20))
    assigned = pool.assign(queue)
    # In turns of a chunk: a gets 0-3, b 4-7, a 8-11, b 12-15; 16-19 wait.
    assert [(e, s.identity[0]) for e, s in assigned] == (
        [(e, 'a') for e in range(4)] + [(e, 'b') for e in range(4, 8)]
        + [(e, 'a') for e in range(8, 12)] + [(e, 'b') for e in range(12, 16)])
    assert queue == [16, 17, 18, 19]
    # No new credit until a simulator has taken what it was sent.
    pool.announce('a#h:1', 'a', taken=4, capacity=4, chunk_size=4, chunk_s=0.1)
    assert pool.assign(queue) == []
    pool.announce('a#h:1', 'a', taken=8, capacity=8, chunk_size=4, chunk_s=0.1)
    assert [e for e, _ in pool.assign(queue)] == [16, 17, 18, 19]
    for episode_id in range(12):
        pool.finished(episode_id)
    # b (chunk 1 s) is lost after 10 s of silence; a (0.1 s chunks) after the 5 s floor.
    clock.now = 6.0
    pool.announce('b#h:2', 'b', taken=8, capacity=0, chunk_size=4, chunk_s=1.0)
    lost = pool.check_lost()
    assert [(s.identity, episodes) for s, episodes in lost] == [('a#h:1', [16, 17, 18, 19])]
    # A respawned b (same node, new name) makes the old b lost at once.
    losses = pool.announce('b#h:3', 'b', taken=0, capacity=8, chunk_size=4)
    assert [(s.identity, episodes) for s, episodes in losses] == [('b#h:2', list(range(12, 16)))]
    assert [s.identity for s in pool.live()] == ['b#h:3']


def test_work_pool_takes_back_what_is_out_past_the_deadline_and_drops_a_stalled_simulator():
    clock = Clock()
    pool = work_pool.WorkPool(floor_s=5.0, factor=10.0, clock=clock, max_misses=3)
    pool.announce('a#h:1', 'a', taken=0, capacity=8, chunk_size=8, chunk_s=0.1)
    pool.announce('b#h:2', 'b', taken=0, capacity=8, chunk_size=8, chunk_s=0.1)
    a, b = pool.live()
    pool.assign([5, 3, 9])                      # all to a (one chunk of 8)
    clock.now = 2.0
    pool.sent(a, 1)
    pool.sent(a, 7)
    clock.now = 4.0
    pool.sent(a, 3)                             # sent again: its deadline starts over
    assert pool.overdue() == []
    clock.now = 5.5                             # 5 and 9 are late: taken back, miss 1
    assert [(s.identity, e, d) for s, e, d in pool.overdue()] == [('a#h:1', [5, 9], False)]
    assert list(a.out) == [1, 7, 3] and a.misses == 1
    pool.finished(1)                            # a finished one: alive, misses reset
    assert a.misses == 0 and a.waited_s == 3.5
    # The wait a finished episode needed raises the deadline: 2 x 3.5 s = 7 s.
    assert pool.deadline(a) == 7.0
    clock.now = 9.5                             # 7 waited 7.5 s: miss 1 again
    assert [e for _, e, _ in pool.overdue()] == [[7]]
    clock.now = 11.5                            # 3 waited 7.5 s: miss 2
    assert [e for _, e, _ in pool.overdue()] == [[3]]
    pool.sent(a, 20)
    pool.sent(a, 21)
    clock.now = 19.0                            # miss 3 in a row: dropped, all taken back
    assert [(s.identity, e, d) for s, e, d in pool.overdue()] == [('a#h:1', [20, 21], True)]
    assert a.dropped and a.credit() == 0 and pool.live() == [b]
    pool.announce('a#h:1', 'a', taken=3, capacity=8, chunk_size=8, chunk_s=0.1)
    assert pool.live() == [b] and not pool.all_dropped()    # asking does not undo it
    assert [s.identity for _, s in pool.assign([30, 31])] == ['b#h:2', 'b#h:2']
    clock.now = 40.0
    pool.overdue()
    pool.sent(b, 32)
    for now in (60.0, 80.0, 100.0):
        clock.now = now
        pool.overdue()
        pool.sent(b, 33)
    assert b.dropped and pool.all_dropped() and pool.live() == []


def simulator_parameters(count):
    return {name: dict(SMALL_CHUNKS) for name in cell.simulator_names(count)}


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('simulators', [1, 2, 3])
def test_simulators_share_each_batch_to_the_in_process_collection(
        ros_world, tmp_path, tiny_config, inprocess, simulators):
    out = tmp_path / 'run'
    graph = ros_world.launch(cell.graph_commands(
        tiny_config, out, simulators=simulators,
        node_parameters=simulator_parameters(simulators)))
    status = graph.wait(GRAPH_TIMEOUT_S)
    assert status == 0, '\n'.join(ros_world.lines[-60:])
    assert_same_collection(out, inprocess)
    for name in cell.simulator_names(simulators):
        assert ros_world.log_contains(f'simulator /{name}#'), name
        assert any('episodes sent to:' in line and f'{name} ' in line
                   for line in ros_world.lines), f'{name} got no work'
    assert not ros_world.log_contains('duplicate result')
    assert not ros_world.log_contains('lost (silent')


def training_seconds(run_dir):
    with open(run_dir / 'metrics.csv', newline='') as stream:
        return [float(row['train_s']) for row in csv.DictReader(stream) if int(row['trained'])]


def started_pids(world):
    return {line.split('started ', 1)[1].split(' (pid ')[0]:
            int(line.rsplit('pid ', 1)[1].rstrip(')'))
            for line in world.lines if '[raed cell] started ' in line}


@pytest.mark.ros
@pytest.mark.slow
def test_one_of_two_simulators_killed_mid_iteration_loses_no_episode(
        ros_world, tmp_path, tiny_config, inprocess):
    out = tmp_path / 'run'
    graph = ros_world.launch(cell.graph_commands(
        tiny_config, out, simulators=2, node_parameters=simulator_parameters(2)))
    # The next batch goes out as iteration 1 is logged: kill one simulator then.
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                         'the first iteration')
    os.kill(started_pids(ros_world)['simulator_node_2'], signal.SIGKILL)
    aurora = graph.processes['aurora_node']
    ros_world.spin_until(lambda: aurora.poll() is not None, GRAPH_TIMEOUT_S,
                         'aurora_node to finish')
    assert aurora.returncode == 0, '\n'.join(ros_world.lines[-60:])
    assert_same_collection(out, inprocess)
    assert any('simulator /simulator_node_2#' in line and 'lost (silent' in line
               and 're-sending its' in line for line in ros_world.lines), \
        '\n'.join(ros_world.lines[-60:])


@pytest.mark.ros
@pytest.mark.slow
def test_raed_cell_respawns_its_only_simulator_and_completes_the_same_collection(
        ros_world, tmp_path, tiny_config, inprocess):
    out = tmp_path / 'run'
    raed_cell = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(tiny_config),
                 '--out', str(out), '--simulators', '1']
    graph = ros_world.launch({'raed_cell': raed_cell}, main='raed_cell')
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                         'the first iteration')
    os.kill(started_pids(ros_world)['simulator_node'], signal.SIGKILL)
    process = graph.processes['raed_cell']
    ros_world.spin_until(lambda: process.poll() is not None, GRAPH_TIMEOUT_S,
                         'raed cell to finish')
    assert process.returncode == 0, '\n'.join(ros_world.lines[-60:])
    assert_same_collection(out, inprocess)
    assert ros_world.log_contains('simulator_node was killed by SIGKILL; respawning it')


@pytest.mark.parametrize('mark', ['started', 'ready'])
def test_peers_get_their_priority_back_once_the_main_node_has_started(tmp_path, mark):
    # Niceness is per thread on Linux: the peer's threads made while it ran
    # at +10 (the middleware's, a pool's) must get our priority back too. The
    # main node's start-up done (it waits for its peers) is enough: the graph
    # is ready only once the peers are, and at +10 on a busy machine they crawl.
    from raed_ros.nodes import launcher
    said = launcher.STARTED_MARK if mark == 'started' else launcher.READY_MARK
    if os.geteuid() != 0:
        pytest.skip('giving priority back needs root (CAP_SYS_NICE)')
    go, lowered, threaded = tmp_path / 'go', tmp_path / 'lowered', tmp_path / 'threaded'
    main = [sys.executable, '-c',
            'import os, sys, time\n'
            f'while not os.path.exists({str(go)!r}): time.sleep(0.05)\n'
            f'print("{said} (simulator)", flush=True)\n'
            'time.sleep(60)\n']
    peer = [sys.executable, '-c',
            'import os, threading, time\n'
            f'while not os.path.exists({str(lowered)!r}): time.sleep(0.05)\n'
            'threading.Thread(target=time.sleep, args=(60,), daemon=True).start()\n'
            f'open({str(threaded)!r}, "w").close()\n'
            'time.sleep(60)\n']

    def niceness(pid):
        return sorted({os.getpriority(os.PRIO_PROCESS, int(tid))
                       for tid in os.listdir(f'/proc/{pid}/task')})

    def wait_for(condition):
        deadline = time.monotonic() + 30
        while not condition():
            assert time.monotonic() < deadline, lines
            time.sleep(0.05)

    lines = []
    with launcher.ProcessGraph({'simulator_node': peer, 'aurora_node': main},
                               sink=lines.append) as graph:
        peer_pid = graph.processes['simulator_node'].pid
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        lowered_to = min(ours + launcher.PEER_NICENESS, 19)
        assert os.getpriority(os.PRIO_PROCESS, peer_pid) == lowered_to
        lowered.touch()
        wait_for(threaded.exists)
        assert len(os.listdir(f'/proc/{peer_pid}/task')) == 2
        assert niceness(peer_pid) == [lowered_to]     # the new thread inherited +10
        go.touch()
        wait_for(lambda: niceness(peer_pid) == [ours])


def test_the_graph_reports_each_nodes_cpu_seconds_with_its_workers():
    from raed_ros.nodes import launcher
    if not os.path.isdir(f'/proc/{os.getpid()}/task'):
        pytest.skip('CPU seconds come from Linux /proc')
    spin = 'import time\nend = time.process_time() + 0.3\nwhile time.process_time() < end: pass\n'
    # A peer whose child (a worker) spins 0.3 s of CPU, then both wait.
    peer = [sys.executable, '-c', 'import subprocess, sys, time\n'
            f'child = subprocess.Popen([sys.executable, "-c", {spin!r} + "time.sleep(60)"])\n'
            'time.sleep(60)\n']
    main = [sys.executable, '-c', spin + 'print("done", flush=True)\nimport time\n'
            'time.sleep(60)\n']
    lines = []
    with launcher.ProcessGraph({'simulator_node': peer, 'aurora_node': main},
                               sink=lines.append, peer_niceness=0) as graph:
        deadline = time.monotonic() + 30
        while not (min(graph.cpu_seconds().values()) >= 0.3 and '[aurora_node] done' in lines):
            assert time.monotonic() < deadline, (graph.cpu_seconds(), lines)
            time.sleep(0.05)
        seconds = graph.cpu_seconds()
    assert set(seconds) == {'simulator_node', 'aurora_node'}
    assert seconds['simulator_node'] < 5.0 and seconds['aurora_node'] < 5.0


@pytest.mark.ros
@pytest.mark.slow
def test_with_no_simulator_left_aurora_waits_and_a_joining_one_takes_the_work(
        ros_world, tmp_path, tiny_config, inprocess):
    out = tmp_path / 'run'
    commands = cell.graph_commands(tiny_config, out, simulators=2,
                                   node_parameters=simulator_parameters(2))
    joiner = commands.pop('simulator_node_2')
    commands['aurora_node'] = [a.replace('expected_command_subscribers:=3',
                                         'expected_command_subscribers:=2')
                               for a in commands['aurora_node']]
    graph = ros_world.launch(commands)
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), GRAPH_TIMEOUT_S,
                         'the first iteration')
    first = graph.processes['simulator_node'].pid
    os.kill(first, signal.SIGSTOP)     # frozen: silent, so aurora_node loses it
    try:
        # With no simulator left aurora_node waits, saying so, with its state kept.
        ros_world.spin_until(lambda: ros_world.log_contains('no simulator left: waiting'),
                             GRAPH_TIMEOUT_S, 'aurora_node to say it has no simulator')
        ros_world.launch({'simulator_node_2': joiner}, main='simulator_node_2')
        ros_world.spin_until(lambda: any('simulator_node_2 ' in line and 'sent to:' in line
                                         for line in ros_world.lines),
                             GRAPH_TIMEOUT_S, 'the joining simulator to get work')
    finally:
        os.kill(first, signal.SIGCONT)
    aurora = graph.processes['aurora_node']
    ros_world.spin_until(lambda: aurora.poll() is not None, GRAPH_TIMEOUT_S,
                         'aurora_node to finish')
    assert aurora.returncode == 0, '\n'.join(ros_world.lines[-60:])
    assert_same_collection(out, inprocess)
    assert ros_world.log_contains('simulator /simulator_node#')


@pytest.mark.ros
@pytest.mark.slow
def test_a_training_longer_than_the_loss_deadline_loses_no_simulator(ros_world, tmp_path):
    # aurora_node takes no message while it trains: the simulators' requests
    # queue up, and they, not the time since the last one it took, say who is alive.
    floor_s = 2.0   # four of a simulator's 0.5 s heartbeats
    long_training = dict(TINY, **{'training.max_epochs': 120, 'training.early_stopping': False})
    config = tmp_path / 'long_training.yaml'
    config.write_text(config_document(run_config.load(None, long_training)))
    out = tmp_path / 'run'
    parameters = dict(simulator_parameters(2), aurora_node={'lost_floor_s': floor_s})
    graph = ros_world.launch(cell.graph_commands(config, out, simulators=2,
                                                 node_parameters=parameters))
    assert graph.wait(GRAPH_TIMEOUT_S) == 0, '\n'.join(ros_world.lines[-60:])
    trainings = training_seconds(out)
    assert trainings and max(trainings) > 1.5 * floor_s, trainings   # past the deadline
    assert not ros_world.log_contains('lost (silent'), '\n'.join(ros_world.lines[-60:])


def test_a_simulator_waiting_for_verdicts_does_not_miss():
    # Its episodes wait for a lost distraction node: they go out again (the
    # restarted distraction node answers the copies), and it is not dropped.
    clock = Clock()
    pool = work_pool.WorkPool(floor_s=5.0, factor=10.0, clock=clock, max_misses=2)
    pool.announce('a#h:1', 'a', taken=0, capacity=8, chunk_size=8, chunk_s=0.1, waiting=3)
    a, = pool.live()
    pool.assign([1, 2, 3])
    for now in (6.0, 12.0, 18.0):
        clock.now = now
        assert [(e, d) for _, e, d in pool.overdue()] == [([1, 2, 3], False)]
        for episode_id in (1, 2, 3):
            pool.sent(a, episode_id)
    assert a.misses == 0 and not a.dropped
    with pytest.raises(ValueError, match='waiting'):
        work_pool.clamp_waiting(-1)
    assert work_pool.clamp_waiting(10 ** 9) == work_pool.LIMITS['waiting'][1]
