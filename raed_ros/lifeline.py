"""
Child processes that die with their parent.

A launcher killed with SIGKILL cannot stop its children, and orphans went on
writing into the run directory. So every process we start (the nodes of
``raed cell``, the simulator's pool workers, the sweep's runs) asks the Linux
kernel for a signal when its parent goes (``prctl(PR_SET_PDEATHSIG)``, through
ctypes), and checks once that the parent is still the one that started it (it
may have gone while the child was booting). Where ``prctl`` is not available a
process polls :func:`parent_alive` instead (the nodes between messages, a pool
worker from a watchdog thread).

The kernel sends the signal when the *thread* that started the child exits, so
children are started from the main thread (or one that lives as long as they
should).
"""

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

# Set by a launcher in its children's environment: the pid they must outlive
# no longer than a poll.
PARENT_ENV = 'RAED_PARENT_PID'
PR_SET_PDEATHSIG = 1
# How often the watchdog of a process without prctl looks at its parent, seconds.
WATCH_S = 1.0


def child_environment():
    """Return the variables a launcher adds to its children's environment."""
    return {PARENT_ENV: str(os.getpid())}


def expected_parent(environ=None):
    """Return the parent pid a launcher announced (and forget it for our own children)."""
    environ = os.environ if environ is None else environ
    text = environ.pop(PARENT_ENV, None)
    try:
        return int(text) if text else None
    except ValueError:
        return None


def parent_alive(parent_pid):
    """Return True while ``parent_pid`` is still our parent (an orphan is re-parented)."""
    return parent_pid is None or os.getppid() == parent_pid


def request_death_signal(signum=signal.SIGTERM):
    """Ask the kernel for ``signum`` when our parent exits; return True when it was set."""
    if not sys.platform.startswith('linux'):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(parent_pid, signum=signal.SIGTERM):
    """
    Get ``signum`` when ``parent_pid`` exits; return True when the kernel will send it.

    If the parent has gone already (before the request was in place) the
    signal is sent now, so the caller's normal stop path runs.
    """
    armed = request_death_signal(signum)
    if not parent_alive(parent_pid):
        os.kill(os.getpid(), signum)
    return armed


def exit_now(status):
    """
    Flush our output and end the process with ``status``, skipping the interpreter's teardown.

    For a process whose work is saved (a node after its checkpoint, a sweep's
    run): tearing down torch and its thread pools took ~2 s here on a loaded
    machine, which counted against a prompt stop.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(status if isinstance(status, int) else 1)


def _watch(parent_pid):
    while parent_alive(parent_pid):
        time.sleep(WATCH_S)
    os._exit(0)


def quiet_pool_worker(parent_pid):
    """
    Initialise a multiprocessing pool worker so it goes quietly with its parent.

    The worker ignores SIGINT (a terminal's Ctrl-C is the parent's to handle;
    it stops the pool) and dies by SIGKILL when its parent does (it holds
    nothing to save), or by SIGPIPE when it writes to it after it went,
    instead of printing a BrokenPipeError traceback. Without prctl a
    watchdog thread ends it within ``WATCH_S`` of the parent's death.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A result written into the pipe of a parent that has gone ends the
    # worker silently, as in a shell pipeline (Python ignores SIGPIPE and
    # would raise BrokenPipeError): the kernel closes the parent's pipes
    # before it sends the death signal.
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    if not die_with_parent(parent_pid, signal.SIGKILL):
        threading.Thread(target=_watch, args=(parent_pid,), daemon=True,
                         name='parent-watchdog').start()
