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
and ("ppo", robot, repetition). A finished run is stored as evaluations/<part>.parquet and then
runs/<part>.json (final policy speed, wall time), its commit record, in the resumable-directory
protocol of lsevo.store.directory: one process writes a directory, holding its lock (a second
one is refused, naming the first); a rerun verifies every stored run (its summary readable and
naming it, its part readable and of `budget` rows), sets damaged files aside as _damaged-*,
deletes parts without a summary (a run in flight at a crash), skips the runs stored and starts
the others afresh. With --max-minutes no run starts unless the slowest run so far still fits
in the time left. --shard I/N runs every N-th run from the I-th into its own directory,
--out/shard-I-of-N (one process per GPU, e.g. CUDA_VISIBLE_DEVICES=I), and `lsevo report`
reads the shards' directories together (`lsevo report results/cpg results/rl/shard-*`). The
table at the end covers every run stored in the directory.
"""

from __future__ import annotations

import argparse
import contextlib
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
from lsevo.store import directory, files, results
from lsevo.store.directory import Damage

RUNS = "runs"
Stored = dict[tuple[str, int], dict[str, Any]]  # run summaries by (robot, repetition)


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


def _paths(out: Path, robot: str, repetition: int) -> tuple[Path, Path]:
    """A run's commit record (its summary) and its evaluation part."""
    name = part(robot, repetition)
    return out / RUNS / f"{name}.json", out / results.EVALUATIONS / f"{name}{results.SUFFIX}"


def _verified(
    cfg: Config, out: Path, robot: str, repetition: int
) -> tuple[dict[str, Any] | None, list[Damage]]:
    """A stored run's summary (None where the run is not soundly stored) and what is wrong
    with it: the summary, its commit record, must be readable and name the run and its wall
    time; its part must be readable, fit the experiment and hold `budget` rows."""
    record, evaluations = _paths(out, robot, repetition)
    if not record.exists():
        return None, []
    try:
        summary = directory.read_record(record, "run summary")
    except Damage as e:
        return None, [e]
    named = (summary.get("robot"), summary.get("repetition")) == (robot, repetition)
    if not (named and isinstance(summary.get("wall_s"), int | float)):
        return None, [Damage(record, f"{record}: not the summary of {robot} {repetition}")]
    section = results.experiment({"config": cfg.to_dict()})
    _, problems = directory.check_part(evaluations, section, cfg.budget, "the budget")
    return None if problems else summary, problems


def resume(cfg: Config, out: Path, runs: list[tuple[str, int]]) -> Stored:
    """The summaries of the runs of `runs` that DIR stores, by (robot, repetition), verified
    (`_verified`); DIR repaired: damaged files set aside (lsevo.store.directory.set_aside),
    parts that no sound summary covers deleted."""
    stored, problems = {}, []
    for robot, repetition in runs:
        summary, found = _verified(cfg, out, robot, repetition)
        if summary is not None:
            stored[robot, repetition] = summary
        problems += found
    if problems:
        directory.set_aside(out, problems, "those runs start afresh")
    covered = {_paths(out, *run)[1] for run in stored}
    for stray in results.parts(out):
        if stray not in covered:
            stray.unlink()
    return stored


def run_one(cfg: Config, env: RobotEnv, robot: str, repetition: int, out: Path) -> dict[str, Any]:
    """Train, then store the run (evaluations, then its summary, the commit record); the
    summary."""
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
    record, _ = _paths(out, robot, repetition)
    results.write_evaluations(out, ppo.evaluations(run, robot, repetition), part(robot, repetition))
    directory.commit(record, summary)
    return summary


def _mean(runs: list[dict[str, Any]], key: str) -> float:
    """Mean of a summary entry over runs, None (NaN) left out; NaN without any."""
    values = [run[key] for run in runs if run[key] is not None]
    return float(np.mean(values)) if values else float("nan")


def table(cfg: Config, stored: Stored) -> str:
    """Per robot: the runs `stored` (summaries by robot and repetition), MBF (mean best
    episode), final policy speed, wall per run."""
    lines = [f"{'robot':<12} {'runs':>5} {'MBF':>7} {'final':>7} {'wall s':>7}   (speeds cm/s)"]
    for robot in cfg.robots:
        runs = [summary for (name, _), summary in stored.items() if name == robot]
        lines.append(
            f"{robot:<12} {len(runs):>2}/{cfg.repetitions:<2} {_mean(runs, 'best_speed'):>7.3f} "
            f"{_mean(runs, 'final_speed'):>7.3f} {_mean(runs, 'wall_s'):>7.1f}"
        )
    return "\n".join(lines)


def shard(text: str) -> tuple[int, int]:
    """--shard I/N as (I, N); an argparse error unless 0 <= I < N."""
    try:
        share, shards = map(int, text.split("/"))
    except ValueError:
        share, shards = 0, 0
    if not 0 <= share < shards:
        raise argparse.ArgumentTypeError(f"{text!r} is not I/N with 0 <= I < N")
    return share, shards


def shard_directory(out: Path, share: int, shards: int) -> Path:
    """The directory that share I of N writes: --out itself for all runs (0/1), else
    --out/shard-I-of-N, so that every directory has one writer (its lock's holder); `lsevo
    report` reads the shards' directories together as one experiment."""
    return out if shards == 1 else out / f"shard-{share}-of-{shards}"


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the PPO runs of a config into --out, then print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("config", help="TOML file (experiments/rl.toml)")
    parser.add_argument("--out", required=True, help="results directory")
    parser.add_argument("--max-minutes", type=float, default=float("inf"))
    parser.add_argument(
        "--shard",
        type=shard,
        default=(0, 1),
        help="I/N: this process's share, runs I, I + N, ..., into --out/shard-I-of-N "
        "(default 0/1: every run, into --out)",
    )
    args = parser.parse_args(argv)
    share, shards = args.shard
    runtime.setup()
    out = shard_directory(Path(args.out), share, shards)
    with contextlib.ExitStack() as holding:
        try:
            cfg = load(args.config)
            holding.enter_context(directory.locked(out))
            runner.open_directory(cfg, out)
        except (OSError, ValueError) as e:  # ConfigError, ExperimentError are ValueErrors
            print(f"rl.py: error: {e}", file=sys.stderr)
            return 2
        runs = [(robot, r) for robot in cfg.robots for r in range(cfg.repetitions)][share::shards]
        stored = resume(cfg, out, runs)
        slowest = max((s["wall_s"] for s in stored.values()), default=0.0)
        started, envs, stopped = time.perf_counter(), {}, False
        for robot, repetition in runs:
            if (robot, repetition) in stored:
                continue
            if slowest > args.max_minutes * 60 - (time.perf_counter() - started):
                stopped = True
                break
            if robot not in envs:
                body = suite.resolve(robot)[1]
                envs = {robot: RobotEnv(body, cfg.shared.sim, cfg.shared.trial_seconds)}
            summary = run_one(cfg, envs[robot], robot, repetition, out)
            stored[robot, repetition] = summary
            slowest = max(slowest, summary["wall_s"])
            print(
                f"{robot} repetition {repetition}: {summary['wall_s']:.1f} s",
                file=sys.stderr,
                flush=True,
            )
    print(table(cfg, stored))
    if stopped:
        print(f"stopped by --max-minutes {args.max_minutes:g}; rerun to resume", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
