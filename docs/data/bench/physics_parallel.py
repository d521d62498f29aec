"""
Air-hockey physics per episode, one process alone and two at once.

Usage: ``python docs/data/bench/physics_parallel.py`` from the repository
root. Runs 600 episodes of the benchmark cell (``raed bench graph``'s
default: air hockey, servo gain 5, p = 0.5 distractions) in this process,
then the same in two processes side by side, then alone again, and prints
one JSON line per process: wall and CPU milliseconds per episode. How much
two simulators can gain on two cores before any messaging.
"""

import json
import subprocess
import sys
import time

import numpy as np

EPISODES = 600


def run(seed):
    """Simulate the episodes; return the JSON line of this process."""
    from raed_ros.cell.config import CellConfig
    from raed_ros.cell.distraction import draw_distraction
    from raed_ros.cell.simulator import run_chunk
    controllers = np.random.default_rng(seed).random((EPISODES, 4))
    distractions = [draw_distraction('air_hockey', 0.5, 0, i) for i in range(EPISODES)]
    wall, cpu = time.perf_counter(), time.process_time()
    run_chunk('air_hockey', CellConfig(servo_gain=5.0), controllers, distractions)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {'seed': seed, 'wall_ms_per_episode': round(wall / EPISODES * 1e3, 3),
            'cpu_ms_per_episode': round(cpu / EPISODES * 1e3, 3)}


def main():
    """Alone, two at once, alone again."""
    me = [sys.executable, __file__, '--child']
    print(json.dumps(dict(run(1), processes=1)), flush=True)
    pair = [subprocess.Popen(me + [str(seed)], stdout=subprocess.PIPE, text=True)
            for seed in (1, 2)]
    for process in pair:
        print(json.dumps(dict(json.loads(process.communicate()[0]), processes=2)), flush=True)
    print(json.dumps(dict(run(1), processes=1)), flush=True)


if __name__ == '__main__':
    if sys.argv[1:2] == ['--child']:
        print(json.dumps(run(int(sys.argv[2]))))
    else:
        main()
