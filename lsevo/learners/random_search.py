"""Random search: independent uniform samples of [0, 1]^d, the floor every learner must beat.

An initial point x0 is the first point evaluated (it replaces the first uniform sample). Random
search has no float hyperparameters, so its strategy's ``params`` is None.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from lsevo.learners import base
from lsevo.runtime import checks

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class RandomConfig(base.Config):
    """Random-search settings."""

    batch_size: int = 10  # points per ask

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.integer("batch_size", self.batch_size)


class RandomState(NamedTuple):
    """Random search keeps the shared bookkeeping and the initial point."""

    progress: base.Progress
    start: base.Start  # the initial point, if any


def make(config: RandomConfig, num_dims: int, budget: int) -> base.Strategy:
    """The random-search strategy: ``batch_size`` uniform points per ask.

    Args:
        config: the settings.
        num_dims: d.
        budget: evaluations in all.

    Returns:
        The strategy.
    """
    dtype = jnp.dtype(config.dtype)
    batch = config.batch_size

    def init(key: Array, x0: Array | None = None) -> RandomState:
        del key  # all randomness is in ask
        return RandomState(
            base.new_progress(num_dims, batch, dtype), base.start(x0, num_dims, dtype)
        )

    def ask(key: Array, state: RandomState) -> tuple[Array, Array, RandomState]:
        x = jax.random.uniform(key, (batch, num_dims), dtype)
        x = base.seed_row(x, state.start, state.progress.used == 0)
        mask, progress = base.request(state.progress, jnp.ones((batch,), bool), budget)
        return x, mask, state._replace(progress=progress)

    def tell(state: RandomState, x: Array, fitness: Array) -> RandomState:
        return state._replace(progress=base.receive(state.progress, x, fitness)[0])

    return base.Strategy(init, ask, tell, batch, -(-budget // batch), num_dims, budget, config)
