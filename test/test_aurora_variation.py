"""SBX and polynomial mutation: bounds, rates and their textbook moments."""

import numpy as np
import pytest

from raed_ros.aurora import variation
from raed_ros.aurora.config import AuroraConfig

ETA = 15.0
DRAWS = 200_000


def test_polynomial_delta_matches_its_density_moments():
    # p(delta) = (eta + 1) / 2 (1 - |delta|)^eta on [-1, 1] (Deb & Goyal 1996):
    # E delta = 0, E |delta| = 1 / (eta + 2), E delta^2 = 2 / ((eta + 2)(eta + 3)).
    delta = variation.polynomial_delta(np.random.default_rng(0).random(DRAWS), ETA)
    assert np.abs(delta).max() <= 1.0
    assert delta.mean() == pytest.approx(0.0, abs=1e-3)  # ~5 standard errors
    assert np.abs(delta).mean() == pytest.approx(1.0 / (ETA + 2), rel=0.01)
    assert (delta ** 2).mean() == pytest.approx(2.0 / ((ETA + 2) * (ETA + 3)), rel=0.02)


def test_sbx_spread_factor_matches_its_density_moments():
    # p(beta) = (eta+1)/2 beta^eta (beta <= 1), (eta+1)/2 beta^-(eta+2) (beta > 1):
    # P(beta <= 1) = 1/2, E[beta | beta <= 1] = (eta+1)/(eta+2), E[1/beta | beta > 1] same.
    beta = variation.sbx_spread_factor(np.random.default_rng(1).random(DRAWS), ETA)
    assert np.mean(beta <= 1.0) == pytest.approx(0.5, abs=0.005)
    assert beta[beta <= 1].mean() == pytest.approx((ETA + 1) / (ETA + 2), rel=0.002)
    assert (1.0 / beta[beta > 1]).mean() == pytest.approx((ETA + 1) / (ETA + 2), rel=0.002)


def test_sbx_children_keep_the_parents_mean_and_spread_by_beta():
    rng = np.random.default_rng(2)
    first, second = rng.uniform(0.3, 0.7, size=(2, 5000, 4))
    child_a, child_b = variation.sbx(first, second, rng, ETA, rate=1.0)
    assert np.allclose(child_a + child_b, first + second)
    changed = ~np.isclose(child_a, first)
    # Each gene of a crossed pair is exchanged with probability 1/2.
    assert changed.mean() == pytest.approx(0.5, abs=0.02)
    spread = np.abs(child_a - child_b)[changed] / np.abs(first - second)[changed]
    assert np.median(spread) == pytest.approx(1.0, abs=0.02)


def test_crossover_rate_is_per_pair():
    rng = np.random.default_rng(3)
    first, second = rng.uniform(size=(2, 20000, 4))
    child_a, _ = variation.sbx(first, second, rng, ETA, rate=0.1)
    crossed_pairs = (child_a != first).any(axis=1)
    # A crossed pair changes at least one of 4 genes with probability 1 - 1/16.
    assert crossed_pairs.mean() == pytest.approx(0.1 * (1 - 1 / 16), abs=0.01)


def test_offspring_stay_in_bounds_and_mutate_at_the_rate():
    rng = np.random.default_rng(4)
    parents = np.concatenate([np.zeros((50, 8)), np.ones((50, 8)), rng.uniform(size=(50, 8))])
    children = variation.offspring(parents, 20000, rng, AuroraConfig())
    assert children.shape == (20000, 8)
    assert children.min() >= 0.0 and children.max() <= 1.0
    # Only mutation (rate 0.1 per gene) and no crossover: share of genes changed.
    config = AuroraConfig(crossover_rate=0.0)
    pool = np.full((10, 8), 0.5)
    children = variation.offspring(pool, 20000, rng, config)
    assert np.mean(children != 0.5) == pytest.approx(0.1, abs=0.005)
    assert (children - 0.5).var() == pytest.approx(0.1 * 2 / (17 * 18), rel=0.05)


def test_random_controllers_are_uniform_in_range():
    controllers = variation.random_controllers(10000, 4, np.random.default_rng(5))
    assert controllers.shape == (10000, 4)
    assert controllers.min() >= 0.0 and controllers.max() <= 1.0
    assert controllers.mean() == pytest.approx(0.5, abs=0.01)
    assert controllers.var() == pytest.approx(1 / 12, rel=0.03)
