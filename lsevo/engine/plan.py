"""The engine's plan: which learning runs to make on which bodies, and how to simulate them.

A `Plan` is built once by whoever calls the engine (`lsevo.experiment.plan.experiment` for a
TOML experiment, `lsevo.learn` for a batch of bodies) from configuration parsed once: the runs
with their PRNG keys, the resolved SimConfig, the trial length in control periods, the
learners' checked configs, the CPG's neighbour rule and the engine's lane settings. The engine reads
nothing else.

A run's key is a function of the experiment seed and the run's identity alone (`run_key`), so
adding a robot or a learner leaves the other runs' results unchanged.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import numpy as np

from lsevo.learners.base import Config
from lsevo.robots.body import Module
from lsevo.runtime.hosts import is_key
from lsevo.sim.config import DEFAULT_RULE, Lanes, Rule, SimConfig
from lsevo.sim.union import Layout


class RunId(NamedTuple):
    """A run's identity in the results: (learner, robot name, repetition)."""

    learner: str
    robot: str
    repetition: int


def run_key(seed: int, run: RunId) -> jax.Array:
    """The run's PRNG key: a function of the seed and the run's identity only."""
    key = jax.random.key(seed)
    for part in (run.learner, run.robot):
        key = jax.random.fold_in(key, zlib.crc32(part.encode()))
    return jax.random.fold_in(key, run.repetition)


def typed_key(key: Any) -> jax.Array:
    """`key` as typed PRNG keys: typed ones as they are, raw uint32 key data (the legacy
    jax.random.PRNGKey, or a stack of them) wrapped; TypeError for anything else."""
    if is_key(key):
        return key
    if getattr(key, "dtype", None) == np.uint32:
        try:
            return jax.random.wrap_key_data(key)
        except (TypeError, ValueError):
            pass
    raise TypeError(
        "key must be a PRNG key (jax.random.key or jax.random.PRNGKey) or an array of them, "
        f"got {type(key).__name__} {getattr(key, 'shape', '')}"
    )


@dataclass(frozen=True)
class Robot:
    """A body the engine simulates, and the name its results are stored under."""

    name: str
    body: Module


@dataclass(frozen=True)
class Run:
    """One learning run: its learner, its robot (an index into Plan.robots), its repetition
    and its PRNG key (typed, or the legacy uint32 key data: the engine wraps it)."""

    learner: str
    robot: int
    repetition: int
    key: jax.Array


@dataclass(frozen=True)
class Plan:
    """Everything the engine runs, parsed and resolved once (see the module docstring)."""

    robots: tuple[Robot, ...]  # the bodies simulated, one slot each, in batch order
    runs: tuple[Run, ...]  # in the engine's order (its states, its rows)
    sim: SimConfig  # impl resolved ("auto" replaced by the simulator that runs)
    periods: int  # control periods of a trial
    trial_seconds: float
    budget: int  # trials per run
    learners: Mapping[str, Config] = field(default_factory=dict)  # by name (learners.configure)
    neighbours: Rule = DEFAULT_RULE  # the CPG's neighbour rule
    lanes: Lanes = Lanes()
    layout: Layout | None = None  # one padded batch of every robot grown from it, or grouped

    def run_id(self, run: Run) -> RunId:
        """The run's identity in the results."""
        return RunId(run.learner, self.robots[run.robot].name, run.repetition)
