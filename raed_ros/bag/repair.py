"""
``raed repair-bag PATH``: make a bag cut by SIGKILL readable by every rosbag2 reader.

A recorder killed with SIGKILL leaves its bag without ``metadata.yaml`` (rosbags'
``AnyReader`` and ``ros2 bag`` need it) and, for MCAP, without the summary
section and footer (indexed readers need them; the last record may be cut in
half). :mod:`raed_ros.bag.reader` recovers such a bag for the analysis; this
command repairs it on disk, for every other tool:

- MCAP: the file is read as a stream from its start (every complete message,
  in order; no index needed) and written anew, with its schemas, channels
  (QoS included), chunk compression, summary, index and footer, then
  metadata.yaml. The cut file stays beside it as ``<name>.mcap.cut``: nothing
  is ever deleted, and a repair that is run again starts from the cut file.
- sqlite3: the database is opened read-write once, so that sqlite rolls back
  the transaction the kill interrupted (rosbags reads databases as
  immutable and would see its half-written pages); then metadata.yaml is
  built from the committed rows (topics, message counts, start, duration).

Either way metadata.yaml lists every recorded topic (with 0 messages too: the
``raed_ros.topics`` the recorder wrote into ``recording.json``), carries the
recorder's custom data and ``raed_ros.repaired``, and says ``ros_distro: jazzy``.
``PATH`` is a bag directory or a run directory (every ``bag``, ``bag.1`` ...
in it). A complete bag is left alone. Only repair a bag whose recorder is gone.
Exit status 0 (repaired or complete), 2 (no bag there, or unreadable).
"""

import json
import os
import pathlib
import shutil
import sqlite3
import sys
import tempfile

import raed_ros
from raed_ros.bag import reader, writer
from rosbags.rosbag2.metadata import parse_qos
import yaml

CUT_SUFFIX = '.cut'


def add_arguments(parser):
    """Register the options of ``raed repair-bag``."""
    parser.add_argument('path', help='a bag directory, or a run directory holding bag/, '
                                     'bag.1/ ...')


def bag_directories(path):
    """Return the bag directories of ``path`` (itself, or its ``bag``, ``bag.1`` ...)."""
    path = pathlib.Path(path)
    if not path.is_dir():
        raise reader.BagError(f'{path}: no such directory')

    def is_bag(folder):
        return (folder / writer.METADATA).is_file() or any(
            any(folder.glob(pattern)) for pattern in ('*.mcap', '*.db3', '*.mcap' + CUT_SUFFIX))
    if is_bag(path):
        return [path]
    bags = sorted((p for p in path.glob('bag*') if p.is_dir() and is_bag(p)),
                  key=lambda p: (len(p.name), p.name))
    if not bags:
        raise reader.BagError(f'{path}: neither a bag nor a run directory with a bag/')
    return bags


def is_complete(path):
    """Return True when rosbags opens the bag (metadata.yaml and, for MCAP, its summary)."""
    from rosbags.rosbag2 import Reader
    if not (path / writer.METADATA).is_file():
        return False
    try:
        with Reader(path) as bag:
            return bag.message_count >= 0
    except Exception:   # noqa: B902 - rosbags raises many kinds: not readable as it is
        return False


def _recorded_topics(custom):
    """Return ``{topic: msgtype}`` the recorder said it records (``raed_ros.topics``)."""
    try:
        return dict(json.loads(custom.get('raed_ros.topics', '{}')))
    except (ValueError, TypeError):
        return {}


def _repaired_note(what):
    return f'{what} (raed repair-bag, raed_ros {raed_ros.__version__})'


def repair_mcap(path, log=print):
    """Rewrite the MCAP bag ``path`` with summary and footer; keep the cut file."""
    files = sorted(path.glob('*.mcap'))
    cuts = sorted(path.glob('*.mcap' + CUT_SUFFIX))
    # A repair run again starts from the cut file, never from its own output.
    source = cuts[0] if cuts else files[0]
    target = source.with_name(source.name[:-len(CUT_SUFFIX)]) if cuts else source
    custom = reader.sidecar_data(path)
    scanned = reader.Scanned()
    compression = 'none'    # the cut file's chunks were not compressed
    workdir = pathlib.Path(tempfile.mkdtemp(prefix='.repair-', dir=path.parent))
    try:
        rebuilt = workdir / path.name
        messages = reader.scan_mcap(source, scanned)
        first = next(messages, None)     # the schemas, channels and first chunk are read
        if scanned.compressions - {''}:
            compression = sorted(scanned.compressions - {''})[0]
        elif not scanned.compressions and custom.get('raed_ros.compression') in \
                writer.COMPRESSIONS:
            compression = custom['raed_ros.compression']   # no chunk: the recorder's setting
        custom['raed_ros.compression'] = compression
        custom['raed_ros.repaired'] = _repaired_note(
            f'{source.name} was cut (no summary); kept as {target.name}{CUT_SUFFIX}')
        bag = writer.BagWriter(rebuilt, 'mcap', custom, compression=compression)
        stored = {}

        def topic_of(name):
            if name not in stored:
                channel = next(c for c in scanned.channels.values() if c.name == name)
                schema = next((s for s in scanned.schemas.values() if s[0] == channel.msgtype),
                              None)
                try:
                    bag.add_topic(name, channel.msgtype, parse_qos(channel.offered_qos or []),
                                  msgdef=schema[2] if schema else None)
                except Exception as error:   # noqa: B902 - rosbags' type store raises any kind
                    raise reader.BagError(f'{name}: type {channel.msgtype!r} is not one '
                                          f"rosbags' Jazzy type store knows ({error})") from None
                stored[name] = True
            return name

        count = 0
        if first is not None:
            for name, stamp, data in _chain(first, messages):
                bag.write(topic_of(name), stamp, data)
                count += 1
        for channel in list(scanned.channels.values()):
            topic_of(channel.name)
        for name, msgtype in _recorded_topics(custom).items():
            if name not in stored:
                bag.add_topic(name, msgtype, [])
                stored[name] = True
        bag.close()
        if not cuts:
            os.replace(source, target.with_name(target.name + CUT_SUFFIX))
        os.replace(rebuilt / f'{rebuilt.name}.mcap', target)
        document = yaml.safe_load((rebuilt / writer.METADATA).read_text())
        information = document['rosbag2_bagfile_information']
        information['relative_file_paths'] = [target.name]
        for entry in information['files']:
            entry['path'] = target.name
        writer.write_metadata(path / writer.METADATA, document)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    end = 'complete' if scanned.complete else 'cut'
    log(f'{path}: repaired: {count} message(s) on {len(stored)} topic(s) of the {end} file '
        f'{target.name}{CUT_SUFFIX} (kept) into {target.name}, compression {compression}; '
        'metadata.yaml written')
    return count


def _chain(first, rest):
    yield first
    yield from rest


def repair_sqlite(path, log=print):
    """Write metadata.yaml of the sqlite3 bag ``path`` from its committed rows."""
    (file,) = sorted(path.glob('*.db3'))[:1]
    custom = reader.sidecar_data(path)
    try:
        # Read-write: sqlite rolls back what the kill left half-written (a hot journal).
        with sqlite3.connect(file) as db:
            db.execute('SELECT count(*) FROM messages').fetchone()
            topics = db.execute('SELECT id, name, type, serialization_format, '
                                'offered_qos_profiles, type_description_hash FROM topics '
                                'ORDER BY id').fetchall()
            stats = {row[0]: row[1:] for row in db.execute(
                'SELECT topic_id, count(*), min(timestamp), max(timestamp) FROM messages '
                'GROUP BY topic_id')}
        db.close()
    except sqlite3.Error as error:
        raise reader.BagError(f'{file}: unreadable sqlite3 bag: {error}') from None
    listed = {name for _, name, *_ in topics}
    missing = {n: t for n, t in _recorded_topics(custom).items() if n not in listed}
    entries = []
    for topic_id, name, msgtype, serialization, qos, digest in topics:
        entries.append(_topic_entry(name, msgtype, serialization,
                                    yaml.safe_load(qos) if qos else [], digest,
                                    stats.get(topic_id, (0,))[0]))
    for name, msgtype in missing.items():   # listed by the recorder, no row ever committed
        entries.append(_topic_entry(name, msgtype, 'cdr', [],
                                    writer.message_definition(msgtype)[1], 0))
    count = sum(s[0] for s in stats.values())
    start = min((s[1] for s in stats.values()), default=0)
    duration = max((s[2] for s in stats.values()), default=0) - start
    per_message = custom.get('raed_ros.compression') == 'zstd'
    custom['raed_ros.repaired'] = _repaired_note(
        'metadata.yaml rebuilt from the committed rows of a cut sqlite3 bag')
    information = {
        'version': 9, 'storage_identifier': 'sqlite3', 'relative_file_paths': [file.name],
        'duration': {'nanoseconds': duration}, 'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count, 'topics_with_message_count': entries,
        'compression_format': 'zstd' if per_message else '',
        'compression_mode': 'message' if per_message else '',
        'files': [{'path': file.name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': custom or None, 'ros_distro': writer.ROS_DISTRO}
    writer.write_metadata(path / writer.METADATA, {'rosbag2_bagfile_information': information})
    log(f'{path}: repaired: metadata.yaml written for {count} committed message(s) on '
        f'{len(entries)} topic(s) of {file.name}')
    return count


def _topic_entry(name, msgtype, serialization, offered, digest, count):
    return {'topic_metadata': {'name': name, 'type': msgtype,
                               'serialization_format': serialization,
                               'offered_qos_profiles': offered or [],
                               'type_description_hash': digest},
            'message_count': int(count)}


def repair(path, log=print):
    """Repair every bag of ``path``; return ``{bag directory: 'repaired' | 'complete'}``."""
    done = {}
    for bag in bag_directories(path):
        if is_complete(bag):
            log(f'{bag}: complete, nothing to repair')
            done[str(bag)] = 'complete'
            continue
        if any(bag.glob('*.mcap')) or any(bag.glob('*.mcap' + CUT_SUFFIX)):
            repair_mcap(bag, log)
        elif any(bag.glob('*.db3')):
            repair_sqlite(bag, log)
        else:
            raise reader.BagError(f'{bag}: no .mcap or .db3 storage file')
        done[str(bag)] = 'repaired'
    return done


def main(args):
    """Repair the bag(s) of ``args.path``; return 0, or 2 with a message."""
    try:
        repair(args.path, log=lambda line: print(f'raed repair-bag: {line}'))
    except (reader.BagError, OSError) as error:
        print(f'raed repair-bag: {error}', file=sys.stderr)
        return 2
    return 0
