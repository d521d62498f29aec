"""
The paper's claim in miniature: RAED learns the expected observation, the AE the observed one.

The image is a deterministic function of the controller (a bar whose width is the
first controller value) plus, in half of the samples, an unrelated random square:
the distraction. A small table of the same kinds of layers as Table 2 keeps the
training to a few seconds on a loaded CPU.
"""

import numpy as np
from raed_ros.models import make_representation, TrainingConfig
from raed_ros.models.architectures import Architecture

SMALL = Architecture(controller_dim=8,
                     ae_encoder=((8, 8, 4), (2, 9, 1)),        # 40 -> 9 -> 1
                     ae_decoder=((8, 9, 1), (1, 8, 4)),        # 1 -> 9 -> 40
                     raed_encoder=(32, 2),
                     raed_decoder=((8, 9, 1), (1, 8, 4)))
# One thread: on a loaded 2-core machine it is many times faster for batches of 16.
CONFIG = TrainingConfig(device='cpu', batch_size=16, learning_rate=1e-2, max_epochs=30,
                        early_stopping=False, validation_fraction=0.0, threads=1)


def task(n, seed):
    """
    Return controllers, clean images, observed images and the distracted mask.

    The clean image is a strip along the top whose length is the first controller
    value; the distraction, in every other sample, is a bright 16 x 16 square
    placed at random below it. The square has more pixels than the strip varies
    by, so an AE with a 2-D latent spends its capacity on the distraction.
    """
    rng = np.random.default_rng(seed)
    controllers = rng.random((n, 8), dtype=np.float32)
    clean = np.zeros((n, 40, 40), np.float32)
    lengths = np.round(6 + 28 * controllers[:, 0]).astype(int)
    for i, length in enumerate(lengths):
        clean[i, :8, :length] = 1.0
    observed = clean.copy()
    distracted = np.arange(n) % 2 == 1
    for i in np.flatnonzero(distracted):
        row, col = rng.integers(10, 25), rng.integers(0, 25)
        observed[i, row:row + 16, col:col + 16] = 1.0
    return controllers, clean, observed, distracted


def test_raed_predicts_the_clean_observation_and_ignores_the_distraction():
    controllers, clean, observed, distracted = task(128, seed=0)
    outputs, bds = {}, {}
    pair_a = np.repeat(controllers[1:2], 2, axis=0)          # one controller, twice
    pair_x = np.stack([clean[1], observed[1]])                # clean vs distracted view
    assert distracted[1] and not np.array_equal(pair_x[0], pair_x[1])
    for method in ('ae', 'raed'):
        rep = make_representation(method, 'object_arrangement', CONFIG, seed=0,
                                  architecture=SMALL)
        report = rep.fit(controllers, observed)
        assert report.train_losses[-1] < 0.5 * report.train_losses[0], method
        outputs[method] = rep.predict(controllers, observed)
        bds[method] = rep.encode(pair_a, pair_x)
    error = {m: np.square(out - clean).sum((1, 2)) for m, out in outputs.items()}
    # On the distracted samples RAED's prediction is far closer to the clean image...
    assert error['raed'][distracted].mean() < 0.5 * error['ae'][distracted].mean(), error
    # ...and overall, although the AE saw every pixel it had to produce.
    assert error['raed'].mean() < error['ae'].mean()
    # Two identical controllers: identical RAED BDs; the AE's depend on the distraction.
    np.testing.assert_array_equal(bds['raed'][0], bds['raed'][1])
    assert np.abs(bds['ae'][0] - bds['ae'][1]).max() > 1e-3
