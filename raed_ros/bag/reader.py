"""
Read a bag of this package back: topics, offered QoS, custom data, messages.

A closed bag is read with rosbags. A bag whose writer was killed has no
``metadata.yaml`` (and an MCAP file without its summary section, possibly cut
in the middle of a record): it is *recovered* by scanning the storage file
from the start (MCAP) or reading its committed rows (sqlite3), keeping every
complete message, and its custom data comes from ``recording.json``. Either
way callers get the same :class:`Bag`.
"""

import dataclasses
import json
import os
import pathlib
import sqlite3
import struct

from raed_ros.bag.writer import SIDECAR
from rosbags.rosbag2 import Reader

MCAP_MAGIC = b'\x89MCAP0\r\n'
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END, OP_FOOTER = 3, 4, 5, 6, 0x0F, 2


class BagError(ValueError):
    """The path holds no readable bag; the message says what is wrong."""


@dataclasses.dataclass
class Topic:
    """One recorded topic: its type, serialization, offered QoS (YAML text) and count."""

    name: str
    msgtype: str
    serialization_format: str
    offered_qos: object
    count: int = 0


@dataclasses.dataclass
class Bag:
    """A bag's description; :meth:`messages` yields ``(topic, receive_ns, bytes)``."""

    path: pathlib.Path
    storage: str
    custom_data: dict
    topics: dict
    recovered: bool
    _messages: list = dataclasses.field(default_factory=list, repr=False)
    _reader: object = dataclasses.field(default=None, repr=False)

    def messages(self, topics=None):
        """
        Yield ``(topic, receive time ns, serialized bytes)`` in receive-time order.

        Closed or recovered alike (rosbags orders a closed bag by time; a
        recovered one is sorted, ties in file order), so an analysis of a
        recovered bag meets the messages in the order a closed one gives.
        """
        wanted = None if topics is None else set(topics)
        if self._reader is not None:
            connections = [c for c in self._reader.connections
                           if wanted is None or c.topic in wanted]
            if connections:
                for connection, stamp, data in self._reader.messages(connections):
                    yield connection.topic, stamp, data
            return
        for topic, stamp, data in self._messages:
            if wanted is None or topic in wanted:
                yield topic, stamp, data

    def close(self):
        """Release the storage file."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self):
        """Return the open bag."""
        return self

    def __exit__(self, *exc):
        """Close the bag."""
        self.close()
        return False


def storage_file(path):
    """Return ``(storage, file)`` of the bag directory ``path``."""
    for storage, pattern in (('mcap', '*.mcap'), ('sqlite3', '*.db3')):
        files = sorted(path.glob(pattern))
        if files:
            return storage, files[0]
    raise BagError(f'{path}: no .mcap or .db3 storage file: not a rosbag2 bag')


def sidecar_data(path):
    """Return the custom data written at open (``recording.json``), or {}."""
    try:
        return dict(json.loads((path / SIDECAR).read_text()).get('custom_data', {}))
    except (OSError, ValueError, AttributeError):
        return {}


def open_bag(path):
    """Open the bag directory ``path``; recover it if its writer never closed it."""
    path = pathlib.Path(path)
    if not path.is_dir():
        raise BagError(f'{path}: no such bag directory')
    storage, file = storage_file(path)
    if (path / 'metadata.yaml').is_file():
        try:
            return _open_closed(path, storage)
        except Exception as error:   # noqa: B902 - rosbags raises many kinds; recover instead
            reason = f'{type(error).__name__}: {error}'
    else:
        reason = 'no metadata.yaml (the recorder did not close it)'
    bag = _recover_mcap(path, file) if storage == 'mcap' else _recover_sqlite(path, file)
    bag.custom_data.setdefault('raed_ros.recovered', reason)
    return bag


def _open_closed(path, storage):
    reader = Reader(path)
    reader.open()
    topics = {}
    for connection in reader.connections:
        topics[connection.topic] = Topic(connection.topic, connection.msgtype,
                                         connection.ext.serialization_format,
                                         connection.ext.offered_qos_profiles,
                                         connection.msgcount)
    custom = dict(reader.storage.metadata.custom or {}) or sidecar_data(path)
    return Bag(path, storage, custom, topics, False, _reader=reader)


def _string(data, offset):
    (size,) = _U32.unpack_from(data, offset)
    offset += 4
    return bytes(data[offset:offset + size]).decode(), offset + size


def _channel_metadata(data, offset):
    (size,) = _U32.unpack_from(data, offset)
    end, offset, values = offset + 4 + size, offset + 4, {}
    while offset < end:
        key, offset = _string(data, offset)
        values[key], offset = _string(data, offset)
    return values


def _records(data, offset, end):
    """Yield ``(opcode, body)`` of the complete records in ``data[offset:end]``."""
    while offset + 9 <= end:
        opcode = data[offset]
        (length,) = _U64.unpack_from(data, offset + 1)
        start = offset + 9
        if start + length > end:
            return       # cut short by the kill: everything before it is kept
        yield opcode, data[start:start + length]
        offset = start + length


def _decompress(compression, body):
    if compression == '':
        return body
    if compression == 'zstd':
        try:
            from compression import zstd
        except ImportError:
            from backports import zstd
        return zstd.decompress(bytes(body))
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(bytes(body))
    raise BagError(f'MCAP chunk compression {compression!r} is not supported')


@dataclasses.dataclass
class Scanned:
    """What :func:`scan_mcap` found: schemas, channels, chunk compression, end state."""

    schemas: dict = dataclasses.field(default_factory=dict)    # id -> (name, encoding, text)
    channels: dict = dataclasses.field(default_factory=dict)   # id -> Topic
    compressions: set = dataclasses.field(default_factory=set)
    complete: bool = False      # the data section ended with its Data End record


def scan_mcap(file, scanned=None):
    """
    Yield ``(topic, log time ns, bytes)`` of every complete message of an MCAP file, in order.

    Reads the file record by record from the start, as a stream (memory
    mapped: no summary section or index needed), into chunks too, and stops
    at a record cut short (a killed writer). ``scanned`` (a :class:`Scanned`)
    collects the schemas, channels (with their message counts) and chunk
    compressions seen.
    """
    import mmap
    scanned = Scanned() if scanned is None else scanned
    with open(file, 'rb') as stream:
        size = os.fstat(stream.fileno()).st_size
        if size < len(MCAP_MAGIC):
            raise BagError(f'{file}: empty or cut before its MCAP header')
        with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as mapped:
            if mapped[:8] != MCAP_MAGIC:
                raise BagError(f'{file}: not an MCAP file')
            view = memoryview(mapped)
            try:
                yield from _scan(view, scanned)
            finally:
                view.release()


def _scan(data, scanned):
    def visit(opcode, body, depth):
        if opcode == OP_SCHEMA:
            (schema_id,) = _U16.unpack_from(body, 0)
            name, offset = _string(body, 2)
            encoding, offset = _string(body, offset)
            (length,) = _U32.unpack_from(body, offset)
            text = bytes(body[offset + 4:offset + 4 + length]).decode()
            scanned.schemas[schema_id] = (name, encoding, text)
        elif opcode == OP_CHANNEL:
            channel_id, schema_id = struct.unpack_from('<HH', body, 0)
            topic, offset = _string(body, 4)
            encoding, offset = _string(body, offset)
            metadata = _channel_metadata(body, offset)
            name = scanned.schemas.get(schema_id, ('',))[0]
            scanned.channels[channel_id] = Topic(topic, name, encoding,
                                                 metadata.get('offered_qos_profiles', ''))
        elif opcode == OP_MESSAGE:
            channel_id, _, log_time = struct.unpack_from('<HIQ', body, 0)
            channel = scanned.channels.get(channel_id)
            if channel is not None:
                channel.count += 1
                yield channel.name, log_time, bytes(body[22:])
        elif opcode == OP_CHUNK and depth == 0:
            compression, offset = _string(body, 28)
            scanned.compressions.add(compression)
            (size,) = _U64.unpack_from(body, offset)
            inner = memoryview(_decompress(compression, body[offset + 8:offset + 8 + size]))
            for inner_opcode, inner_body in _records(inner, 0, len(inner)):
                yield from visit(inner_opcode, inner_body, depth + 1)
        elif opcode in (OP_DATA_END, OP_FOOTER):
            scanned.complete = True

    for opcode, body in _records(data, 8, len(data)):
        yield from visit(opcode, body, 0)
        if scanned.complete:
            return


def _stamp(message):
    return message[1]


def _recover_mcap(path, file):
    """Scan an MCAP file record by record, without its summary section."""
    scanned = Scanned()
    messages = sorted(scan_mcap(file, scanned), key=_stamp)
    topics = {t.name: t for t in scanned.channels.values()}
    return Bag(path, 'mcap', sidecar_data(path), topics, True, _messages=messages)


def _recover_sqlite(path, file):
    """Read the committed rows of a sqlite3 bag (each commit is a complete transaction)."""
    try:
        with sqlite3.connect(f'file:{file}?mode=ro', uri=True) as db:
            rows = db.execute('SELECT id, name, type, serialization_format, '
                              'offered_qos_profiles FROM topics').fetchall()
            names = {row[0]: row[1] for row in rows}
            topics = {row[1]: Topic(row[1], row[2], row[3], row[4]) for row in rows}
            messages = []
            for topic_id, stamp, data in db.execute(
                    'SELECT topic_id, timestamp, data FROM messages ORDER BY id'):
                name = names.get(topic_id)
                if name is not None:
                    topics[name].count += 1
                    messages.append((name, stamp, bytes(data)))
    except sqlite3.Error as error:
        raise BagError(f'{file}: unreadable sqlite3 bag: {error}') from None
    messages.sort(key=_stamp)
    custom = sidecar_data(path)
    if custom.get('raed_ros.compression') == 'zstd':   # rosbag2's per-message compression
        messages = [(name, stamp, _decompress('zstd', data)) for name, stamp, data in messages]
    return Bag(path, 'sqlite3', custom, topics, True, _messages=messages)
