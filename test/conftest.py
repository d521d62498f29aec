"""
Suite-wide rules: SIGTERM and SIGINT end the run, and no test leaves a stop handler behind.

``timeout 300 pytest`` must end the suite. Both signals raise KeyboardInterrupt where
the test is (as Ctrl-C does) and are noted: code under test that takes the interrupt as
its own stop (an in-process ``raed`` command returns 130) ends its test, and the run ends
after that test, its fixtures torn down (their child processes included) and what ran
reported. A test that installs its own SIGINT / SIGTERM handler (code under test does:
``raed run``'s stop flag, a sweep's scheduler, ``ray.init``) must put the previous one
back; one that does not gets its handler removed and an error, since it would take the
signal from every later test (test/test_suite_signals.py). While such a handler is
installed (an in-process run: it checkpoints and stops), the signal is that code's.
"""

import signal
import threading

import pytest

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_stop_requested = []     # the stop signals that arrived


def _end_the_run(signum, _frame):
    _stop_requested.append(signal.Signals(signum).name)
    raise KeyboardInterrupt(f'{_stop_requested[-1]}: the test run was asked to stop')


def pytest_configure(config):
    """
    Route SIGINT and SIGTERM to :func:`_end_the_run` (only the main thread may).

    Also where they arrive ignored: a suite started as a background job of a
    non-interactive shell (``make test &``, a CI script) inherits SIGINT ignored,
    and every child it starts would too (an ignored signal stays ignored across
    exec; a handler does not), so each test that stops a child with SIGINT would
    wait for it in vain.
    """
    if threading.current_thread() is threading.main_thread():
        for signum in STOP_SIGNALS:
            if signal.getsignal(signum) in (signal.SIG_DFL, signal.SIG_IGN,
                                            signal.default_int_handler):
                signal.signal(signum, _end_the_run)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """End the run after this test when a stop signal arrived during it."""
    yield
    if _stop_requested:
        item.session.shouldstop = f'{_stop_requested[0]}: the test run was asked to stop'


@pytest.fixture(autouse=True)
def _no_leftover_stop_handler():
    """Error when a test leaves another SIGINT / SIGTERM handler than it found (and fix it)."""
    before = {signum: signal.getsignal(signum) for signum in STOP_SIGNALS}
    yield
    left = []
    for signum, handler in before.items():
        if signal.getsignal(signum) != handler:
            left.append(f'{signal.Signals(signum).name}: {signal.getsignal(signum)!r}')
            signal.signal(signum, handler)
    if left:
        pytest.fail('the test left a stop handler installed (now removed): ' + '; '.join(left),
                    pytrace=False)
