"""Table 4's training: the loss falls, early stopping follows its rule, the options work."""

import dataclasses

import numpy as np
import pytest
from raed_ros.models import make_representation, TrainingConfig
from raed_ros.models import training
from raed_ros.models.architectures import Architecture

# The layer kinds of Table 2 at a size that learns in a few epochs on a loaded CPU.
SMALL = Architecture(controller_dim=8,
                     ae_encoder=((8, 8, 4), (2, 9, 1)),        # 40 -> 9 -> 1
                     ae_decoder=((8, 9, 1), (1, 8, 4)),        # 1 -> 9 -> 40
                     raed_encoder=(32, 2),
                     raed_decoder=((8, 9, 1), (1, 8, 4)))
CPU = TrainingConfig(device='cpu', batch_size=16, learning_rate=1e-3, threads=1)


def bars(n, seed, dim=8):
    """Return controllers and images of a bar whose width is the first controller value."""
    rng = np.random.default_rng(seed)
    controllers = rng.random((n, dim), dtype=np.float32)
    columns = np.arange(40)[None, None, :]
    width = 8 + 24 * controllers[:, :1, None]
    images = np.broadcast_to(columns < width, (n, 40, 40)).astype(np.float32)
    return controllers, images


def test_early_stopping_rule_needs_both_conditions():
    window = 5
    rising_val = [10.0, 9.0, 8.0, 7.0, 9.5]       # last > mean of the last 5 (8.7)
    falling_val = [10.0, 9.0, 8.0, 7.0, 6.0]      # last < running mean
    better_train = [20.0, 15.0, 12.0, 11.0, 10.0]  # last < first
    worse_train = [20.0, 15.0, 12.0, 11.0, 21.0]   # last > first
    assert training.should_stop(better_train, rising_val, window)
    assert not training.should_stop(better_train, falling_val, window)
    assert not training.should_stop(worse_train, rising_val, window)
    # Fewer than `window` validation errors: no running mean yet.
    assert not training.should_stop(better_train[:4], [10.0, 9.0, 8.0, 9.9], window)
    # Only the last `window` epochs count.
    assert training.should_stop([30.0] + better_train, [1.0] + rising_val, window)
    assert not training.should_stop([30.0] + better_train, [1.0, 10.0, 9.0, 8.0, 7.0, 6.0],
                                    window)


@pytest.mark.parametrize('method, architecture', [
    ('ae', None), ('ae', SMALL), ('raed', SMALL), ('raed-kl', SMALL), ('raed-lin', SMALL)])
def test_loss_falls_on_a_learnable_set(method, architecture):
    controllers, images = bars(64, seed=0)
    rep = make_representation(method, 'object_arrangement', dataclasses.replace(
        CPU, max_epochs=15, early_stopping=False, learning_rate=1e-2), seed=0,
        architecture=architecture)
    report = rep.fit(controllers, images)
    assert report.epochs == 15 and not report.stopped_early
    assert report.train_losses[-1] < 0.5 * report.train_losses[0]
    assert report.val_losses[-1] < 0.5 * report.val_losses[0]


def test_early_stopping_fires_by_its_rule_and_only_then():
    rng = np.random.default_rng(1)
    noise = (rng.random((48, 40, 40)) > 0.8).astype(np.float32)   # nothing to generalise
    rep = make_representation('ae', 'object_arrangement', dataclasses.replace(
        CPU, max_epochs=60, learning_rate=3e-3), seed=0)
    report = rep.fit(None, noise)
    assert report.stopped_early and report.epochs < 60
    window = rep.config.early_stopping_window
    train, val = report.train_losses, report.val_losses
    assert training.should_stop(train, val, window)
    assert not any(training.should_stop(train[:k], val[:k], window)
                   for k in range(1, report.epochs))


def test_split_cap_and_warm_start():
    controllers, images = bars(50, seed=2)
    config = dataclasses.replace(CPU, max_epochs=1, max_train_samples=20)
    rep = make_representation('raed-lin', 'object_arrangement', config, seed=0)
    report = rep.fit(controllers, images)
    assert (report.n_train, report.n_val) == (16, 4)
    before = rep.encode(controllers, None)
    rep.fit(controllers, images)   # warm start: continues from the trained weights
    warm_change = np.abs(rep.encode(controllers, None) - before).max()
    cold = make_representation('raed-lin', 'object_arrangement', dataclasses.replace(
        config, warm_start=False), seed=0)
    cold.fit(controllers, images)
    first = cold.encode(controllers, None)
    cold.fit(controllers, images)  # re-initialised: a different network from scratch
    cold_change = np.abs(cold.encode(controllers, None) - first).max()
    assert cold_change > 10 * warm_change
    with pytest.raises(ValueError, match='at least 2'):
        rep.fit(controllers[:1], images[:1])


def test_penalties_shrink_the_latent_spread():
    controllers, images = bars(64, seed=3)
    # The penalties shrink the latent (for RAED-KL its mean; its sampled BD has sigma ~ 1).
    config = dataclasses.replace(CPU, max_epochs=4, early_stopping=False, penalty_weight=30.0,
                                 kl_bd='mean')
    spread = {}
    for method in ('raed', 'raed-lin', 'raed-kl'):
        rep = make_representation(method, 'object_arrangement', config, seed=5)
        rep.fit(controllers, images)
        bds = rep.encode(controllers, None)
        spread[method] = float(np.square(bds).sum(1).mean())
    assert spread['raed-lin'] < 0.5 * spread['raed'], spread
    assert spread['raed-kl'] < 0.5 * spread['raed'], spread


def test_output_bias_init_starts_sparse_images_at_their_mean():
    rng = np.random.default_rng(4)
    sparse = (rng.random((48, 40, 40)) > 0.97).astype(np.float32)
    first = {}
    for init in (False, True):
        rep = make_representation('ae', 'object_arrangement', dataclasses.replace(
            CPU, max_epochs=1, init_output_bias=init), seed=0, architecture=SMALL)
        first[init] = rep.fit(None, sparse).train_losses[0]
        if init:
            mean = sparse.mean()
            bias = rep.decoder.layers[-1].bias.detach().item()
            assert abs(1 / (1 + np.exp(-bias)) - mean) < 0.01
    mean_image_loss = np.square(sparse - sparse.mean()).sum((1, 2)).mean()
    assert first[True] < 1.5 * mean_image_loss < first[False]


def test_a_long_fit_says_where_it_is(monkeypatch):
    from raed_ros.models import representation
    controllers, images = bars(32, seed=0)
    rep = make_representation('raed', 'object_arrangement', dataclasses.replace(
        CPU, max_epochs=3, early_stopping=False), seed=0, architecture=SMALL)
    report = rep.fit(controllers, images)           # quiet by default
    lines = []
    rep.training_progress = lines.append
    monkeypatch.setattr(representation, 'TRAINING_PROGRESS_S', 0.0)
    report = rep.fit(controllers, images)
    assert len(lines) == 3 and lines[0].startswith('training: epoch 1/3, train loss ')
    assert f'{report.train_losses[-1]:.4g}' in lines[-1]
    assert f'an epoch of {report.n_train} samples (early stopping: off)' in lines[-1]
    monkeypatch.setattr(representation, 'TRAINING_PROGRESS_S', 3600.0)
    rep.fit(controllers, images)
    assert len(lines) == 3                           # none due within an hour


@pytest.mark.parametrize('given, expected', [(None, '10000'), ('250', '250')])
def test_the_package_sets_libgomps_spin_count_before_torch_unless_given(given, expected):
    # libgomp reads GOMP_SPINCOUNT once, when torch loads it: importing raed_ros
    # first must set it, and leave a value the user chose alone.
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != 'GOMP_SPINCOUNT'}
    if given is not None:
        env['GOMP_SPINCOUNT'] = given
    script = ('import os, sys\n'
              'from raed_ros.models import make_representation, TrainingConfig\n'
              'make_representation("ae", "object_arrangement", TrainingConfig())\n'
              'assert "torch" in sys.modules\n'
              'print(os.environ["GOMP_SPINCOUNT"])\n')
    done = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == expected
