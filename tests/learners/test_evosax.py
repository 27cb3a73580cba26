"""The evosax learner: evosax's algorithms over [0, 1]^d, budget-masked, on a known optimum and in
a tiny `lsevo run` (skipped without the evosax extra; the test extra installs it)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from lsevo import cli, learners
from lsevo.learners import cmaes

pytest.importorskip("evosax")

OPTIMUM = 0.3


def sphere(x: jax.Array) -> jax.Array:
    """Maximum 0 at x = (0.3, ..., 0.3), inside the box transform's identity region."""
    return -jnp.sum((x - OPTIMUM) ** 2, axis=-1)


def best_of_runs(name: str, seeds: int = 8, **settings) -> np.ndarray:
    """The best fitness of each of `seeds` vmapped runs of 480 evaluations on the sphere."""
    go = jax.jit(
        jax.vmap(lambda k: learners.run(name, sphere, num_dims=4, key=k, budget=480, **settings))
    )
    return np.asarray(go(jax.random.split(jax.random.key(1), seeds))[2])


@functools.cache
def random_floor() -> np.ndarray:
    return best_of_runs("random")


@pytest.mark.parametrize(
    "settings",
    [{"algorithm": "CMA_ES", "std_init": 0.3}, {"algorithm": "DifferentialEvolution"}],
    ids=["CMA_ES", "DifferentialEvolution"],
)
def test_two_evosax_algorithms_find_the_optimum_random_search_misses(settings):
    """A distribution-based and a population-based algorithm: every one of 8 runs beats the best
    of 8 random-search runs of the same 480 evaluations, and the median run is within 1e-3."""
    found = best_of_runs("evosax", **settings)
    floor = random_floor()
    assert found.min() > floor.max(), (found, floor)
    assert np.median(found) > -1e-3, found


def test_an_ask_is_one_generation_cut_to_the_budget_and_points_are_folded_genotypes():
    s = learners.make("evosax", 3, budget=20, algorithm="SNES", population_size=8)
    assert (s.max_batch, s.max_ticks) == (8, 3)
    ask, tell = jax.jit(s.ask), jax.jit(s.tell)
    state, used, key = s.init(jax.random.key(0)), [], jax.random.key(1)
    for _ in range(s.max_ticks):
        key, sub = jax.random.split(key)
        x, mask, state = ask(sub, state)
        assert np.allclose(x, cmaes.fold(state.genotypes)) and np.all((x >= 0) & (x <= 1))
        used.append(int(mask.sum()))
        state = tell(state, x, sphere(x))
    assert used == [8, 8, 4] and int(state.progress.used) == 20


def test_x0_is_the_mean_or_the_first_point():
    x0 = jnp.array([0.2, 0.7, 0.45])
    cma = learners.make("evosax", 3, 40, algorithm="CMA_ES")
    assert np.allclose(cma.init(jax.random.key(0), x0).inner.mean, x0)
    de = learners.make("evosax", 3, 40, algorithm="DifferentialEvolution", population_size=6)
    x, _, _ = de.ask(jax.random.key(1), de.init(jax.random.key(0), x0))
    assert np.allclose(x[0], x0, atol=1e-6)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"algorithm": "NoSuchES"}, "unknown evosax algorithm 'NoSuchES'"),
        ({"algorithm": "PSO", "std_init": 0.2}, "PSO has no std_init"),
        ({"population_size": 1}, "population_size must be an integer >= 2"),
    ],
)
def test_bad_settings_are_one_clear_error(settings, message):
    with pytest.raises(ValueError, match=message):
        learners.make("evosax", 3, 40, **settings)


def test_a_tiny_lsevo_run_with_an_evosax_learner(tmp_path):
    """`lsevo run` builds the evosax learner from [learners.evosax] and spends its budget."""
    config = tmp_path / "evosax.toml"
    config.write_text(
        '[experiment]\nlearners = ["evosax"]\nrobots = ["spider"]\nrepetitions = 1\n'
        "budget = 12\ntrial_seconds = 0.25\nseed = 0\n\n"
        '[learners.evosax]\nalgorithm = "SNES"\npopulation_size = 5\n'
    )
    out = tmp_path / "run"
    assert cli.main(["run", str(config), "--out", str(out), "--quiet"]) == 0
    rows = pd.read_parquet(out / "evaluations")
    assert len(rows) == 12 and set(rows.learner) == {"evosax"}
    params = np.stack(rows.params.to_numpy())
    assert params.shape == (12, 18) and np.all((params >= 0) & (params <= 1))
    assert np.isfinite(rows.fitness).all()


def test_bad_values_reach_evosax_as_a_finite_worst_loss():
    from lsevo.learners.evosax import finite_loss

    cleaned = jnp.array([2.0, -jnp.inf, 0.5, -jnp.inf])
    np.testing.assert_array_equal(finite_loss(cleaned), [-2.0, 0.5, -0.5, 0.5])
    nothing = jnp.full((3,), -jnp.inf)
    np.testing.assert_array_equal(finite_loss(nothing), [0.0, 0.0, 0.0])
