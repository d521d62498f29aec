"""
How much training a representation needs: ``python -m raed_ros.experiment.learning_curve``.

Retrains a fresh network of a finished run's method on that run's collection
(its controllers and observations, as AURORA trained it) for growing numbers of
epochs, and prints after each step the relative prediction error (1 = no
better than the per-pixel mean observation, see
:mod:`raed_ros.experiment.diagnostics`) as a markdown table row. It answers
whether a preset's training cap lets the networks learn at all, and what a
larger cap would buy, without running AURORA again.
"""

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np


def learning_curve(run_dir, epochs, learning_rate=None, seed=0):
    """Yield one dict per entry of ``epochs`` (cumulative, warm-started fits)."""
    import torch
    torch.set_num_threads(1)
    from raed_ros.models import make_representation, TrainingConfig
    run_dir = pathlib.Path(run_dir)
    summary = json.loads((run_dir / 'summary.json').read_text())
    with np.load(run_dir / 'collection.npz') as data:
        controllers = data['controllers'].astype(np.float32)
        observations = data['observations'].astype(np.float32)
    config = TrainingConfig(early_stopping=False)
    if learning_rate is not None:
        config = dataclasses.replace(config, learning_rate=learning_rate)
    representation = make_representation(summary['method'], scenario=summary['scenario'],
                                         config=config, seed=seed)
    baseline = ((observations - observations.mean(0)) ** 2).reshape(
        len(observations), -1).sum(1).mean()
    done, seconds = 0, 0.0
    for target in epochs:
        representation.config = dataclasses.replace(config, max_epochs=target - done)
        started = time.perf_counter()
        representation.fit(controllers, observations)
        seconds += time.perf_counter() - started
        done = target
        predictions = representation.predict(controllers, observations)
        error = ((predictions - observations) ** 2).reshape(len(observations), -1).sum(1).mean()
        yield {'method': summary['method'], 'scenario': summary['scenario'],
               'samples': len(observations), 'epochs': done,
               'learning_rate': config.learning_rate, 'train_s': seconds,
               'relative_prediction_error': float(error / baseline)}


def main(argv=None):
    """Print the learning curve of one run's method on its collection, as markdown."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('run_dir', help='a finished run directory (summary.json, collection.npz)')
    parser.add_argument('--epochs', default='2,8,32',
                        help='cumulative epochs (default: %(default)s)')
    parser.add_argument('--lr', type=float, help='learning rate (default: Table 4, 1e-4)')
    args = parser.parse_args(argv)
    epochs = sorted({int(e) for e in args.epochs.split(',')})
    if epochs[0] < 1:
        parser.error('--epochs: every entry must be >= 1')
    print('| run | method | samples | learning rate | epochs | training s | '
          'prediction error / mean image |\n| --- | --- | --- | --- | --- | --- | --- |',
          flush=True)
    for row in learning_curve(args.run_dir, epochs, args.lr):
        print(f'| {pathlib.Path(args.run_dir).name} | {row["method"]} | {row["samples"]} | '
              f'{row["learning_rate"]:g} | {row["epochs"]} | {row["train_s"]:.0f} | '
              f'{row["relative_prediction_error"]:.3f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
