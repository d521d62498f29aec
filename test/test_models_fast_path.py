"""The fast path (channels-last, GEMM output layer, bfloat16) learns as float32 does."""

import dataclasses

import numpy as np
import pytest
from raed_ros.models import architectures
from raed_ros.models import make_representation, TrainingConfig
import torch

# Small, but with every fast-path piece: convolutions, and a stride-1 one-filter output
# layer wide enough for the GEMM form (1 -> 5 -> 36 -> 40).
WIDE_OUTPUT = architectures.Architecture(
    controller_dim=4,
    ae_encoder=((8, 8, 4), (2, 9, 1)),
    ae_decoder=((16, 5, 1), (16, 8, 7), (1, 5, 1)),
    raed_encoder=(16, 2),
    raed_decoder=((16, 5, 1), (16, 8, 7), (1, 5, 1)))
BASE = TrainingConfig(device='cpu', batch_size=16, learning_rate=3e-3, max_epochs=4,
                      early_stopping=False, threads=1, fast_path=False)
# Tolerances of the per-epoch training loss, relative to float32 default layout.
FLOAT32_TOLERANCE = 1e-4     # same arithmetic, other summation order
BFLOAT16_TOLERANCE = 5e-3    # bfloat16 forward (8-bit mantissa); measured <= 2e-4 here


def toy(n=64, seed=0):
    """Return controllers and images of a disc whose place is the controller."""
    rng = np.random.default_rng(seed)
    controllers = rng.random((n, 4), dtype=np.float32)
    yy, xx = np.mgrid[0:40, 0:40]
    images = [np.hypot(xx - 8 - 24 * a[0], yy - 8 - 24 * a[1]) < 6 for a in controllers]
    return controllers, np.stack(images).astype(np.float32)


def curves(method, **changes):
    """Return the training-loss curve and the BDs of one fit."""
    controllers, images = toy()
    rep = make_representation(method, 'air_hockey', dataclasses.replace(BASE, **changes),
                              seed=4, architecture=WIDE_OUTPUT)
    report = rep.fit(controllers, images)
    return np.array(report.train_losses), rep.encode(controllers, images), report.dtype


def test_gemm_output_layer_matches_the_transposed_convolution():
    torch.manual_seed(0)
    layer = torch.nn.ConvTranspose2d(40, 1, 6)
    x = torch.randn(3, 40, 35, 35, requires_grad=True)
    expected = layer(x)
    got = architectures.single_channel_transposed_conv(x, layer)
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-4)
    grads = torch.autograd.grad(expected.square().sum(), [x, layer.weight])
    fast = torch.autograd.grad(got.square().sum(), [x, layer.weight])
    for a, b in zip(grads, fast):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize('method', ['ae', 'raed'])
def test_float32_fast_path_follows_the_plain_loss_curve(method):
    plain, plain_bds, dtype = curves(method)
    fast, fast_bds, fast_dtype = curves(method, fast_path=True, fast_dtype='float32')
    assert dtype == fast_dtype == 'float32'
    assert plain[-1] < 0.8 * plain[0]      # it learned something to compare
    np.testing.assert_allclose(fast, plain, rtol=FLOAT32_TOLERANCE)
    np.testing.assert_allclose(fast_bds, plain_bds, rtol=1e-2, atol=1e-3)


def test_bfloat16_fast_path_follows_the_plain_loss_curve():
    plain, _, _ = curves('raed', max_epochs=3)
    fast, _, dtype = curves('raed', max_epochs=3, fast_path=True, fast_dtype='bfloat16')
    assert dtype == 'bfloat16'
    np.testing.assert_allclose(fast, plain, rtol=BFLOAT16_TOLERANCE)


@pytest.mark.parametrize('method', ['ae', 'raed', 'raed-kl'])
def test_a_batch_trained_in_parts_follows_the_whole_batch(method):
    # The gradient of a batch is summed over its parts: the same training up to rounding.
    whole, whole_bds, _ = curves(method, fast_path=True, fast_dtype='float32')
    parts, parts_bds, _ = curves(method, fast_path=True, fast_dtype='float32', micro_batch=5)
    assert whole[-1] < 0.8 * whole[0]
    if method == 'raed-kl':   # its latent noise is drawn per part: another stream of draws
        assert parts[-1] < 0.8 * parts[0]
        np.testing.assert_allclose(parts, whole, rtol=0.1)
        return
    np.testing.assert_allclose(parts, whole, rtol=FLOAT32_TOLERANCE)
    np.testing.assert_allclose(parts_bds, whole_bds, rtol=1e-2, atol=1e-3)


def test_the_fast_path_splits_only_batches_wider_than_the_cache():
    from raed_ros.models import training
    assert training.micro_batch_size(256, 8192) == 256                  # Table 2's AE
    assert training.micro_batch_size(256, 49_000) == 256                # Table 3's AE
    assert training.micro_batch_size(256, 196_000) == 64                # Table 2's RAED
    assert training.micro_batch_size(256, 294_000) == 32                # RAED-LARGE
    assert training.micro_batch_size(256, 10 ** 7) == training.MIN_PART
    assert training.micro_batch_size(8, 10 ** 7) == 8
    fast = make_representation('raed', 'object_arrangement', TrainingConfig(device='cpu'))
    plain = make_representation('raed', 'object_arrangement',
                                TrainingConfig(device='cpu', fast_path=False))
    given = make_representation('raed', 'object_arrangement',
                                TrainingConfig(device='cpu', micro_batch=100))
    assert (fast.micro_batch, plain.micro_batch, given.micro_batch) == (64, 256, 100)
    assert make_representation('ae', 'air_hockey', TrainingConfig(device='cpu')).micro_batch \
        == 256
    with pytest.raises(ValueError, match='training.micro_batch'):
        TrainingConfig(micro_batch=0)
