"""What single-threaded Eigen costs on XLA:CPU (lsevo.runtime.eigen): commands timed with
`--xla_cpu_multi_thread_eigen` true and false, alternating (ABAB...), each in a fresh process
after one warm-up of each setting (the compilation cache then holds every program).

    python experiments/bench_eigen.py --repeats 2 --out docs/bench-eigen.json

The commands: the README's quick experiment (`lsevo run experiments/quick.toml`: MuJoCo C's
trials, the learners' ask and tell on XLA) and a test file that runs MJX-JAX trials on the CPU
(`tests/sim/test_trial.py`, one pytest worker).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).parents[1]
COMMANDS = {
    "quick.toml (MuJoCo C)": ["-m", "lsevo.cli", "run", "experiments/quick.toml", "--quiet"],
    "tests/sim/test_trial.py (MJX-JAX)": ["-m", "pytest", "-q", "-n0", "tests/sim/test_trial.py"],
}


def timed(args: list[str], multi: bool, scratch: Path) -> float:
    """Wall seconds of `python args` with multithreaded Eigen on or off."""
    env = {**os.environ, "XLA_FLAGS": f"--xla_cpu_multi_thread_eigen={str(multi).lower()}"}
    if "run" in args:  # a new results directory each time
        args = [*args, "--out", str(scratch / f"out-{time.monotonic_ns()}")]
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], cwd=ROOT, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2, help="timed runs of each setting")
    parser.add_argument("--out", type=Path, help="write the results here as JSON")
    args = parser.parse_args(argv)
    found = {"machine": f"{platform.node()}, {os.cpu_count()} cores", "commands": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, command in COMMANDS.items():
            for multi in (True, False):  # warm-up: compile into the cache
                timed(command, multi, Path(tmp))
            runs: dict[str, list[float]] = {"multi": [], "single": []}
            for _ in range(args.repeats):
                for multi in (True, False):
                    runs["multi" if multi else "single"].append(timed(command, multi, Path(tmp)))
            best = {k: min(v) for k, v in runs.items()}
            found["commands"][name] = {
                "seconds": runs,
                "best_multi_s": best["multi"],
                "best_single_s": best["single"],
                "single_over_multi": best["single"] / best["multi"],
            }
            print(name, json.dumps(found["commands"][name]), flush=True)
    if args.out:
        args.out.write_text(json.dumps(found, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
