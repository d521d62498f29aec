"""
New controllers from the collection: uniform parents, SBX, polynomial mutation.

Table 1 names the operators (SBX, Deb & Agrawal 1994; polynomial mutation) and
their parameters; the details it leaves open are those of sferes2's
``EvoFloat`` genotype (``sferes/gen/evo_float.hpp``), the framework the paper
used (Appendix B.1). This is a re-implementation of its behaviour, vectorised:

* parents are drawn uniformly with replacement, in pairs; each pair gives two
  children, so a batch of B needs B / 2 pairs;
* the crossover rate is per pair: a pair is crossed with that probability,
  otherwise the children are the two parents, in an order chosen by a coin flip;
* a crossed pair gets Deb's *bounded* SBX on every gene, within [0, 1]: one
  uniform draw u per gene serves both children, each child's spread factor
  beta_q is computed for its own bound (the lower bound for the child below the
  parents' mean, the upper bound for the one above it), both are clipped to
  [0, 1] and a coin flip per gene decides which child gets which value; a gene
  on which the parents are equal (within float32 epsilon) is left as it is;
* the mutation rate is per gene; the polynomial perturbation delta in [-1, 1] is
  scaled by the range (1 here) and the gene clipped to [0, 1] (Table 1's range).
"""

import numpy as np

from raed_ros import paper

# Genes closer than this are "equal in both parents" (sferes2 compares float32s).
SAME_GENE_EPS = float(np.finfo(np.float32).eps)


def sbx_spread_factor(uniform, eta):
    """Return the unbounded SBX spread factor beta for draws u (Deb & Agrawal 1994)."""
    uniform = np.asarray(uniform, dtype=np.float64)
    exponent = 1.0 / (eta + 1.0)
    low = np.power(2.0 * uniform, exponent)
    high = np.power(1.0 / np.maximum(2.0 * (1.0 - uniform), 1e-300), exponent)
    return np.where(uniform <= 0.5, low, high)


def bounded_spread_factor(uniform, beta, eta):
    """
    Return the bounded SBX spread factor beta_q for draws u (Deb's code).

    ``beta`` = 1 + 2 (distance of the nearer parent to the bound) / (parent gap):
    the density of beta_q is truncated so that, before clipping, the child rarely
    crosses that bound; beta -> infinity recovers the unbounded factor.
    """
    uniform = np.asarray(uniform, dtype=np.float64)
    exponent = 1.0 / (eta + 1.0)
    alpha = 2.0 - np.power(beta, -(eta + 1.0))
    scaled = uniform * alpha
    low = np.power(scaled, exponent)
    high = np.power(1.0 / np.maximum(2.0 - scaled, 1e-300), exponent)
    return np.where(uniform <= 1.0 / alpha, low, high)


def bounded_sbx_values(first, second, uniform, eta, low=paper.CONTROLLER_LOW,
                       high=paper.CONTROLLER_HIGH):
    """
    Return the lower and upper child values of bounded SBX, gene by gene.

    ``uniform`` holds one draw per gene, shared by both children. Genes equal in
    both parents return the parents' value in both outputs.
    """
    first = np.asarray(first, dtype=np.float64)
    second = np.asarray(second, dtype=np.float64)
    y1 = np.minimum(first, second)
    y2 = np.maximum(first, second)
    differ = np.abs(y2 - y1) > SAME_GENE_EPS
    gap = np.where(differ, y2 - y1, 1.0)
    beta_q_low = bounded_spread_factor(uniform, 1.0 + 2.0 * (y1 - low) / gap, eta)
    beta_q_high = bounded_spread_factor(uniform, 1.0 + 2.0 * (high - y2) / gap, eta)
    lower = np.clip(0.5 * ((y1 + y2) - beta_q_low * gap), low, high)
    upper = np.clip(0.5 * ((y1 + y2) + beta_q_high * gap), low, high)
    return np.where(differ, lower, first), np.where(differ, upper, second)


def polynomial_delta(uniform, eta):
    """Return the polynomial mutation's perturbation delta in [-1, 1] for draws u."""
    uniform = np.asarray(uniform, dtype=np.float64)
    exponent = 1.0 / (eta + 1.0)
    low = np.power(2.0 * uniform, exponent) - 1.0
    high = 1.0 - np.power(2.0 * (1.0 - uniform), exponent)
    return np.where(uniform < 0.5, low, high)


def sbx(first, second, rng, eta, rate):
    """
    Cross each row pair of ``first`` / ``second`` with probability ``rate``.

    Returns the two children arrays. The draws, in this order: one per pair
    (crossed?), one per pair (which child is which parent, used when not
    crossed), one per gene (SBX's u) and one per gene (which child gets the lower
    value). All are drawn whatever the outcome, so a run's random stream does not
    depend on which pairs were crossed.
    """
    first = np.asarray(first, dtype=np.float64)
    second = np.asarray(second, dtype=np.float64)
    crossed = rng.random(len(first)) < rate
    swapped = rng.random(len(first)) < 0.5
    uniform = rng.random(first.shape)
    lower_first = rng.random(first.shape) < 0.5
    lower, upper = bounded_sbx_values(first, second, uniform, eta)
    crossed_a = np.where(lower_first, lower, upper)
    crossed_b = np.where(lower_first, upper, lower)
    copied_a = np.where(swapped[:, None], second, first)
    copied_b = np.where(swapped[:, None], first, second)
    child_a = np.where(crossed[:, None], crossed_a, copied_a)
    child_b = np.where(crossed[:, None], crossed_b, copied_b)
    return child_a, child_b


def polynomial_mutation(controllers, rng, eta, rate, low=paper.CONTROLLER_LOW,
                        high=paper.CONTROLLER_HIGH):
    """Perturb each gene with probability ``rate`` by delta * (high - low)."""
    controllers = np.asarray(controllers, dtype=np.float64)
    mutated = rng.random(controllers.shape) < rate
    delta = polynomial_delta(rng.random(controllers.shape), eta)
    return np.where(mutated, controllers + delta * (high - low), controllers)


def offspring(parents_pool, count, rng, config):
    """
    Return ``count`` new controllers bred from ``parents_pool`` (the collection).

    ``config`` supplies the Table 1 rates and etas (an AuroraConfig).
    """
    parents_pool = np.asarray(parents_pool, dtype=np.float64)
    pairs = rng.integers(0, len(parents_pool), size=(count // 2, 2))
    child_a, child_b = sbx(parents_pool[pairs[:, 0]], parents_pool[pairs[:, 1]], rng,
                           config.eta_crossover, config.crossover_rate)
    children = np.concatenate([child_a, child_b])
    children = polynomial_mutation(children, rng, config.eta_mutation, config.mutation_rate)
    return np.clip(children, paper.CONTROLLER_LOW, paper.CONTROLLER_HIGH)


def random_controllers(count, dim, rng):
    """Return ``count`` controllers uniform in the Table 1 range (iteration 1)."""
    return rng.uniform(paper.CONTROLLER_LOW, paper.CONTROLLER_HIGH, size=(count, dim))
