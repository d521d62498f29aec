"""
AURORA's settings: Table 1 of the paper plus the choices it leaves open.

This is the ``aurora`` section of a run config. It lives outside the
:mod:`raed_ros.aurora` package (which re-exports it) so that reading a config
imports neither the search nor torch, and so that :mod:`raed_ros.run_config`
and the aurora package, whose ``raed run`` reads run configs, do not import
each other.

Every field is an int / float / bool / str / Optional so the section maps onto
ROS parameters (``aurora.target_size`` ...). Defaults are the paper's numbers
(``raed_ros.paper``, Table 1); the open choices carry their reason here.
"""

import dataclasses
from typing import Optional

from raed_ros import paper

# Threshold (L) control, the lab's own AURORA code: initialise
# l = L_INIT_FACTOR * (V / N_target) ** (1 / d), update l *= 1 + alpha (N - N_target)
# every iteration, re-add at l (1 - eps) during the rebuild after training.
L_INIT_FACTOR = 0.5
L_ALPHA = 5e-6
L_REBUILD_EPS = 0.1


@dataclasses.dataclass
class AuroraConfig:
    """The knobs of one AURORA search (Table 1 unless noted)."""

    # None -> the scenario's budget: 4000 (object arrangement) / 15000 (air hockey),
    # Table 1, "Number of Iterations".
    iterations: Optional[int] = None
    batch_size: int = paper.BATCH_SIZE_CONTROLLERS     # Table 1, "Newly Generated controllers"
    target_size: int = paper.COLLECTION_TARGET_SIZE    # Table 1, "Collection Target Size"
    first_training_iteration: int = paper.FIRST_TRAINING_ITERATION  # Table 1
    training_frequency: int = paper.TRAINING_FREQUENCY  # Table 1, "Frequency of Training"
    mutation_rate: float = paper.MUTATION_RATE         # Table 1, per gene
    crossover_rate: float = paper.CROSSOVER_RATE       # Table 1, per parent pair (as sferes2)
    eta_mutation: float = paper.ETA_MUTATION           # Table 1, eta_m
    eta_crossover: float = paper.ETA_CROSSOVER         # Table 1, eta_c
    l_init_factor: float = L_INIT_FACTOR
    # alpha sets how fast L steers the size: per iteration l changes by a factor
    # 1 + alpha (N - N_target); presets with a smaller target scale it up so the
    # largest relative step (alpha N_target) stays the paper's 0.04.
    l_alpha: float = L_ALPHA
    l_rebuild_eps: float = L_REBUILD_EPS
    # Not in the paper: after each training, scale L by how much the retrained BD
    # cloud grew or shrank (the geometric mean of its principal standard
    # deviations, new over old), so L stays the same share of the BD space. The
    # per-iteration control alone needs many iterations to follow a retrained
    # space's new scale (the paper runs 4000 / 15000 of them); a reduced preset of
    # 60 does not have them and its collections drift far from the target.
    # QDax's AURORA gets the same effect by normalising the latents after training.
    l_rescale_on_training: bool = False
    # Not in the paper: size-keeping L after training. L is set to the largest value
    # at which the rebuild keeps min(N, N_target) of the N members (bisection,
    # threshold.size_keeping_threshold; overrides l_rescale_on_training). Why: a
    # collection is a packing at L in the old BD space; a retrained encoder moves the
    # members relative to each other, not only in scale, so a rebuild at any L taken
    # from the old packing drops many of them. Measured at the CPU preset (air hockey,
    # p = 0, seed 100): with l_rescale_on_training RAED lost 14-46% at each training and
    # ended at 514 of a target of 1000, the AE lost 9-27%; with this option both
    # reach the target at iteration 20 and keep it at every training.
    l_keep_size_on_training: bool = False
    # Not in the paper (Algorithm 1 rebuilds only at a training): every this many
    # iterations, an oversized collection is also rebuilt between trainings, with its
    # current BDs, at the L the training rebuild would use (the size-keeping L when
    # l_keep_size_on_training is set). The lab's AURORA code has the same container
    # update with its own period T_C (update_container_period, 10 there, equal to the
    # training period). 0: only at trainings. Why: between two trainings 10 batches
    # add members at the BD space's frontier, novel at any L near the packing's
    # spacing, so the collection overshoots its target by 25-40% at the CPU preset
    # whatever alpha is; only a rebuild removes members.
    container_update_period: int = 0
    # A DIAGNOSTIC, never a method (not in the paper): every member whose episode
    # moved no object of interest (the ground-truth moved flag, as it happened) gets
    # one shared BD, as the AE effectively gives all of them (identical images). It
    # measures how much of RAED's diversity deficit the no-move fill explains
    # (docs/RESULTS.md, the mechanism). Ground truth never reaches the learner.
    oracle_no_move_bd: bool = False
    # Run bookkeeping (not in the paper): checkpoint and metric cadence in iterations.
    checkpoint_every: int = 10
    # Metrics need a distraction-free re-evaluation of new members (see
    # docs/AURORA.md); every 10 iterations keeps that under a few % of a run.
    metrics_every: int = 10
    figures: bool = True

    def __post_init__(self):
        """Reject values that would make the search meaningless, naming the field."""
        positive = ('batch_size', 'target_size', 'first_training_iteration',
                    'training_frequency', 'checkpoint_every', 'metrics_every')
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f'aurora.{name}: must be >= 1, got {getattr(self, name)!r}')
        if self.iterations is not None and self.iterations < 1:
            raise ValueError(f'aurora.iterations: must be >= 1, got {self.iterations!r}')
        if self.batch_size % 2:
            raise ValueError('aurora.batch_size: must be even (SBX makes children in pairs)')
        for name in ('mutation_rate', 'crossover_rate'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'aurora.{name}: must be in [0, 1], got {getattr(self, name)!r}')
        for name in ('eta_mutation', 'eta_crossover', 'l_init_factor'):
            if getattr(self, name) <= 0.0:
                raise ValueError(f'aurora.{name}: must be > 0, got {getattr(self, name)!r}')
        if not 0.0 <= self.l_rebuild_eps < 1.0:
            raise ValueError(f'aurora.l_rebuild_eps: must be in [0, 1), got {self.l_rebuild_eps}')
        if self.container_update_period < 0:
            raise ValueError('aurora.container_update_period: must be >= 0 (0: only at '
                             f'trainings), got {self.container_update_period!r}')
        if not isinstance(self.oracle_no_move_bd, bool):
            raise ValueError('aurora.oracle_no_move_bd: expected true or false (a diagnostic), '
                             f'got {self.oracle_no_move_bd!r}')
        if self.l_alpha < 0.0:
            raise ValueError(f'aurora.l_alpha: must be >= 0, got {self.l_alpha!r}')

    def resolved_iterations(self, scenario):
        """Return the iteration budget, the scenario's Table 1 value when unset."""
        if self.iterations is not None:
            return self.iterations
        return {'object_arrangement': paper.ITERATIONS_OBJECT_ARRANGEMENT,
                'air_hockey': paper.ITERATIONS_AIR_HOCKEY}[scenario]
