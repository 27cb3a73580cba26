"""Fidelity of lsevo's fast MJX settings against MuJoCo C at 1 ms with RK4 and full geometry.

Two phases, so that the MJX part can run on the GPU and the reference on any CPU:

    python experiments/fidelity.py mjx --out fidelity_mjx.json   # GPU: pick and run controllers
    python experiments/fidelity.py reference fidelity_mjx.json --out docs/fidelity.json

Controllers per robot: `--random` uniform random ones, plus the `--good` fastest of
`--candidates` random ones (a quick random search on MJX). Gait speed is chaotic, so the good
gaits are compared after a 1e-4 nudge of their parameters: selection noise then does not bias
the MJX side (no winner's curse). The reference phase runs the same controllers in MuJoCo C
under the reference settings and under lsevo's fast settings, and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np
from scipy import stats

from lsevo import robots
from lsevo.model import REFERENCE, SimConfig
from lsevo.trial import make_trial, speeds_c

ROBOTS = "spider,gecko,snake,babya,insect,penguin"


def run_mjx(args: argparse.Namespace) -> None:
    """Choose controllers and evaluate them on MJX with the default (fast) settings."""
    out = {"device": str(jax.devices()[0]), "seconds": args.seconds, "robots": {}}
    key = jax.random.key(args.seed)
    for name in args.robots.split(","):
        t0 = time.time()
        trial = make_trial(robots.load(name), SimConfig(), args.seconds)
        d = trial.network.num_params
        key, k_cand, k_nudge, k_fill = jax.random.split(key, 4)
        cand = np.asarray(jax.random.uniform(k_cand, (args.candidates, d)))
        cand_speed = np.asarray(trial(cand))
        rest = args.random + np.argsort(-np.nan_to_num(cand_speed[args.random :], nan=-1))
        good = cand[rest[: args.good]]
        nudge = 1e-4 * np.asarray(jax.random.normal(k_nudge, good.shape))
        chosen = np.concatenate([cand[: args.random], np.clip(good + nudge, 0, 1)])
        filler = np.asarray(jax.random.uniform(k_fill, (args.candidates - len(chosen), d)))
        mjx_speed = np.asarray(trial(np.concatenate([chosen, filler])))[: len(chosen)]
        out["robots"][name] = {
            "params": chosen.tolist(),
            "kind": ["random"] * args.random + ["good"] * args.good,
            "mjx": mjx_speed.tolist(),
            "search_best": float(np.nanmax(cand_speed)),
            "wall_s": time.time() - t0,
        }
        print(
            f"{name}: d={d} mjx mean {np.nanmean(mjx_speed):.3f} cm/s "
            f"search best {np.nanmax(cand_speed):.2f} ({time.time() - t0:.0f} s)",
            flush=True,
        )
        with open(args.out, "w") as f:  # after every robot: a long run keeps what it has done
            json.dump(out, f)


def _summary(ref: np.ndarray, other: np.ndarray) -> dict[str, float]:
    rel = (np.nanmean(other) - np.nanmean(ref)) / np.nanmean(ref)
    return {
        "mean": float(np.nanmean(other)),
        "rel_diff": float(rel),
        "spearman": float(stats.spearmanr(ref, other, nan_policy="omit").statistic),
        "unstable": int(np.isnan(other).sum()),
    }


def run_reference(args: argparse.Namespace) -> None:
    """MuJoCo C under the reference settings and under the fast settings; a Markdown table."""
    with open(args.mjx) as f:
        data = json.load(f)
    rows = {}
    for name, r in data["robots"].items():
        t0 = time.time()
        body, params = robots.load(name), np.asarray(r["params"])
        ref = speeds_c(body, params, REFERENCE, data["seconds"])
        fast_c = speeds_c(body, params, SimConfig(), data["seconds"])
        mjx_speed = np.asarray(r["mjx"], dtype=float)
        rows[name] = {
            "reference_mean": float(np.nanmean(ref)),
            "reference": ref.tolist(),
            "mjx": _summary(ref, mjx_speed),
            "c_fast": _summary(ref, fast_c),
        }
        good = np.asarray(r["kind"]) == "good"
        rows[name]["good_reference_mean"] = float(np.nanmean(ref[good]))
        rows[name]["good_mjx_mean"] = float(np.nanmean(mjx_speed[good]))
        print(f"{name}: reference {time.time() - t0:.0f} s", flush=True)
    med = float(np.median([abs(r["mjx"]["rel_diff"]) for r in rows.values()]))
    result = {
        "source": data["device"],
        "seconds": data["seconds"],
        "robots": rows,
        "median_abs_rel_diff_mjx": med,
    }
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    print(
        "\n| robot | reference C (cm/s) | MJX fast (cm/s) | diff | Spearman | C fast (cm/s) "
        "| diff | good gaits ref / MJX (cm/s) |\n|---|---|---|---|---|---|---|---|"
    )
    for name, r in rows.items():
        m, c = r["mjx"], r["c_fast"]
        print(
            f"| {name} | {r['reference_mean']:.3f} | {m['mean']:.3f} | {m['rel_diff']:+.1%} "
            f"| {m['spearman']:.2f} | {c['mean']:.3f} | {c['rel_diff']:+.1%} "
            f"| {r['good_reference_mean']:.2f} / {r['good_mjx_mean']:.2f} |"
        )
    print(f"\nmedian |relative difference| MJX fast vs reference: {med:.1%}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="phase", required=True)
    p = sub.add_parser("mjx", help="choose controllers and run them on MJX")
    p.add_argument("--robots", default=ROBOTS)
    p.add_argument("--candidates", type=int, default=256)
    p.add_argument("--random", type=int, default=20)
    p.add_argument("--good", type=int, default=5)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=run_mjx)
    p = sub.add_parser("reference", help="run the same controllers in MuJoCo C")
    p.add_argument("mjx", help="output of the mjx phase")
    p.add_argument("--out", required=True)
    p.set_defaults(func=run_reference)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
