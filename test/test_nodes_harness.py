"""
Shared harness of the node tests: a private ROS world per test.

Each test gets its own ROS domain id (so parallel or repeated runs never see
each other's nodes), discovery limited to localhost, ROS_LOG_DIR in its temp
dir, an rclpy context of its own, deadlines on every wait and child processes
that are always stopped (SIGINT, SIGTERM, SIGKILL). Other test modules import
these helpers; the two tests here check the harness itself.
"""

import fcntl
import os
import random
import subprocess
import sys
import tempfile
import time

import pytest
from raed_ros.nodes import launcher, middleware
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

# Domain ids usable on Linux without port clashes (ROS 2 docs: 0-101).
DOMAIN_IDS = range(1, 101)
# One lock file per domain id, shared by every test process on the machine, so
# concurrent runs (two checkouts, pytest-xdist) never share a domain.
DOMAIN_LOCKS = os.path.join(tempfile.gettempdir(), 'raed_ros_test_domains')
_used_domains = set()
# A test's children get this long to exit cleanly at teardown before SIGTERM / SIGKILL.
TEARDOWN_GRACE_S = 15.0


def claim_domain_id():
    """
    Return ``(domain_id, lock)``: a domain no other test process holds now.

    The id is held through an exclusive ``flock`` on its lock file until
    ``lock`` is closed (or the process dies, which releases it). Ids this
    process used before are avoided while others are free, so a late DDS
    packet of an earlier test cannot reach a later one.
    """
    os.makedirs(DOMAIN_LOCKS, exist_ok=True)
    candidates = list(DOMAIN_IDS)
    random.SystemRandom().shuffle(candidates)
    candidates.sort(key=lambda d: d in _used_domains)
    for domain_id in candidates:
        lock = open(os.path.join(DOMAIN_LOCKS, f'{domain_id}.lock'), 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _used_domains.add(domain_id)
        return domain_id, lock
    pytest.fail(f'every ROS domain id in {DOMAIN_IDS} is held by another test process')


class RosWorld:
    """A private domain, its environment for child processes and an rclpy context."""

    def __init__(self, tmp_path):
        """Claim a domain and prepare the log directory."""
        self.domain_id, self._domain_lock = claim_domain_id()
        self.log_dir = tmp_path / 'ros_log'
        self.log_dir.mkdir()
        self.env = {'ROS_DOMAIN_ID': str(self.domain_id),
                    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                    'ROS_LOG_DIR': str(self.log_dir)}
        self.context = Context()
        self.executor = None
        self.graphs = []
        self.lines = []

    def start(self):
        """Initialise rclpy in this world's domain, with the nodes' middleware profile."""
        middleware.use_batch_profile()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        return self

    def node(self, name, namespace=None):
        """Create a test node in this world."""
        node = rclpy.create_node(name, context=self.context, namespace=namespace)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate, timeout_s, what):
        """Spin the test executor until ``predicate()``; fail the test at the deadline."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout_s} s waiting for {what}\n'
                            + '\n'.join(self.lines[-60:]))
            self.executor.spin_once(timeout_sec=0.05)

    def launch(self, commands, main=launcher.MAIN_NODE, env=None):
        """Start node processes in this world; they are stopped at teardown."""
        graph = launcher.ProcessGraph(commands, env=dict(self.env, **(env or {})),
                                      sink=self.lines.append, main=main)
        self.graphs.append(graph)
        return graph.start()

    def log_contains(self, text):
        """Return True when a child printed a line containing ``text``."""
        return any(text in line for line in list(self.lines))

    def close(self):
        """Stop every child (within bounded graces) and shut the context down."""
        deadline = time.monotonic() + TEARDOWN_GRACE_S
        for graph in self.graphs:
            graph.stop(hurry=lambda: time.monotonic() > deadline)
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=1.0)
        if self.context.ok():
            rclpy.shutdown(context=self.context)
        self._domain_lock.close()


@pytest.fixture
def ros_world(tmp_path, monkeypatch):
    """Yield a started :class:`RosWorld`; everything is torn down afterwards."""
    world = RosWorld(tmp_path)
    for key, value in world.env.items():
        monkeypatch.setenv(key, value)
    world.start()
    try:
        yield world
    finally:
        world.close()


def node_command(node, parameters=None, config_path=None):
    """Return argv for running ``node`` from this interpreter with ``parameters``."""
    return launcher.module_command(node) + launcher.node_arguments(config_path, parameters)


def test_each_world_has_its_own_domain(tmp_path):
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    first, second = RosWorld(tmp_path / 'a'), RosWorld(tmp_path / 'b')
    assert first.domain_id != second.domain_id
    assert first.env['ROS_LOG_DIR'] != second.env['ROS_LOG_DIR']
    probe = subprocess.run(
        [sys.executable, '-c',
         'import fcntl, sys\n'
         'lock = open(sys.argv[1], "w")\n'
         'try:\n'
         '    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)\n'
         'except OSError:\n'
         '    sys.exit(3)\n',
         os.path.join(DOMAIN_LOCKS, f'{first.domain_id}.lock')], timeout=30)
    assert probe.returncode == 3        # another process cannot claim a held domain
    first._domain_lock.close()
    second._domain_lock.close()


def test_children_are_killed_even_when_they_ignore_signals(ros_world, monkeypatch):
    stubborn = [sys.executable, '-c',
                'import signal, time\n'
                'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
                'print("up", flush=True)\n'
                'time.sleep(600)\n']
    monkeypatch.setattr(launcher, 'MAIN_GRACE_S', 0.5)
    monkeypatch.setattr(launcher, 'SIGTERM_GRACE_S', 0.5)
    graph = ros_world.launch({'aurora_node': stubborn})
    ros_world.spin_until(lambda: ros_world.log_contains('up'), 30, 'the child to start')
    graph.stop()
    assert graph.processes['aurora_node'].poll() is not None
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_world.domain_id)


def test_peers_run_at_lower_priority_each_node_in_its_own_process_group(ros_world):
    report = [sys.executable, '-c',
              'import os, time\n'
              'time.sleep(0.5)\n'     # the launcher lowers a peer's priority after starting it
              'print("id", os.getpid(), os.getpgid(0), os.getsid(0), os.nice(0), flush=True)\n']
    graph = ros_world.launch({'simulator_node': report, 'aurora_node': report})
    assert graph.wait(30) == 0
    ros_world.spin_until(lambda: sum('] id ' in line for line in ros_world.lines) == 2, 10,
                         'both children to report')
    reported = {}
    for line in ros_world.lines:
        if '] id ' in line:
            name = line[1:line.index(']')]
            reported[name] = [int(v) for v in line.split('] id ')[1].split()]
    ours = os.nice(0)
    for name, (pid, group, session, niceness) in reported.items():
        assert group == pid                 # its own group: a terminal's Ctrl-C skips it
        assert session == os.getsid(0)      # our session: niceness works across nodes
        expected = ours if name == 'aurora_node' else min(ours + launcher.PEER_NICENESS, 19)
        assert niceness == expected, name
