"""The batched simulators: lanes of CPG parameter rows on a set of bodies -> speeds (cm/s).

One module per simulator, each a class that follows `Simulator` (lsevo.sim.simulators.base):
`mujoco_c` (MuJoCo's C simulator on a thread pool or a Dask cluster) and `mjx` (MJX-JAX and
MJX over MuJoCo Warp, jitted and vmapped over padded batches). `SIMULATORS` maps
`SimConfig.impl` to its class, and `build` chooses from it, once. A new simulator is its
module, its line in `SIMULATORS` and its name in `lsevo.sim.config.Impl`.
"""

from __future__ import annotations

from collections.abc import Sequence

from lsevo.robots.body import Module
from lsevo.runtime.hosts import Devices
from lsevo.sim import cpg
from lsevo.sim.config import Impl, SimConfig
from lsevo.sim.simulators.base import Batch, Bodies, Lanes, Simulator, lane_count, where
from lsevo.sim.simulators.mjx import MjxJax, MjxWarp
from lsevo.sim.simulators.mujoco_c import MujocoC
from lsevo.sim.union import Layout

SIMULATORS: dict[str, type[Simulator]] = {"c": MujocoC, "jax": MjxJax, "warp": MjxWarp}

__all__ = ["SIMULATORS", "Batch", "Bodies", "Lanes", "Simulator", "build", "lane_count", "where"]


def kind(impl: Impl) -> type[Simulator]:
    """The simulator class of a resolved impl; ValueError for "auto" or an unknown name."""
    try:
        return SIMULATORS[impl]
    except KeyError:
        raise ValueError(
            f"no simulator {impl!r} (resolve 'auto' first: lsevo.sim.backend.resolved); "
            f"choose one of {', '.join(SIMULATORS)}"
        ) from None


def build(
    cfg: SimConfig,
    periods: int,
    names: Sequence[str],
    bodies: Sequence[Module],
    rule: cpg.Rule = cpg.DEFAULT_RULE,
    lanes: Lanes | None = None,
    layout: Layout | None = None,
    groups: Sequence[Sequence[int]] | None = None,
    devices: Devices | None = None,
) -> Simulator:
    """The simulator `cfg.impl` (resolved) names, for trials of `periods` control periods of
    these named bodies: in `groups` (lists of body indices, one batch each) where given, else
    in the simulator's own batches (`Simulator.groups`; on MJX one batch grown from `layout`
    where there is one), with the lane settings `lanes` (default `Lanes()`); its arrays on
    `devices` (default: every visible device)."""
    cls, lanes = kind(cfg.impl), Lanes() if lanes is None else lanes
    these = Bodies(tuple(names), tuple(bodies), rule, layout)
    chosen = cls.groups(these, cfg, lanes.max_waste) if groups is None else groups
    return cls(cfg, periods, these, chosen, lanes, Devices() if devices is None else devices)
