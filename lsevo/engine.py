"""The experiment engine: every learning run of an experiment advances together, tick by tick.

A run is (learner, robot, repetition) with its own PRNG key, derived from the experiment seed
and the run's identity alone, so adding a robot or a learner leaves the other runs' results
unchanged. Runs are grouped by (learner, parameter count, padded batch): each group's
learner states are stacked and vmapped. One tick:

1. `ask`: every group asks its learner (one jitted call for all groups);
2. `simulate + tell`: for each padded batch of bodies, the real requests of all its runs are
   compacted into `lanes` (a power of two >= the number of requests, so runs that have
   finished stop using lanes), simulated in one vmapped MJX call, scattered back, and every
   run tells its learner (one jitted call per lane count).

The host only loops over ticks, stores the evaluations, checkpoints the learner states and
shows progress. Run states live on a 1-D device mesh ("runs" axis) when several devices are
visible; results do not depend on the number of devices.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from lsevo import batch as padded
from lsevo import cpg, learners, robots
from lsevo.config import ExperimentConfig
from lsevo.learners import Strategy
from lsevo.trial import num_periods, rollout


class RunId(NamedTuple):
    learner: str
    robot: str
    repetition: int


def run_key(seed: int, run: RunId) -> jax.Array:
    """The run's PRNG key: a function of the seed and the run's identity only."""
    key = jax.random.key(seed)
    for part in (run.learner, run.robot):
        key = jax.random.fold_in(key, zlib.crc32(part.encode()))
    return jax.random.fold_in(key, run.repetition)


@dataclass(frozen=True)
class Group:
    """Runs of one learner on robots of one parameter count in one padded batch."""

    learner: str
    num_dims: int
    sim: int  # index of the padded batch
    runs: tuple[int, ...]  # indices into Engine.runs
    robot_slots: np.ndarray  # (runs,) each run's robot index inside the padded batch
    strategy: Strategy


@dataclass(frozen=True)
class SimBatch:
    """Bodies simulated together: their padded MJX model, initial data and CPG wirings."""

    robots: tuple[str, ...]
    batch: padded.PaddedBatch
    wiring: cpg.Wiring  # stacked, leading axis = robot
    max_params: int


def _stack(trees: Sequence[Any]) -> Any:
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *trees)


def _sim_batches(cfg: ExperimentConfig) -> list[SimBatch]:
    bodies = [robots.resolve(name)[1] for name in cfg.robots]
    sims = []
    for members in padded.group(bodies, cfg.sim):
        nets = [cpg.network(bodies[i], cfg.neighbours) for i in members]
        max_hinges = max(n.num_hinges for n in nets)
        max_pairs = max(len(n.pairs) for n in nets)
        sims.append(
            SimBatch(
                robots=tuple(cfg.robots[i] for i in members),
                batch=padded.compile([bodies[i] for i in members], cfg.sim),
                wiring=_stack([cpg.wiring(n, max_hinges, max_pairs) for n in nets]),
                max_params=max(n.num_params for n in nets),
            )
        )
    return sims


def _where_asked(asked: jax.Array, told: Any, state: Any) -> Any:
    """Told states for runs that asked this tick; the others keep their state (finished runs)."""
    return jax.tree.map(
        lambda new, old: jnp.where(asked.reshape((-1,) + (1,) * (new.ndim - 1)), new, old),
        told,
        state,
    )


def lane_count(requests: int, growth: int = 2) -> int:
    """Lanes for a number of requests: the smallest 8 * growth^k that holds them, 0 for none.

    Each distinct lane count compiles the simulation once; a larger `growth` means fewer
    compilations (good on a CPU) at the cost of more idle lanes (bad on a GPU).
    """
    lanes = 8
    while lanes < requests:
        lanes *= growth
    return lanes if requests else 0


class Engine:
    """The static plan of an experiment and its jitted tick functions."""

    def __init__(self, cfg: ExperimentConfig):
        self.cfg = cfg
        self.sims = _sim_batches(cfg)
        self.periods = num_periods(cfg.trial_seconds, cfg.sim)
        self.runs = [
            RunId(learner, robot, rep)
            for learner in cfg.learners
            for robot in cfg.robots
            for rep in range(cfg.repetitions)
        ]
        where = {
            name: (s, r) for s, sim in enumerate(self.sims) for r, name in enumerate(sim.robots)
        }
        dims = {
            name: cpg.network(robots.resolve(name)[1], cfg.neighbours).num_params
            for name in cfg.robots
        }
        keys: dict[tuple[str, int, int], list[int]] = {}
        for i, run in enumerate(self.runs):
            keys.setdefault((run.learner, dims[run.robot], where[run.robot][0]), []).append(i)
        self.groups = [
            Group(
                learner,
                d,
                s,
                tuple(members),
                np.array([where[self.runs[i].robot][1] for i in members], np.int32),
                learners.make(learner, d, cfg.budget, **cfg.learner_overrides.get(learner, {})),
            )
            for (learner, d, s), members in keys.items()
        ]
        self.max_ticks = max(g.strategy.max_ticks for g in self.groups)
        # groups_of[s]: indices of the groups simulated in padded batch s
        self.groups_of = [
            [k for k, g in enumerate(self.groups) if g.sim == s] for s in range(len(self.sims))
        ]
        self._keys = [
            jnp.stack([run_key(cfg.seed, self.runs[i]) for i in g.runs]) for g in self.groups
        ]
        self.mesh = Mesh(np.array(jax.devices()), ("runs",))
        self._ask = jax.jit(self._ask_all)
        self._tell = {}

    def _sharding(self, size: int) -> NamedSharding:
        """Split a leading axis of `size` over the devices where it divides evenly."""
        return NamedSharding(self.mesh, P("runs") if size % self.mesh.size == 0 else P())

    def place(self, states: list[Any]) -> list[Any]:
        """Put each group's stacked states on the device mesh (run axis sharded)."""
        return [
            jax.device_put(s, self._sharding(len(g.runs)))
            for g, s in zip(self.groups, states, strict=True)
        ]

    # --- the tick ---------------------------------------------------------------------

    def init(self) -> list[Any]:
        """Every group's stacked learner states."""
        return self.place(
            [
                jax.vmap(g.strategy.init)(jax.vmap(lambda k: jax.random.fold_in(k, 0))(keys))
                for g, keys in zip(self.groups, self._keys, strict=True)
            ]
        )

    def _ask_all(self, states: list[Any], tick: jax.Array):
        out = []
        for g, keys, state in zip(self.groups, self._keys, states, strict=True):
            tick_keys = jax.vmap(lambda k: jax.random.fold_in(k, tick + 1))(keys)
            out.append(jax.vmap(g.strategy.ask)(tick_keys, state))
        xs, masks, states = zip(*out, strict=True)
        counts = jnp.stack([sum(masks[k].sum() for k in members) for members in self.groups_of])
        return list(xs), list(masks), list(states), counts

    def _simulate(self, s: int, lanes: int, xs, masks) -> list[jax.Array]:
        """Fitness (cm/s) of every row of the groups of padded batch s, via `lanes` lanes."""
        sim, cfg = self.sims[s], self.cfg.sim
        members = self.groups_of[s]
        params = jnp.concatenate(
            [
                jnp.pad(
                    xs[k].reshape(-1, self.groups[k].num_dims),
                    ((0, 0), (0, sim.max_params - self.groups[k].num_dims)),
                )
                for k in members
            ]
        )
        slots = jnp.concatenate(
            [jnp.repeat(self.groups[k].robot_slots, xs[k].shape[1]) for k in members]
        )
        valid = jnp.concatenate([masks[k].reshape(-1) for k in members])
        order = jnp.argsort(~valid, stable=True)[:lanes]
        data0 = sim.batch.data0
        hinge_index = jnp.asarray(sim.batch.hinge_index)

        def lane(slot, p):
            pick = lambda tree: jax.tree.map(lambda a: a[slot], tree)  # noqa: E731
            return rollout(
                pick(sim.batch.mjx_model),
                pick(data0),
                pick(sim.wiring),
                hinge_index[slot],
                cfg,
                self.periods,
                p,
            )

        lane_sharding = self._sharding(lanes)
        speed = jax.vmap(lane)(
            jax.lax.with_sharding_constraint(slots[order], lane_sharding),
            jax.lax.with_sharding_constraint(params[order], lane_sharding),
        )
        rows = jnp.full(valid.shape, jnp.nan, speed.dtype).at[order].set(speed)
        out, start = [], 0
        for k in members:
            size = masks[k].size
            out.append(rows[start : start + size].reshape(masks[k].shape))
            start += size
        return out

    def _simulate_tell(self, lanes: tuple[int, ...], states, xs, masks):
        fitness: list[Any] = [None] * len(self.groups)
        for s, count in enumerate(lanes):
            members = self.groups_of[s]
            if count:
                for k, f in zip(members, self._simulate(s, count, xs, masks), strict=True):
                    fitness[k] = f
            else:
                for k in members:
                    fitness[k] = jnp.full(masks[k].shape, jnp.nan)
        new_states = [
            _where_asked(mask.any(axis=1), jax.vmap(g.strategy.tell)(state, x, f), state)
            for g, state, x, mask, f in zip(self.groups, states, xs, masks, fitness, strict=True)
        ]
        return new_states, fitness

    def tick(self, states: list[Any], tick: int):
        """One ask / simulate / tell round: (states, rows of this tick as a DataFrame)."""
        used = [np.asarray(s.progress.used) for s in states]
        xs, masks, asked_states, counts = self._ask(states, jnp.int32(tick))
        lanes = tuple(lane_count(int(c), self.cfg.lane_growth) for c in np.asarray(counts))
        if lanes not in self._tell:
            self._tell[lanes] = jax.jit(
                lambda st, x, m, la=lanes: self._simulate_tell(la, st, x, m)
            )
        states, fitness = self._tell[lanes](asked_states, xs, masks)
        rows = self._rows(used, xs, masks, fitness)
        return states, rows, lanes

    def _rows(self, used, xs, masks, fitness) -> pd.DataFrame:
        frames = []
        for g, u, x, m, f in zip(self.groups, used, xs, masks, fitness, strict=True):
            m = np.asarray(m)
            r, c = np.nonzero(m)
            if not len(r):
                continue
            index = u[:, None] + np.cumsum(m, axis=1) - 1
            fit = np.asarray(f, np.float64)[r, c]
            frames.append(
                pd.DataFrame(
                    {
                        "learner": g.learner,
                        "robot": [self.runs[g.runs[i]].robot for i in r],
                        "repetition": [self.runs[g.runs[i]].repetition for i in r],
                        "evaluation": index[r, c].astype(np.int64),
                        "fitness": fit,
                        "unstable": ~np.isfinite(fit),
                        "params": list(np.asarray(x, np.float64)[r, c]),
                    }
                )
            )
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()

    def evaluations(self, states: list[Any]) -> int:
        """Evaluations told so far, over all runs."""
        return int(sum(np.sum(np.asarray(s.progress.used)) for s in states))

    def finished(self, states: list[Any]) -> int:
        """Runs that have spent their budget."""
        return int(sum(np.sum(np.asarray(s.progress.used) >= self.cfg.budget) for s in states))
