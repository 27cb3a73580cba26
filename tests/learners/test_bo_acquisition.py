"""BO's acquisition maximiser against an independent optimiser of the same UCB surface.

The reference is textbook GP algebra in float64 numpy/scipy (not lsevo's incremental inverse
Cholesky factor), maximised by ``scipy.optimize.direct`` (DIRECT-L, the family limbo used) and
polished by L-BFGS-B from DIRECT's best point; in 2-D also by a dense grid. The GPs are fitted to
10, 50 and 250 points in d = 2, 6 and 20 of a smooth multimodal function.
"""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from lsevo.learners import bo

SIZES, DIMS, GPS = (10, 50, 250), (2, 6, 20), 3  # 27 GPs in all
CAPACITY = max(SIZES)  # one buffer size for every GP: one compile per dimension
CONFIG = bo.BOConfig()  # the paper's GP and UCB; lsevo's default maximiser


def objective(x: np.ndarray) -> np.ndarray:
    """A smooth multimodal function of [0, 1]^d with values of order 1."""
    d = x.shape[-1]
    phase = np.linspace(0.0, 2.0, d)
    return np.sum(np.sin(7.0 * x + phase) * np.cos(3.0 * x), -1) / np.sqrt(d)


def data(n: int, d: int, case: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``case``-th training set of ``n`` uniform points in d dimensions."""
    x = np.random.default_rng(1000 * d + 10 * n + case).uniform(size=(n, d))
    return x, objective(x)


def matern52(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Matern 5/2 kernel with the paper's variance and length scale (float64)."""
    r = np.sqrt(5.0) * scipy.spatial.distance.cdist(a, b) / CONFIG.length_scale
    return CONFIG.variance * (1.0 + r + r * r / 3.0) * np.exp(-r)


def reference_ucb(x: np.ndarray, y: np.ndarray):
    """UCB = mean + alpha * std of the GP posterior, prior mean = data mean (float64)."""
    factor = scipy.linalg.cho_factor(matern52(x, x) + CONFIG.noise * np.eye(len(x)))
    prior = y.mean()
    weights = scipy.linalg.cho_solve(factor, y - prior)

    def ucb(q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        k = matern52(q, x)
        var = CONFIG.variance - np.sum(k * scipy.linalg.cho_solve(factor, k.T).T, -1)
        return prior + k @ weights + CONFIG.alpha * np.sqrt(np.maximum(var, 1e-12))

    return ucb


def reference_maximum(ucb, d: int) -> float:
    """The highest UCB that DIRECT-L plus L-BFGS-B (and a dense grid in 2-D) find."""
    bounds = [(0.0, 1.0)] * d
    found = scipy.optimize.direct(
        lambda q: -ucb(q)[0], bounds, maxfun=400 * d, locally_biased=True, len_tol=1e-4
    )
    polished = scipy.optimize.minimize(lambda q: -ucb(q)[0], found.x, bounds=bounds)
    best = max(-found.fun, -polished.fun)
    if d == 2:
        axis = np.linspace(0.0, 1.0, 201)
        grid = np.stack(np.meshgrid(axis, axis), -1).reshape(-1, 2)
        best = max(best, float(np.max(ucb(grid))))
    return best


@functools.cache
def lsevo_maxima(d: int, num_steps: int) -> np.ndarray:
    """UCB (reference algebra) at lsevo's acquired point, per (size, case), for ``num_steps``."""
    config = bo.BOConfig(num_steps=num_steps)
    params, steps = bo.default_params(config), bo.kronecker_steps(d)

    @jax.jit
    def acquire(x: jax.Array, y: jax.Array, count: jax.Array, key: jax.Array) -> jax.Array:
        def add(i: int, gp: bo.GP) -> bo.GP:
            return bo.add_point(gp, x[i], y[i], params)

        gp = jax.lax.fori_loop(0, count, add, bo.empty_gp(CAPACITY, d, jnp.float32))
        return bo.acquire(key, gp, config, params, steps)

    values = np.zeros((len(SIZES), GPS))
    for (i, n), case in itertools.product(enumerate(SIZES), range(GPS)):
        x, y = data(n, d, case)
        pad = np.zeros((CAPACITY - n, d))
        xs, ys = np.concatenate([x, pad]), np.concatenate([y, np.zeros(CAPACITY - n)])
        point = acquire(jnp.asarray(xs, jnp.float32), jnp.asarray(ys, jnp.float32), n,
                        jax.random.key(case))  # fmt: skip
        assert np.all((np.asarray(point) >= 0) & (np.asarray(point) <= 1))
        values[i, case] = reference_ucb(x, y)(np.asarray(point, float))[0]
    return values


@functools.cache
def reference_maxima(d: int) -> np.ndarray:
    """The reference optimiser's best UCB per (size, case)."""
    return np.array(
        [[reference_maximum(reference_ucb(*data(n, d, case)), d) for case in range(GPS)]
         for n in SIZES]
    )  # fmt: skip


def test_maximiser_reaches_95_percent_of_direct():
    rows, ratios = [], []
    for d in DIMS:
        ratio = lsevo_maxima(d, CONFIG.num_steps) / reference_maxima(d)
        ratios.append(ratio)
        rows += [f"d={d} n={n}: {' '.join(f'{r:.3f}' for r in row)}" for n, row in
                 zip(SIZES, ratio, strict=True)]  # fmt: skip
    ratios = np.concatenate([r.ravel() for r in ratios])
    rate = np.mean(ratios >= 0.95)
    print("lsevo UCB / reference UCB\n" + "\n".join(rows) + f"\nrate >= 0.95: {rate:.0%}")
    assert rate >= 0.75 and ratios.min() >= 0.8


@pytest.mark.parametrize("d", DIMS)
def test_refinement_climbs_beyond_the_best_candidate(d):
    # Without refinement (num_steps=0) acquire returns its best candidate; refined, it must be
    # higher on most GPs. Removing the ascent, or reversing it (the best start then stays the
    # best of the pool), makes the two equal and fails this test.
    refined, unrefined = lsevo_maxima(d, CONFIG.num_steps), lsevo_maxima(d, 0)
    gain = refined / unrefined - 1.0
    print(f"d={d}: relative UCB gain of the refinement per GP: {np.round(gain, 4).tolist()}")
    assert np.all(gain >= -1e-4) and np.mean(gain > 1e-4) >= 0.75
