"""
The pieces of Table 4's training that do not depend on a network.

The losses (Eq. 1, Eq. 2 and the penalties of Sec. 3), the split into training
and validation samples, the early stopping rule and the report of one fit.
"""

import contextlib
import dataclasses
import math

import numpy as np
import torch


@dataclasses.dataclass
class TrainReport:
    """What one call of ``Representation.fit`` did."""

    epochs: int                 # epochs run
    train_loss: float           # last epoch's mean training loss (C + P per sample)
    val_loss: float             # last epoch's mean validation error C; nan without validation
    stopped_early: bool         # True when Table 4's criterion ended training
    seconds: float              # wall time of the fit
    n_train: int = 0
    n_val: int = 0
    train_losses: tuple = ()    # per epoch
    val_losses: tuple = ()      # per epoch
    device: str = 'cpu'
    dtype: str = 'float32'      # the dtype the forward pass ran in (the fast path's choice)
    epoch_seconds: tuple = ()   # wall time of each epoch (training + validation)

    def to_dict(self):
        """Return the report as plain JSON-able values."""
        return dataclasses.asdict(self)


def reconstruction_error(prediction, target):
    """
    Return the per-sample squared norm of differences, ``||x - D(.)||_2^2``.

    Eq. 1 (AE) and Eq. 2 (RAED's C) sum over pixels; the batch loss is the mean of
    this over samples.
    """
    return (prediction.float() - target.float()).square().flatten(1).sum(1)


def kl_penalty(mean, log_variance):
    """Return KL(N(mean, exp(log_variance)) || N(0, I)) per sample (RAED-KLPENALTY)."""
    mean, log_variance = mean.float(), log_variance.float()
    return 0.5 * (mean.square() + log_variance.exp() - log_variance - 1.0).sum(1)


def linear_penalty(z):
    """Return ``P_linear = ||z||_2^2`` per sample (RAED-LINPENALTY, Sec. 3)."""
    return z.float().square().sum(1)


def split_indices(n_samples, validation_fraction, max_samples, rng):
    """
    Return ``(train, validation)`` index arrays drawn with ``rng``.

    A random subset of ``max_samples`` is used first when a cap is set. The
    validation set has ``round(fraction * n)`` samples, at least one when the
    fraction is positive, and never all of them.
    """
    order = rng.permutation(n_samples)
    if max_samples is not None and n_samples > max_samples:
        order = order[:max_samples]
    n_val = 0
    if validation_fraction > 0:
        n_val = min(max(1, round(validation_fraction * len(order))), len(order) - 1)
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def should_stop(train_losses, val_losses, window):
    """
    Table 4's early stopping criterion, after the latest epoch.

    Stop when the latest validation error is larger than the running mean of the
    validation errors over the last ``window`` epochs (the latest included) AND the
    latest training loss is smaller than the one of the first epoch of this fit.
    Needs ``window`` validation errors, so training runs at least ``window`` epochs.
    """
    if len(val_losses) < window or not train_losses:
        return False
    recent = val_losses[-window:]
    if any(math.isnan(v) for v in recent):
        return False
    running_mean = sum(recent) / window
    return val_losses[-1] > running_mean and train_losses[-1] < train_losses[0]


# A batch is split into parts when its widest layer output (float32, forward and gradient)
# would be more than SPLIT_ABOVE_BYTES, into parts of at most PART_BYTES. Measured with
# raed bench train on a 2-core AMD EPYC (AVX2): Table 2's RAED, whose 40 x 35 x 35 layer is
# 50 MB at batch 256, trains an epoch in 7.8 s in parts of 64 against 11.2 s whole (Table
# 3's RAED-LARGE, 60 channels: 20-23 s in parts of 32 against 26-32 s); the AEs, 2-12 MB,
# lose (parts of 64: 2.4 -> 2.8 s, Table 2), their small layers cost per call, not per byte.
SPLIT_ABOVE_BYTES = 32 * 2 ** 20
PART_BYTES = 16 * 2 ** 20
MIN_PART = 16


def micro_batch_size(batch_size, widest_output_bytes):
    """
    Return the samples per forward / backward part of a batch (the fast path's choice).

    Every layer output of a part is then read back (its activation, its gradient)
    while it is still in the CPU's cache, instead of from memory: a 256-sample
    batch of the RAED decoders is several times the cache. The result depends on
    the network only, never on timing, so a seed gives the same training.
    """
    if batch_size * widest_output_bytes <= SPLIT_ABOVE_BYTES:
        return batch_size
    part = MIN_PART
    while part * 2 * widest_output_bytes <= PART_BYTES and part * 2 < batch_size:
        part *= 2
    return min(part, batch_size)


def batches(indices, batch_size):
    """Yield consecutive slices of ``indices`` of ``batch_size`` (the last may be short)."""
    for start in range(0, len(indices), batch_size):
        yield indices[start:start + batch_size]


def seed_from(rng):
    """Draw a torch seed from a numpy Generator, so one seed drives every RNG."""
    return int(rng.integers(0, 2 ** 63 - 1))


@contextlib.contextmanager
def seeded_torch(seed):
    """Seed torch's global CPU RNG (layer initialisation) without leaking the change."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield
