"""
An episode's window of camera frames -> the paper's observation and camera ground truth.

Object arrangement (Sec. 4.1) observes a snapshot after the episode: the first
frame at or after the window's end. Air hockey (Sec. 4.2) observes a long
exposure: the per-pixel maximum of every frame's observation within the window.
Ground truth from the camera tracks the objects of interest by their colours
alone: their centroids at the end, ``moved`` when one's largest displacement
from its first centroid exceeds ``moved_threshold`` (table units), and for air
hockey the puck's centroid per frame, resampled (linearly in time) to the
trajectory samples t = k * duration / samples, k = 1..samples, the simulator's.

The default threshold, 0.02 (a sixth of an observation pixel), sits above the
camera's noise and below what the simulator counts as moved (0.0125): a resting
object covers the very same pixels in every frame (displacement exactly 0), and
a moving one's centroid stayed within 0.01 of its true position on the stand-in
(test_real_core prints the distribution). At 0.05 two of 50 arrangement
controllers that nudge an object by 0.025-0.044 were missed.
"""

import numpy as np

from raed_ros.cell.episode import GroundTruth

# A frame counts as "at the end" this much before it (half a 100 Hz step):
# stamps are rounded to nanoseconds.
END_TOLERANCE_S = 0.005


class EpisodeWindow:
    """Frames of one episode, from ``start_s`` to ``end_s`` (camera stamps, seconds)."""

    def __init__(self, view, long_exposure, start_s, end_s, ground_truth=False,
                 trajectory_samples=0, moved_threshold=0.02):
        """Collect an episode seen through ``view`` (a ``TableView``)."""
        self.view = view
        self.long_exposure = long_exposure
        self.start_s, self.end_s = float(start_s), float(end_s)
        self.ground_truth = ground_truth
        self.trajectory_samples = trajectory_samples
        self.moved_threshold = moved_threshold
        self.exposure = None
        self.final = None
        self.times, self.centroids = [], []
        self.frames = 0

    @property
    def complete(self):
        """Return True once the frame at the end of the window was seen."""
        return self.final is not None

    def wants(self, stamp_s):
        """Return whether a frame stamped ``stamp_s`` is needed (decoding it costs)."""
        if self.complete or stamp_s < self.start_s - END_TOLERANCE_S:
            return False
        return self.long_exposure or self.ground_truth or self.at_end(stamp_s)

    def at_end(self, stamp_s):
        """Return whether a frame stamped ``stamp_s`` is at or after the window's end."""
        return stamp_s >= self.end_s - END_TOLERANCE_S

    def add(self, stamp_s, rgb):
        """Take one RGB frame of the window (in stamp order); frames not wanted are ignored."""
        if not self.wants(stamp_s):
            return
        hsv = self.view.top_view(rgb)
        self.frames += 1
        if self.long_exposure or self.at_end(stamp_s):
            observation = self.view.observation(hsv)
            if self.long_exposure:
                self.exposure = observation if self.exposure is None \
                    else np.maximum(self.exposure, observation)
        if self.ground_truth:
            self.times.append(stamp_s)
            self.centroids.append(self.view.centroids(hsv))
        if self.at_end(stamp_s):
            self.final = self.exposure if self.long_exposure else observation

    def observation(self):
        """Return the episode's 40 x 40 image, or None until :attr:`complete`."""
        return self.final

    def truth(self):
        """
        Return the camera's GroundTruth of the episode, or (None, reason) when it cannot.

        Returns ``(GroundTruth, None)`` on success.
        """
        if not self.ground_truth or not self.times:
            return None, 'no camera ground truth collected'
        centroids = np.array(self.centroids)                 # (frames, objects, 2)
        times = np.array(self.times)
        seen = np.isfinite(centroids).all(axis=2)
        objects = centroids.shape[1]
        final = np.empty((objects, 2))
        moved = np.zeros(objects, dtype=bool)
        for index in range(objects):
            track = centroids[seen[:, index], index]
            if not len(track):
                return None, f'object of interest {index} never seen by the camera'
            final[index] = track[-1]
            moved[index] = np.hypot(*(track - track[0]).T).max() > self.moved_threshold
        trajectory = None
        if self.long_exposure:
            samples = self.trajectory_samples
            duration = self.end_s - self.start_s
            at = self.start_s + duration * np.arange(1, samples + 1) / samples
            ok = seen[:, 0]
            trajectory = np.column_stack([np.interp(at, times[ok], centroids[ok, 0, axis])
                                          for axis in (0, 1)])
        return GroundTruth(final_positions=final, trajectory=trajectory, moved=moved,
                           distraction=None), None
