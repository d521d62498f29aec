"""
The serialized (CDR) form of the episode topics' standard messages.

rclpy turns every message it publishes or takes into a Python object field by
field: 30-100 us a message here, most of what a 256-episode batch costs on the
graph (about five messages per episode). The nodes therefore publish bytes
(``Publisher.publish(bytes)``) and take raw bytes (``raw=True``
subscriptions), writing and reading the few types of the episode topics
here: ``sensor_msgs/JointState``, ``sensor_msgs/Image``,
``sensor_msgs/PointCloud2`` and ``diagnostic_msgs/DiagnosticArray``.

The bytes are the standard ROS 2 serialization of these types (plain CDR,
little-endian, as rmw_fastrtps_cpp writes it): every other client, typed
rclpy, RViz or ``ros2 topic echo``, sees ordinary messages, and the tests
check both directions against ``rclpy.serialization``. Reading returns light
objects with the messages' field names, which :mod:`raed_ros.nodes.convert`
decodes like typed messages. Bytes in another encapsulation (big-endian,
XCDR2) are handed to ``rclpy.serialization.deserialize_message``; bytes that
do not parse raise ``ValueError``.
"""

import functools
import struct
import types

# Encapsulation header of plain little-endian CDR (CDR_LE), then two option bytes.
CDR_LE = b'\x00\x01'
_HEADER = CDR_LE + b'\x00\x00'
_ORIGIN = len(_HEADER)     # CDR alignment counts from the end of the header
_U32 = struct.Struct('<I')
_U32_PAIR = struct.Struct('<II')
_STAMP = struct.Struct('<iI')
_PAD = bytes(8)


class _Writer:
    """Append CDR fields to a buffer, aligning each to its size."""

    __slots__ = ('buffer',)

    def __init__(self):
        self.buffer = bytearray(_HEADER)

    def align(self, size):
        pad = -(len(self.buffer) - _ORIGIN) % size
        if pad:
            self.buffer += _PAD[:pad]

    def u8(self, value):
        self.buffer.append(value)

    def u32(self, value):
        self.align(4)
        self.buffer += _U32.pack(value)

    def string(self, text):
        self.align(4)
        self.buffer += _string_bytes(text)

    def block(self, data):
        """Append bytes written by :func:`_block` (4-byte aligned content)."""
        self.align(4)
        self.buffer += data

    def header(self, stamp, frame_id):
        self.align(4)
        self.buffer += _STAMP.pack(*stamp)
        self.buffer += _string_bytes(frame_id)

    def result(self):
        return bytes(self.buffer)


@functools.lru_cache(maxsize=256)
def _string_bytes(text):
    data = text.encode()
    return _U32.pack(len(data) + 1) + data + b'\x00'


def _block(write):
    """
    Return the bytes ``write(writer)`` appends, for a part that only needs 4-byte alignment.

    Such a part serializes the same wherever it starts on a 4-byte boundary,
    so constant parts (joint names, point fields) are written once and reused.
    """
    writer = _Writer()
    write(writer)
    return bytes(writer.buffer[_ORIGIN:])


# Readers work on (data, position) with position an absolute offset into the
# bytes; alignment counts from _ORIGIN (for 4 and fewer bytes that is the same
# as from 0, since _ORIGIN is 4). Running past the end raises ValueError.

def _align8(position):
    return position + (-(position - _ORIGIN) % 8)


def _u32(data, position):
    position += -position % 4
    return _U32.unpack_from(data, position)[0], position + 4


def _string(data, position):
    position += -position % 4
    size = _U32.unpack_from(data, position)[0]
    start = position + 4
    end = start + size
    if size == 0:
        return '', end
    if end > len(data) or data[end - 1] != 0:
        raise ValueError('string truncated or not terminated')
    return bytes(data[start:end - 1]).decode(), end


def _header(data, position=_ORIGIN):
    sec, nanosec = _STAMP.unpack_from(data, position)
    frame_id, position = _string(data, position + 8)
    return types.SimpleNamespace(stamp=types.SimpleNamespace(sec=sec, nanosec=nanosec),
                                 frame_id=frame_id), position


def _sequence(data, position, item_size):
    """Return ``(memoryview of the items' bytes, position after)``."""
    count, position = _u32(data, position)
    if count and item_size == 8:
        position = _align8(position)
    end = position + count * item_size
    if end > len(data):
        raise ValueError('sequence truncated')
    return memoryview(data)[position:end], end


# Constant parts seen before (joint names, point fields, an image's fields between
# stamp and pixels): their bytes -> parsed value. A stream of one node's messages
# repeats the same few, so matching the bytes replaces parsing them field by
# field. Bounded: foreign senders cannot grow it.
_NAME_BLOCKS, _FIELD_BLOCKS, _IMAGE_BLOCKS = {}, {}, {}
_KNOWN_BLOCKS_MAX = 16


def _known_block(data, position, known, read):
    """
    Return ``read(data, position)`` (a hashable value, position after) for a 4-aligned part.

    Such a part reads the same wherever it starts on a 4-byte boundary (only
    4-byte and smaller fields), so its bytes identify its value.
    """
    position += -position % 4
    for block, (value, size) in known.items():
        if data.startswith(block, position):
            return value, position + size
    value, end = read(data, position)
    if len(known) < _KNOWN_BLOCKS_MAX:
        known[bytes(data[position:end])] = (value, end - position)
    return value, end


def _parse(data, msg_type, read):
    """Read ``data`` with ``read(data)``; other encapsulations go to rclpy."""
    if not isinstance(data, bytes):
        if not isinstance(data, (bytearray, memoryview)):
            raise ValueError(f'expected serialized bytes, got {type(data).__name__}')
        data = bytes(data)
    if data[:2] != CDR_LE:
        from rclpy.serialization import deserialize_message
        try:
            return deserialize_message(bytes(data), msg_type)
        except Exception as error:   # rclpy raises its own error types here
            raise ValueError(f'undecodable message: {error}') from error
    try:
        return read(data)
    except (struct.error, IndexError, UnicodeDecodeError) as error:
        raise ValueError(f'malformed message: {error}') from error


# --- sensor_msgs/JointState ---------------------------------------------------------

def joint_state(stamp, names, positions):
    """
    Serialize a JointState with ``names`` and ``positions`` (bytes of float64).

    ``stamp`` is ``(sec, nanosec)``; frame_id, velocity and effort stay empty.
    """
    # The positions (if any) start 8-aligned and fill whole 8-byte words, so
    # the two empty sequences after them need no padding.
    return b''.join((_HEADER, _STAMP.pack(*stamp), _joint_state_fields(tuple(names)),
                     positions, _EMPTY_SEQUENCES))


_EMPTY_SEQUENCES = bytes(8)   # velocity and effort: two zero counts


@functools.lru_cache(maxsize=16)
def _joint_state_fields(names):
    """Return the bytes between a JointState's stamp and its positions."""
    writer = _Writer()
    writer.header((0, 0), '')
    writer.block(_names_block(names))
    writer.u32(len(names))
    if names:
        writer.align(8)   # float64 items; an empty sequence is not aligned
    return _after_stamp(writer)


def _after_stamp(writer):
    """
    Return what ``writer`` holds after the header's stamp.

    The stamp (8 bytes) sits at a fixed, aligned place, so the fields after it
    serialize the same for every stamp and can be written once.
    """
    return bytes(writer.buffer[_ORIGIN + _STAMP.size:])


@functools.lru_cache(maxsize=16)
def _names_block(names):
    def write(writer):
        writer.u32(len(names))
        for name in names:
            writer.string(name)
    return _block(write)


def _read_joint_state(data):
    header, position = _header(data)
    names, position = _known_block(data, position, _NAME_BLOCKS, _read_names)
    names = list(names)
    sequences = []
    for _ in range(3):
        values, position = _sequence(data, position, 8)
        sequences.append(values.cast('d'))
    return types.SimpleNamespace(header=header, name=names, position=sequences[0],
                                 velocity=sequences[1], effort=sequences[2])


def _read_names(data, position):
    count, position = _u32(data, position)
    names = []
    for _ in range(count):
        name, position = _string(data, position)
        names.append(name)
    return tuple(names), position


def read_joint_state(data):
    """Return a JointState-like object (``position`` a float memoryview) from bytes."""
    from sensor_msgs.msg import JointState
    return _parse(data, JointState, _read_joint_state)


def joint_state_positions(data, names):
    """
    Return ``(stamp, positions)`` of bytes exactly as :func:`joint_state` writes them, else None.

    The commands of a batch all share one layout: empty frame_id, these
    ``names``, as many positions, empty velocity and effort. Bytes that are
    that layout byte for byte, but for stamp and positions, read as a
    fixed-offset struct; anything else (None) goes to :func:`read_joint_state`.
    """
    layout = _joint_state_layout(tuple(names))
    fields, positions, size = layout
    if not isinstance(data, bytes) or len(data) != size or not data.startswith(_HEADER) \
            or not data.startswith(fields, _ORIGIN + _STAMP.size) \
            or not data.endswith(_EMPTY_SEQUENCES):
        return None
    return (_STAMP.unpack_from(data, _ORIGIN),
            positions.unpack_from(data, _ORIGIN + _STAMP.size + len(fields)))


@functools.lru_cache(maxsize=16)
def _joint_state_layout(names):
    fields = _joint_state_fields(names)
    size = _ORIGIN + _STAMP.size + len(fields) + 8 * len(names) + len(_EMPTY_SEQUENCES)
    return fields, struct.Struct(f'<{len(names)}d'), size


def read_header(data, msg_type):
    """Return only the ``header`` of a serialized message of a type that starts with one."""
    def read(data):
        return types.SimpleNamespace(header=_header(data)[0])
    return _parse(data, msg_type, read)


# --- sensor_msgs/Image ---------------------------------------------------------------

def image(stamp, frame_id, height, width, encoding, is_bigendian, step, data):
    """Serialize an Image; ``data`` is the pixel bytes."""
    return b''.join((_HEADER, _STAMP.pack(*stamp), _image_fields(
        frame_id, height, width, encoding, is_bigendian, step, len(data)), data))


@functools.lru_cache(maxsize=64)
def _image_fields(frame_id, height, width, encoding, is_bigendian, step, size):
    """Return the bytes between an Image's stamp and its pixels."""
    writer = _Writer()
    writer.header((0, 0), frame_id)
    writer.u32(height)
    writer.u32(width)
    writer.string(encoding)
    writer.u8(is_bigendian)
    writer.u32(step)
    writer.u32(size)   # the pixels' count; bytes need no alignment
    return _after_stamp(writer)


def _read_image(data):
    sec, nanosec = _STAMP.unpack_from(data, _ORIGIN)
    # Everything between stamp and pixel count is the same for one camera's stream.
    (frame_id, height, width, encoding, is_bigendian, step), position = _known_block(
        data, _ORIGIN + _STAMP.size, _IMAGE_BLOCKS, _read_image_layout)
    pixels, _ = _sequence(data, position, 1)
    header = types.SimpleNamespace(stamp=types.SimpleNamespace(sec=sec, nanosec=nanosec),
                                   frame_id=frame_id)
    return types.SimpleNamespace(header=header, height=height, width=width,
                                 encoding=encoding, is_bigendian=is_bigendian, step=step,
                                 data=pixels)


def _read_image_layout(data, position):
    frame_id, position = _string(data, position)
    position += -position % 4
    height, width = _U32_PAIR.unpack_from(data, position)
    encoding, position = _string(data, position + 8)
    is_bigendian = data[position]
    step, position = _u32(data, position + 1)
    return (frame_id, height, width, encoding, is_bigendian, step), position


def read_image(data):
    """Return an Image-like object (``data`` a memoryview of the pixels) from bytes."""
    from sensor_msgs.msg import Image
    return _parse(data, Image, _read_image)


# --- sensor_msgs/PointCloud2 -----------------------------------------------------------

def point_cloud(stamp, frame_id, height, width, fields, is_bigendian, point_step, row_step,
                data, is_dense):
    """Serialize a PointCloud2; ``fields`` is ``[(name, offset, datatype, count)]``."""
    return b''.join((_HEADER, _STAMP.pack(*stamp), _point_cloud_fields(
        frame_id, height, width, tuple(fields), bool(is_bigendian), point_step, row_step,
        len(data)), data, b'\x01' if is_dense else b'\x00'))


@functools.lru_cache(maxsize=64)
def _point_cloud_fields(frame_id, height, width, fields, is_bigendian, point_step, row_step,
                        size):
    """Return the bytes between a PointCloud2's stamp and its data."""
    writer = _Writer()
    writer.header((0, 0), frame_id)
    writer.u32(height)
    writer.u32(width)
    writer.block(_fields_block(fields))
    writer.u8(is_bigendian)
    writer.u32(point_step)
    writer.u32(row_step)
    writer.u32(size)   # the data's count; bytes need no alignment
    return _after_stamp(writer)


@functools.lru_cache(maxsize=16)
def _fields_block(fields):
    def write(writer):
        writer.u32(len(fields))
        for name, offset, datatype, count in fields:
            writer.string(name)
            writer.u32(offset)
            writer.u8(datatype)
            writer.u32(count)
    return _block(write)


def _read_point_cloud(data):
    header, position = _header(data)
    position += -position % 4
    height, width = _U32_PAIR.unpack_from(data, position)
    fields, position = _known_block(data, position + 8, _FIELD_BLOCKS, _read_fields)
    fields = [types.SimpleNamespace(name=n, offset=o, datatype=t, count=c)
              for n, o, t, c in fields]
    is_bigendian = bool(data[position])
    position += 1
    position += -position % 4
    point_step, row_step = _U32_PAIR.unpack_from(data, position)
    points, position = _sequence(data, position + 8, 1)
    return types.SimpleNamespace(header=header, height=height, width=width, fields=fields,
                                 is_bigendian=is_bigendian, point_step=point_step,
                                 row_step=row_step, data=points, is_dense=bool(data[position]))


def _read_fields(data, position):
    count, position = _u32(data, position)
    fields = []
    for _ in range(count):
        name, position = _string(data, position)
        position += -position % 4
        offset = _U32.unpack_from(data, position)[0]
        datatype = data[position + 4]
        field_count, position = _u32(data, position + 5)
        fields.append((name, offset, datatype, field_count))
    return tuple(fields), position


def read_point_cloud(data):
    """Return a PointCloud2-like object (``data`` a memoryview) from bytes."""
    from sensor_msgs.msg import PointCloud2
    return _parse(data, PointCloud2, _read_point_cloud)


# --- diagnostic_msgs/DiagnosticArray ---------------------------------------------------

def diagnostic_array(stamp, frame_id, statuses):
    """
    Serialize a DiagnosticArray.

    ``statuses`` is ``[(level, name, message, hardware_id, [(key, value), ...])]``.
    """
    writer = _Writer()
    writer.header(stamp, frame_id)
    writer.u32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        writer.u8(level)
        writer.string(name)
        writer.string(message)
        writer.string(hardware_id)
        writer.u32(len(values))
        for key, value in values:
            writer.string(key)
            writer.string(value)
    return writer.result()


def _read_diagnostic_array(data):
    header, position = _header(data)
    count, position = _u32(data, position)
    statuses = []
    for _ in range(count):
        level = data[position:position + 1]   # DiagnosticStatus.level is a byte
        if not level:
            raise ValueError('message truncated')
        name, position = _string(data, position + 1)
        message, position = _string(data, position)
        hardware_id, position = _string(data, position)
        pairs, position = _u32(data, position)
        values = []
        for _ in range(pairs):
            key, position = _string(data, position)
            value, position = _string(data, position)
            values.append(types.SimpleNamespace(key=key, value=value))
        statuses.append(types.SimpleNamespace(level=level, name=name, message=message,
                                              hardware_id=hardware_id, values=values))
    return types.SimpleNamespace(header=header, status=statuses)


def read_diagnostic_array(data):
    """Return a DiagnosticArray-like object from bytes."""
    from diagnostic_msgs.msg import DiagnosticArray
    return _parse(data, DiagnosticArray, _read_diagnostic_array)
