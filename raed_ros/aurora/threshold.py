"""
The distance threshold L that decides novelty, and how it steers the size.

The paper says only that L "is initialised ... using the BDs of the initial set
of controllers" and then "updated ... to steer the size of the collection
towards the target size" (Sec. 3). We follow the lab's own AURORA code (issue 4):
L starts at half the side of the cell a target-sized collection would give each
member inside the BDs' bounding box, and then grows when the collection is too
big and shrinks when it is too small, by a small multiplicative step.
"""

import numpy as np

# When all initial BDs coincide along some principal axis the box has no volume;
# that axis then contributes this fraction of the largest extent (or 1 when every
# BD is identical) so that L stays positive and the control loop can act.
DEGENERATE_EXTENT_FRACTION = 1e-3


def principal_box_volume(bds):
    """
    Return the volume of the BDs' bounding box after rotating onto principal axes.

    Rotating first makes the volume independent of how the learned latent space
    happens to be oriented, so a diagonal cloud does not count its empty corners.
    """
    bds = np.asarray(bds, dtype=np.float64)
    centred = bds - bds.mean(axis=0)
    if len(bds) > 1:
        # Right singular vectors are the principal axes of the centred cloud.
        _, _, axes = np.linalg.svd(centred, full_matrices=False)
        rotated = centred @ axes.T
    else:
        rotated = centred
    extents = rotated.max(axis=0) - rotated.min(axis=0) if len(bds) else np.zeros(bds.shape[1])
    largest = float(extents.max()) if extents.size else 0.0
    floor = largest * DEGENERATE_EXTENT_FRACTION if largest > 0.0 else 1.0
    extents = np.where(extents > 0.0, extents, floor)
    # Pad missing dimensions (fewer BDs than dimensions) with the floor as well.
    extents = np.concatenate([extents, np.full(bds.shape[1] - len(extents), floor)])
    return float(np.prod(extents))


def initial_threshold(bds, target_size, factor):
    """Return l = factor * (V / N_target) ** (1 / d) for the initial BDs."""
    bds = np.asarray(bds, dtype=np.float64)
    dims = bds.shape[1]
    return float(factor * (principal_box_volume(bds) / target_size) ** (1.0 / dims))


def bd_spread(bds):
    """
    Return the geometric mean of the BD cloud's principal standard deviations.

    ``det(cov) ** (1 / 2d)``: one length that scales with the cloud, unlike the
    bounding box not set by its two most extreme members. 0.0 when the cloud has
    fewer than two members or no volume.
    """
    bds = np.asarray(bds, dtype=np.float64)
    if len(bds) < 2 or not np.isfinite(bds).all():
        return 0.0
    covariance = np.atleast_2d(np.cov(bds, rowvar=False, ddof=0))
    sign, log_det = np.linalg.slogdet(covariance)
    if sign <= 0 or not np.isfinite(log_det):
        return 0.0
    return float(np.exp(log_det / (2.0 * bds.shape[1])))


def rescaled_threshold(threshold, old_bds, new_bds):
    """
    Return L scaled by ``bd_spread(new_bds) / bd_spread(old_bds)``.

    Used after a training re-encodes the collection (``aurora.l_rescale_on_training``).
    L is returned unchanged when either cloud has no spread to compare.
    """
    old, new = bd_spread(old_bds), bd_spread(new_bds)
    if old <= 0.0 or new <= 0.0:
        return float(threshold)
    return float(threshold * new / old)


def updated_threshold(threshold, size, target_size, alpha):
    """
    Return l * (1 + alpha (N - N_target)), the per-iteration size control.

    The factor is floored at a tenth so that a grossly oversized alpha can only
    shrink L tenfold per step and never flip its sign.
    """
    return float(threshold * max(0.1, 1.0 + alpha * (size - target_size)))
