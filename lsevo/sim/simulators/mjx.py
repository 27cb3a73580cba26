"""MJX (impls "jax" and "warp"): the lanes of a padded batch in one jitted, vmapped call.

A batch is a padded union of its bodies (lsevo.sim.padded) with their CPG wirings padded to
the union's hinges and to 8 * 2^k coupling pairs, so that batches of one layout and robot
count share every shape. The jitted simulation (`MjxJax.simulation`) is one per (simulator,
SimConfig, periods), shared by every engine: the padded models are its arguments, so another
engine whose batch has the same layout reuses its compiled code.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from lsevo.robots.body import Module
from lsevo.runtime.hosts import Devices
from lsevo.sim import backend, cpg, padded
from lsevo.sim.config import SimConfig
from lsevo.sim.simulators.base import Batch, Bodies, Lanes, lane_count, where
from lsevo.sim.trial import rollout
from lsevo.sim.union import Layout, group


@dataclass(frozen=True)
class MjxBatch(Batch):
    """Bodies simulated together on MJX: their padded batch and stacked CPG wirings."""

    batch: padded.PaddedBatch | None = None
    wiring: cpg.Wiring | None = None  # stacked, leading axis = robot; width = union's hinges
    hinge_index: np.ndarray | None = None  # (robots, union hinges) padded with nu


def _stack(trees: Sequence[Any]) -> Any:
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *trees)


def mjx_batch(
    names: Sequence[str],
    bodies: Sequence[Module],
    cfg: SimConfig,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
    base: Layout | None = None,
) -> MjxBatch:
    """The padded batch of these bodies (grown from layout `base` where given), its wirings
    padded to the union's hinges and to 8 * 2^k pairs."""
    nets = tuple(cpg.network(body, rule) for body in bodies)
    batch = padded.build(bodies, cfg, base)
    hinges, pairs = batch.num_actuators, lane_count(max(1, *(len(n.pairs) for n in nets)))
    index = np.full((len(bodies), hinges), hinges, np.int32)
    index[:, : batch.max_hinges] = batch.hinge_index
    return MjxBatch(
        robots=tuple(names),
        nets=nets,
        max_params=hinges + pairs,
        batch=batch,
        wiring=_stack([cpg.wiring(n, hinges, pairs) for n in nets]),
        hinge_index=index,
    )


class MjxJax:
    """Lanes on MJX's JAX implementation: every lane of a batch in one compiled call, their
    count padded to `lane_count` (each count compiles once)."""

    title: ClassVar[str] = "MJX"
    compiles: ClassVar[bool] = True

    def __init__(
        self,
        cfg: SimConfig,
        periods: int,
        bodies: Bodies,
        groups: Sequence[Sequence[int]],
        lanes: Lanes,
        devices: Devices,
    ) -> None:
        """ValueError for a Dask cluster, which only MuJoCo C's trials are spread over."""
        if lanes.cluster is not None:
            raise ValueError(f"[engine] cluster spreads MuJoCo C trials: impl is {cfg.impl!r}")
        self.cfg, self.periods, self.growth, self.devices = cfg, periods, lanes.lane_growth, devices
        self.on_host_cpu = backend.on_host_cpu(cfg, lanes)
        self.where = where(groups, len(bodies.bodies))
        self.batches = tuple(
            mjx_batch(
                [bodies.names[i] for i in g],
                [bodies.bodies[i] for i in g],
                cfg,
                bodies.rule,
                bodies.layout,
            )
            for g in groups
        )
        self._run = self.simulation(cfg, periods)
        self._args = cache(self._placed)  # per (batch, lanes of its reset data)

    @staticmethod
    def groups(bodies: Bodies, cfg: SimConfig, max_waste: float) -> list[list[int]]:
        """One batch of every body grown from the layout where there is one, else the groups
        of `lsevo.sim.union.group`."""
        if bodies.layout is not None:
            return [list(range(len(bodies.bodies)))]
        return group(bodies.bodies, cfg, max_waste)

    @staticmethod
    def worlds(mx: Any, data0: Any, slots: jax.Array) -> Callable[[jax.Array], tuple[Any, Any]]:
        """A lane's (model, reset data) from its robot slot: robot slot of the stacked ones."""

        def world(slot: jax.Array) -> tuple[Any, Any]:
            pick = lambda tree: jax.tree.map(lambda a: a[slot], tree)  # noqa: E731
            return pick(mx), pick(data0)

        return world

    @staticmethod
    def data_lanes(lanes: int) -> int:
        """Lanes the reset data is sized for: none (it holds one state per robot)."""
        return 0

    @staticmethod
    def args(sim: MjxBatch, lanes: int) -> tuple[Any, ...]:
        """(model, reset data, wiring, hinge index), as `simulation` takes them."""
        return sim.batch.mjx_model, sim.batch.data0, sim.wiring, sim.hinge_index

    @classmethod
    @cache
    def simulation(cls, cfg: SimConfig, periods: int) -> Any:
        """The jitted simulation of lanes: (model, data0, wiring, hinge_index, slots, params)
        -> speeds (cm/s), lane i running params[i] on robot slots[i] of a padded batch
        (stacked arguments, `args`)."""

        def lanes(mx, data0, wiring, hinge_index, slots, params):
            world = cls.worlds(mx, data0, slots)

            def lane(slot, p):
                model, d0 = world(slot)
                pick = lambda tree: jax.tree.map(lambda a: a[slot], tree)  # noqa: E731
                return rollout(model, d0, pick(wiring), hinge_index[slot], cfg, periods, p)

            return jax.vmap(lane)(slots, params)

        return jax.jit(lanes)

    def _placed(self, batch: int, lanes: int) -> tuple[Any, ...]:
        """Batch `batch`'s simulation arguments (reset data for `lanes` lanes), on every device."""
        return self.devices.replicate(self.args(self.batches[batch], lanes))

    def lanes(self, requests: int, rows: int) -> int:
        """The smallest 8 * lane_growth^k lanes that hold the requests."""
        return lane_count(requests, self.growth)

    def ran(self, requests: int, lanes: int) -> int:
        """Every lane, idle ones included."""
        return lanes

    def simulate(self, batch: int, slots: Any, params: Any, count: int) -> jax.Array:
        """Speeds (float32) of every lane, in one compiled call."""
        args = self._args(batch, self.data_lanes(len(slots)))
        return self.devices.call(self._run, *args, jnp.asarray(slots), params)


class MjxWarp(MjxJax):
    """Lanes on MJX over MuJoCo Warp: one Warp model of the batch, its per-robot fields
    gathered along the lanes once per call (lsevo.sim.backend.lane_model), and contact buffers
    sized for the lane count."""

    title: ClassVar[str] = "MJX on MuJoCo Warp"

    def __init__(
        self,
        cfg: SimConfig,
        periods: int,
        bodies: Bodies,
        groups: Sequence[Sequence[int]],
        lanes: Lanes,
        devices: Devices,
    ) -> None:
        """RuntimeError where MuJoCo Warp is not installed."""
        backend.check_available(cfg.impl)
        super().__init__(cfg, periods, bodies, groups, lanes, devices)

    @staticmethod
    def worlds(mx: Any, data0: Any, slots: jax.Array) -> Callable[[jax.Array], tuple[Any, Any]]:
        """Every lane shares the gathered model; its reset data is the Warp data with its
        robot's qpos0."""
        mx, (data0, qpos0) = backend.lane_model(mx, slots), data0
        return lambda slot: (mx, data0.replace(qpos=qpos0[slot]))

    @staticmethod
    def data_lanes(lanes: int) -> int:
        """Every lane: Warp's data holds one world per lane."""
        return lanes

    @staticmethod
    def args(sim: MjxBatch, lanes: int) -> tuple[Any, ...]:
        """(model, (Warp data sized for the lanes, robots' qpos0), wiring, hinge index)."""
        mx = sim.batch.mjx_model
        qpos0 = np.stack([m.qpos0 for m in sim.batch.mj_models]).astype(np.float32)
        data0 = backend.reset_data(sim.batch.mj_models[0], mx, lanes)
        return mx, (data0, qpos0), sim.wiring, sim.hinge_index
