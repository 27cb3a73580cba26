"""Bayesian optimisation as the paper ran it (limbo): LHS start, Matern 5/2 GP, UCB acquisition.

The GP keeps a fixed (budget, d) buffer of observations and the inverse of the Cholesky factor
of its Gram matrix, grown one row per new point (O(budget^2)), so that asking is matrix
products only and 1,800 runs can share one GPU. The acquisition is maximised by quasi-random
candidates followed by a few projected Adam steps from the best of them (limbo used DIRECT).
An initial point x0 takes the place of the first Latin-hypercube point. A NaN or inf fitness is
observed as the worst fitness so far (``base.clean``); one that arrives before any finite fitness
has no value and is not observed at all.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import lax

from lsevo.learners import base
from lsevo.runtime import checks

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class BOConfig(base.Config):
    """BO settings; defaults are the paper's table (limbo's noise 0.001 is a variance)."""

    init_samples: int = 50  # Latin-hypercube points before the first GP step
    variance: float = 1.0  # Matern 5/2 kernel variance
    length_scale: float = 0.2  # Matern 5/2 length scale in [0, 1]^d units
    noise: float = 0.001  # observation-noise variance added to the Gram diagonal
    alpha: float = 3.0  # UCB = mean + alpha * std
    fitness_scale: float = 1.0  # fitness is multiplied by this before the GP sees it
    num_candidates: int = 512  # quasi-random points scored (limbo: 500 DIRECT calls)
    num_starts: int = 4  # best candidates refined by gradient ascent
    num_steps: int = 20  # Adam steps per refinement
    step_size: float = 0.01  # Adam learning rate in [0, 1]^d units

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("init_samples", "num_candidates", "num_starts"):
            checks.integer(name, getattr(self, name))
        checks.integer("num_steps", self.num_steps, 0)
        if self.num_starts > self.num_candidates:
            raise ValueError("num_starts must not exceed num_candidates")
        if min(self.variance, self.length_scale, self.noise, self.fitness_scale) <= 0:
            raise ValueError("variance, length_scale, noise and fitness_scale must be > 0")

    def check(self, budget: int) -> None:
        """ValueError for a budget below the initial design."""
        base.check_budget(budget, self.init_samples, "Latin-hypercube samples")


class Params(NamedTuple):
    """BO's float hyperparameters (see ``lsevo.learners.base``): floats or traced arrays."""

    variance: float | Array
    length_scale: float | Array
    noise: float | Array
    alpha: float | Array
    fitness_scale: float | Array
    step_size: float | Array


def default_params(config: BOConfig) -> Params:
    """The config's float settings as Params (Python floats: folded in as constants)."""
    return Params(
        config.variance,
        config.length_scale,
        config.noise,
        config.alpha,
        config.fitness_scale,
        config.step_size,
    )


class GP(NamedTuple):
    """Observations in a fixed buffer; rows >= count are unused (identity rows in inv_chol)."""

    x: Array  # (capacity, d)
    y: Array  # (capacity,) scaled fitness
    count: Array  # () int32
    inv_chol: Array  # (capacity, capacity) inverse of the Cholesky factor of K + noise I


class BOState(NamedTuple):
    """BO run state."""

    progress: base.Progress
    gp: GP
    start: base.Start  # the initial point, if any


def matern52(a: Array, b: Array, variance: float | Array, length_scale: float | Array) -> Array:
    """Matern 5/2 kernel matrix between rows of ``a`` and ``b`` (differentiable at r = 0).

    Args:
        a: (m, d) points.
        b: (n, d) points.
        variance: kernel variance.
        length_scale: length scale, in the points' units.

    Returns:
        (m, n) variance (1 + r + r^2 / 3) exp(-r), r = sqrt(5) |a_i - b_j| / length_scale.

    References:
        C. E. Rasmussen and C. K. I. Williams, "Gaussian Processes for Machine Learning", MIT
        Press 2006: eq. (4.17).
    """
    sq = jnp.sum(a * a, -1)[:, None] + jnp.sum(b * b, -1)[None, :] - 2.0 * a @ b.T
    positive = sq > 0
    dist = jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)
    r = math.sqrt(5.0) * dist / length_scale
    return variance * (1.0 + r + r * r / 3.0) * jnp.exp(-r)


def empty_gp(capacity: int, num_dims: int, dtype: jnp.dtype) -> GP:
    """A GP with no observations."""
    return GP(
        x=jnp.zeros((capacity, num_dims), dtype),
        y=jnp.zeros((capacity,), dtype),
        count=jnp.zeros((), jnp.int32),
        inv_chol=jnp.eye(capacity, dtype=dtype),
    )


def add_point(gp: GP, x: Array, y: Array, params: Params) -> GP:
    """Append one observation: the new row of the inverse Cholesky factor costs O(capacity^2).

    Args:
        gp: the GP so far (``count`` < capacity).
        x: (d,) the point.
        y: () its scaled fitness.
        params: the kernel's variance, length scale and noise.

    Returns:
        The GP with the observation as row ``count``.
    """
    valid = jnp.arange(gp.y.shape[0]) < gp.count
    k = jnp.where(valid, matern52(x[None], gp.x, params.variance, params.length_scale)[0], 0.0)
    proj = gp.inv_chol @ k  # L^-1 k: zero beyond count
    diag = jnp.sqrt(jnp.maximum(params.variance + params.noise - proj @ proj, params.noise))
    row = (-(proj @ gp.inv_chol) / diag).at[gp.count].set(1.0 / diag)
    return GP(
        x=gp.x.at[gp.count].set(x),
        y=gp.y.at[gp.count].set(y),
        count=gp.count + 1,
        inv_chol=gp.inv_chol.at[gp.count].set(row),
    )


def predictor(gp: GP, params: Params) -> Callable[[Array], tuple[Array, Array]]:
    """Posterior (mean, variance of the latent function) at query rows; prior mean = data mean.

    Args:
        gp: the observations.
        params: the kernel's variance and length scale (the noise is in ``gp.inv_chol``).

    Returns:
        ``predict(queries (q, d)) -> (mean (q,), variance (q,))``.

    References:
        Rasmussen and Williams (2006), eqs. (2.25)-(2.26) with a constant prior mean.
    """
    valid = jnp.arange(gp.y.shape[0]) < gp.count
    prior = jnp.sum(jnp.where(valid, gp.y, 0.0)) / jnp.maximum(gp.count, 1)
    weights = gp.inv_chol.T @ (gp.inv_chol @ jnp.where(valid, gp.y - prior, 0.0))  # K^-1 (y - m)

    def predict(queries: Array) -> tuple[Array, Array]:
        cross = jnp.where(valid, matern52(queries, gp.x, params.variance, params.length_scale), 0.0)
        proj = cross @ gp.inv_chol.T
        return prior + cross @ weights, jnp.maximum(params.variance - jnp.sum(proj * proj, -1), 0.0)

    return predict


def latin_hypercube(key: Array, num: int, num_dims: int, dtype: jnp.dtype) -> Array:
    """``num`` points with exactly one in each of ``num`` equal slices of every axis.

    Args:
        key: PRNG key.
        num: number of points (and of slices per axis).
        num_dims: d.
        dtype: float dtype of the points.

    Returns:
        (num, num_dims) points in [0, 1).
    """
    perm_key, jitter_key = jax.random.split(key)
    strata = jnp.argsort(jax.random.uniform(perm_key, (num, num_dims)), axis=0)
    return (strata + jax.random.uniform(jitter_key, (num, num_dims), dtype)) / num


def kronecker_steps(num_dims: int) -> np.ndarray:
    """Per-axis steps of the R_d low-discrepancy sequence (inverse powers of the d-golden ratio).

    References:
        M. Roberts, "The Unreasonable Effectiveness of Quasirandom Sequences" (2018), the R_d
        sequence: phi_d is the positive root of x^(d+1) = x + 1.
    """
    phi = 2.0
    for _ in range(64):
        phi = (1.0 + phi) ** (1.0 / (num_dims + 1))
    return phi ** -np.arange(1.0, num_dims + 1.0)


def acquire(key: Array, gp: GP, config: BOConfig, params: Params, steps: np.ndarray) -> Array:
    """The point of [0, 1]^d with the highest UCB found by candidates plus projected Adam.

    Args:
        key: PRNG key of the candidates' random shift.
        gp: the observations.
        config: the static counts (num_candidates, num_starts, num_steps).
        params: the kernel, ``alpha`` and Adam's ``step_size``.
        steps: ``kronecker_steps(d)``.

    Returns:
        (d,) the point.

    References:
        N. Srinivas et al., "Gaussian Process Optimization in the Bandit Setting", ICML 2010:
        UCB = mean + alpha * std (their beta^(1/2) = alpha); D. P. Kingma and J. Ba, "Adam",
        ICLR 2015.
    """
    predict = predictor(gp, params)

    def ucb(points: Array) -> Array:
        mean, var = predict(points)
        return mean + params.alpha * jnp.sqrt(jnp.maximum(var, 1e-12))

    dtype = gp.x.dtype
    index = jnp.arange(1, config.num_candidates + 1, dtype=dtype)[:, None]
    shift = jax.random.uniform(key, (1, steps.size), dtype)
    candidates = jnp.mod(shift + index * jnp.asarray(steps, dtype), 1.0)
    starts = candidates[lax.top_k(ucb(candidates), config.num_starts)[1]]

    optimiser = optax.adam(params.step_size)
    ascent = jax.grad(lambda points: -jnp.sum(ucb(points)))

    def climb(_: int, carry: tuple[Array, optax.OptState]) -> tuple[Array, optax.OptState]:
        points, opt_state = carry
        updates, opt_state = optimiser.update(ascent(points), opt_state)
        return jnp.clip(optax.apply_updates(points, updates), 0.0, 1.0), opt_state

    refined, _ = lax.fori_loop(0, config.num_steps, climb, (starts, optimiser.init(starts)))
    pool = jnp.concatenate([refined, starts])
    return pool[jnp.argmax(ucb(pool))]


def make(config: BOConfig, num_dims: int, budget: int) -> base.Strategy:
    """The BO strategy: one LHS batch of ``init_samples`` rows, then one UCB point per ask.

    Args:
        config: the settings.
        num_dims: d.
        budget: evaluations in all.

    Returns:
        The strategy; its ``params`` are ``default_params(config)``.
    """
    config.check(budget)
    dtype = jnp.dtype(config.dtype)
    batch = config.init_samples
    steps = kronecker_steps(num_dims)
    defaults = default_params(config)

    def init(key: Array, x0: Array | None = None, params: Params = defaults) -> BOState:
        del params  # the GP starts empty whatever the kernel
        del key  # BO's randomness is all in ask
        return BOState(
            base.new_progress(num_dims, batch, dtype),
            empty_gp(budget, num_dims, dtype),
            base.start(x0, num_dims, dtype),
        )

    def ask(key: Array, state: BOState, params: Params = defaults) -> tuple[Array, Array, BOState]:
        first = state.progress.used == 0  # not gp.count: rows without a value are not in the GP
        x = lax.cond(
            first,
            lambda: base.seed_row(latin_hypercube(key, batch, num_dims, dtype), state.start),
            lambda: (
                jnp.zeros((batch, num_dims), dtype)
                .at[0]
                .set(acquire(key, state.gp, config, params, steps))
            ),
        )
        mask, progress = base.request(state.progress, first | (jnp.arange(batch) == 0), budget)
        return x, mask, state._replace(progress=progress)

    def tell(state: BOState, x: Array, fitness: Array, params: Params = defaults) -> BOState:
        progress, cleaned, mask = base.receive(state.progress, x, fitness)
        x = jnp.asarray(x, dtype)
        observed = mask & jnp.isfinite(cleaned)  # a bad value before any finite one has none
        order = jnp.argsort(~observed, stable=True)  # observed rows first, in ask order
        scaled = cleaned * params.fitness_scale

        def append(i: Array, gp: GP) -> GP:
            return add_point(gp, x[order[i]], scaled[order[i]], params)

        gp = lax.fori_loop(0, jnp.sum(observed), append, state.gp)
        return state._replace(progress=progress, gp=gp)

    ticks = 1 + budget - batch
    return base.Strategy(init, ask, tell, batch, ticks, num_dims, budget, config, defaults)
