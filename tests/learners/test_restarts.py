"""IPOP restarts alone (lsevo.learners.restarts), and inside NIPES: population schedules, the
stagnation window and both stagnation rules checked by hand."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lsevo import learners
from lsevo.learners import restarts

PARAMS = restarts.Params(threshold=0.05)


@pytest.mark.parametrize(
    ("popsize", "budget", "restart", "expected"),
    # 10 + 20 + 40 + 80 = 150 leaves 150 of 300; 10 + 20 = 30 leaves 4 of 34
    [(10, 300, True, 150), (10, 300, False, 10), (10, 10, True, 10), (10, 25, True, 15),
     (10, 34, True, 20), (4, 300, True, 128)],
)  # fmt: skip
def test_max_population(popsize, budget, restart, expected):
    assert restarts.max_population(popsize, budget, restart) == expected


def wrapper(window: list[float], count: int, popsize: int = 4) -> restarts.State:
    values = jnp.asarray(window, jnp.float32)
    return restarts.State("inner", values, jnp.asarray(count, jnp.int32), jnp.asarray(popsize))


def test_record_appends_the_best_real_fitness_and_saturates_the_count():
    state = restarts.init("inner", jnp.asarray(4), 3, jnp.float32)
    fitness, mask = jnp.array([1.0, 5.0, 2.0, 9.0]), jnp.array([True, True, True, False])
    for count, expected in [(1, [0, 0, 5]), (2, [0, 5, 5]), (3, [5, 5, 5]), (3, [5, 5, 5])]:
        state = restarts.record(state, fitness, mask)  # 9 is not real: the best is 5
        np.testing.assert_array_equal(state.window, expected)
        assert int(state.window_count) == count


# fitness [1, 1.02, 1.04]: sample std 0.02 (stalled); [1, 1.1, 1.2]: 0.1 (not)
FLAT, STEEP = jnp.array([1.0, 1.02, 1.04]), jnp.array([1.0, 1.1, 1.2])
SPREAD = jnp.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]])  # genome std 0.5 per coordinate
HUDDLE = jnp.array([[0.0, 0.5], [0.01, 0.5], [0.02, 0.5]])  # std 0.01 and 0
MASK = jnp.ones(3, bool)


@pytest.mark.parametrize(
    ("window", "count", "fitness", "x", "both", "any_"),
    [
        ([1.0, 1.01, 1.0, 1.02, 1.0], 5, FLAT, SPREAD, True, True),  # all stalled
        ([1.0, 1.01, 1.0, 1.02, 1.0], 4, FLAT, SPREAD, False, True),  # window not full
        ([1.0, 1.01, 1.0, 1.02, 1.0], 5, STEEP, SPREAD, False, True),  # population moves
        ([1.0, 2.0, 3.0, 4.0, 5.0], 5, FLAT, SPREAD, False, True),  # the best still climbs
        ([1.0, 2.0, 3.0, 4.0, 5.0], 5, STEEP, SPREAD, False, False),  # nothing stalled
        ([1.0, 2.0, 3.0, 4.0, 5.0], 5, STEEP, HUDDLE, False, True),  # only the genomes
    ],
)
def test_stagnation_rules_by_hand(window, count, fitness, x, both, any_):
    state = wrapper(window, count)
    assert bool(restarts.stalled(state, x, fitness, MASK, PARAMS, "both")) is both
    assert bool(restarts.stalled(state, x, fitness, MASK, PARAMS, "any")) is any_


def test_masked_rows_do_not_count_in_the_population_std():
    fitness, mask = jnp.array([1.0, 1.02, 100.0]), jnp.array([True, True, False])
    state = wrapper([1.0] * 5, 5)
    assert bool(restarts.stalled(state, SPREAD, fitness, mask, PARAMS, "both"))


def test_restart_doubles_the_population_up_to_the_cap_and_empties_the_window():
    state = wrapper([1.0, 2.0, 3.0], 3, popsize=40)
    fresh = restarts.restart(state, "fresh", 64)
    assert fresh.inner == "fresh" and int(fresh.popsize) == 64  # 80 capped
    np.testing.assert_array_equal(fresh.window, [0.0, 0.0, 0.0])
    assert int(fresh.window_count) == 0
    assert int(restarts.restart(wrapper([0.0], 0, popsize=5), "fresh", 64).popsize) == 10


def test_maybe_restart_selects_the_fresh_search_only_when_stalled():
    inner = jnp.array([1.0, 2.0])
    fresh = jnp.array([7.0, 7.0])
    stalled = wrapper([1.0] * 5, 5)._replace(inner=inner)
    moving = wrapper([1.0, 2.0, 3.0, 4.0, 5.0], 5)._replace(inner=inner)
    args = (SPREAD, FLAT, MASK, PARAMS, "both", 128)
    after = restarts.maybe_restart(stalled, fresh, *args)
    np.testing.assert_array_equal(after.inner, fresh)
    assert int(after.popsize) == 8 and int(after.window_count) == 0
    kept = restarts.maybe_restart(moving, fresh, *args)
    np.testing.assert_array_equal(kept.inner, inner)
    assert int(kept.popsize) == 4 and int(kept.window_count) == 5


# --- inside NIPES ------------------------------------------------------------------------------


def schedule(objective, budget: int, **overrides) -> tuple[list[int], list]:
    """Rows asked per tick, and the states after each tell, of one NIPES run in 3-D."""
    strategy = learners.make("nipes", 3, budget, popsize=4, **overrides)
    ask, tell = jax.jit(strategy.ask), jax.jit(strategy.tell)
    state, key, sizes, states = strategy.init(jax.random.key(0)), jax.random.key(1), [], []
    while int(state.progress.used) < budget:
        key, sub = jax.random.split(key)
        x, mask, state = ask(sub, state)
        sizes.append(int(mask.sum()))
        state = tell(state, x, objective(x))
        states.append(state)
    return sizes, states


def flat(x: jax.Array) -> jax.Array:
    return jnp.zeros(x.shape[0])


def test_a_flat_objective_restarts_after_each_full_window_under_both():
    # 5 generations fill the window (both stds 0), then the population doubles: 4 x 5 = 20,
    # 8 x 5 = 40, 16 x 5 = 80, 32 x 5 = 160, 300 in all
    sizes, states = schedule(flat, 300)
    assert sizes == [4] * 5 + [8] * 5 + [16] * 5 + [32] * 5


def test_a_flat_objective_restarts_every_generation_under_any():
    # 4 + 8 + 16 + 32 + 64 = 124, then 128 (the cap, max_population(4, 300)) twice: the last
    # generation is cut to the 48 left
    sizes, _ = schedule(flat, 300, restart_rule="any")
    assert sizes == [4, 8, 16, 32, 64, 128, 48]


def test_a_restart_starts_afresh_at_the_best_point_so_far():
    sizes, states = schedule(flat, 60, sigma=0.3)
    restarted = states[4]  # after the fifth generation
    search = restarted.search.inner
    np.testing.assert_array_equal(search.mean, restarted.progress.best_x)
    assert float(search.sigma) == pytest.approx(0.3) and int(search.generation) == 0
    np.testing.assert_array_equal(search.cov, np.eye(3))
    assert int(states[3].search.inner.generation) == 4 and int(restarted.search.popsize) == 8


def test_a_moving_objective_never_restarts():
    def spread(x: jax.Array) -> jax.Array:  # population std far above 0.05
        return 100.0 * jnp.arange(x.shape[0], dtype=x.dtype)

    sizes, _ = schedule(spread, 100)
    assert sizes == [4] * 25
