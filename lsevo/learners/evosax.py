"""Any evosax strategy as an lsevo learner (the `evosax` extra: ``pip install "lsevo[evosax]"``).

evosax (Lange 2022, github.com/RobertTLange/evosax, 0.3) holds 30+ evolution strategies and
genetic algorithms with the ask/tell pattern of ``lsevo.learners.base``: this adapter runs any of
them (``algorithm``, a name of ``evosax.algorithms.algorithms``) over [0, 1]^d, budget-masked
like every learner. evosax searches R^d and minimises: the adapter evaluates the points
``cmaes.fold(z)`` of its genotypes z (libcmaes' box transform, as NIPES does, the identity on
[0.05, 0.9]) and tells it the negated, cleaned fitness (``base.receive``). Every ask is one
generation of ``population_size`` rows; the last one is cut to the budget left.

Distribution-based algorithms (CMA-ES, SNES, Open-ES, ...) start at a mean: the initial point
x0 if given, else a uniform random point. Population-based ones (differential evolution, PSO,
GAs, ...) start from an evaluated population: the first ask is ``population_size`` uniform
random points (x0 in row 0), told to evosax's ``init``. The strategy's ``params`` are the
algorithm's own evosax ``Params`` (its defaults, ``std_init`` replaced when set).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from lsevo.learners import base, cmaes
from lsevo.runtime import checks

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class EvosaxConfig(base.Config):
    """Settings of the evosax adapter; the algorithm's own settings are evosax's defaults."""

    algorithm: str = "CMA_ES"  # a name of evosax.algorithms.algorithms (e.g. "SNES", "PSO")
    population_size: int = 16  # rows of every ask (one generation)
    std_init: float | None = None  # initial step size in [0, 1]^d units; None: evosax's default

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.integer("population_size", self.population_size, 2)
        if self.std_init is not None and not self.std_init > 0:
            raise ValueError(f"std_init must be > 0, got {self.std_init!r}")

    def check(self, budget: int) -> None:
        """ValueError where evosax is missing, the algorithm unknown or `std_init` not one of
        its settings (judged on a one-dimensional instance)."""
        _algorithm(self, 1)


class EvosaxState(NamedTuple):
    """The adapter's state around evosax's own."""

    progress: base.Progress
    inner: Any  # the evosax algorithm's state
    genotypes: Array  # (population_size, d) the last ask's genotypes, in evosax's space
    tell_key: Array  # the key data (uint32) of the PRNG key the next tell hands to evosax
    started: Array  # () bool: evosax's state is initialised (population-based: after a tell)
    start: base.Start  # the initial point, if any


def algorithms() -> dict[str, type]:
    """evosax's algorithms by name; ValueError naming the extra when evosax is not installed."""
    try:
        from evosax.algorithms import algorithms as found
    except ImportError as e:
        raise ValueError(
            f"the evosax learner needs evosax ({e}): pip install 'lsevo[evosax]'"
        ) from None
    return found


def finite_loss(cleaned: Array) -> Array:
    """evosax's loss (it minimises) for a batch of cleaned fitness, every value finite.

    A bad value left as -inf fitness (nothing finite told before it) would reach evosax as an
    infinite loss, and its mean and variance updates turn that into NaN for good. It stands
    one unit past the batch's worst finite loss instead (0 where no row is finite, a batch
    that says nothing): still the worst of the batch, and finite.
    """
    loss = -cleaned
    finite = jnp.isfinite(loss)
    worst = jnp.max(jnp.where(finite, loss, -jnp.inf))
    stand_in = jnp.where(jnp.any(finite), worst + 1.0, 0.0)
    return jnp.where(finite, loss, stand_in)


def _algorithm(config: EvosaxConfig, num_dims: int) -> tuple[Any, Any]:
    """(evosax's algorithm object for d = num_dims, its default params with `std_init` set);
    ValueError where evosax is missing, the algorithm unknown or `std_init` not its own."""
    known = algorithms()
    if config.algorithm not in known:
        raise ValueError(f"unknown evosax algorithm {config.algorithm!r}; valid: {sorted(known)}")
    dtype = jnp.dtype(config.dtype)
    solution = jnp.zeros((num_dims,), dtype)
    es = known[config.algorithm](population_size=config.population_size, solution=solution)
    defaults = es.default_params
    if config.std_init is not None:
        if not hasattr(defaults, "std_init"):
            raise ValueError(f"evosax's {config.algorithm} has no std_init to set")
        defaults = defaults.replace(std_init=jnp.asarray(config.std_init, dtype))
    return es, defaults


def make(config: EvosaxConfig, num_dims: int, budget: int) -> base.Strategy:
    """The evosax algorithm ``config.algorithm`` as a strategy over [0, 1]^d.

    Args:
        config: the settings.
        num_dims: d.
        budget: evaluations in all.

    Returns:
        The strategy; its ``params`` are the algorithm's evosax ``Params``.

    Raises:
        ValueError: evosax is missing, the algorithm is unknown, or ``std_init`` is set for an
            algorithm that has none.
    """
    from evosax.algorithms.population_based.base import PopulationBasedAlgorithm

    config.check(budget)
    dtype = jnp.dtype(config.dtype)
    size = config.population_size
    es, defaults = _algorithm(config, num_dims)
    population_based = isinstance(es, PopulationBasedAlgorithm)

    def init(key: Array, x0: Array | None = None, params: Any = defaults) -> EvosaxState:
        mean_key, init_key, tell_key = jax.random.split(key, 3)
        start = base.start(x0, num_dims, dtype)
        if population_based:  # the state's shape; the first tell initialises it for real
            blank = jnp.zeros((size, num_dims), dtype)
            inner = es.init(init_key, blank, jnp.zeros((size,), dtype), params)
        else:
            random = jax.random.uniform(mean_key, (num_dims,), dtype)
            inner = es.init(init_key, jnp.where(start.given, start.point, random), params)
        return EvosaxState(
            progress=base.new_progress(num_dims, size, dtype),
            inner=inner,
            genotypes=jnp.zeros((size, num_dims), dtype),
            tell_key=jax.random.key_data(tell_key),
            started=jnp.asarray(not population_based),
            start=start,
        )

    def ask(key: Array, state: EvosaxState, params: Any = defaults):
        ask_key, tell_key = jax.random.split(key)

        def generation() -> tuple[Array, Any]:
            z, inner = es.ask(ask_key, state.inner, params)
            return jnp.asarray(z, dtype), inner

        def first() -> tuple[Array, Any]:
            z = jax.random.uniform(ask_key, (size, num_dims), dtype)
            return base.seed_row(z, state.start), state.inner

        z, inner = lax.cond(state.started, generation, first)
        x = cmaes.fold(z).astype(dtype)
        mask, progress = base.request(state.progress, jnp.ones((size,), bool), budget)
        tell_data = jax.random.key_data(tell_key)
        state = state._replace(progress=progress, inner=inner, genotypes=z, tell_key=tell_data)
        return x, mask, state

    def tell(state: EvosaxState, x: Array, fitness: Array, params: Any = defaults) -> EvosaxState:
        progress, cleaned, _ = base.receive(state.progress, x, fitness)
        loss = finite_loss(cleaned)
        z, key = state.genotypes, jax.random.wrap_key_data(state.tell_key)

        def update() -> Any:
            return es.tell(key, z, loss, state.inner, params)[0]

        def begin() -> Any:
            return es.init(key, z, loss, params)

        inner = update() if not population_based else lax.cond(state.started, update, begin)
        return state._replace(progress=progress, inner=inner, started=jnp.asarray(True))

    return base.Strategy(
        init, ask, tell, size, -(-budget // size), num_dims, budget, config, defaults
    )
