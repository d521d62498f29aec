"""
``raed calibrate``: the table corners episode_bridge_node needs, from a camera frame.

Three ways:

* ``--stand-in``: a frame of the live stand-in camera (its default pose or
  ``--width/--height``); the corners found are checked against the camera's true ones;
* ``--image FRAME.png``: a saved frame of a real camera;
* ``--points "x,y x,y x,y x,y"``: corners clicked by hand in an image viewer.

The table is found as the largest region of the table's colour (``--table-hsv``,
an HSV box; default: the stand-in's light grey), its outline reduced to four
corners (OpenCV ``approxPolyDP``) and refined to sub-pixel (``cornerSubPix``).
Corners are ordered (0, 0), (5, 0), (5, 5), (0, 5) in table units, assuming the
camera looks at the table from its y = 0 side: the two lowest in the image are
the near edge, left first. Prints the YAML lines for the bridge's parameters.
"""

import sys

import cv2
import numpy as np

from raed_ros.bridge import table

DEFAULT_TABLE_HSV = (0, 0, 150, 179, 40, 255)   # light grey, unsaturated


def add_arguments(parser):
    """Register the options of ``raed calibrate``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--stand-in', action='store_true', help="the stand-in camera's frame")
    source.add_argument('--image', help='a saved camera frame (PNG / JPEG)')
    source.add_argument('--points', help='four corners clicked by hand: "x,y x,y x,y x,y" '
                        'for table corners (0, 0), (5, 0), (5, 5), (0, 5)')
    parser.add_argument('--width', type=int, default=640, help='stand-in image width')
    parser.add_argument('--height', type=int, default=480, help='stand-in image height')
    parser.add_argument('--size', help='image size of --points, "WIDTHxHEIGHT"')
    parser.add_argument('--table-hsv', default=','.join(map(str, DEFAULT_TABLE_HSV)),
                        help='HSV box of the table colour: h,s,v low then high')


def order_corners(points):
    """Order four image points as table corners (0, 0), (5, 0), (5, 5), (0, 5)."""
    points = np.asarray(points, dtype=np.float64).reshape(4, 2)
    by_row = points[np.argsort(points[:, 1])]
    far, near = by_row[:2], by_row[2:]              # image y grows towards the camera
    near = near[np.argsort(near[:, 0])]
    far = far[np.argsort(far[:, 0])]
    return np.array([near[0], near[1], far[1], far[0]])


def find_corners(rgb, table_hsv=DEFAULT_TABLE_HSV):
    """Return the (4, 2) table corners found in an RGB frame, or raise ValueError."""
    (low, high), = table.hsv_boxes(table_hsv, 'table_hsv')
    mask = cv2.inRange(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV), low, high)
    # Objects and the arm on the table punch holes into it: close them.
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((15, 15), np.uint8))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        raise ValueError('no region of the table colour in the frame (check --table-hsv)')
    outline = max(contours, key=cv2.contourArea)
    polygon = cv2.approxPolyDP(outline, 0.02 * cv2.arcLength(outline, True), True)
    if len(polygon) != 4:
        raise ValueError(f'the table outline has {len(polygon)} corners, not 4 '
                         '(is the whole table in view, and nothing else of its colour?)')
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    corners = polygon.reshape(4, 1, 2).astype(np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.01)
    corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
    return order_corners(corners.reshape(4, 2))


def _parse_points(text):
    try:
        values = [float(v) for pair in text.split() for v in pair.split(',')]
    except ValueError:
        raise ValueError(f'--points {text!r}: expected "x,y x,y x,y x,y"') from None
    return table.table_corners(values, '--points')


def _stand_in_frame(width, height):
    from raed_ros.cell import live, stand_in_camera
    camera = stand_in_camera.CameraModel(width=width, height=height)
    cell = live.LiveCell('object_arrangement')
    rgb = stand_in_camera.render(camera, *cell.scene(), 2)
    cell.close()
    return rgb, camera


def main(args):
    """Find or take the corners; print the bridge's parameters."""
    truth = None
    try:
        table_hsv = [float(v) for v in args.table_hsv.split(',')]
        if args.points:
            corners = _parse_points(args.points)
            if not args.size:
                raise ValueError('--points needs --size WIDTHxHEIGHT (the image it was taken in)')
            width, height = (int(v) for v in args.size.lower().split('x'))
        else:
            if args.stand_in:
                rgb, camera = _stand_in_frame(args.width, args.height)
                truth = camera.table_corners()
            else:
                bgr = cv2.imread(args.image, cv2.IMREAD_COLOR)
                if bgr is None:
                    raise ValueError(f'--image {args.image}: not a readable image')
                rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            height, width = rgb.shape[:2]
            corners = find_corners(rgb, table_hsv)
    except ValueError as error:
        print(f'raed calibrate: {error}', file=sys.stderr)
        return 2
    flat = ', '.join(f'{v:.2f}' for v in corners.reshape(-1))
    print('episode_bridge_node:\n  ros__parameters:')
    print(f'    table_corners_px: [{flat}]')
    print(f'    corners_image_size: [{width}, {height}]')
    if truth is not None:
        error = float(np.abs(corners - truth).max())
        print(f'# largest corner error against the stand-in camera: {error:.3f} px')
    return 0
