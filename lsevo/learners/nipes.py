"""NIPES (Le Goff et al. 2020): CMA-ES with novelty and increasing-population restarts.

Full-covariance CMA-ES (Hansen's default rates, no active update) samples genotypes in R^d;
a point is the genotype folded into [0, 1]^d by the piecewise linear-quadratic box transform
that libcmaes (the authors' code) and pycma use. CMA-ES ranks a blend of fitness and the
genome's novelty whose novelty share falls by a fixed decrement a generation; on stagnation it
restarts from the best point so far with a doubled population. Populations live in a fixed
``max_batch`` of rows (the largest population the budget can ever pay for) with a mask.
An initial point x0 is the first mean (otherwise a uniform random point); note that the
paper's sigma of 1 spreads the first population over the whole box around it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from lsevo.learners import base

Array = jax.Array

RESTART_RULES = ("both", "any")


@dataclasses.dataclass(frozen=True)
class NIPESConfig(base.Config):
    """NIPES settings; defaults are the paper's table, the authors' code variants are options."""

    popsize: int = 10  # initial population lambda_0
    sigma: float = 1.0  # initial step size, in [0, 1]^d units (the code's genome range)
    restart: bool = True  # restart with a doubled population on stagnation
    restart_rule: str = "both"  # "both" (paper): population std AND best-of-window std stall;
    # "any" (authors' code): either of them, or every genome coordinate's std, stalls
    stagnation_threshold: float = 0.05  # on fitness * fitness_scale (the code saw m/s)
    stagnation_window: int = 5  # generations whose best fitness must stall
    fitness_scale: float = 1.0  # fitness unit conversion for the thresholds and the blend
    novelty_ratio: float = 1.0  # initial novelty share of the ranked objective; 0 = no novelty
    novelty_decrement: float = 0.05  # per generation since the last (re)start
    novelty_k: int = 15  # nearest neighbours (the code used lambda // 2 when k >= lambda)
    archive_threshold: float = 0.9  # novelty above which a genome joins the archive
    archive_probability: float = 0.4  # chance that any other evaluated genome joins it

    def __post_init__(self) -> None:
        super().__post_init__()
        base.check_size(self.popsize, "popsize", 2)
        base.check_size(self.stagnation_window, "stagnation_window", 2)
        base.check_size(self.novelty_k, "novelty_k")
        if self.restart_rule not in RESTART_RULES:
            raise ValueError(
                f"restart_rule must be one of {RESTART_RULES}, got {self.restart_rule!r}"
            )
        if min(self.sigma, self.fitness_scale) <= 0:
            raise ValueError("sigma and fitness_scale must be > 0")
        if not (0 <= self.novelty_ratio <= 1 and 0 <= self.archive_probability <= 1):
            raise ValueError("novelty_ratio and archive_probability must be in [0, 1]")


class Search(NamedTuple):
    """The CMA-ES search distribution and its stagnation record, reset at every restart."""

    mean: Array  # (d,) genotype mean
    sigma: Array  # () step size
    cov: Array  # (d, d) covariance C
    axes: Array  # (d, d) eigenvectors of C (columns)
    scales: Array  # (d,) square roots of the eigenvalues of C
    path_sigma: Array  # (d,) conjugate evolution path
    path_c: Array  # (d,) evolution path
    generation: Array  # () int32 generations since the (re)start
    window: Array  # (stagnation_window,) best fitness of the latest generations, newest last
    window_count: Array  # () int32 filled entries of window


class NIPESState(NamedTuple):
    """NIPES run state."""

    progress: base.Progress
    search: Search
    popsize: Array  # () int32 current population
    archive: Array  # (budget, d) novelty archive of genomes (0 rows without novelty)
    archive_count: Array  # () int32
    steps: Array  # (max_batch, d) pending (genotype - mean) / sigma
    novelty: Array  # (max_batch,) novelty of the pending rows


class Rates(NamedTuple):
    """CMA-ES recombination weights and learning rates for a population of lambda."""

    weights: Array
    mueff: Array
    cs: Array
    ds: Array
    cc: Array
    c1: Array
    cmu: Array


def fold(genotype: Array, low_pad: float = 0.05, high_pad: float = 0.1) -> Array:
    """Genotype -> [0, 1] by the piecewise linear-quadratic box transform (periodic beyond).

    Identity on [low_pad, 1 - high_pad], quadratic within the pads of each bound. The default
    pads, (1 + |bound|) / 20, are libcmaes' pwqBoundStrategy that the authors' code used;
    pycma's BoundTransform uses max(1, |bound|) / 20, i.e. 0.05 for both.
    """
    low, width = -low_pad, 1.0 + low_pad + high_pad
    t = jnp.mod(genotype - low, 2.0 * width)
    g = low + jnp.where(t > width, 2.0 * width - t, t)  # reflected into [-low_pad, 1 + high_pad]
    g = jnp.where(g < low_pad, (g + low_pad) ** 2 / (4.0 * low_pad), g)
    return jnp.where(g > 1.0 - high_pad, 1.0 - (g - 1.0 - high_pad) ** 2 / (4.0 * high_pad), g)


def max_population(popsize: int, budget: int, restart: bool) -> int:
    """Largest batch NIPES can ever ask: population lambda_0 * 2^r, after >= one generation each."""
    if not restart:
        return popsize
    largest, spent, lam = 0, 0, popsize
    while spent < budget:
        largest = max(largest, min(lam, budget - spent))
        spent, lam = spent + lam, 2 * lam
    return largest


def rates(num_dims: int, popsize: Array, size: int, dtype: jnp.dtype) -> Rates:
    """Hansen's default CMA-ES weights and rates for a (traced) population size."""
    n = float(num_dims)
    lam = popsize.astype(dtype)
    rank = jnp.arange(size)
    raw = jnp.where(rank < popsize // 2, jnp.log((lam + 1.0) / 2.0) - jnp.log(rank + 1.0), 0.0)
    weights = (raw / jnp.sum(raw)).astype(dtype)
    mueff = 1.0 / jnp.sum(weights**2)
    cs = (mueff + 2.0) / (n + mueff + 5.0)
    ds = 1.0 + 2.0 * jnp.maximum(0.0, jnp.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) + cs
    cc = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
    c1 = 2.0 / ((n + 1.3) ** 2 + mueff)
    cmu = jnp.minimum(1.0 - c1, 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) ** 2 + mueff))
    return Rates(weights, mueff, cs, ds, cc, c1, cmu)


def new_search(mean: Array, config: NIPESConfig) -> Search:
    """A fresh search distribution around ``mean`` (start and restarts)."""
    num_dims, dtype = mean.shape[0], mean.dtype
    eye = jnp.eye(num_dims, dtype=dtype)
    zeros = jnp.zeros((num_dims,), dtype)
    return Search(
        mean=mean,
        sigma=jnp.asarray(config.sigma, dtype),
        cov=eye,
        axes=eye,
        scales=jnp.ones((num_dims,), dtype),
        path_sigma=zeros,
        path_c=zeros,
        generation=jnp.zeros((), jnp.int32),
        window=jnp.zeros((config.stagnation_window,), dtype),
        window_count=jnp.zeros((), jnp.int32),
    )


def novelty(
    x: Array, mask: Array, archive: Array, archive_count: Array, k_max: int, k: Array
) -> Array:
    """Each row's mean distance to its ``k`` nearest other real rows and archive entries.

    ``k`` is traced and at most the static ``k_max``; rows with fewer neighbours use them all.
    """
    pool = jnp.concatenate([x, archive])
    valid = jnp.concatenate([mask, jnp.arange(archive.shape[0]) < archive_count])
    sq = jnp.sum(x * x, -1)[:, None] + jnp.sum(pool * pool, -1)[None, :] - 2.0 * x @ pool.T
    others = valid[None, :] & ~jnp.eye(x.shape[0], pool.shape[0], dtype=bool)
    dist = jnp.where(others, jnp.sqrt(jnp.maximum(sq, 0.0)), jnp.inf)
    nearest = -lax.top_k(-dist, min(k_max, pool.shape[0]))[0]  # ascending
    use = (jnp.arange(nearest.shape[1]) < k) & jnp.isfinite(nearest)
    return jnp.sum(jnp.where(use, nearest, 0.0), -1) / jnp.maximum(jnp.sum(use, -1), 1)


def masked_std(values: Array, mask: Array, axis: int = 0) -> Array:
    """Sample standard deviation (ddof 1) of the masked entries along ``axis``."""
    count = jnp.sum(mask, axis)
    mean = jnp.sum(jnp.where(mask, values, 0.0), axis) / count
    dev = jnp.expand_dims(mean, axis) - values
    return jnp.sqrt(jnp.sum(jnp.where(mask, dev * dev, 0.0), axis) / (count - 1))


def adapt(search: Search, steps: Array, order: Array, rate: Rates) -> Search:
    """One CMA-ES update of mean, paths, covariance and step size from ranked steps."""
    n = search.mean.shape[0]
    chi = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))
    ranked = steps[order]
    step = rate.weights @ ranked
    whitened = search.axes @ ((search.axes.T @ step) / search.scales)
    path_sigma = (1.0 - rate.cs) * search.path_sigma + jnp.sqrt(
        rate.cs * (2.0 - rate.cs) * rate.mueff
    ) * whitened
    norm = jnp.linalg.norm(path_sigma)
    decay = 1.0 - (1.0 - rate.cs) ** (2.0 * (search.generation + 1.0))
    hsig = (norm / jnp.sqrt(decay) < (1.4 + 2.0 / (n + 1.0)) * chi).astype(step.dtype)
    path_c = (1.0 - rate.cc) * search.path_c + hsig * jnp.sqrt(
        rate.cc * (2.0 - rate.cc) * rate.mueff
    ) * step
    rank_mu = (ranked * rate.weights[:, None]).T @ ranked
    keep = 1.0 - rate.c1 - rate.cmu + (1.0 - hsig) * rate.c1 * rate.cc * (2.0 - rate.cc)
    cov = keep * search.cov + rate.c1 * jnp.outer(path_c, path_c) + rate.cmu * rank_mu
    cov = (cov + cov.T) / 2.0
    eigvals, axes = jnp.linalg.eigh(cov)
    floor = jnp.finfo(cov.dtype).eps * jnp.max(eigvals)
    return search._replace(
        mean=search.mean + search.sigma * step,
        sigma=search.sigma * jnp.exp(rate.cs / rate.ds * (norm / chi - 1.0)),
        cov=cov,
        axes=axes,
        scales=jnp.sqrt(jnp.maximum(eigvals, floor)),
        path_sigma=path_sigma,
        path_c=path_c,
        generation=search.generation + 1,
    )


def make(config: NIPESConfig, num_dims: int, budget: int) -> base.Strategy:
    """The NIPES strategy: one generation (population rows, capped by the budget) per ask."""
    base.check_budget(budget, config.popsize, "individuals of the first population")
    dtype = jnp.dtype(config.dtype)
    batch = max_population(config.popsize, budget, config.restart)
    with_novelty = config.novelty_ratio > 0
    capacity = budget if with_novelty else 0
    threshold = config.stagnation_threshold

    def init(key: Array, x0: Array | None = None) -> NIPESState:
        start = base.start(x0, num_dims, dtype)
        mean = jnp.where(start.given, start.point, jax.random.uniform(key, (num_dims,), dtype))
        return NIPESState(
            progress=base.new_progress(num_dims, batch, dtype),
            search=new_search(mean, config),
            popsize=jnp.asarray(config.popsize, jnp.int32),
            archive=jnp.zeros((capacity, num_dims), dtype),
            archive_count=jnp.zeros((), jnp.int32),
            steps=jnp.zeros((batch, num_dims), dtype),
            novelty=jnp.zeros((batch,), dtype),
        )

    def with_archive(key: Array, state: NIPESState, x: Array, mask: Array) -> NIPESState:
        k = jnp.where(config.novelty_k >= state.popsize, state.popsize // 2, config.novelty_k)
        nov = novelty(x, mask, state.archive, state.archive_count, config.novelty_k, k)
        luck = jax.random.uniform(key, (batch,)) < config.archive_probability
        add = mask & ((nov > config.archive_threshold) | luck)
        slot = jnp.where(add, state.archive_count + jnp.cumsum(add) - 1, capacity)
        return state._replace(
            archive=state.archive.at[slot].set(x, mode="drop"),
            archive_count=jnp.minimum(state.archive_count + jnp.sum(add), capacity),
            novelty=nov,
        )

    def ask(key: Array, state: NIPESState) -> tuple[Array, Array, NIPESState]:
        sample_key, archive_key = jax.random.split(key)
        search = state.search
        z = jax.random.normal(sample_key, (batch, num_dims), dtype)
        steps = (z * search.scales) @ search.axes.T
        x = fold(search.mean + search.sigma * steps)
        wanted = jnp.arange(batch) < state.popsize
        mask, progress = base.request(state.progress, wanted, budget)
        state = state._replace(progress=progress, steps=steps)
        if with_novelty:
            state = with_archive(archive_key, state, x, mask)
        return x, mask, state

    def stalled(search: Search, x: Array, fitness: Array, mask: Array) -> Array:
        full_window = search.window_count == config.stagnation_window
        window = full_window & (jnp.std(search.window, ddof=1) <= threshold)
        population = masked_std(fitness, mask) <= threshold
        if config.restart_rule == "both":
            return window & population
        genome = jnp.all(masked_std(x, mask[:, None]) <= threshold)
        return window | population | genome

    def generation(
        state: NIPESState, x: Array, fitness: Array, mask: Array, best: Array
    ) -> NIPESState:
        search = state.search
        share = jnp.maximum(
            0.0, config.novelty_ratio - config.novelty_decrement * search.generation
        )
        ranked = jnp.where(mask, (1.0 - share) * fitness + share * state.novelty, -jnp.inf)
        search = adapt(
            search, state.steps, jnp.argsort(-ranked), rates(num_dims, state.popsize, batch, dtype)
        )
        best_now = jnp.max(jnp.where(mask, fitness, -jnp.inf))
        search = search._replace(
            window=jnp.roll(search.window, -1).at[-1].set(best_now),
            window_count=jnp.minimum(search.window_count + 1, config.stagnation_window),
        )
        state = state._replace(search=search)
        if not config.restart:
            return state
        restarted = state._replace(
            search=new_search(best, config), popsize=jnp.minimum(2 * state.popsize, batch)
        )
        stop = stalled(search, x, fitness, mask)
        return jax.tree.map(lambda new, old: jnp.where(stop, new, old), restarted, state)

    def tell(state: NIPESState, x: Array, fitness: Array) -> NIPESState:
        progress, cleaned, mask = base.receive(state.progress, x, fitness)
        x = jnp.asarray(x, dtype)
        updated = generation(state, x, cleaned * config.fitness_scale, mask, progress.best_x)
        complete = jnp.sum(mask) == state.popsize  # one cut short by the budget teaches nothing
        state = jax.tree.map(lambda new, old: jnp.where(complete, new, old), updated, state)
        return state._replace(progress=progress)

    ticks = -(-budget // config.popsize)
    return base.Strategy(init, ask, tell, batch, ticks, num_dims, budget, config)
