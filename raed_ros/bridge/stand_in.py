"""
One episode of the live stand-in cell seen through the bridge's core, in one process.

What ``live_cell_node`` and ``episode_bridge_node`` do over ROS (reset, a
trajectory, 30 frames per second of sim time, the window's observation and
camera ground truth), without the transport: for the geometry proof against
the simulator and for calibration.
"""

import numpy as np

from raed_ros.bridge.table import DEFAULT_INTEREST_HSV, DEFAULT_OBJECT_HSV, hsv_boxes, TableView
from raed_ros.bridge.window import EpisodeWindow
from raed_ros.cell import live, stand_in_camera

# The bridge starts a trajectory this long after the reset (sim time).
START_LEAD_S = 0.1


def default_view(scenario, camera):
    """Return the TableView of the stand-in camera with its true corners and colours."""
    return TableView(camera.table_corners(), (camera.width, camera.height),
                     hsv_boxes(DEFAULT_OBJECT_HSV, 'object_hsv'),
                     hsv_boxes(DEFAULT_INTEREST_HSV[scenario], 'interest_hsv'))


def frame_due(cell, fps, frames_sent):
    """Return whether the camera takes a frame after this step (frames at k / fps seconds)."""
    return cell.steps * fps >= (frames_sent + 1) * cell.config.hz


def run(cell, camera, view, controller, fps=30.0, ground_truth=False, moved_threshold=0.02):
    """Reset ``cell``, run ``controller``'s trajectory; return (observation, truth, reason)."""
    cell.reset()
    start = cell.time_s + START_LEAD_S
    duration = cell.config.steps * cell.config.dt
    cell.follow(live.stage_points(cell.scenario, controller, cell.config), start)
    window = EpisodeWindow(view, cell.scenario == 'air_hockey', start, start + duration,
                           ground_truth, cell.config.trajectory_samples, moved_threshold)
    frames = int(np.floor(cell.steps * fps / cell.config.hz))
    while not window.complete:
        cell.step()
        if frame_due(cell, fps, frames):
            frames += 1
            stamp = cell.time_s
            if window.wants(stamp):
                links, objects = cell.scene()
                window.add(stamp, stand_in_camera.render(camera, links, objects,
                                                         cell.spec.n_objects))
    truth, reason = window.truth() if ground_truth else (None, None)
    return window.observation(), truth, reason
