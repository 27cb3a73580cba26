"""PPO runs (Brax) for robots x repetitions into a results directory for `lsevo report`.

    python experiments/rl.py experiments/rl.toml --out results/rl [--max-minutes 9] [--shard I/N]
    lsevo report results/cpg results/rl --out results/report   # beside BO, NIPES, RevDE

The TOML file (experiments/rl.toml):

    [experiment]                 # required
    robots = ["spider", ...]     # or "suite"
    repetitions = 10
    budget = 300                 # episodes of experience per run (trials per CPG run)
    trial_seconds = 60.0         # episode length (trial length)
    seed = 0
    [ppo]                        # optional: lsevo.rl.ppo.PPOConfig fields
    [simulation]                 # optional: lsevo.sim.config.SimConfig overrides, checked
                                 # by lsevo.experiment.config.shared as an experiment's are

A run (robot, repetition) is one PPO training, its key `lsevo.engine.run_key` of the seed
and ("ppo", robot, repetition). A finished run is stored as runs/<part>.json (final policy
speed, wall time) and then evaluations/<part>.parquet, the commit point: a rerun skips the
runs stored and starts the others afresh. With --max-minutes no run starts unless the
slowest run so far still fits in the time left. --shard I/N runs every N-th run from the I-th
(one process per GPU, e.g. CUDA_VISIBLE_DEVICES=I, all writing to one --out). The table at
the end covers every stored run.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np

from lsevo import runtime
from lsevo.engine import RunId, run_key
from lsevo.experiment import config, runner
from lsevo.rl import ppo
from lsevo.rl.envs import RobotEnv
from lsevo.robots import suite
from lsevo.runtime import checks
from lsevo.store import files, results

RUNS = "runs"


@dataclass(frozen=True)
class Config:
    """What to run: PPO on robots x repetitions, each run `budget` episodes of experience."""

    robots: tuple[str, ...]
    repetitions: int
    budget: int
    shared: config.Shared  # the trial and [simulation] (no learners' settings, lanes)
    seed: int = 0
    ppo: ppo.PPOConfig = field(default_factory=ppo.PPOConfig)

    def to_dict(self) -> dict[str, Any]:
        """The manifest's config: the engine's layout, so `lsevo report` merges the two."""
        return {
            "experiment": {
                "learners": [ppo.LEARNER],
                "robots": list(self.robots),
                "repetitions": self.repetitions,
                "budget": self.budget,
                "trial_seconds": self.shared.trial_seconds,
                "seed": self.seed,
            },
            "learners": {ppo.LEARNER: self.ppo.to_dict()},
            "simulation": self.shared.simulation,
        }


def load(path: str | Path) -> Config:
    """Read and check the TOML file; ValueError naming the file and what is wrong."""
    data = config.read_toml(path)
    exp = data.get("experiment", {})
    unknown = (set(data) - {"experiment", "ppo", "simulation"}) | (
        set(exp) - {"robots", "repetitions", "budget", "trial_seconds", "seed"}
    )
    if unknown:
        raise ValueError(f"{path}: unknown section(s) or key(s) {sorted(unknown)}")
    missing = [
        key for key in ("robots", "repetitions", "budget", "trial_seconds") if key not in exp
    ]
    if missing:
        raise ValueError(f"{path}: [experiment] lacks {', '.join(missing)}")
    names = suite.names() if exp.get("robots") == "suite" else exp.get("robots", [])
    seconds = exp["trial_seconds"]
    shared = config.shared(data, str(path), seconds, "experiment.trial_seconds", engine=())
    try:
        cfg = Config(
            robots=checks.names("experiment.robots", list(names)),
            repetitions=checks.positive_integer("experiment.repetitions", exp["repetitions"]),
            budget=checks.positive_integer("experiment.budget", exp["budget"]),
            shared=shared,
            seed=checks.integer("experiment.seed", exp.get("seed", 0), 0),
            ppo=ppo.PPOConfig.from_dict(data.get("ppo", {})),
        )
        for name in cfg.robots:
            suite.resolve(name)
        cfg.ppo.check(cfg.budget, shared.periods)
    except (ValueError, TypeError, LookupError) as e:
        raise ValueError(f"{path}: {e.args[0] if e.args else e}") from e
    return cfg


def part(robot: str, repetition: int) -> str:
    """The run's file name: the robot's name where it is a plain one, else a hash of it."""
    plain = re.fullmatch(r"[A-Za-z0-9]+", robot)
    name = robot if plain else f"body{zlib.crc32(robot.encode()):08x}"
    return f"{ppo.LEARNER}-{name}-{repetition:03d}"


def stored(out: Path, robot: str, repetition: int) -> dict[str, Any] | None:
    """The summary of a stored run (its evaluations written), or None."""
    name = part(robot, repetition)
    if not (out / results.EVALUATIONS / f"{name}{results.SUFFIX}").exists():
        return None
    return json.loads((out / RUNS / f"{name}.json").read_text())


def run_one(cfg: Config, env: RobotEnv, robot: str, repetition: int, out: Path) -> float:
    """Train, then store the run (summary, then evaluations); its wall time in seconds."""
    started = time.perf_counter()
    key = run_key(cfg.seed, RunId(ppo.LEARNER, robot, repetition))
    run = ppo.train(env, cfg.ppo, cfg.budget, key)
    wall = time.perf_counter() - started
    summary = {
        "robot": robot,
        "repetition": repetition,
        "best_speed": files.json_value(np.nanmax(run.speeds, initial=-np.inf)),
        "final_speed": files.json_value(run.final_speed),
        "unstable_episodes": int(np.isnan(run.speeds).sum()),
        "wall_s": wall,
        "device": str(jax.devices()[0]),
    }
    name = part(robot, repetition)
    files.write_json(out / RUNS / f"{name}.json", summary)
    results.write_evaluations(out, ppo.evaluations(run, robot, repetition), name)
    return wall


def _mean(runs: list[dict[str, Any]], key: str) -> float:
    """Mean of a summary entry over runs, None (NaN) left out; NaN without any."""
    values = [run[key] for run in runs if run[key] is not None]
    return float(np.mean(values)) if values else float("nan")


def table(cfg: Config, out: Path) -> str:
    """Per robot: stored runs, MBF (mean best episode), final policy speed, wall per run."""
    lines = [f"{'robot':<12} {'runs':>5} {'MBF':>7} {'final':>7} {'wall s':>7}   (speeds cm/s)"]
    for robot in cfg.robots:
        runs = [s for r in range(cfg.repetitions) if (s := stored(out, robot, r))]
        lines.append(
            f"{robot:<12} {len(runs):>2}/{cfg.repetitions:<2} {_mean(runs, 'best_speed'):>7.3f} "
            f"{_mean(runs, 'final_speed'):>7.3f} {_mean(runs, 'wall_s'):>7.1f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the PPO runs of a config into --out, then print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("config", help="TOML file (experiments/rl.toml)")
    parser.add_argument("--out", required=True, help="results directory")
    parser.add_argument("--max-minutes", type=float, default=float("inf"))
    parser.add_argument(
        "--shard", default="0/1", help="I/N: this process's share, runs I, I + N, ... (0/1: all)"
    )
    args = parser.parse_args(argv)
    shard, shards = map(int, args.shard.split("/"))
    runtime.setup()
    out = Path(args.out)
    try:
        cfg = load(args.config)
        runner.open_directory(cfg, out)
    except (OSError, ValueError) as e:  # config.ConfigError is a ValueError
        print(f"rl.py: error: {e}", file=sys.stderr)
        return 2
    runs = [(robot, r) for robot in cfg.robots for r in range(cfg.repetitions)][shard::shards]
    done = [s for robot, r in runs if (s := stored(out, robot, r))]
    slowest = max((s["wall_s"] for s in done), default=0.0)
    started, envs, stopped = time.perf_counter(), {}, False
    for robot, repetition in runs:
        if stored(out, robot, repetition):
            continue
        if slowest > args.max_minutes * 60 - (time.perf_counter() - started):
            stopped = True
            break
        if robot not in envs:
            body = suite.resolve(robot)[1]
            envs = {robot: RobotEnv(body, cfg.shared.sim, cfg.shared.trial_seconds)}
        wall = run_one(cfg, envs[robot], robot, repetition, out)
        slowest = max(slowest, wall)
        print(f"{robot} repetition {repetition}: {wall:.1f} s", file=sys.stderr, flush=True)
    print(table(cfg, out))
    if stopped:
        print(f"stopped by --max-minutes {args.max_minutes:g}; rerun to resume", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
