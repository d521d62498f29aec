"""
Every decoder of outside bytes in raed_ros.nodes returns a value or raises DecodeError.

Random bytes, mutated real messages, typed messages with random fields and
random JSON in the distraction values go to every decoder the nodes call on
what they take from a topic. The only exception allowed out is the module's
own :class:`raed_ros.nodes.wire.DecodeError` (``convert.DecodeError`` is the
same class): anything else would end the node that took the message.
Deterministic (``derandomize``): the same examples every run.
"""

import json

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from raed_ros.cell import Distraction, draw_distraction, GroundTruth, Simulator
from raed_ros.nodes import convert, wire
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image, JointState, PointCloud2

FUZZ = settings(max_examples=300, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))

# Every decoder a node applies to what it takes (simulator_node, distraction_node,
# episode_client / aurora_node), and the wire readers under them.
DECODERS = {
    'joint_state_to_controller/4': lambda m: convert.joint_state_to_controller(m, 4),
    'joint_state_to_controller/8': lambda m: convert.joint_state_to_controller(m, 8),
    'message_episode': convert.message_episode,
    'message_episode/image': lambda m: convert.message_episode(m, Image),
    'image_to_observation': convert.image_to_observation,
    'cloud_to_ground_truths': lambda m: convert.cloud_to_ground_truths(m, GroundTruth),
    'cloud_to_ground_truth': lambda m: convert.cloud_to_ground_truth(m, GroundTruth),
    'message_to_distractions': lambda m: convert.message_to_distractions(m, Distraction),
    'message_to_distraction': lambda m: convert.message_to_distraction(m, Distraction),
    'stamp_episode': convert.stamp_episode,
    'stamp_episode/header': lambda m: convert.stamp_episode(m.header.stamp)
    if hasattr(m, 'header') else None,
    'read_joint_state': wire.read_joint_state,
    'joint_state_positions': lambda m: wire.joint_state_positions(m, convert.joint_names(4)),
    'read_header': lambda m: wire.read_header(m, JointState),
    'read_image': wire.read_image,
    'read_point_cloud': wire.read_point_cloud,
    'read_diagnostic_array': wire.read_diagnostic_array,
    **{f'deserialize/{name}': (lambda m, name=name: wire.deserialize(m, name))
       for name in wire.TYPE_NAMES + (wire.HEADER,)},
}


def decodes_or_refuses(message):
    """Feed ``message`` to every decoder; only DecodeError may come out."""
    for name, decode in DECODERS.items():
        try:
            decode(message)
        except wire.DecodeError:
            pass
        except Exception as error:   # the property: name the decoder that let it out
            raise AssertionError(f'{name} raised {type(error).__name__}: {error}') from error


def real_messages():
    """Return serialized messages of every episode topic, as the nodes write them."""
    distractions = [draw_distraction('air_hockey', 1.0, 2, e) for e in range(3)]
    with Simulator('air_hockey', workers=0) as sim:
        episodes = sim.evaluate(np.full((3, 4), 0.4), distractions)
    truths = [(e, episode.ground_truth) for e, episode in enumerate(episodes)]
    arrangement = draw_distraction('object_arrangement', 1.0, 2, 1)
    return [
        convert.controller_to_joint_state_bytes([0.2, 0.4, 0.6, 0.8], 12),
        convert.controller_to_joint_state_bytes([0.5] * 8, 10 ** 12),
        convert.observation_to_image_bytes(episodes[0].observation, 3, 'camera'),
        convert.observation_to_image_bytes(episodes[0].observation, 3, 'cam', 'mono8'),
        convert.ground_truths_to_cloud_bytes(truths, 'table'),
        convert.ground_truth_to_cloud_bytes(episodes[1].ground_truth, 4, 'table'),
        convert.distractions_to_message_bytes(list(enumerate(distractions)) + [(9, None)],
                                              'table'),
        convert.distraction_to_message_bytes(arrangement, 5, 'table'),
        serialize_message(convert.controller_to_joint_state([0.1] * 4, 8)),
    ]


REAL = real_messages()


@st.composite
def mutated(draw):
    """Draw a real message with a few bytes flipped, cut, inserted or counts made extreme."""
    data = bytearray(draw(st.sampled_from(REAL)))
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(['flip', 'cut', 'insert', 'count', 'extend']))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if action == 'flip' and data:
            data[at] ^= draw(st.integers(1, 255))
        elif action == 'cut':
            del data[at:]
        elif action == 'insert':
            data[at:at] = draw(st.binary(min_size=1, max_size=9))
        elif action == 'count':
            at -= at % 4
            value = draw(st.sampled_from([0, 1, 0x7fffffff, 0xffffffff, len(data), 2 ** 20]))
            data[at:at + 4] = value.to_bytes(4, 'little')
        else:
            data += draw(st.binary(max_size=16))
    return bytes(data)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
    lambda inner: (st.lists(inner, max_size=4)
                   | st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12)
HOSTILE_TEXT = ['[' * 200_000, '9' * 400, '1e400', '-1e400', 'NaN', 'Infinity', '{' * 3000,
                '"' + 'x' * 5000 + '"', '', 'none ', '{"kind": "puck"}', '[1, 2]', '\x00']


@st.composite
def distraction_texts(draw):
    """Draw a distraction value: a real one with a field replaced, random JSON, hostile text."""
    choice = draw(st.integers(0, 2))
    if choice == 0:
        fields = draw_distraction('air_hockey', 1.0, 0, draw(st.integers(0, 50))).to_dict()
        fields[draw(st.sampled_from(sorted(fields) + ['extra']))] = draw(JSON_VALUES)
        return json.dumps(fields)
    if choice == 1:
        return json.dumps(draw(JSON_VALUES))
    return draw(st.sampled_from(HOSTILE_TEXT))


@st.composite
def verdict_arrays(draw):
    """Draw a typed DiagnosticArray in one of the two verdict forms with hostile contents."""
    key = draw(st.sampled_from(['7', '-1', '9' * 30, 'x', '', convert.EPISODE_KEY,
                                str(convert.MAX_EPISODE_ID + 1)]))
    text = draw(distraction_texts())
    if draw(st.booleans()):
        status = DiagnosticStatus(name=convert.DISTRACTION_BATCH_STATUS,
                                  values=[KeyValue(key=key, value=text)])
    else:
        field = draw(st.sampled_from(['force', 'kind', 'object_index']))
        status = DiagnosticStatus(name=convert.DISTRACTION_STATUS,
                                  message=draw(st.sampled_from(['force', 'puck', 'none'])),
                                  values=[KeyValue(key=convert.EPISODE_KEY, value=key),
                                          KeyValue(key=field, value=text)])
    return DiagnosticArray(status=[status])


FLOATS = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def typed_messages(draw):
    """Draw a typed episode message with random (often wrong) field values."""
    kind = draw(st.sampled_from(['joint', 'image', 'cloud']))
    if kind == 'joint':
        names = draw(st.lists(st.sampled_from(convert.joint_names(8) + ['joint_1', 'x']),
                              max_size=9))
        msg = JointState(name=names, position=draw(st.lists(FLOATS, max_size=9)))
    elif kind == 'image':
        msg = Image(height=draw(st.integers(0, 50)), width=draw(st.integers(0, 50)),
                    encoding=draw(st.sampled_from(['32FC1', 'mono8', 'rgb8', ''])),
                    is_bigendian=draw(st.integers(0, 255)), step=draw(st.integers(0, 400)),
                    data=draw(st.binary(max_size=6400)))
    else:
        template = convert.ground_truths_to_cloud([(1, t) for t in _truths()], 'table')
        msg = PointCloud2(height=draw(st.integers(0, 3)), width=draw(st.integers(0, 300)),
                          fields=template.fields[:draw(st.integers(0, 6))],
                          point_step=draw(st.sampled_from([0, 24, 32, 33])),
                          data=draw(st.binary(max_size=2000)))
    msg.header.stamp.sec = draw(st.integers(-2 ** 31, 2 ** 31 - 1))
    msg.header.stamp.nanosec = draw(st.integers(0, 2 ** 32 - 1))
    return msg


_TRUTHS = []


def _truths():
    if not _TRUTHS:
        with Simulator('air_hockey', workers=0) as sim:
            _TRUTHS.extend(e.ground_truth for e in sim.evaluate(np.full((2, 4), 0.3)))
    return _TRUTHS


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes_decode_or_are_refused(data):
    decodes_or_refuses(data)
    decodes_or_refuses(wire.CDR_LE + b'\x00\x00' + data)


@FUZZ
@given(mutated())
def test_mutated_messages_decode_or_are_refused(data):
    decodes_or_refuses(data)


@FUZZ
@given(verdict_arrays())
def test_hostile_distraction_values_decode_or_are_refused(msg):
    decodes_or_refuses(msg)
    decodes_or_refuses(serialize_message(msg))


@FUZZ
@given(typed_messages())
def test_typed_messages_with_random_fields_decode_or_are_refused(msg):
    decodes_or_refuses(msg)
    decodes_or_refuses(serialize_message(msg))


@pytest.mark.parametrize('thing', [None, 3, 'text', b'', [], object(), 2 ** 70, float('nan')])
def test_things_that_are_no_message_are_refused(thing):
    decodes_or_refuses(thing)
