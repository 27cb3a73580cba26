"""Pieces every learner shares: the Strategy type, budget masking, fitness cleaning, the run loop.

A learner is a :class:`Strategy` of pure functions over an explicit pytree state, in the
style of optax / evosax, so that thousands of learning runs can be ``jax.vmap``-ed together.
Every learner state has a ``progress`` field (:class:`Progress`) that this module maintains.

Hyperparameters: each learner's float settings also form a ``Params`` pytree, separate from the
state (evosax style). ``Strategy.params`` holds the config's values as Python floats, which the
functions take by default and fold in as constants, exactly as the config does; passing
``params=`` with array leaves instead traces them, so that one jitted, vmapped call can sweep
them (random search has none: its ``params`` is None). Constants and traced values may round
differently (XLA simplifies arithmetic on constants), so a traced run can differ from the
config's in the last bits.

Initial point: ``init(key, x0)`` may seed a run with a point of [0, 1]^d (for instance
controller weights inherited from a parent); each learner documents what it does with it. An x0
with any non-finite entry means "no initial point", the same as ``x0=None``, so that one vmapped
batch of runs can mix seeded and unseeded runs. Without an initial point every learner behaves
exactly (bitwise) as if ``x0`` did not exist.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

Array = jax.Array
State = Any
Objective = Callable[[Array], Array]

DTYPES = ("float32", "float64")


@dataclasses.dataclass(frozen=True)
class Config:
    """Settings every learner has."""

    dtype: str = "float32"  # dtype of points and fitness; "float64" needs jax_enable_x64

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {DTYPES}, got {self.dtype!r}")

    def check(self, budget: int) -> None:
        """ValueError for a budget these settings cannot spend (one below the initial design),
        or settings only the learner's own library can judge: what can be checked before the
        parameter count is known (`lsevo.learners.configure`). None here; learners with such
        checks override it, and their `make` calls it."""


class Progress(NamedTuple):
    """Bookkeeping in every learner state: budget use, pending rows, bad values, best so far."""

    used: Array  # () int32: evaluations told so far
    pending: Array  # (max_batch,) bool: rows of the last ask that are real requests
    num_nan: Array  # () int32: real rows whose fitness was NaN or +-inf
    worst: Array  # (): lowest finite fitness received (+inf before any)
    best_x: Array  # (num_dims,): best point so far
    best_fitness: Array  # (): its (cleaned) fitness, -inf before any evaluation


class Strategy(NamedTuple):
    """A learner: pure ``init``/``ask``/``tell`` plus the static facts an engine needs.

    Each function takes an optional last argument ``params`` (the learner's ``Params``; default
    ``Strategy.params``).
    """

    init: Callable[..., State]  # init(key, x0=None, params=...) -> state
    ask: Callable[
        ..., tuple[Array, Array, State]
    ]  # ask(key, state, params=...) -> (x, mask, state)
    tell: Callable[..., State]  # tell(state, x, fitness, params=...) -> state
    max_batch: int  # rows of every ask
    max_ticks: int  # ask/tell rounds that always suffice to spend the budget
    num_dims: int
    budget: int
    config: Config
    params: Any = None  # the config's float hyperparameters (a Params pytree); None: none


def configure(cls: type[Config], overrides: Mapping[str, Any], name: str) -> Config:
    """The learner's config with ``overrides`` applied.

    Args:
        cls: the learner's config dataclass.
        overrides: field values that replace its defaults.
        name: the learner's name, for the error message.

    Returns:
        The config.

    Raises:
        ValueError: for a key that is not a field (the message lists the valid ones), or an
            invalid value (the config's own checks).
    """
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(f"unknown setting(s) {unknown} for learner {name!r}; valid: {valid}")
    return cls(**overrides)


def check_budget(budget: int, design: int, what: str) -> None:
    """Refuse a budget that cannot even pay for the initial design.

    Args:
        budget: evaluations in all.
        design: evaluations of the initial design.
        what: what the design's evaluations are, for the error message.

    Raises:
        ValueError: when ``budget < design``.
    """
    if budget < design:
        raise ValueError(f"budget {budget} is smaller than the initial design ({design} {what})")


def new_progress(num_dims: int, max_batch: int, dtype: jnp.dtype) -> Progress:
    """Progress of a run that has evaluated nothing yet.

    Args:
        num_dims: d.
        max_batch: rows of every ask.
        dtype: float dtype of points and fitness.

    Returns:
        The progress (best_x at the centre of the box, best fitness -inf).
    """
    return Progress(
        used=jnp.zeros((), jnp.int32),
        pending=jnp.zeros((max_batch,), bool),
        num_nan=jnp.zeros((), jnp.int32),
        worst=jnp.full((), jnp.inf, dtype),
        best_x=jnp.full((num_dims,), 0.5, dtype),
        best_fitness=jnp.full((), -jnp.inf, dtype),
    )


class Start(NamedTuple):
    """A run's initial point as its state carries it (finite, so states stay finite)."""

    point: Array  # (num_dims,) x0 clipped to [0, 1]^d; zeros when there is none
    given: Array  # () bool


def start(x0: Array | None, num_dims: int, dtype: jnp.dtype) -> Start:
    """The initial point of ``init(key, x0)``: none for None or an x0 with a non-finite entry.

    Args:
        x0: None or a (num_dims,) point.
        num_dims: d.
        dtype: float dtype of the point.

    Returns:
        The start (x0 clipped to [0, 1]^d).

    Raises:
        ValueError: for an x0 of another shape.
    """
    if x0 is None:
        return Start(jnp.zeros((num_dims,), dtype), jnp.zeros((), bool))
    x0 = jnp.asarray(x0, dtype)
    if x0.shape != (num_dims,):
        raise ValueError(f"x0 must have shape ({num_dims},), got {x0.shape}")
    given = jnp.all(jnp.isfinite(x0))
    return Start(jnp.where(given, jnp.clip(x0, 0.0, 1.0), 0.0), given)


def seed_row(x: Array, start: Start, first: Array | bool = True) -> Array:
    """The batch ``x`` with its row 0 replaced by the initial point on a seeded run's first ask.

    Args:
        x: (rows, d) the batch.
        start: the run's initial point.
        first: whether this is the run's first ask.

    Returns:
        The batch.
    """
    return x.at[0].set(jnp.where(first & start.given, start.point.astype(x.dtype), x[0]))


def request(progress: Progress, wanted: Array, budget: int) -> tuple[Array, Progress]:
    """Cap the rows a learner wants to the budget left (first rows first) and mark them pending.

    Args:
        progress: the run's progress.
        wanted: (max_batch,) bool, the rows the learner would evaluate.
        budget: evaluations in all.

    Returns:
        (mask of the rows asked, progress with them pending).
    """
    mask = wanted & (jnp.cumsum(wanted) <= budget - progress.used)
    return mask, progress._replace(pending=mask)


def clean(progress: Progress, fitness: Array) -> Array:
    """Fitness as learners use it: NaN/inf becomes the worst finite fitness received so far.

    "So far" includes the finite values of this batch. Before any finite value has arrived there
    is no worst to take: the value is then -inf, below every fitness, which no learner takes as
    an observation or a best (a made-up constant such as 0 would rank above every fitness of an
    objective with negative values). Rows that were not requested are cleaned too but ignored.

    Args:
        progress: the run's progress, with the batch's rows pending.
        fitness: (max_batch,) the batch's fitness.

    Returns:
        (max_batch,) the cleaned fitness: finite, or -inf for a bad value without a worst.
    """
    fitness = jnp.asarray(fitness, progress.worst.dtype)
    finite = jnp.isfinite(fitness)
    worst = jnp.minimum(
        progress.worst, jnp.min(jnp.where(progress.pending & finite, fitness, jnp.inf))
    )
    return jnp.where(finite, fitness, jnp.where(jnp.isfinite(worst), worst, -jnp.inf))


def receive(progress: Progress, x: Array, fitness: Array) -> tuple[Progress, Array, Array]:
    """Account for a told batch: budget used, bad values, best so far.

    Only a finite fitness can become the best: a bad value replaced by the worst so far could
    tie with the best and take its place.

    Args:
        progress: the run's progress, with the batch's rows pending.
        x: (max_batch, d) the batch.
        fitness: (max_batch,) its fitness.

    Returns:
        (progress, cleaned fitness, mask of the real rows).
    """
    mask = progress.pending
    fitness = jnp.asarray(fitness, progress.worst.dtype)
    finite = jnp.isfinite(fitness)
    cleaned = clean(progress, fitness)
    scores = jnp.where(mask & finite, fitness, -jnp.inf)
    top = jnp.argmax(scores)
    better = scores[top] > progress.best_fitness
    new = Progress(
        used=progress.used + jnp.sum(mask, dtype=jnp.int32),
        pending=jnp.zeros_like(mask),
        num_nan=progress.num_nan + jnp.sum(mask & ~finite, dtype=jnp.int32),
        worst=jnp.minimum(progress.worst, jnp.min(jnp.where(mask & finite, fitness, jnp.inf))),
        best_x=jnp.where(better, jnp.asarray(x, progress.best_x.dtype)[top], progress.best_x),
        best_fitness=jnp.where(better, scores[top], progress.best_fitness),
    )
    return new, cleaned, mask


def run_strategy(
    strategy: Strategy,
    objective: Objective,
    key: Array,
    x0: Array | None = None,
    params: Any = None,
) -> tuple[Array, Array, Array]:
    """A whole learning run: (fitness of every evaluation in order, best x, best fitness).

    Args:
        strategy: the learner.
        objective: maps a (max_batch, num_dims) batch to (max_batch,) fitness.
        key: the run's PRNG key.
        x0: optional initial point (module docstring).
        params: optional hyperparameters (module docstring); None: ``strategy.params``.

    Returns:
        (history (budget,), best_x (num_dims,), best fitness ()).
    """
    history, state = run_to_end(strategy, objective, key, x0, params)
    return history, state.progress.best_x, state.progress.best_fitness


def run_to_end(
    strategy: Strategy,
    objective: Objective,
    key: Array,
    x0: Array | None = None,
    params: Any = None,
) -> tuple[Array, State]:
    """A whole learning run: (fitness of every evaluation in order, the learner's final state).

    The loop is a ``lax.scan`` over the static ``strategy.max_ticks`` with a done flag, so it
    jits and vmaps (over ``key``, ``x0`` and ``params``). Arguments as ``run_strategy``.

    Returns:
        (history (budget,), final state).
    """
    budget = strategy.budget
    given = {} if params is None else {"params": params}
    init_key, loop_key = jax.random.split(key)
    state = strategy.init(init_key, **given) if x0 is None else strategy.init(init_key, x0, **given)
    history = jnp.full((budget,), jnp.nan, state.progress.worst.dtype)

    def step(carry: tuple[State, Array], key: Array) -> tuple[State, Array]:
        state, history = carry
        x, mask, state = strategy.ask(key, state, **given)
        fitness = objective(x)
        slot = jnp.where(mask, state.progress.used + jnp.cumsum(mask) - 1, budget)
        history = history.at[slot].set(clean(state.progress, fitness), mode="drop")
        return strategy.tell(state, x, fitness, **given), history

    def tick(carry: tuple[State, Array], key: Array) -> tuple[tuple[State, Array], None]:
        done = carry[0].progress.used >= budget
        return lax.cond(done, lambda c, _: c, step, carry, key), None

    (state, history), _ = lax.scan(
        tick, (state, history), jax.random.split(loop_key, strategy.max_ticks)
    )
    return history, state
