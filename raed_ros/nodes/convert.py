"""
Messages <-> numpy: the graph's message contract in one module.

Every episode message carries its episode id in ``header.stamp`` (see
:func:`episode_stamp`), so a command, its observation and its ground truth are
matched exactly, whatever order they arrive in; distraction verdicts travel a
batch per message, each with its episode id (:func:`distractions_to_message`).
Decoders raise
:class:`DecodeError` (a ``ValueError``) with the reason, whatever went wrong
inside them, so the nodes log it and drop the message; a distraction value
longer than any this module writes is refused unread.

Serialized messages are measured against their topic's bounds before they are
decoded (:data:`MAX_OBSERVATION_BYTES`, :func:`max_ground_truth_points`,
:data:`DIAGNOSTIC_LIMITS`): a 1000 x 1000 image, a cloud of millions of
points or a DiagnosticArray of 100,000 statuses is refused from its header
fields and lengths, unread (:mod:`raed_ros.nodes.wire`), at a cost that does
not grow with its size.

README.md ("Interfaces") describes the same contract for client writers.

Each encoder has a ``*_bytes`` twin returning the serialized message (the
nodes publish those, :mod:`raed_ros.nodes.wire`), and every decoder takes a
typed message or its serialized bytes (what a ``raw=True`` subscription
delivers).
"""

import array
import collections
import dataclasses
import functools
import json
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from raed_ros import paper
from raed_ros.contract import image_layout, topics
from raed_ros.nodes import wire
from sensor_msgs.msg import Image, JointState, PointCloud2, PointField

NANOSECONDS = 1_000_000_000
MAX_EPISODE_ID = (2 ** 31) * NANOSECONDS - 1   # builtin_interfaces/Time.sec is int32
OBSERVATION_ENCODINGS = image_layout.OBSERVATION_ENCODINGS
_BYTES_PER_PIXEL = image_layout.BYTES_PER_PIXEL
_ONE_F32_BITS = int(np.float32(1.0).view(np.uint32))
# Distraction verdicts ride on a DiagnosticArray: a status of the batch name
# holds several episodes (key: episode id, value: JSON or none); one of the
# single name holds one episode, a value per field, the first (this key) its id.
DISTRACTION_BATCH_STATUS = 'distractions'
DISTRACTION_STATUS = 'distraction'
EPISODE_KEY = 'episode'
NO_DISTRACTION = 'none'
DecodeError = wire.DecodeError
# A distraction's JSON (Distraction.to_dict: a kind, an index and six floats
# of at most 24 characters each) is under 250 characters; anything longer is
# refused without parsing it. Numbers in it beyond MAX_DISTRACTION_NUMBER are
# refused: the largest legitimate ones are forces of 70 (Table 5).
MAX_DISTRACTION_TEXT = 512
MAX_DISTRACTION_NUMBER = 1e6
MAX_EPISODE_TEXT = 24   # an episode id in decimal: 19 digits at most
_DISTRACTION_FIELDS = ('kind', 'object_index', 'force', 'position', 'velocity')

# --- what one message of each topic may be, checked on its bytes before decoding ------
# An observation is 40 x 40 pixels of at most 4 bytes (6,400 bytes); 64 KiB
# leaves room for padded rows and a long frame_id. A larger message is no
# observation and is refused unread.
MAX_OBSERVATION_BYTES = 1 << 16
# A ground-truth cloud holds one chunk: at most this many episodes (the
# largest chunk a simulator may announce, raed_ros.nodes.work_pool.LIMITS),
# each with one row per object of interest (at most 2) and one per trajectory
# sample, 32 bytes a row.
MAX_CHUNK_EPISODES = 4096
MAX_OBJECTS = 2
DEFAULT_TRAJECTORY_SAMPLES = 100   # raed_ros.cell.CellConfig's
_CLOUD_HEADER_BYTES = 4096         # header, frame_id and field table, generously


def max_ground_truth_points(trajectory_samples=None):
    """Return the most points a ground-truth cloud of a run with ``trajectory_samples`` has."""
    samples = DEFAULT_TRAJECTORY_SAMPLES if trajectory_samples is None else trajectory_samples
    return MAX_CHUNK_EPISODES * (MAX_OBJECTS + max(int(samples), 0))


MAX_GROUND_TRUTH_POINTS = max_ground_truth_points()
# DiagnosticArrays, per topic: bytes, statuses, values per status, bytes per
# string. Verdicts (distractions, ground_truth/distraction): a chunk's
# episodes, one status or one value each; a long value is left to the
# distraction decoder, which refuses it unread with its own reason. A work
# request, a failed episode or a cell state is one status of a few values.
DIAGNOSTIC_LIMITS = {
    topics.DISTRACTIONS: wire.DiagnosticLimits(
        wire.MAX_DIAGNOSTIC_BYTES, MAX_CHUNK_EPISODES, MAX_CHUNK_EPISODES + 8, None),
    topics.APPLIED_DISTRACTION: wire.DiagnosticLimits(
        wire.MAX_DIAGNOSTIC_BYTES, MAX_CHUNK_EPISODES, MAX_CHUNK_EPISODES + 8, None),
    topics.WORK_REQUESTS: wire.DiagnosticLimits(1 << 16, 64, 32, 1024),
    topics.EPISODE_STATUS: wire.DiagnosticLimits(1 << 16, 64, 32, 4096),
    topics.CELL_STATE: wire.DiagnosticLimits(1 << 16, 4, 64, 4096),
}


# --- episode id <-> header.stamp ------------------------------------------------

def episode_stamp(episode_id):
    """Return the stamp of an episode: ``episode_id`` nanoseconds after time zero."""
    sec, nanosec = _wire_stamp(episode_id)
    return Time(sec=sec, nanosec=nanosec)


@wire.decoder
def stamp_episode(stamp):
    """Return the episode id a stamp encodes (inverse of :func:`episode_stamp`)."""
    if stamp.sec < 0 or stamp.nanosec >= NANOSECONDS:
        raise ValueError(f'stamp {stamp.sec}.{stamp.nanosec:09d} encodes no episode id')
    return stamp.sec * NANOSECONDS + stamp.nanosec


def _wire_stamp(episode_id):
    """Return ``(sec, nanosec)`` of an episode's stamp; ValueError outside the stamp's range."""
    episode_id = int(episode_id)
    if not 0 <= episode_id <= MAX_EPISODE_ID:
        raise ValueError(f'episode id {episode_id} outside [0, {MAX_EPISODE_ID}]')
    return divmod(episode_id, NANOSECONDS)


@wire.decoder
def message_episode(msg, msg_type=JointState):
    """Return the episode id in the stamp of a message (typed or serialized ``msg_type``)."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        msg = wire.read_header(msg, msg_type)
    return stamp_episode(msg.header.stamp)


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


_JOINT_NAMES = {}


def controller_to_angles(controller):
    """Map controller values in [0, 1] (Table 1) to joint angles in [-pi, pi] radians."""
    return paper.JOINT_LIMIT * (2.0 * np.asarray(controller, dtype=np.float64) - 1.0)


_CONTROLLER_DIMS = (paper.CONTROLLER_DIM_AIR_HOCKEY, paper.CONTROLLER_DIM_OBJECT_ARRANGEMENT)
_JOINT_NAMES.update({dim: joint_names(dim) for dim in _CONTROLLER_DIMS})


def angles_to_controller(angles):
    """
    Invert :func:`controller_to_angles` exactly where an exact inverse exists.

    The closed-form inverse can be off by an ulp; stepping to the neighbour
    that maps back onto the same angle makes the simulator see bit-identical
    joint targets to those an in-process run computes from the controller.
    Plain floats: a controller has 4 or 8 values, too few for numpy to pay.
    """
    if not isinstance(angles, (list, tuple)):
        angles = np.asarray(angles, dtype=np.float64).tolist()
    limit = paper.JOINT_LIMIT
    controller = []
    for angle in angles:
        angle = float(angle)
        guess = min(max((angle / limit + 1.0) / 2.0, 0.0), 1.0)
        value = guess
        for _ in range(8):
            # The cell's mapping (raed_ros.cell.scenarios.joint_targets), operation
            # for operation.
            mapped = limit * (2.0 * value - 1.0)
            if mapped == angle:
                break
            value = math.nextafter(value, math.inf if mapped < angle else -math.inf)
        else:
            if limit * (2.0 * value - 1.0) != angle:
                value = guess
        controller.append(value)
    return np.array(controller)


def controller_to_joint_state(controller, episode_id):
    """Encode one controller as the JointState command of episode ``episode_id``."""
    controller = np.asarray(controller, dtype=np.float64)
    msg = JointState()
    msg.header.stamp = episode_stamp(episode_id)
    msg.name = list(_JOINT_NAMES.get(controller.size) or joint_names(controller.size))
    msg.position = array.array('d', controller_to_angles(controller).tobytes())
    return msg


def controller_to_joint_state_bytes(controller, episode_id, frame_id=''):
    """
    Return :func:`controller_to_joint_state` serialized (what the nodes publish).

    ``frame_id`` addresses the command to one simulator by its name (several
    simulators pull work, README "More machines"); empty: any simulator.
    """
    controller = np.asarray(controller, dtype=np.float64)
    names = _JOINT_NAMES.get(controller.size) or joint_names(controller.size)
    return wire.joint_state(_wire_stamp(episode_id), names,
                            controller_to_angles(controller).astype('<f8').tobytes(), frame_id)


@wire.decoder
def joint_state_to_controller(msg, controller_dim, frame_id=''):
    """
    Decode a JointState command (typed or serialized); return ``(episode_id, controller)``.

    ``frame_id``: the address the command is expected to carry (see
    :func:`command_addressee`), whose layout is read at fixed offsets; a
    command of any other layout takes the serializer's path, same result.
    """
    expected = _JOINT_NAMES.get(controller_dim) or joint_names(controller_dim)
    if isinstance(msg, bytes):
        known = wire.joint_state_positions(msg, expected, frame_id)
        if known is not None:   # the layout every AURORA command has
            (sec, nanosec), positions = known
            _check_positions(positions)
            return stamp_episode(_Stamp(sec, nanosec)), angles_to_controller(positions)
    if isinstance(msg, (bytes, bytearray, memoryview)):
        msg = wire.read_joint_state(msg)
    names = list(msg.name)
    positions = list(msg.position)
    if len(positions) != len(names):
        raise ValueError(f'JointState has {len(names)} names but {len(positions)} positions')
    if names != expected:
        if sorted(names) != sorted(expected):
            raise ValueError(f'JointState names {names}; expected {expected}')
        positions = [positions[names.index(name)] for name in expected]
    _check_positions(positions)
    return stamp_episode(msg.header.stamp), angles_to_controller(positions)


_Stamp = collections.namedtuple('_Stamp', 'sec nanosec')


def command_addressee(msg):
    """Return the simulator a serialized command is addressed to ('' = any), None if unreadable."""
    address = wire.header_frame_id(msg)
    if address is not None:
        return address
    try:
        return wire.read_header(msg, JointState).header.frame_id
    except ValueError:
        return None  # the command's decoder names what is wrong


def _check_positions(positions):
    if not all(math.isfinite(p) for p in positions):
        raise ValueError('JointState positions contain NaN or infinity')
    if any(abs(p) > paper.JOINT_LIMIT for p in positions):
        raise ValueError(f'JointState positions outside [-pi, pi]: {list(positions)}')


# --- observation <-> sensor_msgs/Image ---------------------------------------------

def _image_pixels(observation, encoding):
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
    return observation.shape, pixels.tobytes()


def observation_to_image(observation, episode_id, frame_id, encoding='32FC1'):
    """Encode a (40, 40) observation in [0, 1] as an Image (row 0 = table top edge)."""
    (height, width), pixels = _image_pixels(observation, encoding)
    msg = Image()
    msg.header.stamp = episode_stamp(episode_id)
    msg.header.frame_id = frame_id
    msg.height, msg.width = height, width
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = width * _BYTES_PER_PIXEL[encoding]
    msg.data = array.array('B', pixels)
    return msg


def observation_to_image_bytes(observation, episode_id, frame_id, encoding='32FC1'):
    """Return :func:`observation_to_image` serialized (what the simulator publishes)."""
    (height, width), pixels = _image_pixels(observation, encoding)
    return wire.image(_wire_stamp(episode_id), frame_id, height, width, encoding, 0,
                      width * _BYTES_PER_PIXEL[encoding], pixels)


def _check_image_fields(height, width, encoding, step, size):
    """Refuse an Image whose fields are not an observation's (as image_layout words it)."""
    if (height, width) != paper.OBSERVATION_SHAPE:
        raise DecodeError(f'Image is {height}x{width}, expected '
                          f'{paper.OBSERVATION_SHAPE[0]}x{paper.OBSERVATION_SHAPE[1]}')
    if encoding not in OBSERVATION_ENCODINGS:
        raise DecodeError(f'Image encoding {encoding!r}, expected one of '
                          f'{OBSERVATION_ENCODINGS}')
    if step < width * _BYTES_PER_PIXEL[encoding] or size != step * height:
        raise DecodeError(f'Image step {step} / {size} bytes do not fit '
                          f'{height}x{width} {encoding}')


@wire.decoder
def image_to_observation(msg):
    """
    Decode an observation Image (typed or serialized); return ``(episode_id, (40, 40))``.

    Bytes are measured first: over :data:`MAX_OBSERVATION_BYTES`, or a size,
    encoding or row layout that is not an observation's, and they are
    refused from the header fields, the pixels unread.
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        layout = wire.image_layout(msg, MAX_OBSERVATION_BYTES)
        if layout is not None:
            _check_image_fields(layout.height, layout.width, layout.encoding, layout.step,
                                layout.size)
        msg = wire.read_image(msg)
    observation = image_layout.observation(msg.height, msg.width, msg.encoding,
                                           msg.is_bigendian, msg.step, msg.data)
    if msg.encoding == '32FC1':
        # One pass: as uint32, the floats in [+0, 1] are exactly those <= 1.0's
        # bits (negatives, -0.0 included, NaN and inf are above), so only a
        # failing image pays for the detailed check (which lets -0.0 through).
        if observation.view(np.uint32).max() > _ONE_F32_BITS and \
                not (observation.min() >= 0.0 and observation.max() <= 1.0):
            if not np.all(np.isfinite(observation)):
                raise ValueError('Image contains NaN or infinity')
            raise ValueError('Image pixels outside [0, 1]')
    return stamp_episode(msg.header.stamp), observation


# --- distractions <-> diagnostic_msgs/DiagnosticArray -------------------------------

def distractions_to_message(verdicts, frame_id):
    """
    Encode the distraction verdicts of several episodes as one DiagnosticArray.

    ``verdicts`` is ``[(episode_id, Distraction or None)]`` (None: no
    distraction). One status, named ``distractions``, with one value per
    episode: the key is the episode id in decimal, the value ``none`` or
    ``Distraction.to_dict()`` as a JSON object (floats round-trip exactly).
    ``header.stamp`` is the first episode's stamp. One message per batch, and
    two strings per episode, because the graph pays per message and its
    decoders per string (:func:`distraction_to_message` is the one-episode
    form, a value per field, for hand-written clients).
    """
    return _typed_array(*_batch_status(verdicts), frame_id)


def distractions_to_message_bytes(verdicts, frame_id, source=''):
    """
    Return :func:`distractions_to_message` serialized (what the nodes publish).

    ``source`` goes into the status's ``hardware_id``: the simulator names itself
    on ``ground_truth/distraction``, so aurora_node can say whose results disagree
    with its own draw.
    """
    stamp, status = _batch_status(verdicts, source)
    return wire.diagnostic_array(stamp, frame_id, [status])


def _batch_status(verdicts, source=''):
    verdicts = list(verdicts)
    if not verdicts:
        raise ValueError('verdicts: expected at least one (episode id, distraction)')
    values = [(str(int(episode_id)), NO_DISTRACTION if distraction is None
               else json.dumps(distraction.to_dict()))
              for episode_id, distraction in verdicts]
    status = (DiagnosticStatus.OK[0], DISTRACTION_BATCH_STATUS,
              f'{len(values)} episode(s)', str(source), values)
    return _wire_stamp(verdicts[0][0]), status


def distraction_to_message(distraction, episode_id, frame_id):
    """
    Encode one episode's verdict with a value per field (the form a person writes).

    One status named ``distraction``: ``message`` is the kind (``none``, or a
    name of :data:`raed_ros.cell.kinds.KINDS`: ``force``, ``puck``, a
    plugin's), ``values`` start with ``episode`` (the id in decimal), then
    each field of ``Distraction.to_dict()`` as JSON.
    """
    return _typed_array(*_single_status(distraction, episode_id), frame_id)


def distraction_to_message_bytes(distraction, episode_id, frame_id):
    """Return :func:`distraction_to_message` serialized."""
    stamp, status = _single_status(distraction, episode_id)
    return wire.diagnostic_array(stamp, frame_id, [status])


def _single_status(distraction, episode_id):
    fields = {} if distraction is None else distraction.to_dict()
    values = [(EPISODE_KEY, str(int(episode_id)))]
    values += [(k, json.dumps(v)) for k, v in fields.items()]
    status = (DiagnosticStatus.OK[0], DISTRACTION_STATUS,
              fields.get('kind', NO_DISTRACTION), '', values)
    return _wire_stamp(episode_id), status


def _typed_array(stamp, status, frame_id):
    level, name, message, hardware_id, values = status
    msg = DiagnosticArray()
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.header.frame_id = frame_id
    msg.status = [DiagnosticStatus(level=bytes([level]), name=name, message=message,
                                   hardware_id=hardware_id,
                                   values=[KeyValue(key=k, value=v) for k, v in values])]
    return msg


@wire.decoder
def message_to_sourced_distractions(msg, distraction_cls):
    """
    Return ``(source, verdicts)``: who says so (the statuses' ``hardware_id``) and what.

    As :func:`message_to_distractions`; ``source`` is the first non-empty
    ``hardware_id`` ('' when none names itself).
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        msg = wire.read_diagnostic_array(msg, DIAGNOSTIC_LIMITS[topics.DISTRACTIONS])
    source = next((status.hardware_id for status in msg.status if status.hardware_id), '')
    return str(source)[:256], message_to_distractions(msg, distraction_cls)


@wire.decoder
def message_to_distractions(msg, distraction_cls):
    """
    Decode verdicts (typed or serialized); return ``[(episode_id, Distraction or None)]``.

    Takes both forms, even mixed in one array: ``distractions`` statuses (a
    value per episode) and ``distraction`` statuses (one episode, a value per
    field). A ``distraction`` status without an ``episode`` value takes the
    header's stamp, which is only unambiguous in an array of one status. Any
    bad status or value makes the whole message bad (``ValueError``). An
    episode may appear twice (a client sent its command twice; the draw is
    the same both times).
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        msg = wire.read_diagnostic_array(msg, DIAGNOSTIC_LIMITS[topics.DISTRACTIONS])
    if not msg.status:
        raise ValueError('no status in the distraction message')
    verdicts = []
    for index, status in enumerate(msg.status):
        if status.name == DISTRACTION_BATCH_STATUS:
            verdicts += _batch_verdicts(status, distraction_cls, index)
        elif status.name == DISTRACTION_STATUS:
            verdicts.append(_single_verdict(msg, status, distraction_cls, index))
        else:
            raise ValueError(f'status {index}: named {status.name!r}, expected '
                             f'{DISTRACTION_BATCH_STATUS!r} or {DISTRACTION_STATUS!r}')
    return verdicts


def _batch_verdicts(status, distraction_cls, index):
    verdicts = []
    for pair in status.values:
        episode_id = _episode_value(pair.key, index)
        if pair.value == NO_DISTRACTION:
            verdicts.append((episode_id, None))
            continue
        try:
            distraction = _distraction(_json(pair.value), distraction_cls)
        except Exception as error:   # any: see wire.decoder
            raise DecodeError(f'status {index}, episode {episode_id}: distraction '
                              f'unreadable: {wire.reason(error)}') from error
        verdicts.append((episode_id, distraction))
    return verdicts


def _single_verdict(msg, status, distraction_cls, index):
    fields = {kv.key: kv.value for kv in status.values}
    episode_text = fields.pop(EPISODE_KEY, None)
    if episode_text is not None:
        episode_id = _episode_value(episode_text, index)
    elif len(msg.status) == 1:
        episode_id = stamp_episode(msg.header.stamp)
    else:
        raise ValueError(f'status {index}: no {EPISODE_KEY!r} value')
    if status.message == NO_DISTRACTION:
        return episode_id, None
    try:
        return episode_id, _distraction({k: _json(v) for k, v in fields.items()},
                                        distraction_cls)
    except Exception as error:   # any: see wire.decoder
        raise DecodeError(f'status {index}: distraction fields unreadable: '
                          f'{wire.reason(error)}') from error


@wire.decoder
def message_to_distraction(msg, distraction_cls):
    """Decode a message of exactly one verdict; return ``(episode_id, Distraction or None)``."""
    verdicts = message_to_distractions(msg, distraction_cls)
    if len(verdicts) != 1:
        raise ValueError(f'expected one verdict, got {len(verdicts)}')
    return verdicts[0]


@wire.decoder
def diagnostics(msg, limits):
    """
    Return the typed DiagnosticArray of ``msg`` (serialized or typed) within ``limits``.

    For a topic whose callback wants the typed message (episode_status,
    work_requests, cell_state): the bytes are measured first
    (:func:`raed_ros.nodes.wire.check_diagnostic_array`), and only then
    decoded by rclpy, so an array of 100,000 statuses costs a size check.
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        from rclpy.serialization import deserialize_message
        return deserialize_message(wire.check_diagnostic_array(msg, limits), DiagnosticArray)
    if len(msg.status) > limits.statuses or \
            any(len(status.values) > limits.values for status in msg.status):
        raise DecodeError(f'DiagnosticArray of {len(msg.status)} statuses beyond '
                          f'{limits.statuses} statuses of {limits.values} values')
    return msg


def _json(text):
    """
    Parse one JSON value of a distraction; text longer than any distraction is refused unread.

    The cap also bounds what the parser can meet: 512 characters hold no
    nesting deep enough for its recursion limit and no integer past its
    digit limit. What the text holds is checked by :func:`_distraction`.
    """
    if type(text) is not str:
        raise DecodeError(f'expected a string, got {type(text).__name__}')
    if len(text) > MAX_DISTRACTION_TEXT:
        raise DecodeError(f'a value of {len(text)} characters, longer than any distraction '
                          f'({MAX_DISTRACTION_TEXT} at most): refused unread')
    return json.loads(text)


_NUMBERS = (int, float)
_DISTRACTION_KEYS = frozenset(_DISTRACTION_FIELDS)


def _distraction(fields, distraction_cls):
    """
    Return ``distraction_cls.from_dict(fields)`` once each field has the type it must.

    from_dict converts what it can (``True`` to 1, ``"1.5"`` to 1.5); a
    message must hold exactly what ``to_dict`` writes: a string, an integer
    and three pairs of numbers no larger than MAX_DISTRACTION_NUMBER (which
    also refuses NaN, infinity and 400-digit integers).
    """
    if type(fields) is not dict or fields.keys() != _DISTRACTION_KEYS:
        got = sorted(fields)[:8] if type(fields) is dict else type(fields).__name__
        raise DecodeError(f'expected a JSON object with the fields {_DISTRACTION_FIELDS}, '
                          f'got {got}')
    if type(fields['kind']) is not str:
        raise DecodeError('kind: expected a string')
    if type(fields['object_index']) is not int or abs(fields['object_index']) > 1:
        raise DecodeError(f'object_index: expected -1, 0 or 1, got {fields["object_index"]!r}'
                          [:200])
    for name in ('force', 'position', 'velocity'):
        value = fields[name]
        if type(value) is not list or len(value) != 2 or type(value[0]) not in _NUMBERS \
                or type(value[1]) not in _NUMBERS or not abs(value[0]) <= MAX_DISTRACTION_NUMBER \
                or not abs(value[1]) <= MAX_DISTRACTION_NUMBER:
            raise DecodeError(f'{name}: expected two numbers within '
                              f'+-{MAX_DISTRACTION_NUMBER:g}, got {value!r}'[:200])
    return distraction_cls.from_dict(fields)


def _episode_value(text, index):
    if not isinstance(text, str) or len(text) > MAX_EPISODE_TEXT:
        raise DecodeError(f'status {index}: episode key is no decimal episode id')
    try:
        episode_id = int(text)
    except ValueError:
        raise ValueError(f'status {index}: episode {text!r} is not an integer') from None
    _wire_stamp(episode_id)   # raises when out of range
    return episode_id


# --- ground truth <-> sensor_msgs/PointCloud2 ------------------------------------------

# One row per point: final positions of the objects of interest (object = its
# index, moved = 1 if it moved), then the sampled trajectory (object = -1).
# A chunk's cloud adds each row's episode as its stamp (sec, nanosec).
GROUND_TRUTH_DTYPE = np.dtype({'names': ['x', 'y', 'object', 'moved'],
                               'formats': ['<f8', '<f8', '<i4', 'u1'],
                               'offsets': [0, 8, 16, 20], 'itemsize': 24})
GROUND_TRUTH_CHUNK_DTYPE = np.dtype({
    'names': ['x', 'y', 'object', 'moved', 'episode_sec', 'episode_nanosec'],
    'formats': ['<f8', '<f8', '<i4', 'u1', '<i4', '<u4'],
    'offsets': [0, 8, 16, 20, 24, 28], 'itemsize': 32})
_GROUND_TRUTH_FIELDS = [('x', 0, PointField.FLOAT64), ('y', 8, PointField.FLOAT64),
                        ('object', 16, PointField.INT32), ('moved', 20, PointField.UINT8)]
_GROUND_TRUTH_CHUNK_FIELDS = _GROUND_TRUTH_FIELDS + [
    ('episode_sec', 24, PointField.INT32), ('episode_nanosec', 28, PointField.UINT32)]
_GROUND_TRUTH_LAYOUTS = {
    tuple((n, o, t, 1) for n, o, t in fields): dtype
    for fields, dtype in ((_GROUND_TRUTH_FIELDS, GROUND_TRUTH_DTYPE),
                          (_GROUND_TRUTH_CHUNK_FIELDS, GROUND_TRUTH_CHUNK_DTYPE))}
_WIRE_FIELDS = {dtype: list(layout) for layout, dtype in _GROUND_TRUTH_LAYOUTS.items()}
TRAJECTORY_ROW = -1


def ground_truth_to_cloud(ground_truth, episode_id, frame_id):
    """
    Encode one episode's ground truth (analysis only) as a PointCloud2 in table frame.

    Fields ``x``, ``y`` (float64, exact), ``object`` (int32) and ``moved``
    (uint8): first one row per object of interest (``object`` = its index,
    ``moved`` = 1 if it moved), then the trajectory samples (``object`` = -1).
    ``header.stamp`` is the episode's. The distraction applied travels
    separately (:func:`distractions_to_message`).
    """
    return _typed_cloud(_wire_stamp(episode_id), frame_id, GROUND_TRUTH_DTYPE,
                        _rows([ground_truth], GROUND_TRUTH_DTYPE))


def ground_truth_to_cloud_bytes(ground_truth, episode_id, frame_id):
    """Return :func:`ground_truth_to_cloud` serialized."""
    return _cloud_bytes(_wire_stamp(episode_id), frame_id, GROUND_TRUTH_DTYPE,
                        _rows([ground_truth], GROUND_TRUTH_DTYPE))


def ground_truths_to_cloud(truths, frame_id):
    """
    Encode the ground truths of a chunk of episodes as one PointCloud2.

    ``truths`` is ``[(episode_id, GroundTruth)]``. Each episode's rows are
    those of :func:`ground_truth_to_cloud`, one after the other, plus the
    fields ``episode_sec`` (int32) and ``episode_nanosec`` (uint32): the
    episode's stamp. ``header.stamp`` is the first episode's. One message per
    chunk: the graph pays per message, not per byte.
    """
    stamp, rows = _chunk_rows(truths)
    return _typed_cloud(stamp, frame_id, GROUND_TRUTH_CHUNK_DTYPE, rows)


def ground_truths_to_cloud_bytes(truths, frame_id):
    """Return :func:`ground_truths_to_cloud` serialized (what the simulator publishes)."""
    stamp, rows = _chunk_rows(truths)
    return _cloud_bytes(stamp, frame_id, GROUND_TRUTH_CHUNK_DTYPE, rows)


def _chunk_rows(truths):
    truths = list(truths)
    if not truths:
        raise ValueError('truths: expected at least one (episode id, ground truth)')
    stamps = [_wire_stamp(episode_id) for episode_id, _ in truths]
    values = [truth for _, truth in truths]
    if len({_rows_shape(truth) for truth in values}) == 1:
        rows = _rows(values, GROUND_TRUTH_CHUNK_DTYPE, stamps)
    else:
        # Joined as bytes: np.concatenate would drop the dtype's padding.
        rows = np.frombuffer(b''.join(_rows([truth], GROUND_TRUTH_CHUNK_DTYPE, [stamp])
                                      .tobytes() for truth, stamp in zip(values, stamps)),
                             dtype=GROUND_TRUTH_CHUNK_DTYPE)
    return stamps[0], rows


def _rows_shape(truth):
    samples = 0 if truth.trajectory is None else len(truth.trajectory)
    return len(truth.final_positions), samples


def _rows(truths, dtype, stamps=None):
    """
    Return the ground-truth rows of episodes of one shape, filled a column at a time.

    ``stamps`` (one per episode) fill ``episode_sec`` / ``episode_nanosec`` of
    the chunk dtype. The rows start as a copy of the template's bytes:
    ndarray.copy() of a dtype with padding may leave the padding
    uninitialised, and the padding goes on the wire.
    """
    objects, samples = _rows_shape(truths[0])
    episodes, per_episode = len(truths), objects + samples
    rows = np.frombuffer(bytearray(_rows_template(objects, samples, dtype) * episodes),
                         dtype=dtype)

    def column(offset, item, width=()):
        # An (episodes, rows per episode, *width) view of one field of ``rows``.
        strides = (per_episode * dtype.itemsize, dtype.itemsize) + ((8,) if width else ())
        return np.ndarray((episodes, per_episode) + width, dtype=item, buffer=rows,
                          offset=offset, strides=strides)
    xy = column(0, '<f8', (2,))
    xy[:, :objects] = np.stack([np.asarray(t.final_positions, dtype=np.float64)
                                .reshape(objects, 2) for t in truths])
    if samples:
        xy[:, objects:] = np.stack([np.asarray(t.trajectory, dtype=np.float64)
                                    .reshape(samples, 2) for t in truths])
    column(20, 'u1')[:, :objects] = np.stack([np.asarray(t.moved, dtype=bool) for t in truths])
    if stamps is not None:
        sec, nanosec = np.array(stamps, dtype=np.int64).T
        column(24, '<i4')[:] = sec[:, None]
        column(28, '<u4')[:] = nanosec[:, None]
    return rows


def _typed_cloud(stamp, frame_id, dtype, rows):
    msg = PointCloud2()
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, len(rows)
    msg.fields = [PointField(name=n, offset=o, datatype=t, count=c)
                  for n, o, t, c in _WIRE_FIELDS[dtype]]
    msg.is_bigendian = False
    msg.point_step = dtype.itemsize
    msg.row_step = msg.point_step * len(rows)
    msg.is_dense = True
    msg.data = array.array('B', rows.tobytes())
    return msg


def _cloud_bytes(stamp, frame_id, dtype, rows):
    return wire.point_cloud(stamp, frame_id, 1, len(rows), _WIRE_FIELDS[dtype], False,
                            dtype.itemsize, dtype.itemsize * len(rows), rows.tobytes(), True)


def _xy(rows):
    """Return the (N, 2) float64 view of the ``x``, ``y`` fields of ground-truth rows."""
    return np.ndarray((len(rows), 2), dtype='<f8', buffer=rows,
                      strides=(rows.dtype.itemsize, 8))


@functools.lru_cache(maxsize=16)
def _rows_template(objects, samples, dtype):
    """Return the bytes of ground-truth rows with only the ``object`` column filled in."""
    rows = np.zeros(objects + samples, dtype=dtype)
    rows['object'][:objects] = np.arange(objects)
    rows['object'][objects:] = TRAJECTORY_ROW
    return rows.tobytes()


@wire.decoder
def cloud_to_ground_truth(msg, ground_truth_cls, distraction=None):
    """Decode a cloud of exactly one episode; return ``(episode_id, GroundTruth)``."""
    truths = cloud_to_ground_truths(msg, ground_truth_cls)
    if len(truths) != 1:
        raise ValueError(f'ground truth cloud: expected one episode, got {len(truths)}')
    episode_id, truth = truths[0]
    return episode_id, dataclasses.replace(truth, distraction=distraction)


def _check_cloud_fields(fields, is_bigendian, point_step, points, size, max_points):
    """Return the rows' dtype of a ground-truth cloud's fields, or refuse them."""
    dtype = _GROUND_TRUTH_LAYOUTS.get(tuple(fields))
    if dtype is None or is_bigendian or point_step != dtype.itemsize:
        raise DecodeError('ground truth cloud: fields are not x, y, object, moved '
                          '[, episode_sec, episode_nanosec]')
    if not points:
        raise DecodeError('ground truth cloud: no points')
    if points > max_points:
        raise DecodeError(f'ground truth cloud of {points} points refused unread (a chunk has '
                          f'at most {max_points})')
    if size != point_step * points:
        raise DecodeError('ground truth cloud: data size does not match its points')
    return dtype


@wire.decoder
def cloud_to_ground_truths(msg, ground_truth_cls, max_points=MAX_GROUND_TRUTH_POINTS):
    """
    Decode ground truth (typed or serialized); return ``[(episode_id, GroundTruth)]``.

    Takes both layouts: a chunk's (rows carry ``episode_sec`` /
    ``episode_nanosec``; an episode's rows must be contiguous) and one
    episode's (its id in ``header.stamp``). No trajectory rows -> ``trajectory``
    None (object arrangement). ``distraction`` is None: the distraction applied
    comes from its own message. A cloud of more than ``max_points``
    (:func:`max_ground_truth_points` of the run) is no chunk: bytes are
    refused from their header fields, before the points are read.
    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        layout = wire.point_cloud_layout(
            msg, _CLOUD_HEADER_BYTES + max_points * GROUND_TRUTH_CHUNK_DTYPE.itemsize)
        if layout is not None:
            _check_cloud_fields(layout.fields, layout.is_bigendian, layout.point_step,
                                layout.width * layout.height, layout.size, max_points)
        msg = wire.read_point_cloud(msg)
    dtype = _check_cloud_fields(((f.name, f.offset, f.datatype, f.count) for f in msg.fields),
                                msg.is_bigendian, msg.point_step, msg.width * msg.height,
                                len(msg.data), max_points)
    rows = np.frombuffer(msg.data, dtype=dtype)
    if dtype is GROUND_TRUTH_DTYPE:
        segments = [(stamp_episode(msg.header.stamp), 0, len(rows))]
    else:
        segments = _episode_segments(rows)
    # Plain lists: an episode has a handful of objects and ~100 samples, too
    # few for numpy's per-call overhead to pay (this runs for every episode).
    index = rows['object'].tolist()
    xy, moved = _xy(rows), rows['moved']
    truths = []
    for episode_id, start, end in segments:
        objects = _object_rows(index[start:end], episode_id)
        trajectory = xy[start + objects:end].copy() if end - start > objects else None
        truths.append((episode_id, ground_truth_cls(
            final_positions=xy[start:start + objects].copy(), trajectory=trajectory,
            moved=moved[start:start + objects] != 0, distraction=None)))
    return truths


def _episode_segments(rows):
    """Return ``[(episode_id, first row, end row)]`` of a chunk cloud's episodes."""
    sec = rows['episode_sec'].astype(np.int64)
    nanosec = rows['episode_nanosec'].astype(np.int64)
    if sec.min() < 0 or nanosec.max() >= NANOSECONDS:
        raise ValueError('ground truth cloud: the episode stamp of a row encodes no episode id')
    ids = sec * NANOSECONDS + nanosec
    starts = np.flatnonzero(np.diff(ids)) + 1
    bounds = [0] + starts.tolist() + [len(rows)]
    episode_ids = ids[bounds[:-1]].tolist()
    if len(set(episode_ids)) != len(episode_ids):
        raise ValueError('ground truth cloud: the rows of an episode are not contiguous')
    return list(zip(episode_ids, bounds[:-1], bounds[1:]))


def _object_rows(index, episode_id):
    """Return how many object rows start ``index`` (the ``object`` column); check the rest."""
    objects = next((i for i, value in enumerate(index) if value < 0), len(index))
    if not objects or index[:objects] != list(range(objects)):
        raise ValueError(f'ground truth cloud, episode {episode_id}: object rows missing '
                         'or out of order')
    if index[objects:].count(TRAJECTORY_ROW) != len(index) - objects:
        raise ValueError(f'ground truth cloud, episode {episode_id}: a row after the '
                         f'objects is not a trajectory sample (object = {TRAJECTORY_ROW})')
    return objects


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
