"""Message <-> numpy conversion: round trips and the reasons bad messages are refused."""

import json
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
import numpy as np
import pytest
from raed_ros import paper
from raed_ros.nodes import convert
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2


@pytest.mark.parametrize('episode_id', [0, 1, 999_999_999, 1_000_000_000, 123_456_789_012])
def test_episode_id_round_trips_through_the_stamp(episode_id):
    assert convert.stamp_episode(convert.episode_stamp(episode_id)) == episode_id


def test_stamp_without_episode_id_is_refused():
    with pytest.raises(ValueError, match='encodes no episode id'):
        convert.stamp_episode(Time(sec=-1, nanosec=0))
    with pytest.raises(ValueError, match='outside'):
        convert.episode_stamp(-5)


def test_joint_names_document_both_controller_layouts():
    assert convert.joint_names(4) == ['joint_1', 'joint_2', 'joint_3', 'joint_4']
    names = convert.joint_names(8)
    assert names[:4] == [f'stage_1/joint_{i}' for i in range(1, 5)]
    assert names[4:] == [f'stage_2/joint_{i}' for i in range(1, 5)]


@pytest.mark.parametrize('dim', [4, 8])
def test_controller_round_trip_is_exact(dim):
    rng = np.random.default_rng(3)
    controllers = np.concatenate([rng.random((200, dim)), rng.random((20, dim)) * 1e-12,
                                  np.zeros((1, dim)), np.ones((1, dim)),
                                  np.full((1, dim), 0.5)])
    for episode_id, controller in enumerate(controllers):
        msg = convert.controller_to_joint_state(controller, episode_id)
        decoded_id, decoded = convert.joint_state_to_controller(msg, dim)
        assert decoded_id == episode_id
        # The simulator must see exactly the joint targets the in-process run computes.
        assert np.array_equal(convert.controller_to_angles(decoded),
                              convert.controller_to_angles(controller))
        assert np.allclose(decoded, controller, rtol=0, atol=1e-15)


def test_angles_match_the_cell_mapping():
    from raed_ros.cell.scenarios import joint_targets
    controller = np.random.default_rng(1).random(8)
    assert convert.controller_to_angles(controller).tolist() == joint_targets(controller)


def test_joint_state_in_any_name_order_is_accepted():
    msg = convert.controller_to_joint_state([0.1, 0.2, 0.3, 0.4], 7)
    msg.name = list(reversed(msg.name))
    msg.position = list(reversed(msg.position))
    _, controller = convert.joint_state_to_controller(msg, 4)
    assert np.allclose(controller, [0.1, 0.2, 0.3, 0.4])


@pytest.mark.parametrize('damage, reason', [
    (lambda m: setattr(m, 'name', ['a', 'b', 'c', 'd']), 'names'),
    (lambda m: setattr(m, 'position', [0.0, 0.0, 0.0]), 'positions'),
    (lambda m: setattr(m, 'position', [0.0, math.nan, 0.0, 0.0]), 'NaN'),
    (lambda m: setattr(m, 'position', [0.0, 4.0, 0.0, 0.0]), r'outside \[-pi, pi\]'),
])
def test_bad_joint_state_is_refused_with_its_reason(damage, reason):
    msg = convert.controller_to_joint_state([0.5] * 4, 1)
    damage(msg)
    with pytest.raises(ValueError, match=reason):
        convert.joint_state_to_controller(msg, 4)


def test_eight_values_are_refused_for_air_hockey():
    msg = convert.controller_to_joint_state([0.5] * 8, 1)
    with pytest.raises(ValueError, match='names'):
        convert.joint_state_to_controller(msg, 4)


def test_observation_round_trip_is_exact_in_32fc1():
    observation = np.random.default_rng(0).random(paper.OBSERVATION_SHAPE).astype(np.float32)
    msg = convert.observation_to_image(observation, 42, 'camera')
    assert (msg.encoding, msg.height, msg.width, msg.step) == ('32FC1', 40, 40, 160)
    assert msg.header.frame_id == 'camera'
    episode_id, decoded = convert.image_to_observation(msg)
    assert episode_id == 42 and decoded.dtype == np.float32
    assert np.array_equal(decoded, observation)


def test_mono8_observation_is_quantised():
    observation = np.linspace(0, 1, 1600, dtype=np.float32).reshape(40, 40)
    msg = convert.observation_to_image(observation, 1, 'camera', encoding='mono8')
    _, decoded = convert.image_to_observation(msg)
    assert np.max(np.abs(decoded - observation)) <= 0.5 / 255 + 1e-6


@pytest.mark.parametrize('damage, reason', [
    (lambda m: setattr(m, 'height', 39), '39x40'),
    (lambda m: setattr(m, 'encoding', 'rgb8'), 'encoding'),
    (lambda m: setattr(m, 'step', 120), 'step'),
])
def test_bad_image_is_refused_with_its_reason(damage, reason):
    msg = convert.observation_to_image(np.zeros((40, 40)), 1, 'camera')
    damage(msg)
    with pytest.raises(ValueError, match=reason):
        convert.image_to_observation(msg)


def test_image_with_nan_or_out_of_range_pixels_is_refused():
    for value, reason in ((np.nan, 'NaN'), (2.0, 'outside')):
        observation = np.zeros((40, 40), dtype=np.float32)
        observation[3, 4] = value
        msg = convert.observation_to_image(observation, 1, 'camera')
        with pytest.raises(ValueError, match=reason):
            convert.image_to_observation(msg)


def test_distraction_round_trip_is_exact():
    from raed_ros.cell import Distraction, draw_distraction
    for scenario in paper.SCENARIOS:
        drawn = [draw_distraction(scenario, 1.0, 5, e) for e in range(5)] + [None]
        for episode_id, distraction in enumerate(drawn):
            msg = convert.distraction_to_message(distraction, episode_id, 'table')
            decoded_id, decoded = convert.message_to_distraction(msg, Distraction)
            assert decoded_id == episode_id
            assert decoded == distraction


def test_a_batch_of_verdicts_is_one_status_with_a_value_per_episode():
    from raed_ros.cell import Distraction, draw_distraction
    verdicts = [(e, draw_distraction('object_arrangement', 0.5, 3, e)) for e in range(40, 60)]
    assert any(d is None for _, d in verdicts) and any(d is not None for _, d in verdicts)
    msg = convert.distractions_to_message(verdicts, 'table')
    assert [s.name for s in msg.status] == ['distractions']
    assert convert.stamp_episode(msg.header.stamp) == 40
    values = msg.status[0].values
    assert [v.key for v in values] == [str(e) for e in range(40, 60)]
    for value, (_, distraction) in zip(values, verdicts):
        assert value.value == 'none' if distraction is None else \
            json.loads(value.value) == distraction.to_dict()
    assert convert.message_to_distractions(msg, Distraction) == verdicts
    raw = convert.distractions_to_message_bytes(verdicts, 'table')
    assert deserialize_message(raw, DiagnosticArray) == msg
    assert convert.message_to_distractions(raw, Distraction) == verdicts
    with pytest.raises(ValueError, match='one verdict'):
        convert.message_to_distraction(msg, Distraction)
    with pytest.raises(ValueError, match='at least one'):
        convert.distractions_to_message([], 'table')


def test_batch_and_single_statuses_mix_in_one_message():
    from raed_ros.cell import Distraction, draw_distraction
    batch = [(e, draw_distraction('air_hockey', 0.5, 3, e)) for e in range(5)]
    single = (9, draw_distraction('air_hockey', 1.0, 3, 9))
    msg = convert.distractions_to_message(batch, 'table')
    msg.status += convert.distraction_to_message(single[1], single[0], 'table').status
    assert convert.message_to_distractions(msg, Distraction) == batch + [single]
    # A command sent twice gets its verdict twice; the message is still good.
    msg.status += convert.distraction_to_message(None, 2, 'table').status
    assert convert.message_to_distractions(msg, Distraction)[-1] == (2, None)


@pytest.mark.parametrize('key, value, reason', [
    ('x7', 'none', 'not an integer'),
    ('-1', 'none', 'outside'),
    ('7', '{"kind": "puck"', 'episode 7: distraction unreadable'),
    ('7', '{"kind": "puck", "object_index": -1}', 'episode 7: distraction unreadable'),
    ('7', '[1, 2]', 'episode 7: distraction unreadable'),
])
def test_bad_value_in_a_batch_refuses_the_message(key, value, reason):
    from raed_ros.cell import Distraction
    msg = convert.distractions_to_message([(1, None), (2, None)], 'table')
    msg.status[0].values[1] = KeyValue(key=key, value=value)
    with pytest.raises(ValueError, match=reason):
        convert.message_to_distractions(msg, Distraction)


def test_a_single_verdict_without_episode_value_takes_the_stamp():
    from raed_ros.cell import Distraction, draw_distraction
    distraction = draw_distraction('air_hockey', 1.0, 5, 7)
    msg = convert.distraction_to_message(distraction, 7, 'table')
    del msg.status[0].values[0]                  # the first contract: id in the stamp only
    assert convert.message_to_distraction(msg, Distraction) == (7, distraction)
    msg.status.append(msg.status[0])
    with pytest.raises(ValueError, match="status 0: no 'episode' value"):
        convert.message_to_distractions(msg, Distraction)


def test_bad_distraction_is_refused():
    from raed_ros.cell import Distraction, draw_distraction
    msg = convert.distraction_to_message(draw_distraction('air_hockey', 1.0, 5, 1), 1, 'table')
    msg.status[0].values[2].value = '[1.0'
    with pytest.raises(ValueError, match='unreadable'):
        convert.message_to_distraction(msg, Distraction)
    for episode, reason in (('-3', 'outside'), ('x1', 'not an integer')):
        msg = convert.distraction_to_message(None, 1, 'table')
        msg.status[0].values[0].value = episode
        with pytest.raises(ValueError, match=reason):
            convert.message_to_distraction(msg, Distraction)
    msg.status[0].name = 'other'
    with pytest.raises(ValueError, match="named 'other', expected 'distractions' or"):
        convert.message_to_distraction(msg, Distraction)
    msg.status = []
    with pytest.raises(ValueError, match='no status'):
        convert.message_to_distraction(msg, Distraction)


def test_bds_point_cloud_layout():
    bds = np.array([[0.5, -1.0], [2.0, 3.0]])
    msg = convert.bds_to_point_cloud(bds, 'bd', Time())
    points = np.frombuffer(bytes(msg.data), dtype='<f4').reshape(-1, 3)
    assert [f.name for f in msg.fields] == ['x', 'y', 'z']
    assert np.array_equal(points[:, :2], bds.astype(np.float32)) and not points[:, 2].any()


@pytest.mark.parametrize('scenario', paper.SCENARIOS)
def test_ground_truth_round_trip_is_exact(scenario):
    from raed_ros.cell import draw_distraction, GroundTruth, run_episode
    dim = 4 if scenario == 'air_hockey' else 8
    distraction = draw_distraction(scenario, 1.0, 2, 0)
    truth = run_episode(scenario, np.full(dim, 0.3), distraction=distraction).ground_truth
    msg = convert.ground_truth_to_cloud(truth, 77, 'table')
    assert msg.header.frame_id == 'table'
    episode_id, decoded = convert.cloud_to_ground_truth(msg, GroundTruth, distraction)
    assert episode_id == 77
    assert np.array_equal(decoded.final_positions, truth.final_positions)
    assert np.array_equal(decoded.moved, truth.moved)
    assert decoded.distraction == truth.distraction
    if truth.trajectory is None:
        assert decoded.trajectory is None
    else:
        assert np.array_equal(decoded.trajectory, truth.trajectory)


def test_ground_truth_with_a_foreign_layout_is_refused():
    from raed_ros.cell import GroundTruth, run_episode
    truth = run_episode('air_hockey', np.full(4, 0.3)).ground_truth
    msg = convert.ground_truth_to_cloud(truth, 5, 'table')
    msg.fields = msg.fields[:2]
    with pytest.raises(ValueError, match='fields'):
        convert.cloud_to_ground_truth(msg, GroundTruth)
    msg = convert.ground_truth_to_cloud(truth, 5, 'table')
    msg.width += 1
    with pytest.raises(ValueError, match='data size'):
        convert.cloud_to_ground_truth(msg, GroundTruth)


def test_ground_truth_rows_out_of_order_are_refused():
    from raed_ros.cell import GroundTruth, run_episode
    truth = run_episode('object_arrangement', np.full(8, 0.3)).ground_truth
    good = convert.ground_truth_to_cloud(truth, 5, 'table')
    for index, value, reason in ((0, 1, 'out of order'), (0, -1, 'missing'),
                                 (1, -1, 'not a trajectory sample')):
        rows = np.frombuffer(bytes(good.data), dtype=convert.GROUND_TRUTH_DTYPE).copy()
        if index == 1:   # a trajectory row before an object row
            rows = np.zeros(3, dtype=convert.GROUND_TRUTH_DTYPE)
            rows['object'] = [0, -1, 1]
        else:
            rows['object'][index] = value
        msg = convert.ground_truth_to_cloud(truth, 5, 'table')
        msg.width = len(rows)
        msg.row_step = msg.point_step * len(rows)
        msg.data = rows.tobytes()
        with pytest.raises(ValueError, match=reason):
            convert.cloud_to_ground_truth(msg, GroundTruth)


def _chunk_truths():
    from raed_ros.cell import draw_distraction, run_episode
    return [(episode_id, run_episode('air_hockey', np.full(4, value),
                                     distraction=draw_distraction('air_hockey', 0.5, 1, 3))
             .ground_truth) for episode_id, value in ((40, 0.1), (7, 0.5), (10 ** 15, 0.9))]


def test_a_chunk_of_ground_truths_is_one_cloud_with_each_row_stamped():
    from raed_ros.cell import GroundTruth
    truths = _chunk_truths()
    msg = convert.ground_truths_to_cloud(truths, 'table')
    assert convert.stamp_episode(msg.header.stamp) == 40
    assert [f.name for f in msg.fields][-2:] == ['episode_sec', 'episode_nanosec']
    raw = convert.ground_truths_to_cloud_bytes(truths, 'table')
    assert deserialize_message(raw, PointCloud2) == msg
    for data in (msg, raw):
        decoded = convert.cloud_to_ground_truths(data, GroundTruth)
        assert [e for e, _ in decoded] == [40, 7, 10 ** 15]
        for (_, got), (_, want) in zip(decoded, truths):
            assert np.array_equal(got.final_positions, want.final_positions)
            assert np.array_equal(got.trajectory, want.trajectory)
            assert np.array_equal(got.moved, want.moved)
            assert got.distraction is None     # it travels on its own topic
    with pytest.raises(ValueError, match='expected one episode, got 3'):
        convert.cloud_to_ground_truth(msg, GroundTruth)
    with pytest.raises(ValueError, match='at least one'):
        convert.ground_truths_to_cloud([], 'table')


def test_a_chunk_cloud_with_split_or_unstamped_episodes_is_refused():
    from raed_ros.cell import GroundTruth
    truths = _chunk_truths()
    good = convert.ground_truths_to_cloud(truths, 'table')
    rows = np.frombuffer(bytes(good.data), dtype=convert.GROUND_TRUTH_CHUNK_DTYPE)
    first = len(rows) // 3
    for damage, reason in (
            (lambda r: r.__setitem__(-1, r[0]), 'not contiguous'),   # 40's row at the end
            (lambda r: r['episode_nanosec'].__setitem__(0, 2_000_000_000), 'encodes no episode'),
            (lambda r: r['object'].__setitem__(first, -1), 'episode 7: object rows missing')):
        damaged = rows.copy()
        damage(damaged)
        msg = convert.ground_truths_to_cloud(truths, 'table')
        msg.data = damaged.tobytes()
        with pytest.raises(ValueError, match=reason):
            convert.cloud_to_ground_truths(msg, GroundTruth)
    empty = convert.ground_truths_to_cloud(truths, 'table')
    empty.width, empty.row_step, empty.data = 0, 0, b''
    with pytest.raises(ValueError, match='no points'):
        convert.cloud_to_ground_truths(empty, GroundTruth)


def test_a_chunk_of_mixed_shapes_encodes_like_one_episode_at_a_time():
    from raed_ros.cell import GroundTruth, run_episode
    truths = _chunk_truths()
    arrangement = run_episode('object_arrangement', np.full(8, 0.4)).ground_truth
    mixed = truths[:2] + [(99, arrangement)]           # 1 object + 100 samples, 2 + 0
    decoded = convert.cloud_to_ground_truths(convert.ground_truths_to_cloud(mixed, 't'),
                                             GroundTruth)
    assert [e for e, _ in decoded] == [40, 7, 99]
    assert decoded[2][1].trajectory is None
    assert np.array_equal(decoded[2][1].final_positions, arrangement.final_positions)
    assert np.array_equal(decoded[2][1].moved, arrangement.moved)
    same = convert.ground_truths_to_cloud(truths, 't')           # the one-shape fast path
    rows = b''.join(bytes(convert.ground_truths_to_cloud([item], 't').data) for item in truths)
    assert bytes(same.data) == rows
