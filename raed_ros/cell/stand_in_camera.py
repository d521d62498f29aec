"""
The stand-in cell's camera: a perspective view of the table, as a real camera would give.

A pinhole camera above and in front of the table looks down at its centre at a
slant, so the table appears as a trapezoid and the episode bridge's homography
has real work to do (a straight top view would make it a mere scaling). It draws
the floor, the table, its walls (edges), the arm and every object in distinct
colours (:data:`COLOURS`, RGB), each object as a flat disc on the table plane:
the plane-to-image homography is then exact for the objects, as it is for
flat markers on a real table.

Drawing uses OpenCV's polygon filling with sub-pixel vertices and no
anti-aliasing, so a pixel is either one colour or another and colour
segmentation sees crisp edges.
"""

import dataclasses
import functools
import math

import cv2
import numpy as np

from raed_ros import paper

# RGB colours of the stand-in scene; the bridge's default HSV ranges match them.
COLOURS = {
    'floor': (40, 40, 40),
    'table': (200, 200, 200),
    'wall': (90, 70, 50),
    'base': (20, 20, 20),
    'arm': (40, 70, 220),            # blue, hue ~ 112 in OpenCV's 0-179 scale
    'objects': ((255, 140, 0),       # object of interest 0 (the air-hockey puck): orange
                (0, 200, 0)),        # object of interest 1: green
    'random_puck': (230, 0, 40),     # the distraction's random puck: red
}
WALL_WIDTH = 0.15                    # table units drawn as wall around the table
CIRCLE_VERTICES = 64
SUBPIXEL_BITS = 4                    # fillPoly vertex precision: 1/16 pixel


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Pose and intrinsics of the stand-in camera (table units, pixels)."""

    width: int = 640
    height: int = 480
    # Camera centre: in front of the table (y < 0) and above it.
    position: tuple = (2.5, -2.6, 7.0)
    look_at: tuple = (2.5, 2.4, 0.0)
    # Horizontal field of view, degrees.
    fov_deg: float = 60.0

    def __post_init__(self):
        """Reject a camera that cannot image anything, naming the field."""
        if self.width < 16 or self.height < 16:
            raise ValueError(f'camera size: at least 16 x 16 pixels, got '
                             f'{self.width} x {self.height}')
        if not 1.0 < self.fov_deg < 170.0:
            raise ValueError(f'camera fov_deg: expected (1, 170), got {self.fov_deg}')

    @property
    def focal_px(self):
        """Focal length in pixels."""
        return 0.5 * self.width / math.tan(math.radians(self.fov_deg) / 2)

    def intrinsics(self):
        """Return the 3 x 3 camera matrix K (sensor_msgs/CameraInfo ``k``)."""
        f = self.focal_px
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2],
                         [0.0, 0.0, 1.0]])

    def rotation(self):
        """Return R (world -> camera): z along the view, x to the right, y down the image."""
        forward = np.subtract(self.look_at, self.position).astype(float)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, (0.0, 0.0, 1.0))
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        return np.stack([right, down, forward])

    @functools.cached_property
    def plane_to_image(self):
        """
        Return the 3 x 3 homography from the table plane (z = 0) to pixels: K [r1 r2 t].

        The ground truth of the bridge's calibration: its homography is the inverse.
        """
        rotation = self.rotation()
        translation = -rotation @ np.asarray(self.position, dtype=np.float64)
        return self.intrinsics() @ np.column_stack([rotation[:, 0], rotation[:, 1],
                                                    translation])

    def project(self, points):
        """Project (N, 2) table-plane points (z = 0) to (N, 2) pixel coordinates."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        pixels = np.column_stack([points, np.ones(len(points))]) @ self.plane_to_image.T
        if (pixels[:, 2] <= 0).any():
            raise ValueError('camera: a table point lies behind the camera')
        return pixels[:, :2] / pixels[:, 2:3]

    def table_corners(self):
        """Return the pixels of table corners (0, 0), (5, 0), (5, 5), (0, 5), in that order."""
        width, height = paper.TABLE_SIZE
        return self.project([(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)])


def _fill(image, camera, polygon, colour):
    pixels = camera.project(polygon) * (1 << SUBPIXEL_BITS)
    cv2.fillPoly(image, [np.round(pixels).astype(np.int32)], colour, lineType=cv2.LINE_8,
                 shift=SUBPIXEL_BITS)


def _box(x, y, half_w, half_h, angle=0.0):
    c, s = math.cos(angle), math.sin(angle)
    corners = [(-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)]
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in corners]


_ANGLES = np.linspace(0, 2 * np.pi, CIRCLE_VERTICES, endpoint=False)
_UNIT_CIRCLE = np.column_stack([np.cos(_ANGLES), np.sin(_ANGLES)])


@functools.lru_cache(maxsize=4)
def _background(camera):
    """Floor, walls, table and the arm's base: what never moves, drawn once per camera."""
    image = np.empty((camera.height, camera.width, 3), dtype=np.uint8)
    image[:] = COLOURS['floor']
    width, height = paper.TABLE_SIZE
    w = WALL_WIDTH
    _fill(image, camera, [(-w, -w), (width + w, -w), (width + w, height + w), (-w, height + w)],
          COLOURS['wall'])
    _fill(image, camera, [(0, 0), (width, 0), (width, height), (0, height)], COLOURS['table'])
    base_x, base_y = paper.ARM_BASE_POSITION
    _fill(image, camera, _box(base_x, base_y, *paper.ROBOT_BASE_HALF_SIZE), COLOURS['base'])
    return image


def render(camera, link_poses, object_positions, n_objects_of_interest):
    """
    Return an RGB (height, width, 3) uint8 frame of the scene.

    ``link_poses``: (x, y, angle) of each arm segment's centre;
    ``object_positions``: (K, 2), the objects of interest first, then a random puck.
    """
    image = _background(camera).copy()
    polygons = [np.array(_box(x, y, *paper.ARM_SEGMENT_HALF_SIZE, angle))
                for x, y, angle in link_poses]
    colours = [COLOURS['arm']] * len(polygons)
    for index, centre in enumerate(np.asarray(object_positions).reshape(-1, 2)):
        polygons.append(centre + paper.OBJECT_RADIUS * _UNIT_CIRCLE)
        colours.append(COLOURS['objects'][index] if index < n_objects_of_interest
                       else COLOURS['random_puck'])
    # One projection for every vertex of the frame, then one fill per shape.
    pixels = np.round(camera.project(np.concatenate(polygons)) * (1 << SUBPIXEL_BITS))
    pixels = pixels.astype(np.int32)
    start = 0
    for polygon, colour in zip(polygons, colours):
        cv2.fillPoly(image, [pixels[start:start + len(polygon)]], colour, lineType=cv2.LINE_8,
                     shift=SUBPIXEL_BITS)
        start += len(polygon)
    return image
