"""CMA-ES alone (lsevo.learners.cmaes) against independent truth: pycma's box transform, the
tutorial's default rates and one generation's update worked in float64 numpy from the tutorial's
equations, and convergence against pycma with no bound transform, novelty or restarts."""

import functools

import cma
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import lax

from lsevo.learners import cmaes
from tests.learners.test_statistical_checks import (
    CMA_BUDGET,
    CMA_DIMS,
    CMA_GAP,
    CMA_SEEDS,
    CMA_SIGMA,
    CMA_X0,
    ellipsoid,
    pycma_evaluations,
    sphere,
)

# --- the box transform -----------------------------------------------------------------------


def test_fold_matches_pycma_box_transform():
    with jax.enable_x64(True):
        g = np.linspace(-7.0, 8.0, 30001)
        ours = np.asarray(cmaes.fold(jnp.asarray(g), 0.05, 0.05))  # pycma's pads for [0, 1]
    np.testing.assert_allclose(ours, cma.BoundTransform([0, 1]).transform(g), atol=1e-12)


def test_fold_with_libcmaes_pads():
    fold = jax.jit(cmaes.fold)
    g = jnp.linspace(-5.0, 6.0, 2001)
    x = np.asarray(fold(g))
    assert np.all((x >= 0) & (x <= 1))
    inside = (g >= 0.05) & (g <= 0.9)
    np.testing.assert_allclose(x[inside], g[inside], atol=1e-6)
    np.testing.assert_allclose(fold(g + 2.3), x, atol=2e-5)  # period 2 (1 + 0.05 + 0.1)
    np.testing.assert_allclose(fold(jnp.array([0.0, 1.0, -0.05, 1.1])), [0.0125, 0.975, 0, 1])


# --- default rates ---------------------------------------------------------------------------


def test_rates_match_hansen_defaults_for_lambda_10_in_10d():
    rate = cmaes.rates(10, jnp.asarray(10), 16, jnp.float32)
    raw = np.log(5.5) - np.log(np.arange(1, 6))
    weights = raw / raw.sum()
    np.testing.assert_allclose(rate.weights[:5], weights, rtol=1e-6)
    assert np.all(np.asarray(rate.weights[5:]) == 0)
    mueff = 1 / np.sum(weights**2)
    assert float(rate.mueff) == pytest.approx(mueff, rel=1e-5)
    assert float(rate.c1) == pytest.approx(2 / (11.3**2 + mueff), rel=1e-5)


def tutorial_rates(n: int, lam: int) -> dict[str, float]:
    """Table 1 of Hansen's tutorial (positive weights only), float64."""
    mu = lam // 2
    raw = np.log((lam + 1) / 2) - np.log(np.arange(1, mu + 1))
    w = raw / raw.sum()
    mueff = 1 / np.sum(w**2)
    cs = (mueff + 2) / (n + mueff + 5)
    c1 = 2 / ((n + 1.3) ** 2 + mueff)
    return {
        "weights": np.concatenate([w, np.zeros(lam - mu)]),
        "mueff": mueff,
        "cs": cs,
        "ds": 1 + 2 * max(0.0, np.sqrt((mueff - 1) / (n + 1)) - 1) + cs,
        "cc": (4 + mueff / n) / (n + 4 + 2 * mueff / n),
        "c1": c1,
        "cmu": min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + 2 * mueff / 2)),
    }


@pytest.mark.parametrize(("n", "lam"), [(3, 6), (10, 10), (30, 160), (2, 1000)])
def test_all_rates_match_the_tutorials_table(n, lam):
    with jax.enable_x64(True):
        rate = cmaes.rates(n, jnp.asarray(lam), lam + 3, jnp.float64)
    expected = tutorial_rates(n, lam)
    np.testing.assert_allclose(rate.weights[:lam], expected.pop("weights"), rtol=1e-12)
    assert np.all(np.asarray(rate.weights[lam:]) == 0)
    for name, value in expected.items():
        assert float(getattr(rate, name)) == pytest.approx(value, rel=1e-12), name


# --- one generation by hand ------------------------------------------------------------------


def tutorial_update(state: dict, steps: np.ndarray, scores: np.ndarray, rate: dict) -> dict:
    """One generation of the tutorial's eqs. (41)-(47), passive weights, in float64 numpy."""
    n = len(state["mean"])
    order = np.argsort(-scores, kind="stable")
    y = steps[order][: len(rate["weights"])]
    yw = rate["weights"] @ y  # (41)
    mean = state["mean"] + state["sigma"] * yw  # (42)
    eigval, eigvec = np.linalg.eigh(state["cov"])
    c_inv_sqrt = eigvec @ np.diag(eigval**-0.5) @ eigvec.T
    cs, mueff = rate["cs"], rate["mueff"]
    ps = (1 - cs) * state["ps"] + np.sqrt(cs * (2 - cs) * mueff) * c_inv_sqrt @ yw  # (43)
    chi = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n**2))
    sigma = state["sigma"] * np.exp(cs / rate["ds"] * (np.linalg.norm(ps) / chi - 1))  # (44)
    g = state["generation"] + 1
    hsig = np.linalg.norm(ps) / np.sqrt(1 - (1 - cs) ** (2 * g)) < (1.4 + 2 / (n + 1)) * chi
    cc, c1, cmu = rate["cc"], rate["c1"], rate["cmu"]
    pc = (1 - cc) * state["pc"] + hsig * np.sqrt(cc * (2 - cc) * mueff) * yw  # (45)
    delta = (1 - hsig) * cc * (2 - cc)
    rank_mu = sum(w * np.outer(v, v) for w, v in zip(rate["weights"], y, strict=True))
    cov = (1 + c1 * delta - c1 - cmu * rate["weights"].sum()) * state["cov"]  # (47)
    cov = cov + c1 * np.outer(pc, pc) + cmu * rank_mu
    return {"mean": mean, "sigma": sigma, "cov": cov, "ps": ps, "pc": pc, "hsig": hsig}


@pytest.mark.parametrize("long_path", [False, True], ids=["h_sigma=1", "h_sigma=0"])
def test_one_generation_matches_the_tutorial_worked_in_numpy(long_path):
    n, lam, size = 4, 6, 8  # two rows beyond the population, scored -inf
    rng = np.random.default_rng(3)
    root = rng.normal(size=(n, n))
    cov = root @ root.T + n * np.eye(n)
    ps = rng.normal(size=n) * (40.0 if long_path else 0.3)
    state = {"mean": rng.normal(size=n), "sigma": 0.7, "cov": cov, "ps": ps,
             "pc": rng.normal(size=n) * 0.3, "generation": 3}  # fmt: skip
    steps = rng.normal(size=(size, n)) @ np.linalg.cholesky(cov).T
    scores = np.concatenate([rng.normal(size=lam), [-np.inf, -np.inf]])
    expected = tutorial_update(state, steps, scores, tutorial_rates(n, lam))
    assert bool(expected["hsig"]) is not long_path
    with jax.enable_x64(True):
        eigval, eigvec = np.linalg.eigh(cov)
        ours = cmaes.State(
            mean=jnp.asarray(state["mean"]), sigma=jnp.asarray(state["sigma"]),
            cov=jnp.asarray(cov), axes=jnp.asarray(eigvec), scales=jnp.asarray(np.sqrt(eigval)),
            path_sigma=jnp.asarray(ps), path_c=jnp.asarray(state["pc"]),
            generation=jnp.asarray(state["generation"], jnp.int32),
        )  # fmt: skip
        rate = cmaes.rates(n, jnp.asarray(lam), size, jnp.float64)
        new = cmaes.update(ours, jnp.asarray(steps), jnp.asarray(scores), rate)
    for ours_name, name in [("mean", "mean"), ("sigma", "sigma"), ("cov", "cov"),
                            ("path_sigma", "ps"), ("path_c", "pc")]:  # fmt: skip
        np.testing.assert_allclose(getattr(new, ours_name), expected[name], rtol=1e-10, atol=1e-12)
    rebuilt = np.asarray(new.axes) @ np.diag(np.asarray(new.scales) ** 2) @ np.asarray(new.axes).T
    np.testing.assert_allclose(rebuilt, expected["cov"], rtol=1e-10, atol=1e-12)
    assert int(new.generation) == 4


def test_init_and_sample_follow_eqs_38_to_40():
    with jax.enable_x64(True):
        state = cmaes.init(jnp.array([0.1, -0.2, 0.3]), cmaes.Params(0.5))
        assert float(state.sigma) == 0.5 and int(state.generation) == 0
        np.testing.assert_array_equal(state.cov, np.eye(3))
        cov = np.array([[2.0, 0.6, 0.0], [0.6, 1.0, 0.3], [0.0, 0.3, 0.5]])
        eigval, eigvec = np.linalg.eigh(cov)
        state = state._replace(axes=jnp.asarray(eigvec), scales=jnp.asarray(np.sqrt(eigval)))
        steps = np.asarray(cmaes.sample(jax.random.key(0), state, 200_000))
    assert steps.shape == (200_000, 3)
    np.testing.assert_allclose(np.cov(steps.T), cov, atol=0.02)  # y ~ N(0, C)


# --- convergence against pycma ---------------------------------------------------------------
# The setting of test_statistical_checks.py (10-D, starts CMA_X0, sigma0 0.05 in x, population 10,
# f(4 x - 2) to a gap of 1e-8), here with CMA-ES alone: no bound transform at all.


@functools.cache
def cmaes_evaluations() -> dict[str, np.ndarray]:
    """Evaluations the bare CMA-ES needs to the gap, per function and seed (float64)."""
    functions = (sphere, ellipsoid)
    with jax.enable_x64(True):
        rate = cmaes.rates(CMA_DIMS, jnp.asarray(10), 10, jnp.float64)

        def one(key: jax.Array, x0: jax.Array, which: jax.Array) -> jax.Array:
            def generation(carry, key):
                state, used, hit = carry
                steps = cmaes.sample(key, state, 10)
                f = lax.switch(which, functions, 4.0 * (state.mean + state.sigma * steps) - 2.0)
                first = used + jnp.argmax(f <= CMA_GAP) + 1
                hit = jnp.where((hit == 0) & jnp.any(f <= CMA_GAP), first, hit)
                return (cmaes.update(state, steps, -f, rate), used + 10, hit), None

            start = (cmaes.init(x0, cmaes.Params(CMA_SIGMA)), 0, 0)
            keys = jax.random.split(key, CMA_BUDGET // 10)
            hit = lax.scan(generation, start, keys)[0][2]
            return jnp.where(hit > 0, hit, CMA_BUDGET + 1)

        keys = jax.random.split(jax.random.key(0), CMA_SEEDS)
        go = jax.jit(jax.vmap(jax.vmap(one, (0, 0, None)), (None, None, 0)))
        evals = np.asarray(go(keys, jnp.asarray(CMA_X0), jnp.arange(len(functions))))
    return {f.__name__: e for f, e in zip(functions, evals, strict=True)}


@pytest.mark.parametrize("function", ["sphere", "ellipsoid"])
def test_bare_cmaes_converges_like_pycma(function):
    ours = np.median(cmaes_evaluations()[function])
    theirs = np.median(pycma_evaluations(function, False))
    print(f"{function}: median evaluations to 1e-8, cmaes {ours:.0f}, pycma passive {theirs:.0f}")
    assert ours <= CMA_BUDGET and 0.5 <= ours / theirs <= 2.0
