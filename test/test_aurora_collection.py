"""The novelty rule, sequential acceptance, the rebuild and L control."""

import numpy as np
import pytest

from raed_ros.aurora.collection import Collection, novel_mask, rebuild_mask
from raed_ros.aurora.threshold import (bd_spread, initial_threshold, principal_box_volume,
                                       rescaled_threshold, updated_threshold)


def _members(bds):
    bds = np.asarray(bds, dtype=np.float64)
    return {'bds': bds, 'episode_ids': np.arange(len(bds), dtype=np.int64)}


def test_threshold_rule_is_strict_and_uses_the_nearest_member():
    collection = Collection()
    collection.add(1.0, _members([[0.0, 0.0]]))
    # Exactly L away is not novel; just beyond is; the nearest member decides.
    mask = novel_mask([[1.0, 0.0], [1.0001, 0.0], [0.5, 0.5]], collection['bds'], 1.0)
    assert mask.tolist() == [False, True, False]


def test_candidates_of_a_batch_compete_with_those_accepted_before_them():
    collection = Collection()
    collection.add(1.0, _members([[0.0, 0.0]]))
    # b is novel w.r.t. the collection but within L of a, accepted just before it;
    # c is within L of b only, and b was rejected, so c is accepted.
    batch = _members([[2.0, 0.0], [2.8, 0.0], [3.7, 0.0]])
    mask = collection.add(1.0, batch)
    assert mask.tolist() == [True, False, True]
    assert collection['bds'][:, 0].tolist() == [0.0, 2.0, 3.7]
    assert collection['episode_ids'].tolist() == [0, 0, 2]


def test_identical_bds_keep_a_single_member():
    # The paper's no-move argument: identical BDs -> at most one in the collection.
    collection = Collection()
    mask = collection.add(1e-9, _members(np.zeros((50, 2))))
    assert mask.sum() == 1 and len(collection) == 1


def _naive_rebuild(bds, threshold):
    kept = []
    for index, point in enumerate(bds):
        if all(np.linalg.norm(point - bds[j]) > threshold for j in kept):
            kept.append(index)
    mask = np.zeros(len(bds), dtype=bool)
    mask[kept] = True
    return mask


def test_chunked_rebuild_equals_one_by_one_readding():
    rng = np.random.default_rng(0)
    bds = rng.normal(size=(700, 2))
    expected = _naive_rebuild(bds, 0.15)
    assert 50 < expected.sum() < 650
    assert np.array_equal(rebuild_mask(bds, 0.15, chunk=64), expected)
    assert np.array_equal(rebuild_mask(bds, 0.15), expected)


def test_rebuild_keeps_member_fields_aligned():
    collection = Collection()
    collection.add(0.01, _members([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))
    kept = collection.rebuild(np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 5.0]]), 0.5)
    assert kept.tolist() == [True, False, True]
    assert collection['episode_ids'].tolist() == [0, 2]
    assert collection['bds'].tolist() == [[0.0, 0.0], [5.0, 5.0]]
    with pytest.raises(ValueError, match='BDs'):
        collection.rebuild(np.zeros((3, 2)), 0.5)


def test_collection_grows_and_round_trips_through_arrays():
    collection = Collection()
    rng = np.random.default_rng(1)
    for _ in range(10):
        collection.add(0.01, _members(rng.uniform(size=(40, 2))))
    copy = Collection.from_arrays(collection.arrays())
    assert len(copy) == len(collection) > 100
    assert np.array_equal(copy['bds'], collection['bds'])


def test_box_volume_is_measured_on_principal_axes():
    rng = np.random.default_rng(2)
    # An elongated box, so its principal axes are well defined.
    square = rng.uniform(-1, 1, size=(4000, 2)) * [2.0, 0.5]
    angle = 0.7
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    assert principal_box_volume(square) == pytest.approx(4.0, rel=0.02)
    assert principal_box_volume(square @ rotation.T) == pytest.approx(4.0, rel=0.02)
    # A thin diagonal line has almost no volume once rotated onto its axis.
    line = np.stack([np.linspace(0, 1, 100)] * 2, axis=1)
    assert principal_box_volume(line) < 1e-2
    assert initial_threshold(square, 8000, 0.5) == pytest.approx(
        0.5 * (4.0 / 8000) ** 0.5, rel=0.02)


def test_l_control_steers_a_synthetic_stream_to_the_target_size():
    # A stream of BDs uniform in a unit square, 256 per iteration, as in AURORA:
    # whatever the initial L, the size settles at the target.
    target = 400
    rng = np.random.default_rng(3)
    for scale in (0.05, 3.0):  # start far too coarse and far too fine
        collection = Collection()
        first = rng.uniform(size=(256, 2))
        threshold = initial_threshold(first, target, 0.5) * scale
        collection.add(threshold, _members(first))
        sizes = []
        for iteration in range(2, 301):
            collection.add(threshold, _members(rng.uniform(size=(256, 2))))
            if iteration % 10 == 0:
                collection.rebuild(collection['bds'], threshold * 0.9)
            threshold = updated_threshold(threshold, len(collection), target, 5e-6 * 8000 / target)
            sizes.append(len(collection))
        assert abs(np.mean(sizes[-50:]) - target) < 0.1 * target, (scale, sizes[-10:])


def test_threshold_update_direction():
    assert updated_threshold(1.0, 100, 8000, 5e-6) < 1.0
    assert updated_threshold(1.0, 9000, 8000, 5e-6) == pytest.approx(1.005)
    assert updated_threshold(1.0, 8000, 8000, 5e-6) == 1.0


def test_bd_spread_follows_scale_and_ignores_rotation_and_shift():
    rng = np.random.default_rng(4)
    cloud = rng.normal(size=(500, 2)) * [3.0, 0.5]
    angle = 1.1
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    spread = bd_spread(cloud)
    assert spread == pytest.approx(np.sqrt(np.std(cloud[:, 0]) * np.std(cloud[:, 1])), rel=0.05)
    assert bd_spread(cloud @ rotation.T + 7.0) == pytest.approx(spread)
    assert bd_spread(0.01 * cloud) == pytest.approx(0.01 * spread)
    # Clouds with no spread to compare leave L alone.
    assert bd_spread(np.zeros((10, 2))) == 0.0
    assert bd_spread(cloud[:1]) == 0.0
    assert rescaled_threshold(0.2, cloud, 0.01 * cloud) == pytest.approx(0.002)
    assert rescaled_threshold(0.2, np.zeros((10, 2)), cloud) == 0.2
    assert rescaled_threshold(0.2, cloud, np.full((10, 2), 3.0)) == 0.2


def _brute_novel(candidates, members, threshold):
    accepted = np.zeros(len(candidates), dtype=bool)
    for index, point in enumerate(candidates):
        others = np.concatenate([members, candidates[accepted]])
        accepted[index] = bool(np.all(np.sum((others - point) ** 2, axis=1) > threshold ** 2))
    return accepted


@pytest.mark.parametrize('layout', ['uniform', 'clustered', 'lattice'])
def test_grid_search_agrees_with_brute_force(layout):
    rng = np.random.default_rng({'uniform': 0, 'clustered': 1, 'lattice': 2}[layout])
    for _ in range(5):
        if layout == 'uniform':
            members, candidates = rng.uniform(-3, 3, size=(300, 2)), rng.uniform(-4, 4, (60, 2))
            threshold = 0.2
        elif layout == 'clustered':
            members = rng.normal(0, 1e-3, size=(300, 2))
            candidates = rng.normal(0, 1e-3, size=(60, 2))
            threshold = 3e-4
        else:  # points exactly L apart on a lattice: ties must not be novel
            members = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2)
            members = members * 0.25
            candidates = members[rng.choice(len(members), 40)] + [0.25, 0.0]
            threshold = 0.25
        expected = _brute_novel(candidates, members, threshold)
        assert np.array_equal(novel_mask(candidates, members, threshold), expected)
