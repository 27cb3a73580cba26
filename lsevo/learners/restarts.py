"""Increasing-population (IPOP) restarts around a search such as CMA-ES.

The wrapper keeps the wrapped search's state, the current population and a window of the best
fitness of the latest generations. After each generation, ``record`` adds the generation's best
to the window, and ``maybe_restart``, where the search has stagnated, replaces it by a fresh one
(the caller's) with the population doubled. Stagnation, as NIPES defines it: the sample standard
deviation (ddof 1) of the population's fitness and that of the full window fall to a threshold
("both", the paper), or either of them or every genome coordinate's does ("any", the authors'
code).

References:
    [1] A. Auger and N. Hansen, "A Restart CMA Evolution Strategy With Increasing Population
        Size", IEEE CEC 2005 (IPOP-CMA-ES): the population doubles at every restart.
    [2] L. K. Le Goff et al., "Sample and time efficient policy learning with CMA-ES and Bayesian
        Optimisation", ALIFE 2020 (NIPES): the stagnation criteria; the authors' ``NIPES.cpp``
        (``IPOPCMAStrategy::stop``).
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple, get_args

import jax
import jax.numpy as jnp

Array = jax.Array

RestartRule = Literal["both", "any"]  # what must stall for a restart (NIPESConfig)
RULES: tuple[RestartRule, ...] = get_args(RestartRule)


class Params(NamedTuple):
    """The stagnation threshold: a float (a constant) or an array (traced)."""

    threshold: float | Array  # on the fitness stds (and genome stds under "any")


class State(NamedTuple):
    """The wrapped search and the restart bookkeeping."""

    inner: Any  # the wrapped search's state, replaced at every restart
    window: Array  # (window,) best fitness of the latest generations, newest last
    window_count: Array  # () int32 filled entries of window
    popsize: Array  # () int32 current population


def max_population(popsize: int, budget: int, restart: bool) -> int:
    """Largest batch IPOP can ever ask: population lambda_0 * 2^r, after >= one generation each.

    Args:
        popsize: the first population lambda_0.
        budget: evaluations in all.
        restart: whether restarts double the population at all.

    Returns:
        The largest population (a last one cut to the budget left counts as its rows).
    """
    if not restart:
        return popsize
    largest, spent, lam = 0, 0, popsize
    while spent < budget:
        largest = max(largest, min(lam, budget - spent))
        spent, lam = spent + lam, 2 * lam
    return largest


def init(inner: Any, popsize: Array, window: int, dtype: jnp.dtype) -> State:
    """The wrapper around a fresh ``inner`` search with population ``popsize``.

    Args:
        inner: the wrapped search's initial state.
        popsize: () int32, the population lambda_0.
        window: static number of generations whose best fitness must stall.
        dtype: float dtype of the fitness window.

    Returns:
        The state, with an empty window.
    """
    return State(
        inner=inner,
        window=jnp.zeros((window,), dtype),
        window_count=jnp.zeros((), jnp.int32),
        popsize=popsize,
    )


def _masked_std(values: Array, mask: Array, axis: int = 0) -> Array:
    """Sample standard deviation (ddof 1) of the masked entries along ``axis``."""
    count = jnp.sum(mask, axis)
    mean = jnp.sum(jnp.where(mask, values, 0.0), axis) / count
    dev = jnp.expand_dims(mean, axis) - values
    return jnp.sqrt(jnp.sum(jnp.where(mask, dev * dev, 0.0), axis) / (count - 1))


def record(state: State, fitness: Array, mask: Array) -> State:
    """The state with a generation's best fitness (of the ``mask`` rows) appended to the window."""
    size = state.window.shape[0]
    return state._replace(
        window=jnp.roll(state.window, -1).at[-1].set(jnp.max(jnp.where(mask, fitness, -jnp.inf))),
        window_count=jnp.minimum(state.window_count + 1, size),
    )


def stalled(
    state: State, x: Array, fitness: Array, mask: Array, params: Params, rule: RestartRule
) -> Array:
    """Whether the search has stagnated after the generation (``x``, ``fitness``).

    Args:
        state: the state with the generation recorded (``record``).
        x: (rows, d) the generation's genomes.
        fitness: (rows,) their fitness.
        mask: (rows,) bool, the population's rows.
        params: the threshold.
        rule: "both" or "any" (module docstring).

    Returns:
        () bool.
    """
    threshold = params.threshold
    full_window = state.window_count == state.window.shape[0]
    window = full_window & (jnp.std(state.window, ddof=1) <= threshold)
    population = _masked_std(fitness, mask) <= threshold
    if rule == "both":
        return window & population
    genome = jnp.all(_masked_std(x, mask[:, None]) <= threshold)
    return window | population | genome


def restart(state: State, inner: Any, max_popsize: int) -> State:
    """A restart: the fresh search ``inner``, an empty window and the population doubled.

    Args:
        state: the state before the restart.
        inner: the fresh search's state.
        max_popsize: static cap of the population (``max_population``).

    Returns:
        The restarted state ([1]: lambda <- 2 lambda).
    """
    return State(
        inner=inner,
        window=jnp.zeros_like(state.window),
        window_count=jnp.zeros_like(state.window_count),
        popsize=jnp.minimum(2 * state.popsize, max_popsize),
    )


def maybe_restart(
    state: State,
    fresh: Any,
    x: Array,
    fitness: Array,
    mask: Array,
    params: Params,
    rule: RestartRule,
    max_popsize: int,
) -> State:
    """The state restarted with ``fresh`` where the search has stagnated, else unchanged.

    Args:
        state: the state with the generation recorded (``record``) and its ``inner`` search
            updated by it.
        fresh: the search a restart would start (computed in any case; jnp.where selects).
        x: (rows, d) the generation's genomes.
        fitness: (rows,) their fitness.
        mask: (rows,) bool, the population's rows.
        params: the threshold.
        rule: "both" or "any".
        max_popsize: static cap of the population.

    Returns:
        The next state.
    """
    restarted = restart(state, fresh, max_popsize)
    stop = stalled(state, x, fitness, mask, params, rule)
    return jax.tree.map(lambda new, old: jnp.where(stop, new, old), restarted, state)
