"""
One camera frame -> the table seen from straight above: observation and object centroids.

The table is a plane, so four table corners in pixels fix the homography from
the camera image to the table (OpenCV ``getPerspectiveTransform``). A frame is
warped onto a fine grid of the table (``FINE`` x the 40 x 40 observation, nearest
neighbour so colours stay unmixed), converted to HSV and segmented with the
objects' colour ranges: the arm, the table and its edges fall outside every
range and vanish. The fine mask, averaged down to 40 x 40 (``INTER_AREA``), is
the share of each observation pixel an object covers, which is what the
simulator's anti-aliased camera draws (:mod:`raed_ros.cell.camera`).

Colour ranges are HSV boxes in OpenCV's scale (H 0-179, S and V 0-255), given
flat as ``[h_lo, s_lo, v_lo, h_hi, s_hi, v_hi, ...]`` (six numbers per box, ROS
parameters cannot nest lists). A hue range that wraps past 179 (red) is two boxes.
"""

import cv2
import numpy as np

from raed_ros import paper

SIZE = paper.OBSERVATION_SHAPE[0]
FINE = 6                                   # fine-grid pixels per observation pixel
_INDEX = np.arange(SIZE * FINE, dtype=np.float64)
# The stand-in cell's colours (raed_ros.cell.stand_in_camera.COLOURS) as HSV boxes.
DEFAULT_OBJECT_HSV = (5, 120, 80, 25, 255, 255,        # orange: object 0 / the puck
                      45, 120, 80, 75, 255, 255,       # green: object 1
                      0, 120, 80, 4, 255, 255,         # red (random puck), both ends of hue
                      170, 120, 80, 179, 255, 255)
# One box per object of interest, in index order (camera ground truth tracks these alone).
DEFAULT_INTEREST_HSV = {'object_arrangement': (5, 120, 80, 25, 255, 255,
                                               45, 120, 80, 75, 255, 255),
                        'air_hockey': (5, 120, 80, 25, 255, 255)}


def hsv_boxes(values, field):
    """Return flat HSV numbers as (low, high) uint8 triples; ValueError naming ``field``."""
    values = [float(v) for v in values]
    if not values or len(values) % 6:
        raise ValueError(f'{field}: expected 6 numbers per HSV box (h, s, v low then high), '
                         f'got {len(values)}')
    boxes = []
    for index in range(0, len(values), 6):
        low, high = values[index:index + 3], values[index + 3:index + 6]
        limits = (179, 255, 255)
        if any(not 0 <= v <= m for v, m in zip(low + high, limits + limits)) \
                or any(lo > hi for lo, hi in zip(low, high)):
            raise ValueError(f'{field}[{index // 6}]: HSV box {low} .. {high} outside '
                             'H 0-179, S/V 0-255 or low > high')
        boxes.append((np.array(low, dtype=np.uint8), np.array(high, dtype=np.uint8)))
    return boxes


def table_corners(values, field='table_corners_px'):
    """Return 8 numbers as the (4, 2) pixels of table corners (0, 0), (5, 0), (5, 5), (0, 5)."""
    corners = np.asarray([float(v) for v in values], dtype=np.float64)
    if corners.shape != (8,) or not np.isfinite(corners).all():
        raise ValueError(f'{field}: expected 8 finite numbers (x, y of the table corners '
                         f'(0, 0), (5, 0), (5, 5), (0, 5)), got {list(values)}')
    corners = corners.reshape(4, 2)
    if abs(cv2.contourArea(corners.astype(np.float32))) < 16.0:
        raise ValueError(f'{field}: the corners enclose (almost) no area: {corners.tolist()}')
    return corners


class TableView:
    """The homography of one camera setup and the colour segmentation of its frames."""

    def __init__(self, corners_px, image_size, object_hsv, interest_hsv=()):
        """``corners_px``: (4, 2) pixels of the table corners in an image of ``image_size``."""
        self.corners = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
        self.image_size = tuple(int(v) for v in image_size)    # (width, height)
        self.object_boxes = list(object_hsv)
        self.interest_boxes = list(interest_hsv)
        fine = SIZE * FINE
        # Table corners on the fine grid, row 0 the table's top edge. OpenCV puts
        # pixel centres at whole coordinates, so the table's edges lie half a pixel out.
        low, high = -0.5, fine - 0.5
        target = np.float32([(low, high), (high, high), (high, low), (low, low)])
        self.homography = cv2.getPerspectiveTransform(self.corners.astype(np.float32), target)

    def for_size(self, width, height):
        """Return this view for frames of another size (the corners scaled with the image)."""
        scale = np.array([width / self.image_size[0], height / self.image_size[1]])
        return TableView(self.corners * scale, (width, height), self.object_boxes,
                         self.interest_boxes)

    def for_intrinsics(self, k_calibrated, k_now, width, height):
        """
        Return this view for the same camera pose with other intrinsics (another mode).

        A driver mode of another size or aspect (a 16:9 crop of a 4:3 sensor)
        changes the camera matrix K, not where the table is: a pixel moves by
        ``K_now K_calibrated^-1``. ``k_*``: 9 numbers, row major (camera_info's k).
        """
        k_from = np.asarray(k_calibrated, dtype=np.float64).reshape(3, 3)
        k_to = np.asarray(k_now, dtype=np.float64).reshape(3, 3)
        points = np.c_[self.corners, np.ones(4)] @ (k_to @ np.linalg.inv(k_from)).T
        return TableView(points[:, :2] / points[:, 2:], (width, height), self.object_boxes,
                         self.interest_boxes)

    def inside(self, width=None, height=None):
        """Return True when every table corner lies inside the frame (this view's size)."""
        width, height = (width, height) if width else self.image_size
        return bool(((self.corners >= -0.5) & (self.corners <= [width - 0.5, height - 0.5]))
                    .all())

    def top_view(self, rgb):
        """Return the frame warped onto the fine table grid, as HSV."""
        fine = SIZE * FINE
        warped = cv2.warpPerspective(rgb, self.homography, (fine, fine), flags=cv2.INTER_NEAREST,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return cv2.cvtColor(warped, cv2.COLOR_RGB2HSV)

    @staticmethod
    def _mask(hsv, boxes):
        mask = np.zeros(hsv.shape[:2], dtype=np.uint8)
        for low, high in boxes:
            mask |= cv2.inRange(hsv, low, high)
        return mask

    def observation(self, hsv):
        """Return the 40 x 40 float32 observation in [0, 1] of a top view: object coverage."""
        mask = self._mask(hsv, self.object_boxes).astype(np.float32) * (1.0 / 255.0)
        return cv2.resize(mask, (SIZE, SIZE), interpolation=cv2.INTER_AREA)

    def centroids(self, hsv):
        """Return (n_interest, 2) table positions of each object of interest (NaN: not seen)."""
        out = np.full((len(self.interest_boxes), 2), np.nan)
        pixel = paper.TABLE_SIZE[0] / (SIZE * FINE)
        for index, box in enumerate(self.interest_boxes):
            # The mask's column and row sums give its centroid (5x cheaper than cv2.moments).
            mask = self._mask(hsv, [box])
            cols = cv2.reduce(mask, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
            total = float(cols.sum())
            if total > 0:
                rows = cv2.reduce(mask, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel()
                col = float(cols @ _INDEX[:len(cols)]) / total
                row = float(rows @ _INDEX[:len(rows)]) / total
                out[index] = ((col + 0.5) * pixel, paper.TABLE_SIZE[1] - (row + 0.5) * pixel)
        return out
