"""Trial throughput: simulated seconds per wall second against batch size, per simulator.

    python experiments/bench_trial.py --robot spider --impl jax,warp,c --batches 32,600,4096 \
        --out bench.json [--setting 'integrator = "implicitfast"' ...]

`--robot` names a robot, robots (comma-separated) or `suite` for the 20 suite robots, padded
into one batch (lanes cycle over them, as the engine runs BO's tail). Each `--impl` runs the
engine's simulator of that batch (`lsevo.sim.simulators`: MJX-JAX or MJX-Warp jitted and
vmapped, compile time reported apart; MuJoCo C on every core of this machine, and on one core
for a single robot). Each `--setting` (SimConfig overrides) is measured the same way after
lsevo's default settings; `--cpu-lapack` measures the default settings once more with JAX's
LAPACK lowerings of Cholesky and triangular solves on the CPU (lsevo.runtime.cpu_linalg
replaces them against a jaxlib hang).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from functools import partial

import jax
import numpy as np

from lsevo import runtime
from lsevo.cli import simulation_setting
from lsevo.experiment.config import setting_label
from lsevo.robots import suite
from lsevo.runtime import cpu_linalg
from lsevo.sim import backend, simulators
from lsevo.sim.config import Lanes, SimConfig
from lsevo.sim.trial import num_periods


def timed(fn, *args) -> tuple[float, object]:
    """(wall seconds of fn(*args) until its result is ready, the result)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, out


def measure(names: list[str], cfg: SimConfig, impl: str, args: argparse.Namespace) -> list[dict]:
    """One simulator at every batch size (MuJoCo C: `--c-trials` trials on 1 and all cores)."""
    cfg = backend.resolved(cfg, impl)
    bodies = [suite.resolve(n)[1] for n in names]
    periods = num_periods(args.seconds, cfg)
    steps = periods * cfg.substeps
    if impl == "c":
        threads = sorted({1, os.cpu_count() or 1}) if len(names) == 1 else [os.cpu_count() or 1]
        plan = [(args.c_trials, t) for t in threads] if args.c_trials else []
    else:
        plan = [(int(b), None) for b in args.batches.split(",")]
    rows = []
    for batch, threads in plan:
        simulator = simulators.build(
            cfg, periods, names, bodies, lanes=Lanes(threads=threads), groups=[range(len(names))]
        )
        trial = partial(simulator.simulate, 0)  # (slots, params, count): every lane a request
        slots = np.arange(batch) % len(names)
        width = simulator.batches[0].max_params
        params = jax.random.uniform(jax.random.key(batch), (batch, width))
        first, _ = timed(trial, slots, params, batch)
        wall, speeds = timed(trial, slots, params, batch)
        rows.append(
            {
                "impl": impl,
                "device": f"{threads} CPU thread(s)" if impl == "c" else str(jax.devices()[0]),
                "batch": batch,
                "compile_s": max(first - wall, 0.0),
                "wall_s": wall,
                "ms_per_step": 1e3 * wall / steps,
                "sim_s_per_s": batch * args.seconds / wall,
                "unstable": int(np.isnan(np.asarray(speeds)).sum()),
            }
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    runtime.setup(cache=False)  # the XLA:CPU workarounds MJX needs
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--robot",
        default="spider",
        help="robots (comma-separated, padded into one batch), or suite (the 20)",
    )
    parser.add_argument("--impl", default="jax,c", help="simulators, comma-separated")
    parser.add_argument("--batches", default="1,64,512,4096")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument(
        "--c-trials", type=int, default=32, help="trials for the MuJoCo C runs (0: none)"
    )
    parser.add_argument(
        "--setting",
        dest="settings",
        type=simulation_setting,
        action="append",
        default=[],
        help="SimConfig overrides measured beside the default, e.g. 'integrator = \"Euler\"'",
    )
    parser.add_argument(
        "--cpu-lapack",
        action="store_true",
        help="also measure the default settings with JAX's LAPACK lowerings on the CPU",
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    names = suite.names() if args.robot == "suite" else args.robot.split(",")
    runs = [(setting_label(changes), changes, False) for changes in [{}, *args.settings]]
    if args.cpu_lapack:
        runs.append(("default, CPU linear algebra by LAPACK", {}, True))
    rows = []
    for label, changes, lapack in runs:
        cpu_linalg.install(lapack=lapack)
        for impl in args.impl.split(","):
            rows += [
                {"setting": label, **r}
                for r in measure(names, SimConfig.from_dict(changes, label), impl, args)
            ]
    cpu_linalg.install()
    meta = {
        "robot": args.robot,
        "seconds": args.seconds,
        "host": platform.node(),
        "cpu_count": os.cpu_count(),
        "jax": jax.__version__,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }
    print(
        f"\n{args.robot}, {args.seconds:g} s trials, JAX {meta['jax']}, "
        f"XLA_FLAGS {meta['xla_flags']!r}"
    )
    print(
        "| setting | impl | device | batch | compile (s) | wall (s) | ms / step | sim s / wall s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['setting']} | {r['impl']} | {r['device']} | {r['batch']} "
            f"| {r['compile_s']:.1f} | {r['wall_s']:.2f} | {r['ms_per_step']:.3f} "
            f"| {r['sim_s_per_s']:,.0f} |"
        )
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
