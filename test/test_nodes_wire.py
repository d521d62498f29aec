"""The serialized episode messages equal rclpy's, both ways, and bad bytes are refused."""

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from raed_ros.cell import Distraction, draw_distraction, GroundTruth, Simulator
from raed_ros.nodes import convert, wire
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image, JointState, PointCloud2


@pytest.fixture(scope='module')
def episodes():
    """Episodes of both scenarios with every kind of distraction."""
    rng = np.random.default_rng(5)
    found = []
    for scenario, dim in (('air_hockey', 4), ('object_arrangement', 8)):
        distractions = [draw_distraction(scenario, 0.7, 1, e) for e in range(12)]
        with Simulator(scenario, workers=0) as sim:
            found += sim.evaluate(rng.random((12, dim)), distractions)
    kinds = {e.ground_truth.distraction and e.ground_truth.distraction.kind for e in found}
    assert kinds == {None, 'force', 'puck'}
    return found


@pytest.mark.parametrize('dim', [4, 8])
def test_joint_state_bytes_are_the_typed_message(dim):
    rng = np.random.default_rng(dim)
    for episode_id in (0, 7, 10 ** 9, 123_456_789_012, convert.MAX_EPISODE_ID):
        controller = rng.random(dim)
        typed = convert.controller_to_joint_state(controller, episode_id)
        raw = convert.controller_to_joint_state_bytes(controller, episode_id)
        assert deserialize_message(raw, JointState) == typed
        for data in (raw, serialize_message(typed)):
            decoded_id, decoded = convert.joint_state_to_controller(data, dim)
            assert decoded_id == episode_id
            assert decoded.tolist() == convert.joint_state_to_controller(typed, dim)[1].tolist()
        assert convert.message_episode(raw) == episode_id


def test_joint_state_writer_handles_any_names_and_no_names():
    for names in ([], ['a'], ['a', 'bc'], ['stage_1/joint_1'] * 3):
        positions = np.arange(len(names), dtype='<f8')
        typed = JointState(name=names, position=positions.tolist())
        typed.header.stamp = convert.episode_stamp(5)
        raw = wire.joint_state((0, 5), names, positions.tobytes())
        assert deserialize_message(raw, JointState) == typed
        read = wire.read_joint_state(raw)
        assert read.name == names and list(read.position) == positions.tolist()


def test_joint_state_from_another_client_decodes_like_the_typed_one():
    msg = JointState()
    msg.header.stamp = convert.episode_stamp(42)
    msg.header.frame_id = 'base_link'
    msg.name = list(reversed(convert.joint_names(4)))
    msg.position = [0.3, -0.2, 0.1, 1.5]
    msg.velocity = [1.0, 2.0, 3.0, 4.0]
    msg.effort = [0.5]
    view = wire.read_joint_state(serialize_message(msg))
    assert view.header.frame_id == 'base_link'
    assert list(view.velocity) == [1.0, 2.0, 3.0, 4.0] and list(view.effort) == [0.5]
    assert convert.joint_state_to_controller(serialize_message(msg), 4)[1].tolist() == \
        convert.joint_state_to_controller(msg, 4)[1].tolist()


@pytest.mark.parametrize('encoding', convert.OBSERVATION_ENCODINGS)
def test_image_bytes_are_the_typed_message(episodes, encoding):
    for episode_id, episode in enumerate(episodes):
        typed = convert.observation_to_image(episode.observation, episode_id, 'cam', encoding)
        raw = convert.observation_to_image_bytes(episode.observation, episode_id, 'cam',
                                                 encoding)
        assert deserialize_message(raw, Image) == typed
        for data in (raw, serialize_message(typed)):
            decoded_id, observation = convert.image_to_observation(data)
            assert decoded_id == episode_id
            assert np.array_equal(observation, convert.image_to_observation(typed)[1])


def test_padded_rows_and_bad_pixels_are_handled_in_bytes_too(episodes):
    observation = episodes[0].observation
    padded = convert.observation_to_image(observation, 3, 'cam')
    rows = np.frombuffer(bytes(padded.data), dtype=np.uint8).reshape(40, 160)
    padded.step = 168
    padded.data = np.concatenate([rows, np.zeros((40, 8), np.uint8)], axis=1).tobytes()
    assert np.array_equal(convert.image_to_observation(serialize_message(padded))[1],
                          observation)
    for value, reason in ((np.nan, 'NaN'), (np.inf, 'NaN'), (1.5, 'outside')):
        bad = observation.copy()
        bad[3, 4] = value
        raw = convert.observation_to_image_bytes(bad, 3, 'cam')
        with pytest.raises(ValueError, match=reason):
            convert.image_to_observation(raw)


def test_ground_truth_and_distraction_bytes_are_the_typed_messages(episodes):
    for episode_id, episode in enumerate(episodes):
        truth = episode.ground_truth
        typed = convert.ground_truth_to_cloud(truth, episode_id, 'table')
        raw = convert.ground_truth_to_cloud_bytes(truth, episode_id, 'table')
        assert deserialize_message(raw, PointCloud2) == typed
        for data in (raw, serialize_message(typed)):
            decoded_id, decoded = convert.cloud_to_ground_truth(data, GroundTruth)
            assert decoded_id == episode_id
            assert np.array_equal(decoded.final_positions, truth.final_positions)
            assert np.array_equal(decoded.moved, truth.moved)
            if truth.trajectory is None:
                assert decoded.trajectory is None
            else:
                assert np.array_equal(decoded.trajectory, truth.trajectory)
        typed = convert.distraction_to_message(truth.distraction, episode_id, 'table')
        raw = convert.distraction_to_message_bytes(truth.distraction, episode_id, 'table')
        assert deserialize_message(raw, DiagnosticArray) == typed
        for data in (raw, serialize_message(typed)):
            assert convert.message_to_distraction(data, Distraction) == \
                (episode_id, truth.distraction)


def test_truncated_or_foreign_bytes_raise_value_error(episodes, monkeypatch):
    samples = [
        (convert.controller_to_joint_state_bytes([0.5] * 4, 9),
         lambda d: convert.joint_state_to_controller(d, 4)),
        (convert.observation_to_image_bytes(episodes[0].observation, 9, 'cam'),
         convert.image_to_observation),
        (convert.ground_truth_to_cloud_bytes(episodes[0].ground_truth, 9, 'table'),
         lambda d: convert.cloud_to_ground_truth(d, GroundTruth)),
        (convert.distraction_to_message_bytes(episodes[1].ground_truth.distraction, 9, 't'),
         lambda d: convert.message_to_distraction(d, Distraction)),
    ]
    for raw, decode in samples:
        decode(raw)
        for cut in (6, 14, len(raw) // 2, len(raw) - 1):
            with pytest.raises(ValueError):
                decode(raw[:cut])
    # Another encapsulation (XCDR2) is left to rclpy.
    calls = []

    def deserialize(data, msg_type):
        calls.append(msg_type)
        raise RuntimeError('not CDR')
    monkeypatch.setattr('rclpy.serialization.deserialize_message', deserialize)
    with pytest.raises(wire.DecodeError, match='not CDR'):
        convert.image_to_observation(b'\x00\x07\x00\x00' + bytes(40))
    assert calls == [Image]


def test_bad_stamp_in_bytes_is_refused():
    msg = convert.controller_to_joint_state([0.5] * 4, 1)
    msg.header.stamp.nanosec = 1_500_000_000
    with pytest.raises(ValueError, match='encodes no episode id'):
        convert.message_episode(serialize_message(msg))


def test_joint_state_fast_path_reads_only_the_exact_layout():
    names = convert.joint_names(4)
    raw = convert.controller_to_joint_state_bytes([0.1, 0.2, 0.3, 0.4], 10 ** 9 + 5)
    stamp, positions = wire.joint_state_positions(raw, names)
    full = wire.read_joint_state(raw)
    assert stamp == (full.header.stamp.sec, full.header.stamp.nanosec) == (1, 5)
    assert list(positions) == list(full.position)
    other = JointState(name=names, position=list(positions))
    other.header.stamp = convert.episode_stamp(3)
    for change in (lambda m: setattr(m.header, 'frame_id', 'arm'),
                   lambda m: setattr(m, 'velocity', [0.0] * 4),
                   lambda m: setattr(m, 'name', list(reversed(names)))):
        msg = JointState(header=other.header, name=list(names), position=list(positions))
        change(msg)
        data = serialize_message(msg)
        assert wire.joint_state_positions(data, names) is None
        assert convert.joint_state_to_controller(data, 4)[0] == 3   # the full path reads it
    assert wire.joint_state_positions(raw[:-1], names) is None
    assert wire.joint_state_positions(raw, convert.joint_names(8)) is None


@pytest.mark.parametrize('frame_id', ['', 'a', 'abc', 'abcd', '/simulator_node_2#host:4711',
                                      'caf\u00e9 \u2192 cell', 'x' * 300])
def test_the_frame_id_read_at_its_offset_is_the_serializers(frame_id):
    msg = JointState(name=convert.joint_names(4), position=[0.1] * 4)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    data = serialize_message(msg)
    assert wire.header_frame_id(data) == frame_id
    assert wire.header_frame_id(data) == wire.read_header(data, JointState).header.frame_id
    assert convert.command_addressee(data) == frame_id


def test_the_frame_id_reader_declines_what_it_cannot_read_plainly():
    data = serialize_message(JointState())
    for bad in (data[:15], b'\x00\x00' + data[2:],                 # short; big endian
                data[:12] + (10 ** 6).to_bytes(4, 'little') + data[16:],  # length past the end
                data[:12] + b'\x00\x00\x00\x00' + data[16:],          # length 0: no NUL
                data[:12] + b'\x02\x00\x00\x00\xff\x00' + data[18:],  # not UTF-8
                bytearray(data), 'text', None):
        assert wire.header_frame_id(bad) is None
    assert convert.command_addressee(b'\x00\x01\x00\x00' + b'\xff' * 3) is None


def test_an_addressed_command_reads_at_fixed_offsets_like_the_serializer():
    names = convert.joint_names(4)
    address = '/simulator_node#host:123'
    raw = convert.controller_to_joint_state_bytes([0.1, 0.2, 0.3, 0.4], 7, frame_id=address)
    assert convert.command_addressee(raw) == address
    assert convert.command_addressee(convert.controller_to_joint_state_bytes([0.5] * 4, 7)) == ''
    assert wire.joint_state_positions(raw, names) is None            # not the broadcast layout
    stamp, positions = wire.joint_state_positions(raw, names, address)
    full = wire.read_joint_state(raw)
    assert stamp == (full.header.stamp.sec, full.header.stamp.nanosec)
    assert list(positions) == list(full.position)
    fast = convert.joint_state_to_controller(raw, 4, address)
    slow = convert.joint_state_to_controller(raw, 4)                 # the serializer's path
    assert fast[0] == slow[0] == 7 and fast[1].tolist() == slow[1].tolist()
    assert wire.joint_state_positions(raw, names, address + 'x') is None


def test_images_of_a_known_layout_read_like_the_first(episodes):
    observation = episodes[0].observation
    for frame_id, encoding in (('cam', '32FC1'), ('other_camera', '32FC1'), ('cam', 'mono8')):
        for episode_id in (1, 2, 10 ** 12):
            raw = convert.observation_to_image_bytes(observation, episode_id, frame_id,
                                                     encoding)
            read = wire.read_image(raw)
            typed = deserialize_message(raw, Image)
            assert read.header.frame_id == frame_id and read.encoding == encoding
            assert (read.header.stamp.sec, read.header.stamp.nanosec) == \
                (typed.header.stamp.sec, typed.header.stamp.nanosec)
            assert (read.height, read.width, read.step) == \
                (typed.height, typed.width, typed.step)
            assert bytes(read.data) == bytes(typed.data)
            with pytest.raises(ValueError):
                wire.read_image(raw[:-1])     # a known layout, but pixels missing
    assert len(wire._IMAGE_LAYOUTS) <= wire._KNOWN_LAYOUTS_MAX
