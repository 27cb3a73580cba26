"""The plan of a TOML experiment (lsevo.engine.plan.Plan), assembled from its parsed config (the
bodies and SimConfig resolved when it was read): its runs of learners x robots x repetitions,
each keyed by the seed and its identity alone."""

from __future__ import annotations

from lsevo.engine.plan import Plan, Robot, Run, RunId, run_key
from lsevo.experiment.config import ExperimentConfig
from lsevo.sim import backend
from lsevo.sim.config import Impl


def experiment(cfg: ExperimentConfig, impl: Impl | None = None) -> Plan:
    """The plan of a TOML experiment: learners x robots x repetitions in that order, each run
    keyed by `run_key(cfg.seed, run)`; `impl` replaces the config's simulator (a resumed
    experiment keeps the one it started with)."""
    shared = cfg.shared
    ids = [
        (learner, r, rep)
        for learner in cfg.learners
        for r in range(len(cfg.robots))
        for rep in range(cfg.repetitions)
    ]
    return Plan(
        robots=tuple(Robot(name, body) for name, body in zip(cfg.robots, cfg.bodies, strict=True)),
        runs=tuple(
            Run(learner, r, rep, run_key(cfg.seed, RunId(learner, cfg.robots[r], rep)))
            for learner, r, rep in ids
        ),
        sim=backend.resolved(shared.sim, impl),
        periods=shared.periods,
        trial_seconds=shared.trial_seconds,
        budget=cfg.budget,
        learners=shared.learners,
        neighbours=shared.neighbours,
        lanes=shared.lanes,
    )
