"""
The codec against rclpy.serialization (the oracle), both ways, on random messages.

For every message type the nodes encode or decode (JointState, Image,
PointCloud2, DiagnosticArray): what :mod:`raed_ros.nodes.wire` writes,
rclpy reads as the same message, and what rclpy writes (with the junk bytes
its ``serialize_message`` leaves after the end), wire reads as the same
fields. Random field values, empty and long sequences, strings of odd
lengths and multi-byte UTF-8. The same for the graph's own encoders in
:mod:`raed_ros.nodes.convert`. Deterministic (``derandomize``).
"""

import array

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from raed_ros.cell import Distraction, GroundTruth
from raed_ros.nodes import convert, wire
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image, JointState, PointCloud2, PointField

ORACLE = settings(max_examples=120, derandomize=True, database=None, deadline=None,
                  suppress_health_check=list(HealthCheck))
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
               max_size=13)
UINT32 = st.integers(0, 2 ** 32 - 1)
FLOAT64 = st.floats(allow_nan=False)
STAMPS = st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), UINT32)


def sequences(items, long=60):
    """Draw an empty, a short or a long sequence of ``items``."""
    return st.one_of(st.just([]), st.lists(items, max_size=5),
                     st.lists(items, min_size=long, max_size=long + 3))


def header(msg, stamp, frame_id):
    """Set ``msg.header`` to ``stamp`` (sec, nanosec) and ``frame_id``; return ``msg``."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame_id
    return msg


def plain(value):
    """Return ``value`` (a field of a typed or a wire message) as plain Python data."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, '__msgtype__'):   # rosbags: its fields, not its constants
        fields = wire.TYPESTORE.fielddefs[value.__msgtype__][1]
        return {name: plain(getattr(value, name)) for name, _ in fields}
    if hasattr(value, '__dict__') and not isinstance(value, type):   # SimpleNamespace
        return {name: plain(v) for name, v in vars(value).items()}
    if isinstance(value, bytes) and len(value) == 1:   # an octet (DiagnosticStatus.level)
        return value[0]
    if isinstance(value, (np.ndarray, array.array, memoryview, list, tuple)):
        return [plain(v) for v in (value.tolist() if hasattr(value, 'tolist') else value)]
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    return value


def same_fields(ours, typed):
    """Assert that the wire message ``ours`` has every field of ``typed``, equal."""
    ours, typed = plain(ours), plain(typed)
    assert {k: ours[k] for k in typed} == typed


# --- the four types, both ways ------------------------------------------------------

@ORACLE
@given(STAMPS, sequences(TEXT), st.data())
def test_joint_state(stamp, names, data):
    positions = data.draw(st.lists(FLOAT64, min_size=len(names), max_size=len(names)))
    raw = wire.joint_state(stamp, names, np.array(positions, dtype='<f8').tobytes())
    assert deserialize_message(raw, JointState) == header(
        JointState(name=names, position=positions), stamp, '')
    typed = header(JointState(name=names, position=positions,
                              velocity=data.draw(sequences(FLOAT64)),
                              effort=data.draw(sequences(FLOAT64))),
                   stamp, data.draw(TEXT))
    serialized = serialize_message(typed)
    same_fields(wire.read_joint_state(serialized), typed)
    fast = wire.joint_state_positions(serialized, names)
    # rclpy's bytes can take the fast path only where its padding bytes are
    # zero (it leaves them uninitialised); then they read the same.
    if typed.header.frame_id or typed.velocity or typed.effort:
        assert fast is None
    else:
        assert fast is None or fast == (stamp, tuple(positions))
    assert wire.joint_state_positions(raw, names) == (stamp, tuple(positions))


@ORACLE
@given(STAMPS, TEXT, UINT32, UINT32, TEXT, st.integers(0, 255), UINT32,
       st.one_of(st.binary(max_size=40), st.binary(min_size=1601, max_size=1601)))
def test_image(stamp, frame_id, height, width, encoding, is_bigendian, step, pixels):
    typed = header(Image(height=height, width=width, encoding=encoding,
                         is_bigendian=is_bigendian, step=step, data=pixels), stamp, frame_id)
    raw = wire.image(stamp, frame_id, height, width, encoding, is_bigendian, step, pixels)
    assert deserialize_message(raw, Image) == typed
    serialized = serialize_message(typed)
    for _ in range(2):   # the second read takes the known-layout path
        same_fields(wire.read_image(serialized), typed)


POINT_FIELDS = st.lists(st.tuples(TEXT, UINT32, st.integers(0, 255), UINT32), max_size=7)


@ORACLE
@given(STAMPS, TEXT, UINT32, UINT32, POINT_FIELDS, st.booleans(), UINT32, UINT32,
       st.binary(max_size=300), st.booleans())
def test_point_cloud(stamp, frame_id, height, width, fields, is_bigendian, point_step,
                     row_step, data, is_dense):
    typed = header(PointCloud2(
        height=height, width=width,
        fields=[PointField(name=n, offset=o, datatype=t, count=c) for n, o, t, c in fields],
        is_bigendian=is_bigendian, point_step=point_step, row_step=row_step, data=data,
        is_dense=is_dense), stamp, frame_id)
    raw = wire.point_cloud(stamp, frame_id, height, width, fields, is_bigendian, point_step,
                           row_step, data, is_dense)
    assert deserialize_message(raw, PointCloud2) == typed
    same_fields(wire.read_point_cloud(serialize_message(typed)), typed)


STATUSES = st.lists(st.tuples(st.integers(0, 255), TEXT, TEXT, TEXT,
                              sequences(st.tuples(TEXT, TEXT), long=40)), max_size=4)


@ORACLE
@given(STAMPS, TEXT, STATUSES)
def test_diagnostic_array(stamp, frame_id, statuses):
    typed = header(DiagnosticArray(status=[
        DiagnosticStatus(level=bytes([level]), name=name, message=message,
                         hardware_id=hardware_id,
                         values=[KeyValue(key=k, value=v) for k, v in values])
        for level, name, message, hardware_id, values in statuses]), stamp, frame_id)
    raw = wire.diagnostic_array(stamp, frame_id, statuses)
    assert deserialize_message(raw, DiagnosticArray) == typed
    same_fields(wire.read_diagnostic_array(serialize_message(typed)), typed)


# --- the graph's own messages --------------------------------------------------------

EPISODE_IDS = st.integers(0, convert.MAX_EPISODE_ID)
UNIT = st.floats(0.0, 1.0)


@ORACLE
@given(EPISODE_IDS, st.sampled_from([4, 8]), st.data())
def test_commands(episode_id, dim, data):
    controller = data.draw(st.lists(UNIT, min_size=dim, max_size=dim))
    raw = convert.controller_to_joint_state_bytes(controller, episode_id)
    typed = convert.controller_to_joint_state(controller, episode_id)
    assert deserialize_message(raw, JointState) == typed
    for message in (raw, serialize_message(typed), typed):
        decoded_id, decoded = convert.joint_state_to_controller(message, dim)
        assert decoded_id == episode_id
        assert convert.controller_to_angles(decoded).tolist() == list(typed.position)


@ORACLE
@given(EPISODE_IDS, st.sampled_from(convert.OBSERVATION_ENCODINGS), TEXT,
       st.integers(0, 2 ** 32 - 1))
def test_observations(episode_id, encoding, frame_id, seed):
    observation = np.random.default_rng(seed).random((40, 40), dtype=np.float32)
    raw = convert.observation_to_image_bytes(observation, episode_id, frame_id, encoding)
    typed = convert.observation_to_image(observation, episode_id, frame_id, encoding)
    assert deserialize_message(raw, Image) == typed
    expected = convert.image_to_observation(typed)
    for message in (raw, serialize_message(typed)):
        decoded_id, decoded = convert.image_to_observation(message)
        assert decoded_id == episode_id and np.array_equal(decoded, expected[1])


@st.composite
def truths(draw):
    """Draw ``[(episode id, GroundTruth)]`` of one or two shapes."""
    shapes = draw(st.lists(st.tuples(st.integers(1, 2), st.sampled_from([0, 1, 7])),
                           min_size=1, max_size=4))
    ids = draw(st.lists(EPISODE_IDS, min_size=len(shapes), max_size=len(shapes),
                        unique=True))
    found = []
    for episode_id, (objects, samples) in zip(ids, shapes):
        values = draw(st.lists(FLOAT64, min_size=2 * (objects + samples),
                               max_size=2 * (objects + samples)))
        xy = np.array(values).reshape(-1, 2)
        found.append((episode_id, GroundTruth(
            final_positions=xy[:objects], trajectory=xy[objects:] if samples else None,
            moved=np.array(draw(st.lists(st.booleans(), min_size=objects,
                                         max_size=objects))), distraction=None)))
    return found


@ORACLE
@given(truths(), TEXT)
def test_ground_truth_clouds(chunk, frame_id):
    raw = convert.ground_truths_to_cloud_bytes(chunk, frame_id)
    typed = convert.ground_truths_to_cloud(chunk, frame_id)
    assert deserialize_message(raw, PointCloud2) == typed
    for message in (raw, serialize_message(typed)):
        decoded = convert.cloud_to_ground_truths(message, GroundTruth)
        assert [e for e, _ in decoded] == [e for e, _ in chunk]
        for (_, got), (_, want) in zip(decoded, chunk):
            assert np.array_equal(got.final_positions, want.final_positions)
            assert np.array_equal(got.moved, want.moved)
            assert (got.trajectory is None) == (want.trajectory is None)
            if want.trajectory is not None:
                assert np.array_equal(got.trajectory, want.trajectory)


PAIRS = st.tuples(st.floats(-70.0, 70.0), st.floats(-70.0, 70.0))
DISTRACTIONS = st.one_of(st.none(), st.builds(
    Distraction, kind=st.sampled_from(['force', 'puck']), object_index=st.integers(-1, 1),
    force=PAIRS, position=PAIRS, velocity=PAIRS))


@ORACLE
@given(st.lists(st.tuples(EPISODE_IDS, DISTRACTIONS), min_size=1, max_size=33), TEXT)
def test_verdicts(verdicts, frame_id):
    raw = convert.distractions_to_message_bytes(verdicts, frame_id)
    typed = convert.distractions_to_message(verdicts, frame_id)
    assert deserialize_message(raw, DiagnosticArray) == typed
    for message in (raw, serialize_message(typed), typed):
        assert convert.message_to_distractions(message, Distraction) == verdicts


# --- what the readers accept, and the definitions -----------------------------------------

@pytest.mark.parametrize('trailing', [b'\x00', b'\x00\x00\x00', bytes(8), b'junk' * 4])
def test_readers_accept_bytes_after_the_message(trailing):
    command = convert.controller_to_joint_state_bytes([0.5] * 4, 3)
    assert convert.joint_state_to_controller(command + trailing, 4)[0] == 3
    verdict = convert.distractions_to_message_bytes([(3, None)], 't')
    assert convert.message_to_distractions(verdict + trailing, Distraction) == [(3, None)]
    image = convert.observation_to_image_bytes(np.zeros((40, 40)), 3, 'c')
    assert convert.image_to_observation(image + trailing)[0] == 3


def test_a_definition_change_fails_loudly(monkeypatch):
    wire.check_definitions()
    fields = dict(JointState.get_fields_and_field_types())
    fields['position'] = 'sequence<float>'
    monkeypatch.setattr(JointState, 'get_fields_and_field_types', lambda: fields)
    with pytest.raises(RuntimeError, match='JointState: the installed definition'):
        wire.check_definitions()


def test_a_template_refuses_a_part_that_is_not_where_a_field_would_be():
    def build(high):
        return wire.TYPESTORE.types[wire.HEADER](
            stamp=wire._stamp(-1 if high else 0, 0), frame_id='x')
    wire._Template(wire.HEADER, build, (4,))
    for sizes in ((8,), (4, 4), ()):
        with pytest.raises(RuntimeError):
            wire._Template(wire.HEADER, build, sizes)
