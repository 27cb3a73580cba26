"""Lifetime learning of many newborn bodies in one batched run: the call an evolutionary loop makes.

`learn` gives every body (of any shapes) one learning run of `budget` trials, all of them
advancing together on the experiment engine (`lsevo.engine.Engine`: padded MJX batches,
one vmapped learner state per group), and returns per body its best controller, its best fitness and
its best-so-far curve.

Keys. With one PRNG key, body i's learning key is `fold_in(key, crc32(format(body_i)))`: a
function of the key and the body alone, so a body learns the same in any batch, at any position
(two copies of one body with one key learn identically). With one key per body (shape (n,)),
body i uses keys[i] (an evolutionary loop passes one per newborn). From its learning key k a body
takes `fold_in(k, 0)` as the engine's run key and `fold_in(k, 1)` for the parameters it cannot
inherit.

Inheritance. `inherited[i] = (parent body, parent parameters)` seeds body i's learner with the
parent's controller mapped by hinge identity (`inherit`): a hinge is its path of faces from the
core, a connection its pair of hinge paths. What the child has and the parent lacks is drawn
uniformly at random; a child that shares nothing with its parent learns unseeded.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import jax
import numpy as np

from lsevo import learners, runtime
from lsevo.engine import Engine, Evaluations, Plan, Robot, Run, typed_key
from lsevo.experiment.track import OnTick, Ticks
from lsevo.robots.body import Module, hinge_paths, validate
from lsevo.robots.body import format as notation
from lsevo.sim import backend, cpg
from lsevo.sim.config import Lanes, SimConfig
from lsevo.sim.trial import num_periods
from lsevo.sim.union import Layout

Parent = tuple[Module, Any]  # (parent body, its parameter vector in [0, 1]^d)


@dataclass(frozen=True)
class Learned:
    """One body's learning run: its best controller, best fitness (cm/s) and best-so-far curve."""

    body: Module
    best_params: np.ndarray  # (d,) in [0, 1]: the first evaluation that reached best_fitness
    best_fitness: float  # cm/s; NaN if every trial was unstable
    curve: np.ndarray  # (budget,) best fitness after each evaluation, NaN before a stable one


def inherit(
    parent: Module, params: Any, child: Module, rule: cpg.Rule = cpg.DEFAULT_RULE
) -> np.ndarray:
    """The child's parameter vector taken from the parent's by hinge identity; NaN where unknown.

    A hinge's weight is copied where both bodies have a hinge at the same path; a connection's
    where both connect the same two paths. A connection's weight belongs to its hinge order
    (w_xixj, i < j, with w_xjxi = -w_xixj), so where the two bodies order the pair differently
    the weight changes sign: p becomes 1 - p.
    """
    parent_net, child_net = cpg.network(parent, rule), cpg.network(child, rule)
    params = np.asarray(params, np.float64)
    if params.shape != (parent_net.num_params,):
        raise ValueError(
            f"the parent's parameters must have shape ({parent_net.num_params},), "
            f"got {params.shape}"
        )
    parent_paths, child_paths = hinge_paths(parent), hinge_paths(child)
    hinge = {path: i for i, path in enumerate(parent_paths)}
    pair = {
        (parent_paths[i], parent_paths[j]): parent_net.num_hinges + k
        for k, (i, j) in enumerate(parent_net.pairs)
    }
    out = np.full(child_net.num_params, np.nan)
    for i, path in enumerate(child_paths):
        if path in hinge:
            out[i] = params[hinge[path]]
    for k, (i, j) in enumerate(child_net.pairs):
        a, b = child_paths[i], child_paths[j]
        if (a, b) in pair:
            out[child_net.num_hinges + k] = params[pair[(a, b)]]
        elif (b, a) in pair:
            out[child_net.num_hinges + k] = 1.0 - params[pair[(b, a)]]
    return out


def body_keys(key: jax.Array, bodies: Sequence[Module]) -> list[jax.Array]:
    """Each body's learning key (see the module docstring): from one key, or one key per body
    (typed keys or raw uint32 key data)."""
    key = typed_key(key)
    if key.shape == ():
        return [jax.random.fold_in(key, zlib.crc32(notation(body).encode())) for body in bodies]
    if key.shape != (len(bodies),):
        raise ValueError(f"need one key or {len(bodies)} keys (one per body), got {key.shape}")
    return list(key)


def _start(
    key: jax.Array, parent: Parent | None, body: Module, rule: cpg.Rule
) -> np.ndarray | None:
    """The learner's initial point for a body: its inheritance, the gaps filled at random."""
    if parent is None:
        return None
    point = inherit(parent[0], parent[1], body, rule)
    known = np.isfinite(point)
    if not known.any():
        return None
    fill = np.asarray(jax.random.uniform(jax.random.fold_in(key, 1), point.shape))
    return np.where(known, point, fill)


class History:
    """Every run's evaluations in the order of its trials, gathered from the engine's ticks:
    fitness (runs, budget), NaN where a trial was unstable or not yet run, and parameters."""

    def __init__(self, dims: Sequence[int], budget: int):
        self.fitness = np.full((len(dims), budget), np.nan)
        self.params = [np.zeros((budget, d)) for d in dims]
        self.told = np.zeros((len(dims), budget), bool)

    def add(self, evaluations: Evaluations) -> None:
        """Record one tick's evaluations."""
        self.fitness[evaluations.run, evaluations.index] = evaluations.fitness
        self.told[evaluations.run, evaluations.index] = True
        for run, index, params in zip(
            evaluations.run, evaluations.index, evaluations.params, strict=True
        ):
            self.params[run][index] = params

    def learned(self, run: int, body: Module) -> Learned:
        """Run `run`'s Learned: its best is the first evaluation that reached its highest
        stable fitness."""
        if not self.told[run].all():
            missing = int((~self.told[run]).sum())
            raise RuntimeError(f"{notation(body)}: {missing} of its evaluations never ran")
        stable = np.where(np.isfinite(self.fitness[run]), self.fitness[run], -np.inf)
        curve = np.maximum.accumulate(stable)
        return Learned(
            body=body,
            best_params=self.params[run][int(np.argmax(stable))],
            best_fitness=float(curve[-1]) if np.isfinite(curve[-1]) else float("nan"),
            curve=np.where(np.isfinite(curve), curve, np.nan),
        )


def learn(
    bodies: Sequence[Module],
    learner: str = "revde",
    *,
    key: jax.Array,
    budget: int = 300,
    trial_seconds: float = 60.0,
    inherited: Sequence[Parent | None] | None = None,
    settings: Mapping[str, Any] | None = None,
    simulation: Mapping[str, Any] | SimConfig | None = None,
    neighbours: cpg.Rule = cpg.DEFAULT_RULE,
    lane_growth: int = 2,
    max_waste: float = 2.0,
    layout: Layout | None = None,
    on_tick: OnTick | None = None,
) -> list[Learned]:
    """Learn a CPG controller for each body in one batched run; results in the bodies' order.

    `learner` is one of lsevo.learners.NAMES with `settings` overriding its config; `key` one
    PRNG key or one per body; `inherited[i]`, optional, body i's (parent body, parent params).
    `simulation` overrides lsevo.sim.config.SimConfig, checked as a TOML [simulation] table is
    (`SimConfig.from_dict`: a CheckError of the same one line), or is the SimConfig itself (an
    evolutionary loop passes the one its config parsed); `lane_growth` and `max_waste` are the
    engine's (lsevo.sim.config.Lanes). `layout`: simulate all bodies in one padded batch
    grown from it (`lsevo.sim.union.grown`), so that calls whose batches share a layout and a
    body count reuse one compiled simulation; an evolutionary loop passes each generation's.
    `on_tick` is called after every engine tick with a lsevo.experiment.track.TickReport (its
    rows' robot is a body's compact notation), as `lsevo run` calls it.
    ValueError for a body without hinges or inputs that do not fit.
    """
    bodies = list(bodies)
    if not bodies:
        raise ValueError("learn needs at least one body")
    for i, body in enumerate(bodies):
        if not isinstance(body, Module):
            raise TypeError(f"bodies[{i}] is not a Module: {body!r}")
        validate(body)
        if not hinge_paths(body):
            raise ValueError(f"bodies[{i}] ({notation(body)}) has no hinges to learn with")
    parents = [None] * len(bodies) if inherited is None else list(inherited)
    if len(parents) != len(bodies):
        raise ValueError(f"inherited has {len(parents)} entries for {len(bodies)} bodies")
    runtime.install_workarounds()  # lsevo.learn is an entry point of its own
    keys = body_keys(key, bodies)
    names = [notation(body) for body in bodies]
    # Body i is robot i (a body given twice is simulated twice, as a repetition of the first).
    repetitions = [names[:i].count(name) for i, name in enumerate(names)]
    sim = (
        simulation
        if isinstance(simulation, SimConfig)
        else SimConfig.from_dict(simulation or {}, "lsevo.learn")
    )
    plan = Plan(
        robots=tuple(Robot(name, body) for name, body in zip(names, bodies, strict=True)),
        runs=tuple(
            Run(learner, i, rep, jax.random.fold_in(k, 0))
            for i, (rep, k) in enumerate(zip(repetitions, keys, strict=True))
        ),
        sim=backend.resolved(sim),
        periods=num_periods(trial_seconds, sim),
        trial_seconds=trial_seconds,
        budget=budget,
        learners={learner: learners.configure(learner, budget, **dict(settings or {}))},
        neighbours=neighbours,
        lanes=Lanes(lane_growth, max_waste),
        layout=layout,
    )
    engine = Engine(plan)
    starts = [
        _start(k, parent, body, neighbours)
        for k, parent, body in zip(keys, parents, bodies, strict=True)
    ]
    states = engine.init(starts)  # engine.runs[i] is body i's run
    history = History(engine.dims, budget)
    ticks = Ticks(len(bodies) * budget, len(bodies), trial_seconds)
    for tick in range(engine.max_ticks):
        if engine.finished(states) == len(bodies):
            break
        started = time.perf_counter()
        states, evaluations, _ = engine.tick(states, tick)
        history.add(evaluations)
        if on_tick is not None:
            seconds = time.perf_counter() - started
            rows = engine.rows(evaluations)
            on_tick(ticks.report(tick, rows, engine.finished(states), seconds))
    return [history.learned(i, body) for i, body in enumerate(bodies)]
