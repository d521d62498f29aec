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
