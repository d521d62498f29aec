"""The compiled stepping loop gives bit-identical outcomes to the Python loop."""

import shutil

import numpy as np
import pytest

from raed_ros.cell import CellConfig, draw_distraction, run_episode
from raed_ros.cell import native


@pytest.mark.skipif(not (shutil.which('cc') or shutil.which('gcc')), reason='no C compiler')
def test_compiled_loop_builds_where_a_compiler_exists():
    # Without a compiler the Python loop runs instead (same bits, slower).
    assert native.load() is not None


@pytest.mark.parametrize('scenario,dim', [('air_hockey', 4), ('object_arrangement', 8)])
def test_compiled_and_python_loops_agree_bit_for_bit(scenario, dim):
    rng = np.random.default_rng(31)
    fast, slow = CellConfig(), CellConfig(native_stepping=False)
    for i in range(12):
        controller = rng.random(dim)
        distraction = draw_distraction(scenario, 0.5, 4, i)
        a = run_episode(scenario, controller, distraction, fast)
        b = run_episode(scenario, controller, distraction, slow)
        assert np.array_equal(a.observation, b.observation)
        assert np.array_equal(a.ground_truth.final_positions, b.ground_truth.final_positions)
        assert np.array_equal(a.ground_truth.moved, b.ground_truth.moved)
        if dim == 4:
            assert np.array_equal(a.ground_truth.trajectory, b.ground_truth.trajectory)


def test_compiled_and_numpy_path_thinning_agree():
    from raed_ros.cell import camera
    from raed_ros.cell.episode import simulate
    if native.load() is None:
        pytest.skip('no compiled loop here')
    rng = np.random.default_rng(6)
    moving = 0
    for i in range(30):
        paths, _ = simulate('air_hockey', rng.random(4),
                            draw_distraction('air_hockey', 0.5, 2, i), CellConfig())
        for path in paths:
            thinned = camera._thin(path)
            assert np.array_equal(thinned, camera._thin_numpy(path))
            moving += len(thinned) > 1
    assert moving > 5
