"""Fidelity of lsevo's fast MJX settings against MuJoCo C at 1 ms with RK4 and full geometry.

Two phases, so that the MJX part can run on the GPU and the reference on any CPU:

    python experiments/fidelity.py select --out selected.json    # GPU: pick, run on MJX
    python experiments/fidelity.py reference selected.json --out docs/fidelity.json

A third phase measures other candidate settings in MuJoCo C on the same controllers, against the
reference speeds already computed (the time step and integrator are levers of speed, each to be
checked against fidelity):

    python experiments/fidelity.py settings selected.json docs/fidelity.json \
        --try 'integrator = "implicitfast"' --try 'integrator = "Euler", timestep = 0.0025'

`select --engine c` picks and runs the controllers in MuJoCo C with the fast settings instead
(no GPU needed): it measures what the settings cost, apart from MJX.

Controllers per robot: `--random` uniform random ones, plus the `--good` fastest of
`--candidates` random ones (a quick random search), plus `--learned` "learned" ones: the fastest
distinct controllers of a short RevDE learning run of `--learn-budget` trials under the fast
settings (gaits at the speeds learning reaches, not random search's 1 to 3 cm/s). The search,
the learning run and the fast-settings trials all run on the selection's engine (MuJoCo C with
`--engine c`, on `--threads` threads). Gait speed is chaotic, so the good and learned gaits are
compared after a 1e-4 nudge of their parameters: selection noise then does not bias the fast
side (no winner's curse). The reference phase runs the same controllers in MuJoCo C under the
reference settings and under lsevo's fast settings, and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np
from scipy import stats

from lsevo import learners, runtime
from lsevo.cli import at_least, simulation_setting
from lsevo.experiment.config import setting_label
from lsevo.robots import suite
from lsevo.sim import cpg
from lsevo.sim.config import REFERENCE, SimConfig
from lsevo.sim.trial import make_trial, speeds_c
from lsevo.store import files

ROBOTS = "spider,gecko,snake,babya,insect,penguin"
# lsevo's fast MJX settings (MuJoCo C's own default contacts are the boxes: `--try` them)
FAST = SimConfig(collision="spheres")
THREADS = "MuJoCo C's threads (default: one per core)"


def _trial(body, cfg: SimConfig, seconds: float, engine: str, threads: int | None = None):
    """params -> speeds (cm/s, numpy) under `cfg`, on MJX (the default JAX device; MJX-JAX
    unless cfg names "warp") or in MuJoCo C on `threads` threads (default: one per core)."""
    if engine == "mjx":
        trial = make_trial(body, cfg if cfg.impl == "warp" else cfg.replace(impl="jax"), seconds)
        return lambda p: np.asarray(trial(p), dtype=float)
    return lambda p: speeds_c(body, p, cfg, seconds, threads=threads)


def learned(key: jax.Array, trial, d: int, budget: int, count: int) -> np.ndarray:
    """The ``count`` fastest distinct controllers of one RevDE run of ``budget`` trials."""
    strategy = learners.make("revde", d, budget)
    ask, tell = jax.jit(strategy.ask), jax.jit(strategy.tell)
    key, init_key = jax.random.split(key)
    state, tried, speeds = strategy.init(init_key), [], []
    while int(state.progress.used) < budget:
        key, sub = jax.random.split(key)
        x, mask, state = ask(sub, state)
        x, mask = np.asarray(x), np.asarray(mask)
        fitness = np.full(len(x), np.nan)
        fitness[mask] = trial(x[mask])
        tried.append(x[mask])
        speeds.append(fitness[mask])
        state = tell(state, x, fitness)
    tried, speeds = np.concatenate(tried), np.concatenate(speeds)
    _, first = np.unique(tried, axis=0, return_index=True)  # selection keeps copies of parents
    best = first[np.argsort(-np.nan_to_num(speeds[first], nan=-np.inf))]
    return tried[best[:count]]


def run_select(args: argparse.Namespace) -> None:
    """Choose controllers and evaluate them with the default (fast) settings."""
    device = str(jax.devices()[0]) if args.engine == "mjx" else "MuJoCo C (CPU)"
    out = {"device": device, "engine": args.engine, "seconds": args.seconds, "robots": {}}
    key = jax.random.key(args.seed)
    for name in args.robots.split(","):
        t0 = time.time()
        body = suite.load(name)
        # the learning run below steps its trials on the same engine
        trial = _trial(body, FAST, args.seconds, args.engine, args.threads)
        d = cpg.network(body).num_params
        key, k_cand, k_nudge, k_fill = jax.random.split(key, 4)
        cand = np.asarray(jax.random.uniform(k_cand, (args.candidates, d)))
        cand_speed = np.asarray(trial(cand))
        rest = args.random + np.argsort(-np.nan_to_num(cand_speed[args.random :], nan=-1))
        good = cand[rest[: args.good]]
        nudge = 1e-4 * np.asarray(jax.random.normal(k_nudge, good.shape))
        chosen = np.concatenate([cand[: args.random], np.clip(good + nudge, 0, 1)])
        if args.learned:
            key, k_learn, k_nudge2 = jax.random.split(key, 3)
            taught = learned(k_learn, trial, d, args.learn_budget, args.learned)
            nudge = 1e-4 * np.asarray(jax.random.normal(k_nudge2, taught.shape))
            chosen = np.concatenate([chosen, np.clip(taught + nudge, 0, 1)])
        filler = np.asarray(jax.random.uniform(k_fill, (max(args.candidates - len(chosen), 0), d)))
        fast = np.asarray(trial(np.concatenate([chosen, filler])))[: len(chosen)]
        out["robots"][name] = {
            "params": chosen.tolist(),
            "kind": ["random"] * args.random + ["good"] * args.good + ["learned"] * args.learned,
            "fast": fast.tolist(),
            "search_best": float(np.nanmax(cand_speed)),
            "wall_s": time.time() - t0,
        }
        print(
            f"{name}: d={d} {args.engine} mean {np.nanmean(fast):.3f} cm/s "
            f"search best {np.nanmax(cand_speed):.2f} ({time.time() - t0:.0f} s)",
            flush=True,
        )
        # after every robot: a long run keeps what it has done
        files.write_json(Path(args.out), out)


def _summary(ref: np.ndarray, other: np.ndarray) -> dict[str, float]:
    rel = (np.nanmean(other) - np.nanmean(ref)) / np.nanmean(ref)
    return {
        "mean": float(np.nanmean(other)),
        "rel_diff": float(rel),
        "spearman": float(stats.spearmanr(ref, other, nan_policy="omit").statistic),
        "unstable": int(np.isnan(other).sum()),
    }


def _read(path: str) -> dict:
    """A select or reference output; SystemExit naming the file if it is not one."""
    try:
        with open(path) as f:
            data = json.load(f)
        if not isinstance(data.get("robots"), dict) or "seconds" not in data:
            raise ValueError("it has no 'robots' table or no 'seconds'")
    except (OSError, ValueError, AttributeError) as e:
        raise SystemExit(f"{path}: not an output of fidelity.py ({e})") from None
    return data


def run_reference(args: argparse.Namespace) -> None:
    """MuJoCo C under the reference settings and under the fast settings; a Markdown table."""
    data = _read(args.selected)
    rows = {}
    for name, r in data["robots"].items():
        t0 = time.time()
        body, params = suite.load(name), np.asarray(r["params"])
        ref = speeds_c(body, params, REFERENCE, data["seconds"], threads=args.threads)
        fast_c = speeds_c(body, params, FAST, data["seconds"], threads=args.threads)
        fast = np.asarray(r["fast"], dtype=float)
        good = np.asarray(r["kind"]) == "good"
        rows[name] = {
            "reference_mean": float(np.nanmean(ref)),
            "reference": ref.tolist(),
            "fast": _summary(ref, fast),
            "c_fast": _summary(ref, fast_c),
            "good_reference_mean": float(np.nanmean(ref[good])),
            "good_fast_mean": float(np.nanmean(fast[good])),
        }
        taught = np.asarray(r["kind"]) == "learned"
        if taught.any():
            rows[name]["learned"] = {
                "reference": ref[taught].tolist(),
                "fast": fast[taught].tolist(),
                "c_fast": fast_c[taught].tolist(),
                "reference_mean": float(np.nanmean(ref[taught])),
                "fast_mean": float(np.nanmean(fast[taught])),
                "c_fast_mean": float(np.nanmean(fast_c[taught])),
                "rel_diff": float(np.nanmean(fast[taught]) / np.nanmean(ref[taught]) - 1.0),
                "max_abs_rel_diff": float(np.nanmax(np.abs(fast[taught] / ref[taught] - 1.0))),
            }
        print(f"{name}: reference {time.time() - t0:.0f} s", flush=True)
    med = float(np.median([abs(r["fast"]["rel_diff"]) for r in rows.values()]))
    result = {
        "source": data["device"],
        "engine": data["engine"],
        "seconds": data["seconds"],
        "robots": rows,
        "median_abs_rel_diff": med,
    }
    files.write_json(Path(args.out), result)
    engine = data["engine"]
    print(
        f"\n| robot | reference C (cm/s) | fast, {engine} (cm/s) | diff | Spearman | C fast (cm/s) "
        f"| diff | Spearman | good gaits ref / fast (cm/s) |\n|---|---|---|---|---|---|---|---|---|"
    )
    for name, r in rows.items():
        m, c = r["fast"], r["c_fast"]
        print(
            f"| {name} | {r['reference_mean']:.3f} | {m['mean']:.3f} | {m['rel_diff']:+.1%} "
            f"| {m['spearman']:.2f} | {c['mean']:.3f} | {c['rel_diff']:+.1%} "
            f"| {c['spearman']:.2f} | {r['good_reference_mean']:.2f} / {r['good_fast_mean']:.2f} |"
        )
    print(f"\nmedian |relative difference| fast ({engine}) vs reference: {med:.1%}")
    taught = {name: r["learned"] for name, r in rows.items() if "learned" in r}
    if taught:
        print(
            f"\nlearned controllers\n| robot | n | reference C (cm/s) | fast, {engine} (cm/s) | "
            "diff of means | largest |diff| of one controller |\n|---|---|---|---|---|---|"
        )
        for name, t in taught.items():
            print(
                f"| {name} | {len(t['reference'])} | {t['reference_mean']:.2f} "
                f"| {t['fast_mean']:.2f} | {t['rel_diff']:+.1%} | {t['max_abs_rel_diff']:.1%} |"
            )


def forwards_per_second(cfg: SimConfig) -> float:
    """Forward-dynamics passes per simulated second: RK4 makes 4 a step, the others 1."""
    return (4 if cfg.integrator == "RK4" else 1) / cfg.timestep


def run_settings(args: argparse.Namespace) -> None:
    """MuJoCo C (or MJX, `--engine mjx`) under each `--try` setting and the fast default on the
    selected controllers; MuJoCo C's default must reproduce the reference file's own
    fast-settings column."""
    selected, reference = _read(args.selected), _read(args.reference)
    if args.robots:  # a subset of both files' robots
        names = args.robots.split(",")
        for data, path in ((selected, args.selected), (reference, args.reference)):
            if missing := set(names) - set(data["robots"]):
                raise SystemExit(f"{path} has no robot {sorted(missing)}")
            data["robots"] = {name: data["robots"][name] for name in names}
    if set(selected["robots"]) != set(reference["robots"]) or (
        selected["seconds"] != reference["seconds"]
    ):
        raise SystemExit(f"{args.selected} and {args.reference} cover different trials")
    settings = [{}, *args.settings]
    device = str(jax.devices()[0]) if args.engine == "mjx" else "MuJoCo C (CPU)"
    out = {"seconds": selected["seconds"], "engine": args.engine, "device": device, "settings": []}
    for changes in settings:
        cfg = FAST.replace(
            **{key: getattr(SimConfig.from_dict(changes, "--setting"), key) for key in changes}
        )
        rows, wall, simulated = {}, 0.0, 0.0
        row = {"changes": changes, "forwards_per_s": forwards_per_second(cfg), "robots": rows}
        out["settings"].append(row)
        for name, chosen in selected["robots"].items():
            params = np.asarray(chosen["params"])
            ref = np.asarray(reference["robots"][name]["reference"])
            t0 = time.perf_counter()
            trial = _trial(suite.load(name), cfg, selected["seconds"], args.engine, args.threads)
            speeds = trial(params)
            wall += time.perf_counter() - t0
            simulated += len(params) * selected["seconds"]
            rows[name] = _summary(ref, speeds) | {"speeds": speeds.tolist()}
            if (
                args.engine == "c"
                and not changes
                and abs(rows[name]["mean"] - reference["robots"][name]["c_fast"]["mean"])
                > 1e-9 * abs(rows[name]["mean"])
            ):
                raise SystemExit(
                    f"{name}: the default settings do not reproduce {args.reference}'s fast "
                    f"column; the controllers of {args.selected} are not the ones it measured"
                )
            row.update(
                sim_s_per_s=simulated / wall,  # MJX: compilation included
                median_abs_rel_diff=float(np.median([abs(r["rel_diff"]) for r in rows.values()])),
                min_spearman=min(r["spearman"] for r in rows.values()),
                unstable=sum(r["unstable"] for r in rows.values()),
            )
            # after every robot: a killed run keeps what it did
            files.write_json(Path(args.out), out)
        print(
            f"{setting_label(changes)}: median |diff| {row['median_abs_rel_diff']:.1%} "
            f"({wall:.0f} s)",
            flush=True,
        )
    names = list(selected["robots"])
    print(
        f"\n{device}\n| setting | forward passes / sim s | sim s / s | "
        + " | ".join(names)
        + " | median abs diff | min Spearman | unstable |"
    )
    print("|---" * (len(names) + 6) + "|")
    for row in out["settings"]:
        diffs = " | ".join(f"{row['robots'][n]['rel_diff']:+.1%}" for n in names)
        print(
            f"| {setting_label(row['changes'])} | {row['forwards_per_s']:.0f} "
            f"| {row['sim_s_per_s']:.0f} | {diffs} "
            f"| {row['median_abs_rel_diff']:.1%} | {row['min_spearman']:.2f} "
            f"| {row['unstable']} |"
        )


def main() -> None:
    runtime.setup(cache=False)  # the XLA:CPU workarounds MJX needs
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="phase", required=True)
    p = sub.add_parser("select", help="choose controllers and run them with the fast settings")
    p.add_argument("--engine", choices=("mjx", "c"), default="mjx")
    p.add_argument("--robots", default=ROBOTS)
    p.add_argument("--candidates", type=int, default=256)
    p.add_argument("--random", type=int, default=20)
    p.add_argument("--good", type=int, default=5)
    p.add_argument("--learned", type=int, default=0, help="best controllers of a RevDE run")
    p.add_argument("--learn-budget", type=int, default=90, help="trials of that RevDE run")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=at_least(1), default=None, help=THREADS)
    p.add_argument("--out", required=True)
    p.set_defaults(func=run_select)
    p = sub.add_parser("reference", help="run the same controllers in MuJoCo C")
    p.add_argument("selected", help="output of the select phase")
    p.add_argument("--threads", type=at_least(1), default=None, help=THREADS)
    p.add_argument("--out", required=True)
    p.set_defaults(func=run_reference)
    p = sub.add_parser("settings", help="other settings against the reference")
    p.add_argument("--engine", choices=("mjx", "c"), default="c")
    p.add_argument("--robots", default="", help="comma list: only these robots of the files")
    p.add_argument("selected", help="output of the select phase")
    p.add_argument("reference", help="output of the reference phase on the same controllers")
    p.add_argument("--try", dest="settings", type=simulation_setting, action="append", default=[])
    p.add_argument("--threads", type=at_least(1), default=None, help=THREADS)
    p.add_argument("--out", required=True)
    p.set_defaults(func=run_settings)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
