"""
Rebuild a recorded run from its bag and recompute the Sec. 4.3 metrics, without ROS.

The bag holds every episode's command, observation, ground truth and
distraction, but not which episodes the collection kept: that depends on the
representation's BDs, which change with every training. The analysis
therefore replays the AURORA core (:class:`raed_ros.aurora.Aurora`, same
config and seed, so the same asks) and answers each ask from the bag instead
of a simulator, checking that the recorded command of every episode is the
one the core asks for (a bag of another run or graph fails there). The
metrics come from the recorded ground truth: as happened from the episodes'
own, distraction-free ones from the recorded clean re-evaluation, through the
run recorder's own ``measure``. ``analysis.csv`` gets one row per iteration;
with the run's ``metrics.csv`` beside the bag both are compared value by
value (they must be equal to the last digit).

Only complete iterations are rebuilt: those whose ``diagnostics`` (published
by aurora_node once an iteration is done) the bag holds. A run stopped
mid-iteration leaves that iteration's commands and some results in the bag
but not its diagnostics (nor a metrics.csv row): it is left out, with a
warning. Bags of one run session (a respawned recorder's ``bag.1``: the same
``raed_ros.run_id``) are one segment; a gap between them (what arrived while
no recorder ran) ends the rebuild at the last iteration the bags hold whole.
"""

import csv
import math
import pathlib
import tempfile

import numpy as np

from raed_ros import config as config_io
from raed_ros import run_config as run_config_io
from raed_ros.bag import episodes as episodes_io
from raed_ros.bag import reader
from raed_ros.bag.writer import READABLE_FORMATS
from raed_ros.contract import topics
import yaml

BAG_NAME = 'bag'
BUDGET_KEY = 'aurora.iterations'
ROW_FIELDS = ('iteration', 'episodes', 'observations', 'ground_truths', 'applied_distractions',
              'distracted', 'collection_size', 'l', 'added', 'rejected')
COMPARED = ('collection_size', 'l', 'added', 'rejected')
ANGLE_TOLERANCE = 1e-9


class AnalysisError(ValueError):
    """The bag cannot be analysed; the message says why."""


def find_bags(path):
    """Return the bag directories of a run directory (``bag``, ``bag.1`` ...) or ``[path]``."""
    path = pathlib.Path(path)
    if (path / 'metadata.yaml').is_file() or any(path.glob('*.mcap')) or \
            any(path.glob('*.db3')):
        return [path]
    bags = sorted((p for p in path.glob(BAG_NAME + '*') if p.is_dir()
                   and not p.name.startswith('.')),
                  key=lambda p: (len(p.name), p.name))
    if not bags:
        raise AnalysisError(f'{path}: neither a bag nor a run directory with a {BAG_NAME}/ '
                            '(record with raed cell --record or raed run --record)')
    return bags


def run_config_of(bag):
    """Return the RunConfig a bag was recorded with; AnalysisError for a foreign bag."""
    custom = bag.custom_data
    document = custom.get('raed_ros.config')
    if not document:
        raise AnalysisError(f'{bag.path}: no raed_ros run config in its metadata: not a bag '
                            'recorded by raed_ros (recorder_node / raed run --record)')
    if custom.get('raed_ros.format') not in READABLE_FORMATS:
        raise AnalysisError(f'{bag.path}: bag format {custom.get("raed_ros.format")!r} '
                            f'(package {custom.get("raed_ros.version")}); this package reads '
                            f'{", ".join(map(repr, READABLE_FORMATS))}')
    try:
        tree = yaml.safe_load(document)
        flat = config_io.flatten(tree[config_io.WILDCARD_NODE]['ros__parameters'])
        return run_config_io.from_parameters(flat)
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as error:
        raise AnalysisError(f'{bag.path}: its run config does not load here ({error}); '
                            'recorded by another package version?') from None


def _ground_truth(truth, distraction):
    from raed_ros.cell import Distraction, GroundTruth
    positions, moved, trajectory = truth
    return GroundTruth(final_positions=positions, trajectory=trajectory, moved=moved,
                       distraction=None if distraction is None else
                       Distraction.from_dict(distraction))


def _check_commands(table, ids, controllers, what):
    """Raise AnalysisError unless every recorded command is what the core asks for."""
    from raed_ros.bag.messages import angles_to_controller
    for episode_id, controller in zip(ids, controllers):
        angles = table.get(int(episode_id))
        if angles is None:
            continue
        if angles.shape != controller.shape or \
                np.abs(angles_to_controller(angles) - controller).max() > ANGLE_TOLERANCE:
            raise AnalysisError(f'{what} of episode {episode_id} in the bag is not the one '
                                'this run config asks for: a bag of another run, or of '
                                'another package version')


class _CleanFromBag:
    """
    The run recorder's clean evaluator, answered from the recorded re-evaluation.

    ``episodes`` is one bag's: the ids of a clean re-evaluation restart with
    each run session (and its bag).
    """

    def __init__(self, episodes):
        self.episodes = episodes
        self.ids = episodes.clean_ids()
        self.next = 0

    def __call__(self, controllers):
        ids = self.ids[self.next:self.next + len(controllers)]
        self.next += len(controllers)
        if len(ids) < len(controllers):
            raise AnalysisError('the bag holds fewer clean re-evaluation episodes than the '
                                'metrics need (recording started late or stopped early)')
        if ids and ids[-1] - ids[0] != len(ids) - 1:
            # A session gives its clean re-runs consecutive ids: some were never recorded.
            raise AnalysisError('clean re-evaluation episodes are missing from the bag (a gap '
                                'in the recording: the recorder died and was respawned?)')
        _check_commands(self.episodes.clean_commands, ids, np.asarray(controllers),
                        'clean re-evaluation command')
        missing = [i for i in ids if i not in self.episodes.truths]
        if missing:
            raise AnalysisError(f'clean re-evaluation ground truth of {len(missing)} '
                                'episode(s) is not in the bag')
        return [_ground_truth(self.episodes.truths[i], None) for i in ids]


def _measured_clean(episodes):
    """
    Tell whether the run measured the distraction-free metrics.

    False only when the bag holds no clean re-evaluation and aurora_node's
    recorded diagnostics left the clean diversity empty at every iteration
    (a real cell with ``clean_metrics: false``). A simulated run re-runs only
    distracted members, so a run at p = 0 has no clean commands but does
    report its clean metrics.
    """
    if episodes.clean_commands:
        return True
    reported = [values['diversity'] for _, values in episodes.diagnostics
                if 'diversity' in values]
    return not reported or any(v not in ('', 'None', 'nan') for v in reported)


def _as_happened_only(recorder_class):
    """
    Return a run recorder that leaves the distraction-free metrics empty.

    For a bag without any clean re-evaluation: a real cell's run
    (``clean_metrics: false``: nothing is re-run), whose own metrics.csv has
    those cells empty too. The metrics as happened come from the recorded
    ground truth as usual.
    """
    from raed_ros.aurora import metrics

    class AsHappenedOnly(recorder_class):
        def measure(self, search):
            values = dict.fromkeys(metrics.metric_names(self.scenario))
            if len(search.collection):
                values.update(self.as_happened(search))
            return values, 0.0

    return AsHappenedOnly


def _iterations(episodes, search):
    """
    Return how many iterations the bag shows complete.

    The last iteration whose diagnostics it holds; none when it recorded the
    diagnostics topic and got none (a run stopped in its first iteration).
    A bag without that topic: every iteration its commands cover.
    """
    done = [int(values['iteration']) for _, values in episodes.diagnostics
            if 'iteration' in values]
    if done:
        return max(done)
    return 0 if topics.DIAGNOSTICS in episodes.recorded else search.iterations


def _diagnostics_of(episodes, iteration):
    """Return the diagnostics values the run published after ``iteration``, or None."""
    for _, values in episodes.diagnostics:
        if values.get('iteration') == str(iteration):
            return values
    return None


def _told_without(values):
    """Return how many episodes the run told without a result (rejected, missing)."""
    try:
        return int(values.get('rejected', 0)) + int(values.get('missing', 0))
    except ValueError:
        return None


def rebuild(episodes, run_config, progress=None):
    """
    Replay the run against the recorded episodes; return ``(rows, search, warnings)``.

    Each row: iteration, episodes asked, observations / ground truths /
    applied distractions found in the bag, distracted episodes, collection
    size, L, added, rejected and, on the metrics cadence, the metrics. A bag
    that ends early (a killed recorder, a stopped run) ends the rebuild with
    a warning at the last iteration it covers.
    """
    from raed_ros.aurora.metrics import metric_names
    from raed_ros.aurora.recorder import RunRecorder
    from raed_ros.aurora.runner import build_search
    _AsHappenedOnly = _as_happened_only(RunRecorder)
    search = build_search(run_config)
    segments = sorted(episodes.segments or [(1, episodes)], key=lambda s: s[0])
    recorder, rows, warnings = None, [], []
    last = min(_iterations(episodes, search), search.iterations)
    batch_size = run_config.aurora.batch_size
    later = sorted(e for e in episodes.commands if e // batch_size + 1 > last)
    if later and last < search.iterations:
        reported = f'up to iteration {last}' if last else 'no iteration'
        warnings.append(f'the bag ends during iteration {last + 1} ({len(later)} command(s) '
                        f'of iterations after {last}, no diagnostics of them: the run or its '
                        f'recording stopped mid-iteration): reported {reported}')
    while search.iteration < last:
        batch = search.ask()
        if segments and segments[0][0] <= batch.iteration:
            # A new session of the run (resumed): a new run recorder, empty cache and
            # all, answered from that session's own clean re-evaluation.
            # measure() writes nothing: the directory is never created.
            kind = RunRecorder if _measured_clean(segments[0][1]) else _AsHappenedOnly
            recorder = kind(pathlib.Path(tempfile.gettempdir()) / 'raed_analyze_unused',
                            run_config, clean_evaluator=_CleanFromBag(segments[0][1]),
                            progress=False)
            segments.pop(0)
        present = sum(int(i) in episodes.commands for i in batch.episode_ids)
        if present < len(batch.episode_ids):
            if not rows:
                raise AnalysisError(f'iteration {batch.iteration}: {present} of its '
                                    f'{len(batch.episode_ids)} commands are in the bag '
                                    '(recording started late, or a bag of another run)')
            warnings.append(f'the bag ends during iteration {batch.iteration} ({present} of '
                            f'{len(batch.episode_ids)} commands): rebuilt up to iteration '
                            f'{rows[-1]["iteration"]}')
            break
        _check_commands(episodes.commands, batch.episode_ids, batch.controllers, 'the command')
        lacking = sum(int(i) not in episodes.observations for i in batch.episode_ids)
        published = _diagnostics_of(episodes, batch.iteration)
        if published is None and episodes.diagnostics:
            warnings.append(f'iteration {batch.iteration}: its diagnostics are not in the bag '
                            '(no recorder ran when the run published them: a gap in the '
                            f'recording); rebuilt up to iteration {batch.iteration - 1}')
            break
        told_without = None if published is None else _told_without(published)
        if told_without is not None and lacking > told_without:
            warnings.append(f'iteration {batch.iteration}: {lacking} observation(s) are not in '
                            f'the bag, the run told {told_without} episode(s) without one (a '
                            'gap in the recording: the recorder died and was respawned?); '
                            f'rebuilt up to iteration {batch.iteration - 1}')
            break
        observations, truths = [], []
        for episode_id in batch.episode_ids:
            episode_id = int(episode_id)
            truth = episodes.truths.get(episode_id)
            observations.append(episodes.observations.get(episode_id))
            truths.append(None if truth is None else
                          _ground_truth(truth, episodes.applied.get(episode_id)))
        report = search.tell(batch.episode_ids, observations, truths)
        ids = [int(i) for i in batch.episode_ids]
        row = {'iteration': report.iteration, 'episodes': len(ids),
               'observations': sum(i in episodes.observations for i in ids),
               'ground_truths': sum(i in episodes.truths for i in ids),
               'applied_distractions': sum(i in episodes.applied for i in ids),
               'distracted': sum(episodes.applied.get(i) is not None for i in ids),
               'collection_size': report.collection_size, 'l': report.threshold,
               'added': report.added, 'rejected': len(report.rejected)}
        if search.done or report.iteration % run_config.aurora.metrics_every == 0:
            try:
                values, _ = recorder.measure(search)
            except AnalysisError as error:
                warnings.append(f'iteration {report.iteration}: {error}; rebuilt up to '
                                f'iteration {report.iteration - 1}')
                break
            row.update(values)
        else:
            row.update(dict.fromkeys(metric_names(run_config.scenario), ''))
        rows.append(row)
        if progress:
            progress(row)
    return rows, search, warnings, recorder


def _kind(value, known):
    if not known:
        return ''
    return 'none' if value is None else str(value.get('kind', '?'))


def episode_rows(episodes, search, batch_size):
    """
    Return one row per recorded episode: what was commanded, drawn, applied and kept.

    ``verdict`` is what the distraction node drew, ``applied`` what the
    simulator reports it ran with (they must agree), ``moved`` whether an
    object of interest moved as it happened, ``kept`` whether the episode is
    in the final collection.
    """
    kept = {int(i) for i in search.collection['episode_ids']} if len(search.collection) \
        else set()
    rows = []
    for episode_id in sorted(episodes.commands):
        truth = episodes.truths.get(episode_id)
        rows.append({
            'episode_id': episode_id, 'iteration': episode_id // batch_size + 1,
            'observation': int(episode_id in episodes.observations),
            'verdict': _kind(episodes.verdicts.get(episode_id), episode_id in episodes.verdicts),
            'applied': _kind(episodes.applied.get(episode_id), episode_id in episodes.applied),
            'moved': '' if truth is None else int(bool(truth[1].any())),
            'kept': int(episode_id in kept)})
    return rows


EPISODE_FIELDS = ('episode_id', 'iteration', 'observation', 'verdict', 'applied', 'moved',
                  'kept')


def write_rows(path, rows, fieldnames=None):
    """Write ``rows`` (dicts with the same keys; ``fieldnames`` when none) as a CSV file."""
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]) if rows else fieldnames)
        writer.writeheader()
        writer.writerows(rows)


def _same(a, b):
    a = '' if a is None else str(a)
    b = '' if b is None else str(b)
    if a in ('', 'nan') or b in ('', 'nan'):
        return a in ('', 'nan') and b in ('', 'nan')
    return float(a) == float(b)


def compare(rows, metrics_csv, scenario):
    """Return the differences between the rebuilt rows and the run's metrics.csv (none: [])."""
    from raed_ros.aurora.metrics import metric_names
    with open(metrics_csv, newline='') as stream:
        recorded = {int(r['iteration']): r for r in csv.DictReader(stream)}
    differences = []
    for row in rows:
        theirs = recorded.get(row['iteration'])
        if theirs is None:
            differences.append(f'iteration {row["iteration"]}: not in {metrics_csv}')
            continue
        for name in COMPARED + metric_names(scenario):
            if not _same(row.get(name), theirs.get(name)):
                differences.append(f'iteration {row["iteration"]} {name}: bag '
                                   f'{row.get(name)!r}, metrics.csv {theirs.get(name)!r}')
    return differences


def load(path):
    """Open every bag of ``path``; return ``(bags, episodes, run_config, warnings)``."""
    bags, warnings = [], []
    try:
        for bag_path in find_bags(path):
            bags.append(reader.open_bag(bag_path))
    except reader.BagError as error:
        raise AnalysisError(str(error)) from None
    # A resumed run may have extended its budget (as raed run --resume allows): the
    # last session's config has the run's final budget; everything else must match.
    config = run_config_of(bags[-1])
    episodes = episodes_io.Episodes()
    sessions = []   # the run id of each segment

    def comparable(run_config):
        parameters = run_config.to_parameters()
        parameters.pop(BUDGET_KEY, None)
        return parameters

    for bag in bags:
        if comparable(run_config_of(bag)) != comparable(config):
            raise AnalysisError(f'{bag.path}: recorded with another run config than '
                                f'{bags[-1].path}')
        if bag.recovered:
            warnings.append(f'{bag.path}: recovered ({bag.custom_data["raed_ros.recovered"]}); '
                            'messages after the last flush are lost')
        if 'raed_ros.repaired' in bag.custom_data:
            warnings.append(f'{bag.path}: repaired ({bag.custom_data["raed_ros.repaired"]}); '
                            'messages after its last flush are lost')
        start = bag.custom_data.get('raed_ros.recording_start', 'unknown')
        if start != 'start':
            warnings.append(f'{bag.path}: recording started {start}')
        part = episodes_io.index(bag)
        for name in ('commands', 'observations', 'truths', 'verdicts', 'applied'):
            table = getattr(episodes, name)
            for key, value in getattr(part, name).items():
                if key < episodes_io.CLEAN_EPISODE_IDS:
                    table.setdefault(key, value)
        episodes.recorded |= part.recorded
        session = bag.custom_data.get('raed_ros.run_id', '')
        if part.commands and session and sessions and sessions[-1] == session:
            _merge(episodes.segments[-1][1], part)   # a respawned recorder: the same session
        elif part.commands:
            first = min(part.commands) // config.aurora.batch_size + 1
            episodes.segments.append((first, part))
            sessions.append(session)
        episodes.diagnostics += part.diagnostics
        episodes.bds += part.bds
        episodes.counts.update(part.counts)
        episodes.problems += part.problems
        bag.close()
    if episodes.counts['undecodable']:
        warnings.append(f'{episodes.counts["undecodable"]} message(s) did not decode, e.g. '
                        + '; '.join(episodes.problems[:3]))
    return bags, episodes, config, warnings


def _merge(into, part):
    """Add the episodes of ``part`` that ``into`` lacks (the next bag of one session)."""
    for name in ('commands', 'clean_commands', 'observations', 'truths', 'verdicts',
                 'applied'):
        table = getattr(into, name)
        for key, value in getattr(part, name).items():
            table.setdefault(key, value)


def finite(value):
    """Return ``value`` as a float, None for empty / NaN (for JSON)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(value) else value
