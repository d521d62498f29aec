"""
Take a node's queues while its loop is busy elsewhere, so no flood piles up there.

aurora_node takes its result topics only while a batch is out (its loop spins
then). A training, the metrics or a checkpoint take seconds in which it takes
nothing, and the middleware keeps what arrives meanwhile: up to each queue's
depth, every sample as large as its sender made it (1024 images of 4 MB are 4
GB; Fast DDS has no byte bound). :class:`BusyDrain` is a thread that, whenever
the loop is outside its spinning methods (:func:`exclusive`), takes each queue
a round at a time and hands every message to its subscription's callback, the
way the loop's own drain does: junk is refused from its size before it is
decoded, results of no outstanding episode are dropped (with the drop log),
work requests are noted. So the queues stay near empty, the memory a flood
can take is what arrives within one ``period_s``, and nothing runs beside the
loop's own use of the client: the two exclude each other by :attr:`lock`.
"""

import functools
import threading
import time

from raed_ros.nodes import runtime

# How often the thread looks at the queues while the loop is busy, and how
# many messages of each queue it takes per round before it lets the loop in.
PERIOD_S = 0.02
ROUND = 8


class BusyDrain:
    """A daemon thread that drains ``subscriptions`` whenever the owner's loop is not inside."""

    def __init__(self, subscriptions, logger, after_round=None, period_s=PERIOD_S,
                 round_size=ROUND):
        """Drain ``subscriptions`` (rclpy) once started; ``after_round()`` follows each round."""
        self.subscriptions = tuple(subscriptions)
        self.logger, self.after_round = logger, after_round
        self.period_s, self.round_size = period_s, round_size
        self.lock = threading.RLock()   # held by the loop inside exclusive() methods
        self.waiting = 0                # loop calls waiting for the lock: the thread yields
        self.taken = 0                  # messages the thread took (for tests and logs)
        self._stopped = threading.Event()
        self._thread = None
        self._failures = 0

    def start(self):
        """Start the thread (once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='busy_drain', daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout_s=2.0):
        """Stop the thread and wait (bounded) until it has let go of the subscriptions."""
        self._stopped.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def held(self):
        """Return a context manager that keeps the thread out (the loop's own use)."""
        return _Held(self)

    def _run(self):
        while not self._stopped.wait(self.period_s):
            while not self._stopped.is_set() and not self.waiting and self._round():
                time.sleep(0)   # more was queued: go on, letting other threads in between

    def _round(self):
        """Take up to ``round_size`` messages of each queue; return True if any came."""
        if not self.lock.acquire(blocking=False):
            return False   # the loop is inside: it takes the queues itself
        try:
            if self._stopped.is_set():
                return False
            taken = 0
            for subscription in self.subscriptions:
                for _ in range(self.round_size):
                    message = runtime.take_message(subscription)
                    if message is None:
                        break
                    taken += 1
                    subscription.callback(message)
            if self.after_round is not None:
                self.after_round()
            self.taken += taken
            return taken > 0
        except Exception as error:   # a callback's fault must not end the thread
            self._failures += 1
            if self._failures <= 3:
                self.logger.error(f'taking messages while busy: {type(error).__name__}: '
                                  f'{error}')
            return False
        finally:
            self.lock.release()


class _Held:
    """The loop's hold on a :class:`BusyDrain` (reentrant)."""

    __slots__ = ('drain',)

    def __init__(self, drain):
        self.drain = drain

    def __enter__(self):
        self.drain.waiting += 1
        try:
            self.drain.lock.acquire()
        finally:
            self.drain.waiting -= 1
        return self.drain

    def __exit__(self, *exc):
        self.drain.lock.release()
        return False


def exclusive(method):
    """Run ``method`` with its object's ``busy_drain`` held: the thread stays out meanwhile."""
    @functools.wraps(method)
    def run(self, *args, **kwargs):
        with self.busy_drain.held():
            return method(self, *args, **kwargs)
    return run
