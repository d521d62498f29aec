"""
Run the sweep's AURORA runs as parallel child processes, with one progress bar.

Each run is a separate process (``python -m raed_ros.experiment.worker`` or
``raed cell``), not a multiprocessing worker: runs start their own simulator
workers and ROS nodes, which daemonic pool workers may not do, and a child
process can be stopped alone with SIGTERM (it checkpoints) and resumed later.
Progress is read from each run's metrics.csv, so it works for both kinds.
"""

import dataclasses
import os
import pathlib
import signal
import subprocess
import time

from raed_ros import lifeline
from raed_ros.experiment.progress import format_duration, ProgressBar

POLL_S = 0.5
# After SIGTERM a run abandons the step it is in (a batch, a training, the
# metrics' re-evaluation: redone on resume) and writes its checkpoint; give it
# this long before SIGKILL, so a stopped sweep is gone within 10 s. Killed,
# a run resumes from its latest periodic checkpoint instead.
STOP_GRACE_S = 8.0


@dataclasses.dataclass
class Task:
    """One run to execute: its command line, where it writes, how long it is."""

    name: str
    command: list
    run_dir: pathlib.Path
    log_path: pathlib.Path
    iterations: int
    env: dict = None


@dataclasses.dataclass
class Outcome:
    """How a task ended: return code (None if never started) and wall time."""

    name: str
    returncode: int = None
    wall_s: float = 0.0


def iterations_done(run_dir, cap):
    """Return the data rows in ``run_dir/metrics.csv`` (one per iteration), at most ``cap``."""
    path = pathlib.Path(run_dir) / 'metrics.csv'
    try:
        with open(path, 'rb') as handle:
            rows = sum(1 for line in handle if line.strip()) - 1
    except OSError:
        return 0
    return max(0, min(cap, rows))


class _Stop(Exception):
    """SIGTERM / SIGINT reached the sweep."""


def _raise_stop(signum, frame):
    raise _Stop(signal.Signals(signum).name)


def usable_cores():
    """Return the CPU cores this process may run on, sorted."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def core_groups(parallel, threads):
    """
    Split the usable cores into ``parallel`` disjoint groups of ``threads``.

    Returns None when there are too few cores to give every run its own. A run
    pinned to its group sees only those cores, so its Simulator starts one
    worker per core of the group and jobs x threads never exceeds the machine.
    """
    cores = usable_cores()
    if parallel * threads > len(cores):
        return None
    return [cores[i * threads:(i + 1) * threads] for i in range(parallel)]


def _pinned_to(cores):
    if cores is None:
        return None
    return lambda: os.sched_setaffinity(0, cores)


class Tally:
    """Counts the runs that ended (and their iterations) and says each on the progress bar."""

    def __init__(self, progress, done_runs=0, done_iterations=0):
        """Start from the runs finished before this call."""
        self.progress = progress
        self.done_runs, self.done_iterations, self.failed = done_runs, done_iterations, 0

    def record(self, task, returncode, wall):
        """Count the end of ``task`` and return its :class:`Outcome`."""
        if returncode == 0:
            self.done_runs += 1
            self.done_iterations += task.iterations
            self.progress.message(f'done   {task.name} in {format_duration(wall)}')
        else:
            self.failed += 1
            self.progress.message(f'FAILED {task.name} (exit {returncode}); '
                                  f'log: {task.log_path}')
        return Outcome(task.name, returncode, wall)

    def update(self, live_iterations):
        """Redraw the bar with ``live_iterations`` of the runs still going."""
        self.progress.update(self.done_runs, self.failed, self.done_iterations + live_iterations)

    def close(self):
        """Draw the final bar."""
        self.progress.close(self.done_runs, self.failed, self.done_iterations)


def run_tasks(tasks, parallel, progress=None, done_runs=0, done_iterations=0,
              total_runs=None, groups=None):
    """
    Run ``tasks`` with at most ``parallel`` at a time; return their outcomes by name.

    ``done_runs`` / ``done_iterations`` count work finished before (skipped runs),
    so the bar covers the whole sweep. ``groups`` (see :func:`core_groups`) pins
    each running task to a free group of cores. On SIGINT or SIGTERM every
    child gets SIGTERM (runs checkpoint on it), then SIGKILL after
    STOP_GRACE_S, and KeyboardInterrupt is raised.
    """
    if parallel < 1:
        raise ValueError(f'--jobs: must be at least 1, got {parallel}')
    if groups is not None and len(groups) < parallel:
        raise ValueError(f'{len(groups)} core groups for {parallel} parallel runs')
    free_groups = list(groups) if groups is not None else None
    total_runs = len(tasks) + done_runs if total_runs is None else total_runs
    if progress is None:
        total_iterations = done_iterations + sum(t.iterations for t in tasks)
        progress = ProgressBar(total_runs, total_iterations)
    pending = list(tasks)
    running = {}  # name -> (task, Popen, log handle, start time)
    outcomes = {t.name: Outcome(t.name) for t in tasks}
    tally = Tally(progress, done_runs, done_iterations)
    previous = {sig: signal.signal(sig, _raise_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        while pending or running:
            while pending and len(running) < parallel:
                task = pending.pop(0)
                task.log_path.parent.mkdir(parents=True, exist_ok=True)
                log = open(task.log_path, 'ab')
                # The run dies with the sweep, even one killed by SIGKILL.
                env = dict(os.environ, **lifeline.child_environment(), **(task.env or {}))
                cores = free_groups.pop(0) if free_groups is not None else None
                # A new session: a terminal's Ctrl-C reaches the sweep only, which then
                # stops each child in order instead of all of them at once.
                child = subprocess.Popen(task.command, stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=env,
                                         start_new_session=True, preexec_fn=_pinned_to(cores))
                running[task.name] = (task, child, log, time.monotonic(), cores)
            for name, (task, child, log, started, cores) in list(running.items()):
                if child.poll() is None:
                    continue
                log.close()
                del running[name]
                if cores is not None:
                    free_groups.append(cores)
                wall = time.monotonic() - started
                outcomes[name] = tally.record(task, child.returncode, wall)
            live = sum(iterations_done(t.run_dir, t.iterations) for t, *_ in running.values())
            tally.update(live)
            if running:
                time.sleep(POLL_S)
    except _Stop as stop:
        progress.message(f'{stop}: stopping {len(running)} run(s); they checkpoint and '
                         'resume on the next call')
        _stop_all([entry[1] for entry in running.values()])
        raise KeyboardInterrupt from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for entry in running.values():
            entry[2].close()
    tally.close()
    return outcomes


def _stop_all(children):
    for child in children:
        if child.poll() is None:
            child.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for child in children:
        try:
            child.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()
