"""Scaling over the devices of one host: the same slice of the paper on 1, 2, 4, 8 devices.

    python experiments/bench_scaling.py --devices 1,2,4,8 --out bench_scaling.json      # GPUs
    python experiments/bench_scaling.py --cpu --devices 1,2 --budget 30 --trial-seconds 1 \\
        --out /tmp/scaling.json                              # CPU: forced host devices

Each device count runs `bench_paper.py --skip bound,cpu` (the end-to-end slice only) in its
own process that sees that many devices (CUDA_VISIBLE_DEVICES, or XLA's forced host devices
with --cpu), so the engine shards the runs over exactly those. Efficiency on k devices is
throughput_k / (k x throughput_1). With `--full-minutes` (bench_paper's extrapolated full
protocol on one device) it also scales that figure by each slice's wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).parent


def _environment(devices: int, cpu: bool) -> dict[str, str]:
    """This process's environment, restricted to `devices` devices."""
    env = dict(os.environ)
    if cpu:
        env["JAX_PLATFORMS"] = "cpu"
        forced = f"--xla_force_host_platform_device_count={devices}"
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {forced}"
    else:
        env["CUDA_VISIBLE_DEVICES"] = ",".join(str(d) for d in range(devices))
    return env


def run_slice(devices: int, cpu: bool, passthrough: list[str]) -> dict:
    """bench_paper's slice on `devices` devices: its JSON result."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "slice.json"
        command = [sys.executable, str(ROOT / "bench_paper.py"), "--skip", "bound,cpu"]
        subprocess.run(
            [*command, *passthrough, "--out", str(out)],
            env=_environment(devices, cpu),
            check=True,
        )
        return json.loads(out.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--devices", default="1,2,4,8", help="comma list of device counts")
    parser.add_argument("--cpu", action="store_true", help="forced host devices instead of GPUs")
    parser.add_argument("--config", default=str(ROOT / "paper.toml"))
    parser.add_argument("--repetitions", type=int, default=8)
    parser.add_argument("--budget", type=int, default=60)
    parser.add_argument("--trial-seconds", type=float, default=10.0)
    parser.add_argument("--full-minutes", type=float, default=None)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    passthrough = [
        *("--config", args.config, "--repetitions", str(args.repetitions)),
        *("--budget", str(args.budget), "--trial-seconds", str(args.trial_seconds)),
    ]
    rows = []
    for k in (int(d) for d in args.devices.split(",")):
        result = run_slice(k, args.cpu, passthrough)
        e2e = result["slice"]
        rows.append(
            {
                "devices": result["devices"],
                "device": result["device"],
                "wall_s": e2e["wall_s"],
                "trials_per_s": e2e["trials_per_s"],
                "sim_s_per_s": e2e["sim_s_per_s"],
                "lane_utilisation": e2e["lane_utilisation"],
            }
        )
        print(rows[-1], flush=True)
    base = rows[0]
    lines = [
        "| devices | wall (s) | sim s / s | efficiency | full protocol |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        speedup = row["sim_s_per_s"] / base["sim_s_per_s"]
        row["efficiency"] = speedup / (row["devices"] / base["devices"])
        full = "-"
        if args.full_minutes is not None:
            row["full_minutes"] = args.full_minutes * row["wall_s"] / base["wall_s"]
            full = f"{row['full_minutes']:.1f} min"
        lines.append(
            f"| {row['devices']} | {row['wall_s']:.1f} | {row['sim_s_per_s']:,.0f} "
            f"| {row['efficiency']:.0%} | {full} |"
        )
    print(f"\n{base['device']}, slice: {passthrough}\n" + "\n".join(lines))
    args.out.write_text(json.dumps({"slice": passthrough, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
