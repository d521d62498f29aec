"""
Which frames of a camera stream a recorder keeps: episode windows, every k-th.

A real cell's camera sends a frame per tick (30 Hz, 640 x 480 rgb8: 0.9 MB
a frame), far more than an analysis needs. :class:`CameraFilter` keeps, with
``window``, only the frames received while an episode is open: from the
receipt of its command on ``controller_targets`` until the receipt of its
observation (or of an ``episode_status`` failure naming it), the episode id
being the ``header.stamp`` both carry (docs/INTERFACES.md). Frames between
batches (a training, the metrics) are dropped. Of the frames left it keeps
every ``every``-th. Times are receive times (the camera's own stamps are its
clock's, the commands' are episode ids), on one clock, so the decision is
exact when the recorder hands the filter every command and result received
before a frame ahead of that frame (recorder_node takes the camera queue
first, then the others).
"""

# A closed window is kept this long past its end (receive-time ns), for frames taken late.
KEEP_CLOSED_NS = 30 * 10 ** 9


class CameraFilter:
    """Decide which camera frames to record."""

    def __init__(self, every=1, window=True):
        """Keep every ``every``-th frame (1: all), inside episode windows when ``window``."""
        if int(every) != every or every < 1:
            raise ValueError(f'camera_every: expected an integer >= 1, got {every!r}')
        self.every = int(every)
        self.window = bool(window)
        self.open = {}         # episode id -> receive time of its first command
        self.closed = []       # [(start ns, end ns)] of finished episodes, recent ones
        self.passed = 0        # frames inside a window (all frames without ``window``)
        self.kept = 0
        self.dropped = 0

    def command(self, episode_id, received_ns):
        """Open the window of ``episode_id`` (a re-sent command keeps the first time)."""
        self.open.setdefault(episode_id, received_ns)

    def finished(self, episode_id, received_ns):
        """Close the window of ``episode_id`` (its observation or failure arrived)."""
        start = self.open.pop(episode_id, None)
        if start is not None:
            self.closed.append((start, received_ns))

    def tell(self, events):
        """
        Apply ``[(received_ns, 'command' | 'finished', episode_id)]`` in receive order.

        A recorder takes its queues topic by topic, so an episode's observation
        can be taken before its command; told in that order, the window would
        open after it closed and never close.
        """
        for received_ns, kind, episode_id in sorted(events, key=lambda event: event[0]):
            if kind == 'command':
                self.command(episode_id, received_ns)
            else:
                self.finished(episode_id, received_ns)

    def inside(self, received_ns):
        """Return True when a frame received at ``received_ns`` falls in an episode window."""
        if any(start <= received_ns for start in self.open.values()):
            return True
        return any(start <= received_ns <= end for start, end in self.closed)

    def select(self, frames):
        """Return the frames of ``[(received_ns, data)]`` to record, in order."""
        kept = []
        for received_ns, data in frames:
            if self.window and not self.inside(received_ns):
                self.dropped += 1
                continue
            self.passed += 1
            if (self.passed - 1) % self.every:
                self.dropped += 1
                continue
            kept.append((received_ns, data))
        self.kept += len(kept)
        if frames and self.closed:
            horizon = frames[-1][0] - KEEP_CLOSED_NS
            self.closed = [window for window in self.closed if window[1] >= horizon]
        return kept

    def describe(self):
        """Return the setting in words (for the bag's custom data)."""
        which = 'inside episode windows' if self.window else 'all frames'
        return f'{which}, every {self.every}' if self.every > 1 else which
