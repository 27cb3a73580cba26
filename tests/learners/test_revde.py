"""RevDE's parent triples: three different parents each, so that no child is a copy of a parent;
the authors' independent shuffles (``distinct_parents=False``) as an option."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

from lsevo import learners
from lsevo.learners import revde

D, BUDGET = 10, 300  # in 10-D crossover alone keeps all of a parent in 1 child in 1e10


@pytest.mark.parametrize("mu", [2, 3, 4, 10])
def test_shuffles_are_permutations_of_different_parents(mu):
    triples = np.asarray(
        jax.vmap(lambda k: revde.shuffles(k, mu))(jax.random.split(jax.random.key(0), 200))
    )
    assert np.all(np.sort(triples, -1) == np.arange(mu)), "every row a permutation"
    x1, x2, x3 = triples[:, 0], triples[:, 1], triples[:, 2]
    assert np.all(x1 == np.arange(mu)) and np.all(x2 != x1) and np.all(x3 != x2)
    if mu >= 3:
        assert np.all(x3 != x1)
    else:
        assert np.all(x3 == x1), "with two parents the third is the first"


def test_the_other_two_parents_are_uniform_among_ordered_pairs():
    """For mu = 4, parent 0's (x2, x3) is one of the 3 x 2 = 6 ordered pairs of the others, each
    equally likely (chi-square over 6000 draws)."""
    keys = jax.random.split(jax.random.key(1), 6000)
    triples = np.asarray(jax.vmap(lambda k: revde.shuffles(k, 4))(keys))
    pairs = triples[:, 1, 0] * 4 + triples[:, 2, 0]
    counts = np.array([np.sum(pairs == 4 * a + b) for a in (1, 2, 3) for b in (1, 2, 3) if a != b])
    assert counts.sum() == len(keys)
    assert scipy.stats.chisquare(counts).pvalue > 1e-3


def test_independent_shuffles_are_permutations():
    triples = np.asarray(revde.shuffles(jax.random.key(2), 10, distinct=False))
    assert np.all(np.sort(triples, -1) == np.arange(10)) and np.all(triples[0] == np.arange(10))


@functools.cache
def copies(**overrides: bool) -> tuple[int, int]:
    """(children equal to one of their generation's parents, children) over 10 RevDE runs at
    the paper's settings (with ``overrides``) on a smooth objective."""
    strategy = learners.make("revde", D, BUDGET, **overrides)

    def objective(x: jax.Array) -> jax.Array:
        return -jnp.sum((x - 0.3) ** 2, -1)

    def run(key: jax.Array) -> tuple[jax.Array, jax.Array]:
        def tick(state, key):
            x, mask, new = strategy.ask(key, state)
            same = jnp.all(x[:, None, :] == state.parents[None, :, :], -1).any(-1)
            counted = mask & (state.generation > 0)  # children, not the first random points
            return strategy.tell(new, x, objective(x)), (jnp.sum(same & counted), jnp.sum(counted))

        init_key, loop_key = jax.random.split(key)
        keys = jax.random.split(loop_key, strategy.max_ticks)
        return jax.lax.scan(tick, strategy.init(init_key), keys)[1]

    found, total = jax.jit(jax.vmap(run))(jax.random.split(jax.random.key(3), 10))
    return int(np.sum(found)), int(np.sum(total))


def test_no_child_is_a_copy_of_a_parent():
    found, total = copies()
    assert total == 10 * (BUDGET - 30) and found == 0


def test_independent_shuffles_copy_a_parent_in_about_one_child_in_25():
    """With x2 = x3 (probability 1/10) y1 = x1; with x1 = x2 = x3 (1/100) y2 and y3 too: 1.2 of
    every 30 children are copies."""
    found, total = copies(distinct_parents=False)
    assert 0.025 < found / total < 0.055, f"{found} copies in {total} children"


def test_parents_need_two():
    with pytest.raises(ValueError, match="num_parents"):
        learners.make("revde", D, BUDGET, num_parents=1, init_size=3)
