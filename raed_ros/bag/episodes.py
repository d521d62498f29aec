"""
What a bag holds, sorted by episode: commands, observations, ground truth, verdicts.

:func:`index` reads every recorded message of a run once and keeps, per
episode id, the first complete copy of each (a re-sent command or a
duplicate result changes nothing, as in the AURORA node), plus the live
state published after each iteration (``diagnostics``, ``collection/bds``).
A message that does not decode is counted and reported, never fatal.
"""

import collections
import dataclasses

from raed_ros.bag import graph, messages
from raed_ros.nodes import topics

CLEAN_EPISODE_IDS = 10 ** 15   # the AURORA node's clean re-evaluation ids start here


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
    # Per bag of a run (a resumed run's recorder starts a new one): its first
    # iteration and its own Episodes, whose clean ids restart at CLEAN_EPISODE_IDS.
    segments: list = dataclasses.field(default_factory=list)

    def clean_ids(self):
        """Return the clean re-evaluation ids, in the order they were given out."""
        return sorted(self.clean_commands)


def _keep(table, key, value):
    if key not in table:
        table[key] = value


def index(bag):
    """Read every graph message of ``bag`` (a :class:`raed_ros.bag.reader.Bag`)."""
    namespace = bag.custom_data.get('raed_ros.namespace', '')
    episodes = Episodes()
    for topic, stamp, data in bag.messages():
        name = graph.relative(topic, namespace)
        if name not in graph.TOPICS:
            continue
        episodes.counts[name] += 1
        try:
            _add(episodes, name, stamp, data)
        except (ValueError, KeyError, TypeError) as error:
            if len(episodes.problems) < 20:
                episodes.problems.append(f'{topic} at {stamp}: {error}')
            episodes.counts['undecodable'] += 1
    return episodes


def _add(episodes, name, stamp, data):
    if name in (topics.CONTROLLER_TARGETS, topics.CLEAN_TARGETS):
        episode_id, _, angles = messages.joint_state(data)
        table = episodes.commands if name == topics.CONTROLLER_TARGETS else \
            episodes.clean_commands
        _keep(table, episode_id, angles)
    elif name == topics.OBSERVATION:
        episode_id, observation = messages.image(data)
        _keep(episodes.observations, episode_id, observation)
    elif name == topics.GROUND_TRUTH:
        for episode_id, *truth in messages.ground_truths(data):
            _keep(episodes.truths, episode_id, tuple(truth))
    elif name in (topics.DISTRACTIONS, topics.APPLIED_DISTRACTION):
        table = episodes.verdicts if name == topics.DISTRACTIONS else episodes.applied
        for episode_id, value in messages.distractions(data):
            _keep(table, episode_id, value)
    elif name == topics.DIAGNOSTICS:
        episodes.diagnostics.append((stamp, messages.diagnostics(data)))
    elif name == topics.COLLECTION_BDS:
        episodes.bds.append((stamp, messages.bds(data)))
