"""
``raed bench sim``: episodes per second, batched on all cores vs one at a time.

Both paths run in one invocation on the same machine, so their ratio is
meaningful even on a noisy box. The batched path is a :class:`Simulator` with
one worker per usable core (its start-up is reported separately); the single
path is ``run_episode`` in this process, one call per episode. CPU times are
printed too: on a machine shared with other jobs, wall-clock rates drop while
CPU milliseconds per episode do not, and the idle projection (workers x
episodes per worker CPU second) shows what the cores alone would give. The shared
episodes are compared: which controllers move an object must be identical
(it is: the outcomes are the same bit for bit).

Prints one JSON object per line; the last is the summary
``{"summary": {"air_hockey": {"episodes_per_s", "single_episodes_per_s"},
"object_arrangement": {...}, "hz", "cores"}}``.
"""

import json
import time

import numpy as np

from raed_ros import paper
from raed_ros.cell import CellConfig, draw_distraction, run_episode, Simulator
from raed_ros.cell.simulator import usable_cores


def add_arguments(parser):
    """Register the options of ``raed bench sim``."""
    parser.add_argument('--episodes', type=int, default=2048,
                        help='batched episodes per scenario (default 2048: 8 AURORA batches)')
    parser.add_argument('--single', type=int, default=256,
                        help='one-at-a-time episodes per scenario (default 256)')
    parser.add_argument('--stochasticity', type=float, default=0.5,
                        help='environment stochasticity p of the drawn distractions '
                             '(default 0.5, the middle of the sweep)')
    parser.add_argument('--workers', type=int, default=None,
                        help='worker processes (default: one per usable core)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--scenarios', nargs='+', choices=paper.SCENARIOS,
                        default=list(paper.SCENARIOS))


def _emit(record):
    print(json.dumps(record), flush=True)


def bench_scenario(scenario, episodes, single, stochasticity, workers, seed, config):
    """Time both paths for one scenario; return the result record."""
    dim = 8 if scenario == 'object_arrangement' else 4
    rng = np.random.default_rng([seed, dim])
    controllers = rng.random((episodes, dim))
    distractions = [draw_distraction(scenario, stochasticity, seed, i) for i in range(episodes)]
    started = time.perf_counter()
    with Simulator(scenario, config=config, workers=workers) as sim:
        sim.evaluate(controllers[:sim.workers * 2], distractions[:sim.workers * 2])  # boot
        ready = time.perf_counter()
        batched = sim.evaluate(controllers, distractions)
        finished = time.perf_counter()
        used_workers = sim.workers
        cpu_s = sim.last_cpu_s
    count = min(single, episodes)
    single_start, single_cpu = time.perf_counter(), time.process_time()
    singles = [run_episode(scenario, controllers[i], distractions[i], config)
               for i in range(count)]
    single_s = time.perf_counter() - single_start
    single_cpu_s = time.process_time() - single_cpu
    identical = all(
        np.array_equal(a.observation, b.observation)
        and np.array_equal(a.ground_truth.moved, b.ground_truth.moved)
        and np.array_equal(a.ground_truth.final_positions, b.ground_truth.final_positions)
        for a, b in zip(batched[:count], singles))
    clean = [i for i, d in enumerate(distractions) if d is None]
    objects = 1 if dim == 4 else 2
    moved = np.array([batched[i].ground_truth.moved for i in clean]).reshape(-1, objects)
    return {'scenario': scenario, 'episodes': episodes, 'workers': used_workers,
            'stochasticity': stochasticity, 'startup_s': round(ready - started, 3),
            'batched_s': round(finished - ready, 3),
            'episodes_per_s': round(episodes / (finished - ready), 1),
            'single_episodes': count, 'single_s': round(single_s, 3),
            'single_episodes_per_s': round(count / single_s, 1),
            'worker_cpu_ms_per_episode': round(cpu_s / episodes * 1e3, 3),
            'single_cpu_ms_per_episode': round(single_cpu_s / count * 1e3, 3),
            # What the batch would reach with every core to itself (no other load).
            'idle_projection_episodes_per_s': round(max(1, used_workers) * episodes / cpu_s, 1),
            'speedup': round((episodes / (finished - ready)) / (count / single_s), 2),
            'identical_outcomes': bool(identical),
            'clean_episodes': len(clean),
            'share_moving_any': round(float(moved.any(axis=1).mean()), 3) if len(clean) else None,
            'share_moving_all': round(float(moved.all(axis=1).mean()), 3) if len(clean) else None}


def main(args):
    """Run the benchmark and print JSON lines ending with the summary."""
    config = CellConfig()
    summary, identical = {}, True
    for scenario in args.scenarios:
        record = bench_scenario(scenario, args.episodes, args.single, args.stochasticity,
                                args.workers, args.seed, config)
        _emit(record)
        identical = identical and record['identical_outcomes']
        summary[scenario] = {'episodes_per_s': record['episodes_per_s'],
                             'single_episodes_per_s': record['single_episodes_per_s']}
    summary['hz'] = config.hz
    summary['cores'] = usable_cores()
    _emit({'summary': summary})
    return 0 if identical else 1
