"""What every batched simulator shares: its batches, its lane counts and its protocol.

A simulator runs lanes: lane i simulates one trial of parameter row params[i] on robot
slots[i] of one of its batches, and gives its speed in cm/s (NaN for an unstable trial).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

from lsevo.robots.body import Module
from lsevo.runtime.hosts import Devices
from lsevo.sim import cpg
from lsevo.sim.config import Lanes, SimConfig
from lsevo.sim.union import Layout


def lane_count(requests: int, growth: int = 2) -> int:
    """Lanes for a number of requests: the smallest 8 * growth^k that holds them, 0 for none.

    Each distinct lane count compiles the simulation once; a larger `growth` means fewer
    compilations (good on a CPU) at the cost of more idle lanes (bad on a GPU).
    """
    lanes = 8
    while lanes < requests:
        lanes *= growth
    return lanes if requests else 0


@dataclass(frozen=True)
class Batch:
    """Bodies simulated together: their names, CPG networks, and the width of a parameter row
    (every body's parameters fit in it, padded with zeros)."""

    robots: tuple[str, ...]
    nets: tuple[cpg.Network, ...]
    max_params: int


@dataclass(frozen=True)
class Bodies:
    """What a simulator is built for: named bodies, their CPG's neighbour rule, and the
    padded layout to grow one batch of them all from (None: the simulator groups them)."""

    names: tuple[str, ...]
    bodies: tuple[Module, ...]
    rule: cpg.Rule = cpg.DEFAULT_RULE
    layout: Layout | None = None


class Simulator(Protocol):
    """A simulator of lanes, built once for a set of bodies:
    ``Simulator(cfg, periods, bodies, groups, lanes, devices)`` simulates trials of `periods`
    control periods with physics `cfg` (impl resolved), bodies.bodies[i] for i in groups[b]
    as batch b, its arrays on `devices`."""

    def __init__(
        self,
        cfg: SimConfig,
        periods: int,
        bodies: Bodies,
        groups: Sequence[Sequence[int]],
        lanes: Lanes,
        devices: Devices,
    ) -> None: ...

    title: ClassVar[str]  # its name in messages
    compiles: ClassVar[bool]  # whether a new batch shape compiles a program first
    on_host_cpu: bool  # whether its trials run on this process's CPU cores
    cfg: SimConfig
    periods: int
    batches: tuple[Batch, ...]
    where: list[tuple[int, int]]  # body i is robot where[i][1] of batch where[i][0]

    @staticmethod
    def groups(bodies: Bodies, cfg: SimConfig, max_waste: float) -> list[list[int]]:
        """The batches (lists of body indices) this simulator runs `bodies` in."""
        ...

    def lanes(self, requests: int, rows: int) -> int:
        """Lanes to simulate `requests` real requests among `rows` asked rows in (0 for none;
        the engine fills at most `rows` of them): one lane count compiles once."""
        ...

    def ran(self, requests: int, lanes: int) -> int:
        """Trials it steps for `requests` real requests in `lanes` lanes."""
        ...

    def simulate(self, batch: int, slots: Any, params: Any, count: int) -> Any:
        """Speeds (cm/s, NaN if unstable) of lanes (slots (L,), params (L, max_params)) of
        batch `batch`, of which the first `count` are real requests; lanes after them may be
        left NaN."""
        ...


def where(groups: Sequence[Sequence[int]], size: int) -> list[tuple[int, int]]:
    """(batch, slot) of each of `size` bodies split into `groups`."""
    found = {i: (b, slot) for b, g in enumerate(groups) for slot, i in enumerate(g)}
    return [found[i] for i in range(size)]
