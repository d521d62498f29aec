"""The run's prediction grid (Appendix A) and one-line result."""

import numpy as np

from raed_ros.aurora import figures
from raed_ros.models import make_representation, TrainingConfig


def test_examples_prefer_members_that_move_and_are_spread_out():
    moved = np.zeros((20, 1), bool)
    moved[[2, 5, 9, 14, 19]] = True
    assert figures.choose_examples(moved, 3) == [2, 9, 19]
    # Too few movers: the others fill up, also spread (non-movers 0, 1, 3, 4).
    assert figures.choose_examples(moved[:6], 4) == [2, 5, 0, 4]
    assert figures.choose_examples(np.zeros((2, 2), bool), 4) == [0, 1]


def test_prediction_grid_is_written_from_the_runs_model(tmp_path):
    rng = np.random.default_rng(0)
    observations = np.zeros((10, 40, 40), np.float32)
    observations[:, 5:9, 5:20] = 1.0
    arrays = {'controllers': rng.random((10, 4)), 'observations': observations,
              'clean_moved': (np.arange(10) % 2 == 0)[:, None]}
    representation = make_representation('raed', 'air_hockey', TrainingConfig(device='cpu'))
    predictions, shown = figures.run_predictions(representation, arrays)
    assert predictions.shape == shown.shape == (4, 40, 40)
    assert np.array_equal(shown, observations[[0, 2, 6, 8]])
    path = tmp_path / 'grid.png'
    figures.prediction_grid(path, [('RAED', predictions, shown), ('AE', shown, shown)], 't')
    assert path.stat().st_size > 1000


def test_one_line_summary():
    line = figures.one_line_summary({'method': 'raed', 'stochasticity': 0.5,
                                     'collection_size': 239, 'diversity': 0.6639,
                                     'no_move': 0.3347})
    assert line == 'raed at p = 0.5: 239 controllers, diversity 0.664, no-move 33.5%'
    assert figures.one_line_summary({'method': 'ae', 'stochasticity': 1.0,
                                     'collection_size': 0, 'diversity': None,
                                     'no_move': None}) == 'ae at p = 1: 0 controllers'
