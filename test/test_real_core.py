"""
The real-cell core without ROS: live stand-in cell, camera, bridge geometry, bad input.

The geometry proof runs the live cell (continuous stepping, a trajectory
point as the servo's target from the previous point's time to its own), its
perspective camera at 640 x 480 and 30 fps, and the bridge's homography,
segmentation and window, against the simulator's episode of the same
controller without distraction (what simulator_node publishes, bit for bit).
"""

import math

import cv2
import numpy as np
import pytest
from raed_ros import paper
from raed_ros.bridge import arm, frames, stand_in, table
from raed_ros.cell import CellConfig, live, run_episode, stand_in_camera

GEOMETRY_CONTROLLERS = 50
PIXEL = paper.TABLE_SIZE[0] / paper.OBSERVATION_SHAPE[0]


def centroid_errors(observed, simulated, positions, radius_px=3.5):
    """Return per object the distance (pixels) between weighted centroids near ``positions``."""
    rows, cols = np.mgrid[0:observed.shape[0], 0:observed.shape[1]]
    errors = []
    for x, y in positions:
        col, row = x / PIXEL - 0.5, (paper.TABLE_SIZE[1] - y) / PIXEL - 0.5
        near = np.hypot(cols - col, rows - row) < radius_px
        centres = []
        for image in (observed, simulated):
            weight = image * near
            centres.append((float((weight * cols).sum() / weight.sum()),
                            float((weight * rows).sum() / weight.sum())))
        errors.append(math.dist(*centres))
    return errors


def iou(a, b):
    a, b = a > 0.5, b > 0.5
    return float((a & b).sum() / max((a | b).sum(), 1))


def distribution(values):
    values = np.asarray(values, dtype=float)
    return ' '.join(f'p{q}={np.percentile(values, q):.4f}' for q in (0, 10, 50, 90, 100))


@pytest.mark.slow
@pytest.mark.parametrize('scenario', ['object_arrangement', 'air_hockey'])
def test_bridge_observation_matches_the_simulator_on_50_controllers(scenario, capsys):
    camera = stand_in_camera.CameraModel()
    view = stand_in.default_view(scenario, camera)
    cell = live.LiveCell(scenario)
    rng = np.random.default_rng(16)
    dim = 8 if scenario == 'object_arrangement' else 4
    scores, moved_agree, final_errors = [], [], []
    for _ in range(GEOMETRY_CONTROLLERS):
        controller = rng.random(dim)
        observed, truth, reason = stand_in.run(cell, camera, view, controller,
                                               ground_truth=True)
        assert reason is None
        expected = run_episode(scenario, controller)
        if scenario == 'air_hockey':
            scores.append(iou(observed, expected.observation))
        else:
            scores.append(max(centroid_errors(observed, expected.observation,
                                              expected.ground_truth.final_positions)))
        moved_agree.append(bool((truth.moved == expected.ground_truth.moved).all()))
        final_errors.append(float(np.abs(truth.final_positions
                                         - expected.ground_truth.final_positions).max()))
    cell.close()
    with capsys.disabled():
        what = 'IoU' if scenario == 'air_hockey' else 'centroid error (px)'
        print(f'\n{scenario}: {what}: {distribution(scores)}; camera final position error '
              f'(table units): {distribution(final_errors)}; moved agreement '
              f'{np.mean(moved_agree):.2f}')
    if scenario == 'air_hockey':
        assert np.mean(np.array(scores) >= 0.8) >= 0.8
    else:
        assert np.mean(np.array(scores) <= 1.0) >= 0.9
    assert np.mean(moved_agree) >= 0.95


def test_live_trajectory_is_the_simulators_stage_schedule():
    # From a reset, a trajectory (point i the target from point i-1's time to its
    # own) gives the very positions run_episode gives, started at any step.
    rng = np.random.default_rng(3)
    cell = live.LiveCell('object_arrangement')
    for lead_steps in (0, 7):
        controller = rng.random(8)
        cell.reset()
        start = cell.time_s + lead_steps * cell.config.dt
        cell.follow(live.stage_points('object_arrangement', controller), start)
        cell.step(lead_steps + cell.config.steps)
        expected = run_episode('object_arrangement', controller).ground_truth.final_positions
        assert np.array_equal(cell.scene()[1], expected)
    cell.close()


def test_live_cell_draws_its_own_distractions_and_rejects_bad_commands():
    cell = live.LiveCell('air_hockey', stochasticity=1.0, seed=2)
    assert cell.distraction is not None and cell.distraction.kind == 'puck'
    assert len(cell.scene()[1]) == 2                  # the random puck is in the scene
    first = cell.distraction
    cell.reset()
    assert cell.distraction != first                  # each reset draws anew
    with pytest.raises(ValueError, match='finite'):
        cell.command([0.0, math.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match='rise'):
        cell.follow([(2.0, [0.0] * 4), (1.0, [0.0] * 4)])
    cell.close()


def test_camera_is_a_perspective_view_and_colours_are_distinct():
    camera = stand_in_camera.CameraModel()
    corners = camera.table_corners()
    near_width = corners[1, 0] - corners[0, 0]
    far_width = corners[2, 0] - corners[3, 0]
    assert far_width < 0.8 * near_width               # a trapezoid, not a top view
    colours = [stand_in_camera.COLOURS[k] for k in ('floor', 'table', 'wall', 'base', 'arm')]
    colours += list(stand_in_camera.COLOURS['objects']) + [stand_in_camera.COLOURS['random_puck']]
    assert len(set(colours)) == len(colours)
    with pytest.raises(ValueError, match='fov'):
        stand_in_camera.CameraModel(fov_deg=0.0)


def test_segmentation_keeps_every_object_and_drops_arm_table_and_edges():
    camera = stand_in_camera.CameraModel()
    cell = live.LiveCell('air_hockey', stochasticity=1.0, seed=5)
    links, objects = cell.scene()
    rgb = stand_in_camera.render(camera, links, objects, 1)
    view = stand_in.default_view('air_hockey', camera)
    observation = view.observation(view.top_view(rgb))
    expected = run_episode('air_hockey', [0.5] * 4).observation    # arm only: nothing
    assert expected.max() > 0 and observation.max() > 0.99
    # Both pucks are in it, the arm and table edges are not.
    lit = observation > 0.5
    assert lit.sum() > 1.6 * (expected > 0.5).sum()
    centroids = view.centroids(view.top_view(rgb))
    assert np.abs(centroids[0] - objects[0]).max() < 0.02           # the puck of interest
    cell.close()


# The exact 8-bit and depth-like ones; test/test_bridge_frames.py has every encoding.
@pytest.mark.parametrize('encoding', ['16UC1', '32FC1', 'bgr8', 'bgra8', 'mono16', 'mono8',
                                      'rgb8', 'rgba8'])
def test_every_supported_encoding_decodes_to_rgb(encoding):
    rgb = np.zeros((6, 5, 3), dtype=np.uint8)
    rgb[2, 3] = (255, 140, 0)
    channels, dtype, _ = frames.ENCODINGS[encoding]
    if channels == 1:
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        pixels = {np.uint8: grey, np.uint16: grey.astype(np.uint16) * 256,
                  np.float32: grey.astype(np.float32) / 255.0}[dtype]
        expected = cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)
    else:
        code = {'rgb8': None, 'bgr8': cv2.COLOR_RGB2BGR, 'rgba8': cv2.COLOR_RGB2RGBA,
                'bgra8': cv2.COLOR_RGB2BGRA}[encoding]
        pixels = rgb if code is None else cv2.cvtColor(rgb, code)
        expected = rgb
    pixels = np.ascontiguousarray(pixels)
    step = pixels.shape[1] * pixels.itemsize * channels + 3          # padded rows
    padded = np.zeros((pixels.shape[0], step), dtype=np.uint8)
    padded[:, :step - 3] = pixels.view(np.uint8).reshape(pixels.shape[0], -1)
    decoded = frames.to_rgb(6, 5, encoding, 0, step, padded.tobytes())
    assert np.array_equal(decoded, expected)


def test_bad_frames_raise_clear_errors():
    with pytest.raises(frames.UnsupportedEncoding, match='nv21'):
        frames.to_rgb(2, 2, 'nv21', 0, 2, bytes(6))
    with pytest.raises(ValueError, match='bytes'):
        frames.to_rgb(4, 4, 'rgb8', 0, 12, bytes(10))
    with pytest.raises(ValueError, match='step'):
        frames.to_rgb(4, 4, 'rgb8', 0, 5, bytes(100))


def test_calibration_parameters_are_checked():
    with pytest.raises(ValueError, match='6 numbers'):
        table.hsv_boxes([1, 2, 3], 'object_hsv')
    with pytest.raises(ValueError, match=r'object_hsv\[0\]'):
        table.hsv_boxes([10, 0, 0, 5, 255, 255], 'object_hsv')
    with pytest.raises(ValueError, match='8 finite'):
        table.table_corners([0, 0, 1, 1])
    with pytest.raises(ValueError, match='no area'):
        table.table_corners([0, 0, 1, 1, 2, 2, 3, 3])


def test_homography_maps_the_corners_and_rescales_with_the_image():
    camera = stand_in_camera.CameraModel()
    view = stand_in.default_view('air_hockey', camera)
    table_point = np.array([[1.0, 4.0]])
    pixel = camera.project(table_point)
    fine = cv2.perspectiveTransform(pixel[None].astype(np.float64), view.homography)[0, 0]
    grid = paper.TABLE_SIZE[0] / (table.SIZE * table.FINE)
    assert np.allclose(((fine[0] + 0.5) * grid, paper.TABLE_SIZE[1] - (fine[1] + 0.5) * grid),
                       table_point[0], atol=1e-6)
    half = view.for_size(320, 240)
    assert np.allclose(half.corners, view.corners / 2)


def test_arm_plan_refuses_targets_outside_the_limits_or_too_fast():
    config = CellConfig()
    limits = arm.ArmLimits(lower=(-1.0,) * 4, upper=(1.0,) * 4)
    points = arm.plan('air_hockey', [0.5, 0.55, 0.45, 0.5], limits, config, mapping='paper')
    assert [t for t, _ in points] == [10.0]
    with pytest.raises(ValueError, match='joint_2 target'):
        arm.plan('air_hockey', [0.5, 0.9, 0.5, 0.5], limits, config, mapping='paper')
    with pytest.raises(ValueError, match='controller_mapping'):
        arm.plan('air_hockey', [0.5] * 4, limits, config, mapping='degrees')
    slow = arm.ArmLimits(max_joint_speed=0.1)
    with pytest.raises(ValueError, match='max_joint_speed'):
        arm.plan('object_arrangement', [0.5] * 4 + [1.0] * 4, slow, config)
    stages = arm.plan('object_arrangement', [0.5] * 8, arm.ArmLimits(), config)
    assert [t for t, _ in stages] == [5.0, 10.0]
    with pytest.raises(ValueError, match='joint_names'):
        arm.ArmLimits(joint_names=('a', 'a', 'b', 'c'))
    with pytest.raises(ValueError, match='lower'):
        arm.ArmLimits(lower=(1.0,) * 4, upper=(0.0,) * 4)


def test_the_real_cell_mapping_puts_every_controller_inside_each_joints_limits():
    config = CellConfig()
    limits = arm.ArmLimits(lower=(-3.0, -2.0, -1.0, 0.0), upper=(3.0, 2.0, 0.5, 1.0),
                           max_joint_speed=10.0)
    for controller in ([0.0] * 4, [1.0] * 4, [0.9, 0.1, 0.99, 0.5]):
        (_, angles), = arm.plan('air_hockey', controller, limits, config)
        assert all(lo <= a <= hi for a, lo, hi in zip(angles, limits.lower, limits.upper))
        assert angles == pytest.approx([lo + c * (hi - lo) for c, lo, hi in
                                        zip(controller, limits.lower, limits.upper)])
    # With limits of +-pi it is the paper's (the simulator's) mapping exactly.
    default = arm.ArmLimits(max_joint_speed=10.0)
    controller = [0.1, 0.35, 0.8, 0.95, 0.0, 1.0, 0.5, 0.25]
    ours = arm.plan('object_arrangement', controller, default, config)
    paper = arm.plan('object_arrangement', controller, default, config, mapping='paper')
    assert [t for t, _ in ours] == [t for t, _ in paper]
    assert np.allclose([a for _, a in ours], [a for _, a in paper], atol=1e-12)


def test_calibration_finds_the_stand_in_corners_and_they_serve_the_bridge():
    from raed_ros.bridge import calibrate
    camera = stand_in_camera.CameraModel()
    cell = live.LiveCell('object_arrangement')
    found = calibrate.find_corners(stand_in_camera.render(camera, *cell.scene(), 2))
    assert np.abs(found - camera.table_corners()).max() < 1.0
    calibrated = table.TableView(found, (640, 480), stand_in.default_view(
        'object_arrangement', camera).object_boxes)
    rng = np.random.default_rng(8)
    for _ in range(3):
        controller = rng.random(8)
        observed, _, _ = stand_in.run(cell, camera, calibrated, controller)
        expected = run_episode('object_arrangement', controller)
        assert max(centroid_errors(observed, expected.observation,
                                   expected.ground_truth.final_positions)) < 1.0
    cell.close()
    assert calibrate.order_corners([(5, 1), (1, 1), (0, 9), (6, 9)]).tolist() == [
        [0, 9], [6, 9], [5, 1], [1, 1]]


def test_batch_timeout_grows_with_the_cells_episode_time():
    import types
    from raed_ros.nodes.episode_client import EpisodeClient
    client = types.SimpleNamespace(params={'result_timeout_s': 120.0, 'episode_time_s': 12.0})
    assert EpisodeClient.result_timeout_s(client, 256) == 2 * 256 * 12.0
    assert EpisodeClient.result_timeout_s(client, 2) == 120.0
    client.params['episode_time_s'] = 0.0                # a simulator: the fixed timeout
    assert EpisodeClient.result_timeout_s(client, 256) == 120.0


def test_the_stand_in_says_when_it_runs_below_the_asked_real_time_factor():
    from raed_ros.nodes.live_cell_node import pace_line
    assert pace_line(10.0, 300.0, 30.0) is None                  # 10 x: as asked
    assert pace_line(10.0, 280.0, 30.0) is None                  # within 10%
    line = pace_line(10.0, 180.0, 30.0)
    assert '10 asked, 6.00 achieved over the last 30 s' in line
    assert pace_line(0.0, 1.0, 30.0) is None                     # as fast as possible


def test_corners_follow_another_camera_mode_through_the_intrinsics():
    camera = stand_in_camera.CameraModel()
    view = table.TableView(camera.table_corners(), (640, 480), [])
    k_4_3 = [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]
    # A 16:9 mode that crops 60 rows off the top and bottom: the pixels move up 60.
    k_16_9 = [500.0, 0.0, 320.0, 0.0, 500.0, 180.0, 0.0, 0.0, 1.0]
    cropped = view.for_intrinsics(k_4_3, k_16_9, 640, 360)
    assert np.allclose(cropped.corners, view.corners - [0.0, 60.0])
    assert cropped.image_size == (640, 360)
    # ... and a 1280 x 720 mode of it (twice the focal length and centre): twice that.
    k_hd = [1000.0, 0.0, 640.0, 0.0, 1000.0, 360.0, 0.0, 0.0, 1.0]
    assert np.allclose(view.for_intrinsics(k_4_3, k_hd, 1280, 720).corners,
                       (view.corners - [0.0, 60.0]) * 2)
    assert view.inside() and not table.TableView(view.corners + [400.0, 0.0], (640, 480),
                                                 []).inside()
