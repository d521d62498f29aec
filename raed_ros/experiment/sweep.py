"""
``raed experiment``: the stochasticity sweep of Sec. 4.4, its summary, figures and report.

Runs AURORA for every (method, environment stochasticity, repetition) of one
scenario, a few runs at a time, then writes ``OUT/summary.csv``, the figures
under ``OUT/figures/`` and ``OUT/report.md``. Calling it again with the same
arguments skips finished runs and resumes unfinished ones from their
checkpoint, so a sweep of hours can be stopped (Ctrl-C, SIGTERM) and continued.
``--report OUT`` only rebuilds the summary, figures and report of a sweep.

Run seeds follow the sweep folder's seed rule (:mod:`raed_ros.experiment.plan`):
recorded in ``OUT/sweep.json`` before the first config is written; a folder made
before the rule was recorded keeps the older per-method seeds (:func:`seed_rule`).
"""

import datetime
import json
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys
import time

from raed_ros import config as config_io
from raed_ros import paper
from raed_ros import run_config as run_config_io
from raed_ros.experiment import data, diagnostics, figures, plan, report, runs, scheduler, summary
from raed_ros.models.registry import LEARNERS

_PACKAGE_ROOT = pathlib.Path(__file__).resolve().parents[1]


def add_arguments(parser):
    """Register the sweep's options on ``parser``."""
    parser.add_argument('--scenario', choices=paper.SCENARIOS, help='the task (required to run)')
    parser.add_argument('--preset', choices=runs.PRESETS, default='cpu',
                        help='config/{preset}_{scenario}.yaml (default: cpu)')
    parser.add_argument('--config', help='a run config file to use instead of the preset')
    parser.add_argument('--methods', help='comma list of ' + ', '.join(LEARNERS)
                        + ' (default: those of the paper for the scenario)')
    parser.add_argument('--stochasticity', default=','.join(f'{p:g}' for p in plan.DEFAULT_LEVELS),
                        help='comma list of levels in [0, 1] (default: %(default)s)')
    parser.add_argument('--reps', type=int, default=plan.DEFAULT_REPS,
                        help='repetitions per (method, level) (default: %(default)s)')
    parser.add_argument('--base-seed', type=int, default=0,
                        help='added to every run seed (default: %(default)s)')
    parser.add_argument('--out', help='sweep directory (required to run)')
    parser.add_argument('--jobs', type=int, default=len(scheduler.usable_cores()),
                        help='runs at a time (default: usable cores = %(default)s)')
    parser.add_argument('--threads', type=int,
                        help='torch threads per run (default: cores // jobs, at least 1)')
    parser.add_argument('--via', choices=('inprocess', 'graph'), default='inprocess',
                        help='run in-process (default) or through the ROS graph (raed cell)')
    parser.add_argument('--executor', choices=('local', 'ray'), default='local',
                        help='run the runs as local child processes (default) or as Ray '
                        'tasks (pip install .[ray]; the sweep folder must be on a file '
                        'system every Ray node sees)')
    parser.add_argument('--address', metavar='HOST:PORT',
                        help='with --executor ray: the head of a running Ray cluster '
                        '(default: start a local Ray instance for this sweep)')
    parser.add_argument('--iterations', type=int, help='override aurora.iterations')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override a run parameter, e.g. aurora.target_size=500 '
                        '(repeatable)')
    parser.add_argument('--dry-run', action='store_true',
                        help='print the plan (runs, seeds, what would be skipped) and exit')
    parser.add_argument('--report', metavar='OUT',
                        help='only rebuild summary.csv, figures and report.md of sweep OUT')
    parser.add_argument('--results', metavar='PAGE',
                        help='with --report: splice the report into PAGE (e.g. docs/RESULTS.md)')
    parser.add_argument('--figures-to', metavar='FOLDER',
                        help='with --report: copy the figures there and link them from PAGE')
    parser.add_argument('--export', metavar='FOLDER',
                        help="with --report: also write the sweep's committed data "
                        '(summary.csv, compact per-run summaries) to FOLDER, e.g. '
                        'docs/data/NAME; --report FOLDER then rebuilds from it alone')
    parser.add_argument('--block', metavar='NAME',
                        help='with --results: the generated block to replace '
                        '(default: the scenario)')
    parser.add_argument('--no-move-map', metavar='RUN', nargs='+',
                        help='only print, per finished run folder (with its model), how its '
                        'BDs place random no-move controllers (JSON lines; '
                        'raed_ros.experiment.diagnostics.no_move_map)')


def main(args):
    """Run the sweep (or only its report); return 0 when every run succeeded."""
    try:
        if getattr(args, 'no_move_map', None):
            for run_dir in args.no_move_map:
                print(json.dumps(diagnostics.no_move_map(run_dir)), flush=True)
            return 0
        if args.report:
            return write_report(pathlib.Path(args.report), args.results, args.figures_to,
                                args.block, getattr(args, 'export', None))
        return run_sweep(args)
    except ValueError as error:
        print(f'raed experiment: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _overrides(args):
    overrides = config_io.parse_overrides(args.set)
    if args.iterations is not None:
        if args.iterations < 1:
            raise ValueError(f'--iterations: must be at least 1, got {args.iterations}')
        overrides['aurora.iterations'] = args.iterations
    reserved = sorted(set(overrides) & {'scenario', 'method', 'stochasticity', 'seed'})
    if reserved:
        raise ValueError(f'--set: {", ".join(reserved)} are set by the sweep itself')
    return overrides


def build_tasks(args):
    """Return (jobs, tasks to run, skipped runs, their iterations, threads per run)."""
    if not args.scenario or not args.out:
        raise ValueError('--scenario and --out are required (or --report OUT)')
    methods = plan.parse_methods(args.methods or ','.join(plan.PAPER_METHODS[args.scenario]))
    levels = plan.parse_levels(args.stochasticity)
    out = pathlib.Path(args.out)
    rule = seed_rule(out)
    jobs = plan.make_plan(args.scenario, methods, levels, args.reps, args.base_seed, rule)
    if args.jobs < 1:
        raise ValueError(f'--jobs: must be at least 1, got {args.jobs}')
    threads = args.threads or max(1, len(scheduler.usable_cores()) // args.jobs)
    if threads < 1:
        raise ValueError(f'--threads: must be at least 1, got {threads}')
    overrides = _overrides(args)
    preset = pathlib.Path(args.config) if args.config else runs.preset_path(args.scenario,
                                                                            args.preset)
    # Resolve every config before starting anything: a bad --set fails now, not at run 37.
    configs = [runs.job_config(job, preset, overrides) for job in jobs]
    if not args.dry_run:
        _record_seed_rule(out, rule)
    tasks, skipped, skipped_iterations = [], 0, 0
    for job, config in zip(jobs, configs):
        config_path = runs.write_config(config, out / 'configs' / f'{job.name}.yaml',
                                        check_only=args.dry_run)
        run_dir = summary.runs_dir(out) / job.name
        iterations = int(config.aurora.resolved_iterations(config.scenario))
        if runs.read_summary(run_dir) is not None:
            skipped += 1
            skipped_iterations += iterations
            continue
        resume = runs.has_checkpoint(run_dir)
        tasks.append(scheduler.Task(
            name=job.name,
            command=_command(args.via, config_path, run_dir, threads, resume, job.name),
            run_dir=run_dir, log_path=out / 'logs' / f'{job.name}.log', iterations=iterations,
            env=_environment(args.via, threads, out, job.name)))
    return jobs, tasks, skipped, skipped_iterations, threads


def _environment(via, threads, out, name):
    # Also caps the ROS nodes' torch and any BLAS the simulator workers load.
    env = {key: str(threads) for key in ('OMP_NUM_THREADS', 'MKL_NUM_THREADS',
                                         'OPENBLAS_NUM_THREADS')}
    if via == 'graph':
        env['ROS_LOG_DIR'] = str((out / 'logs' / 'ros' / name).resolve())
    return env


def _command(via, config_path, run_dir, threads, resume, name):
    if via == 'graph':
        # Each run in its own namespace so parallel graphs never hear each other.
        namespace = '/sweep_' + re.sub(r'[^A-Za-z0-9_]', '_', name)
        command = [sys.executable, '-m', 'raed_ros.cli', 'cell', '--config', str(config_path),
                   '--out', str(run_dir), '--namespace', namespace]
        return command + (['--resume'] if resume else [])
    command = [sys.executable, '-m', 'raed_ros.experiment.worker', str(config_path),
               str(run_dir), '--threads', str(threads)]
    return command + (['--resume'] if resume else [])


def run_sweep(args):
    """Plan, run what is not finished, then write summary, figures and report."""
    jobs, tasks, skipped, skipped_iterations, threads = build_tasks(args)
    out = pathlib.Path(args.out)
    if args.dry_run:
        for job in jobs:
            state = 'to run' if any(t.name == job.name for t in tasks) else 'finished'
            resume = any(t.name == job.name and '--resume' in t.command for t in tasks)
            print(f'{job.name}\tseed {job.seed}\t{"resume" if resume else state}')
        return 0
    print(f'raed experiment: {len(jobs)} runs ({skipped} finished, '
          f'{sum("--resume" in t.command for t in tasks)} to resume), {args.jobs} at a time, '
          f'seeds by the {seed_rule(out)!r} rule, out {out}', file=sys.stderr)
    started = time.monotonic()
    session = {'argv': ['raed', 'experiment'] + sys.argv[2:] if _called_as_cli() else None,
               'started': datetime.datetime.now(datetime.timezone.utc).isoformat(),
               'jobs': args.jobs, 'threads': threads, 'via': args.via,
               'executor': getattr(args, 'executor', 'local'),
               'runs_started': len(tasks), 'code': _code_version()}
    outcomes = {}
    try:
        outcomes = _execute(args, tasks, threads, skipped, skipped_iterations, len(jobs))
    finally:
        session['wall_s'] = time.monotonic() - started
        session['runs'] = {name: {'returncode': o.returncode, 'process_wall_s': o.wall_s}
                           for name, o in outcomes.items() if o.returncode is not None}
        _record_session(out, session)
    failed = [name for name, o in outcomes.items() if o.returncode != 0]
    write_report(out)
    if failed:
        print(f'raed experiment: {len(failed)} run(s) failed: {", ".join(failed)} '
              f'(logs in {out / "logs"}); call again to retry them', file=sys.stderr)
        return 1
    return 0


def _execute(args, tasks, threads, skipped, skipped_iterations, total_runs):
    # One call of the chosen executor; both return outcomes by run name.
    if getattr(args, 'executor', 'local') == 'ray':
        from raed_ros.experiment import ray_executor
        return ray_executor.run_tasks(tasks, threads, address=args.address,
                                      done_runs=skipped, done_iterations=skipped_iterations,
                                      total_runs=total_runs)
    if getattr(args, 'address', None):
        raise ValueError('--address: only with --executor ray')
    return scheduler.run_tasks(tasks, args.jobs, done_runs=skipped,
                               done_iterations=skipped_iterations, total_runs=total_runs,
                               groups=scheduler.core_groups(args.jobs, threads))


def _code_version():
    # Which code made the runs: the commit, '-dirty' when the tree had local edits.
    try:
        return subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=_PACKAGE_ROOT,
                              capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _called_as_cli():
    return len(sys.argv) > 1 and sys.argv[1] == 'experiment'


def seed_rule(out):
    """
    Return the seed rule of sweep folder ``out`` (:data:`plan.SEED_RULES`).

    The rule ``sweep.json`` records; else, for a folder that already holds
    configs or runs (made before the rule was recorded), the older per-method
    rule those were made with; else, for a new folder, :data:`plan.SEED_RULE`.
    A run's config records its seed as well, and a config that would now get
    another seed is refused (:func:`runs.write_config`), never re-run.
    """
    out = pathlib.Path(out)
    path = out / 'sweep.json'
    rule = json.loads(path.read_text()).get('seed_rule') if path.is_file() else None
    if rule is not None:
        if rule not in plan.SEED_RULES:
            raise ValueError(f'{path}: unknown seed_rule {rule!r}; expected one of '
                             f'{", ".join(plan.SEED_RULES)}')
        return rule
    configs, folder = out / 'configs', summary.runs_dir(out)
    made = (configs.is_dir() and any(configs.glob('*.yaml'))) or (
        folder.is_dir() and any(folder.iterdir()))
    return plan.LEGACY_SEED_RULE if made else plan.SEED_RULE


def _record_seed_rule(out, rule):
    # Before the first config is written, so that a folder always says its rule.
    path = out / 'sweep.json'
    record = json.loads(path.read_text()) if path.is_file() else {'sessions': []}
    if record.get('seed_rule') == rule:
        return
    record['seed_rule'] = rule
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + '\n')


def _record_session(out, session):
    path = out / 'sweep.json'
    record = json.loads(path.read_text()) if path.is_file() else {'sessions': []}
    record['sessions'].append(session)
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + '\n')


def _process_overhead(rows, sessions):
    # A run's process lives longer than its own wall_s (imports, simulator start-up,
    # final re-evaluation and files): the median difference, for the cost estimate.
    run_wall = {r['run']: r['wall_s'] for r in rows}
    gaps = [entry['process_wall_s'] - run_wall[name]
            for session in sessions for name, entry in (session.get('runs') or {}).items()
            if entry.get('returncode') == 0 and name in run_wall
            and entry['process_wall_s'] >= run_wall[name]]
    return float(sorted(gaps)[len(gaps) // 2]) if gaps else 0.0


def _settings(out, row):
    # The config of one run of the sweep (they differ only in the top level) against
    # the defaults, iterations resolved to the scenario's Table 1 budget on both sides.
    path = out / 'configs' / f'{row["run"]}.yaml'
    if not path.is_file():
        return None
    try:
        used = run_config_io.load(path)
    except ValueError:  # written by an older version of the config classes
        return None
    defaults = run_config_io.load(None, {'scenario': used.scenario})
    flat = []
    for config in (used, defaults):
        parameters = config.to_parameters()
        parameters['aurora.iterations'] = config.aurora.resolved_iterations(config.scenario)
        flat.append(parameters)
    return report.settings_table(*flat)


def write_report(out, results_page=None, figures_to=None, block=None, export=None):
    """
    Rebuild ``out``'s summary.csv, figures and report.md; optionally splice into a page.

    ``out`` may be a sweep directory or a committed data folder
    (:mod:`raed_ros.experiment.data`), whose summary.csv is then read, not rebuilt.
    ``export`` writes the sweep's committed data to that folder first.
    """
    out = pathlib.Path(out)
    from_data = data.is_data_folder(out)
    if from_data:
        rows, curves = data.load(out)
        runs_folder, name = None, data.source_name(out) or out.name
        examples = data.data_examples(out, rows)
    else:
        if export:
            data.export(out, export)
        rows = summary.collect_rows(out)
        summary.write_csv(rows, out / 'summary.csv')
        runs_folder, name = summary.runs_dir(out), out.name
        curves = data.run_curves(runs_folder, rows)
        examples = data.sweep_examples(runs_folder, rows)
    if not rows:
        print(f'raed experiment: no finished run under {summary.runs_dir(out)}', file=sys.stderr)
        return 1
    scenarios = {r['scenario'] for r in rows}
    if len(scenarios) > 1:
        raise ValueError(f'{out}: runs of several scenarios ({", ".join(sorted(scenarios))}); '
                         'one sweep directory holds one scenario')
    paths = figures.all_figures(rows, runs_folder, out / 'figures', curves, examples)
    record_path = out / 'sweep.json'
    sessions = json.loads(record_path.read_text())['sessions'] if record_path.is_file() else []
    argv = next((s['argv'] for s in reversed(sessions) if s.get('argv')), None)
    jobs = sessions[-1]['jobs'] if sessions else 1
    wall = sum(s.get('wall_s', 0.0) for s in sessions) if sessions else None
    overhead = _process_overhead(rows, sessions)
    command = shlex.join(argv) if argv else None
    settings = _settings(out, rows[0])
    versions = list(dict.fromkeys(s['code'] for s in sessions
                                  if s.get('code') and s.get('runs_started')))
    links = [(p.stem, f'figures/{p.name}') for p in paths]
    text = report.markdown(rows, links, command, wall, jobs, overhead_s=overhead,
                           settings=settings, code=versions, name=name,
                           curves=curves)
    (out / 'report.md').write_text(text)
    print(f'raed experiment: {len(rows)} runs -> {out / "summary.csv"}, {out / "report.md"}, '
          f'{len(paths)} figures in {out / "figures"}', file=sys.stderr)
    if results_page:
        page = pathlib.Path(results_page)
        if figures_to:
            folder = pathlib.Path(figures_to)
            folder.mkdir(parents=True, exist_ok=True)
            for path in paths:
                shutil.copyfile(path, folder / path.name)
            base = os.path.relpath(folder, page.parent)
            links = [(p.stem, f'{base}/{p.name}') for p in paths]
            text = report.markdown(rows, links, command, wall, jobs, overhead_s=overhead,
                                   settings=settings, code=versions, name=name,
                                   curves=curves)
        old = page.read_text() if page.is_file() else ''
        page.write_text(report.splice(old, block or rows[0]['scenario'], text))
        print(f'raed experiment: report spliced into {page}', file=sys.stderr)
    return 0
