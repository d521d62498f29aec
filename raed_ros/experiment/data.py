"""
A sweep's committed data: summary.csv plus compact per-run summaries.

``runs/`` of a sweep is git-ignored (collections and models are large), so the
numbers of docs/RESULTS.md are kept checkable by committing
``docs/data/<sweep>/``: ``summary.csv``, ``runs/<run>.json`` (the run's
summary.json plus its curves: iteration, collection size, L and the metrics at
each measured iteration), ``sweep.json`` (the sessions) and one run's resolved
config, and for the Appendix A grid the predictions and observations of a few
members of AE's and RAED's typical run at the highest level
(``runs/<run>.appendix.npz``, bits packed). ``raed experiment --report
docs/data/<sweep>`` rebuilds the report's tables and figures from that folder
alone (all but the behaviour figure, which needs the collections).
"""

import json
import pathlib
import shutil

import numpy as np

from raed_ros.aurora import figures as run_figures
from raed_ros.aurora import recorder
from raed_ros.experiment import figures, summary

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


APPENDIX_METHODS = ('ae', 'raed')


def appendix_runs(rows):
    """Return {method: row} of the runs the Appendix A grid shows (typical, highest p)."""
    if not rows:
        return {}
    level = max(r['level'] for r in rows)
    chosen = {m: figures.typical_run(rows, m, level) for m in APPENDIX_METHODS}
    return {m: row for m, row in chosen.items() if row is not None}


def run_examples(run_dir):
    """Return (predictions, observations) of a finished run's grid members, or None."""
    run_dir = pathlib.Path(run_dir)
    if not ((run_dir / 'model.pt').is_file() and (run_dir / 'collection.npz').is_file()):
        return None
    import torch
    torch.set_num_threads(1)
    from raed_ros.models import Representation
    representation = Representation.load(run_dir / 'model.pt')
    with np.load(run_dir / 'collection.npz') as stored:
        arrays = {name: stored[name] for name in ('controllers', 'observations',
                                                  'clean_moved')}
    return run_figures.run_predictions(representation, arrays)


def sweep_examples(runs_folder, rows):
    """Return {method: (row, predictions, observations)} for the grid, from run folders."""
    out = {}
    for method, row in appendix_runs(rows).items():
        examples = run_examples(pathlib.Path(runs_folder) / row['run'])
        if examples is not None:
            out[method] = (row,) + examples
    return out


def _pack(images):
    images = np.asarray(images) > run_figures.THRESHOLD
    return np.packbits(images.reshape(len(images), -1), axis=1), np.array(images.shape[1:])


def _unpack(bits, shape):
    count = int(np.prod(shape))
    return np.unpackbits(bits, axis=1)[:, :count].reshape((len(bits),) + tuple(shape))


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
    for method, (row, predictions, observations) in sweep_examples(
            summary.runs_dir(sweep_dir), rows).items():
        packed_predictions, shape = _pack(predictions)
        packed_observations, _ = _pack(observations)
        np.savez_compressed(dest / 'runs' / f'{row["run"]}.appendix.npz',
                            predictions=packed_predictions, observations=packed_observations,
                            shape=shape)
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


def data_examples(folder, rows):
    """Return {method: (row, predictions, observations)} for the grid, from a data folder."""
    out = {}
    for method, row in appendix_runs(rows).items():
        path = pathlib.Path(folder) / 'runs' / f'{row["run"]}.appendix.npz'
        if path.is_file():
            with np.load(path) as stored:
                out[method] = (row, _unpack(stored['predictions'], stored['shape']),
                               _unpack(stored['observations'], stored['shape']))
    return out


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
