"""Learners' float hyperparameters as Params pytrees: the defaults are the config's, and a sweep of
traced Params in one vmapped call reproduces the runs made with the settings as config."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lsevo import learners
from lsevo.learners import bo, nipes, revde

DIMS, BUDGET = 3, 80
SMALL_BO = {"init_samples": 8, "num_candidates": 32, "num_starts": 2, "num_steps": 3}
MODULES = {"bo": bo, "nipes": nipes, "revde": revde}
SWEEPS = {  # learner: (fixed settings, the swept float settings of each run)
    "nipes": (
        {"popsize": 4},
        [{"sigma": 0.3, "stagnation_threshold": 0.01, "novelty_decrement": 0.1},
         {"sigma": 0.7, "archive_threshold": 0.2, "fitness_scale": 2.0}],
    ),
    "revde": ({}, [{"F": 0.3, "CR": 0.5}, {"F": 0.7, "CR": 0.95}]),
    "bo": (
        SMALL_BO,
        [{"alpha": 1.0, "length_scale": 0.3, "step_size": 0.02},
         {"variance": 2.0, "noise": 0.01, "fitness_scale": 3.0}],
    ),
}  # fmt: skip


def objective(x: jax.Array) -> jax.Array:
    return -jnp.sum((x - 0.3) ** 2, -1)


@pytest.mark.parametrize("name", list(MODULES))
def test_a_strategys_params_are_its_configs_floats(name):
    strategy = learners.make(name, DIMS, BUDGET, **SWEEPS[name][0])
    assert strategy.params == MODULES[name].default_params(strategy.config)
    assert all(isinstance(leaf, float) for leaf in jax.tree.leaves(strategy.params))


def test_random_search_has_no_params():
    assert learners.make("random", DIMS).params is None


@pytest.mark.parametrize("name", list(SWEEPS))
def test_a_vmapped_sweep_of_traced_params_matches_runs_configured_alike(name):
    fixed, sweep = SWEEPS[name]
    key = jax.random.key(3)
    config_of = type(learners.make(name, DIMS, BUDGET, **fixed).config)
    params = [MODULES[name].default_params(config_of(**fixed, **s)) for s in sweep]
    batch = jax.tree.map(lambda *v: jnp.asarray(v, jnp.float32), *params)

    def swept(p):
        return learners.run(name, objective, DIMS, key, BUDGET, params=p, **fixed)

    history, best_x, best = jax.jit(jax.vmap(swept))(batch)
    for i, settings in enumerate(sweep):
        alone = jax.jit(lambda k, s=settings: learners.run(name, objective, DIMS, k, BUDGET,
                                                           **fixed, **s))  # fmt: skip
        h, x, b = alone(key)
        if name == "bo":  # XLA folds BO's kernel arithmetic on constants differently
            np.testing.assert_allclose(history[i], h, atol=1e-4)
        else:  # bitwise here (CPU)
            assert np.array_equal(history[i], h) and np.array_equal(best_x[i], x)
            assert best[i] == b
    assert not np.array_equal(history[0], history[1])


def test_the_default_params_passed_explicitly_change_nothing():
    strategy = learners.make("nipes", DIMS, BUDGET, popsize=4)
    key = jax.random.key(0)
    run = jax.jit(lambda k: learners.base.run_strategy(strategy, objective, k))
    given = jax.jit(lambda k: learners.base.run_strategy(strategy, objective, k, None,
                                                         strategy.params))  # fmt: skip
    assert all(np.array_equal(a, b) for a, b in zip(run(key), given(key), strict=True))
