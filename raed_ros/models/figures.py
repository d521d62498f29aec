"""
Appendix A's figures: a network's output next to the observation it was given.

The paper thresholds pixel activations at 0.5 for these illustrations (Fig. 7-11).
"""

import pathlib

import numpy as np

THRESHOLD = 0.5  # Appendix A, Fig. 7: "thresholded at a value of 0.5 for the illustration"


def side_by_side(prediction, observation, threshold=THRESHOLD, gap=2):
    """
    Return one uint8 image: the thresholded prediction, a gap, the observation.

    Left is the prediction, right the observation, as in Fig. 7-11. ``threshold``
    None shows the raw activations instead.
    """
    prediction = np.asarray(prediction, np.float32)
    observation = np.asarray(observation, np.float32)
    if prediction.shape != observation.shape or prediction.ndim != 2:
        raise ValueError(f'prediction: shape {prediction.shape} does not match observation '
                         f'{observation.shape} (two 2-D images expected)')
    if threshold is not None:
        prediction = (prediction > threshold).astype(np.float32)
    separator = np.full((prediction.shape[0], gap), 0.5, np.float32)
    picture = np.concatenate([prediction, separator, observation], axis=1)
    return (np.clip(picture, 0.0, 1.0) * 255).round().astype(np.uint8)


def save_prediction_png(path, prediction, observation, threshold=THRESHOLD, scale=8):
    """Write :func:`side_by_side` as a grey PNG, each pixel ``scale`` x ``scale``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    picture = side_by_side(prediction, observation, threshold)
    picture = np.kron(picture, np.ones((scale, scale), np.uint8))
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pyplot.imsave(path, picture, cmap='gray', vmin=0, vmax=255)
    return path
