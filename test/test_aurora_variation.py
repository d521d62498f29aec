"""SBX (sferes2's bounded form) and polynomial mutation: hand values, bounds, rates."""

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


def test_unbounded_limit_of_the_spread_factor_matches_its_density_moments():
    # Far from the bounds (beta -> inf) the bounded factor is Deb's textbook one:
    # p(beta) = (eta+1)/2 beta^eta (beta <= 1), (eta+1)/2 beta^-(eta+2) (beta > 1):
    # P(beta <= 1) = 1/2, E[beta | beta <= 1] = (eta+1)/(eta+2), E[1/beta | beta > 1] same.
    uniform = np.random.default_rng(1).random(DRAWS)
    beta = variation.bounded_spread_factor(uniform, 1e9, ETA)
    assert np.allclose(beta, variation.sbx_spread_factor(uniform, ETA))
    assert np.mean(beta <= 1.0) == pytest.approx(0.5, abs=0.005)
    assert beta[beta <= 1].mean() == pytest.approx((ETA + 1) / (ETA + 2), rel=0.002)
    assert (1.0 / beta[beta > 1]).mean() == pytest.approx((ETA + 1) / (ETA + 2), rel=0.002)


# Hand-worked bounded SBX (eta = 15, exponent 1/16), gene by gene:
# gene 0: parents 0.6 / 0.2, u = 0.3. Lower child: beta = 1 + 2 x 0.2 / 0.4 = 2,
#   alpha = 2 - 2^-16 = 1.99998474, u <= 1/alpha, beta_q = (0.3 alpha)^(1/16) = 0.96857721,
#   child = (0.8 - 0.96857721 x 0.4) / 2 = 0.20628456. Upper child: beta = 1 + 2 x 0.4 / 0.4
#   = 3, alpha = 2 - 3^-16, beta_q = 0.96857767, child = (0.8 + 0.96857767 x 0.4) / 2 = 0.59371553.
# gene 1: parents 0.5 / 0.9, u = 0.99 > 1/alpha for both. Lower: beta = 3.5, beta_q =
#   (1 / (2 - 0.99 alpha))^(1/16) = 1.27698449, child = (1.4 - 0.4 beta_q) / 2 = 0.44460310.
#   Upper: beta = 1.5, alpha = 2 - 1.5^-16 = 1.99847756, beta_q = 1.27119885, child =
#   (1.4 + 0.4 beta_q) / 2 = 0.95423977 (the unbounded factor, 50^(1/16), would give 0.9554).
# gene 2: parents 0.7 / 0.7: left as it is whatever u.
HAND_FIRST = [0.6, 0.5, 0.7]
HAND_SECOND = [0.2, 0.9, 0.7]
HAND_UNIFORM = [0.3, 0.99, 0.5]
HAND_LOWER = [0.20628456, 0.44460310, 0.7]
HAND_UPPER = [0.59371553, 0.95423977, 0.7]


def test_bounded_sbx_values_match_hand_computation():
    lower, upper = variation.bounded_sbx_values(HAND_FIRST, HAND_SECOND, HAND_UNIFORM, ETA)
    assert lower == pytest.approx(HAND_LOWER, abs=1e-8)
    assert upper == pytest.approx(HAND_UPPER, abs=1e-8)


class _Scripted:
    """A generator stand-in that returns given draws in order (checks the draw order)."""

    def __init__(self, draws):
        self.draws = [np.asarray(d, dtype=np.float64) for d in draws]

    def random(self, shape):
        draw = self.draws.pop(0)
        assert draw.shape == np.empty(shape).shape
        return draw


def test_sbx_with_fixed_draws_gives_the_hand_values_and_flips_children():
    # Pair 0 crossed (0.05 < 0.1), pair 1 not (0.5) and swapped (0.2 < 0.5).
    # Coins per gene of pair 0: 0.1 -> child a lower, 0.9 -> child a upper.
    first = np.array([HAND_FIRST, [0.1, 0.2, 0.3]])
    second = np.array([HAND_SECOND, [0.4, 0.5, 0.6]])
    rng = _Scripted([[0.05, 0.5], [0.9, 0.2], [HAND_UNIFORM, [0.5] * 3],
                     [[0.1, 0.9, 0.1], [0.1] * 3]])
    child_a, child_b = variation.sbx(first, second, rng, ETA, rate=0.1)
    assert child_a[0] == pytest.approx([HAND_LOWER[0], HAND_UPPER[1], 0.7], abs=1e-8)
    assert child_b[0] == pytest.approx([HAND_UPPER[0], HAND_LOWER[1], 0.7], abs=1e-8)
    assert np.array_equal(child_a[1], second[1]) and np.array_equal(child_b[1], first[1])
    assert not rng.draws


def test_sbx_from_a_seeded_generator_equals_the_scalar_recipe():
    # The vectorised operator against a gene-by-gene transcription of the recipe,
    # fed the same seeded draws.
    def scalar_child_values(a, b, u):
        y1, y2 = min(a, b), max(a, b)
        if abs(y2 - y1) <= variation.SAME_GENE_EPS:
            return a, b
        out = []
        for side, beta in ((-1, 1 + 2 * y1 / (y2 - y1)), (1, 1 + 2 * (1 - y2) / (y2 - y1))):
            alpha = 2 - beta ** -(ETA + 1)
            beta_q = (u * alpha) ** (1 / (ETA + 1)) if u <= 1 / alpha \
                else (1 / (2 - u * alpha)) ** (1 / (ETA + 1))
            out.append(min(1.0, max(0.0, 0.5 * ((y1 + y2) + side * beta_q * (y2 - y1)))))
        return out

    first, second = np.random.default_rng(7).random((2, 6, 4))
    second[0, 0] = first[0, 0]
    child_a, child_b = variation.sbx(first, second, np.random.default_rng(8), ETA, rate=0.5)
    twin = np.random.default_rng(8)
    crossed, swapped = twin.random(6) < 0.5, twin.random(6) < 0.5
    uniform, lower_first = twin.random((6, 4)), twin.random((6, 4)) < 0.5
    for i in range(6):
        for g in range(4):
            if not crossed[i]:
                pair = (second, first) if swapped[i] else (first, second)
                expected = (pair[0][i, g], pair[1][i, g])
            else:
                low, high = scalar_child_values(first[i, g], second[i, g], uniform[i, g])
                expected = (low, high) if lower_first[i, g] else (high, low)
            assert (child_a[i, g], child_b[i, g]) == pytest.approx(expected, abs=1e-12)
    assert crossed.any() and not crossed.all()
    assert child_a[0, 0] == first[0, 0] == child_b[0, 0]


def test_sbx_children_stay_in_bounds_and_centre_on_the_parents():
    rng = np.random.default_rng(2)
    first, second = rng.uniform(size=(2, 20000, 4))
    child_a, child_b = variation.sbx(first, second, rng, ETA, rate=1.0)
    assert child_a.min() >= 0.0 and child_b.max() <= 1.0
    # Every gene of a crossed pair is recombined: none is a copy of a parent.
    assert not np.isin(child_a, first).any()
    # Away from the bounds the children keep the parents' mean (symmetric spread).
    middle = (np.minimum(first, second) > 0.3) & (np.maximum(first, second) < 0.7)
    total = (child_a + child_b)[middle]
    assert np.abs(total - (first + second)[middle]).max() < 0.02
    # Near a bound the bounded form pulls children inside instead of clipping many.
    near = np.minimum(first, second) < 0.02
    assert np.mean(np.minimum(child_a, child_b)[near] == 0.0) < 0.05


def test_crossover_rate_is_per_pair():
    rng = np.random.default_rng(3)
    first, second = rng.uniform(size=(2, 20000, 4))
    child_a, child_b = variation.sbx(first, second, rng, ETA, rate=0.1)
    copied = ((child_a == first) & (child_b == second)).all(axis=1) \
        | ((child_a == second) & (child_b == first)).all(axis=1)
    assert (~copied).mean() == pytest.approx(0.1, abs=0.01)
    # Uncrossed pairs come out in either order, half each.
    in_order = (child_a == first).all(axis=1)
    assert in_order[copied].mean() == pytest.approx(0.5, abs=0.02)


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
