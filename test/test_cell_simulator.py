"""Simulator: outcomes never depend on batch composition, order, chunking or process."""

import multiprocessing

import numpy as np
import pytest

from raed_ros.cell import CellConfig, draw_distraction, run_episode, Simulator
from raed_ros.cell import episode as episode_module
from raed_ros.cell.episode import run_validated
from raed_ros.cell.physics import World


def _same(a, b):
    ta, tb = a.ground_truth, b.ground_truth
    return (np.array_equal(a.observation, b.observation)
            and np.array_equal(ta.final_positions, tb.final_positions)
            and np.array_equal(ta.moved, tb.moved)
            and ((ta.trajectory is None and tb.trajectory is None)
                 or np.array_equal(ta.trajectory, tb.trajectory))
            and ta.distraction == tb.distraction)


@pytest.mark.parametrize('scenario,dim', [('air_hockey', 4), ('object_arrangement', 8)])
def test_outcome_is_independent_of_batch_order_and_process(scenario, dim):
    rng = np.random.default_rng(21)
    count = 24
    controllers = rng.random((count, dim))
    controllers[3] = controllers[7]   # a repeated controller in one batch
    distractions = [draw_distraction(scenario, 0.5, 9, i) for i in range(count)]
    alone = [run_episode(scenario, c, d) for c, d in zip(controllers, distractions)]
    order = rng.permutation(count)
    with Simulator(scenario, workers=2) as sim:
        shuffled = sim.evaluate(controllers[order], [distractions[i] for i in order])
        part = sim.evaluate(controllers[5:9], distractions[5:9])
    with Simulator(scenario, workers=0) as sim:
        in_process = sim.evaluate(controllers, distractions)
    for position, index in enumerate(order):
        assert _same(shuffled[position], alone[index])
    for offset, episode in enumerate(part):
        assert _same(episode, alone[5 + offset])
    assert all(_same(a, b) for a, b in zip(in_process, alone))
    assert _same(alone[3], alone[7]) == (distractions[3] == distractions[7])


def test_episode_shape_and_ground_truth_contract():
    rng = np.random.default_rng(2)
    with Simulator('air_hockey', workers=0) as sim:
        episodes = sim.evaluate(rng.random((3, 4)))
    for episode in episodes:
        assert episode.observation.dtype == np.float32
        assert episode.observation.shape == (40, 40)
        assert 0.0 <= episode.observation.min() and episode.observation.max() <= 1.0
        truth = episode.ground_truth
        assert truth.final_positions.shape == (1, 2)
        assert truth.trajectory.shape == (100, 2)
        assert np.array_equal(truth.trajectory[-1], truth.final_positions[0])
        assert truth.moved.dtype == bool and truth.moved.shape == (1,)
        assert truth.distraction is None
    episode = run_episode('object_arrangement', rng.random(8))
    assert episode.ground_truth.final_positions.shape == (2, 2)
    assert episode.ground_truth.trajectory is None


@pytest.mark.parametrize('scenario,dim', [('air_hockey', 4), ('object_arrangement', 8)])
def test_settling_shortcut_leaves_outcomes_unchanged(monkeypatch, scenario, dim):
    # Stopping once nothing can move again must give the same bits as stepping on.
    rng = np.random.default_rng(8)
    config = CellConfig()
    controllers = rng.random((40, dim))
    controllers[:3] = 0.5   # no-move controllers: these certainly settle
    stopped = []
    real_settled = World.settled

    def settled(world):
        result = real_settled(world)
        stopped.append(result)
        return result

    monkeypatch.setattr(World, 'settled', settled)
    fast = [run_validated(scenario, c, None, config) for c in controllers]
    assert any(stopped)
    monkeypatch.setattr(episode_module, 'SETTLE_CHECK_STEPS', config.steps)
    full = [run_validated(scenario, c, None, config) for c in controllers]
    assert all(_same(a, b) for a, b in zip(fast, full))


def test_simulator_always_stops_its_workers():
    before = set(multiprocessing.active_children())
    with pytest.raises(RuntimeError):
        with Simulator('air_hockey', workers=2) as sim:
            sim.evaluate(np.full((2, 4), 0.5))
            workers = set(multiprocessing.active_children()) - before
            assert len(workers) == 2
            raise RuntimeError('caller fails mid-run')
    for process in workers:
        process.join(timeout=10)
        assert not process.is_alive()


def test_single_worker_runs_in_process_without_a_pool():
    before = set(multiprocessing.active_children())
    for workers in (0, 1):
        with Simulator('object_arrangement', workers=workers) as sim:
            sim.evaluate(np.full((2, 8), 0.5))
            assert set(multiprocessing.active_children()) == before
