"""
New controllers from the collection: uniform parents, SBX, polynomial mutation.

Table 1 names the operators (SBX, Deb & Agrawal 1994; polynomial mutation) and
their parameters; the details it leaves open follow sferes2, the framework the
paper used (Appendix B.1):

* parents are drawn uniformly with replacement, in pairs; each pair gives two
  children, so a batch of B needs B / 2 pairs;
* the crossover rate is per pair; a crossed pair exchanges each gene with
  probability 1/2 (Deb's SBX), using the textbook spread factor beta;
* the mutation rate is per gene; the polynomial perturbation delta in [-1, 1] is
  scaled by the range (1 here);
* children are clipped to the controller range [0, 1] (Table 1) afterwards.
"""

import numpy as np

from raed_ros import paper


def sbx_spread_factor(uniform, eta):
    """Return SBX's spread factor beta for uniform draws u (Deb & Agrawal 1994)."""
    uniform = np.asarray(uniform, dtype=np.float64)
    exponent = 1.0 / (eta + 1.0)
    low = np.power(2.0 * uniform, exponent)
    high = np.power(1.0 / np.maximum(2.0 * (1.0 - uniform), 1e-300), exponent)
    return np.where(uniform <= 0.5, low, high)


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

    Returns the two children arrays; pairs not crossed are copied unchanged.
    The children's mean equals the parents' mean gene by gene.
    """
    first = np.asarray(first, dtype=np.float64)
    second = np.asarray(second, dtype=np.float64)
    crossed = rng.random(len(first)) < rate
    exchanged = rng.random(first.shape) < 0.5
    beta = sbx_spread_factor(rng.random(first.shape), eta)
    active = crossed[:, None] & exchanged
    beta = np.where(active, beta, 1.0)
    child_a = 0.5 * ((1.0 + beta) * first + (1.0 - beta) * second)
    child_b = 0.5 * ((1.0 - beta) * first + (1.0 + beta) * second)
    # beta = 1 must return the parents exactly, not a rounded average.
    child_a = np.where(active, child_a, first)
    child_b = np.where(active, child_b, second)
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
