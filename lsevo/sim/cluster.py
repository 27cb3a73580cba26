"""MuJoCo C trials spread over a Dask cluster of CPU machines (`[engine] cluster`, impl "c").

A tick's trials are independent, so the engine hands them out as tasks and the learners stay
in the driver process: a task is one robot's controllers, SETPOINT_ROWS at most (the shape the
local path computes set-points in, so a trial gives bitwise the same speed on a worker as on
this machine); a worker builds the robot's model from its compact notation (cached), computes
the set-points in JAX and steps MuJoCo C on its own threads.

Dask (`dask.distributed`) rather than Ray: it is pure Python, a cluster is one scheduler
address (`dask scheduler` / `dask worker` on the machines, or dask-jobqueue under Slurm or
PBS), and `LocalCluster` gives a cluster of processes for tests; Ray would bring a large native
runtime for what is a map of independent tasks.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import numpy as np

from lsevo.robots.body import Module, parse
from lsevo.robots.body import format as notation
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model


def connect(address: str) -> Any:
    """A Dask client: "local:N" starts a cluster of N worker processes on this machine (one
    thread each); otherwise a scheduler address ("tcp://host:8786") or a scheduler file."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError(
            '[engine] cluster needs Dask\'s distributed: pip install "lsevo[cluster]"'
        ) from None
    if address.startswith("local:"):
        workers = int(address.split(":", 1)[1])
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
        return Client(cluster)
    if address.endswith(".json"):
        return Client(scheduler_file=address)
    return Client(address)


@cache
def _robot(body: str, rule: cpg.Rule, cfg: SimConfig) -> tuple[Any, cpg.Network]:
    """A worker's model and network of a body in compact notation, built once."""
    tree = parse(body)
    return mj_model(tree, cfg), cpg.network(tree, rule)


def _task(
    body: str, rule: cpg.Rule, cfg: SimConfig, periods: int, params: np.ndarray
) -> np.ndarray:
    """Speeds (cm/s) of one chunk of controllers on a worker, on its threads."""
    from lsevo.sim.trial import speeds_c_many

    model, net = _robot(body, rule, cfg)
    return speeds_c_many([(model, net, params)], cfg, periods)[0]


def speeds(
    client: Any,
    jobs: Sequence[tuple[Module, str, np.ndarray]],
    cfg: SimConfig,
    periods: int,
) -> list[np.ndarray]:
    """Speeds (cm/s, NaN if unstable) of each job's controllers (body, neighbour rule,
    params (B, d)) stepped by MuJoCo C on the cluster's workers, as `speeds_c_many` gives them."""
    from lsevo.sim.trial import SETPOINT_ROWS

    futures = []
    for body, rule, params in jobs:
        text = notation(body)
        futures.append(
            [
                client.submit(
                    _task, text, rule, cfg, periods, params[i : i + SETPOINT_ROWS], pure=False
                )
                for i in range(0, len(params), SETPOINT_ROWS)
            ]
        )
    return [np.concatenate(client.gather(chunks)) if chunks else np.zeros(0) for chunks in futures]
