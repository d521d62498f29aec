"""
The recorder's CPU time in one ``raed cell --record`` run of the bench budget.

Usage: ``python docs/data/bench/recorder_cpu.py OUT_DIR TAG`` from the
repository root. Runs ``raed cell --config OUT_DIR/bench_config.yaml --out
OUT_DIR/TAG --record`` with ``raed bench graph``'s default budget, reads
utime + stime of every process of the graph from ``/proc/PID/stat`` every
20 ms until the launcher exits, and prints one JSON line: the recorder's CPU
seconds (and per recorded message), the graph's wall time, the CPU of all
the graph's processes, and the recorder's share of each. Linux only.
"""

import json
import pathlib
import re
import shutil
import subprocess
import sys
import time

from raed_ros import run_config
from raed_ros.aurora.recorder import config_document
from raed_ros.bench.graph import DEFAULTS
from raed_ros.nodes.launcher import descendants, process_cpu_seconds


def main(root, tag):
    """Run the graph once with its recorder; print the JSON line."""
    root = pathlib.Path(root)
    root.mkdir(parents=True, exist_ok=True)
    config = root / 'bench_config.yaml'
    config.write_text(config_document(run_config.load(None, dict(DEFAULTS))))
    out = root / tag
    shutil.rmtree(out, ignore_errors=True)
    raed = pathlib.Path(sys.executable).with_name('raed')
    tick = time.perf_counter()
    graph = subprocess.Popen([str(raed), 'cell', '--config', str(config), '--out', str(out),
                              '--record'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
    last, recorders = {}, set()
    while graph.poll() is None:
        for pid in [graph.pid] + descendants(graph.pid):
            seconds = process_cpu_seconds(pid)
            if seconds is not None:
                last[pid] = seconds
                try:
                    if 'raed_ros.nodes.recorder_node' in open(f'/proc/{pid}/cmdline').read():
                        recorders.add(pid)
                except OSError:
                    pass
        time.sleep(0.02)
    wall = time.perf_counter() - tick
    log = graph.stdout.read()
    counted = re.findall(r'bag closed: (\d+) message', log)
    logged = re.findall(r'recorder CPU ([0-9.]+) s', log)
    messages = int(counted[-1]) if counted else None
    recorder = sum(last[pid] for pid in recorders)
    total = sum(last.values())
    print(json.dumps({'tag': tag, 'status': graph.returncode, 'graph_wall_s': round(wall, 2),
                      'recorder_cpu_s': round(recorder, 2),
                      'recorder_cpu_logged_s': float(logged[-1]) if logged else None,
                      'messages': messages,
                      'recorder_cpu_us_per_message': round(recorder / messages * 1e6, 1)
                      if messages else None,
                      'graph_cpu_s': round(total, 2),
                      'recorder_share_of_graph_cpu': round(recorder / total, 4),
                      'recorder_cpu_over_graph_wall': round(recorder / wall, 4)}), flush=True)
    return graph.returncode


if __name__ == '__main__':
    sys.exit(main(*sys.argv[1:3]))
