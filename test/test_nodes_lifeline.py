"""
``raed cell`` killed, or one of its nodes killed: nothing stays behind, and it says what died.

Real processes throughout: the three nodes, the simulator's pool workers and
its resource tracker, started by ``raed cell`` as a user starts it.
"""

import os
import signal
import sys
import time

import pytest
from raed_ros import run_config
from raed_ros.aurora.recorder import config_document

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest_plugins = ['test_nodes_harness']   # the ros_world fixture

# A budget that outlasts every test here: the graph is always mid-run when killed.
LONG = {'scenario': 'air_hockey', 'method': 'raed', 'stochasticity': 0.5, 'seed': 4,
        'aurora.iterations': 500, 'aurora.batch_size': 16,
        'aurora.first_training_iteration': 2, 'aurora.training_frequency': 2,
        'aurora.metrics_every': 1, 'aurora.figures': False, 'training.max_epochs': 3}
STARTUP_S = 240.0
# Issue 12: no descendant of a killed launcher is alive this long after.
ORPHAN_DEADLINE_S = 5.0
QUIET = ('Traceback', 'BrokenPipe', 'leaked semaphore')


def alive(pid):
    """Return True while ``pid`` runs (a zombie has died: only its entry is left)."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            return stream.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except (FileNotFoundError, ProcessLookupError):
        return False


def descendants(pid):
    """Return the pids of every process below ``pid`` (children, their children ...)."""
    parents = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as stream:
                    parents[int(entry)] = int(stream.read().rsplit(')', 1)[1].split()[1])
            except (FileNotFoundError, ProcessLookupError):
                continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def wait_dead(pids, deadline_s):
    """Return the pids still alive after ``deadline_s``."""
    deadline = time.monotonic() + deadline_s
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


@pytest.fixture
def running_cell(ros_world, tmp_path):
    """Start ``raed cell`` on LONG; return (graph, node pids) once an iteration is done."""
    config = tmp_path / 'long.yaml'
    config.write_text(config_document(run_config.load(None, LONG)))
    # --respawns 0: a dead peer stops the graph (what these tests check).
    command = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(config),
               '--out', str(tmp_path / 'run'), '--respawns', '0']
    graph = ros_world.launch({'raed_cell': command}, main='raed_cell')
    ros_world.spin_until(lambda: ros_world.log_contains('iteration 1:'), STARTUP_S,
                         'the first iteration')
    pids = {}
    for line in ros_world.lines:
        if line.startswith('[raed_cell] [raed cell] started '):   # what raed cell printed
            name = line.split('started ', 1)[1].split()[0]
            pids[name] = int(line.rsplit('pid ', 1)[1].rstrip(')'))
    assert set(pids) == {'simulator_node', 'distraction_node', 'aurora_node'}
    return graph, pids


def test_a_killed_raed_cell_leaves_no_process_behind(running_cell, ros_world):
    graph, pids = running_cell
    launcher_pid = graph.processes['raed_cell'].pid
    family = descendants(launcher_pid)
    # The three nodes, the simulator's two workers (one per core at least) and its tracker.
    assert set(pids.values()) <= family and len(family) >= 5, family
    os.kill(launcher_pid, signal.SIGKILL)
    left = wait_dead(family, ORPHAN_DEADLINE_S)
    assert not left, {p: open(f'/proc/{p}/cmdline').read() for p in left if alive(p)}


def test_raed_cell_names_a_killed_aurora_node_and_its_signal(running_cell, ros_world):
    graph, pids = running_cell
    os.kill(pids['aurora_node'], signal.SIGKILL)
    launcher = graph.processes['raed_cell']
    ros_world.spin_until(lambda: launcher.poll() is not None, 60, 'raed cell to stop')
    assert ros_world.log_contains('raed cell: aurora_node was killed by SIGKILL')
    assert launcher.returncode == 128 + signal.SIGKILL
    assert not ros_world.log_contains('finished with status -9')


def test_killing_the_simulator_stops_its_workers_quietly(running_cell, ros_world):
    graph, pids = running_cell
    workers = descendants(pids['simulator_node'])
    assert len(workers) >= 2, workers   # pool workers (and the resource tracker)
    os.kill(pids['simulator_node'], signal.SIGKILL)
    assert not wait_dead(workers, ORPHAN_DEADLINE_S)
    launcher = graph.processes['raed_cell']
    ros_world.spin_until(lambda: launcher.poll() is not None, 60, 'raed cell to stop')
    assert ros_world.log_contains('simulator_node was killed by SIGKILL; stopping the graph')
    assert launcher.returncode == 1
    noise = [line for line in ros_world.lines if any(word in line for word in QUIET)]
    assert not noise, '\n'.join(noise)
