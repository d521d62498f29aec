"""
Messages <-> numpy: the graph's message contract in one module.

Every episode message carries its episode id in ``header.stamp`` (see
:func:`episode_stamp`), so a command, its distraction, its observation and its
ground truth are matched exactly, whatever order they arrive in. Decoders raise
``ValueError`` with the reason; nodes log it and drop the message.
docs/INTERFACES.md describes the same contract for client writers.
"""

import array
import json
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
import numpy as np
from raed_ros import paper
from sensor_msgs.msg import Image, JointState, PointCloud2, PointField
from visualization_msgs.msg import Marker, MarkerArray

NANOSECONDS = 1_000_000_000
MAX_EPISODE_ID = (2 ** 31) * NANOSECONDS - 1   # builtin_interfaces/Time.sec is int32
OBSERVATION_ENCODINGS = ('32FC1', 'mono8')
_BYTES_PER_PIXEL = {'32FC1': 4, 'mono8': 1}
# Distractions ride on a DiagnosticArray whose single status has this name.
DISTRACTION_STATUS = 'distraction'
NO_DISTRACTION = 'none'


# --- episode id <-> header.stamp ------------------------------------------------

def episode_stamp(episode_id):
    """Return the stamp of an episode: ``episode_id`` nanoseconds after time zero."""
    episode_id = int(episode_id)
    if not 0 <= episode_id <= MAX_EPISODE_ID:
        raise ValueError(f'episode id {episode_id} outside [0, {MAX_EPISODE_ID}]')
    return Time(sec=episode_id // NANOSECONDS, nanosec=episode_id % NANOSECONDS)


def stamp_episode(stamp):
    """Return the episode id a stamp encodes (inverse of :func:`episode_stamp`)."""
    if stamp.sec < 0 or stamp.nanosec >= NANOSECONDS:
        raise ValueError(f'stamp {stamp.sec}.{stamp.nanosec:09d} encodes no episode id')
    return stamp.sec * NANOSECONDS + stamp.nanosec


# --- controller <-> sensor_msgs/JointState ---------------------------------------

def joint_names(controller_dim):
    """
    Return the JointState names for a controller of ``controller_dim`` values.

    Air hockey (4 values, Sec. 4.2): ``joint_1..joint_4``, the final angles.
    Object arrangement (8 values, Sec. 4.1): ``stage_1/joint_1..4`` are the
    angles reached at half time, ``stage_2/joint_1..4`` at the end.
    """
    joints = [f'joint_{i + 1}' for i in range(paper.NUM_JOINTS)]
    if controller_dim == paper.CONTROLLER_DIM_AIR_HOCKEY:
        return joints
    if controller_dim == paper.CONTROLLER_DIM_OBJECT_ARRANGEMENT:
        return [f'stage_{s}/{j}' for s in (1, 2) for j in joints]
    raise ValueError(f'controller_dim: expected 4 or 8, got {controller_dim}')


def controller_to_angles(controller):
    """Map controller values in [0, 1] (Table 1) to joint angles in [-pi, pi] radians."""
    return paper.JOINT_LIMIT * (2.0 * np.asarray(controller, dtype=np.float64) - 1.0)


def angles_to_controller(angles):
    """
    Invert :func:`controller_to_angles` exactly where an exact inverse exists.

    The closed-form inverse can be off by an ulp; stepping to the neighbour
    that maps back onto the same angle makes the simulator see bit-identical
    joint targets to those an in-process run computes from the controller.
    """
    angles = np.asarray(angles, dtype=np.float64)
    guess = np.clip((angles / paper.JOINT_LIMIT + 1.0) / 2.0, 0.0, 1.0)
    controller = guess.copy()
    for _ in range(8):
        mapped = controller_to_angles(controller)
        if np.array_equal(mapped, angles):
            return controller
        step = np.where(mapped < angles, np.inf, -np.inf)
        controller = np.where(mapped == angles, controller, np.nextafter(controller, step))
    exact = controller_to_angles(controller) == angles
    return np.where(exact, controller, guess)


def controller_to_joint_state(controller, episode_id):
    """Encode one controller as the JointState command of episode ``episode_id``."""
    controller = np.asarray(controller, dtype=np.float64)
    msg = JointState()
    msg.header.stamp = episode_stamp(episode_id)
    msg.name = joint_names(controller.size)
    msg.position = array.array('d', controller_to_angles(controller).tobytes())
    return msg


def joint_state_to_controller(msg, controller_dim):
    """Decode a JointState command; return ``(episode_id, controller)``."""
    names = list(msg.name)
    expected = joint_names(controller_dim)
    if len(msg.position) != len(names):
        raise ValueError(f'JointState has {len(names)} names but {len(msg.position)} positions')
    if sorted(names) != sorted(expected):
        raise ValueError(f'JointState names {names}; expected {expected}')
    angles = np.frombuffer(msg.position, dtype=np.float64) if isinstance(
        msg.position, array.array) else np.asarray(msg.position, dtype=np.float64)
    angles = angles[[names.index(name) for name in expected]]
    if not np.all(np.isfinite(angles)):
        raise ValueError('JointState positions contain NaN or infinity')
    if np.any(np.abs(angles) > paper.JOINT_LIMIT):
        raise ValueError(f'JointState positions outside [-pi, pi]: {angles.tolist()}')
    return stamp_episode(msg.header.stamp), angles_to_controller(angles)


# --- observation <-> sensor_msgs/Image ---------------------------------------------

def observation_to_image(observation, episode_id, frame_id, encoding='32FC1'):
    """Encode a (40, 40) observation in [0, 1] as an Image (row 0 = table top edge)."""
    observation = np.asarray(observation, dtype=np.float32)
    if observation.shape != paper.OBSERVATION_SHAPE:
        raise ValueError(f'observation shape {observation.shape}, expected '
                         f'{paper.OBSERVATION_SHAPE}')
    if encoding == '32FC1':
        pixels = observation.astype('<f4')
    elif encoding == 'mono8':
        pixels = np.round(np.clip(observation, 0.0, 1.0) * 255.0).astype(np.uint8)
    else:
        raise ValueError(f'encoding: expected one of {OBSERVATION_ENCODINGS}, got {encoding!r}')
    msg = Image()
    msg.header.stamp = episode_stamp(episode_id)
    msg.header.frame_id = frame_id
    msg.height, msg.width = observation.shape
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * _BYTES_PER_PIXEL[encoding]
    msg.data = array.array('B', pixels.tobytes())
    return msg


def image_to_observation(msg):
    """Decode an observation Image; return ``(episode_id, (40, 40) float32 in [0, 1])``."""
    if (msg.height, msg.width) != paper.OBSERVATION_SHAPE:
        raise ValueError(f'Image is {msg.height}x{msg.width}, expected '
                         f'{paper.OBSERVATION_SHAPE[0]}x{paper.OBSERVATION_SHAPE[1]}')
    if msg.encoding not in OBSERVATION_ENCODINGS:
        raise ValueError(f'Image encoding {msg.encoding!r}, expected one of '
                         f'{OBSERVATION_ENCODINGS}')
    row_bytes = msg.width * _BYTES_PER_PIXEL[msg.encoding]
    if msg.step < row_bytes or len(msg.data) != msg.step * msg.height:
        raise ValueError(f'Image step {msg.step} / {len(msg.data)} bytes do not fit '
                         f'{msg.height}x{msg.width} {msg.encoding}')
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)[:, :row_bytes]
    if msg.encoding == 'mono8':
        observation = rows.astype(np.float32) / np.float32(255.0)
    else:
        dtype = '>f4' if msg.is_bigendian else '<f4'
        observation = np.ascontiguousarray(rows).view(dtype).astype(np.float32)
        if not np.all(np.isfinite(observation)):
            raise ValueError('Image contains NaN or infinity')
        if observation.min() < 0.0 or observation.max() > 1.0:
            raise ValueError('Image pixels outside [0, 1]')
    return stamp_episode(msg.header.stamp), observation


# --- distraction <-> diagnostic_msgs/DiagnosticArray --------------------------------

def distraction_to_message(distraction, episode_id, frame_id):
    """
    Encode an episode's distraction verdict, ``None`` meaning no distraction.

    One status named ``distraction``: ``message`` is the kind (``none``,
    ``force``, ``puck``), ``values`` the fields of ``Distraction.to_dict()`` as
    JSON (floats round-trip exactly).
    """
    msg = DiagnosticArray()
    msg.header.stamp = episode_stamp(episode_id)
    msg.header.frame_id = frame_id
    fields = {} if distraction is None else distraction.to_dict()
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=DISTRACTION_STATUS,
                              message=fields.get('kind', NO_DISTRACTION))
    status.values = [KeyValue(key=k, value=json.dumps(v)) for k, v in fields.items()]
    msg.status = [status]
    return msg


def message_to_distraction(msg, distraction_cls):
    """Decode a verdict; return ``(episode_id, Distraction or None)``."""
    if len(msg.status) != 1 or msg.status[0].name != DISTRACTION_STATUS:
        raise ValueError(f'expected one status named {DISTRACTION_STATUS!r}')
    status = msg.status[0]
    episode_id = stamp_episode(msg.header.stamp)
    if status.message == NO_DISTRACTION:
        return episode_id, None
    try:
        fields = {kv.key: json.loads(kv.value) for kv in status.values}
        return episode_id, distraction_cls.from_dict(fields)
    except (json.JSONDecodeError, TypeError, KeyError) as error:
        raise ValueError(f'distraction fields unreadable: {error}') from error


# --- ground truth <-> visualization_msgs/MarkerArray --------------------------------

def _marker(ns, marker_id, marker_type, episode_id, frame_id):
    marker = Marker(ns=ns, id=marker_id, type=marker_type, action=Marker.ADD)
    marker.header.stamp = episode_stamp(episode_id)
    marker.header.frame_id = frame_id
    marker.pose.orientation.w = 1.0
    marker.color.a = 1.0
    return marker


def ground_truth_to_markers(ground_truth, episode_id, frame_id):
    """
    Encode an episode's ground truth (analysis only) as markers RViz can draw.

    ``object`` markers: sphere i at object i's final position, ``text`` is
    ``moved`` or ``still``. ``trajectory`` (air hockey): the puck's sampled
    positions. ``distraction``: the applied distraction as JSON, when any.
    """
    markers = []
    positions = np.asarray(ground_truth.final_positions, dtype=np.float64)
    for i, ((x, y), moved) in enumerate(zip(positions, ground_truth.moved)):
        marker = _marker('object', i, Marker.SPHERE, episode_id, frame_id)
        marker.pose.position = Point(x=float(x), y=float(y), z=0.0)
        marker.scale.x = marker.scale.y = marker.scale.z = 2.0 * paper.OBJECT_RADIUS
        marker.text = 'moved' if moved else 'still'
        marker.color.g = 1.0 if moved else 0.5
        markers.append(marker)
    if ground_truth.trajectory is not None:
        marker = _marker('trajectory', 0, Marker.LINE_STRIP, episode_id, frame_id)
        marker.scale.x = 0.02
        marker.color.b = 1.0
        marker.points = [Point(x=float(x), y=float(y), z=0.0)
                         for x, y in np.asarray(ground_truth.trajectory, dtype=np.float64)]
        markers.append(marker)
    if ground_truth.distraction is not None:
        marker = _marker('distraction', 0, Marker.TEXT_VIEW_FACING, episode_id, frame_id)
        marker.scale.z = 0.2
        marker.color.r = 1.0
        marker.text = json.dumps(ground_truth.distraction.to_dict())
        markers.append(marker)
    return MarkerArray(markers=markers)


def markers_to_ground_truth(msg, ground_truth_cls, distraction_cls):
    """Decode ground-truth markers; return ``(episode_id, GroundTruth)``."""
    if not msg.markers:
        raise ValueError('ground truth has no markers')
    episode_ids = {stamp_episode(m.header.stamp) for m in msg.markers}
    if len(episode_ids) != 1:
        raise ValueError(f'ground truth markers stamped with several episodes {episode_ids}')
    by_ns = {}
    for marker in msg.markers:
        by_ns.setdefault(marker.ns, []).append(marker)
    objects = sorted(by_ns.get('object', []), key=lambda m: m.id)
    if not objects:
        raise ValueError('ground truth has no object markers')
    final_positions = np.array([[m.pose.position.x, m.pose.position.y] for m in objects])
    moved = np.array([m.text == 'moved' for m in objects])
    trajectory = None
    if 'trajectory' in by_ns:
        trajectory = np.array([[p.x, p.y] for p in by_ns['trajectory'][0].points])
        trajectory = trajectory.reshape(-1, 2)
    distraction = None
    if 'distraction' in by_ns:
        try:
            distraction = distraction_cls.from_dict(json.loads(by_ns['distraction'][0].text))
        except (json.JSONDecodeError, TypeError, KeyError) as error:
            raise ValueError(f'distraction marker unreadable: {error}') from error
    truth = ground_truth_cls(final_positions=final_positions, trajectory=trajectory,
                             moved=moved, distraction=distraction)
    return episode_ids.pop(), truth


# --- live state ---------------------------------------------------------------------

def bds_to_point_cloud(bds, frame_id, stamp):
    """Encode the collection's BDs (N, 2) as a PointCloud2 with fields x, y, z (z = 0)."""
    bds = np.asarray(bds, dtype=np.float32).reshape(-1, paper.BD_DIMENSIONALITY)
    points = np.zeros((len(bds), 3), dtype='<f4')
    points[:, :2] = bds
    msg = PointCloud2()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, len(points)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate('xyz')]
    msg.is_bigendian = False
    msg.point_step = 12
    msg.row_step = 12 * len(points)
    msg.is_dense = True
    msg.data = array.array('B', points.tobytes())
    return msg


def metrics_to_diagnostics(metrics, stamp, name='aurora'):
    """Encode a flat dict of run metrics as one DiagnosticStatus in a DiagnosticArray."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name, message='running')
    status.values = [KeyValue(key=str(k), value=_metric_text(v)) for k, v in metrics.items()]
    msg.status = [status]
    return msg


def _metric_text(value):
    if isinstance(value, float) and math.isnan(value):
        return 'nan'
    return str(value)
