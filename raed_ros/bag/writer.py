"""
A rosbag2 bag (metadata version 9, what Jazzy reads) that survives SIGKILL.

rosbags writes MCAP in chunks of 1 MiB and sqlite3 in one transaction
committed at close, so a killed writer would lose everything since its last
chunk / ever. :class:`BagWriter` therefore closes the pending MCAP chunk and
flushes the file, or commits the sqlite3 transaction, every ``flush_s``
seconds (default 0.5): a killed recorder loses at most the last second.
The run's identity (config, seed, package version, git describe, when
recording started) goes into the bag's ``custom_data`` at close and, for
a bag that never gets closed, into ``recording.json`` beside the storage file
at open; :mod:`raed_ros.bag.reader` reads either.

Compression (``compression``): MCAP chunks zstd (level 1, rosbag2's
``zstd_fast``) or lz4, as rosbag2's MCAP storage writes them (the metadata's
``compression_*`` stay empty; every MCAP reader decompresses chunks);
sqlite3 has no chunks, so ``zstd`` there is rosbag2's per-message
compression (``compression_mode: message``) and lz4 is refused. At close
the metadata (metadata.yaml, the MCAP's embedded copy, the sqlite3 schema
row) says ``ros_distro: jazzy`` where rosbags writes its own name.
"""

import importlib.metadata
import json
import os
import pathlib
import subprocess
import tempfile
import time

import raed_ros
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
COMPRESSIONS = ('zstd', 'lz4', 'none')
ZSTD_LEVEL = 1          # MCAP chunks: rosbag2's zstd_fast; ~1 ms a 640 x 480 frame pair
ROS_DISTRO = 'jazzy'    # what the bags are for (rosbags writes 'rosbags')
METADATA = 'metadata.yaml'
SIDECAR = 'recording.json'
# Flushed this often; the recorder takes its queues and checks every 0.2 s
# (recorder_node.POLL_S), so a kill loses at most 0.7 s of messages.
FLUSH_S = 0.5
# /2: episode ids carry the run's tag (raed_ros.run_identity); /1 had untagged ids.
BAG_FORMAT = 'raed_ros.bag/2'
READABLE_FORMATS = ('raed_ros.bag/1', BAG_FORMAT)
_TYPESTORE = None
_DEFINITIONS = {}


def typestore():
    """Build the Jazzy type store once (message definitions, hashes); return it."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def definitions_cache():
    """Return the file caching message definitions for this rosbags version (a temp file)."""
    rosbags_version = importlib.metadata.version('rosbags')
    return pathlib.Path(tempfile.gettempdir()) / f'raed_ros_msgdefs_rosbags_{rosbags_version}.json'


def message_definition(msgtype):
    """
    Return ``(msgdef, rihs01)`` of ``msgtype``: what rosbags writes for it in a bag.

    Building the Jazzy type store imports rosbags' message modules of every
    ROS release (~0.1 s of CPU), which a recorder would spend while the run
    it records needs the cores. The four types the graph records are computed
    from it once per rosbags version and kept in :func:`definitions_cache`; a
    missing or unreadable cache is rebuilt from the type store.
    """
    if msgtype not in _DEFINITIONS:
        cache = definitions_cache()
        try:
            _DEFINITIONS.update({name: tuple(pair) for name, pair in
                                 json.loads(cache.read_text()).items()})
        except (OSError, ValueError, TypeError, AttributeError):
            pass
    if msgtype not in _DEFINITIONS:
        store = typestore()
        _DEFINITIONS[msgtype] = (store.generate_msgdef(msgtype, ros_version=2)[0],
                                 store.hash_rihs01(msgtype))
        handle, temporary = tempfile.mkstemp(dir=cache.parent, suffix='.json')
        with os.fdopen(handle, 'w') as stream:
            json.dump(_DEFINITIONS, stream)
        os.replace(temporary, cache)
    return _DEFINITIONS[msgtype]


def git_describe():
    """Return ``git describe`` of the package's source tree, or ``unknown`` outside git."""
    source = pathlib.Path(raed_ros.__file__).resolve().parents[1]
    try:
        done = subprocess.run(['git', 'describe', '--always', '--dirty', '--tags'],
                              cwd=source, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return done.stdout.strip() if done.returncode == 0 and done.stdout.strip() else 'unknown'


def run_identity(run_config_document, seed, **extra):
    """Return the custom data a bag of this package carries (all strings)."""
    data = {'raed_ros.format': BAG_FORMAT, 'raed_ros.version': raed_ros.__version__,
            'raed_ros.git_describe': git_describe(), 'raed_ros.config': run_config_document,
            'raed_ros.seed': str(seed)}
    data.update({f'raed_ros.{key}': str(value) for key, value in extra.items()})
    return data


def free_path(path):
    """Return ``path``, or ``path.1``, ``path.2`` ... when it exists (a restarted recorder)."""
    path = pathlib.Path(path)
    candidate, index = path, 0
    while candidate.exists():
        index += 1
        candidate = path.with_name(f'{path.name}.{index}')
    return candidate


def check_compression(storage, compression):
    """Raise ValueError unless ``compression`` suits ``storage`` (lz4 is for MCAP only)."""
    if storage not in STORAGES:
        raise ValueError(f'storage: expected one of {sorted(STORAGES)}, got {storage!r}')
    if compression not in COMPRESSIONS:
        raise ValueError(f'compression: expected one of {list(COMPRESSIONS)}, got '
                         f'{compression!r}')
    if storage == 'sqlite3' and compression == 'lz4':
        raise ValueError('compression lz4: sqlite3 bags compress message by message, and '
                         'rosbag2 does that with zstd only; use compression zstd or none, or '
                         'storage mcap')


def _compressor(compression):
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.compress
    try:
        from compression import zstd
    except ImportError:
        from backports import zstd
    return lambda data: zstd.compress(data, ZSTD_LEVEL)


def jazzy_metadata(text):
    """Return the YAML ``text`` of a bag's information with ``ros_distro`` set to jazzy."""
    document = yaml.safe_load(text)
    information = document.get('rosbag2_bagfile_information', document)
    information['ros_distro'] = ROS_DISTRO
    return yaml.safe_dump(document, default_flow_style=False)


def write_metadata(path, document):
    """Write ``document`` (``{'rosbag2_bagfile_information': ...}``) as ``path``, atomically."""
    temporary = path.with_name(path.name + '.tmp')
    temporary.write_text(yaml.safe_dump(document, default_flow_style=False))
    os.replace(temporary, path)


class BagWriter:
    """Write serialized messages into a new bag directory, flushed once a second."""

    def __init__(self, path, storage='mcap', custom_data=None, flush_s=FLUSH_S,
                 compression='none'):
        """
        Create the bag at ``path`` (which must not exist) with ``storage`` mcap | sqlite3.

        ``compression``: zstd | lz4 (MCAP chunks; sqlite3: zstd per message) | none.
        """
        check_compression(storage, compression)
        self.path = pathlib.Path(path)
        self.storage = storage
        self.compression = compression
        self.flush_s = float(flush_s)
        self.custom_data = dict(custom_data or {})
        self.custom_data.setdefault('raed_ros.storage', storage)
        self.custom_data.setdefault('raed_ros.compression', compression)
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST,
                              storage_plugin=STORAGES[storage])
        if compression != 'none':
            self._writer.set_compression(
                CompressionMode.STORAGE if storage == 'mcap' else CompressionMode.MESSAGE,
                CompressionFormat.ZSTD)
        self._writer.open()
        if storage == 'mcap' and compression != 'none':
            # rosbags compresses MCAP chunks with zstd at its default level; this
            # reaches into its storage object (pinned version, see requirements.txt).
            self._writer.storage.compression = compression
            self._writer.storage.compressor = _compressor(compression)
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, str(value))
        self._write_sidecar()
        self.connections = {}
        self.counts = {}
        self._unflushed = 0
        self._last_flush = time.monotonic()

    def _write_sidecar(self):
        temporary = self.path / (SIDECAR + '.tmp')
        temporary.write_text(json.dumps({'custom_data': self.custom_data}, indent=1))
        os.replace(temporary, self.path / SIDECAR)

    def update_custom_data(self, data):
        """Add ``data`` to the custom data (metadata.yaml at close, recording.json now)."""
        for key, value in data.items():
            self.custom_data[key] = str(value)
            self._writer.set_custom_data(key, str(value))
        self._write_sidecar()

    def add_topic(self, topic, msgtype, offered_qos=(), msgdef=None):
        """
        Register ``topic`` of ``msgtype`` with the QoS profiles its publishers offer.

        ``msgdef``: the message definition to store (default: rosbags' for the type).
        """
        if topic in self.connections:
            return self.connections[topic]
        known, rihs01 = message_definition(msgtype)
        msgdef = msgdef or known
        connection = self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01,
                                                 serialization_format='cdr',
                                                 offered_qos_profiles=list(offered_qos))
        self.connections[topic] = connection
        self.counts[topic] = 0
        return connection

    def write(self, topic, timestamp_ns, data):
        """Append one serialized message (bytes exactly as received) to ``topic``."""
        self._writer.write(self.connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1
        self._unflushed += 1

    def write_batch(self, topic, messages):
        """Append ``[(timestamp_ns, bytes)]`` of ``topic``, in order (a recorder's batch)."""
        connection, write = self.connections[topic], self._writer.write
        for timestamp_ns, data in messages:
            write(connection, timestamp_ns, data)
        self.counts[topic] += len(messages)
        self._unflushed += len(messages)

    def maybe_flush(self):
        """Flush when ``flush_s`` passed since the last flush; return True if it did."""
        if time.monotonic() - self._last_flush < self.flush_s:
            return False
        self.flush()
        return True

    def flush(self):
        """
        Make everything written so far durable in the storage file.

        MCAP: close the pending chunk (rosbags closes one only at 1 MiB) and
        flush the file; sqlite3: commit the transaction. This reaches into
        rosbags' storage objects (pinned version, see requirements.txt).
        """
        self._last_flush = time.monotonic()
        storage = self._writer.storage
        if storage is None:
            return
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()
        self._unflushed = 0

    def close(self):
        """
        Write the summary / index and metadata.yaml; the bag is then complete.

        Every topic added is listed, with 0 messages too, and the metadata
        says ``ros_distro: jazzy``: rosbags writes its own name there, in
        metadata.yaml, in the MCAP's copy of it and in the sqlite3 schema row.
        """
        storage = self._writer.storage
        if storage is None:
            return
        write_storage = storage.close

        def close_storage(version, metadata):
            if self.storage == 'sqlite3':
                storage.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
            write_storage(version, jazzy_metadata(metadata).strip())
        storage.close = close_storage
        self._writer.close()
        metadata = self.path / METADATA
        document = yaml.safe_load(metadata.read_text())
        document['rosbag2_bagfile_information']['ros_distro'] = ROS_DISTRO
        write_metadata(metadata, document)

    def __enter__(self):
        """Return the open writer."""
        return self

    def __exit__(self, *exc):
        """Close the bag (also after an error: what was written stays readable)."""
        self.close()
        return False
