"""Lifetime learners as pure-functional JAX ask/tell strategies: BO, NIPES, RevDE, random search.

``make(name, num_dims, budget, **overrides)`` builds a :class:`Strategy`; ``run`` drives one
whole learning run against a jittable objective; ``register`` adds a learner under a name that
``make``, ``run``, experiments (``learners = [...]``) and ``lsevo.learn`` then accept. Every
learner maximises over [0, 1]^d.

One algorithm a module: ``bo``, ``nipes`` (composed of ``cmaes``, ``novelty`` and ``restarts``),
``revde``, ``random_search``; ``base`` holds what they share.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax

from lsevo.learners import base, bo, evosax, nipes, random_search, revde
from lsevo.learners.base import Progress, Strategy
from lsevo.runtime import checks

__all__ = ["NAMES", "Progress", "Strategy", "build", "configure", "make", "register", "run"]

Build = Callable[[Any, int, int], Strategy]  # build(config, num_dims, budget) -> Strategy

_LEARNERS: dict[str, tuple[type[base.Config], Build]] = {}
NAMES: tuple[str, ...] = ()  # the registered names, in the order of registration


def register(name: str, config: type[base.Config], build: Build) -> None:
    """Add the learner ``name``: ``make(name, d, budget, **overrides)`` then builds
    ``build(config(**overrides), d, budget)``.

    Args:
        name: a new name, a non-empty string.
        config: the learner's settings, a frozen dataclass derived from ``base.Config`` (its
            defaults are the learner's; experiments override them in ``[learners.<name>]``).
        build: ``build(config, num_dims, budget) -> Strategy`` (see ``lsevo.learners.base``).

    Raises:
        ValueError: for a name that is empty or registered already.
        TypeError: for a config that is not such a dataclass, or a build that is not callable.
    """
    global NAMES
    if not isinstance(name, str) or not name:
        raise ValueError(f"a learner's name must be a non-empty string, got {name!r}")
    if name in _LEARNERS:
        raise ValueError(f"learner {name!r} is registered already; registered: {list(NAMES)}")
    if not (
        isinstance(config, type)
        and issubclass(config, base.Config)
        and dataclasses.is_dataclass(config)
    ):
        raise TypeError(f"learner {name!r}: config must be a dataclass derived from base.Config")
    if not callable(build):
        raise TypeError(f"learner {name!r}: build must be callable, got {build!r}")
    _LEARNERS[name] = (config, build)
    NAMES = tuple(_LEARNERS)


register("bo", bo.BOConfig, bo.make)
register("nipes", nipes.NIPESConfig, nipes.make)
register("revde", revde.RevDEConfig, revde.make)
register("random", random_search.RandomConfig, random_search.make)
register("evosax", evosax.EvosaxConfig, evosax.make)  # needs the evosax extra


def configure(name: str, budget: int = 300, **overrides: Any) -> base.Config:
    """The learner ``name``'s settings, checked once for a run of ``budget`` evaluations: what
    can be checked before the parameter count is known (an experiment's config does it when it
    is read; `build` then makes the learner for each parameter count).

    Args:
        name: one of ``NAMES``.
        budget: evaluations in all, an int >= the learner's initial design.
        **overrides: fields of the learner's config dataclass (defaults: the paper's table).

    Returns:
        The learner's config.

    Raises:
        ValueError: for an unknown name or setting, or a budget below the initial design.
    """
    if name not in _LEARNERS:
        raise ValueError(f"unknown learner {name!r}; valid names: {list(NAMES)}")
    config = base.configure(_LEARNERS[name][0], overrides, name)
    config.check(checks.integer("budget", budget))
    return config


def build(name: str, config: base.Config, num_dims: int, budget: int) -> Strategy:
    """The learner ``name`` with the settings ``config`` (`configure`'s) for ``num_dims``
    parameters and ``budget`` evaluations; TypeError for a config of another learner."""
    config_cls, make_strategy = _LEARNERS[name]
    if not isinstance(config, config_cls):
        raise TypeError(f"learner {name!r} takes a {config_cls.__name__}, got {config!r}")
    return make_strategy(config, checks.integer("num_dims", num_dims), budget)


def make(name: str, num_dims: int, budget: int = 300, **overrides: Any) -> Strategy:
    """The learner ``name`` for ``num_dims`` parameters and ``budget`` evaluations
    (`configure`, then `build`).

    Args:
        name: one of ``NAMES``.
        num_dims: d, an int >= 1.
        budget: evaluations in all, an int >= the learner's initial design.
        **overrides: fields of the learner's config dataclass (defaults: the paper's table).

    Returns:
        The strategy.

    Raises:
        ValueError: for an unknown name or setting, num_dims < 1, or a budget below the
            learner's initial design.
    """
    return build(name, configure(name, budget, **overrides), num_dims, budget)


def run(
    name: str,
    objective: base.Objective,
    num_dims: int,
    key: jax.Array,
    budget: int = 300,
    x0: jax.Array | None = None,
    params: Any = None,
    **overrides: Any,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One learning run of exactly ``budget`` evaluations of ``objective`` (batch -> fitness).

    Jittable with everything but ``key``, ``x0`` and ``params`` static, vmappable over them.

    Args:
        name: one of ``NAMES``.
        objective: maps a (max_batch, num_dims) batch to (max_batch,) fitness.
        num_dims: d.
        key: the run's PRNG key.
        budget: evaluations in all.
        x0: optional point of [0, 1]^d that seeds the run (see ``lsevo.learners.base``).
        params: optional float hyperparameters, the learner's ``Params`` (traced; see
            ``lsevo.learners.base``); None: the config's.
        **overrides: fields of the learner's config dataclass.

    Returns:
        (history (budget,): cleaned fitness of every evaluation in order, best_x, best fitness).
    """
    strategy = make(name, num_dims, budget, **overrides)
    return base.run_strategy(strategy, objective, key, x0, params)
