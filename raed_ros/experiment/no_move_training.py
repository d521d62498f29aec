"""
Whether more training pulls the no-move controllers' BDs together.

Run as ``python -m raed_ros.experiment.no_move_training``. RAED's encoder sees
the controller, so controllers that all miss the puck can keep BDs apart, and
AURORA's novelty rule then fills a collection with them in about the share of
BD space they hold (docs/investigations/no-move-map.md). The paper trains on
the whole collection for up to 5000 epochs; the CPU preset trains far less.
This study asks, outside AURORA, whether training to a lower prediction error
shrinks the no-move controllers' part of BD space:

``controllers`` random controllers (uniform in the genotype's unit cube) run
once in the preset's cell at ``stochasticity`` (each episode's distraction
drawn as AURORA's are, keyed by seed and episode) and once distraction-free,
which says which of them move no object. A fresh network of ``method`` (the
preset's training settings, early stopping off) trains on four fifths of them
for growing numbers of epochs (cumulative, warm-started); after each step every
controller is encoded and a row reports the relative prediction error (1 = no
better than the per-pixel mean observation) on the controllers trained on and
on the fifth held out (a network that fits the distractions in its training
images does better on the first than on the second), the BD spread (root mean square
over dimensions of the standard deviation) of the no-move and of the moving
controllers, and the no-move share of a collection of ``fill`` members filled
from those BDs alone by the novelty rule (in a fixed random order, at the L
that keeps ``fill`` members): AURORA's collection at a held size would hold
about that share if its candidates were these controllers.

``--record FILE`` appends each row to FILE as a JSON line
(docs/data/no_move_training/rows.jsonl is the committed one); ``--report FILE
--results PAGE`` rebuilds the table of every recorded row into PAGE's
``no_move_training`` block.
"""

import argparse
import dataclasses
import sys
import time

import numpy as np

from raed_ros.models.training_config import TrainingConfig

BLOCK = 'no_move_training'
HEADER = ('| method | p | seed | controllers | no-move share | epochs | training s '
          '| prediction error / mean image, trained on | held out '
          '| BD spread no-move / moving | no-move share of a fill of | machine |\n'
          '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
# Bisection steps for the L of a size-matched fill (the kept count is
# monotone in L to a few members; 40 halvings resolve L far below that).
FILL_STEPS = 40
# Share of the controllers held out of training: their prediction error says
# whether the network learned the controllers' consequences or fitted its
# training images (at p > 0, the distractions in them).
HELD_OUT = 0.2
MIN_CONTROLLERS = 10
# Methods whose loss has the penalty P that ``training.penalty_weight`` scales.
PENALISED = ('raed-kl', 'raed-lin')
PAPER_PENALTY_WEIGHT = TrainingConfig.penalty_weight   # L = C + P (Sec. 3)


def size_matched_fill(bds, order, size):
    """
    Return ``(kept indices, L)`` of a novelty fill of ``bds`` in ``order`` keeping about ``size``.

    L is the largest threshold (by bisection) at which the fill still keeps at
    least ``size`` members; a fill of every BD when they are fewer than ``size``.
    """
    from raed_ros.aurora.collection import novel_mask
    bds = np.asarray(bds, dtype=np.float64)[order]
    empty = np.zeros((0, bds.shape[1]))
    if len(bds) <= size:
        return np.asarray(order)[novel_mask(bds, empty, 0.0)], 0.0
    low, high = 0.0, float(np.linalg.norm(bds.max(0) - bds.min(0))) + 1e-12
    for _ in range(FILL_STEPS):
        middle = 0.5 * (low + high)
        if novel_mask(bds, empty, middle).sum() >= size:
            low = middle
        else:
            high = middle
    return np.asarray(order)[novel_mask(bds, empty, low)], low


def _spread(points):
    return float(np.sqrt(np.mean(points.var(axis=0)))) if len(points) > 1 else None


def episodes(config, controllers):
    """Return the observations at the config's p and which controllers move an object."""
    from raed_ros.cell import draw_for_run, Simulator
    draws = draw_for_run(config, range(len(controllers)))
    simulator = Simulator(config.scenario, config=config.cell)
    try:
        happened = simulator.evaluate(controllers, draws)
        clean = simulator.evaluate(controllers) if config.stochasticity > 0 else happened
    finally:
        simulator.close()
    observations = np.array([e.observation for e in happened], dtype=np.float32)
    moved = np.array([bool(e.ground_truth.moved.any()) for e in clean])
    return observations, moved


def study(config, epochs, controllers=2000, fill=250, threads=1):
    """
    Yield one row (a dict) per entry of ``epochs`` for the run config ``config``.

    ``config`` (a RunConfig) gives scenario, method, stochasticity, seed, the
    cell and the training settings; the network trains on all but the held-out
    fifth (no cap, no early stopping), so each step trains exactly its epochs.
    """
    import torch
    torch.set_num_threads(threads)
    from raed_ros.cell import scenario_spec
    from raed_ros.models import make_representation
    from raed_ros.aurora.recorder import training_precision
    rng = np.random.default_rng(config.seed)
    genotypes = rng.random((controllers, scenario_spec(config.scenario).controller_dim),
                           dtype=np.float32)
    observations, moved = episodes(config, genotypes)
    order = rng.permutation(controllers)
    held_out = max(1, int(round(HELD_OUT * controllers)))
    train_idx, test_idx = np.sort(order[held_out:]), np.sort(order[:held_out])
    training = dataclasses.replace(config.training, max_train_samples=None,
                                   early_stopping=False, validation_fraction=0.0,
                                   threads=threads)
    representation = make_representation(config.method, scenario=config.scenario,
                                         config=training, seed=config.seed)
    mean_image = observations[train_idx].mean(0)

    def squared_error(predicted, indices):
        return ((predicted - observations[indices]) ** 2).sum((1, 2)).mean()
    # Each set's error when predicting the training images' mean: 1 on the table's scale.
    baseline = {'train': squared_error(mean_image, train_idx),
                'test': squared_error(mean_image, test_idx)}
    done, seconds = 0, 0.0
    for target in epochs:
        representation.config = dataclasses.replace(training, max_epochs=target - done)
        started = time.perf_counter()
        report = representation.fit(genotypes[train_idx], observations[train_idx])
        seconds += time.perf_counter() - started
        done = target
        predictions = representation.predict(genotypes, observations)
        bds = representation.encode(genotypes, observations)
        kept, threshold = size_matched_fill(bds, order, fill)
        yield {'scenario': config.scenario, 'method': config.method,
               'stochasticity': config.stochasticity, 'seed': config.seed,
               'controllers': controllers, 'trained_on': len(train_idx),
               'share_no_move': float(1 - moved.mean()),
               'epochs': done, 'batch_size': training.batch_size,
               'learning_rate': training.learning_rate,
               'penalty_weight': training.penalty_weight, 'train_s': round(seconds, 1),
               'relative_prediction_error': float(
                   squared_error(predictions[train_idx], train_idx) / baseline['train']),
               'held_out_relative_error': float(
                   squared_error(predictions[test_idx], test_idx) / baseline['test']),
               'bd_spread_no_move': _spread(bds[~moved]), 'bd_spread_moving': _spread(bds[moved]),
               'fill': fill, 'fill_size': int(len(kept)), 'fill_l': threshold,
               'fill_no_move': float(1 - moved[kept].mean()),
               'precision': training_precision(representation, report)}


def _ratio(row):
    if row['bd_spread_no_move'] is None or not row['bd_spread_moving']:
        return 'n/a'
    return f'{row["bd_spread_no_move"] / row["bd_spread_moving"]:.2f}'


def _method(row):
    """Name the method, with the weight of its penalty P (Sec. 3) where it is not the paper's 1."""
    # Rows recorded before the field had the default weight.
    weight = row.get('penalty_weight', PAPER_PENALTY_WEIGHT)
    if row['method'] in PENALISED and weight != PAPER_PENALTY_WEIGHT:
        return f'{row["method"]} (P x {weight:g})'
    return row['method']


def table_row(row):
    """Return one markdown row of the study's table from a recorded row."""
    precision = row['precision']
    return (f'| {_method(row)} | {row["stochasticity"]:g} | {row["seed"]} | '
            f'{row["controllers"]} | '
            f'{row["share_no_move"]:.1%} | {row["epochs"]} | {row["train_s"]:.0f} | '
            f'{row["relative_prediction_error"]:.3f} | {row["held_out_relative_error"]:.3f} | '
            f'{_ratio(row)} | '
            f'{row["fill_no_move"]:.1%} of {row["fill_size"]} | '
            f'{precision["dtype"]}, {precision["cpu_model"]} |')


def table(rows):
    """Return the markdown table of recorded rows, in recording order."""
    return '\n'.join([HEADER] + [table_row(row) for row in rows])


def main(argv=None):
    """Print the study's rows as a markdown table (and record them)."""
    from raed_ros import config as config_io
    from raed_ros import run_config
    from raed_ros.experiment import recorded, runs
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--scenario', default='air_hockey')
    parser.add_argument('--method', default='raed')
    parser.add_argument('--stochasticity', type=float, default=0.0)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--preset', choices=runs.PRESETS, default='cpu')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='a run-config parameter, e.g. training.learning_rate=1e-4')
    parser.add_argument('--epochs', default='1,3,10,30,100',
                        help='cumulative epochs (default: %(default)s)')
    parser.add_argument('--controllers', type=int, default=2000)
    parser.add_argument('--fill', type=int, default=250,
                        help='members of the size-matched fill (default: %(default)s)')
    parser.add_argument('--threads', type=int, default=1)
    recorded.add_arguments(parser, BLOCK)
    args = parser.parse_args(argv)
    if recorded.rebuild(args, BLOCK, table):
        return 0
    try:
        epochs = recorded.parse_epochs(args.epochs)
        if args.controllers < MIN_CONTROLLERS or args.fill < 1:
            raise ValueError(f'--controllers must be >= {MIN_CONTROLLERS} (a held-out fifth '
                             'of at least two) and --fill >= 1')
        overrides = config_io.parse_overrides(args.set)
        overrides.update(scenario=args.scenario, method=args.method,
                         stochasticity=args.stochasticity, seed=args.seed)
        config = run_config.load(runs.preset_path(args.scenario, args.preset), overrides)
        print(HEADER, flush=True)
        for row in study(config, epochs, args.controllers, args.fill, args.threads):
            recorded.emit(args, row, table_row)
    except ValueError as error:
        parser.error(str(error))
    return 0


if __name__ == '__main__':
    sys.exit(main())
