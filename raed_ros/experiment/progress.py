"""
The sweep's overall progress bar with an ETA, on stderr.

Progress is counted in AURORA iterations (rows of each run's metrics.csv), not
in runs, so the bar moves while long runs are still going. The ETA extrapolates
the rate of this session only: runs finished before a restart are not counted
as fast work.
"""

import sys
import time

BAR_WIDTH = 30
# When stderr is not a terminal (a log file, CI) a full line is printed at most this often.
LOG_INTERVAL_S = 30.0


def format_duration(seconds):
    """Return ``1h02m``, ``3m05s`` or ``12s``."""
    seconds = max(0, int(round(seconds)))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f'{hours}h{minutes:02d}m'
    if minutes:
        return f'{minutes}m{secs:02d}s'
    return f'{secs}s'


class ProgressBar:
    """Draw ``[####....] runs 3/20 (1 failed) iterations 1200/8000 12m05s ETA 1h02m``."""

    def __init__(self, total_runs, total_iterations, stream=None, clock=time.monotonic):
        """Start the clock; ``total_iterations`` is the planned iterations of all runs."""
        self.total_runs = total_runs
        self.total_iterations = max(1, total_iterations)
        self.stream = sys.stderr if stream is None else stream
        self.clock = clock
        self.started = clock()
        self.baseline = None  # iterations already done when this session started
        self.last_logged = None
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())

    def line(self, done_runs, failed_runs, done_iterations):
        """Return the progress line for these counts."""
        if self.baseline is None:
            self.baseline = done_iterations
        fraction = min(1.0, done_iterations / self.total_iterations)
        filled = int(round(fraction * BAR_WIDTH))
        elapsed = self.clock() - self.started
        fresh = done_iterations - self.baseline
        remaining = self.total_iterations - done_iterations
        eta = format_duration(elapsed * remaining / fresh) if fresh > 0 else '?'
        failed = f' ({failed_runs} failed)' if failed_runs else ''
        return (f'[{"#" * filled}{"." * (BAR_WIDTH - filled)}] runs {done_runs}/'
                f'{self.total_runs}{failed} iterations {done_iterations}/'
                f'{self.total_iterations} {format_duration(elapsed)} ETA {eta}')

    def update(self, done_runs, failed_runs, done_iterations, force=False):
        """Redraw in place on a terminal; elsewhere log a line every LOG_INTERVAL_S."""
        text = self.line(done_runs, failed_runs, done_iterations)
        now = self.clock()
        if self.tty:
            self.stream.write('\r' + text + '\033[K')
        elif force or self.last_logged is None or now - self.last_logged >= LOG_INTERVAL_S:
            self.stream.write(text + '\n')
            self.last_logged = now
        self.stream.flush()

    def message(self, text):
        """Print a line (a run finished or failed) without breaking the bar."""
        self.stream.write(('\r\033[K' if self.tty else '') + text + '\n')
        self.stream.flush()

    def close(self, done_runs, failed_runs, done_iterations):
        """Print the final line."""
        self.update(done_runs, failed_runs, done_iterations, force=True)
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
