"""
Where the two cores go while the graph simulates: each node's share, sampled.

Usage: ``python docs/data/bench/phase_cpu.py [COUNTS] [ROUNDS]`` from the
repository root (default ``1,2`` and 2). Runs ``raed bench graph
--simulators N --repeats 1`` for each count, alternating, ROUNDS times, and
samples every 20 ms each node's CPU seconds (``/proc/<pid>/stat``) and the
machine's idle time (``/proc/stat``). A 0.1 s window is part of the
simulation phase when the simulator nodes use half a core or more between
them and aurora_node less than 0.9 core (its trainings use both cores and no
simulator runs then). Prints one JSON line per run: the cores each node used
on average in those windows and ``steal`` (what the hypervisor gave other
guests), the machine's busy cores (steal included), each node's main
thread's voluntary and involuntary context switches per episode
(``/proc/<pid>/status``, whole run, read every second), and the bench's own
episodes per second. ``peer_cpu_s`` in the bench line sums the whole run
(clean re-evaluations included); this is the simulation phase alone, which
is what the speedup divides.
"""

import json
import os
import re
import statistics
import subprocess
import sys
import time

from raed_ros.bench.graph import machine_cpu_seconds
from raed_ros.nodes.launcher import process_cpu_seconds

SAMPLE_S = 0.02
WINDOW_S = 0.1


def node_name(pid):
    """Return the graph node a process runs (its ``__node:=`` name or module), or None."""
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as stream:
            command = stream.read().replace(b'\0', b' ').decode()
    except OSError:
        return None
    module = re.search(r'raed_ros\.nodes\.(\w+)', command)
    if module is None or module.group(1) == 'launcher':
        return None
    renamed = re.search(r'__node:=(\w+)', command)
    return renamed.group(1) if renamed else module.group(1)


def context_switches(pid):
    """Return (voluntary, involuntary) context switches of a process so far, or None."""
    try:
        with open(f'/proc/{pid}/status') as stream:
            fields = dict(line.split(':', 1) for line in stream if 'ctxt_switches' in line)
    except OSError:
        return None
    return (int(fields['voluntary_ctxt_switches']),
            int(fields['nonvoluntary_ctxt_switches']))


def sample(command):
    """Run ``command``, sampling; return (samples, context switches, its last graph line)."""
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True)
    names, samples, scanned, switches = {}, [], 0.0, {}
    while child.poll() is None:
        now = time.perf_counter()
        if now - scanned > 1.0:
            for pid in filter(str.isdigit, os.listdir('/proc')):
                if pid not in names:
                    names[pid] = node_name(pid)
            for pid, name in names.items():
                counts = None if name is None else context_switches(pid)
                if counts is not None:
                    switches[name] = counts
            scanned = now
        row = dict(machine_cpu_seconds(), t=now)
        for pid, name in names.items():
            seconds = None if name is None else process_cpu_seconds(pid)
            if seconds is not None:
                row[name] = seconds
        samples.append(row)
        time.sleep(SAMPLE_S)
    lines = child.stdout.read().strip().splitlines()
    return samples, switches, lines[-2] if len(lines) > 1 else ''


def phase_shares(samples):
    """Return ({node: mean cores}, busy cores, window count) over the simulation phase."""
    windows, previous = [], samples[0]
    for row in samples[1:]:
        span = row['t'] - previous['t']
        if span < WINDOW_S:
            continue
        cores = {name: (row[name] - previous[name]) / span
                 for name in row if name not in ('t', 'idle', 'steal') and name in previous}
        busy = (os.cpu_count() or 1) - (row['idle'] - previous['idle']) / span
        cores['steal'] = (row['steal'] - previous['steal']) / span
        windows.append((cores, busy))
        previous = row
    phase = [(cores, busy) for cores, busy in windows
             if sum(v for k, v in cores.items() if k.startswith('simulator')) >= 0.5
             and cores.get('aurora_node', 0.0) < 0.9]
    names = sorted({name for cores, _ in phase for name in cores})
    shares = {name: round(statistics.mean(c.get(name, 0.0) for c, _ in phase), 3)
              for name in names}
    return shares, round(statistics.mean(b for _, b in phase), 3), len(phase)


def main():
    """Alternate the counts, ROUNDS times, one JSON line per run."""
    counts = (sys.argv[1] if len(sys.argv) > 1 else '1,2').split(',')
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    raed = os.path.join(os.path.dirname(sys.executable), 'raed')
    for round_index in range(rounds):
        for count in counts if round_index % 2 == 0 else counts[::-1]:
            command = [raed, 'bench', 'graph', '--simulators', count, '--repeats', '1']
            samples, switches, bench_line = sample(command)
            shares, busy, windows = phase_shares(samples)
            bench = json.loads(bench_line) if bench_line.startswith('{') else {}
            print(json.dumps({'simulators': int(count), 'round': round_index,
                              'phase_cores': shares, 'busy_cores': busy,
                              'phase_windows': windows,
                              'context_switches_per_episode': {
                                  name: [round(n / bench['episodes'], 2) for n in counts]
                                  for name, counts in sorted(switches.items())}
                              if 'episodes' in bench else None,
                              'episodes_per_s': bench.get('episodes_per_s'),
                              'peer_cpu_ms_per_episode': bench.get('peer_cpu_ms_per_episode')}),
                  flush=True)


if __name__ == '__main__':
    main()
