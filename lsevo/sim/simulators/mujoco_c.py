"""MuJoCo's C simulator (impl "c"): each lane steps its robot's own model on a thread pool, or
on the workers of a Dask cluster (lsevo.sim.cluster), from set-points computed in JAX."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import mujoco
import numpy as np

from lsevo.robots.body import Module
from lsevo.runtime.hosts import Devices, to_host
from lsevo.sim import backend, cluster, cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.simulators.base import Batch, Bodies, Lanes, where
from lsevo.sim.trial import speeds_c_many


@dataclass(frozen=True)
class CBatch(Batch):
    """Bodies stepped together on MuJoCo C: each body's own model and network, no padding."""

    models: tuple[mujoco.MjModel, ...] = ()
    bodies: tuple[Module, ...] = ()  # what a cluster's workers build
    rule: cpg.Rule = cpg.DEFAULT_RULE  # the CPG neighbour rule of `nets`


def c_batch(
    names: Sequence[str], bodies: Sequence[Module], cfg: SimConfig, rule: cpg.Rule
) -> CBatch:
    """The bodies' own models and networks; a row is as wide as the widest body's parameters."""
    nets = tuple(cpg.network(body, rule) for body in bodies)
    models = tuple(mj_model(body, cfg) for body in bodies)
    width = max(n.num_params for n in nets)
    return CBatch(tuple(names), nets, width, models, tuple(bodies), rule)


class MujocoC:
    """The lanes of a tick on MuJoCo C: the real requests alone are stepped, on this host's
    cores or on the cluster of `Lanes.cluster`."""

    title: ClassVar[str] = "MuJoCo C"
    compiles: ClassVar[bool] = False

    def __init__(
        self,
        cfg: SimConfig,
        periods: int,
        bodies: Bodies,
        groups: Sequence[Sequence[int]],
        lanes: Lanes,
        devices: Devices,
    ) -> None:
        """ValueError under jax.distributed, where every process would step the same trials."""
        self.client = None if lanes.cluster is None else cluster.connect(lanes.cluster)
        self.on_host_cpu = backend.on_host_cpu(cfg, lanes)
        if jax.process_count() > 1:
            raise ValueError(
                'impl = "c" steps trials on this host\'s cores; under jax.distributed every '
                "process would repeat them: run one process per host with an MJX impl"
            )
        self.cfg, self.periods, self.threads = cfg, periods, lanes.threads
        self.where = where(groups, len(bodies.bodies))
        self.batches = tuple(
            c_batch([bodies.names[i] for i in g], [bodies.bodies[i] for i in g], cfg, bodies.rule)
            for g in groups
        )

    @staticmethod
    def groups(bodies: Bodies, cfg: SimConfig, max_waste: float) -> list[list[int]]:
        """One batch of every body: nothing is padded, so nothing is gained by splitting."""
        return [list(range(len(bodies.bodies)))]

    def lanes(self, requests: int, rows: int) -> int:
        """Every asked row, so that a tick has one shape (idle lanes cost nothing here)."""
        return requests and rows

    def ran(self, requests: int, lanes: int) -> int:
        """The real requests alone."""
        return requests

    def simulate(self, batch: int, slots: Any, params: Any, count: int) -> np.ndarray:
        """Speeds (float64) of the first `count` lanes, NaN for the others: lane i runs
        params[i] on robot slots[i]'s own model."""
        real = to_host((slots[:count], params[:count]))
        speeds = np.full(len(slots), np.nan)
        speeds[:count] = self._stepped(self.batches[batch], *real)
        return speeds

    def _stepped(self, sim: CBatch, slots: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Speeds of lanes that are all real requests: every lane's trial goes to one pool of
        threads, or to the cluster's workers."""
        lanes = [np.flatnonzero(slots == r) for r in range(len(sim.robots))]
        used = [r for r, i in enumerate(lanes) if len(i)]
        rows = [params[lanes[r], : sim.nets[r].num_params] for r in used]
        if self.client is None:
            jobs = [(sim.models[r], sim.nets[r], p) for r, p in zip(used, rows, strict=True)]
            done = speeds_c_many(jobs, self.cfg, self.periods, self.threads)
        else:
            jobs = [(sim.bodies[r], sim.rule, p) for r, p in zip(used, rows, strict=True)]
            done = cluster.speeds(self.client, jobs, self.cfg, self.periods)
        speeds = np.full(len(slots), np.nan)
        for i, s in zip([lanes[r] for r in used], done, strict=True):
            speeds[i] = s
        return speeds
