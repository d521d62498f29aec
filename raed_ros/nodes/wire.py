"""
The serialized (CDR) form of the episode topics' standard messages.

rclpy turns every message it publishes or takes into a Python object field by
field, which is most of what a 256-episode batch costs on the graph (about
five messages per episode). The nodes therefore publish bytes
(``Publisher.publish(bytes)``) and take raw bytes (``raw=True``
subscriptions), written and read here: ``sensor_msgs/JointState``,
``sensor_msgs/Image``, ``sensor_msgs/PointCloud2`` and
``diagnostic_msgs/DiagnosticArray``.

One serializer does the CDR: rosbags' (``rosbags.typesys``, the recorder's
library too), whose generated code holds the only alignment rules. At import
its definitions of these types are compared, field by field, with the
installed ``rosidl`` ones (what rclpy and the rmw use): a definition change
fails loudly here (:func:`check_definitions`). Two message kinds also have a
fast path, because ``raed bench graph`` pays for them once per episode (see
docs/DESIGN.md, "The codec"): controller commands (JointState) and
observations (Image). Their fast path is no second codec: it splices the
per-message values (stamp, positions / pixels) into bytes the serializer
wrote for the same layout (:class:`_Template`), and reads a message back at
fixed offsets only when every other byte equals such serializer-written bytes.

Before anything is decoded, what a node takes from outside can be measured
on its bytes (:func:`image_layout`, :func:`point_cloud_layout`,
:func:`check_diagnostic_array`): the fixed fields and the lengths of the
strings and sequences are read at their offsets, nothing is copied, and a
message over its topic's bounds is refused unread, whatever it holds.

Readers accept any bytes after the message (rmw_fastrtps pads, and rclpy's
``serialize_message`` returns up to 8 bytes of junk after the end) and
other encapsulations (big-endian CDR via rosbags, anything else via
``rclpy.serialization``). Everything that goes wrong while reading outside
bytes, whatever the exception, comes out as :class:`DecodeError` with the
reason (:func:`decoder`).
"""

import dataclasses
import functools
import struct
import types

from rosbags.interfaces import Nodetype
from rosbags.typesys import get_typestore, Stores

# Encapsulation header of plain little-endian CDR (CDR_LE), then two option bytes.
CDR_LE = b'\x00\x01'
CDR_BE = b'\x00\x00'
_ENCAPSULATION = 4
# A reason in a log line is cut to this many characters (a hostile message
# could otherwise fill a log with one line).
MAX_REASON = 300
# DiagnosticArray messages larger than this are refused unread: the
# distraction topics' largest legitimate message (32 verdicts) is ~10 KB,
# and parsing costs a Python object per string.
MAX_DIAGNOSTIC_BYTES = 1 << 20
# Statuses in a DiagnosticArray, and values in one status, that any reader
# takes at most (a chunk of 4096 episodes, one status or value each); a
# topic's own bounds (raed_ros.nodes.convert) are tighter.
MAX_DIAGNOSTIC_ITEMS = 4096

JOINT_STATE = 'sensor_msgs/msg/JointState'
IMAGE = 'sensor_msgs/msg/Image'
POINT_CLOUD = 'sensor_msgs/msg/PointCloud2'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
HEADER = 'std_msgs/msg/Header'
TYPE_NAMES = (JOINT_STATE, IMAGE, POINT_CLOUD, DIAGNOSTIC_ARRAY)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_TYPES = TYPESTORE.types


class DecodeError(ValueError):
    """Outside bytes (or a message object) that do not decode; the reason is the text."""


def reason(error):
    """Return one short line saying what ``error`` (an exception, or a reason's text) was."""
    text = str(error) if isinstance(error, (ValueError, str)) else \
        f'{type(error).__name__}: {error}'
    text = ' '.join(text.split())
    return text if len(text) <= MAX_REASON else text[:MAX_REASON - 3] + '...'


def decoder(function):
    """
    Make ``function`` raise only :class:`DecodeError`, whatever goes wrong inside.

    A decoder of outside bytes must never end a node: a RecursionError from
    the JSON parser, an OverflowError from a 400-digit number or a TypeError
    from a value of the wrong type is as much a bad message as a truncated
    one, and the node logs it and drops the message.
    """
    @functools.wraps(function)
    def decode(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except DecodeError:
            raise
        except Exception as error:   # any exception: see the docstring
            raise DecodeError(reason(error)) from error
    return decode


# --- the message definitions ---------------------------------------------------------

# rosbags' names of the primitive types -> rosidl's.
_ROSIDL_BASE = {'byte': 'octet', 'float64': 'double', 'float32': 'float', 'bool': 'boolean',
                'char': 'uint8'}


def _rosidl_type(desc):
    """Return rosbags' field description ``desc`` written the way rosidl writes it."""
    kind, rest = desc
    if kind == Nodetype.BASE:
        name, bound = rest
        name = _ROSIDL_BASE.get(name, name)
        return f'{name}<={bound}' if bound else name
    if kind == Nodetype.NAME:
        package, _, name = rest.split('/')
        return f'{package}/{name}'
    item, bound = rest
    if kind == Nodetype.ARRAY:
        return f'{_rosidl_type(item)}[{bound}]'
    return f'sequence<{_rosidl_type(item)}' + (f', {bound}>' if bound else '>')


def rosidl_class(typename):
    """Return the installed (rclpy) message class of ``typename`` (``pkg/msg/Name``)."""
    import importlib
    package, _, name = typename.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def check_definitions(typenames=TYPE_NAMES):
    """
    Raise RuntimeError unless rosbags and rosidl define ``typenames`` (and all they hold) alike.

    The serializer's definitions ship with rosbags, the rmw's with the
    installed message packages; bytes are only right while both agree.
    """
    seen, todo = set(), list(typenames)
    while todo:
        typename = todo.pop()
        if typename in seen:
            continue
        seen.add(typename)
        fields = TYPESTORE.fielddefs[typename][1]
        ours = {name: _rosidl_type(desc) for name, desc in fields}
        theirs = rosidl_class(typename).get_fields_and_field_types()
        if ours != theirs:
            raise RuntimeError(f'{typename}: the installed definition {theirs} is not the one '
                               f'the codec (rosbags) serializes {ours}')
        for _, desc in fields:
            while desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                desc = desc[1][0]
            if desc[0] == Nodetype.NAME:
                todo.append(desc[1])


check_definitions()


# --- the serializer, and reading with it ----------------------------------------------

def serialize(message, typename):
    """Return ``message`` (a rosbags message object) as little-endian CDR bytes."""
    return bytes(TYPESTORE.serialize_cdr(message, typename, little_endian=True))


def _as_bytes(data):
    if isinstance(data, bytes):
        return data
    if isinstance(data, (bytearray, memoryview)):
        return bytes(data)
    raise DecodeError(f'expected serialized bytes, got {type(data).__name__}')


@decoder
def deserialize(data, typename):
    """
    Return the rosbags message object in ``data`` (serialized ``typename``).

    Trailing bytes after the message are accepted (padding or junk an rmw
    writes); running past the end is not. Big-endian CDR reads too; another
    encapsulation (XCDR2) goes to ``rclpy.serialization`` (a typed message).
    """
    data = _as_bytes(data)
    if len(data) < _ENCAPSULATION:
        raise DecodeError(f'{len(data)} bytes: shorter than the CDR encapsulation header')
    kind = data[:2]
    if kind not in (CDR_LE, CDR_BE):
        from rclpy.serialization import deserialize_message
        return deserialize_message(data, rosidl_class(typename))
    msgdef = TYPESTORE.get_msgdef(typename)
    read = msgdef.deserialize_cdr_le if kind == CDR_LE else msgdef.deserialize_cdr_be
    body = memoryview(data)[_ENCAPSULATION:]
    message, end = read(body, 0, msgdef.cls, TYPESTORE)
    if end > len(body):
        raise DecodeError(f'{typename.rpartition("/")[2]} truncated: {end} bytes needed, '
                          f'{len(body)} there')
    return message


def _stamp(sec, nanosec):
    return _TYPES['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def _header(stamp, frame_id):
    return _TYPES[HEADER](stamp=_stamp(*stamp), frame_id=frame_id)


# --- fast paths: serializer-written bytes with values spliced in ------------------------

_FORMATS = {'int32': 'i', 'uint32': 'I', 'float64': 'd'}


def _struct_of(typename):
    """Return the little-endian struct of a message of fixed-size primitive fields."""
    codes = [_FORMATS[desc[1][0]] for _, desc in TYPESTORE.fielddefs[typename][1]]
    return struct.Struct('<' + ''.join(codes))


_TIME = _struct_of('builtin_interfaces/msg/Time')


class _Template:
    """
    The bytes the serializer writes for one layout, and where its variable parts lie.

    ``build(fill)`` returns a message of the layout whose variable parts are
    all 0x00 bytes (``fill`` False) or all 0xFF bytes (``fill`` True); the
    bytes where the two serializations differ are the variable parts, the
    rest is constant. ``sizes`` are the parts' expected sizes in bytes, in
    order: a layout where a part does not lie where a fixed-size field would
    raises, so a definition change cannot splice values into wrong places.
    """

    __slots__ = ('size', 'pieces', 'offsets')

    def __init__(self, typename, build, sizes):
        import numpy as np
        low, high = serialize(build(False), typename), serialize(build(True), typename)
        if len(low) != len(high):
            raise RuntimeError(f'{typename}: the variable parts change the layout')
        differs = np.frombuffer(low, np.uint8) != np.frombuffer(high, np.uint8)
        self.pieces, self.offsets, position = [], [], 0
        for size in sizes:
            start = position
            if size:
                start += int(np.argmax(differs[position:]))   # the first differing byte
            if not differs[start:start + size].all():
                raise RuntimeError(f'{typename}: a variable part is not {size} bytes')
            self.pieces.append(low[position:start])
            self.offsets.append(start)
            position = start + size
        if differs[position:].any():
            raise RuntimeError(f'{typename}: more variable bytes than parts')
        self.pieces.append(low[position:])
        self.size = len(low)

    def write(self, parts):
        """Return the message with ``parts`` (bytes, one per variable part) spliced in."""
        pieces = self.pieces
        joined = [pieces[0]]
        for part, piece in zip(parts, pieces[1:]):
            joined += (part, piece)
        return b''.join(joined)

    def matches(self, data, sizes):
        """Return True when ``data`` is this layout in every constant byte (trailing bytes ok)."""
        if len(data) < self.size:
            return False
        position = 0
        for piece, offset, size in zip(self.pieces, self.offsets, sizes):
            if not data.startswith(piece, position):
                return False
            position = offset + size
        return data.startswith(self.pieces[-1], position)


def _fill(size, high):
    return (b'\xff' if high else b'\x00') * size


# --- sensor_msgs/JointState ---------------------------------------------------------
# Fast path, measured (test/codec_timing.py, CPU us per message, loaded machine):
# a command is encoded in 3.1 us and decoded in 5.1 us, against 8.4 / 13.6 us
# through the serializer alone and 12.7 / 16.9 us through rclpy. One goes out
# per episode and two nodes read it (docs/DESIGN.md, "The codec").

@functools.lru_cache(maxsize=64)
def _joint_state_template(names, frame_id):
    import numpy as np
    sizes = (_TIME.size, 8 * len(names))

    def build(high):
        return _TYPES[JOINT_STATE](
            header=_header(_TIME.unpack(_fill(_TIME.size, high)), frame_id), name=list(names),
            position=np.frombuffer(_fill(sizes[1], high), dtype='<f8'),
            velocity=np.zeros(0), effort=np.zeros(0))
    return _Template(JOINT_STATE, build, sizes), sizes, struct.Struct(f'<{len(names)}d')


def joint_state(stamp, names, positions, frame_id=''):
    """
    Serialize a JointState with ``names`` and ``positions`` (bytes of float64).

    ``stamp`` is ``(sec, nanosec)``; velocity and effort stay empty. A command
    addressed to one simulator carries its name as ``frame_id`` (one template
    per name: a graph has a few simulators).
    """
    template, sizes, _ = _joint_state_template(tuple(names), frame_id)
    if len(positions) != sizes[1]:
        raise ValueError(f'{len(names)} names but {len(positions) // 8} positions')
    return template.write((_TIME.pack(*stamp), positions))


@decoder
def read_joint_state(data):
    """Return a JointState-like object (``position`` a float sequence) from bytes."""
    return deserialize(data, JOINT_STATE)


@decoder
def joint_state_positions(data, names, frame_id=''):
    """
    Return ``(stamp, positions)`` of bytes exactly as :func:`joint_state` writes them, else None.

    The commands of a batch all share one layout: this ``frame_id`` (empty,
    or the simulator a command is addressed to), these ``names``, as many
    positions, empty velocity and effort. Bytes that are that layout byte
    for byte, but for stamp and positions, read at fixed offsets; anything
    else (None) goes to :func:`read_joint_state`.
    """
    template, sizes, positions = _joint_state_template(tuple(names), frame_id)
    if not isinstance(data, bytes) or not template.matches(data, sizes):
        return None
    stamp_at, positions_at = template.offsets
    return _TIME.unpack_from(data, stamp_at), positions.unpack_from(data, positions_at)


# A little-endian CDR message that starts with a std_msgs/Header: 4 bytes of
# encapsulation, stamp (sec, nanosec), then frame_id as uint32 length (with its
# NUL) and bytes.
_FRAME_ID_AT = 16


def header_frame_id(data):
    """
    Return the ``header.frame_id`` of little-endian CDR ``bytes``, or None if not plainly there.

    A few microseconds, where :func:`read_header` takes the serializer's path:
    the distraction node reads every command's address. None (not bytes, big
    endian, a length that does not fit, no NUL, not UTF-8) means "ask
    :func:`read_header`", which names what is wrong.
    """
    if not isinstance(data, bytes) or data[:2] != CDR_LE or len(data) < _FRAME_ID_AT:
        return None
    length = int.from_bytes(data[_FRAME_ID_AT - 4:_FRAME_ID_AT], 'little')
    end = _FRAME_ID_AT + length - 1
    if length < 1 or end >= len(data) or data[end] != 0:
        return None
    try:
        return data[_FRAME_ID_AT:end].decode()
    except UnicodeDecodeError:
        return None


@decoder
def read_header(data, msg_type):
    """Return only the ``header`` of a serialized message of a type that starts with one."""
    data = _as_bytes(data)
    typename = f'{msg_type.__module__.partition(".")[0]}/msg/{msg_type.__name__}'
    if data[:2] not in (CDR_LE, CDR_BE):
        return deserialize(data, typename)
    return types.SimpleNamespace(header=deserialize(data, HEADER))


# --- sensor_msgs/Image ---------------------------------------------------------------
# Fast path, measured as above: an observation is encoded in 2.2 us and decoded
# in 6.2 us, against 5.3 / 8.7 us through the serializer alone and 11.8 / 16.4
# us through rclpy (the pixels stay a view, not a copy). One per episode.

@functools.lru_cache(maxsize=64)
def _image_template(frame_id, height, width, encoding, is_bigendian, step, size):
    import numpy as np
    sizes = (_TIME.size, size)

    def build(high):
        return _TYPES[IMAGE](
            header=_header(_TIME.unpack(_fill(_TIME.size, high)), frame_id), height=height,
            width=width, encoding=encoding, is_bigendian=is_bigendian, step=step,
            data=np.frombuffer(_fill(size, high), dtype=np.uint8))
    return _Template(IMAGE, build, sizes), sizes


def image(stamp, frame_id, height, width, encoding, is_bigendian, step, data):
    """Serialize an Image; ``data`` is the pixel bytes."""
    template, _ = _image_template(frame_id, height, width, encoding, is_bigendian, step,
                                  len(data))
    return template.write((_TIME.pack(*stamp), data))


# Image layouts seen before, bounded (a foreign sender cannot grow it): a
# stream of one camera's images repeats one layout.
_IMAGE_LAYOUTS = {}
_KNOWN_LAYOUTS_MAX = 16


@decoder
def read_image(data):
    """Return an Image-like object (``data`` a view of the pixels) from bytes."""
    data = _as_bytes(data)
    for (template, sizes), fields in _IMAGE_LAYOUTS.items():
        if template.matches(data, sizes):
            sec, nanosec = _TIME.unpack_from(data, template.offsets[0])
            start = template.offsets[1]
            frame_id, height, width, encoding, is_bigendian, step = fields
            return types.SimpleNamespace(
                header=types.SimpleNamespace(
                    stamp=types.SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=frame_id),
                height=height, width=width, encoding=encoding, is_bigendian=is_bigendian,
                step=step, data=memoryview(data)[start:start + sizes[1]])
    msg = deserialize(data, IMAGE)
    if len(_IMAGE_LAYOUTS) < _KNOWN_LAYOUTS_MAX and data[:2] == CDR_LE:
        fields = (msg.header.frame_id, msg.height, msg.width, msg.encoding,
                  msg.is_bigendian, msg.step)
        _IMAGE_LAYOUTS.setdefault(_image_template(*fields, len(msg.data)), fields)
    return msg


# --- sensor_msgs/PointCloud2 -----------------------------------------------------------

def point_cloud(stamp, frame_id, height, width, fields, is_bigendian, point_step, row_step,
                data, is_dense):
    """Serialize a PointCloud2; ``fields`` is ``[(name, offset, datatype, count)]``."""
    import numpy as np
    field = _TYPES['sensor_msgs/msg/PointField']
    return serialize(_TYPES[POINT_CLOUD](
        header=_header(stamp, frame_id), height=height, width=width,
        fields=[field(name=n, offset=o, datatype=t, count=c) for n, o, t, c in fields],
        is_bigendian=bool(is_bigendian), point_step=point_step, row_step=row_step,
        data=np.frombuffer(data, dtype=np.uint8), is_dense=bool(is_dense)), POINT_CLOUD)


@decoder
def read_point_cloud(data):
    """Return a PointCloud2-like object (``data`` a uint8 array) from bytes."""
    return deserialize(data, POINT_CLOUD)


# --- diagnostic_msgs/DiagnosticArray ---------------------------------------------------

def diagnostic_array(stamp, frame_id, statuses):
    """
    Serialize a DiagnosticArray.

    ``statuses`` is ``[(level, name, message, hardware_id, [(key, value), ...])]``.
    """
    status, key_value = _TYPES['diagnostic_msgs/msg/DiagnosticStatus'], \
        _TYPES['diagnostic_msgs/msg/KeyValue']
    # rosbags holds a ``byte`` as a signed int8; the level is an octet (0-255).
    return serialize(_TYPES[DIAGNOSTIC_ARRAY](header=_header(stamp, frame_id), status=[
        status(level=level - 256 if level > 127 else level, name=name, message=message,
               hardware_id=hardware_id, values=[key_value(key=k, value=v) for k, v in values])
        for level, name, message, hardware_id, values in statuses]), DIAGNOSTIC_ARRAY)


@decoder
def read_diagnostic_array(data, limits=None):
    """
    Return a DiagnosticArray-like object from bytes; larger ones than any of ours unread.

    ``limits`` (:class:`DiagnosticLimits`, default :data:`DIAGNOSTIC_LIMITS`)
    are checked on the bytes first (:func:`check_diagnostic_array`).
    """
    data = check_diagnostic_array(data, limits or DIAGNOSTIC_LIMITS)
    msg = deserialize(data, DIAGNOSTIC_ARRAY)
    for status in msg.status:
        if isinstance(status.level, int):   # rosbags' signed int8 -> the octet's value
            status.level &= 0xff
    return msg


# --- bounds read off the bytes, before anything is decoded ---------------------------
# Plain CDR (little- or big-endian) aligns each primitive to its size, counted
# from the end of the 4-byte encapsulation header; a string is a uint32 length
# (its NUL included) and its bytes, a sequence a uint32 count and its items.

_U32 = {CDR_LE: struct.Struct('<I'), CDR_BE: struct.Struct('>I')}


def _bounded(data, max_bytes, what):
    """Return ``data`` (bytes) unless it is longer than ``max_bytes``: refused unread."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise DecodeError(f'expected serialized bytes, got {type(data).__name__}')
    if len(data) > max_bytes:
        raise DecodeError(f'{what} of {len(data)} bytes refused unread (at most {max_bytes})')
    return _as_bytes(data)


class _Scan:
    """A cursor over plain CDR that reads fixed fields and lengths, copying nothing."""

    __slots__ = ('data', 'at', 'u32', 'what')

    def __init__(self, data, what):
        self.data, self.what, self.at = data, what, _ENCAPSULATION
        self.u32 = _U32[data[:2]]

    def need(self, size):
        if size > len(self.data) - self.at:
            raise DecodeError(f'{self.what} truncated: {size} bytes needed at byte '
                              f'{self.at}, {max(len(self.data) - self.at, 0)} there')

    def uint32(self):
        self.at += -(self.at - _ENCAPSULATION) % 4
        self.need(4)
        value, = self.u32.unpack_from(self.data, self.at)
        self.at += 4
        return value

    def octet(self):
        self.need(1)
        self.at += 1
        return self.data[self.at - 1]

    def count(self, limit, what, item_bytes):
        """Read a sequence's length; refuse more than ``limit`` items, or more than fit."""
        count = self.uint32()
        if count > limit:
            raise DecodeError(f'{self.what} with {count} {what} refused unread (at most '
                              f'{limit})')
        self.need(count * item_bytes)
        return count

    def skip(self, limit, what):
        """Step over a string (or a byte sequence); refuse one over ``limit`` bytes."""
        length = self.uint32()
        if limit is not None and length > limit + 1:
            raise DecodeError(f'{self.what}: a {what} of {length - 1} bytes refused unread '
                              f'(at most {limit})')
        self.need(length)
        self.at += length
        return self.at - length, length

    def text(self, limit, what):
        start, length = self.skip(limit, what)
        return self.data[start:start + max(length - 1, 0)].decode(errors='replace')

    def header(self):
        self.uint32()
        self.uint32()
        self.skip(None, 'frame_id')


def _scan(data, max_bytes, what):
    """Return a :class:`_Scan` of ``data`` after the size check; None for another encapsulation."""
    data = _bounded(data, max_bytes, what)
    if len(data) < _ENCAPSULATION:
        raise DecodeError(f'{len(data)} bytes: shorter than the CDR encapsulation header')
    return _Scan(data, what) if data[:2] in _U32 else None


@decoder
def image_layout(data, max_bytes):
    """
    Return an Image's layout read off its bytes, without its pixels; None if not plain CDR.

    ``SimpleNamespace(height, width, encoding, is_bigendian, step, size)``,
    ``size`` the length of ``data``'s pixel sequence (all there). Bytes over
    ``max_bytes`` are refused unread; another encapsulation (None) is only
    size-checked.
    """
    scan = _scan(data, max_bytes, 'Image')
    if scan is None:
        return None
    scan.header()
    height, width = scan.uint32(), scan.uint32()
    encoding = scan.text(64, 'encoding')
    is_bigendian = scan.octet()
    step = scan.uint32()
    _, size = scan.skip(None, 'data')
    return types.SimpleNamespace(height=height, width=width, encoding=encoding,
                                 is_bigendian=is_bigendian, step=step, size=size)


# PointField: name (at least its length and NUL), offset, datatype, count.
_POINT_FIELD_MIN_BYTES = 4 + 1 + 4 + 1 + 4
MAX_POINT_FIELDS = 64


@decoder
def point_cloud_layout(data, max_bytes):
    """
    Return a PointCloud2's layout read off its bytes, without its points; None if not plain CDR.

    ``SimpleNamespace(height, width, fields, is_bigendian, point_step,
    row_step, size)``: ``fields`` as ``((name, offset, datatype, count), ...)``,
    ``size`` the length of its data (all there). Bytes over ``max_bytes``
    are refused unread.
    """
    scan = _scan(data, max_bytes, 'PointCloud2')
    if scan is None:
        return None
    scan.header()
    height, width = scan.uint32(), scan.uint32()
    fields = []
    for _ in range(scan.count(MAX_POINT_FIELDS, 'fields', _POINT_FIELD_MIN_BYTES)):
        name = scan.text(256, 'field name')
        offset = scan.uint32()
        datatype = scan.octet()
        fields.append((name, offset, datatype, scan.uint32()))
    is_bigendian = scan.octet()
    point_step, row_step = scan.uint32(), scan.uint32()
    _, size = scan.skip(None, 'data')
    return types.SimpleNamespace(height=height, width=width, fields=tuple(fields),
                                 is_bigendian=is_bigendian, point_step=point_step,
                                 row_step=row_step, size=size)


@dataclasses.dataclass(frozen=True)
class DiagnosticLimits:
    """What a topic's DiagnosticArray may hold, checked on its bytes before decoding."""

    max_bytes: int = MAX_DIAGNOSTIC_BYTES
    statuses: int = MAX_DIAGNOSTIC_ITEMS     # statuses in the array
    values: int = MAX_DIAGNOSTIC_ITEMS       # key / value pairs in one status
    string: int = None                      # bytes of any one string; None: max_bytes only


DIAGNOSTIC_LIMITS = DiagnosticLimits()
# DiagnosticStatus: level, name, message, hardware_id (a length and a NUL
# each, at least) and the values' count; KeyValue: two strings.
_STATUS_MIN_BYTES = 1 + 3 * 5 + 4
_KEY_VALUE_MIN_BYTES = 2 * 5


@decoder
def check_diagnostic_array(data, limits=DIAGNOSTIC_LIMITS):
    """
    Return ``data`` (bytes) if the DiagnosticArray in it is within ``limits``, else refuse it.

    Reads only the lengths (statuses, values, strings), at their offsets, and
    stops at the first one over its bound: a message of 100,000 statuses
    costs a size check, not 100,000 objects. Another encapsulation is only
    size-checked (rclpy decodes it).
    """
    scan = _scan(data, limits.max_bytes, 'DiagnosticArray')
    if scan is None:
        return _as_bytes(data)
    scan.header()
    string = limits.string
    for _ in range(scan.count(limits.statuses, 'statuses', _STATUS_MIN_BYTES)):
        scan.octet()
        for what in ('name', 'message', 'hardware_id'):
            scan.skip(string, what)
        for _ in range(scan.count(limits.values, 'values in a status', _KEY_VALUE_MIN_BYTES)):
            scan.skip(string, 'key')
            scan.skip(string, 'value')
    return scan.data
