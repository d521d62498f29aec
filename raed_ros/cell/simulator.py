"""
Batched evaluation of many controllers on worker processes.

Each episode builds its own world, so splitting a batch into chunks, the
chunk order and the number of workers never change an outcome; the batch only
decides which process runs which episode. ``workers`` 0 or 1 runs in this
process with no pool.
"""

import contextlib
import multiprocessing
import os
import signal
import threading
import time
import weakref

import numpy as np

from raed_ros import lifeline
from raed_ros.cell import native
from raed_ros.cell.config import CellConfig
from raed_ros.cell.distraction import validate_distraction
from raed_ros.cell.episode import Episode, GroundTruth, run_validated
from raed_ros.cell.scenarios import scenario_spec, validate_controllers

# Chunks per worker and batch: enough to balance uneven episode costs (a
# struck puck costs more than an untouched one), few enough to keep the
# per-chunk messaging negligible.
CHUNKS_PER_WORKER = 4
# The resource tracker a spawn pool starts warns about "leaked semaphore
# objects" when the pool's owner was killed; it then unlinks them, as it
# should, so the warning says nothing a user can act on (the owner's death
# is reported by whoever started it) and is filtered out.
TRACKER_WARNING = 'ignore:resource_tracker:UserWarning:multiprocessing.resource_tracker'


def usable_cores():
    """Return the number of CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _pack(episodes):
    """Stack a chunk's results into arrays: one message instead of many small objects."""
    truths = [e.ground_truth for e in episodes]
    trajectories = None
    if truths and truths[0].trajectory is not None:
        trajectories = np.stack([t.trajectory for t in truths])
    return (np.stack([e.observation for e in episodes]),
            np.stack([t.final_positions for t in truths]),
            np.stack([t.moved for t in truths]), trajectories)


def _unpack(packed, distractions):
    observations, finals, moved, trajectories = packed
    return [Episode(observation=observations[i], ground_truth=GroundTruth(
        final_positions=finals[i], moved=moved[i], distraction=distractions[i],
        trajectory=None if trajectories is None else trajectories[i]))
        for i in range(len(distractions))]


def run_chunk(scenario, config, controllers, distractions):
    """Run validated episodes one after the other; return (packed results, CPU seconds)."""
    started = time.process_time()
    packed = _pack([run_validated(scenario, c, d, config)
                    for c, d in zip(controllers, distractions)])
    return packed, time.process_time() - started


def _run_chunk_args(args):
    return run_chunk(*args)


@contextlib.contextmanager
def _quiet_resource_tracker():
    """Start the processes of a pool (its resource tracker among them) with TRACKER_WARNING."""
    previous = os.environ.get('PYTHONWARNINGS')
    os.environ['PYTHONWARNINGS'] = ','.join(filter(None, (previous, TRACKER_WARNING)))
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop('PYTHONWARNINGS', None)
        else:
            os.environ['PYTHONWARNINGS'] = previous


def _start_pool(workers):
    """
    Start ``workers`` spawn processes that exit quietly when this process goes.

    spawn, not fork: the caller may hold torch / ROS threads that a forked
    child would inherit in a locked state. Each worker dies with this process
    (:func:`raed_ros.lifeline.quiet_pool_worker`), so a killed node or run
    leaves no worker behind and no traceback. The kernel ties that to the
    creating thread: make a Simulator in a thread that outlives it (the main
    thread does).
    """
    context = multiprocessing.get_context('spawn')
    with _quiet_resource_tracker():
        return context.Pool(workers, initializer=lifeline.quiet_pool_worker,
                            initargs=(os.getpid(),))


def _shutdown(pool):
    pool.terminate()
    pool.join()


class _Done:
    """A result already computed, shaped like ``multiprocessing.pool.AsyncResult``."""

    def __init__(self, value):
        self._value = value

    def ready(self):
        return True

    def get(self, timeout=None):
        return self._value


class Submitted:
    """Episodes handed to :meth:`Simulator.submit`: poll :meth:`ready`, then :meth:`episodes`."""

    def __init__(self, result, distractions):
        """Wrap the pool's pending result of one chunk."""
        self._result = result
        self._distractions = distractions
        self.cpu_s = None

    def ready(self):
        """Return True once the episodes are done (or failed)."""
        return self._result.ready()

    def episodes(self, timeout=None):
        """Return the :class:`Episode` list in input order (waits up to ``timeout``)."""
        packed, self.cpu_s = self._result.get(timeout)
        return _unpack(packed, self._distractions)


class Simulator:
    """
    Evaluate batches of controllers of one scenario, in parallel when workers > 1.

    Use as a context manager (or call :meth:`close`) so the workers always stop.
    """

    def __init__(self, scenario, config=None, workers=None):
        """Validate the set-up and start the workers (they boot in the background)."""
        self.spec = scenario_spec(scenario)
        self.scenario = scenario
        self.config = CellConfig() if config is None else config
        if not isinstance(self.config, CellConfig):
            raise ValueError(f'config: expected a CellConfig, got {type(config).__name__}')
        if workers is None:
            workers = usable_cores()
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
            raise ValueError(f'workers: must be None or an integer >= 0, got {workers!r}')
        self.workers = workers
        self._pool = None
        self._finalizer = None
        self._closed = False
        # CPU seconds the episodes of the last evaluate() took, summed over
        # workers: with wall time it shows how much a loaded machine slowed it.
        self.last_cpu_s = 0.0
        if self.config.native_stepping:
            native.load()   # build the compiled loop once, here, not in every worker
        if workers > 1:
            self._pool = _start_pool(workers)
            self._finalizer = weakref.finalize(self, _shutdown, self._pool)

    def evaluate(self, controllers, distractions=None):
        """
        Run one episode per controller; return a list of :class:`Episode` in input order.

        ``controllers`` is (N, D) in [0, 1]; ``distractions`` a list of N
        Distraction-or-None (None: no distraction anywhere).
        """
        array, distractions = self._validated(controllers, distractions)
        count = len(array)
        self.last_cpu_s = 0.0
        if count == 0:
            return []
        if self._pool is None:
            packed, self.last_cpu_s = run_chunk(self.scenario, self.config, array, distractions)
            return _unpack(packed, distractions)
        chunks = min(count, self.workers * CHUNKS_PER_WORKER)
        bounds = np.linspace(0, count, chunks + 1).astype(int)
        jobs = [(self.scenario, self.config, array[a:b], distractions[a:b])
                for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        episodes = []
        for (_, _, _, chunk_distractions), (packed, cpu_s) in zip(
                jobs, self._pool.imap(_run_chunk_args, jobs)):
            episodes.extend(_unpack(packed, chunk_distractions))
            self.last_cpu_s += cpu_s
        return episodes

    def submit(self, controllers, distractions=None, callback=None):
        """
        Start running one episode per controller and return at once; see :class:`Submitted`.

        Same arguments, checks and results as :meth:`evaluate`, but the
        episodes run as one chunk on one worker while the caller goes on, so
        a caller that submits chunks as their inputs arrive (the simulator
        node) keeps the workers busy while it sends finished results. Without
        workers the chunk runs here, before ``submit`` returns.
        ``callback()``, if given, is called once the results are ready (from
        the pool's result thread: it should only wake the caller up).
        """
        array, distractions = self._validated(controllers, distractions)
        args = (self.scenario, self.config, array, distractions)
        if self._pool is None:
            submitted = Submitted(_Done(run_chunk(*args)), distractions)
            if callback is not None:
                callback()
            return submitted
        notify = None if callback is None else (lambda _: callback())
        return Submitted(self._pool.apply_async(_run_chunk_args, (args,), callback=notify,
                                                error_callback=notify), distractions)

    def _validated(self, controllers, distractions):
        if self._closed:
            raise ValueError('simulator: closed; create a new Simulator')
        array = validate_controllers(self.scenario, controllers)
        count = len(array)
        if distractions is None:
            distractions = [None] * count
        distractions = list(distractions)
        if len(distractions) != count:
            raise ValueError(f'distractions: expected {count} entries (one per controller), '
                             f'got {len(distractions)}')
        for i, distraction in enumerate(distractions):
            validate_distraction(self.scenario, distraction, field=f'distractions[{i}]')
        return array, distractions

    def restart_workers(self):
        """
        Kill the workers and start fresh ones; the chunks they held never finish.

        For workers that stopped answering (hung, or stopped by SIGSTOP): they
        get SIGKILL, which a stopped process cannot hold off as it holds off
        the pool's SIGTERM. The caller submits those chunks again.
        """
        if self._pool is None:
            return
        old = self._pool
        for process in list(getattr(old, '_pool', ())):   # the pool's worker processes
            if process.is_alive():
                try:
                    os.kill(process.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        # A worker killed in the pool's queue lock leaves that lock taken, and the
        # pool's own terminate() waits on it: shut the old pool down aside.
        self._finalizer.detach()
        threading.Thread(target=_shutdown, args=(old,), daemon=True,
                         name='old simulator pool').start()
        self._pool = _start_pool(self.workers)
        self._finalizer = weakref.finalize(self, _shutdown, self._pool)

    def close(self):
        """Stop the workers; safe to call twice."""
        if self._finalizer is not None:
            self._finalizer()
            self._finalizer = None
        self._pool = None
        self._closed = True

    def __enter__(self):
        """Return the simulator; its workers stop on exit."""
        return self

    def __exit__(self, *exc):
        """Stop the workers."""
        self.close()
