"""Initial points: init(key, x0) seeds each learner as documented, mixes with unseeded runs in
one vmapped batch, and changes nothing without an x0."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lsevo import learners
from lsevo.learners import cmaes

D = 3
SMALL = {  # cheap settings of each learner
    "bo": {"init_samples": 5, "num_candidates": 16, "num_starts": 2, "num_steps": 2},
    "nipes": {},
    "revde": {"num_parents": 2, "init_size": 6},
    "random": {"batch_size": 4},
    "evosax": {"population_size": 4},
}
BUDGET = 12
X0 = jnp.array([0.2, 0.9, 0.55], jnp.float32)


def strategy(name: str) -> learners.Strategy:
    return learners.make(name, D, BUDGET, **SMALL[name])


def same(a, b) -> bool:
    """Two pytrees bitwise equal."""
    return all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


@pytest.mark.parametrize("name", ["bo", "revde", "random"])
def test_the_first_ask_puts_x0_first_and_leaves_the_rest(name):
    s = strategy(name)
    key, ask_key = jax.random.key(1), jax.random.key(2)
    x_free, mask_free, _ = s.ask(ask_key, s.init(key))
    x_seeded, mask_seeded, _ = s.ask(ask_key, s.init(key, X0))
    np.testing.assert_array_equal(x_seeded[0], X0)
    np.testing.assert_array_equal(x_seeded[1:], x_free[1:])
    np.testing.assert_array_equal(mask_seeded, mask_free)


def test_nipes_centres_its_first_search_on_x0():
    s = strategy("nipes")
    state = s.init(jax.random.key(1), X0)
    np.testing.assert_array_equal(state.search.inner.mean, X0)
    x, _, asked = s.ask(jax.random.key(2), state)
    # the points are the folded genotypes mean + sigma * steps
    search = asked.search.inner
    np.testing.assert_allclose(x, cmaes.fold(X0 + search.sigma * asked.steps), atol=1e-6)
    free = s.init(jax.random.key(1))
    assert not np.allclose(free.search.inner.mean, X0)


@pytest.mark.parametrize("name", learners.NAMES)
def test_a_non_finite_x0_is_no_initial_point(name):
    s = strategy(name)
    key = jax.random.key(4)
    assert same(s.init(key), s.init(key, jnp.full(D, jnp.nan)))
    assert same(s.init(key), s.init(key, None))


@pytest.mark.parametrize("name", learners.NAMES)
def test_seeded_and_unseeded_runs_mix_in_one_vmapped_batch(name):
    s = strategy(name)
    keys = jax.random.split(jax.random.key(5), 2)
    batch = jax.vmap(s.init)(keys, jnp.stack([X0, jnp.full(D, jnp.nan)]))
    row = lambda tree, i: jax.tree.map(lambda a: a[i], tree)  # noqa: E731
    assert same(row(batch, 0), s.init(keys[0], X0))
    assert same(row(batch, 1), s.init(keys[1]))


@pytest.mark.parametrize("name", ["bo", "revde", "random"])
def test_a_run_evaluates_x0_first(name):
    def objective(x):
        return -jnp.sum((x - X0) ** 2, axis=-1)  # x0 is the optimum

    run = jax.jit(
        lambda key, x0: learners.run(name, objective, D, key, BUDGET, x0=x0, **SMALL[name])
    )
    history, best_x, best = run(jax.random.key(0), X0)
    assert history[0] == 0.0 and best == 0.0
    np.testing.assert_array_equal(best_x, X0)
    unseeded = run(jax.random.key(0), jnp.full(D, jnp.nan))[2]
    assert unseeded < 0.0


def test_x0_is_clipped_into_the_box_and_checked_for_shape():
    s = strategy("random")
    x = s.ask(jax.random.key(0), s.init(jax.random.key(0), jnp.array([-1.0, 2.0, 0.5])))[0]
    np.testing.assert_array_equal(x[0], [0.0, 1.0, 0.5])
    with pytest.raises(ValueError, match="shape"):
        s.init(jax.random.key(0), jnp.zeros(D + 1))


def test_the_initial_point_is_used_once():
    s = strategy("random")
    state = s.init(jax.random.key(0), X0)
    x, _, state = s.ask(jax.random.key(1), state)
    state = s.tell(state, x, jnp.zeros(x.shape[0]))
    second = s.ask(jax.random.key(2), state)[0]
    assert not np.any(np.all(second == X0, axis=1))
