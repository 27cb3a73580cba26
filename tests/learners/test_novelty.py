"""Novelty alone (lsevo.learners.novelty): the score against a brute-force k-nearest-neighbour
computation and a hand-worked case, the authors' k rule, and the archive's growth."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

from lsevo.learners import novelty


def brute_force(x, mask, archive, count, k):
    """Per row: mean Euclidean distance to its k nearest among the other real rows and the
    first ``count`` archive rows (all of them when fewer; 0 without any), by loops."""
    out = []
    for i, row in enumerate(x):
        pool = [x[j] for j in range(len(x)) if mask[j] and j != i] + list(archive[:count])
        dist = sorted(float(np.sqrt(np.sum((row - p) ** 2))) for p in pool)[:k]
        out.append(np.mean(dist) if dist else 0.0)
    return np.array(out)


def test_score_hand_worked():
    x = jnp.array([[0.0], [0.1], [0.3], [9.0]])
    mask = jnp.array([True, True, True, False])  # the last row is not a request
    archive = novelty.Archive(jnp.array([[0.6], [7.0]]), jnp.asarray(1))  # the second: unused
    nov = jax.jit(novelty.score, static_argnums=3)(x, mask, archive, 15, jnp.asarray(2))
    # neighbours of 0.0: 0.1, 0.3 -> .2; of 0.1: 0.0, 0.3 -> .15; of 0.3: 0.1, 0.6 -> .25
    np.testing.assert_allclose(nov[:3], [0.2, 0.15, 0.25], atol=1e-6)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k", [1, 3, 15])
def test_score_matches_brute_force_knn(seed, k):
    rng = np.random.default_rng(seed)
    rows, capacity, d = 12, 10, 3
    x = rng.uniform(size=(rows, d))
    x[5] = x[2]  # a duplicate: at distance 0 from row 2, still a neighbour
    mask = rng.uniform(size=rows) < 0.7
    archive, count = rng.uniform(size=(capacity, d)), int(rng.integers(0, capacity + 1))
    with jax.enable_x64(True):
        ours = novelty.score(
            jnp.asarray(x), jnp.asarray(mask), novelty.Archive(jnp.asarray(archive),
            jnp.asarray(count, jnp.int32)), 15, jnp.asarray(k)
        )  # fmt: skip
    np.testing.assert_allclose(ours, brute_force(x, mask, archive, count, k), atol=1e-7)


def test_lonely_row_scores_zero():
    x, mask = jnp.array([[0.3, 0.4]]), jnp.array([True])
    nov = novelty.score(x, mask, novelty.empty(0, 2, jnp.float32), 15, jnp.asarray(15))
    assert float(nov[0]) == 0.0


@pytest.mark.parametrize(("k", "popsize", "expected"), [(15, 10, 5), (15, 15, 7), (15, 40, 15)])
def test_neighbours_halve_the_population_when_k_is_not_below_it(k, popsize, expected):
    assert int(novelty.neighbours(k, jnp.asarray(popsize))) == expected


def test_grow_appends_novel_real_rows_in_order_and_drops_beyond_capacity():
    archive = novelty.Archive(jnp.full((4, 1), -1.0), jnp.asarray(2))
    x = jnp.array([[10.0], [11.0], [12.0], [13.0], [14.0]])
    mask = jnp.array([True, True, False, True, True])
    nov = jnp.array([0.95, 0.5, 2.0, 1.5, 3.0])  # row 2 is novel but not real
    never = novelty.Params(threshold=0.9, probability=0.0)
    grown = novelty.grow(jax.random.key(0), archive, x, mask, nov, never)
    # rows 0, 3, 4 qualify; there is room for two after the two stored: 10 and 13, 14 dropped
    np.testing.assert_array_equal(grown.points[:, 0], [-1.0, -1.0, 10.0, 13.0])
    assert int(grown.count) == 4
    always = novelty.Params(threshold=jnp.inf, probability=1.0)
    everyone = novelty.grow(jax.random.key(0), novelty.empty(8, 1, jnp.float32), x, mask, nov,
                            always)  # fmt: skip
    np.testing.assert_array_equal(everyone.points[:4, 0], [10.0, 11.0, 13.0, 14.0])
    assert int(everyone.count) == 4


def test_grow_admits_unremarkable_rows_with_the_given_probability():
    rows, p = 20_000, 0.4
    x, mask = jnp.zeros((rows, 1)), jnp.ones((rows,), bool)
    grown = novelty.grow(jax.random.key(1), novelty.empty(rows, 1, jnp.float32), x, mask,
                         jnp.zeros(rows), novelty.Params(threshold=1.0, probability=p))  # fmt: skip
    count = int(grown.count)
    assert scipy.stats.binomtest(count, rows, p).pvalue > 1e-3, count
