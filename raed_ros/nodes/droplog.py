"""
One log line per dropped message, until a flood: then one line per window.

A node logs every message it drops with the reason. Under a flood of junk
(100,000 bad commands) a line each would cost more than the rest of the
node's work (~0.2 ms a line here: console, log file and ``/rosout``) and
grow the log without bound, so after ``burst`` lines of one kind within
``window_s`` seconds the rest of that window is counted and reported in
one line when the window ends: ``dropped N more controller target(s) ...``
(or when the node shuts down: :func:`close_all`, so a run that ends inside a
window still reports what it dropped).
A reason of another sort than those already shown in the window (its text
without numbers and quoted names: "Image is 39x40" and "Image is 1000x1000"
are one sort, "duplicate result" another) still gets its line, up to
``causes`` sorts per kind and window, so one flood does not hide a different
fault; the lines of a kind per window are at most ``burst + causes``.

Drops are counted per kind, not per publisher: rclpy (these Jazzy wheels)
gives a taken message's timestamps and sequence numbers but not its
publisher's gid, so a drop cannot be traced to the node that sent it.
"""

import re
import time
import weakref

from raed_ros.nodes import wire

DROP_BURST = 20
DROP_WINDOW_S = 5.0
DROP_CAUSES = 16
# What a reason's sort leaves out: numbers, quoted text, and what follows the start.
_VARIABLE = re.compile(r"'[^']*'|\"[^\"]*\"|[0-9]+(?:\.[0-9]*)?(?:e[-+]?[0-9]+)?")
_SORT_CHARS = 48


_OPEN = weakref.WeakSet()   # every DropLog alive, for close_all


def close_all():
    """Report every window still open of every DropLog (a node shutting down calls it)."""
    for drops in list(_OPEN):
        drops.close()


def reason_sort(reason):
    """Return the sort of a drop ``reason``: its start without numbers and quoted text."""
    return _VARIABLE.sub('#', reason)[:_SORT_CHARS]


class DropLog:
    """Logs dropped messages to ``logger``, at most ``burst`` lines per kind and window."""

    def __init__(self, logger, burst=DROP_BURST, window_s=DROP_WINDOW_S, clock=time.monotonic,
                 causes=DROP_CAUSES):
        """Log to ``logger`` (an rclpy logger); ``clock`` returns seconds."""
        self.logger, self.burst, self.window_s, self.clock = logger, burst, window_s, clock
        self.causes = causes
        # kind -> [window start, lines logged, suppressed, last reason, sorts shown]
        self._windows = {}
        self._said = set()   # kinds logged with say(), not drops
        _OPEN.add(self)

    def drop(self, what, error):
        """Log (or count) that a ``what`` message was dropped because of ``error``."""
        self._line(what, f'dropped {what}: {wire.reason(error)}', wire.reason(error))

    def say(self, what, line):
        """Log (info) a ``line`` of kind ``what``, within the same bound per window."""
        self._said.add(what)
        if self._shown(what, line):
            # Its own call site: rclpy refuses two severities from one line of code.
            self.logger.info(line)

    def _line(self, what, line, reason):
        if self._shown(what, reason):
            self.logger.warning(line)

    def _shown(self, what, reason):
        """Return True if a line of kind ``what`` is shown now; else count it for the window."""
        now = self.clock()
        self.flush(now)
        window = self._windows.setdefault(what, [now, 0, 0, '', set()])
        sort = reason_sort(reason)
        if window[1] < self.burst or (sort not in window[4]
                                      and window[1] < self.burst + self.causes):
            window[1] += 1
            window[4].add(sort)
            return True
        window[2] += 1
        window[3] = reason
        return False

    def flush(self, now=None, final=False):
        """Report the windows that ended (every window when ``final``); call it now and then."""
        now = self.clock() if now is None else now
        for what, (start, _, suppressed, last, _) in list(self._windows.items()):
            if now - start >= self.window_s or final:
                del self._windows[what]
                span = f'{self.window_s:g}' if now - start >= self.window_s \
                    else f'{now - start:.1f}'
                if suppressed and what in self._said:
                    self.logger.info(f'{suppressed} more {what} line(s) in '
                                     f'{span} s not shown; the last: {last}')
                elif suppressed:
                    self.logger.warning(f'dropped {suppressed} more {what}(s) in '
                                        f'{span} s; the last: {last}')

    def close(self):
        """Report what every open window counted (the node is shutting down)."""
        self.flush(final=True)
