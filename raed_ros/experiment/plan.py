"""
The sweep plan: every (method, stochasticity level, repetition) of one scenario.

Each run's seed comes from a fixed formula (:func:`seed_for`) that depends only
on the repetition (and, under the older rule, the method's name), never on which
other methods or levels are in the sweep. So a sweep can be widened later
(another method, another level) in the same output directory and the runs
already there stay valid, and any run can be repeated alone from its row in
summary.csv.

Seeds are *paired* across levels and methods (the ``paired`` rule,
:data:`SEED_RULE`): repetition r runs with seed ``base + r`` for every method at
every stochasticity level. Across levels, a method's initial population, its
variation stream and its network's initialisation are the same at p = 0 and
p = 1, and the curves over p compare like with like. Across methods, AE's and
RAED's repetition r start from the same initial population and see the same
distraction draws, so a comparison of the two at one level is paired by
repetition (:func:`raed_ros.experiment.trend.ratio_interval`). The distraction
draws differ by p as they should: each episode's draw is keyed by (seed, episode
id) and is a distraction iff its first uniform u < p (``draw_distraction``), so
the episodes distracted at a lower level are a subset of those at a higher one,
with the same random puck / force when both have one (common random numbers).
The runs diverge from the first distracted episode on, through what AURORA
keeps.

Sweeps made before that rule used the ``per-method`` rule
(:data:`LEGACY_SEED_RULE`): ``base + r + MAX_REPS * method index``, paired across
levels only. A sweep folder records its rule in ``sweep.json`` (``seed_rule``);
a folder with runs or configs but no recorded rule was made by the older rule,
and resuming or widening it keeps that rule (:func:`raed_ros.experiment.sweep.seed_rule`),
so no run of it is ever re-run with another seed. ``--base-seed`` is added to
every seed under either rule.
"""

import dataclasses

from raed_ros import paper
from raed_ros.models.registry import LEARNERS

# Levels are keyed in per-mille: 0.001 is finer than any level the paper uses
# (0, 0.25, 0.5, 0.75, 1) and keeps run names and seeds exact.
LEVEL_RESOLUTION = 1000
# Repetitions per (method, level); the paper uses 5 (Sec. 4.3), 100 leaves room.
MAX_REPS = 100
DEFAULT_LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)  # Fig. 3 / Fig. 6 x-axis
DEFAULT_REPS = 5                               # Sec. 4.3: "5 repetitions of each evaluation"
# How a run's seed is drawn (seed_for): 'paired' (base + rep, the same for every method
# and level; new sweeps) or 'per-method' (base + rep + MAX_REPS * method index, paired
# across levels only; sweeps made before the paired rule, which keep it when resumed).
SEED_RULE = 'paired'
LEGACY_SEED_RULE = 'per-method'
SEED_RULES = (SEED_RULE, LEGACY_SEED_RULE)
# The methods each scenario was evaluated with in the paper (Sec. 4.4: RAED-KLPENALTY
# is omitted from the air-hockey task); any registered learner (raed_ros.models.registry)
# may be given in either.
PAPER_METHODS = {'object_arrangement': ('ae', 'raed', 'raed-lin', 'raed-kl'),
                 'air_hockey': ('ae', 'raed', 'raed-lin')}


@dataclasses.dataclass(frozen=True)
class Job:
    """One AURORA run of the sweep."""

    scenario: str
    method: str
    level: float  # environment stochasticity p
    rep: int
    seed: int

    @property
    def name(self):
        """Return the run's directory name, e.g. ``raed_p0.250_rep3``."""
        return f'{self.method}_p{self.level:.3f}_rep{self.rep}'


def level_key(level):
    """Return the level in per-mille, the integer used in seeds and names."""
    return int(round(float(level) * LEVEL_RESOLUTION))


def seed_for(method, level, rep, base_seed=0, rule=SEED_RULE):
    """
    Return the seed of run (method, level, rep): the same at every level.

    Under the ``paired`` rule (the default) ``base + rep``: the same for every
    method too, so repetition r of AE and of RAED share their initial population
    and distraction draws. Under the ``per-method`` rule of older sweeps
    ``base + rep + MAX_REPS * method_index``, with ``method_index`` the method's
    position in :data:`~raed_ros.models.registry.LEARNERS` (the paper's four
    first, in ``paper.METHODS`` order; a plugin's learner after them): distinct
    for every (method, rep). Both are paired across levels (the module's
    docstring says why) and stable when the sweep grows. The level and method are
    checked under either rule.
    """
    if not 0 <= level_key(level) <= LEVEL_RESOLUTION:
        raise ValueError(f'level: must be in [0, 1], got {level!r}')
    LEARNERS.check(method, '--methods')
    if rule == SEED_RULE:
        return int(base_seed + rep)
    if rule == LEGACY_SEED_RULE:
        method_index = list(LEARNERS).index(method)
        return int(base_seed + rep + MAX_REPS * method_index)
    raise ValueError(f'seed rule: unknown {rule!r}; expected one of {", ".join(SEED_RULES)}')


def is_paired(jobs):
    """Tell whether every (method, rep) of ``jobs`` has one seed at all its levels."""
    seeds = {}
    for job in jobs:
        seeds.setdefault((job.method, job.rep), set()).add(job.seed)
    return all(len(s) == 1 for s in seeds.values())


def is_paired_across_methods(jobs):
    """Tell whether every repetition of ``jobs`` has one seed for all its methods and levels."""
    seeds = {}
    for job in jobs:
        seeds.setdefault(job.rep, set()).add(job.seed)
    return all(len(s) == 1 for s in seeds.values())


def parse_methods(text):
    """Parse ``'ae,raed'`` into a tuple; unknown or repeated names raise ValueError."""
    methods = tuple(m.strip() for m in str(text).split(',') if m.strip())
    if not methods:
        raise ValueError('--methods: give at least one method')
    unknown = [m for m in methods if m not in LEARNERS]
    if unknown:
        raise ValueError(f'--methods: unknown {", ".join(unknown)}; '
                         f'expected some of {", ".join(LEARNERS)}')
    if len(set(methods)) != len(methods):
        raise ValueError(f'--methods: a method is listed twice in {text!r}')
    return methods


def parse_levels(text):
    """Parse ``'0,0.5,1'`` into sorted floats in [0, 1]; bad or repeated levels raise."""
    levels = []
    for part in str(text).split(','):
        part = part.strip()
        if not part:
            continue
        try:
            level = float(part)
        except ValueError:
            raise ValueError(f'--stochasticity: {part!r} is not a number') from None
        if not 0.0 <= level <= 1.0:
            raise ValueError(f'--stochasticity: {part} is outside [0, 1]')
        levels.append(level)
    if not levels:
        raise ValueError('--stochasticity: give at least one level')
    keys = [level_key(level) for level in levels]
    if len(set(keys)) != len(keys):
        raise ValueError(f'--stochasticity: levels repeat (at {1 / LEVEL_RESOLUTION} '
                         f'resolution) in {text!r}')
    return tuple(k / LEVEL_RESOLUTION for k in sorted(keys))


def make_plan(scenario, methods, levels, reps, base_seed=0, seed_rule=SEED_RULE):
    """
    Return the jobs of a sweep, repetition-major so a partial sweep covers every cell.

    ``seed_rule``: how the seeds are drawn (:func:`seed_for`); an existing sweep
    folder's own rule when it is resumed (:func:`raed_ros.experiment.sweep.seed_rule`).
    """
    if scenario not in paper.SCENARIOS:
        raise ValueError(f'--scenario: unknown {scenario!r}; expected one of '
                         f'{", ".join(paper.SCENARIOS)}')
    if isinstance(reps, bool) or not isinstance(reps, int) or not 1 <= reps <= MAX_REPS:
        raise ValueError(f'--reps: must be an integer in [1, {MAX_REPS}], got {reps!r}')
    if isinstance(base_seed, bool) or not isinstance(base_seed, int) or base_seed < 0:
        raise ValueError(f'--base-seed: must be a non-negative integer, got {base_seed!r}')
    jobs = []
    for rep in range(reps):
        for level in levels:
            for method in methods:
                jobs.append(Job(scenario, method, level_key(level) / LEVEL_RESOLUTION, rep,
                                seed_for(method, level, rep, base_seed, seed_rule)))
    return jobs
