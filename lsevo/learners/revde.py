"""RevDE (Tomczak et al. 2020): differential evolution with a reversible linear transformation.

From the mu parents x1 and two shuffles of them x2, x3, three children sets
y1 = x1 + F (x2 - x3), y2 = x2 + F (x3 - y1), y3 = x3 + F (y1 - y2), each crossed uniformly
with its parent set (probability CR), clipped to [0, 1]; (mu + 3 mu) selection keeps the best mu.
The shuffles are drawn so that each triple (x1, x2, x3) holds three different parents (for
mu = 2, x3 = x1): with two independent shuffles a triple with x2 = x3 gives y1 = x1, a copy of
a parent, in about one child in 25 (the authors' code did that; ``distinct_parents=False``).
An initial point x0 takes the place of the first random point of the first generation.

References:
    J. M. Tomczak, E. Weglarz-Tomczak and A. E. Eiben, "Differential Evolution with Reversible
    Linear Transformations", GECCO 2020 Companion; the authors' code,
    ci-group/revolve ``DifferentialEvo.cpp``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from lsevo.learners import base
from lsevo.runtime import checks

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class RevDEConfig(base.Config):
    """RevDE settings; defaults are the paper's table.

    The authors' code ran F=0.3 with a population of 10 (``init_size=10``), clipped each
    child set before computing the next (``clip_each=True``) and drew the two shuffles
    independently (``distinct_parents=False``).
    """

    num_parents: int = 10  # mu, kept by (mu + lambda) selection; lambda = 3 mu children
    init_size: int = 30  # uniform random points of the first generation
    F: float = 0.5  # scaling factor (the paper's symbol)
    CR: float = 0.9  # uniform crossover probability
    clip_each: bool = False  # clip y1 before y2 and y2 before y3 (the code) instead of at the end
    distinct_parents: bool = True  # each triple of different parents; False: independent shuffles

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.integer("num_parents", self.num_parents, 2)
        checks.integer("init_size", self.init_size, self.num_parents)
        if not (0 < self.F <= 2 and 0 <= self.CR <= 1):
            raise ValueError("F must be in (0, 2] and CR in [0, 1]")

    def check(self, budget: int) -> None:
        """ValueError for a budget below the initial design."""
        base.check_budget(budget, self.init_size, "random points of the first generation")


class Params(NamedTuple):
    """RevDE's float hyperparameters (see ``lsevo.learners.base``): floats or traced arrays."""

    F: float | Array  # scaling factor
    CR: float | Array  # crossover probability


def default_params(config: RevDEConfig) -> Params:
    """The config's float settings as Params (Python floats: folded in as constants)."""
    return Params(config.F, config.CR)


class RevDEState(NamedTuple):
    """RevDE run state."""

    progress: base.Progress
    parents: Array  # (num_parents, d)
    parent_fitness: Array  # (num_parents,) -inf for empty slots
    generation: Array  # () int32 told generations
    start: base.Start  # the initial point, if any


def transform(
    x1: Array, x2: Array, x3: Array, scale: float | Array, clip_each: bool = False
) -> Array:
    """The reversible linear map (x1, x2, x3) -> (y1, y2, y3), stacked on a new leading axis.

    Args:
        x1: parents.
        x2: a shuffle of them.
        x3: another shuffle.
        scale: the scaling factor F.
        clip_each: clip y1 to [0, 1] before y2 is computed, and y2 before y3.

    Returns:
        (3, ...) y1 = x1 + F (x2 - x3), y2 = x2 + F (x3 - y1), y3 = x3 + F (y1 - y2).
    """
    bound = (lambda v: jnp.clip(v, 0.0, 1.0)) if clip_each else (lambda v: v)
    y1 = bound(x1 + scale * (x2 - x3))
    y2 = bound(x2 + scale * (x3 - y1))
    y3 = bound(x3 + scale * (y1 - y2))
    return jnp.stack([y1, y2, y3])


def inverse_transform(y1: Array, y2: Array, y3: Array, scale: float | Array) -> Array:
    """The exact inverse of the unclipped ``transform``: (y1, y2, y3) -> (x1, x2, x3).

    Args:
        y1: first children.
        y2: second children.
        y3: third children.
        scale: the scaling factor F of the transform.

    Returns:
        (3, ...) the stacked x1, x2, x3.
    """
    x3 = y3 - scale * (y1 - y2)
    x2 = y2 - scale * (x3 - y1)
    x1 = y1 - scale * (x2 - x3)
    return jnp.stack([x1, x2, x3])


def shuffles(key: Array, mu: int, distinct: bool = True) -> Array:
    """Which parents form each triple: (3, mu) indices, row 0 the identity, rows 1-2 shuffles.

    Distinct: parent j's triple is (j, s[(p_j + a) % mu], s[(p_j + b) % mu]) for a uniform
    permutation s with p_j the position of j in it and offsets 1 <= a != b < mu, so that every
    row is a permutation and every triple holds three different parents, x2 uniform among the
    others and x3 among the rest (for mu = 2, b = 0: x3 = x1, as no third parent exists).
    Otherwise: two independent uniform permutations.

    Args:
        key: PRNG key.
        mu: static number of parents (>= 2).
        distinct: whether the triples hold different parents.

    Returns:
        (3, mu) int32 indices into the parents.
    """
    k1, k2, k3 = jax.random.split(key, 3)
    identity = jnp.arange(mu)
    if not distinct:
        return jnp.stack([identity, jax.random.permutation(k1, mu), jax.random.permutation(k2, mu)])
    order = jax.random.permutation(k1, mu)
    position = jnp.argsort(order)
    a = jax.random.randint(k2, (), 1, mu)
    if mu >= 3:
        b = jax.random.randint(k3, (), 1, mu - 1)
        b = b + (b >= a)  # uniform over 1 .. mu - 1 without a
    else:
        b = jnp.zeros((), a.dtype)
    return jnp.stack([identity, order[(position + a) % mu], order[(position + b) % mu]])


def children(key: Array, parents: Array, config: RevDEConfig, params: Params) -> Array:
    """The 3 mu children of one generation, in [0, 1]^d.

    Args:
        key: PRNG key of the shuffles and the crossover draws.
        parents: (mu, d) the parents x1.
        config: ``clip_each`` and ``distinct_parents``.
        params: F and CR.

    Returns:
        (3 mu, d) the children y1, y2, y3 crossed uniformly with x1, x2, x3 and clipped.
    """
    shuffle_key, kc = jax.random.split(key)
    x = parents[shuffles(shuffle_key, parents.shape[0], config.distinct_parents)]
    y = transform(x[0], x[1], x[2], params.F, config.clip_each)
    crossed = jnp.where(jax.random.uniform(kc, y.shape) < params.CR, y, x)
    return jnp.clip(crossed, 0.0, 1.0).reshape(-1, parents.shape[-1])


def make(config: RevDEConfig, num_dims: int, budget: int) -> base.Strategy:
    """The RevDE strategy: ``init_size`` random points, then 3 mu children per ask.

    Args:
        config: the settings.
        num_dims: d.
        budget: evaluations in all.

    Returns:
        The strategy; its ``params`` are ``default_params(config)``.
    """
    config.check(budget)
    dtype = jnp.dtype(config.dtype)
    mu = config.num_parents
    batch = max(config.init_size, 3 * mu)
    defaults = default_params(config)

    def init(key: Array, x0: Array | None = None, params: Params = defaults) -> RevDEState:
        del key, params  # RevDE's randomness is all in ask
        return RevDEState(
            progress=base.new_progress(num_dims, batch, dtype),
            parents=jnp.zeros((mu, num_dims), dtype),
            parent_fitness=jnp.full((mu,), -jnp.inf, dtype),
            generation=jnp.zeros((), jnp.int32),
            start=base.start(x0, num_dims, dtype),
        )

    def ask(
        key: Array, state: RevDEState, params: Params = defaults
    ) -> tuple[Array, Array, RevDEState]:
        first = state.generation == 0
        x = lax.cond(
            first,
            lambda: base.seed_row(jax.random.uniform(key, (batch, num_dims), dtype), state.start),
            lambda: (
                jnp.zeros((batch, num_dims), dtype)
                .at[: 3 * mu]
                .set(children(key, state.parents, config, params))
            ),
        )
        wanted = jnp.arange(batch) < jnp.where(first, config.init_size, 3 * mu)
        mask, progress = base.request(state.progress, wanted, budget)
        return x, mask, state._replace(progress=progress)

    def tell(state: RevDEState, x: Array, fitness: Array, params: Params = defaults) -> RevDEState:
        del params  # (mu + lambda) selection has no hyperparameters
        progress, cleaned, mask = base.receive(state.progress, x, fitness)
        pool = jnp.concatenate([state.parents, jnp.asarray(x, dtype)])
        scores = jnp.concatenate([state.parent_fitness, jnp.where(mask, cleaned, -jnp.inf)])
        keep = lax.top_k(scores, mu)[1]
        return state._replace(
            progress=progress,
            parents=pool[keep],
            parent_fitness=scores[keep],
            generation=state.generation + jnp.any(mask),
        )

    ticks = 1 + -(-(budget - config.init_size) // (3 * mu))
    return base.Strategy(init, ask, tell, batch, ticks, num_dims, budget, config, defaults)
