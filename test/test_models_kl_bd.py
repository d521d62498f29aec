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


def test_the_sweep_reports_how_much_of_a_kl_bd_is_noise(tmp_path):
    from raed_ros.experiment import diagnostics
    controllers, observations = data(n=80, seed=5)
    for method in ('raed-kl', 'raed'):
        rep = make_representation(method, 'object_arrangement', QUICK, seed=3)
        rep.fit(controllers, observations)
        run_dir = tmp_path / 'runs' / f'{method}_p1.000_rep0'
        run_dir.mkdir(parents=True)
        rep.save(run_dir / 'model.pt')
        np.savez(run_dir / 'collection.npz', controllers=controllers, observations=observations)
    found = diagnostics.latent_distribution(tmp_path / 'runs' / 'raed-kl_p1.000_rep0')
    mean, sigma = rep_kl_distribution(tmp_path / 'runs' / 'raed-kl_p1.000_rep0', controllers)
    assert found['encoder_sigma'] == pytest.approx(float(np.median(sigma)))
    assert found['latent_mean_spread'] == pytest.approx(
        float(np.sqrt(((mean - mean.mean(0)) ** 2).mean())))
    assert diagnostics.latent_distribution(tmp_path / 'runs' / 'raed_p1.000_rep0') is None
    # Cached per run: computed once, then read back even without the model.
    first = diagnostics.cached_diagnostics(tmp_path, 'raed-kl_p1.000_rep0', tmp_path / 'runs')
    assert set(first) == set(diagnostics.KEYS) and first['encoder_sigma'] > 0
    (tmp_path / 'runs' / 'raed-kl_p1.000_rep0' / 'model.pt').unlink()
    assert diagnostics.cached_diagnostics(tmp_path, 'raed-kl_p1.000_rep0',
                                          tmp_path / 'runs') == first
    other = diagnostics.cached_diagnostics(tmp_path, 'raed_p1.000_rep0', tmp_path / 'runs')
    assert other['encoder_sigma'] is None and other['latent_mean_spread'] is None
    assert other['relative_prediction_error'] > 0


def rep_kl_distribution(run_dir, controllers):
    from raed_ros.models import Representation
    return Representation.load(run_dir / 'model.pt').encode_distribution(controllers)
