"""
The overhead camera: 40 x 40 images of the objects, never of the arm (Sec. 4.1, 4.2).

Image convention: ``image[row, col]``, row 0 is the table's top edge (y = 5) and
column 0 its left edge (x = 0); a pixel is 5 / 40 = 0.125 table units wide and
its value is how much of it an object covers, anti-aliased over one pixel
(``clip((radius - distance) / pixel + 0.5, 0, 1)`` at the pixel centre), so
sub-pixel positions stay visible. A long exposure is the per-pixel maximum over
the whole path of every puck, so a trajectory reads as a band as wide as the puck.
"""

import math

import numpy as np

from raed_ros import paper
from raed_ros.cell import native

SIZE = paper.OBSERVATION_SHAPE[0]
PIXEL = paper.TABLE_SIZE[0] / SIZE
# A path is thinned to points this far apart (table units, half a pixel)
# before drawing: the union of discs 0.0625 apart lies within 0.016 pixel of
# the swept band at its edge, and drawing every 100 Hz step costs ~4x more.
EXPOSURE_SPACING = PIXEL / 2
# Disc centres are snapped to 1/64 pixel so that each disc is a precomputed
# stamp: values change by at most 1/128 (a 1/128-pixel shift), far below what a
# 40 x 40 observation resolves, and drawing costs a table lookup.
PHASES = 64
# A disc reaches radius + half a pixel (2.5 pixels): pixel j can be lit only if
# |j + 0.5 - u| < 2.5 for the centre u in pixels, i.e. j = floor(u) - 2 .. floor(u) + 2.
REACH = int(np.ceil(paper.OBJECT_RADIUS / PIXEL + 0.5)) - 1
# Padding so that stamps near the walls need no bounds checks.
_PAD = REACH + 1
_PADDED = SIZE + 2 * _PAD


def _stamps():
    offsets = np.arange(-REACH, REACH + 1)
    phase = (np.arange(PHASES) + 0.5) / PHASES
    # dx[qu, dj] = pixel centre minus disc centre, in pixels.
    dx = offsets[None, :] + 0.5 - phase[:, None]
    distance = np.hypot(dx[:, None, None, :], dx[None, :, :, None]) * PIXEL  # [qu, qv, dr, dj]
    values = np.clip((paper.OBJECT_RADIUS - distance) / PIXEL + 0.5, 0.0, 1.0)
    stamps = values.astype(np.float32).reshape(PHASES * PHASES, -1)
    flat_offsets = (offsets[:, None] * _PADDED + offsets[None, :]).reshape(-1)
    return stamps, flat_offsets


_STAMPS, _FLAT_OFFSETS = _stamps()
_STAMPS_2D = _STAMPS.reshape(-1, 2 * REACH + 1, 2 * REACH + 1)


def _thin(path):
    """Keep the points of a (M, 2) path where it has moved EXPOSURE_SPACING further."""
    module = native.load()
    if module is not None:
        path = np.ascontiguousarray(path)
        keep = np.empty(len(path), dtype=np.intc)
        count = module.lib.raed_thin(module.ffi.from_buffer('double[]', path), len(path),
                                     EXPOSURE_SPACING, module.ffi.from_buffer('int[]', keep))
        return path[keep[:count]]
    return _thin_numpy(path)


def _thin_numpy(path):
    """Thin a path like the compiled raed_thin (raed_ros.cell.native), in numpy."""
    if len(path) < 3 or (path == path[0]).all():   # an untouched puck: one point
        return path[:1]
    delta = path[1:] - path[:-1]
    travelled = np.cumsum(np.hypot(delta[:, 0], delta[:, 1]))   # up to points 1 .. M-1
    bins = np.floor(travelled / EXPOSURE_SPACING)
    keep = np.empty(len(path), dtype=bool)
    keep[0] = True
    keep[1] = bins[0] != 0.0
    np.not_equal(bins[1:], bins[:-1], out=keep[2:])
    keep[-1] = True
    return path[keep]


def _draw_few(padded, points):
    """Stamp a few discs one by one: for 1-4 points, scalar maths beats numpy's overhead."""
    image = padded.reshape(_PADDED, _PADDED)
    for x, y in points.tolist():
        u = min(max(x / PIXEL, -1.0), SIZE)
        v = min(max((paper.TABLE_SIZE[1] - y) / PIXEL, -1.0), SIZE)
        col, row = math.floor(u), math.floor(v)
        phase = int((u - col) * PHASES) * PHASES + int((v - row) * PHASES)
        top, left = row + _PAD - REACH, col + _PAD - REACH
        window = image[top:top + 2 * REACH + 1, left:left + 2 * REACH + 1]
        np.maximum(window, _STAMPS_2D[phase], out=window)


def _draw(padded, points):
    """Stamp discs centred at ``points`` (K, 2) into a padded flat image (max blend)."""
    if len(points) <= 4:
        _draw_few(padded, points)
        return
    # The same arithmetic as _draw_few, vectorised, in few flat numpy calls.
    u = np.minimum(np.maximum(points[:, 0] / PIXEL, -1.0), SIZE)
    v = np.minimum(np.maximum((paper.TABLE_SIZE[1] - points[:, 1]) / PIXEL, -1.0), SIZE)
    col, row = np.floor(u), np.floor(v)
    phase = ((u - col) * PHASES).astype(np.intp) * PHASES + ((v - row) * PHASES).astype(np.intp)
    base = (row.astype(np.intp) + _PAD) * _PADDED + col.astype(np.intp) + _PAD
    index = (base[:, None] + _FLAT_OFFSETS[None, :]).ravel()
    np.maximum.at(padded, index, _STAMPS[phase].ravel())


def _image(padded):
    image = padded.reshape(_PADDED, _PADDED)[_PAD:_PAD + SIZE, _PAD:_PAD + SIZE]
    return np.ascontiguousarray(image)


def snapshot(positions):
    """Return the image of objects at ``positions`` (K, 2): object arrangement's observation."""
    padded = np.zeros(_PADDED * _PADDED, dtype=np.float32)
    _draw(padded, np.asarray(positions, dtype=np.float64).reshape(-1, 2))
    return _image(padded)


def long_exposure(paths):
    """Return the long-exposure image of every puck's path, a list of (M, 2) arrays."""
    padded = np.zeros(_PADDED * _PADDED, dtype=np.float32)
    for path in paths:
        _draw(padded, _thin(np.asarray(path, dtype=np.float64)))
    return _image(padded)
