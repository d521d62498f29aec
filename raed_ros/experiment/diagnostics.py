"""
Did the run's representation learn? Its prediction error against the mean observation.

A network that predicts the observations of its collection no better than their
per-pixel mean has learned nothing about the controllers' consequences: its
BDs are then the features of an (almost) untrained network, a random map of
the observation (AE) or of the controller (RAED). The paper's effect is about
trained representations, so a reduced preset must get this ratio well below 1
before its sweep can speak to the paper's claim.
"""

import json
import pathlib

import numpy as np

CACHE = 'diagnostics'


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


def cached_relative_error(out_dir, run_name, runs_folder):
    """Return :func:`relative_prediction_error` of one run, computed once per run."""
    path = pathlib.Path(out_dir) / CACHE / f'{run_name}.json'
    if path.is_file():
        return json.loads(path.read_text())['relative_prediction_error']
    value = relative_prediction_error(pathlib.Path(runs_folder) / run_name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({'relative_prediction_error': value}) + '\n')
    return value
