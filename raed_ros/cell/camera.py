"""
The overhead camera: 40 x 40 images of the objects, never of the arm (Sec. 4.1, 4.2).

Image convention: ``image[row, col]``, row 0 is the table's top edge (y = 5) and
column 0 its left edge (x = 0); a pixel is 5 / 40 = 0.125 table units wide and
its value is the share of it covered by an object, anti-aliased over one pixel
(``clip((radius - distance) / pixel + 0.5, 0, 1)`` at the pixel centre), so
sub-pixel positions stay visible. A long exposure is the per-pixel maximum over
every physics step, so a trajectory reads as a band as wide as the puck.
"""

import numpy as np

from raed_ros import paper

SIZE = paper.OBSERVATION_SHAPE[0]
PIXEL = paper.TABLE_SIZE[0] / SIZE
# A path is thinned to points this far apart (table units, half a pixel)
# before drawing: the union of discs 0.0625 apart lies within 0.016 pixel of the
# swept band at its edge, while drawing every 100 Hz step would cost ~4x more.
EXPOSURE_SPACING = PIXEL / 2
# A disc reaches radius + half a pixel (2.5 pixels): pixel j can be lit only if
# |j + 0.5 - u| < 2.5 for the centre u in pixels, i.e. j = floor(u) - 2 .. floor(u) + 2.
_REACH = int(np.ceil(paper.OBJECT_RADIUS / PIXEL + 0.5)) - 1
_OFFSETS = np.arange(-_REACH, _REACH + 1)


def _thin(path):
    """Keep the points of a (M, 2) path where it has moved EXPOSURE_SPACING further."""
    if len(path) <= 2:
        return path
    steps = np.hypot(*np.diff(path, axis=0).T)
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    bins = np.floor(travelled / EXPOSURE_SPACING)
    keep = np.concatenate([[True], bins[1:] != bins[:-1]])
    keep[-1] = True
    return path[keep]


def draw_discs(points, image=None):
    """
    Draw object discs centred at ``points`` (K, 2) into a (40, 40) float32 image.

    Pixels take the maximum over discs, so overlapping discs never exceed 1.
    """
    if image is None:
        image = np.zeros((SIZE, SIZE), dtype=np.float32)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not len(points):
        return image
    x, y = points[:, 0], points[:, 1]
    top = paper.TABLE_SIZE[1]
    cols = np.floor(x / PIXEL).astype(np.int64)[:, None, None] + _OFFSETS[None, None, :]
    rows = np.floor((top - y) / PIXEL).astype(np.int64)[:, None, None] + _OFFSETS[None, :, None]
    centre_x = (cols + 0.5) * PIXEL
    centre_y = top - (rows + 0.5) * PIXEL
    distance = np.hypot(centre_x - x[:, None, None], centre_y - y[:, None, None])
    value = np.clip((paper.OBJECT_RADIUS - distance) / PIXEL + 0.5, 0.0, 1.0)
    inside = (rows >= 0) & (rows < SIZE) & (cols >= 0) & (cols < SIZE) & (value > 0)
    flat = image.reshape(-1)
    np.maximum.at(flat, (rows * SIZE + cols)[inside], value[inside].astype(np.float32))
    return image


def snapshot(positions):
    """Return the image of objects at ``positions`` (K, 2): object arrangement's observation."""
    return draw_discs(positions)


def long_exposure(paths):
    """Return the long-exposure image of every puck's path, a list of (M, 2) arrays."""
    image = np.zeros((SIZE, SIZE), dtype=np.float32)
    for path in paths:
        draw_discs(_thin(np.asarray(path, dtype=np.float64)), image)
    return image
