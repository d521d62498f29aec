"""
How long a thread at niceness 0 or +10 takes to handle a burst of messages on busy cores.

Run: ``.venv/bin/python docs/data/bench/niceness_timing.py``. A reader thread (the
middleware's receive thread of a peer, in the graph) takes bursts of 32
one-byte messages from a pipe, 0.1 ms of CPU each, one burst every 50 ms,
while two processes spin at niceness 0 (two busy simulators on two cores, or
``raed bench graph --load 2``). Prints one JSON line per niceness, then a
summary with the median milliseconds from a burst's sending to its last
message handled; docs/DESIGN.md ("Many simulators", priorities) quotes it.
Not a test: timings are figures, and tests never assert them.
"""

import json
import os
import statistics
import subprocess
import sys
import threading
import time

BURSTS = 60
BURST = 32
WORK_S = 0.0001
PERIOD_S = 0.05


def handle_bursts(niceness):
    """Return the milliseconds from each burst's sending to its handling, sorted."""
    read, write = os.pipe()
    handled = []

    def reader():
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), niceness)
        for _ in range(BURSTS):
            for _ in range(BURST):
                os.read(read, 1)
                end = time.thread_time() + WORK_S
                while time.thread_time() < end:
                    pass
            handled.append(time.perf_counter())

    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(2)]
    try:
        thread = threading.Thread(target=reader)
        thread.start()
        sent = []
        for _ in range(BURSTS):
            sent.append(time.perf_counter())
            os.write(write, b'x' * BURST)
            time.sleep(PERIOD_S)
        thread.join()
    finally:
        for process in busy:
            process.kill()
            process.wait()
        os.close(read)
        os.close(write)
    return sorted(1000.0 * (b - a) for a, b in zip(sent, handled))


def main():
    """Print one line per niceness and the summary."""
    medians = {}
    for niceness in (0, 10):
        times = handle_bursts(niceness)
        medians[str(niceness)] = round(statistics.median(times), 2)
        print(json.dumps({'niceness': niceness, 'median_ms': medians[str(niceness)],
                          'p90_ms': round(times[int(0.9 * len(times))], 2),
                          'max_ms': round(times[-1], 2),
                          'cpu_ms_per_burst': BURST * WORK_S * 1000.0,
                          'load': round(os.getloadavg()[0], 1)}), flush=True)
    print(json.dumps({'summary': {'burst_median_ms': medians}}), flush=True)


if __name__ == '__main__':
    main()
