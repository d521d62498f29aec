"""
``raed bench graph``: what running AURORA through the ROS graph costs.

Runs one budget twice in the same invocation: in-process (``run_inprocess``)
and through the node graph (three processes, ``raed cell``'s launcher), and
prints one JSON line per run, then
``{"summary": {"inprocess_s": ..., "graph_s": ..., "overhead": ...}}`` with
overhead = graph_s / inprocess_s - 1. graph_s is end to end, from starting
the processes (imports, discovery included) to aurora_node's exit. The run
lines also give the simulation seconds summed from metrics.csv, which isolate
the per-episode messaging cost from start-up. Both runs must end with the
same collection; the benchmark says whether they did. ``--repeats N`` runs N
pairs in alternating order and summarises each side's fastest run.

``--record`` adds a third run per repeat: the graph with recorder_node
(``raed cell --record``), and ``graph_record_s``, ``record_overhead`` =
graph_record_s / graph_s - 1 and ``record_lost`` (episode messages and
iteration states the run made that are not in the bag, counted against the
run's own budget) to the summary.

Every run line has ``steal_s``: the CPU seconds (all cores) the hypervisor
gave other guests while the run went on (``/proc/stat``'s steal; null where
the kernel does not count it), so a run that the host slowed shows it.
Each graph line has ``peer_cpu_s``: the CPU seconds of every node but
aurora_node (with its workers) from "graph ready" to aurora_node's exit, the
episodes' cost in those processes (the metrics' clean re-evaluations
included): less sensitive than wall time to other jobs on the machine.

``--simulators 1,2`` instead runs the graph once per count of simulator nodes
(each with one worker: the simulation runs in the simulator node itself), ``--repeats``
times in alternating order (1, 2, then 2, 1, ...) taking each count's fastest, and
prints ``{"summary": {"episodes_per_s": {"1": ..., "2": ...}, "speedup": ...}}``:
episodes of the whole budget over the summed simulation seconds (sending a
batch until all its results are in, from metrics.csv), speedup = the last
count's over the first's; each line also gives ``peer_cpu_ms_per_episode``
(``peer_cpu_s`` per episode of the budget). ``--load N`` starts N busy
processes (niceness 0) beside every run, both sides of the comparison, to
measure a loaded machine.
"""

import csv
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

from raed_ros import config as config_io
from raed_ros import run_config
from raed_ros.aurora.recorder import config_document
from raed_ros.nodes import cell, launcher

# The default budget: Table 1's batch of 256 controllers, one training
# (Table 1: first at iteration 10), training capped (it runs identically in both
# and costs ~10 ms per sample and epoch on 2 CPU cores) so the benchmark
# measures the graph rather than the network and finishes in a few minutes.
DEFAULTS = {'scenario': 'air_hockey', 'method': 'raed', 'stochasticity': 0.5, 'seed': 0,
            'aurora.iterations': 12, 'aurora.figures': False, 'training.max_epochs': 3,
            'training.max_train_samples': 512}


def add_arguments(parser):
    """Register the options of ``raed bench graph``."""
    parser.add_argument('--config', help='run config (default: the benchmark budget)')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a parameter, e.g. --set aurora.iterations=5')
    parser.add_argument('--out', help='keep both run directories here (default: a temp dir)')
    parser.add_argument('--timeout', type=float, default=3600.0,
                        help='give up on the graph run after this many seconds')
    parser.add_argument('--record', action='store_true',
                        help='also time the graph with recorder_node (record_overhead)')
    parser.add_argument('--simulators', metavar='N,M,...',
                        help='compare graphs of N, M, ... simulator nodes (one worker each): '
                             'episodes per second of the simulation phase, and the speedup')
    parser.add_argument('--load', type=int, default=0, metavar='N',
                        help='N busy processes at niceness 0 beside every run')
    parser.add_argument('--repeats', type=int, default=1,
                        help='pairs of runs, in alternating order; the summary takes each '
                        "side's fastest (others' load on a shared machine only slows runs)")


def machine_cpu_seconds(stat_path='/proc/stat'):
    """
    Return ``{'idle': ..., 'steal': ...}``, this machine's seconds over all its cores, or None.

    ``idle`` counts idle and iowait; ``steal`` what the hypervisor gave other
    guests. None where ``stat_path`` has no such counters (not Linux, an old kernel).
    """
    try:
        with open(stat_path) as stream:
            fields = stream.readline().split()
        if fields[0] != 'cpu':
            return None
        tick = os.sysconf('SC_CLK_TCK')
        return {'idle': (int(fields[4]) + int(fields[5])) / tick, 'steal': int(fields[8]) / tick}
    except (OSError, IndexError, ValueError):
        return None


def machine_steal_s(stat_path='/proc/stat'):
    """Return the steal seconds this machine has counted, over all its cores, or None."""
    seconds = machine_cpu_seconds(stat_path)
    return None if seconds is None else seconds['steal']


def _steal_since(start):
    end = machine_steal_s()
    return None if start is None or end is None else round(end - start, 3)


def _sim_seconds(out_dir):
    with open(pathlib.Path(out_dir) / 'metrics.csv', newline='') as stream:
        return [float(row['sim_s']) for row in csv.DictReader(stream)]


def _same_collection(first, second):
    with np.load(pathlib.Path(first) / 'collection.npz') as a, \
            np.load(pathlib.Path(second) / 'collection.npz') as b:
        return all(np.array_equal(a[k], b[k], equal_nan=True) for k in ('controllers', 'bds'))


def run_inprocess_timed(config_path, out_dir, timeout_s):
    """Run ``raed run``'s in-process loop as a fresh process; return its JSON line."""
    script = ('import sys\n'
              'from raed_ros import run_config\n'
              'from raed_ros.aurora.runner import run_inprocess\n'
              'run_inprocess(run_config.load(sys.argv[1]), sys.argv[2], progress=False)\n')
    tick, steal = time.perf_counter(), machine_steal_s()
    done = subprocess.run([sys.executable, '-c', script, str(config_path), str(out_dir)],
                          capture_output=True, text=True, timeout=timeout_s)
    seconds = time.perf_counter() - tick
    if done.returncode != 0:
        raise RuntimeError(f'in-process run failed ({done.returncode}):\n{done.stderr[-4000:]}')
    return _run_line('inprocess', seconds, out_dir, _steal_since(steal))


def _run_line(name, seconds, out_dir, steal_s):
    summary = json.loads((pathlib.Path(out_dir) / 'summary.json').read_text())
    sim = _sim_seconds(out_dir)
    # sim_s: seconds from sending a batch to having all its results, summed;
    # the median over iterations 2.. is the steady state, free of start-up.
    return {'run': name, 'seconds': seconds, 'sim_s': sum(sim),
            'sim_s_median': float(np.median(sim[1:] or sim)),
            'run_wall_s': summary['wall_s'], 'startup_s': seconds - summary['wall_s'],
            'iterations': summary['iterations'], 'collection_size': summary['collection_size'],
            'steal_s': steal_s}


def record_lost(out_dir, run_config):
    """Count what the run made and its bag lacks: episodes' messages and iteration states."""
    from raed_ros.bag import episodes as bag_episodes
    from raed_ros.bag import reader
    asked = set(range(run_config.aurora.resolved_iterations(run_config.scenario)
                      * run_config.aurora.batch_size))
    with reader.open_bag(pathlib.Path(out_dir) / 'bag') as bag:
        found = bag_episodes.index(bag)
    lost = sum(len(asked - set(table)) for table in
               (found.commands, found.verdicts, found.observations, found.truths,
                found.applied))
    iterations = len(asked) // run_config.aurora.batch_size
    lost += max(0, iterations - len(found.diagnostics)) + max(0, iterations - len(found.bds))
    return lost, sum(found.counts.values())


def run_graph_timed(config_path, out_dir, timeout_s, record=None, simulators=None):
    """
    Run through the node graph; return its JSON line (raises if the graph fails).

    ``simulators``: that many simulator nodes, each with one worker.
    """
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if simulators:
        commands = cell.graph_commands(
            str(config_path), out_dir, record=record, simulators=simulators,
            node_parameters={name: {'workers': 1} for name in cell.simulator_names(simulators)})
    else:
        commands = cell.graph_commands(str(config_path), out_dir, record=record)
    lines, at_ready = [], {}
    # A private domain so a benchmark never talks to another graph on this machine.
    env = {'ROS_DOMAIN_ID': os.environ.get('ROS_DOMAIN_ID', str(100 + os.getpid() % 100)),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}

    def sink(line):
        lines.append(line)
        if not at_ready and line.startswith('[aurora_node]') and launcher.READY_MARK in line:
            at_ready.update(graph.cpu_seconds())
    graph = launcher.ProcessGraph(commands, env=env, sink=sink)
    tick, steal_at_start = time.perf_counter(), machine_steal_s()
    with graph:
        status = graph.wait(timeout_s)
        # The run ends when aurora_node exits; stopping the simulator and
        # distraction nodes afterwards (they serve until told to stop) is not part of it.
        seconds = time.perf_counter() - tick
        steal = _steal_since(steal_at_start)
        at_exit = graph.cpu_seconds()
    if status != 0:
        raise RuntimeError(f'graph run failed with status {status}:\n' + '\n'.join(lines[-40:]))
    line = _run_line('graph_record' if record else 'graph', seconds, out_dir, steal)
    # The peers' CPU seconds from "graph ready" to aurora_node's exit: the
    # episodes' cost in each node (and its workers), whatever else ran on the machine.
    line['peer_cpu_s'] = {name: round(at_exit[name] - at_ready.get(name, 0.0), 3)
                          for name in at_exit if name != launcher.MAIN_NODE}
    return line


class BusyLoad:
    """``count`` processes spinning at niceness 0 while the block runs (``--load``)."""

    def __init__(self, count):
        """Start nothing yet."""
        self.count, self.processes = count, []

    def __enter__(self):
        """Start the busy processes."""
        self.processes = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                                           stdin=subprocess.DEVNULL)
                          for _ in range(self.count)]
        return self

    def __exit__(self, *exc):
        """Kill them."""
        for process in self.processes:
            process.kill()
        for process in self.processes:
            process.wait()
        return False


def compare_simulators(args, resolved, counts):
    """Run the graph with each count of simulators; print lines and the speedup summary."""
    episodes = resolved.aurora.resolved_iterations(resolved.scenario) * resolved.aurora.batch_size
    rates = {}
    with tempfile.TemporaryDirectory(prefix='raed_bench_graph_') as scratch:
        root = pathlib.Path(args.out or scratch)
        root.mkdir(parents=True, exist_ok=True)
        config_path = root / 'bench_config.yaml'
        config_path.write_text(config_document(resolved))
        print(json.dumps({'config': resolved.to_parameters(), 'load': args.load}), flush=True)
        for repeat in range(args.repeats):
            order = counts if repeat % 2 == 0 else counts[::-1]
            for count in order:
                out = root / f'graph_{count}_simulators_{repeat}'
                try:
                    line = run_graph_timed(config_path, out, args.timeout, simulators=count)
                except (RuntimeError, subprocess.TimeoutExpired) as error:
                    print(json.dumps({'error': str(error)}), flush=True)
                    return 1
                rate = round(episodes / line['sim_s'], 2)
                rates[str(count)] = max(rates.get(str(count), 0.0), rate)
                line.update(simulators=count, repeat=repeat, episodes=episodes,
                            episodes_per_s=rate,
                            sim_ms_per_episode=round(1000.0 * line['sim_s'] / episodes, 3),
                            peer_cpu_ms_per_episode={
                                name: round(1000.0 * cpu / episodes, 3)
                                for name, cpu in line['peer_cpu_s'].items()},
                            same_collection_as_first=_same_collection(
                                root / f'graph_{counts[0]}_simulators_0', out))
                print(json.dumps(line), flush=True)
    rates = {str(count): rates[str(count)] for count in counts}
    first, last = rates[str(counts[0])], rates[str(counts[-1])]
    print(json.dumps({'summary': {'episodes_per_s': rates,
                                  'speedup': round(last / first, 3)}}), flush=True)
    return 0


def main(args):
    """Run both, print the JSON lines; return 0 (1 when a run fails)."""
    overrides = dict(DEFAULTS) if not args.config else {}
    overrides.update(config_io.parse_overrides(args.set))
    resolved = run_config.load(args.config, overrides)
    with BusyLoad(getattr(args, 'load', 0)):
        if getattr(args, 'simulators', None):
            try:
                counts = [int(n) for n in args.simulators.split(',')]
            except ValueError:
                raise SystemExit(f'--simulators {args.simulators!r}: expected N,M,...')
            return compare_simulators(args, resolved, counts)
        return compare(args, resolved)


def compare(args, resolved):
    """Time the in-process run against the graph (and the recorder); print the summary."""
    times = {'inprocess': [], 'graph': [], 'graph_record': []}
    lost = []
    with tempfile.TemporaryDirectory(prefix='raed_bench_graph_') as scratch:
        root = pathlib.Path(args.out or scratch)
        root.mkdir(parents=True, exist_ok=True)
        config_path = root / 'bench_config.yaml'
        config_path.write_text(config_document(resolved))
        print(json.dumps({'config': resolved.to_parameters()}), flush=True)
        for repeat in range(args.repeats):
            order = ('inprocess', 'graph') if repeat % 2 == 0 else ('graph', 'inprocess')
            if args.record:
                order = order + ('graph_record',) if repeat % 2 == 0 else \
                    ('graph_record',) + order
            for name in order:
                out = root / f'{name}_{repeat}'
                if out.exists():
                    raise SystemExit(f'{out} exists; choose an empty --out')
                try:
                    if name == 'inprocess':
                        line = run_inprocess_timed(config_path, out, args.timeout)
                    else:
                        line = run_graph_timed(config_path, out, args.timeout,
                                               'mcap' if name == 'graph_record' else None)
                    if name == 'graph_record':
                        line['lost'], line['recorded'] = record_lost(out, resolved)
                        lost.append(line['lost'])
                except (RuntimeError, subprocess.TimeoutExpired) as error:
                    print(json.dumps({'error': str(error)}), flush=True)
                    return 1
                line['repeat'] = repeat
                times[name].append(line['seconds'])
                print(json.dumps(line), flush=True)
            same = _same_collection(root / f'inprocess_{repeat}', root / f'graph_{repeat}')
            print(json.dumps({'repeat': repeat, 'same_collection': same}), flush=True)
    inprocess_s, graph_s = min(times['inprocess']), min(times['graph'])
    summary = {'inprocess_s': round(inprocess_s, 3), 'graph_s': round(graph_s, 3),
               'overhead': round(graph_s / inprocess_s - 1.0, 4)}
    if args.load:
        summary['load'] = args.load
    if args.record:
        record_s = min(times['graph_record'])
        summary.update(graph_record_s=round(record_s, 3),
                       record_overhead=round(record_s / graph_s - 1.0, 4),
                       record_lost=max(lost))
    print(json.dumps({'summary': summary}), flush=True)
    return 0
