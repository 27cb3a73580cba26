"""lsevo.sim.simulators: the registry that chooses a simulator, and the engine running any
simulator that follows the protocol, with no other knowledge of it."""

from collections.abc import Sequence

import numpy as np
import pytest

from lsevo.engine import Engine
from lsevo.experiment import config, plan
from lsevo.runtime.hosts import Devices
from lsevo.sim import cpg, simulators
from lsevo.sim.config import IMPLS, Lanes, SimConfig
from lsevo.sim.simulators import Batch, Bodies

TOML = """
[experiment]
learners = ["random"]
robots = ["spider", "gecko", "snake"]
repetitions = 2
budget = 12
trial_seconds = 0.5
seed = 5
[simulation]
impl = "c"
"""


def test_every_simulator_name_has_one_class():
    assert set(simulators.SIMULATORS) == set(IMPLS) - {"auto"}
    assert simulators.kind("jax") is simulators.SIMULATORS["jax"]
    with pytest.raises(ValueError, match="no simulator 'auto'"):
        simulators.kind("auto")


class Fake:
    """A simulator whose speed is a lane's robot slot plus its first parameter: each robot in a
    batch of its own, 3 lanes more than the requests."""

    title, compiles, on_host_cpu = "fake", False, True

    def __init__(
        self,
        cfg: SimConfig,
        periods: int,
        bodies: Bodies,
        groups: Sequence[Sequence[int]],
        lanes: Lanes,
        devices: Devices,
    ) -> None:
        self.cfg, self.periods = cfg, periods
        self.batches = tuple(
            Batch((bodies.names[i],), (cpg.network(bodies.bodies[i], bodies.rule),), 40)
            for (i,) in groups
        )
        self.where = simulators.where(groups, len(bodies.bodies))
        self.simulated: list[tuple[int, int, int]] = []

    @staticmethod
    def groups(bodies: Bodies, cfg: SimConfig, max_waste: float) -> list[list[int]]:
        return [[i] for i in range(len(bodies.bodies))]

    def lanes(self, requests: int, rows: int) -> int:
        return requests + 3 if requests else 0

    def ran(self, requests: int, lanes: int) -> int:
        return lanes

    def simulate(self, batch: int, slots, params, count: int) -> np.ndarray:
        self.simulated.append((batch, len(slots), count))
        return 100.0 * batch + np.asarray(slots) + np.asarray(params)[:, 0]


def test_the_engine_runs_whichever_simulator_the_registry_names(tmp_path, monkeypatch):
    monkeypatch.setitem(simulators.SIMULATORS, "c", Fake)
    path = tmp_path / "fake.toml"
    path.write_text(TOML)
    engine = Engine(plan.experiment(config.load(path)))
    assert isinstance(engine.simulator, Fake)
    _, evaluations, lanes = engine.tick(engine.init(), 0)
    frame = engine.rows(evaluations)
    requests = frame.groupby("robot").size()  # every run's first batch of random points
    robots = ["spider", "gecko", "snake"]
    assert lanes == tuple(requests[r] + 3 for r in robots)
    # (batch, lanes, real requests): the lanes are the rows asked, at most
    simulated = [(b, requests[r], requests[r]) for b, r in enumerate(robots)]
    assert engine.simulator.simulated == simulated
    batch = frame.robot.map(robots.index)
    first = np.array([p[0] for p in frame.params])
    expected = 100.0 * batch + first  # stored in the simulator's dtype (float64 here)
    np.testing.assert_array_equal(frame.fitness.to_numpy(), expected)
