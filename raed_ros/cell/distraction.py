"""
Distracting influences (DIs) and their draw from (run seed, episode id).

Object arrangement (Sec. 4.1): a force of random direction and magnitude up to
70 (Table 5, "Scenario 2 Maximum Force") on one of the two objects, chosen at
random, at the start. Air hockey (Sec. 4.2): a second, "random" puck at a
random free position moving in a random direction with a speed from a random
force up to 5 (Table 5, "Scenario 1 Maximum Random Force").

A force acts for one step of FORCE_STEP_S seconds, so it changes the body's
velocity by ``force * FORCE_STEP_S / mass`` (Box2D's ``ApplyForceToCenter``
before one ``Step``). The step is fixed rather than taken from ``CellConfig.hz``
so that changing the physics step does not change how hard a distraction hits.
"""

import dataclasses
import math

import numpy as np

from raed_ros import paper
from raed_ros.cell.scenarios import object_mass, scenario_spec

# One 100 Hz step, the prototype's step: an arrangement object gets up to
# 4.5 table units/s (sliding ~2.5 under damping 1.8), a random puck up to 1.3.
FORCE_STEP_S = 0.01
# The one list of distraction kinds: validation here, the physics (World._apply),
# the collection's stored codes (KIND_CODES) and the messages all read it. A new
# kind goes at the end, so that codes in files written before keep their meaning.
KINDS = ('force', 'puck')
# Numeric code of a kind in stored collections (raed_ros.aurora.ground_truth):
# the index in this tuple, 0 for an episode without a distraction.
NO_DISTRACTION = 'none'
KIND_CODES = (NO_DISTRACTION,) + KINDS
# Free position for a random puck: this far from the table walls, the other
# puck and the straight arm at t = 0, so it never starts overlapping anything.
FREE_MARGIN = 0.05


@dataclasses.dataclass(frozen=True)
class Distraction:
    """
    One distracting influence, as plain numbers.

    ``kind`` is ``'force'`` (object arrangement: ``force`` pushes object
    ``object_index``, which starts at ``position`` and gets ``velocity``) or
    ``'puck'`` (air hockey: a random puck starts at ``position`` with ``velocity``
    given by ``force``; ``object_index`` is -1, it is no object of interest).
    ``velocity`` is what the simulation applies.
    """

    kind: str
    object_index: int
    force: tuple
    position: tuple
    velocity: tuple

    def to_dict(self):
        """Return the distraction as plain Python numbers (for messages and JSON)."""
        return {'kind': self.kind, 'object_index': int(self.object_index),
                'force': [float(v) for v in self.force],
                'position': [float(v) for v in self.position],
                'velocity': [float(v) for v in self.velocity]}

    @classmethod
    def from_dict(cls, data):
        """Build a distraction from :meth:`to_dict` output, validating every field."""
        try:
            distraction = cls(kind=data['kind'], object_index=int(data['object_index']),
                              force=_pair(data['force']), position=_pair(data['position']),
                              velocity=_pair(data['velocity']))
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f'distraction: malformed {data!r} ({error})') from None
        validate_distraction(None, distraction)
        return distraction


def _pair(values):
    x, y = values
    return (float(x), float(y))


def validate_distraction(scenario, distraction, field='distraction'):
    """Raise ValueError naming the field unless ``distraction`` fits ``scenario`` (or None)."""
    if distraction is None:
        return
    if not isinstance(distraction, Distraction):
        raise ValueError(f'{field}: expected a Distraction or None, got {distraction!r}')
    if distraction.kind not in KINDS:
        raise ValueError(f'{field}.kind: expected one of {KINDS}, got {distraction.kind!r}')
    for name in ('force', 'position', 'velocity'):
        value = getattr(distraction, name)
        if len(value) != 2 or not all(math.isfinite(v) for v in value):
            raise ValueError(f'{field}.{name}: expected two finite numbers, got {value!r}')
    if scenario is None:
        return
    expected = 'force' if scenario == 'object_arrangement' else 'puck'
    if distraction.kind != expected:
        raise ValueError(f'{field}.kind: {scenario} takes {expected!r} distractions, '
                         f'got {distraction.kind!r}')
    if expected == 'force' and distraction.object_index not in (0, 1):
        raise ValueError(f'{field}.object_index: must be 0 or 1, got {distraction.object_index}')
    low, high = paper.OBJECT_RADIUS, paper.TABLE_SIZE[0] - paper.OBJECT_RADIUS
    if expected == 'puck' and not all(low <= v <= high for v in distraction.position):
        raise ValueError(f'{field}.position: the random puck must lie inside the table, '
                         f'got {distraction.position}')


def _validate_draw(stochasticity, seed, episode_id):
    if isinstance(stochasticity, bool) or not isinstance(stochasticity, (int, float)) \
            or not 0.0 <= float(stochasticity) <= 1.0:
        raise ValueError(f'stochasticity: must be a number in [0, 1], got {stochasticity!r}')
    for name, value in (('seed', seed), ('episode_id', episode_id)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{name}: must be a non-negative integer, got {value!r}')


def _random_force(rng, max_force):
    angle = rng.uniform(0.0, 2.0 * math.pi)
    magnitude = rng.uniform(0.0, max_force)
    return (magnitude * math.cos(angle), magnitude * math.sin(angle))


def _free_puck_position(rng):
    radius = paper.OBJECT_RADIUS
    low, high = radius + FREE_MARGIN, paper.TABLE_SIZE[0] - radius - FREE_MARGIN
    base_x, base_y = paper.ARM_BASE_POSITION
    arm_end = base_x + 2 * paper.NUM_JOINTS * paper.ARM_SEGMENT_HALF_SIZE[0]
    clearance = radius + FREE_MARGIN
    while True:
        x, y = rng.uniform(low, high, size=2)
        if math.dist((x, y), paper.PUCK_START) < 2 * radius + FREE_MARGIN:
            continue
        # Distance to the straight arm at t = 0 (base to tip along +x).
        nearest_x = min(max(x, base_x - paper.ROBOT_BASE_HALF_SIZE[0]), arm_end)
        if math.dist((x, y), (nearest_x, base_y)) < clearance + paper.ARM_SEGMENT_HALF_SIZE[1]:
            continue
        return (float(x), float(y))


def draw_distraction(scenario, stochasticity, seed, episode_id):
    """
    Draw the distraction of one episode, or None; a pure function of its arguments.

    The generator is seeded from (seed, episode_id, scenario tag) alone, so the
    draw never depends on batching, ordering or worker count. With probability
    ``stochasticity`` (the environment stochasticity p) the episode has a DI.
    """
    spec = scenario_spec(scenario)
    _validate_draw(stochasticity, seed, episode_id)
    rng = np.random.default_rng([int(seed), int(episode_id), spec.seed_tag])
    if not rng.random() < stochasticity:
        return None
    mass = object_mass(spec)
    if scenario == 'object_arrangement':
        index = int(rng.integers(spec.n_objects))
        force = _random_force(rng, paper.ARRANGEMENT_MAX_FORCE)
        position = tuple(float(v) for v in spec.object_starts[index])
        kind = 'force'
    else:
        index = -1
        position = _free_puck_position(rng)
        force = _random_force(rng, paper.PUCK_MAX_RANDOM_FORCE)
        kind = 'puck'
    velocity = tuple(float(f * FORCE_STEP_S / mass) for f in force)
    return Distraction(kind=kind, object_index=index, force=tuple(float(f) for f in force),
                       position=position, velocity=velocity)
