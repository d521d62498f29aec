"""
Did the run's representation learn? Its prediction error against the mean observation.

A network that predicts the observations of its collection no better than their
per-pixel mean has learned nothing about the controllers' consequences: its
BDs are then the features of an (almost) untrained network, a random map of
the observation (AE) or of the controller (RAED). The paper's effect is about
trained representations, so a reduced preset must get this ratio well below 1
before its sweep can speak to the paper's claim.

For RAED-KLPENALTY, whose BD is a draw from the encoder's N(mean, sigma^2), also
how much of a BD is that draw's noise: the encoder's sigma against the spread of
the means over the collection (Sec. 4.4 explains the method's collapse by the
KL term pushing the variances towards 1).
"""

import json
import pathlib

import numpy as np

CACHE = 'diagnostics'
LATENT_KEYS = ('encoder_sigma', 'latent_mean_spread')
KEYS = ('relative_prediction_error',) + LATENT_KEYS


def relative_prediction_error(run_dir):
    """
    Return the run's mean squared prediction error over that of the mean observation.

    Both are summed over pixels and averaged over the collection's members, on the
    observations they were trained on (as they happened, distractions included).
    """
    import torch
    torch.set_num_threads(1)
    from raed_ros.models import Representation
    run_dir = pathlib.Path(run_dir)
    representation = Representation.load(run_dir / 'model.pt')
    with np.load(run_dir / 'collection.npz') as data:
        controllers = data['controllers'].astype(np.float32)
        observations = data['observations'].astype(np.float32)
    predictions = representation.predict(controllers, observations)
    error = ((predictions - observations) ** 2).reshape(len(observations), -1).sum(1).mean()
    baseline = ((observations - observations.mean(0)) ** 2).reshape(
        len(observations), -1).sum(1).mean()
    return float(error / baseline) if baseline > 0 else float('nan')


def latent_distribution(run_dir):
    """
    Return ``{name: value}`` of ``LATENT_KEYS`` for a RAED-KLPENALTY run, else None.

    ``encoder_sigma``: the median of the encoder's standard deviations over the
    final collection's members and the latent dimensions; ``latent_mean_spread``:
    the root mean square over the dimensions of the means' standard deviation
    across the members. A BD is mean + sigma x noise, so where the spread is small
    against sigma the BDs are mostly noise.
    """
    import torch
    torch.set_num_threads(1)
    from raed_ros.models import Representation
    run_dir = pathlib.Path(run_dir)
    representation = Representation.load(run_dir / 'model.pt')
    if not hasattr(representation, 'encode_distribution'):
        return None
    with np.load(run_dir / 'collection.npz') as data:
        controllers = data['controllers'].astype(np.float32)
    mean, sigma = representation.encode_distribution(controllers)
    return {'encoder_sigma': float(np.median(sigma)),
            'latent_mean_spread': float(np.sqrt(np.mean(mean.var(axis=0))))}


def cached_diagnostics(out_dir, run_name, runs_folder):
    """
    Return ``{name: value}`` of ``KEYS`` for one run, each computed once per run.

    A value that does not apply (the latent distribution of a method without
    one) is None.
    """
    path = pathlib.Path(out_dir) / CACHE / f'{run_name}.json'
    cached = json.loads(path.read_text()) if path.is_file() else {}
    if not set(KEYS) <= set(cached):
        run_dir = pathlib.Path(runs_folder) / run_name
        if 'relative_prediction_error' not in cached:
            cached['relative_prediction_error'] = relative_prediction_error(run_dir)
        if not set(LATENT_KEYS) <= set(cached):
            cached.update(latent_distribution(run_dir) or dict.fromkeys(LATENT_KEYS))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cached) + '\n')
    return {key: cached[key] for key in KEYS}


def no_move_map(run_dir, count=4000, seed=0, workers=None):
    """
    Return how a run's representation places the no-move controllers in BD space.

    ``count`` random controllers (uniform in the genotype's unit cube, run
    distraction-free in the run's cell) are encoded with the run's final model.
    Returned: the share of them that move no object (``share_no_move``), the
    spread of the BDs (root mean square over dimensions of the standard
    deviation) of the no-move and of the moving ones, and ``fill_no_move``: the
    no-move share of a collection filled from those BDs alone by the novelty
    rule at the run's final L (in a random order), next to the run's own
    ``run_no_move``. An AE gives every no-move controller the BD of the one
    observation they share; a representation that spreads them claims BD space
    for them in proportion to their share of the controllers.
    """
    import torch
    torch.set_num_threads(1)
    from raed_ros import run_config
    from raed_ros.aurora.collection import novel_mask
    from raed_ros.cell import scenario_spec, Simulator
    from raed_ros.models import Representation
    run_dir = pathlib.Path(run_dir)
    needed = ('summary.json', 'config.yaml', 'model.pt')
    missing = [name for name in needed if not (run_dir / name).is_file()]
    if missing:
        raise ValueError(f'{run_dir}: not a finished run with its model '
                         f'(missing {", ".join(missing)})')
    run = json.loads((run_dir / 'summary.json').read_text())
    config = run_config.load(run_dir / 'config.yaml')
    rng = np.random.default_rng(seed)
    controllers = rng.random((count, scenario_spec(config.scenario).controller_dim),
                             dtype=np.float32)
    simulator = Simulator(config.scenario, config=config.cell, workers=workers)
    try:
        episodes = simulator.evaluate(controllers)
    finally:
        simulator.close()
    moved = np.array([bool(e.ground_truth.moved.any()) for e in episodes])
    observations = np.array([e.observation for e in episodes], dtype=np.float32)
    bds = Representation.load(run_dir / 'model.pt').encode(controllers, observations)
    order = rng.permutation(count)
    kept = order[novel_mask(bds[order], np.zeros((0, bds.shape[1])), run['l'])]

    def spread(points):
        return float(np.sqrt(np.mean(points.var(axis=0)))) if len(points) else None
    return {'run': run_dir.name, 'method': run['method'], 'stochasticity': run['stochasticity'],
            'controllers': count, 'seed': seed, 'share_no_move': float(1 - moved.mean()),
            'bd_spread_no_move': spread(bds[~moved]), 'bd_spread_moving': spread(bds[moved]),
            'l': run['l'], 'fill_size': int(len(kept)),
            'fill_no_move': float(1 - moved[kept].mean()), 'run_no_move': run.get('no_move')}
