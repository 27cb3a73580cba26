"""Learners against independent truth: pycma's CMA-ES, and random search on three benchmarks.

Each check is one jitted call over all its seeds; results are computed once per session.
"""

import functools

import cma
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from jax import lax

from lsevo import learners
from lsevo.learners import base

# --- CMA-ES core (NIPES without novelty and restarts) against pycma ---------------------------
# Mapping: a point x in [0, 1]^10 is u = 4 x - 2 in [-2, 2]^10, the functions' domain. Both
# implementations start at the same x0 ~ U[0.35, 0.65]^10 with sigma0 = 0.05 in x (0.2 in u) and
# population 10, and minimise f(u(x)) to a gap of 1e-8 (the optima are 0). The search stays
# inside [0.05, 0.9]^10 where NIPES's bound transform is the identity, so pycma runs unbounded.
# pycma is run without its active covariance update (NIPES's CMA-ES has none) and, for the
# record, with its defaults. pycma never restarts by itself.

CMA_DIMS, CMA_SEEDS, CMA_BUDGET, CMA_SIGMA, CMA_GAP = 10, 15, 20_000, 0.05, 1e-8
CMA_X0 = np.random.default_rng(2021).uniform(0.35, 0.65, (CMA_SEEDS, CMA_DIMS))
ELLIPSOID_AXES = 10.0 ** (6.0 * np.arange(CMA_DIMS) / (CMA_DIMS - 1))  # condition 1e6


def sphere(u):
    return (u**2).sum(-1)


def ellipsoid(u):
    return (ELLIPSOID_AXES * u**2).sum(-1)


def rosenbrock(u):
    return (100.0 * (u[..., 1:] - u[..., :-1] ** 2) ** 2 + (1.0 - u[..., :-1]) ** 2).sum(-1)


CMA_FUNCTIONS = (sphere, ellipsoid, rosenbrock)


@functools.cache
def nipes_evaluations() -> dict[str, np.ndarray]:
    """Evaluations NIPES's CMA-ES needs to the gap, per function and seed (float64, one call)."""
    with jax.enable_x64(True):
        strategy = learners.make(
            "nipes", CMA_DIMS, CMA_BUDGET, restart=False, novelty_ratio=0.0, sigma=CMA_SIGMA,
            dtype="float64",
        )  # fmt: skip

        def one(key: jax.Array, x0: jax.Array, which: jax.Array) -> jax.Array:
            def start(key: jax.Array) -> base.State:
                state = strategy.init(key)
                search = state.search
                return state._replace(search=search._replace(inner=search.inner._replace(mean=x0)))

            def objective(x: jax.Array) -> jax.Array:
                return -lax.switch(which, CMA_FUNCTIONS, 4.0 * x - 2.0)

            history = base.run_strategy(strategy._replace(init=start), objective, key)[0]
            hit = -history <= CMA_GAP
            return jnp.where(jnp.any(hit), jnp.argmax(hit) + 1, CMA_BUDGET + 1)

        keys = jax.random.split(jax.random.key(0), CMA_SEEDS)
        go = jax.jit(jax.vmap(jax.vmap(one, (0, 0, None)), (None, None, 0)))
        evals = np.asarray(go(keys, jnp.asarray(CMA_X0), jnp.arange(len(CMA_FUNCTIONS))))
    return {f.__name__: e for f, e in zip(CMA_FUNCTIONS, evals, strict=True)}


@functools.cache
def pycma_evaluations(name: str, active: bool) -> np.ndarray:
    """Evaluations pycma needs to the gap from the same starts (budget + 1 when it fails)."""
    function = {f.__name__: f for f in CMA_FUNCTIONS}[name]
    evals = []
    for seed, x0 in enumerate(CMA_X0):
        options = cma.CMAOptions()
        options.set(
            {"popsize": 10, "seed": seed + 1, "CMA_active": active, "ftarget": CMA_GAP,
             "maxfevals": CMA_BUDGET, "verbose": -9}
        )  # fmt: skip
        es = cma.CMAEvolutionStrategy(x0, CMA_SIGMA, options)
        while not es.stop():
            points = es.ask()
            es.tell(points, [float(function(4.0 * np.asarray(p) - 2.0)) for p in points])
        evals.append(es.countevals if es.best.f <= CMA_GAP else CMA_BUDGET + 1)
    return np.asarray(evals)


@pytest.mark.parametrize("active", [False, True], ids=["pycma-passive", "pycma-default"])
@pytest.mark.parametrize("function", [f.__name__ for f in CMA_FUNCTIONS])
def test_cma_es_core_matches_pycma(function, active):
    ours = np.median(nipes_evaluations()[function])
    theirs = np.median(pycma_evaluations(function, active))
    print(f"{function}: median evaluations to 1e-8, NIPES core {ours:.0f}, pycma {theirs:.0f}")
    assert ours <= CMA_BUDGET and 0.5 <= ours / theirs <= 2.0


# --- every learner beats random search -------------------------------------------------------
# Mappings into [0, 1]^d (fitness = minus the function, maximised):
#   Branin:      (x1, x2) -> (15 x1 - 5, 15 x2) in [-5, 10] x [0, 15]; best fitness -0.397887.
#   Hartmann-6:  its own domain [0, 1]^6; best fitness 3.32237.
#   Rastrigin:   u = 10.24 x - 5.12 - s in [-5.12, 5.12]^20 shifted by a fixed s ~ U[-2, 2]^20
#                (numpy seed 0); best fitness 0 at x = (s + 5.12) / 10.24.

HARTMANN_A = np.array(
    [[10, 3, 17, 3.5, 1.7, 8], [0.05, 10, 17, 0.1, 8, 14], [3, 3.5, 1.7, 10, 17, 8],
     [17, 8, 0.05, 10, 0.1, 14]]
)  # fmt: skip
HARTMANN_P = 1e-4 * np.array(
    [[1312, 1696, 5569, 124, 8283, 5886], [2329, 4135, 8307, 3736, 1004, 9991],
     [2348, 1451, 3522, 2883, 3047, 6650], [4047, 8828, 8732, 5743, 1091, 381]]
)  # fmt: skip
HARTMANN_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
RASTRIGIN_SHIFT = np.random.default_rng(0).uniform(-2.0, 2.0, 20)


def branin(x):
    x1, x2 = 15.0 * x[:, 0] - 5.0, 15.0 * x[:, 1]
    bowl = (x2 - 5.1 / (4 * np.pi**2) * x1**2 + 5 / np.pi * x1 - 6) ** 2
    return -(bowl + 10 * (1 - 1 / (8 * np.pi)) * jnp.cos(x1) + 10)


def hartmann6(x):
    inner = jnp.sum(HARTMANN_A * (x[:, None, :] - HARTMANN_P) ** 2, -1)
    return jnp.sum(HARTMANN_ALPHA * jnp.exp(-inner), -1)


def rastrigin20(x):
    u = 10.24 * x - 5.12 - RASTRIGIN_SHIFT
    return -(10.0 * 20 + jnp.sum(u**2 - 10.0 * jnp.cos(2 * np.pi * u), -1))


BENCHMARKS = {"branin": (branin, 2), "hartmann6": (hartmann6, 6), "rastrigin20": (rastrigin20, 20)}
SEEDS = jax.random.split(jax.random.key(1), 30)
# Settings that differ from the defaults here (docs/learners.md has the default-setting results):
# - BO maximises UCB with 128 candidates and 2 x 10 Adam steps instead of 512 and 4 x 20, a
#   quarter of the CPU time; at the defaults all three p-values are 1.5e-11 as well.
# - NIPES's paper sigma0 = 1.0 spans the whole box; pycma caps every coordinate's std at a third
#   of the bounds (maxstd_boundrange = 1/3), and that is the sigma0 NIPES is checked with. At
#   sigma0 = 1.0 it does not beat random search on Hartmann-6 and Rastrigin.
CHECKED = {
    "bo": {"num_candidates": 128, "num_starts": 2, "num_steps": 10},
    "nipes": {"sigma": 1 / 3},
    "revde": {},
}


@functools.cache
def best_fitness(name: str, benchmark: str) -> np.ndarray:
    """Best fitness of 30 runs of 300 evaluations (one jitted, vmapped call)."""
    objective, dims = BENCHMARKS[benchmark]
    overrides = CHECKED.get(name, {})
    go = jax.jit(jax.vmap(lambda k: learners.run(name, objective, dims, k, **overrides)))
    history, _, best = (np.asarray(a) for a in go(SEEDS))
    assert history.shape == (30, 300) and np.all(np.isfinite(history))
    np.testing.assert_array_equal(best, history.max(1))
    return best


@pytest.mark.parametrize("benchmark", list(BENCHMARKS))
@pytest.mark.parametrize("name", list(CHECKED))
def test_beats_random_search(name, benchmark):
    ours, floor = best_fitness(name, benchmark), best_fitness("random", benchmark)
    p = scipy.stats.mannwhitneyu(ours, floor, alternative="greater").pvalue
    print(
        f"{name} on {benchmark}: median best {np.median(ours):.4f} vs random "
        f"{np.median(floor):.4f}, Mann-Whitney p = {p:.1e}"
    )
    assert p < 0.01
