"""The experiment engine: every learning run of an experiment advances together, tick by tick.

The engine runs a `Plan` (lsevo.engine.plan), built once by its caller: runs (learner,
robot, repetition, PRNG key), the resolved SimConfig, the trial's periods, the learners'
settings and the lane settings. It builds the plan's simulator once (lsevo.sim.simulators,
which one `SimConfig.impl` names) and groups the runs by (learner, parameter count, batch of
the simulator): each group's learner states are stacked and vmapped. One tick:

1. `ask`: every group asks its learner (one jitted call for all groups);
2. `simulate`: for each batch of bodies, the real requests of all its runs are compacted into
   lanes (as many as the simulator asks for: on MJX a power of two >= the number of requests,
   so runs that have finished stop using lanes) and simulated in one call of the simulator;
3. `tell`: the speeds are scattered back and every run tells its learner (one jitted call
   per lane count).

A tick gives back its evaluations as host arrays (`Evaluations`: run, index in the run, speed
in the dtype the simulator produced, parameters); its caller stores them (`Engine.rows`, the
results store's rows) or reads them (lsevo.learn). The host only loops over ticks, stores,
checkpoints the learner states and shows progress. Run states live on a 1-D device mesh
("runs" axis, lsevo.runtime.hosts) when several devices are visible; results do not depend
on the number of devices. Under `jax.distributed` (one process per host) the mesh spans every
host's devices and every process runs the same ticks; host copies (`to_host`) gather the
shards of all processes.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from lsevo import learners
from lsevo.engine.plan import Plan, RunId, typed_key
from lsevo.learners import Strategy
from lsevo.runtime.hosts import Devices, put, to_host
from lsevo.sim import simulators
from lsevo.store import results


@dataclass(frozen=True)
class Group:
    """Runs of one learner on robots of one parameter count in one batch of the simulator."""

    learner: str
    num_dims: int
    sim: int  # index of the batch
    runs: tuple[int, ...]  # indices into Engine.runs
    robot_slots: np.ndarray  # (runs,) each run's robot index inside the batch
    strategy: Strategy


class Evaluations(NamedTuple):
    """One tick's evaluations on the host, group by group, each group's rows in the order its
    runs asked for them: entry i is evaluation index[i] of run run[i] (an index into
    Engine.runs), with speed fitness[i] (cm/s, NaN if unstable; as the simulator produced it,
    not rounded to the learners' dtype) and parameter vector params[i] (its run's dimension)."""

    run: np.ndarray  # (n,) int64
    index: np.ndarray  # (n,) int64, from 0 in each run
    fitness: np.ndarray  # (n,)
    params: list[np.ndarray]


def _where_asked(asked: jax.Array, told: Any, state: Any) -> Any:
    """Told states for runs that asked this tick; the others keep their state (finished runs)."""
    return jax.tree.map(
        lambda new, old: jnp.where(asked.reshape((-1,) + (1,) * (new.ndim - 1)), new, old),
        told,
        state,
    )


class PhaseClock:
    """Wall seconds per phase of a tick, added into `timer` (None: no timing, no waiting).
    Timing waits for each phase's results, so phases that would overlap run one by one."""

    def __init__(self, timer: dict[str, float] | None):
        self.timer, self.last = timer, time.perf_counter()

    def __call__(self, phase: str, results: Any = None) -> None:
        if self.timer is None:
            return
        jax.block_until_ready(results)
        now = time.perf_counter()
        self.timer[phase] = self.timer.get(phase, 0.0) + now - self.last
        self.last = now


class Engine:
    """A plan's runs, grouped for the device, and its jitted tick functions."""

    def __init__(self, plan: Plan):
        """The engine of `plan` (lsevo.engine.plan): its simulator and batches, its groups
        of runs (learner, parameter count, batch) with their stacked keys."""
        self.plan = plan
        self.sim = plan.sim
        self.devices = Devices()
        self.simulator = simulators.build(
            plan.sim,
            plan.periods,
            [robot.name for robot in plan.robots],
            [robot.body for robot in plan.robots],
            plan.neighbours,
            plan.lanes,
            plan.layout,
            devices=self.devices,
        )
        where, batches = self.simulator.where, self.simulator.batches
        self.periods = plan.periods
        self.runs: list[RunId] = [plan.run_id(run) for run in plan.runs]
        dims = [batches[b].nets[slot].num_params for b, slot in where]
        self.dims = [dims[run.robot] for run in plan.runs]  # each run's parameter count
        keys: dict[tuple[str, int, int], list[int]] = {}
        for i, run in enumerate(plan.runs):
            keys.setdefault((run.learner, dims[run.robot], where[run.robot][0]), []).append(i)
        self.groups = [
            Group(
                learner,
                d,
                s,
                tuple(members),
                np.array([where[plan.runs[i].robot][1] for i in members], np.int32),
                learners.build(learner, plan.learners[learner], d, plan.budget),
            )
            for (learner, d, s), members in keys.items()
        ]
        self.max_ticks = max(g.strategy.max_ticks for g in self.groups)
        # groups_of[s]: indices of the groups simulated in batch s
        self.groups_of = [
            [k for k, g in enumerate(self.groups) if g.sim == s] for s in range(len(batches))
        ]
        run_keys = [typed_key(run.key) for run in plan.runs]
        self._keys = [jnp.stack([run_keys[i] for i in g.runs]) for g in self.groups]
        self.ask = jax.jit(self._ask_all)
        self._scatter_tell = jax.jit(self._told)  # traced anew where other batches ran
        self._gather: dict[tuple[int, ...], Any] = {}  # the jitted _lanes per lane counts

    def place(self, states: list[Any]) -> list[Any]:
        """Put each group's stacked states on the device mesh (run axis sharded)."""
        shardings = [self.devices.sharding(len(g.runs)) for g in self.groups]
        return [
            jax.tree.map(lambda x, sh=sh: put(x, sh), s)
            for sh, s in zip(shardings, states, strict=True)
        ]

    # --- the tick ---------------------------------------------------------------------

    def init(self, x0: Sequence[Any] | None = None) -> list[Any]:
        """Every group's stacked learner states; `x0[i]` (a point of [0, 1]^d, or None for
        none) seeds run i's learner (see "initial point" in lsevo.learners.base)."""
        points = [None] * len(self.runs) if x0 is None else list(x0)
        if len(points) != len(self.runs):
            raise ValueError(f"got {len(points)} initial points for {len(self.runs)} runs")
        states = []
        for g, keys in zip(self.groups, self._keys, strict=True):
            rows = jnp.stack(
                [
                    jnp.full(g.num_dims, jnp.nan) if points[i] is None else jnp.asarray(points[i])
                    for i in g.runs
                ]
            )
            init_keys = jax.vmap(lambda k: jax.random.fold_in(k, 0))(keys)
            states.append(jax.vmap(g.strategy.init)(init_keys, rows))
        return self.place(states)

    def _ask_all(self, states: list[Any], tick: jax.Array):
        """Every group asks: (xs, masks, states, requests per batch); jitted as `ask`."""
        out = []
        for g, keys, state in zip(self.groups, self._keys, states, strict=True):
            tick_keys = jax.vmap(lambda k: jax.random.fold_in(k, tick + 1))(keys)
            out.append(jax.vmap(g.strategy.ask)(tick_keys, state))
        xs, masks, states = zip(*out, strict=True)
        counts = jnp.stack([sum(masks[k].sum() for k in members) for members in self.groups_of])
        return list(xs), list(masks), list(states), counts

    def _lanes(self, lanes: tuple[int, ...], xs, masks):
        """Per batch with requests: (robot slots, parameter rows) of its first
        lanes[s] real requests, lanes sharded over the devices, and the rows they came from
        (for `_told`); jitted per lane counts."""
        out = []
        for s, count in enumerate(lanes):
            if not count:
                out.append(None)
                continue
            sim, members = self.simulator.batches[s], self.groups_of[s]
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
            order = jnp.argsort(~valid, stable=True)[:count]  # real requests first, in order
            sharding = self.devices.sharding(count)
            out.append(
                (
                    jax.lax.with_sharding_constraint(slots[order], sharding),
                    jax.lax.with_sharding_constraint(params[order], sharding),
                    order,
                )
            )
        return out

    def _told(self, states, xs, masks, orders, speeds):
        """The told states: every group's fitness rows from the lanes' speeds (lane i of
        batch s ran row orders[s][i]), in the learners' dtype, told to its learner."""
        fitness: list[Any] = [None] * len(self.groups)
        for s, members in enumerate(self.groups_of):
            rows = jnp.full(sum(masks[k].size for k in members), jnp.nan)
            if orders[s] is not None:
                rows = rows.at[orders[s]].set(speeds[s])
            start = 0
            for k in members:
                size = masks[k].size
                fitness[k] = rows[start : start + size].reshape(masks[k].shape)
                start += size
        return self.tell(states, xs, masks, fitness)

    def tell(self, states: list[Any], xs, masks, fitness) -> list[Any]:
        """Every run that asked tells its learner the fitness of its rows."""
        return [
            _where_asked(mask.any(axis=1), jax.vmap(g.strategy.tell)(state, x, f), state)
            for g, state, x, mask, f in zip(self.groups, states, xs, masks, fitness, strict=True)
        ]

    def tick(self, states: list[Any], tick: int, timer: dict[str, float] | None = None):
        """One ask / simulate / tell round: (states, the tick's `Evaluations`, the trials each
        batch's simulator ran: on MJX its lanes, on MuJoCo C the requests). With a `timer`,
        adds the wall seconds of each phase (ask, lanes, simulate, tell, evaluations) into
        it."""
        clock = PhaseClock(timer)
        used = to_host([s.progress.used for s in states])
        xs, masks, asked_states, counts = self.devices.call(self.ask, states, jnp.int32(tick))
        counts = [int(c) for c in to_host(counts)]
        lanes = tuple(
            self.simulator.lanes(c, sum(masks[k].size for k in g))
            for c, g in zip(counts, self.groups_of, strict=True)
        )
        clock("ask")
        if lanes not in self._gather:
            self._gather[lanes] = jax.jit(partial(self._lanes, lanes))
        requests = self.devices.call(self._gather[lanes], xs, masks)
        clock("lanes", requests)
        speeds = [
            None if r is None else self.simulator.simulate(s, r[0], r[1], c)
            for s, (r, c) in enumerate(zip(requests, counts, strict=True))
        ]
        clock("simulate", speeds)
        orders = [None if r is None else r[2] for r in requests]
        states = self.devices.call(self._scatter_tell, asked_states, xs, masks, orders, speeds)
        clock("tell", states)
        evaluations = self._evaluations(used, *to_host((xs, masks, speeds)), counts)
        clock("evaluations")
        ran = tuple(self.simulator.ran(c, n) for c, n in zip(counts, lanes, strict=True))
        return states, evaluations, ran

    def _evaluations(self, used, xs, masks, speeds, counts) -> Evaluations:
        """The tick's evaluations from host copies of the asked rows and the lanes' speeds.
        A batch's lanes hold its real requests first, in the order of its groups' rows
        (`_lanes`), so its first counts[s] speeds are those rows' fitness, unscattered and
        in the simulator's dtype."""
        fitness: list[np.ndarray] = [np.zeros(0)] * len(self.groups)
        for s, members in enumerate(self.groups_of):
            real = np.asarray(speeds[s])[: counts[s]] if counts[s] else np.zeros(0)
            ends = np.cumsum([int(np.sum(masks[k])) for k in members])
            for k, part in zip(members, np.split(real, ends[:-1]), strict=True):
                fitness[k] = part
        run, index, params = [], [], []
        for g, u, x, m in zip(self.groups, used, xs, masks, strict=True):
            m = np.asarray(m)
            r, c = np.nonzero(m)
            run.append(np.asarray(g.runs, np.int64)[r])
            index.append((u[:, None] + np.cumsum(m, axis=1) - 1)[r, c].astype(np.int64))
            params += list(np.asarray(x)[r, c])
        return Evaluations(
            run=np.concatenate(run),
            index=np.concatenate(index),
            fitness=np.concatenate(fitness),
            params=params,
        )

    def rows(self, evaluations: Evaluations) -> pd.DataFrame:
        """The evaluations as rows of the results store (`lsevo.store.results.rows`)."""
        return results.rows(
            self.runs, evaluations.run, evaluations.index, evaluations.fitness, evaluations.params
        )

    def evaluations(self, states: list[Any]) -> int:
        """Evaluations told so far, over all runs."""
        return int(sum(np.sum(u) for u in to_host([s.progress.used for s in states])))

    def finished(self, states: list[Any]) -> int:
        """Runs that have spent their budget."""
        used = to_host([s.progress.used for s in states])
        return int(sum(np.sum(u >= self.plan.budget) for u in used))
