"""The hops of lsevo's two data paths, counted: `lsevo run` to its first Parquet part, and
`lsevo.learn` to its first simulated speeds.

Each path runs in this process under a profiler (`sys.setprofile`) that records every call of
a Python function of lsevo until the path's end is entered: for `lsevo run` the store's
`write_evaluations`, for `lsevo.learn` the first MuJoCo C trial (`lsevo.sim.trial`'s
`speeds_c*`; JAX on the CPU, so "auto" is MuJoCo C). It reports the hops (the lsevo frames on
the stack when the end is entered, outermost first), how often the path does each of the
things that should happen once (`ONCE`: resolve a robot, build a SimConfig, resolve the
simulator, build a learner, build a CPG network, turn the config into a dict), and the lsevo
modules, distinct functions and calls on the way (imports included). A path's counts depend
on the experiment, so the same tiny one (one learner, one robot, a few short trials) is run at
each commit compared:

    PYTHONPATH=CHECKOUT python experiments/hops.py --out hops.json

run once in a checkout of each commit (the script is copied there if it is not in it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

TOML = """
[experiment]
learners = ["revde"]
robots = ["spider"]
repetitions = 1
budget = 12
trial_seconds = 0.25
seed = 0

[learners.revde]
num_parents = 2
init_size = 6
"""


# What a path should do once per robot, learner or experiment: name -> (module, function).
ONCE: dict[str, tuple[str, str]] = {
    "robot resolved": ("lsevo.robots.suite", "load"),
    "SimConfig built": ("lsevo.sim.config", "SimConfig.__post_init__"),
    "simulator resolved": ("lsevo.sim.backend", "resolved"),
    "learner built": ("lsevo.learners.revde", "make"),  # the tiny experiment's learner
    "CPG network built": ("lsevo.sim.cpg", "network"),
    "config to dict": ("lsevo.experiment.config", "ExperimentConfig.to_dict"),
}


def trace(run: Callable[[], object], end: Callable[[str, str], bool]) -> dict[str, object]:
    """Run `run` under the profiler; the lsevo calls made before the first call for which
    `end(module, function)` holds: modules, distinct functions, calls, and calls per module."""
    calls: list[tuple[str, str]] = []
    reached: list[int] = []
    hops: list[str] = []

    def profile(frame, event, arg) -> None:
        if event != "call" or reached:
            return
        module = frame.f_globals.get("__name__", "")
        if not module.startswith("lsevo"):
            return
        name = (module, frame.f_code.co_qualname)
        if end(*name):
            reached.append(len(calls))
            while frame is not None:
                if frame.f_globals.get("__name__", "").startswith("lsevo"):
                    hops.insert(0, f"{frame.f_globals['__name__']}.{frame.f_code.co_qualname}")
                frame = frame.f_back
        else:
            calls.append(name)

    sys.setprofile(profile)
    try:
        run()
    finally:
        sys.setprofile(None)
    if not reached:
        raise RuntimeError("the path's end was never reached")
    return {
        "hops": len(hops),
        "stack": hops,
        "once": {what: calls.count(name) for what, name in ONCE.items()},
        "modules": len({module for module, _ in calls}),
        "functions": len(set(calls)),
        "calls": len(calls),
        "by_module": {
            m: sum(module == m for module, _ in calls) for m in sorted({m for m, _ in calls})
        },
    }


def run_path(directory: Path) -> dict[str, object]:
    """`lsevo run` on the tiny experiment, to its first Parquet part."""
    from lsevo import cli

    config = directory / "tiny.toml"
    config.write_text(TOML)
    argv = ["run", str(config), "--out", str(directory / "out")]
    return trace(
        lambda: cli.main(argv),
        lambda module, name: module == "lsevo.store.results" and name == "write_evaluations",
    )


def learn_path() -> dict[str, object]:
    """`lsevo.learn` of the tiny experiment's robot and learner, to its first trial's speeds."""
    import jax

    import lsevo
    from lsevo.robots import suite

    settings = {"num_parents": 2, "init_size": 6}
    return trace(
        lambda: lsevo.learn(
            [suite.load("spider")],
            "revde",
            key=jax.random.key(0),
            budget=12,
            trial_seconds=0.25,
            settings=settings,
        ),
        lambda module, name: module == "lsevo.sim.trial" and name.startswith("speeds_c"),
    )


def commit() -> str | None:
    """The commit of the lsevo that runs (its checkout's HEAD)."""
    import lsevo

    root = Path(lsevo.__file__).parents[1]
    out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True)
    return out.stdout.strip() or None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="write the counts here as JSON")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        found = {"commit": commit(), "run": run_path(Path(tmp)), "learn": learn_path()}
    text = json.dumps(found, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
