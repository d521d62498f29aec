"""
summary.csv: one row per finished run of a sweep, read from the runs' summary.json.

The rows are rebuilt from the run directories every time, so the table always
says what is on disk: a run that was resumed, repeated or added later appears
once, with the numbers its own summary.json holds.
"""

import csv
import pathlib
import re

from raed_ros.aurora import recorder
from raed_ros.experiment import diagnostics, runs

# The metrics of Section 4.3 as the runner names them (docs/DESIGN.md, "Runs"): measured
# on the distraction-free re-evaluation of the collection, and as the episodes happened.
METRICS = ('diversity', 'no_move', 'no_move_both')
METRIC_COLUMNS = METRICS + tuple(m + '_as_happened' for m in METRICS)
# How the network trained (summary.json "precision"): part of a result, since the
# fast path picks bfloat16 by itself on AMX / AVX512-BF16 CPUs.
PRECISION_COLUMNS = ('device', 'dtype', 'threads', 'cpu_model', 'cpu_bf16')
# Whether the run converged (raed_ros.aurora.metrics.convergence), and the smallest /
# largest collection size over its last fifth relative to the target (the L control's
# band, raed_ros.aurora.recorder.convergence_of).
CONVERGENCE_COLUMNS = ('converged', 'diversity_change', 'collection_size_change',
                       'size_band_low', 'size_band_high', 'settled_at')
# What the representation learned (raed_ros.experiment.diagnostics): the prediction
# error against the mean image, and for RAED-KLPENALTY the encoder's sigma and the
# spread of its means (how much of a sampled BD is noise).
DIAGNOSTIC_COLUMNS = diagnostics.KEYS
COLUMNS = (('scenario', 'method', 'level', 'rep', 'seed') + METRIC_COLUMNS
           + ('collection_size', 'iterations', 'wall_s') + DIAGNOSTIC_COLUMNS
           + CONVERGENCE_COLUMNS + PRECISION_COLUMNS + ('run',))
_RUN_NAME = re.compile(r'^(?P<method>[a-z-]+)_p(?P<level>\d\.\d{3})_rep(?P<rep>\d+)$')


def runs_dir(out_dir):
    """Return the folder holding one directory per run."""
    return pathlib.Path(out_dir) / 'runs'


def _metric(summary, key):
    value = summary.get(key, (summary.get('metrics') or {}).get(key))
    return None if value is None else float(value)


def row_from_summary(name, summary):
    """Return the summary.csv row of run ``name`` from its summary.json dict."""
    match = _RUN_NAME.match(name)
    if match is None:
        raise ValueError(f'{name}: not a sweep run name (method_pLEVEL_repN)')
    row = {'scenario': summary['scenario'], 'method': summary['method'],
           'level': float(summary['stochasticity']), 'rep': int(match['rep']),
           'seed': int(summary['seed'])}
    if row['method'] != match['method'] or abs(row['level'] - float(match['level'])) > 1e-9:
        raise ValueError(f'{name}: its summary.json says {row["method"]} at p={row["level"]}')
    row.update({key: _metric(summary, key) for key in METRIC_COLUMNS})
    row.update(collection_size=int(summary['collection_size']),
               iterations=int(summary['iterations']), wall_s=float(summary['wall_s']),
               run=name)
    row.update({key: summary.get(key) for key in DIAGNOSTIC_COLUMNS})
    precision = summary.get('precision') or {}
    row.update({key: precision.get(key) for key in PRECISION_COLUMNS})
    convergence = summary.get('convergence') or {}
    band = convergence.get('collection_size_band') or [None, None]
    row.update(converged=convergence.get('converged'),
               diversity_change=convergence.get('diversity_change'),
               collection_size_change=convergence.get('collection_size_change'),
               size_band_low=band[0], size_band_high=band[1],
               settled_at=convergence.get('settled_at'))
    return row


def collect_rows(out_dir):
    """
    Return the rows of every finished run under ``out_dir/runs``, sorted.

    Runs that kept their model and collection also get the representation's
    diagnostics (:mod:`raed_ros.experiment.diagnostics`).
    """
    rows = []
    folder = runs_dir(out_dir)
    for run_dir in sorted(folder.iterdir()) if folder.is_dir() else ():
        summary = runs.read_summary(run_dir)
        if summary is not None and _RUN_NAME.match(run_dir.name):
            if (run_dir / 'metrics.csv').is_file() and 'settled_at' not in (
                    summary.get('convergence') or {}):
                # Runs that predate a convergence field get it from their curves.
                summary['convergence'] = {
                    **recorder.convergence_of(run_dir / 'metrics.csv'),
                    **(summary.get('convergence') or {})}
            row = row_from_summary(run_dir.name, summary)
            if (run_dir / 'model.pt').is_file() and (run_dir / 'collection.npz').is_file():
                row.update(diagnostics.cached_diagnostics(out_dir, run_dir.name, folder))
            rows.append(row)
    rows.sort(key=lambda r: (r['scenario'], r['method'], r['level'], r['rep']))
    return rows


def write_csv(rows, path):
    """Write ``rows`` to ``path`` with the COLUMNS header (atomically)."""
    path = pathlib.Path(path)
    temporary = path.with_suffix('.tmp')
    with open(temporary, 'w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    temporary.replace(path)
    return path


def read_csv(path):
    """Read summary.csv back, numbers as numbers, blanks as None."""
    numeric = set(METRIC_COLUMNS) | set(DIAGNOSTIC_COLUMNS) | {
        'level', 'wall_s', 'diversity_change', 'collection_size_change', 'size_band_low',
        'size_band_high'}
    integers = {'rep', 'seed', 'collection_size', 'iterations', 'threads', 'settled_at'}
    booleans = {'converged'}
    rows = []
    with open(path, newline='') as handle:
        for raw in csv.DictReader(handle):
            row = {}
            for key, value in raw.items():
                if value == '' and key != 'run':
                    row[key] = None
                elif key in numeric:
                    row[key] = float(value)
                elif key in integers:
                    row[key] = int(value)
                elif key in booleans:
                    row[key] = value == 'True'
                else:
                    row[key] = value
            rows.append(row)
    return rows
