"""Learners: API, bad input, budget accounting, NaN handling, determinism and the building blocks.

The heavy statistical checks (pycma, Mann-Whitney against random search) are in
test_statistical_checks.py.
"""

import functools
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lsevo import learners
from lsevo.experiment import config
from lsevo.learners import base, bo, random_search, revde

DIMS = 3
BUDGET = 73  # not a multiple of any batch: the last ask of every learner is truncated


def nasty(x: jax.Array) -> jax.Array:
    """A smooth objective that returns NaN, +inf and -inf in three corners of the box."""
    value = -jnp.sum((x - 0.3) ** 2, -1)
    value = jnp.where(x[:, 0] < 0.1, jnp.nan, value)
    value = jnp.where(x[:, 0] > 0.95, jnp.inf, value)
    return jnp.where(x[:, 1] > 0.95, -jnp.inf, value)


def engine(name: str, key: jax.Array) -> tuple[np.ndarray, int, int, base.State]:
    """Drive ``name`` like an experiment engine: ask/evaluate/tell until used == budget.

    Returns (fitness told per evaluation, ticks, bad values among real rows, final state) and
    checks every ask on the way. The jitted ask/tell are shared by all calls for ``name``.
    """
    strategy, ask, tell = compiled(name)
    state = strategy.init(key)
    told, bad, ticks = [], 0, 0
    while int(state.progress.used) < BUDGET:
        key, sub = jax.random.split(key)
        x, mask, state = ask(sub, state)
        mask = np.asarray(mask)
        assert x.shape == (strategy.max_batch, DIMS) and np.all((x >= 0) & (x <= 1))
        assert 0 < mask.sum() <= BUDGET - sum(len(t) for t in told)
        fitness = np.where(mask, np.asarray(nasty(x)), np.nan)  # junk in the masked rows
        told.append(fitness[mask])
        bad, ticks = bad + (~np.isfinite(fitness[mask])).sum(), ticks + 1
        state = tell(state, x, fitness)
    _, mask, _ = ask(key, state)
    assert not np.any(mask), "nothing is asked once the budget is spent"
    return np.concatenate(told), ticks, bad, state


@functools.cache
def compiled(name: str) -> tuple[learners.Strategy, Callable, Callable]:
    """The strategy used by ``engine`` and its jitted ask and tell."""
    strategy = learners.make(name, DIMS, BUDGET)
    return strategy, jax.jit(strategy.ask), jax.jit(strategy.tell)


# --- API and bad input -------------------------------------------------------------------


def test_names():
    assert learners.NAMES == ("bo", "nipes", "revde", "random", "evosax")


@pytest.fixture
def registry(monkeypatch):
    """The learner registry, restored after the test."""
    monkeypatch.setattr(learners, "_LEARNERS", dict(learners._LEARNERS))
    monkeypatch.setattr(learners, "NAMES", learners.NAMES)


def test_a_registered_learner_is_made_run_and_named_in_experiments(registry):
    learners.register("uniform", random_search.RandomConfig, random_search.make)
    assert learners.NAMES == ("bo", "nipes", "revde", "random", "evosax", "uniform")
    assert learners.make("uniform", DIMS, 20, batch_size=4).max_batch == 4
    key, objective = jax.random.key(3), lambda x: -jnp.sum((x - 0.3) ** 2, -1)
    mine = learners.run("uniform", objective, DIMS, key, budget=20, batch_size=4)
    built_in = learners.run("random", objective, DIMS, key, budget=20, batch_size=4)
    for a, b in zip(mine, built_in, strict=True):
        np.testing.assert_array_equal(a, b)
    data = config.read_toml(Path(__file__).parents[2] / "experiments" / "quick.toml")
    data["experiment"]["learners"] = ["uniform"]
    data["learners"] = {"uniform": {"batch_size": 5}}
    assert config.from_dict(data).learners == ("uniform",)


def test_register_refuses_a_taken_name_and_what_is_not_a_learner(registry):
    with pytest.raises(ValueError, match="learner 'bo' is registered already"):
        learners.register("bo", bo.BOConfig, bo.make)
    with pytest.raises(ValueError, match="non-empty string"):
        learners.register("", bo.BOConfig, bo.make)
    with pytest.raises(TypeError, match="dataclass derived from base.Config"):
        learners.register("mine", dict, bo.make)
    with pytest.raises(TypeError, match="build must be callable"):
        learners.register("mine", bo.BOConfig, None)
    assert "mine" not in learners.NAMES


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="unknown learner 'cmaes'.*'bo', 'nipes', 'revde'"):
        learners.make("cmaes", 4)


def test_unknown_override_lists_valid_settings():
    with pytest.raises(ValueError, match=r"\['sigmaa'\].*'nipes'.*'popsize'"):
        learners.make("nipes", 4, sigmaa=0.3)


@pytest.mark.parametrize("num_dims", [0, -3, 2.5, True, "4"])
def test_bad_num_dims(num_dims):
    with pytest.raises(ValueError, match="num_dims"):
        learners.make("random", num_dims)


@pytest.mark.parametrize(
    ("name", "budget", "overrides"),
    [
        ("bo", 49, {}),
        ("bo", 99, {"init_samples": 100}),
        ("nipes", 9, {}),
        ("revde", 29, {}),
        ("revde", 9, {"init_size": 10}),
    ],
)
def test_budget_below_initial_design(name, budget, overrides):
    with pytest.raises(ValueError, match="smaller than the initial design"):
        learners.make(name, 4, budget, **overrides)


@pytest.mark.parametrize("budget", [0, -1, 3.0])
def test_bad_budget(budget):
    with pytest.raises(ValueError, match="budget"):
        learners.make("random", 4, budget)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("revde", {"CR": 1.5}),
        ("revde", {"init_size": 5}),
        ("nipes", {"restart_rule": "all"}),
        ("nipes", {"popsize": 1}),
        ("bo", {"length_scale": 0.0}),
        ("random", {"dtype": "float16"}),
    ],
)
def test_bad_settings(name, overrides):
    with pytest.raises(ValueError):
        learners.make(name, 4, **overrides)


@pytest.mark.parametrize(
    ("name", "max_batch", "max_ticks"),
    [("bo", 50, 251), ("nipes", 150, 30), ("revde", 30, 10), ("random", 10, 30)],
)
def test_static_facts_at_paper_defaults(name, max_batch, max_ticks):
    strategy = learners.make(name, 30)
    assert (strategy.max_batch, strategy.max_ticks, strategy.num_dims, strategy.budget) == (
        max_batch,
        max_ticks,
        30,
        300,
    )


def test_authors_code_variants_are_settings():
    assert learners.make("revde", 5, F=0.3, init_size=10, clip_each=True).config.F == 0.3
    assert learners.make("nipes", 5, restart_rule="any", fitness_scale=0.01).max_batch == 150


# --- budget accounting and NaN handling -----------------------------------------------------


@pytest.mark.parametrize("name", learners.NAMES)
def test_engine_loop_spends_exactly_the_budget_and_survives_nan(name):
    """Exactly ``budget`` evaluations; NaN/inf of real rows counted, masked rows' junk ignored,
    every float in the state finite afterwards."""
    strategy = compiled(name)[0]
    told, ticks, bad, state = engine(name, jax.random.key(3))
    assert len(told) == BUDGET == int(state.progress.used) and ticks <= strategy.max_ticks
    assert bad > 0 and int(state.progress.num_nan) == bad
    floats = [a for a in jax.tree.leaves(state) if jnp.issubdtype(a.dtype, jnp.floating)]
    assert all(np.all(np.isfinite(a)) for a in floats)


@pytest.mark.parametrize("name", learners.NAMES)
def test_same_key_same_evaluations(name):
    first, _, _, state = engine(name, jax.random.key(5))
    again, _, _, state_again = engine(name, jax.random.key(5))
    other, _, _, _ = engine(name, jax.random.key(6))
    assert np.array_equal(first, again, equal_nan=True)
    assert all(
        np.array_equal(a, b)
        for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(state_again), strict=True)
    )
    assert not np.array_equal(first, other, equal_nan=True)


def test_run_history_is_cleaned_complete_and_deterministic():
    keys = jnp.stack([jax.random.key(0), jax.random.key(0), jax.random.key(1)])
    go = jax.jit(jax.vmap(lambda k: learners.run("random", nasty, DIMS, k, budget=BUDGET)))
    history, best_x, best_fitness = (np.asarray(a) for a in go(keys))
    assert history.shape == (3, BUDGET) and best_x.shape == (3, DIMS)
    assert np.all(np.isfinite(history)), "every slot written, NaN/inf replaced"
    np.testing.assert_array_equal(best_fitness, history.max(1))
    assert np.array_equal(history[0], history[1]) and np.array_equal(best_x[0], best_x[1])
    assert not np.array_equal(history[0], history[2])


def test_clean_replaces_bad_values_by_the_worst_finite_fitness():
    progress = base.new_progress(2, 4, jnp.float32)._replace(pending=jnp.array([1, 1, 1, 0], bool))
    cleaned = base.clean(progress, jnp.array([jnp.nan, 2.0, -1.0, -5.0]))  # -5 is not a request
    np.testing.assert_array_equal(cleaned, [-1.0, 2.0, -1.0, -5.0])
    nothing_finite = base.clean(progress, jnp.full((4,), jnp.inf))  # no worst yet: no value
    np.testing.assert_array_equal(nothing_finite, [-np.inf, -np.inf, -np.inf, -np.inf])


@settings(max_examples=40, deadline=None)
@given(
    wanted=st.lists(st.booleans(), min_size=8, max_size=8),
    used=st.integers(0, 12),
    budget=st.integers(1, 12),
)
def test_request_caps_to_the_budget_left(wanted, used, budget):
    progress = base.new_progress(2, 8, jnp.float32)._replace(used=jnp.asarray(used, jnp.int32))
    mask, progress = jax.jit(base.request, static_argnums=2)(progress, jnp.array(wanted), budget)
    mask, wanted = np.asarray(mask), np.array(wanted)
    assert not np.any(mask & ~wanted)
    assert mask.sum() == min(wanted.sum(), max(budget - used, 0))
    assert np.array_equal(np.asarray(progress.pending), mask)
    np.testing.assert_array_equal(
        mask, wanted & (np.cumsum(wanted) <= budget - used)
    )  # first first


# --- RevDE ------------------------------------------------------------------------------


def test_revde_transform_hand_worked():
    x1, x2, x3 = jnp.array([0.2, 0.4]), jnp.array([0.6, 0.1]), jnp.array([0.8, 0.5])
    # y1 = x1 + .5 (x2 - x3); y2 = x2 + .5 (x3 - y1); y3 = x3 + .5 (y1 - y2)
    expected = jnp.array([[0.1, 0.2], [0.95, 0.25], [0.375, 0.475]])
    np.testing.assert_allclose(revde.transform(x1, x2, x3, 0.5), expected, atol=1e-7)
    np.testing.assert_allclose(revde.inverse_transform(*expected, 0.5), [x1, x2, x3], atol=1e-7)


def test_revde_transform_is_a_unit_determinant_linear_map():
    """Per coordinate, (y1, y2, y3) = R (x1, x2, x3); for F = 1/2 by hand
    R = [[1, .5, -.5], [-.5, .75, .75], [.75, -.125, .375]], det R = 1."""
    matrix = jax.jacobian(lambda v: revde.transform(v[0], v[1], v[2], 0.5))(jnp.zeros(3))
    expected = [[1.0, 0.5, -0.5], [-0.5, 0.75, 0.75], [0.75, -0.125, 0.375]]
    np.testing.assert_allclose(matrix, expected, atol=1e-7)
    assert np.linalg.det(np.asarray(matrix, np.float64)) == pytest.approx(1.0, abs=1e-6)


@settings(max_examples=30, deadline=None)
@given(
    scale=st.floats(0.05, 2.0),
    values=st.lists(st.floats(-1.0, 2.0), min_size=9, max_size=9),
)
def test_revde_inverse_undoes_transform(scale, values):
    x = np.asarray(values, np.float32).reshape(3, 3)
    y = revde.transform(x[0], x[1], x[2], scale)
    np.testing.assert_allclose(revde.inverse_transform(y[0], y[1], y[2], scale), x, atol=1e-4)


def test_revde_clip_each_clips_before_the_next_step():
    x1, x2, x3 = jnp.array([0.9]), jnp.array([1.0]), jnp.array([0.0])
    y = revde.transform(x1, x2, x3, 0.5, clip_each=True)  # y1 = 1.4 -> 1; y2 = 1 + .5 (0 - 1)
    np.testing.assert_allclose(y[:, 0], [1.0, 0.5, 0.25])


# --- BO building blocks ----------------------------------------------------------------------


def test_latin_hypercube_has_one_point_per_slice():
    x = np.asarray(bo.latin_hypercube(jax.random.key(0), 50, 7, jnp.float32))
    assert x.shape == (50, 7)
    for axis in x.T:
        assert sorted(np.floor(axis * 50).astype(int)) == list(range(50))


def numpy_posterior(x, y, queries, variance=1.0, length_scale=0.2, noise=0.001):
    """The GP posterior by the textbook formulas, float64 numpy/scipy."""
    from scipy.linalg import cho_factor, cho_solve
    from scipy.spatial.distance import cdist

    def kernel(a, b):
        r = np.sqrt(5.0) * cdist(a, b) / length_scale
        return variance * (1 + r + r**2 / 3) * np.exp(-r)

    factor = cho_factor(kernel(x, x) + noise * np.eye(len(x)), lower=True)
    cross = kernel(queries, x)
    mean = y.mean() + cross @ cho_solve(factor, y - y.mean())
    var = variance - np.sum(cross * cho_solve(factor, cross.T).T, 1)
    return mean, var


def grown_gp(dtype: str, x: np.ndarray, y: np.ndarray) -> bo.GP:
    """A GP grown point by point through BO's own (jitted) tell, in batches of 40 pending rows."""
    strategy = learners.make("bo", x.shape[1], len(x), init_samples=40, dtype=dtype)
    tell = jax.jit(strategy.tell)
    state = strategy.init(jax.random.key(0))
    for start in range(0, len(x), 40):
        count = min(40, len(x) - start)
        rows, fitness = np.zeros((40, x.shape[1])), np.zeros(40)
        rows[:count], fitness[:count] = x[start : start + count], y[start : start + count]
        pending = jnp.arange(40) < count
        state = state._replace(progress=state.progress._replace(pending=pending))
        state = tell(state, jnp.asarray(rows, dtype), jnp.asarray(fitness, dtype))
    return state.gp


def gp_errors(dtype: str) -> tuple[float, float, float]:
    """BO's posterior against numpy_posterior on random data: max relative error of the mean
    and of the variance, and max absolute variance error over the kernel variance (1)."""
    rng = np.random.default_rng(7)
    x, queries = rng.uniform(size=(60, 4)), rng.uniform(size=(200, 4))
    queries[:20] = x[:20] + 1e-3 * rng.normal(size=(20, 4))  # near data: small variance
    y = np.sin(6 * x).sum(1) + 0.1 * rng.normal(size=60)
    gp = grown_gp(dtype, x, y)
    predict = jax.jit(bo.predictor(gp, bo.default_params(bo.BOConfig(dtype=dtype))))
    mean, var = (np.asarray(a, np.float64) for a in predict(jnp.asarray(queries, dtype)))
    ref_mean, ref_var = numpy_posterior(x, y, queries)
    return (
        float(np.max(np.abs(mean - ref_mean) / np.abs(ref_mean))),
        float(np.max(np.abs(var - ref_var) / ref_var)),
        float(np.max(np.abs(var - ref_var))),
    )


def test_gp_posterior_matches_float64_numpy_to_1e_6():
    with jax.enable_x64(True):
        mean_err, var_err, _ = gp_errors("float64")
    print(f"GP float64 max relative error: mean {mean_err:.1e}, variance {var_err:.1e}")
    assert mean_err < 1e-6 and var_err < 1e-6


def test_gp_posterior_in_float32_is_close():
    mean_err, var_err, var_abs = gp_errors("float32")
    print(f"GP float32: mean rel {mean_err:.1e}, variance rel {var_err:.1e}, abs {var_abs:.1e}")
    assert mean_err < 1e-3 and var_abs < 1e-4


def test_acquisition_stays_in_the_box_and_beats_its_candidates():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(50, 3))
    gp = grown_gp("float32", x, -np.sum((x - 0.5) ** 2, 1))
    config, steps, key = bo.BOConfig(), bo.kronecker_steps(3), jax.random.key(1)
    params = bo.default_params(config)
    predict = bo.predictor(gp, params)

    @jax.jit
    def check(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        point = bo.acquire(key, gp, config, params, steps)
        shift = jax.random.uniform(key, (1, 3))  # the candidates acquire scores
        candidates = jnp.mod(shift + jnp.arange(1, config.num_candidates + 1)[:, None] * steps, 1)
        ucb = lambda q: predict(q)[0] + config.alpha * jnp.sqrt(predict(q)[1])  # noqa: E731
        return point, ucb(point[None])[0], jnp.max(ucb(candidates))

    point, best, best_candidate = check(key)
    assert np.all((point >= 0) & (point <= 1))
    assert float(best) >= float(best_candidate) - 1e-5
