"""
In-process AURORA runs: the loop body shared with the ROS node, and ``run_inprocess``.

One iteration is ask -> draw distractions -> evaluate -> tell -> record ->
checkpoint (:func:`run_iteration`). Each episode's distraction comes from
``draw_for_run(run_config, episode_ids)`` (scenario, p, seed, kind; keyed by
episode id), so the ROS graph, which draws it in the distraction node through
the same helper, builds the same collection.

Another driver (the ROS ``aurora_node``) does the same with its own
``evaluate``::

    recorder = RunRecorder(out_dir, run_config, clean_evaluator=None)
    search = start_or_resume(run_config, recorder, resume)
    while not search.done:
        run_iteration(search, recorder, evaluate)   # evaluate(batch) -> (observations, truths)
    summary = recorder.finish(search); recorder.close()

Stopping: SIGINT / SIGTERM take effect at once in every phase. During the
simulation the batch is abandoned (it is part of the checkpointed state and is
re-run on resume, with identical outcomes). During a training or the metrics'
distraction-free re-evaluation the iteration is abandoned: the search is put
back as it was before the results were told (a snapshot taken then), so resume
re-runs the batch and redoes the training from the same weights, optimiser and
RNG states. Either way a checkpoint is written before the run returns. A run
killed with SIGKILL resumes from its latest periodic checkpoint and, every
draw being seeded, ends with exactly the collection of an uninterrupted run.
"""

import contextlib
import signal
import sys
import threading
import time

from raed_ros.aurora import checkpoint
from raed_ros.aurora.recorder import (CHECKPOINT_FORMAT, RunRecorder,
                                      simulator_clean_evaluator)
from raed_ros.aurora.search import Aurora, is_training_iteration
import torch

BUDGET_KEY = 'aurora.iterations'
__all__ = ['RunRecorder', 'run_inprocess', 'run_iteration', 'evaluate_batch', 'Interrupted',
           'start_or_resume', 'build_search']


class Interrupted(Exception):
    """A stop signal arrived; the run wrote its checkpoint."""

    def __init__(self, signum):
        """Remember which signal stopped the run."""
        super().__init__(f'stopped by {signal.Signals(signum).name}')
        self.signum = signum


class _StopFlag:
    """Turn SIGINT / SIGTERM into a stop request, raised at once inside :meth:`interruptible`."""

    def __init__(self):
        self.signum = None
        self._raising = None

    def __call__(self, signum, frame):
        self.signum = signum
        raising, self._raising = self._raising, None
        if raising is not None:
            raise raising(signum)

    def __bool__(self):
        return self.signum is not None

    @contextlib.contextmanager
    def interruptible(self, exception):
        """Within the block a signal raises ``exception(signum)``; one before it, on entry."""
        if self.signum is not None:
            raise exception(self.signum)
        self._raising = exception
        try:
            yield
        finally:
            self._raising = None


@contextlib.contextmanager
def _signals_to(flag):
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, flag) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def evaluate_batch(simulator, run_config, batch):
    """Run ``batch`` on ``simulator`` with each episode's own distraction draw."""
    from raed_ros.cell import draw_for_run
    distractions = draw_for_run(run_config, batch.episode_ids)
    episodes = simulator.evaluate(batch.controllers, distractions)
    return ([episode.observation for episode in episodes],
            [episode.ground_truth for episode in episodes])


def _long_step(search, recorder, batch):
    """Return True when telling ``batch`` trains or recording it re-evaluates (minutes)."""
    config = search.config
    return (is_training_iteration(batch.iteration, config)
            or batch.iteration >= search.iterations
            or batch.iteration % recorder.config.metrics_every == 0)


def _unshared(value):
    """Copy the tensors of a state (on the CPU a state_dict shares the live weights)."""
    if isinstance(value, torch.Tensor):
        return value.clone()
    if isinstance(value, dict):
        return {key: _unshared(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_unshared(item) for item in value)
    return value


def _restore(search, recorder, snapshot):
    """Put ``search`` (the object the caller holds) and the recorder back to ``snapshot``."""
    state, last_metrics = snapshot
    config = search.config
    vars(search).update(vars(Aurora.from_state_dict(state)))
    search.config = config
    recorder.last_metrics = last_metrics


def run_iteration(search, recorder, evaluate, stop=None):
    """
    Do one AURORA iteration; return the tell report.

    ``evaluate(batch) -> (observations, ground_truths)`` runs the episodes (on
    a Simulator in-process; through topics in the ROS node). ``stop``, a flag
    with ``interruptible(exception)`` (:class:`_StopFlag`, the nodes'
    ``runtime.StopFlag``), makes a training stop at a signal
    (:class:`Interrupted`). Then, or when the metrics' re-evaluation raises
    (its evaluator's way to stop), the search is put back to its state before
    the results were told (the batch pending), so the caller's checkpoint
    makes resume redo the iteration exactly.
    """
    tick = time.perf_counter()
    batch = search.ask()
    ask_s = time.perf_counter() - tick
    tick = time.perf_counter()
    observations, ground_truths = evaluate(batch)
    sim_s = time.perf_counter() - tick
    snapshot = None
    if stop is not None and _long_step(search, recorder, batch):
        snapshot = (_unshared(search.state_dict()), dict(recorder.last_metrics))
    if is_training_iteration(batch.iteration, search.config) and recorder.progress:
        print(f'iteration {batch.iteration}: training on the collection', file=sys.stderr,
              flush=True)
        if hasattr(search.representation, 'training_progress'):   # the networks' fits
            search.representation.training_progress = _say_training

    try:
        # The training inside tell cannot poll a flag: a signal raises in it.
        # The re-evaluation inside record stops the way its evaluator does.
        with stop.interruptible(Interrupted) if snapshot else contextlib.nullcontext():
            report = search.tell(batch.episode_ids, observations, ground_truths)
        recorder.record(search, report, sim_s, ask_s)
    except BaseException:
        # A stop (or a failure) half-way: what tell and record changed is undone.
        if snapshot is not None:
            _restore(search, recorder, snapshot)
        raise
    if recorder.should_checkpoint(search):
        recorder.checkpoint(search)
    return report


def _say_training(line):
    print(f'  {line}', file=sys.stderr, flush=True)


def _with_defaults(parameters):
    # A checkpoint written before a parameter existed lacks it: compare it as the
    # default it ran with. One naming a parameter that no longer exists stays as it is
    # (and so is refused below, naming that key).
    from raed_ros import run_config as run_config_io
    try:
        return run_config_io.from_parameters(dict(parameters)).to_parameters()
    except ValueError:
        return dict(parameters)


def start_or_resume(run_config, recorder, resume):
    """
    Return the search of a new run, or of the run checkpointed in the recorder's folder.

    A new run writes config.yaml and an empty metrics.csv; a resumed one must have
    the same parameters as its checkpoint except ``aurora.iterations``.
    """
    path = recorder.path('checkpoint')
    if resume and not path.is_file() and not recorder.path('summary').is_file():
        print(f'{recorder.out_dir}: no checkpoint to resume from; starting a new run',
              file=sys.stderr, flush=True)
    if resume and path.is_file():
        state = checkpoint.load(path)
        if state.get('format') != CHECKPOINT_FORMAT:
            raise ValueError(f'{path}: not a raed_ros run checkpoint')
        # The budget may be extended on resume; everything else must match.
        before, now = _with_defaults(state['parameters']), run_config.to_parameters()
        before.pop(BUDGET_KEY, None)
        now.pop(BUDGET_KEY, None)
        if before != now:
            changed = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
            raise ValueError(f'{path}: written by a different run config ({", ".join(changed)}); '
                             "resume with the run directory's own config.yaml")
        search = build_search(run_config, state['search'])
        recorder.resume(state['recorder'])
        return search
    if not resume and (path.is_file() or recorder.path('summary').is_file()):
        raise ValueError(f'{recorder.out_dir} already holds a run; pass resume=True '
                         '(raed run --resume) or choose another directory')
    recorder.start()
    return build_search(run_config)


def build_search(run_config, state=None):
    """
    Return the search of ``run_config``: a new one, or one continuing ``state``.

    The one place a config-driven run builds its search (``raed run``,
    aurora_node and ``raed analyze``'s rebuild all come here): a container or
    L control of one's own goes in here, as ``Aurora(..., container=,
    threshold_control=)`` and the same to ``Aurora.from_state_dict``.
    """
    if state is not None:
        search = Aurora.from_state_dict(state)
        search.config = run_config.aurora
        return search
    return Aurora(run_config.scenario, run_config.method, seed=run_config.seed,
                  config=run_config.aurora, training=run_config.training)


def run_inprocess(run_config, out_dir, resume=False, progress=True):
    """
    Run AURORA for ``run_config`` into ``out_dir``; return the summary dict.

    ``resume=True`` continues from ``out_dir/checkpoint.pt`` when there is one
    (and starts afresh otherwise). Raises :class:`Interrupted` after writing a
    checkpoint when SIGINT / SIGTERM stop the run.
    """
    from raed_ros.cell import Simulator
    recorder = RunRecorder(out_dir, run_config, progress=progress)
    search = start_or_resume(run_config, recorder, resume)
    if search.done and recorder.path('summary').is_file():
        import json
        return json.loads(recorder.path('summary').read_text())
    stop = _StopFlag()
    with Simulator(run_config.scenario, config=run_config.cell) as simulator, \
            _signals_to(stop):
        clean_evaluate = simulator_clean_evaluator(simulator)

        def evaluate_clean(controllers):
            with stop.interruptible(Interrupted):
                return clean_evaluate(controllers)

        recorder.clean_evaluator = evaluate_clean

        def evaluate(batch):
            with stop.interruptible(Interrupted):
                return evaluate_batch(simulator, run_config, batch)

        try:
            while not search.done:
                run_iteration(search, recorder, evaluate, stop)
                if stop:
                    raise Interrupted(stop.signum)
            with stop.interruptible(Interrupted):
                return recorder.finish(search)
        except Interrupted:
            recorder.checkpoint(search)
            raise
