"""
What a bag holds, sorted by episode: commands, observations, ground truth, verdicts.

:func:`index` reads every recorded message of a run once and keeps, per
episode id, the first complete copy of each (a re-sent command or a
duplicate result changes nothing, as in the AURORA node), plus the live
state published after each iteration (``diagnostics``, ``collection/bds``).
A message that does not decode is counted and reported, never fatal.

Episode ids on the wire carry the run's tag (:mod:`raed_ros.run_identity`);
the index keeps only the recorded run's messages (its ``raed_ros.run_id``, or
the tag of the earliest-received command), keyed by local id, so a recorder that
also heard another run on its domain changes nothing. Bags of format
``raed_ros.bag/1`` (before the tags) have untagged ids and clean ids from 10**15.
"""

import collections
import dataclasses
import json

from raed_ros import run_identity
from raed_ros.bag import graph, messages
from raed_ros.contract import topics

CLEAN_EPISODE_IDS = run_identity.CLEAN_EPISODE_IDS   # clean re-evaluations' local ids
LEGACY_FORMAT = 'raed_ros.bag/1'
LEGACY_CLEAN_EPISODE_IDS = 10 ** 15


@dataclasses.dataclass
class Episodes:
    """The episode traffic of a run, keyed by episode id."""

    commands: dict = dataclasses.field(default_factory=dict)        # id -> angles
    clean_commands: dict = dataclasses.field(default_factory=dict)  # id -> angles
    observations: dict = dataclasses.field(default_factory=dict)    # id -> (40, 40)
    truths: dict = dataclasses.field(default_factory=dict)          # id -> (pos, moved, traj)
    verdicts: dict = dataclasses.field(default_factory=dict)        # id -> dict | None
    applied: dict = dataclasses.field(default_factory=dict)         # id -> dict | None
    diagnostics: list = dataclasses.field(default_factory=list)     # [(t, values)]
    bds: list = dataclasses.field(default_factory=list)             # [(t, (N, 2))]
    counts: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    problems: list = dataclasses.field(default_factory=list)
    # Per session of a run (a resumed run's recorder starts a new bag): its first
    # iteration and its own Episodes, whose clean ids restart at CLEAN_EPISODE_IDS.
    segments: list = dataclasses.field(default_factory=list)
    # The graph topics the bag(s) recorded (relative names), with or without messages.
    recorded: set = dataclasses.field(default_factory=set)

    def clean_ids(self):
        """Return the clean re-evaluation ids, in the order they were given out."""
        return sorted(self.clean_commands)


def _keep(table, key, value):
    if key not in table:
        table[key] = value


class _RunFilter:
    """Maps recorded ids to the run's local ids; None for another run's messages."""

    def __init__(self, custom_data):
        self.legacy = custom_data.get('raed_ros.format') == LEGACY_FORMAT
        run_id = custom_data.get('raed_ros.run_id', '')
        self.tag = run_identity.parse_run_id(run_id) if run_id else None

    def find_tag(self, bag, namespace):
        """
        Without a recorded run id: take the tag of the earliest-received command.

        Found before anything is indexed, not at the first command met while
        indexing: a recorder writes what one poll took topic by topic, so a
        result can come before its command in the file (and with equal stamps
        in time order too), and would be dropped as another run's.
        """
        if self.legacy or self.tag is not None:
            return
        names = [n for n in bag.topics
                 if graph.relative(n, namespace) in (topics.CONTROLLER_TARGETS,
                                                     topics.CLEAN_TARGETS)]
        first = None
        for _, stamp, data in bag.messages(names):
            try:
                episode_id = messages.joint_state(data)[0]
            except (ValueError, KeyError, TypeError):
                continue       # counted as undecodable by the index
            if first is None or stamp < first[0]:
                first = (stamp, run_identity.split_id(episode_id)[0])
        if first is not None:
            self.tag = first[1]

    def local(self, episode_id):
        if self.legacy:
            return (episode_id - LEGACY_CLEAN_EPISODE_IDS + CLEAN_EPISODE_IDS
                    if episode_id >= LEGACY_CLEAN_EPISODE_IDS else episode_id)
        tag, local = run_identity.split_id(episode_id)
        return local if tag == self.tag else None


def recorded_topics(bag, namespace=''):
    """
    Return the graph topics ``bag`` recorded (relative names), messages or not.

    Its topics (a closed bag lists every recorded topic, with 0 messages too)
    and the recorder's list (``raed_ros.topics``, written at open: a cut bag
    has it too).
    """
    names = set(bag.topics)
    try:
        names |= set(json.loads(bag.custom_data.get('raed_ros.topics', '{}')))
    except (ValueError, TypeError):
        pass
    return {n for n in (graph.relative(name, namespace) for name in names) if n in graph.TOPICS}


def index(bag):
    """Read every graph message of ``bag`` (a :class:`raed_ros.bag.reader.Bag`)."""
    namespace = bag.custom_data.get('raed_ros.namespace', '')
    episodes = Episodes()
    episodes.recorded = recorded_topics(bag, namespace)
    run = _RunFilter(bag.custom_data)
    run.find_tag(bag, namespace)
    for topic, stamp, data in bag.messages():
        name = graph.relative(topic, namespace)
        if name not in graph.TOPICS:
            continue
        episodes.counts[name] += 1
        try:
            _add(episodes, name, stamp, data, run)
        except (ValueError, KeyError, TypeError) as error:
            if len(episodes.problems) < 20:
                episodes.problems.append(f'{topic} at {stamp}: {error}')
            episodes.counts['undecodable'] += 1
    return episodes


def _add(episodes, name, stamp, data, run):
    def keep(table, episode_id, value):
        local = run.local(episode_id)
        if local is None:
            episodes.counts['other_run'] += 1
        else:
            _keep(table, local, value)

    if name in (topics.CONTROLLER_TARGETS, topics.CLEAN_TARGETS):
        episode_id, _, angles = messages.joint_state(data)
        table = episodes.commands if name == topics.CONTROLLER_TARGETS else \
            episodes.clean_commands
        keep(table, episode_id, angles)
    elif name == topics.OBSERVATION:
        episode_id, observation = messages.image(data)
        keep(episodes.observations, episode_id, observation)
    elif name == topics.GROUND_TRUTH:
        for episode_id, *truth in messages.ground_truths(data):
            keep(episodes.truths, episode_id, tuple(truth))
    elif name in (topics.DISTRACTIONS, topics.APPLIED_DISTRACTION):
        table = episodes.verdicts if name == topics.DISTRACTIONS else episodes.applied
        for episode_id, value in messages.distractions(data):
            keep(table, episode_id, value)
    elif name == topics.DIAGNOSTICS:
        episodes.diagnostics.append((stamp, messages.diagnostics(data)))
    elif name == topics.COLLECTION_BDS:
        episodes.bds.append((stamp, messages.bds(data)))
