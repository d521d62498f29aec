"""
A sweep's committed data: summary.csv plus compact per-run summaries.

``runs/`` of a sweep is git-ignored (collections and models are large), so the
numbers of docs/RESULTS.md are kept checkable by committing
``docs/data/<sweep>/``: ``summary.csv``, ``runs/<run>.json`` (the run's
summary.json plus its curves: iteration, collection size, L and the metrics at
each measured iteration), ``sweep.json`` (the sessions) and one run's resolved
config. ``raed experiment --report docs/data/<sweep>`` rebuilds the report's
tables and figures from that folder alone (all but the behaviour figure, which
needs the collections).
"""

import json
import pathlib
import shutil

from raed_ros.aurora import recorder
from raed_ros.experiment import summary

MARKER = 'data.json'
FORMAT = 'raed_ros.sweep-data/1'


def is_data_folder(folder):
    """Tell whether ``folder`` is a committed data folder (not a sweep directory)."""
    return (pathlib.Path(folder) / MARKER).is_file()


def _measured(curves):
    """Keep the rows where the metrics were measured (and the last one)."""
    keep = [i for i, value in enumerate(curves.get('diversity', [])) if value is not None]
    if curves['iteration'] and (not keep or keep[-1] != len(curves['iteration']) - 1):
        keep.append(len(curves['iteration']) - 1)
    return {name: [values[i] for i in keep] for name, values in curves.items()}


def run_curves(runs_folder, rows):
    """Return run name -> curves read from each run's metrics.csv (where present)."""
    curves = {}
    for row in rows:
        path = pathlib.Path(runs_folder) / row['run'] / 'metrics.csv'
        if path.is_file():
            curves[row['run']] = _measured(recorder.read_curves(path))
    return curves


def export(sweep_dir, dest):
    """Write ``sweep_dir``'s committed data into ``dest``; return the number of runs."""
    sweep_dir, dest = pathlib.Path(sweep_dir), pathlib.Path(dest)
    rows = summary.collect_rows(sweep_dir)
    (dest / 'runs').mkdir(parents=True, exist_ok=True)
    summary.write_csv(rows, dest / 'summary.csv')
    curves = run_curves(summary.runs_dir(sweep_dir), rows)
    for row in rows:
        run_dir = summary.runs_dir(sweep_dir) / row['run']
        record = json.loads((run_dir / 'summary.json').read_text())
        record['curves'] = curves.get(row['run'])
        (dest / 'runs' / f'{row["run"]}.json').write_text(json.dumps(record) + '\n')
    for name in ('sweep.json',):
        if (sweep_dir / name).is_file():
            shutil.copyfile(sweep_dir / name, dest / name)
    if rows and (sweep_dir / 'configs' / f'{rows[0]["run"]}.yaml').is_file():
        (dest / 'configs').mkdir(exist_ok=True)
        shutil.copyfile(sweep_dir / 'configs' / f'{rows[0]["run"]}.yaml',
                        dest / 'configs' / f'{rows[0]["run"]}.yaml')
    (dest / MARKER).write_text(json.dumps({'format': FORMAT, 'source': sweep_dir.name,
                                           'runs': len(rows)}) + '\n')
    return len(rows)


def load(folder):
    """Return (rows, curves) of a committed data folder."""
    folder = pathlib.Path(folder)
    rows = summary.read_csv(folder / 'summary.csv')
    curves = {}
    for row in rows:
        path = folder / 'runs' / f'{row["run"]}.json'
        if path.is_file():
            record = json.loads(path.read_text())
            if record.get('curves'):
                curves[row['run']] = record['curves']
    return rows, curves


def source_name(folder):
    """Return the name of the sweep a data folder was exported from."""
    return json.loads((pathlib.Path(folder) / MARKER).read_text()).get('source')
