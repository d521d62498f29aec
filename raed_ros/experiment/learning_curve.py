"""
How much training a representation needs: ``python -m raed_ros.experiment.learning_curve``.

Retrains a fresh network of a finished run's method on that run's collection
(its controllers and observations, as AURORA trained it) for growing numbers of
epochs, and prints after each step the relative prediction error (1 = no
better than the per-pixel mean observation, see
:mod:`raed_ros.experiment.diagnostics`) as a markdown table row. It answers
whether a preset's training cap lets the networks learn at all, and what a
larger cap would buy, without running AURORA again.

``--record FILE`` also appends each row, as a JSON line naming its run, to FILE
(docs/data/learning_curve/rows.jsonl is the committed one), and
``--report FILE --results PAGE`` rebuilds the table of every recorded row into
PAGE's ``learning_curve`` block, so the table in
docs/investigations/cpu-preset.md is generated, never pasted.
"""

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np


def learning_curve(run_dir, epochs, learning_rate=None, seed=0, settings=None,
                   train_samples=None, held_out=600):
    """
    Yield one dict per entry of ``epochs`` (cumulative, warm-started fits).

    ``settings`` overrides TrainingConfig fields (e.g. ``{'batch_size': 32}``);
    early stopping is off unless ``settings`` turns it on, so every step trains
    for exactly its epochs. With ``train_samples`` the network trains on that many
    random members (as a capped preset's training sees them) and the error is
    measured on ``held_out`` other members, against their squared distance to
    the training members' mean image; without it, on the whole collection.
    """
    import torch
    torch.set_num_threads(1)
    from raed_ros import config as config_io
    from raed_ros.models import make_representation, TrainingConfig
    run_dir = pathlib.Path(run_dir)
    summary = json.loads((run_dir / 'summary.json').read_text())
    with np.load(run_dir / 'collection.npz') as data:
        controllers = data['controllers'].astype(np.float32)
        observations = data['observations'].astype(np.float32)
    values = {'early_stopping': False}
    if learning_rate is not None:
        values['learning_rate'] = learning_rate
    values.update(settings or {})
    config = config_io.build_dataclass(TrainingConfig, values, prefix='training.')
    if train_samples is None:
        train_idx = test_idx = np.arange(len(observations))
    else:
        if train_samples + held_out > len(observations):
            raise ValueError(f'--samples: {train_samples} + {held_out} held out exceeds the '
                             f'collection of {len(observations)}')
        order = np.random.default_rng(seed).permutation(len(observations))
        train_idx, test_idx = order[:train_samples], order[-held_out:]
    mean_image = observations[train_idx].mean(0)
    baseline = ((observations[test_idx] - mean_image) ** 2).reshape(
        len(test_idx), -1).sum(1).mean()
    representation = make_representation(summary['method'], scenario=summary['scenario'],
                                         config=config, seed=seed)
    done, seconds = 0, 0.0
    for target in epochs:
        representation.config = dataclasses.replace(config, max_epochs=target - done)
        started = time.perf_counter()
        representation.fit(controllers[train_idx], observations[train_idx])
        seconds += time.perf_counter() - started
        done = target
        predictions = representation.predict(controllers[test_idx], observations[test_idx])
        error = ((predictions - observations[test_idx]) ** 2).reshape(
            len(test_idx), -1).sum(1).mean()
        yield {'method': summary['method'], 'scenario': summary['scenario'],
               'samples': len(train_idx), 'epochs': done,
               'learning_rate': config.learning_rate, 'batch_size': config.batch_size,
               'init_output_bias': config.init_output_bias, 'train_s': seconds,
               'relative_prediction_error': float(error / baseline)}


HEADER = ('| run (sweep folder) | method | samples | batch | learning rate | output bias at mean '
          '| epochs | training s | prediction error / mean image |\n'
          '| --- | --- | --- | --- | --- | --- | --- | --- | --- |')
BLOCK = 'learning_curve'


def table_row(row):
    """Return one markdown row of the learning-curve table from a recorded row."""
    return (f'| {row["run"]} | {row["method"]} | {row["samples"]} | '
            f'{row["batch_size"]} | {row["learning_rate"]:g} | '
            f'{"yes" if row["init_output_bias"] else "no"} | {row["epochs"]} | '
            f'{row["train_s"]:.0f} | {row["relative_prediction_error"]:.3f} |')


def table(rows):
    """Return the markdown table of recorded rows, in recording order."""
    return '\n'.join([HEADER] + [table_row(row) for row in rows])


def _run_label(run_dir):
    run_dir = pathlib.Path(run_dir).resolve()
    # A sweep's run: "<sweep folder>: <run>", as the tables name them.
    if run_dir.parent.name == 'runs':
        return f'{run_dir.parent.parent.name}: {run_dir.name}'
    return run_dir.name


def main(argv=None):
    """Print the learning curve of one run's method on its collection, as markdown."""
    from raed_ros import config as config_io
    from raed_ros.experiment import recorded
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('run_dir', nargs='?',
                        help='a finished run directory (summary.json, collection.npz)')
    recorded.add_arguments(parser, BLOCK)
    parser.add_argument('--epochs', default='2,8,32',
                        help='cumulative epochs (default: %(default)s)')
    parser.add_argument('--lr', type=float, help='learning rate (default: Table 4, 1e-4)')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='a TrainingConfig field, e.g. batch_size=32 (repeatable)')
    parser.add_argument('--samples', type=int,
                        help='train on this many random members, measure on --held-out others')
    parser.add_argument('--held-out', type=int, default=600,
                        help='members measured with --samples (default: %(default)s)')
    args = parser.parse_args(argv)
    if recorded.rebuild(args, BLOCK, table):
        return 0
    if not args.run_dir:
        parser.error('give a run directory (or --report FILE)')
    try:
        epochs = recorded.parse_epochs(args.epochs)
        settings = config_io.parse_overrides(args.set)
        rows = learning_curve(args.run_dir, epochs, args.lr, settings=settings,
                              train_samples=args.samples, held_out=args.held_out)
        print(HEADER, flush=True)
        for row in rows:
            recorded.emit(args, dict(row, run=_run_label(args.run_dir)), table_row)
    except ValueError as error:
        parser.error(str(error))
    return 0


if __name__ == '__main__':
    sys.exit(main())
