"""RAED-KLPENALTY's BDs are drawn from N(mean, variance), reproducibly (issue 15)."""

import dataclasses

import numpy as np
import pytest
from raed_ros.models import make_representation, TrainingConfig
from raed_ros.models.representation import kl_bd_noise

QUICK = TrainingConfig(max_epochs=2, batch_size=16, device='cpu', threads=1,
                       early_stopping=False)


def data(n=60, seed=0):
    """Random object-arrangement controllers and sparse images."""
    rng = np.random.default_rng(seed)
    return (rng.random((n, 8), dtype=np.float32),
            (rng.random((n, 40, 40)) > 0.9).astype(np.float32))


def trained(seed=11, **changes):
    """Return a RAED-KL learner after one fit on :func:`data`."""
    rep = make_representation('raed-kl', 'object_arrangement',
                              dataclasses.replace(QUICK, **changes), seed=seed)
    rep.fit(*data())
    return rep


def test_same_seed_same_bds_whatever_is_encoded_with_them():
    controllers, observations = data()
    a, b = trained(), trained()
    bds = a.encode(controllers, observations)
    np.testing.assert_array_equal(bds, b.encode(controllers, observations))
    np.testing.assert_array_equal(bds, a.encode(controllers, None))     # a second call
    np.testing.assert_array_equal(a.encode(controllers[7:12], None), bds[7:12])
    np.testing.assert_array_equal(a.encode(controllers[::-1], None), bds[::-1])
    other_seed = trained(seed=12)
    # Same data, other seed: other weights and other draws.
    assert not np.allclose(other_seed.encode(controllers, None), bds)


def test_the_bd_is_a_draw_around_the_mean_scaled_by_sigma():
    controllers, _ = data(n=400, seed=4)
    rep = trained()
    mean, sigma = rep.encode_distribution(controllers)
    bds = rep.encode(controllers, None)
    noise = (bds - mean) / sigma
    np.testing.assert_allclose(noise, kl_bd_noise(rep.seed, rep.fits, controllers),
                               rtol=1e-3, atol=1e-3)
    # Standard normal noise: 800 draws have a mean near 0 and a variance near 1.
    assert abs(float(noise.mean())) < 0.15 and 0.8 < float(noise.var()) < 1.2
    assert float(np.abs(bds - mean).mean()) > 0.1 * float(sigma.mean())


def test_a_new_encoding_round_redraws_and_a_restored_learner_draws_alike():
    controllers, observations = data()
    rep = trained()
    assert rep.fits == 1
    before = kl_bd_noise(rep.seed, rep.fits, controllers)
    restored = make_representation('raed-kl', 'object_arrangement', QUICK, seed=0)
    restored.load_state_dict(rep.state_dict())
    np.testing.assert_array_equal(restored.encode(controllers, None),
                                  rep.encode(controllers, None))
    rep.fit(controllers, observations)   # the next round (a retraining) draws anew
    after = kl_bd_noise(rep.seed, rep.fits, controllers)
    assert rep.fits == 2 and not np.allclose(before, after)
    mean, sigma = rep.encode_distribution(controllers)
    np.testing.assert_allclose((rep.encode(controllers, None) - mean) / sigma, after,
                               rtol=1e-3, atol=1e-3)
    assert float(np.corrcoef(before.ravel(), after.ravel())[0, 1]) < 0.3


def test_the_mean_option_gives_the_mean():
    controllers, observations = data()
    rep = trained(kl_bd='mean')
    mean, _ = rep.encode_distribution(controllers)
    np.testing.assert_array_equal(rep.encode(controllers, observations), mean)
    sampled = trained()   # same seed, same weights: only the BD rule differs
    np.testing.assert_array_equal(sampled.encode_distribution(controllers)[0], mean)
    assert not np.allclose(sampled.encode(controllers, None), mean)


def test_kl_bd_is_a_checked_training_setting():
    with pytest.raises(ValueError, match='training.kl_bd'):
        TrainingConfig(kl_bd='median')
