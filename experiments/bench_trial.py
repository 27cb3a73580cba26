"""Trial throughput: simulated seconds per wall second against batch size, MJX beside MuJoCo C.

    python experiments/bench_trial.py --robot spider --batches 1,64,512,4096 --out bench.json \
        [--setting 'integrator = "implicitfast"' ...]

MJX runs the jitted, vmapped trial (compile time reported apart); MuJoCo C steps the same model
with the same controls (`mujoco.rollout`) on one core and on every core of this machine. Each
`--setting` (SimConfig overrides) is measured the same way after lsevo's default settings;
`--cpu-lapack` measures the default settings once more with JAX's LAPACK lowerings of Cholesky
and triangular solves on the CPU (lsevo.cpu_linalg replaces them against a jaxlib hang).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax
import numpy as np

from lsevo import cpu_linalg, robots
from lsevo.cli import setting_label, simulation_setting
from lsevo.config import sim_config
from lsevo.model import SimConfig
from lsevo.trial import make_trial, speeds_c


def timed(fn, *args) -> tuple[float, object]:
    """(wall seconds of fn(*args) until its result is ready, the result)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, out


def measure(body, cfg: SimConfig, args: argparse.Namespace) -> list[dict]:
    """MJX at every batch size, then MuJoCo C on one and on every core, under `cfg`."""
    trial = make_trial(body, cfg, args.seconds)
    d = trial.network.num_params
    rows = []
    for batch in (int(b) for b in args.batches.split(",")):
        params = jax.random.uniform(jax.random.key(batch), (batch, d))
        first, _ = timed(trial, params)
        wall, speeds = timed(trial, params)
        rows.append(
            {
                "engine": "mjx",
                "device": str(jax.devices()[0]),
                "batch": batch,
                "compile_s": first - wall,
                "wall_s": wall,
                "sim_s_per_s": batch * args.seconds / wall,
                "unstable": int(np.isnan(np.asarray(speeds)).sum()),
            }
        )
    params = np.asarray(jax.random.uniform(jax.random.key(0), (args.c_trials, d)))
    for threads in sorted({1, os.cpu_count() or 1}) if args.c_trials else ():
        wall, _ = timed(
            lambda p, t=threads: speeds_c(body, p, cfg, args.seconds, threads=t), params
        )
        rows.append(
            {
                "engine": "mujoco-c",
                "device": f"{threads} CPU thread(s)",
                "batch": args.c_trials,
                "compile_s": 0.0,
                "wall_s": wall,
                "sim_s_per_s": args.c_trials * args.seconds / wall,
                "unstable": 0,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="spider")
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

    body = robots.load(args.robot)
    runs = [(setting_label(changes), changes, False) for changes in [{}, *args.settings]]
    if args.cpu_lapack:
        runs.append(("default, CPU linear algebra by LAPACK", {}, True))
    rows = []
    for label, changes, lapack in runs:
        cpu_linalg.install(lapack=lapack)
        for row in measure(body, sim_config(changes), args):
            rows.append({"setting": label, **row})
            print(rows[-1], flush=True)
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
    print("| setting | engine | device | batch | compile (s) | wall (s) | sim s / wall s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['setting']} | {r['engine']} | {r['device']} | {r['batch']} "
            f"| {r['compile_s']:.1f} "
            f"| {r['wall_s']:.2f} | {r['sim_s_per_s']:,.0f} |"
        )
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
