"""Bad fitness values (NaN, inf) never become a run's best, nor an observation of BO's GP without
a finite value to stand for them, whatever the sign of the objective."""

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lsevo import learners
from lsevo.learners import base, nipes

D = 3
SMALL = {  # cheap settings of each learner
    "bo": {"init_samples": 5, "num_candidates": 16, "num_starts": 2, "num_steps": 2},
    "nipes": {"popsize": 4},
    "revde": {"num_parents": 3, "init_size": 6},
    "random": {"batch_size": 4},
    "evosax": {"population_size": 4},
}
BUDGET = 16


def negative(x: jax.Array) -> jax.Array:
    """An objective whose every value is below 0 (so 0 would beat them all)."""
    return -1.0 - jnp.sum((x - 0.3) ** 2, -1)


@functools.cache
def compiled(name: str) -> tuple[learners.Strategy, Callable, Callable]:
    """The small strategy ``name`` and its jitted ask and tell, shared by the tests."""
    strategy = learners.make(name, D, BUDGET, **SMALL[name])
    return strategy, jax.jit(strategy.ask), jax.jit(strategy.tell)


def loop(name: str, first: str, key: jax.Array) -> tuple[learners.Strategy, list, base.State]:
    """Ask/tell until the budget is spent: the first batch all ``first`` ("nan", "inf",
    "-inf"), the rest ``negative``. Returns (strategy, [(x, mask, fitness)] per tick, state)."""
    strategy, ask, tell = compiled(name)
    state, ticks = strategy.init(key), []
    while int(state.progress.used) < BUDGET:
        key, sub = jax.random.split(key)
        x, mask, state = ask(sub, state)
        fitness = jnp.full(mask.shape, float(first)) if not ticks else negative(x)
        ticks.append((np.asarray(x), np.asarray(mask), np.asarray(fitness)))
        state = tell(state, x, fitness)
        assert len(ticks) <= strategy.max_ticks, "the ticks must suffice to spend the budget"
    return strategy, ticks, state


@pytest.mark.parametrize("first", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("name", learners.NAMES)
def test_a_first_batch_of_bad_values_is_never_the_best(name, first):
    strategy, ticks, state = loop(name, first, jax.random.key(4))
    x0, mask0, _ = ticks[0]
    assert int(state.progress.num_nan) == mask0.sum()
    finite = [(x[m], f[m]) for x, m, f in ticks[1:]]
    values = np.concatenate([f for _, f in finite])
    points = np.concatenate([x for x, _ in finite])
    best = float(state.progress.best_fitness)
    assert best < 0 and best == pytest.approx(values.max()), "the best is a finite value"
    np.testing.assert_array_equal(state.progress.best_x, points[np.argmax(values)])


@pytest.mark.parametrize("name", learners.NAMES)
def test_after_a_bad_first_batch_nothing_is_the_best_yet(name):
    strategy, ask, tell = compiled(name)
    x, mask, state = ask(jax.random.key(1), strategy.init(jax.random.key(0)))
    state = tell(state, x, jnp.full(mask.shape, jnp.nan))
    assert float(state.progress.best_fitness) == -np.inf
    floats = [a for a in jax.tree.leaves(state) if jnp.issubdtype(a.dtype, jnp.floating)]
    assert not any(np.any(np.isnan(a)) for a in floats), "no NaN reaches a learner's state"
    x, mask, _ = ask(jax.random.key(2), state)
    assert np.all(np.isfinite(x)) and mask.any()


def test_a_bad_value_tied_with_the_best_does_not_take_its_place():
    """[NaN, 3, 3, 3]: the NaN is replaced by the worst finite value, 3, equal to the best; the
    best point is still a row that returned 3."""
    strategy, ask, tell = compiled("random")  # 4 rows an ask
    x, mask, state = ask(jax.random.key(1), strategy.init(jax.random.key(0)))
    state = tell(state, x, jnp.array([jnp.nan, 3.0, 3.0, 3.0]))
    assert float(state.progress.best_fitness) == 3.0
    np.testing.assert_array_equal(state.progress.best_x, x[1])


def test_history_marks_values_without_a_worst_as_minus_inf():
    """In ``run``, evaluations that are bad before any finite one are -inf, never 0."""

    def objective(x: jax.Array) -> jax.Array:  # NaN on the left half of the box
        return jnp.where(x[:, 0] < 0.5, jnp.nan, negative(x))

    keys = jax.random.split(jax.random.key(7), 8)
    history, _, best = jax.jit(
        jax.vmap(lambda k: learners.run("random", objective, D, k, BUDGET, batch_size=1))
    )(keys)
    history = np.asarray(history)
    leading = np.cumsum(np.isfinite(history) & (history > -np.inf), 1) == 0
    assert leading.any(), "some run starts with bad values"
    assert np.all(history[leading] == -np.inf) and np.all(history[~leading] < 0)
    np.testing.assert_array_equal(best, history.max(1))


def test_bo_observes_no_made_up_value():
    """A bad first LHS batch leaves the GP empty; BO then goes on and observes only the
    finite values (whose every value is below 0), one per ask."""
    strategy, ticks, state = loop("bo", "nan", jax.random.key(3))
    gp = state.gp
    observed = sum(int(m.sum()) for _, m, _ in ticks[1:])
    assert int(gp.count) == observed == BUDGET - SMALL["bo"]["init_samples"]
    told = np.concatenate([f[m] for _, m, f in ticks[1:]])
    np.testing.assert_allclose(np.asarray(gp.y)[:observed], told, rtol=1e-6)
    assert np.all(np.asarray(gp.y)[:observed] < 0)


def test_nipes_ranks_a_row_without_a_value_last_whatever_the_novelty_share():
    params = nipes.default_params(nipes.NIPESConfig())  # novelty share 1 at generation 0
    fitness, novelty = jnp.array([-jnp.inf, 1.0, 2.0]), jnp.array([0.5, 0.2, 0.1])
    mask, generation = jnp.array([True, True, False]), jnp.zeros((), jnp.int32)
    ranked = nipes.blend(fitness, novelty, mask, generation, params)
    np.testing.assert_array_equal(ranked, np.float32([-np.inf, 0.2, -np.inf]))  # not 0 * -inf
