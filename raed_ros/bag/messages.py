"""
Decode the graph's recorded messages with rosbags, per the README's contracts.

Pure Python (rosbags' CDR deserializer and numpy): the same meaning the nodes
give these messages (:mod:`raed_ros.nodes.convert`), without ROS. Each
decoder raises ``ValueError`` saying what is wrong; the analysis logs and
skips such a message, as a node would.
"""

import json
import struct

import numpy as np

from raed_ros import paper
from raed_ros.bag import graph
from raed_ros.bag.writer import typestore
from raed_ros.contract import image_layout

NANOSECONDS = 10 ** 9
_FLOAT64, _INT32, _UINT8, _UINT32, _FLOAT32 = 8, 5, 2, 6, 7
_NUMPY_TYPES = {_FLOAT64: '<f8', _INT32: '<i4', _UINT8: 'u1', _UINT32: '<u4', _FLOAT32: '<f4'}


def deserialize(data, msgtype):
    """Return the rosbags message of serialized ``data``; ValueError if it does not parse."""
    try:
        return typestore().deserialize_cdr(data, msgtype)
    except Exception as error:   # noqa: B902 - any parse failure means a bad message
        raise ValueError(f'{msgtype}: does not deserialize ({type(error).__name__}: {error})') \
            from None


def stamp_id(stamp):
    """Return the episode id a ``header.stamp`` encodes."""
    if stamp.sec < 0 or stamp.nanosec >= NANOSECONDS:
        raise ValueError(f'stamp {stamp.sec}.{stamp.nanosec:09d} encodes no episode id')
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def header_stamp_id(data):
    """
    Return the episode id in ``header.stamp`` of serialized ``data``, without decoding it.

    Every message with a ``std_msgs/Header`` first (JointState, Image ...)
    holds the stamp right after the 4-byte CDR encapsulation header; a few
    bytes read instead of a deserialisation (~1 us), for the recorder.
    """
    if len(data) < 12 or data[1] not in (0, 1):
        raise ValueError('not a CDR message with a header')
    order = '<' if data[1] == 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    if sec < 0 or nanosec >= NANOSECONDS:
        raise ValueError(f'stamp {sec}.{nanosec:09d} encodes no episode id')
    return sec * NANOSECONDS + nanosec


def joint_state(data):
    """Return ``(episode_id, names, angles)`` of a controller command."""
    msg = deserialize(data, graph.JOINT_STATE)
    positions = np.asarray(msg.position, dtype=np.float64)
    if len(msg.name) != len(positions):
        raise ValueError(f'JointState: {len(msg.name)} names, {len(positions)} positions')
    return stamp_id(msg.header.stamp), list(msg.name), positions


def angles_to_controller(angles):
    """Return controller values in [0, 1] for joint angles (to within an ulp)."""
    return np.clip((np.asarray(angles, dtype=np.float64) / paper.JOINT_LIMIT + 1.0) / 2.0,
                   0.0, 1.0)


def image(data):
    """Return ``(episode_id, observation (40, 40) float32)`` of an observation Image."""
    msg = deserialize(data, graph.IMAGE)
    observation = image_layout.observation(msg.height, msg.width, msg.encoding,
                                           msg.is_bigendian, msg.step, msg.data)
    return stamp_id(msg.header.stamp), observation


def _cloud_rows(msg):
    names = [f.name for f in msg.fields]
    dtype = np.dtype({'names': names,
                      'formats': [_NUMPY_TYPES.get(f.datatype, 'u1') for f in msg.fields],
                      'offsets': [f.offset for f in msg.fields], 'itemsize': msg.point_step})
    data = np.asarray(msg.data, dtype=np.uint8)
    if len(data) != msg.point_step * msg.width * msg.height:
        raise ValueError('PointCloud2: data size does not match its points')
    return np.frombuffer(data.tobytes(), dtype=dtype)


def ground_truths(data):
    """
    Return ``[(episode_id, final_positions, moved, trajectory or None)]`` of a cloud.

    Both layouts of the contract: a chunk (rows stamped with their episode)
    and one episode (its id in ``header.stamp``).
    """
    msg = deserialize(data, graph.POINT_CLOUD)
    names = [f.name for f in msg.fields]
    if names[:4] != ['x', 'y', 'object', 'moved'] or msg.is_bigendian:
        raise ValueError(f'ground truth cloud: fields {names}')
    rows = _cloud_rows(msg)
    if not len(rows):
        raise ValueError('ground truth cloud: no points')
    if 'episode_sec' in names:
        ids = rows['episode_sec'].astype(np.int64) * NANOSECONDS \
            + rows['episode_nanosec'].astype(np.int64)
    else:
        ids = np.full(len(rows), stamp_id(msg.header.stamp), dtype=np.int64)
    bounds = [0] + (np.flatnonzero(np.diff(ids)) + 1).tolist() + [len(rows)]
    xy = np.stack([rows['x'], rows['y']], axis=1).astype(np.float64)
    truths = []
    for start, end in zip(bounds[:-1], bounds[1:]):
        objects = rows['object'][start:end]
        count = int(np.sum(objects >= 0))
        if count == 0 or not np.array_equal(objects[:count], np.arange(count)):
            raise ValueError(f'ground truth cloud, episode {ids[start]}: object rows out of order')
        trajectory = xy[start + count:end].copy() if end - start > count else None
        truths.append((int(ids[start]), xy[start:start + count].copy(),
                       rows['moved'][start:start + count] != 0, trajectory))
    if len({t[0] for t in truths}) != len(truths):
        raise ValueError('ground truth cloud: the rows of an episode are not contiguous')
    return truths


def distractions(data):
    """Return ``[(episode_id, distraction dict or None)]`` of a verdict / applied message."""
    msg = deserialize(data, graph.DIAGNOSTIC_ARRAY)
    if not msg.status:
        raise ValueError('distraction message without status')
    verdicts = []
    for index, status in enumerate(msg.status):
        if status.name == 'distractions':
            for pair in status.values:
                value = None if pair.value == 'none' else json.loads(pair.value)
                verdicts.append((int(pair.key), value))
        elif status.name == 'distraction':
            fields = {kv.key: kv.value for kv in status.values}
            episode = fields.pop('episode', None)
            episode = int(episode) if episode is not None else stamp_id(msg.header.stamp)
            value = None if status.message == 'none' else \
                {k: json.loads(v) for k, v in fields.items()}
            verdicts.append((episode, value))
        else:
            raise ValueError(f'status {index}: named {status.name!r}')
    return verdicts


def bds(data):
    """Return the collection's BDs (N, 2) float32 of a ``collection/bds`` cloud."""
    msg = deserialize(data, graph.POINT_CLOUD)
    rows = _cloud_rows(msg)
    return np.stack([rows['x'], rows['y']], axis=1).astype(np.float32)


def diagnostics(data):
    """Return the ``aurora`` status values of a ``diagnostics`` message as a dict of strings."""
    msg = deserialize(data, graph.DIAGNOSTIC_ARRAY)
    for status in msg.status:
        if status.name == 'aurora':
            return {kv.key: kv.value for kv in status.values}
    raise ValueError('diagnostics without an aurora status')
