"""NIPES (Le Goff et al. 2020): CMA-ES with novelty and increasing-population restarts.

The composition of three pieces: full-covariance CMA-ES (``cmaes``: Hansen's default rates, no
active update) samples genotypes in R^d, a point is the genotype folded into [0, 1]^d by the
piecewise linear-quadratic box transform that libcmaes (the authors' code) and pycma use; CMA-ES
ranks a blend of fitness and the genome's novelty (``novelty``) whose novelty share falls by a
fixed decrement a generation; on stagnation the restart wrapper (``restarts``) restarts from the
best point so far with a doubled population. Populations live in a fixed ``max_batch`` of rows
(the largest population the budget can ever pay for) with a mask. An initial point x0 is the
first mean (otherwise a uniform random point); note that the paper's sigma of 1 spreads the
first population over the whole box around it.

References:
    L. K. Le Goff et al., "Sample and time efficient policy learning with CMA-ES and Bayesian
    Optimisation", ALIFE 2020; the authors' code, ci-group/revolve ``NIPES.cpp`` / ``NIPES.h``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from lsevo.learners import base, cmaes, novelty, restarts
from lsevo.runtime import checks

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class NIPESConfig(base.Config):
    """NIPES settings; defaults are the paper's table, the authors' code variants are options."""

    popsize: int = 10  # initial population lambda_0
    sigma: float = 1.0  # initial step size, in [0, 1]^d units (the code's genome range)
    restart: bool = True  # restart with a doubled population on stagnation
    restart_rule: restarts.RestartRule = (
        "both"  # "both" (paper): population std AND best-of-window std stall;
    )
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
        checks.integer("popsize", self.popsize, 2)
        checks.integer("stagnation_window", self.stagnation_window, 2)
        checks.integer("novelty_k", self.novelty_k)
        if self.restart_rule not in restarts.RULES:
            raise ValueError(
                f"restart_rule must be one of {restarts.RULES}, got {self.restart_rule!r}"
            )
        if min(self.sigma, self.fitness_scale) <= 0:
            raise ValueError("sigma and fitness_scale must be > 0")
        if not (0 <= self.novelty_ratio <= 1 and 0 <= self.archive_probability <= 1):
            raise ValueError("novelty_ratio and archive_probability must be in [0, 1]")

    def check(self, budget: int) -> None:
        """ValueError for a budget below the initial design."""
        base.check_budget(budget, self.popsize, "individuals of the first population")


class Params(NamedTuple):
    """NIPES's float hyperparameters (see ``lsevo.learners.base``): its pieces' and the blend's."""

    search: cmaes.Params  # sigma
    restarts: restarts.Params  # stagnation_threshold
    archive: novelty.Params  # archive_threshold, archive_probability
    fitness_scale: float | Array
    novelty_ratio: float | Array
    novelty_decrement: float | Array


class NIPESState(NamedTuple):
    """NIPES run state."""

    progress: base.Progress
    search: restarts.State  # the CMA-ES state (inner), its stagnation window and population
    archive: novelty.Archive  # (budget, d) genomes; (0, d) without novelty
    steps: Array  # (max_batch, d) pending (genotype - mean) / sigma
    novelty: Array  # (max_batch,) novelty of the pending rows


def default_params(config: NIPESConfig) -> Params:
    """The config's float settings as Params (Python floats: folded in as constants)."""
    return Params(
        search=cmaes.Params(config.sigma),
        restarts=restarts.Params(config.stagnation_threshold),
        archive=novelty.Params(config.archive_threshold, config.archive_probability),
        fitness_scale=config.fitness_scale,
        novelty_ratio=config.novelty_ratio,
        novelty_decrement=config.novelty_decrement,
    )


def blend(fitness: Array, scores: Array, mask: Array, generation: Array, params: Params) -> Array:
    """What CMA-ES ranks: (1 - s) fitness + s novelty, s = max(0, ratio - decrement * generation).

    A row without a value (fitness -inf, see ``base.clean``) ranks last whatever the share.

    Args:
        fitness: (rows,) scaled fitness.
        scores: (rows,) novelty of the rows.
        mask: (rows,) bool, the population's rows (the others score -inf).
        generation: () int32, generations since the last (re)start.
        params: novelty_ratio and novelty_decrement.

    Returns:
        (rows,) the ranked objective.
    """
    share = jnp.maximum(0.0, params.novelty_ratio - params.novelty_decrement * generation)
    valued = mask & jnp.isfinite(fitness)
    return jnp.where(valued, (1.0 - share) * fitness + share * scores, -jnp.inf)


def make(config: NIPESConfig, num_dims: int, budget: int) -> base.Strategy:
    """The NIPES strategy: one generation (population rows, capped by the budget) per ask.

    Args:
        config: the settings.
        num_dims: d.
        budget: evaluations in all.

    Returns:
        The strategy; its ``params`` are ``default_params(config)``.
    """
    config.check(budget)
    dtype = jnp.dtype(config.dtype)
    batch = restarts.max_population(config.popsize, budget, config.restart)
    with_novelty = config.novelty_ratio > 0
    capacity = budget if with_novelty else 0
    defaults = default_params(config)

    def init(key: Array, x0: Array | None = None, params: Params = defaults) -> NIPESState:
        start = base.start(x0, num_dims, dtype)
        mean = jnp.where(start.given, start.point, jax.random.uniform(key, (num_dims,), dtype))
        search = restarts.init(
            cmaes.init(mean, params.search),
            jnp.asarray(config.popsize, jnp.int32),
            config.stagnation_window,
            dtype,
        )
        return NIPESState(
            progress=base.new_progress(num_dims, batch, dtype),
            search=search,
            archive=novelty.empty(capacity, num_dims, dtype),
            steps=jnp.zeros((batch, num_dims), dtype),
            novelty=jnp.zeros((batch,), dtype),
        )

    def ask(
        key: Array, state: NIPESState, params: Params = defaults
    ) -> tuple[Array, Array, NIPESState]:
        sample_key, archive_key = jax.random.split(key)
        search = state.search.inner
        steps = cmaes.sample(sample_key, search, batch)
        x = cmaes.fold(search.mean + search.sigma * steps)  # eq. (40), then the box
        wanted = jnp.arange(batch) < state.search.popsize
        mask, progress = base.request(state.progress, wanted, budget)
        state = state._replace(progress=progress, steps=steps)
        if with_novelty:
            k = novelty.neighbours(config.novelty_k, state.search.popsize)
            scores = novelty.score(x, mask, state.archive, config.novelty_k, k)
            archive = novelty.grow(archive_key, state.archive, x, mask, scores, params.archive)
            state = state._replace(archive=archive, novelty=scores)
        return x, mask, state

    def generation(
        state: NIPESState, x: Array, fitness: Array, mask: Array, best: Array, params: Params
    ) -> NIPESState:
        search = state.search
        ranked = blend(fitness, state.novelty, mask, search.inner.generation, params)
        rate = cmaes.rates(num_dims, search.popsize, batch, dtype)
        search = search._replace(inner=cmaes.update(search.inner, state.steps, ranked, rate))
        search = restarts.record(search, fitness, mask)
        if config.restart:
            fresh = cmaes.init(best, params.search)
            search = restarts.maybe_restart(
                search, fresh, x, fitness, mask, params.restarts, config.restart_rule, batch
            )
        return state._replace(search=search)

    def tell(state: NIPESState, x: Array, fitness: Array, params: Params = defaults) -> NIPESState:
        progress, cleaned, mask = base.receive(state.progress, x, fitness)
        x = jnp.asarray(x, dtype)
        scaled = cleaned * params.fitness_scale
        updated = generation(state, x, scaled, mask, progress.best_x, params)
        complete = jnp.sum(mask) == state.search.popsize  # a cut-short one teaches nothing
        state = jax.tree.map(lambda new, old: jnp.where(complete, new, old), updated, state)
        return state._replace(progress=progress)

    ticks = -(-budget // config.popsize)
    return base.Strategy(init, ask, tell, batch, ticks, num_dims, budget, config, defaults)
