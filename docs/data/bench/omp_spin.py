"""
Training seconds with libgomp's default spin count and with GOMP_SPINCOUNT=10000, quiet and loaded.

Run: ``.venv/bin/python docs/data/bench/omp_spin.py``. Each measurement is a fresh
process (libgomp reads GOMP_SPINCOUNT once, when torch loads it) that trains one
representation for 3 epochs on synthetic data of ``raed bench graph``'s budget (1085
observations, its one training), with 2 torch threads on the 2-core machine, once
with nothing else running and once beside ``raed bench graph --load 2``'s two busy
processes. ``default`` is the spin count libgomp takes when unset (300000 when the
process has no more threads than cores), given explicitly; ``10000`` is what
``raed_ros`` sets when the environment does not. Prints one JSON line per measurement, settings
interleaved in each round, then a summary with each setting's fastest.
Not a test: timings are figures, and tests never assert them.
"""

import json
import os
import subprocess
import sys

from raed_ros.bench.graph import BusyLoad

SETTINGS = ('default', '10000')
CASES = (('raed', 'air_hockey', 256), ('ae', 'object_arrangement', 32))
ROUNDS = 2
LIBGOMP_DEFAULT = '300000'   # its spin count when unset (threads <= cores)
TRAIN = """
import json, sys, time
import torch
torch.set_num_threads(2)
from raed_ros.bench.train import synthetic_data
from raed_ros.models import make_representation, TrainingConfig
method, scenario, batch = sys.argv[1], sys.argv[2], int(sys.argv[3])
data = synthetic_data(scenario, 1085, 0)
config = TrainingConfig(max_epochs=3, early_stopping=False, validation_fraction=0.0,
                        batch_size=batch, device='cpu')
rep = make_representation(method, scenario, config, seed=0)
start = time.perf_counter()
rep.fit(*data)
print(json.dumps({'train_s': round(time.perf_counter() - start, 3)}))
"""


def train_seconds(setting, method, scenario, batch):
    """Return one fresh process's training seconds with GOMP_SPINCOUNT ``setting``."""
    # libgomp's default, given explicitly: raed_ros's import leaves a set value alone.
    env = dict(os.environ, GOMP_SPINCOUNT=LIBGOMP_DEFAULT if setting == 'default' else setting)
    done = subprocess.run([sys.executable, '-c', TRAIN, method, scenario, str(batch)],
                          env=env, capture_output=True, text=True, timeout=900, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])['train_s']


def main():
    """Print every measurement, then the fastest per setting, case and load."""
    best = {}
    for load in (0, 2):
        with BusyLoad(load):
            for round_ in range(ROUNDS):
                for method, scenario, batch in CASES:
                    for setting in SETTINGS:
                        seconds = train_seconds(setting, method, scenario, batch)
                        line = {'method': method, 'scenario': scenario, 'batch_size': batch,
                                'load': load, 'gomp_spincount': setting, 'round': round_,
                                'train_s': seconds}
                        print(json.dumps(line), flush=True)
                        key = f'{method}_{scenario}_load{load}_{setting}'
                        best[key] = min(best.get(key, seconds), seconds)
    print(json.dumps({'summary': best}))


if __name__ == '__main__':
    main()
