"""
``raed analyze BAG_OR_RUN_DIR [--out DIR] [--retrain METHOD]``: a recorded run, offline.

Reads the bag(s) of a run (``raed cell --record`` / ``raed run --record``)
with rosbags only, rebuilds every iteration (:mod:`raed_ros.bag.analysis`),
writes ``analysis.csv`` (per iteration), ``episodes.csv`` (per episode),
``analysis.json`` and the figures into ``--out``
(default ``RUN_DIR/analysis``) and, when the run's ``metrics.csv`` is
there, checks the recomputed metrics against it (exit status 3 on a
difference). ``--retrain METHOD`` trains that representation on the final
collection's recorded (controller, observation) pairs and reports how the
same controllers' BDs would have differed. Bad input (no bag, a foreign or
truncated bag) ends with a message and exit status 2, never a traceback.
"""

import json
import pathlib
import sys

import numpy as np

from raed_ros.bag import analysis
from raed_ros.models.registry import LEARNERS
from rosbags.rosbag2 import ReaderError


def add_arguments(parser):
    """Register the options of ``raed analyze``."""
    parser.add_argument('path', help='a bag directory, or a run directory holding bag/')
    parser.add_argument('--out', help='output directory (default: RUN_DIR/analysis)')
    parser.add_argument('--retrain', action='append', default=[], choices=LEARNERS,
                        metavar='METHOD', help=f'train METHOD ({" | ".join(LEARNERS)}) '
                        'offline on the recorded pairs; repeatable')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')


def _run_dir(path):
    path = pathlib.Path(path)
    return path if (path / 'metrics.csv').is_file() else path.parent


def _distracted(search):
    return search.collection['distractions'][:, 0] != 0


def _figures(out, rows, search, config, episodes, run_dir, recorder):
    from raed_ros.bag import figures
    written = []
    folder = out / 'figures'
    folder.mkdir(parents=True, exist_ok=True)
    figures.metrics_over_iterations(folder / 'metrics.png', rows, config)
    written.append(folder / 'metrics.png')
    if len(search.collection):
        try:
            clean = recorder.clean_ground_truth(search)   # cached by the last measure
        except analysis.AnalysisError:
            clean = None     # a cut bag without the last re-evaluation: no outcome figure
        if clean:
            arrays = {'clean_' + name: value for name, value in clean.items()}
            written.append(figures.outcomes(folder, config.scenario, arrays, config))
        bds = episodes.bds[-1][1] if episodes.bds else search.collection['bds']
        distracted = _distracted(search)
        if len(bds) == len(distracted):
            figures.bd_space(folder / 'bd_space.png', bds, distracted, config)
            written.append(folder / 'bd_space.png')
        model = run_dir / 'model.pt'
        if model.is_file():
            from raed_ros.models import Representation
            representation = Representation.load(model)
            count = min(figures.PREDICTION_COLUMNS, len(search.collection))
            controllers = search.collection['controllers'][:count]
            observations = search.collection['observations'][:count]
            predicted = np.asarray(representation.predict(controllers, observations))
            figures.predictions(folder / 'predictions.png', observations, predicted, config)
            written.append(folder / 'predictions.png')
    return [str(p) for p in written]


def _pairwise(points):
    points = np.asarray(points, dtype=np.float64)
    points = (points - points.mean(axis=0)) / (points.std(axis=0) + 1e-12)
    difference = points[:, None, :] - points[None, :, :]
    upper = np.triu_indices(len(points), 1)
    return np.sqrt((difference ** 2).sum(axis=-1))[upper]


def _separation(bds, distracted):
    """Mean distance of distracted members from the others' centroid, in BD spreads."""
    bds = np.asarray(bds, dtype=np.float64)
    if distracted.all() or not distracted.any():
        return None
    spread = float(np.sqrt(bds.var(axis=0).sum())) + 1e-12
    centre = bds[~distracted].mean(axis=0)
    return float(np.linalg.norm(bds[distracted] - centre, axis=1).mean() / spread)


def retrain(method, search, config, out, figures_on):
    """Train ``method`` on the collection's recorded pairs; return how its BDs differ."""
    from raed_ros.models import make_representation
    controllers = search.collection['controllers']
    observations = search.collection['observations']
    representation = make_representation(method, scenario=config.scenario,
                                         config=config.training, seed=config.seed)
    report = representation.fit(controllers, observations)
    bds = np.asarray(representation.encode(controllers, observations))
    original = np.asarray(search.collection['bds'])
    distracted = _distracted(search)
    result = {'method': method, 'members': len(controllers), 'epochs': report.epochs,
              'distracted_members': int(distracted.sum()),
              'pairwise_distance_correlation':
                  float(np.corrcoef(_pairwise(original), _pairwise(bds))[0, 1])
                  if len(bds) > 2 else None,
              'distracted_separation_run': _separation(original, distracted),
              'distracted_separation_retrained': _separation(bds, distracted)}
    np.save(out / f'retrain_{method}_bds.npy', bds)
    if figures_on:
        from raed_ros.bag import figures
        figures.bd_space(out / 'figures' / f'bd_space_{method}.png', bds, distracted, config)
    return result


def analyze(path, out=None, retrain_methods=(), figures_on=True, log=print):
    """Analyse ``path``; return ``(status, summary)`` (0 ok, 2 unusable input, 3 mismatch)."""
    path = pathlib.Path(path)
    bags, episodes, config, warnings = analysis.load(path)
    for warning in warnings:
        log(f'raed analyze: warning: {warning}')
    run_dir = _run_dir(bags[0].path)
    out = pathlib.Path(out) if out else run_dir / 'analysis'
    out.mkdir(parents=True, exist_ok=True)
    log(f'raed analyze: {len(bags)} bag(s), {sum(episodes.counts.values())} messages; '
        f'{config.scenario}, {config.method}, p = {config.stochasticity}, seed {config.seed}')
    rows, search, rebuild_warnings, recorder = analysis.rebuild(episodes, config)
    for warning in rebuild_warnings:
        log(f'raed analyze: warning: {warning}')
    warnings = warnings + rebuild_warnings
    from raed_ros.aurora.metrics import metric_names
    names = metric_names(config.scenario)
    # Only complete iterations: none when the run stopped during its first.
    analysis.write_rows(out / 'analysis.csv', rows, analysis.ROW_FIELDS + names)
    per_episode = analysis.episode_rows(episodes, search, config.aurora.batch_size)
    analysis.write_rows(out / 'episodes.csv', per_episode, analysis.EPISODE_FIELDS)
    mismatches = sum(1 for r in per_episode if r['verdict'] and r['applied']
                     and r['verdict'] != r['applied'])
    if mismatches:
        warnings.append(f'{mismatches} episode(s) ran with another distraction than drawn')
    last = rows[-1] if rows else dict(dict.fromkeys(names), iteration=0, collection_size=0)
    summary = {'bags': [str(b.path) for b in bags], 'iterations': last['iteration'],
               'collection_size': last['collection_size'],
               'messages': dict(episodes.counts), 'warnings': warnings,
               'episodes': len(per_episode), 'verdict_mismatches': mismatches,
               'metrics': {k: analysis.finite(v) for k, v in last.items()
                           if k.startswith(('diversity', 'no_move'))}}
    status = 0
    metrics_csv = run_dir / 'metrics.csv'
    if metrics_csv.is_file():
        differences = analysis.compare(rows, metrics_csv, config.scenario)
        summary['matches_metrics_csv'] = not differences
        summary['differences'] = differences[:20]
        for line in differences[:20]:
            log(f'raed analyze: differs: {line}')
        status = 3 if differences else 0
    if figures_on and rows:
        summary['figures'] = _figures(out, rows, search, config, episodes, run_dir, recorder)
    if retrain_methods and not len(search.collection):
        warnings.append('nothing to retrain on: no complete iteration, an empty collection')
        retrain_methods = ()
    summary['retrain'] = [retrain(m, search, config, out, figures_on) for m in retrain_methods]
    (out / 'analysis.json').write_text(json.dumps(summary, indent=2) + '\n')
    return status, summary


def main(args):
    """Run the analysis; print its summary as JSON; return the status."""
    try:
        status, summary = analyze(args.path, args.out, args.retrain, not args.no_figures,
                                  log=lambda line: print(line, file=sys.stderr))
    except (analysis.AnalysisError, OSError, ReaderError) as error:
        print(f'raed analyze: {error}', file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return status
