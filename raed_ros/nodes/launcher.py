"""
Start the node graph as separate processes and stop every one of them.

There is no launch_ros here, so ``raed cell``, the benchmark and the tests use
:class:`ProcessGraph`: each node is a child process in its own process group
(a terminal's Ctrl-C reaches only us, and we stop the children in order),
its output streamed line by line with the node's name in front. Stopping
sends SIGINT (the AURORA node checkpoints), then SIGTERM, then SIGKILL, all
within ``STOP_DEADLINE_S``. The children die with us even when we are killed
(:mod:`raed_ros.lifeline`: each node asks the kernel for SIGTERM when we go
and watches us between messages).

The peers of the main node (simulator, distraction) run at a lower CPU
priority (``PEER_NICENESS``). They start together with the AURORA node, and
on a small machine the simulator's workers booting took CPU from the AURORA
node's own start-up (importing torch, building the search), which is what the
run waits for. While episodes run, the AURORA node mostly waits, so the
workers keep the cores. The children stay in our session (a new session per
child would also be a new scheduling group, where niceness does not reach).
Only until the main node has done its own start-up (``STARTED_MARK``: it now
waits for its peers) or says the graph is ready (``READY_MARK``), whichever
comes first: then the peers and their workers get our niceness back, since at
+10 any competing process on the machine starves them. Waiting for
``graph ready`` was circular on a loaded machine: the graph is ready when the
peers are, and at +10 beside two busy processes the simulator took ~9 s to
boot (under 2 s at our priority) while the AURORA node sat waiting for it.
Giving priority back needs CAP_SYS_NICE (root); without it the peers stay at
+10 and the launcher says so once.

Niceness on Linux belongs to each thread, not to the process: setpriority on
a pid changes only the thread with that id, and a thread starts with its
creator's. A peer is lowered right after it starts, so every thread it then
makes (the middleware's receive and event threads, the pool's result thread)
is at +10 too, and giving priority back must reach each thread of each peer
and worker (``/proc/<pid>/task``). Restoring only the main threads left the
threads that deliver the messages at +10: under load, and with two
simulators busy on two cores, those waited behind every process at 0.
"""

import os
import signal
import subprocess
import sys
import threading
import time

from raed_ros import lifeline
import yaml

NODES = ('simulator_node', 'distraction_node', 'aurora_node')
MAIN_NODE = 'aurora_node'
# Grace periods of the stop sequence, seconds. SIGINT reaches every node at
# once: the main node abandons the step it is in (a batch out, a training, a
# re-evaluation: redone on resume) and writes its checkpoint, the others just
# stop. What still runs after MAIN_GRACE_S gets SIGTERM, then SIGKILL, so a
# stop takes at most STOP_DEADLINE_S; a second stop request (hurry) cuts every
# grace short.
MAIN_GRACE_S = 7.0
SIGTERM_GRACE_S = 1.5
KILL_WAIT_S = 1.0
STOP_DEADLINE_S = MAIN_GRACE_S + SIGTERM_GRACE_S + KILL_WAIT_S
# Niceness added to the peers of the main node (0: same priority as the main node).
PEER_NICENESS = 10
# What the main node prints once its graph is up (aurora_node's "graph ready; ...").
READY_MARK = 'graph ready'
# aurora_node's start-up is done and it waits for its peers (logged before READY_MARK).
STARTED_MARK = 'waiting for the graph'
# How often wait() looks at the peers and the stop request.
WAIT_POLL_S = 0.1
# A node stopped (SIGSTOP, a debugger, ^Z) this long is reported by name ...
STOPPED_REPORT_S = 10.0
# ... and a stopped main node ends the graph after this long (it is continued
# and asked to stop, so it writes its checkpoint): a frozen run never hangs the cell.
MAIN_STOPPED_S = 120.0
# Process states in /proc/<pid>/stat that mean "stopped".
STOPPED_STATES = ('T', 't')


def module_command(node):
    """Return the command running ``node`` from this interpreter's raed_ros."""
    return [sys.executable, '-m', f'raed_ros.nodes.{node}']


def node_arguments(config_path=None, parameters=None, namespace=None, node=None):
    """
    Return the ``--ros-args`` part of a node's command line.

    ``parameters`` (the command line's settings) win over every section of
    the params file: ROS gives a file's ``node_name:`` section precedence over
    a plain ``-p name:=value``, so with the node's name known (``node``, and
    no namespace, under which such a section does not apply) each is
    written ``-p node:name:=value``.
    """
    arguments = ['--ros-args']
    if config_path:
        arguments += ['--params-file', str(config_path)]
    prefix = f'{node}:' if node and not namespace else ''
    for name, value in (parameters or {}).items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, str):
            value = parameter_string(value)
        arguments += ['-p', f'{prefix}{name}:={value}']
    if namespace:
        arguments += ['-r', f'__ns:={namespace}']
    return arguments


def parameter_string(text):
    """
    Return ``text`` as a ``-p name:=VALUE`` that ROS reads back as this string.

    ROS parses VALUE as YAML: an empty string (``camera_topic:=``) is refused,
    and ``123`` or ``true`` would come back as a number or a boolean, so such
    strings are single-quoted.
    """
    try:
        if text and yaml.safe_load(text) == text and '\n' not in text:
            return text
    except yaml.YAMLError:
        pass
    return "'" + text.replace("'", "''") + "'"


def child_environment(extra=None):
    """Return the children's environment: ours, unbuffered output, plus ``extra``."""
    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    env.update(lifeline.child_environment())
    env.update(extra or {})
    return env


def describe_exit(name, returncode):
    """Return how a child ended, in words: ``aurora_node was killed by SIGKILL``."""
    if returncode is not None and returncode < 0:
        try:
            return f'{name} was killed by {signal.Signals(-returncode).name}'
        except ValueError:
            return f'{name} was killed by signal {-returncode}'
    return f'{name} exited with status {returncode}'


def _threads(pid):
    """Return the thread ids of process ``pid`` (Linux /proc; just ``[pid]`` elsewhere)."""
    try:
        return [int(tid) for tid in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        return [pid]


def _lower_priority(pid, niceness):
    """Add ``niceness`` to each thread of a child; what it starts later inherits it."""
    for tid in _threads(pid):
        try:
            current = os.getpriority(os.PRIO_PROCESS, tid)
            os.setpriority(os.PRIO_PROCESS, tid, min(current + niceness, 19))
        except OSError:
            pass   # gone already, or not allowed: it runs at our priority


def descendants(pid):
    """Return the pids of every descendant of ``pid`` (Linux /proc; [] elsewhere)."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            with open(f'/proc/{parent}/task/{parent}/children') as stream:
                children = [int(child) for child in stream.read().split()]
        except OSError:
            children = []
        found += children
        todo += children
    return found


def process_state(pid):
    """Return the state letter of ``pid`` (R, S, D, T stopped, t traced, Z ...), None if gone."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            return stream.read().rpartition(')')[2].split()[0]
    except (OSError, IndexError):
        return None


def process_cpu_seconds(pid):
    """Return the CPU seconds (user + system) of ``pid`` alone, or None once it is gone (Linux)."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            fields = stream.read().rpartition(')')[2].split()
    except OSError:
        return None   # gone, or not Linux
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """Return the CPU seconds (user + system) of ``pid`` and its live descendants, Linux only."""
    return sum(seconds for seconds in map(process_cpu_seconds, [pid] + descendants(pid))
               if seconds is not None)


class ProcessGraph:
    """A set of node processes that start together and always stop together."""

    def __init__(self, commands, env=None, sink=None, main=MAIN_NODE,
                 peer_niceness=None, respawn=None, optional=(), main_stopped_s=MAIN_STOPPED_S):
        """
        ``commands`` maps node name -> argv; ``sink(line)`` receives their output.

        ``respawn`` maps a peer's name -> how many times it is restarted when
        it dies (as launch's ``respawn``); past that, its death stops the graph,
        unless it is ``optional`` (an observer, the recorder): then the graph goes
        on without it, with a warning. A node stopped (SIGSTOP) for
        ``STOPPED_REPORT_S`` is reported by name; the main node stopped for
        ``main_stopped_s`` ends the graph.
        """
        self.commands = dict(commands)
        self.env = child_environment(env)
        self.sink = sink or (lambda line: print(line, flush=True))
        self.main = main
        self.peer_niceness = PEER_NICENESS if peer_niceness is None else peer_niceness
        self.hurry = None        # callable: True once a second stop request came
        self.processes = {}
        self._threads = []
        self.respawns_left = dict(respawn or {})
        self.optional = set(optional)
        self.abandoned = set()   # optional peers that died and stay dead
        self.stopping = False
        self.ready = False       # the main node started or is ready: peers at our priority
        self.main_stopped_s = main_stopped_s
        self.stopped_since = {}  # node -> when it was first seen stopped
        self.reported = set()    # nodes reported stopped (and not resumed since)

    def start(self):
        """Start every node (the main node last, so its peers are up first)."""
        order = sorted(self.commands, key=lambda name: name == self.main)
        for name in order:
            self._start_one(name)
        return self

    def _start_one(self, name):
        process = subprocess.Popen(
            self.commands[name], env=self.env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, process_group=0)
        self.processes[name] = process
        if name != self.main and self.peer_niceness and not self.ready:
            _lower_priority(process.pid, self.peer_niceness)
        self.sink(f'[raed cell] started {name} (pid {process.pid})')
        thread = threading.Thread(target=self._pump, args=(name, process), daemon=True)
        thread.start()
        self._threads.append(thread)

    def _respawn(self, name):
        """Restart a peer that died, if it has respawns left; return True when it did."""
        left = self.respawns_left.get(name, 0)
        if left <= 0 or self.stopping:
            return False
        self.respawns_left[name] = left - 1
        self.sink(f'[raed cell] {describe_exit(name, self.processes[name].returncode)}; '
                  f'respawning it ({left - 1} respawn(s) left)')
        self._start_one(name)
        return True

    def _pump(self, name, process):
        for raw in iter(process.stdout.readline, b''):
            line = raw.decode(errors='replace').rstrip()
            self.sink(f'[{name}] {line}')
            if name == self.main and not self.ready and (STARTED_MARK in line
                                                         or READY_MARK in line):
                self._restore_peers()
        process.stdout.close()

    def _restore_peers(self):
        """Give every thread of the peers and their workers our niceness back (main started)."""
        self.ready = True
        if not self.peer_niceness:
            return
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        refused = 0
        for name, process in list(self.processes.items()):
            if name == self.main:
                continue
            for pid in [process.pid] + descendants(process.pid):
                for tid in _threads(pid):
                    try:
                        os.setpriority(os.PRIO_PROCESS, tid, ours)
                    except PermissionError:
                        refused += 1
                    except OSError:
                        pass   # gone already
        if refused:
            self.sink(f'[raed cell] could not give the peers their priority back '
                      f'({refused} threads; needs CAP_SYS_NICE): they stay at '
                      f'+{self.peer_niceness}')

    def cpu_seconds(self):
        """Return ``{node: CPU seconds so far}`` of each node with its workers (Linux /proc)."""
        return {name: cpu_seconds(process.pid) for name, process in self.processes.items()}

    def wait(self, timeout_s=None, stop=None):
        """
        Wait for the main node to exit and return its exit status.

        A peer that dies first, a stop request (``stop()`` true) or the
        timeout end the wait early with a non-zero status.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        main = self.processes[self.main]
        while True:
            try:
                # Waiting on the main node (not sleeping) returns as soon as it exits.
                return main.wait(timeout=WAIT_POLL_S)
            except subprocess.TimeoutExpired:
                pass
            for name, process in self.processes.items():
                if name != self.main and name not in self.abandoned \
                        and process.poll() is not None:
                    if self._respawn(name):
                        continue
                    if name in self.optional:
                        self.abandoned.add(name)
                        self.sink(f'[raed cell] WARNING: {describe_exit(name, process.returncode)}'
                                  '; the run goes on WITHOUT it')
                        continue
                    self.sink(f'[raed cell] {describe_exit(name, process.returncode)}; '
                              'stopping the graph')
                    return 1
            if self._watch_stopped():
                return 1
            if stop is not None and stop():
                return 130
            if deadline is not None and time.monotonic() > deadline:
                self.sink(f'[raed cell] timed out after {timeout_s} s; stopping the graph')
                return 124

    def _watch_stopped(self):
        """Report nodes stopped by a signal; return True when the main node stopped too long."""
        now = time.monotonic()
        for name, process in self.processes.items():
            if process.poll() is not None:
                continue
            if process_state(process.pid) in STOPPED_STATES:
                since = self.stopped_since.setdefault(name, now)
                if now - since >= STOPPED_REPORT_S and name not in self.reported:
                    self.reported.add(name)
                    what = ('the run waits for it' if name == self.main else
                            'its work goes to the others once it is judged lost')
                    self.sink(f'[raed cell] WARNING: {name} (pid {process.pid}) has been '
                              f'stopped (SIGSTOP?) for {now - since:.0f} s: {what}')
                if name == self.main and now - since >= self.main_stopped_s:
                    self.sink(f'[raed cell] {name} stopped for {now - since:.0f} s: ending the '
                              'graph (it is continued and asked to stop: it writes its '
                              'checkpoint)')
                    return True
            elif name in self.stopped_since:
                del self.stopped_since[name]
                if name in self.reported:
                    self.reported.discard(name)
                    self.sink(f'[raed cell] {name} runs again')
        return False

    def stop(self, hurry=None):
        """
        Stop every child still running: SIGINT, SIGTERM, then SIGKILL.

        Every node gets SIGINT at once (the main node first) and
        ``MAIN_GRACE_S`` to exit, the main node writing its checkpoint;
        ``hurry()`` returning True (say, a second Ctrl-C) skips the remaining
        grace periods.
        """
        hurry = hurry or (lambda: False)
        self.stopping = True
        names = sorted(self.processes, key=lambda name: name != self.main)
        stages = [(names, signal.SIGINT, MAIN_GRACE_S),
                  (names, signal.SIGTERM, SIGTERM_GRACE_S),
                  (names, signal.SIGKILL, KILL_WAIT_S)]
        for names, signum, grace in stages:
            alive = [self.processes[n] for n in names if self.processes[n].poll() is None]
            for process in alive:
                try:
                    process.send_signal(signum)
                    if process_state(process.pid) in STOPPED_STATES:
                        # A stopped process acts on no signal but SIGKILL until continued.
                        os.killpg(process.pid, signal.SIGCONT)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace
            while any(p.poll() is None for p in alive) and time.monotonic() < deadline:
                if hurry() and signum != signal.SIGKILL:
                    break
                time.sleep(0.05)
        for process in self.processes.values():
            try:
                process.wait(timeout=KILL_WAIT_S)
            except subprocess.TimeoutExpired:
                pass
        for thread in self._threads:
            thread.join(timeout=2.0)

    def __enter__(self):
        """Start the graph."""
        return self.start()

    def __exit__(self, *exc):
        """Stop the graph whatever happened."""
        self.stop(self.hurry)
        return False
