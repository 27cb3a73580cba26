"""MuJoCo C trials over a local Dask cluster of processes: the same speeds as on this machine."""

import jax
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("distributed")

from lsevo.engine import Engine  # noqa: E402
from lsevo.experiment import config, plan
from lsevo.robots import suite  # noqa: E402
from lsevo.sim import cluster, cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model  # noqa: E402
from lsevo.sim.trial import SETPOINT_ROWS, num_periods, speeds_c_many  # noqa: E402

C = SimConfig(impl="c")
RUN = """
[experiment]
learners = ["random"]
robots = ["spider", "gecko"]
repetitions = 2
budget = 24
trial_seconds = 0.5
seed = 11
[simulation]
impl = "c"
"""


@pytest.fixture(scope="module")
def client():
    client = cluster.connect("local:2")
    yield client
    client.close()
    client.cluster.close()


def test_a_clusters_speeds_are_this_machines(client):
    jobs, local = [], []
    for name, n in (("gecko", SETPOINT_ROWS + 3), ("spider", 2)):
        body = suite.load(name)
        net = cpg.network(body, "exactly2")
        params = np.asarray(jax.random.uniform(jax.random.key(n), (n, net.num_params)), np.float32)
        jobs.append((body, "exactly2", params))
        local.append((mj_model(body, C), net, params))
    periods = num_periods(0.5, C)
    far = cluster.speeds(client, jobs, C, periods)
    near = speeds_c_many(local, C, periods)
    for a, b in zip(far, near, strict=True):
        np.testing.assert_array_equal(a, b)
    assert len(client.scheduler_info()["workers"]) == 2


def test_an_experiment_on_a_cluster_equals_one_on_this_machine(tmp_path, client):
    path = tmp_path / "run.toml"
    path.write_text(RUN)
    alone = Engine(plan.experiment(config.load(path)))
    path.write_text(RUN + '[engine]\ncluster = "local:2"\n')
    spread = Engine(plan.experiment(config.load(path)))
    assert spread.simulator.client is not None and alone.simulator.client is None
    # a stall of this process's CPU time means a stuck tick only where the trials run here
    assert alone.simulator.on_host_cpu and not spread.simulator.on_host_cpu
    frames = []
    for engine in (alone, spread):
        frame = engine.rows(engine.tick(engine.init(), 0)[1])
        frames.append(frame.assign(params=frame.params.map(tuple)))
    pd.testing.assert_frame_equal(frames[0], frames[1])
    spread.simulator.client.close()
    spread.simulator.client.cluster.close()


def test_a_cluster_only_serves_mujoco_c(tmp_path):
    path = tmp_path / "jax.toml"
    path.write_text(RUN.replace('impl = "c"', 'impl = "jax"') + '[engine]\ncluster = "local:1"\n')
    with pytest.raises(ValueError, match="cluster spreads MuJoCo C trials"):
        Engine(plan.experiment(config.load(path)))
    path.write_text(RUN + "[engine]\ncluster = 3\n")
    with pytest.raises(config.ConfigError, match="engine.cluster must be"):
        config.load(path)
