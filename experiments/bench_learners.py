"""Wall time of one jitted ask+tell step of every learner for many runs vmapped together.

The paper's experiment is 3 learners x 20 robots x 30 runs = 1,800 runs; at d = 30 this times
one step of each learner for all of them at once, BO with its (budget = 300)-row buffer holding
299 points (its last, most expensive step; every BO step costs the same on fixed shapes).
Works unchanged on CPU and GPU; prints the JAX backend and device. The learners run as lsevo
runs them (`lsevo.runtime.install_workarounds`: on the CPU, eigh calls LAPACK one matrix at a
time); `--cpu-lapack` times each learner once more with JAX's own batched LAPACK rules, side by
side (on the CPU that may hang: lsevo/runtime/cpu_linalg.py).

    python experiments/bench_learners.py --out /tmp/bench_learners.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from lsevo import learners, runtime
from lsevo.learners import base
from lsevo.runtime import cpu_linalg


def filled_bo_state(strategy: learners.Strategy, keys: jax.Array, points: int) -> base.State:
    """BO states whose GP holds ``points`` random observations, grown through BO's own tell."""
    batch = strategy.max_batch

    @jax.jit
    @jax.vmap
    def tell_rows(state: base.State, key: jax.Array, count: jax.Array) -> base.State:
        x = jax.random.uniform(key, (batch, strategy.num_dims))
        pending = jnp.arange(batch) < count
        state = state._replace(progress=state.progress._replace(pending=pending))
        return strategy.tell(state, x, jnp.sin(10.0 * x).sum(-1))

    state = jax.vmap(strategy.init)(keys)
    for start in range(0, points, batch):
        keys = jax.vmap(lambda k: jax.random.split(k)[0])(keys)
        count = jnp.full((keys.shape[0],), min(batch, points - start))
        state = tell_rows(state, keys, count)
    return state


def bench(name: str, runs: int, dims: int, budget: int, repeats: int) -> dict[str, float]:
    """Compile time and per-step wall times (seconds) of one vmapped ask+tell of ``name``."""
    strategy = learners.make(name, dims, budget)
    keys = jax.random.split(jax.random.key(0), runs)
    if name == "bo":
        state = filled_bo_state(strategy, keys, budget - 1)
    else:
        state = jax.vmap(strategy.init)(keys)

    @jax.jit
    @jax.vmap
    def step(key: jax.Array, state: base.State) -> base.State:
        x, _, state = strategy.ask(key, state)
        return strategy.tell(state, x, jnp.sin(10.0 * x).sum(-1))  # a cheap stand-in fitness

    jax.block_until_ready(state)
    start = time.perf_counter()
    jax.block_until_ready(step(keys, state))
    compile_s = time.perf_counter() - start
    times = []
    for i in range(repeats):
        step_keys = jax.random.split(jax.random.key(i + 1), runs)
        start = time.perf_counter()
        jax.block_until_ready(step(step_keys, state))
        times.append(time.perf_counter() - start)
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "first_call_s": compile_s,
        "max_batch": strategy.max_batch,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--runs", type=int, default=1800)
    parser.add_argument("--dims", type=int, default=30)
    parser.add_argument("--budget", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--learners", default=",".join(learners.NAMES))
    parser.add_argument(
        "--cpu-lapack", action="store_true", help="also time JAX's own batched LAPACK rules"
    )
    args = parser.parse_args()
    runtime.install_workarounds()

    device = jax.devices()[0]
    print(f"JAX {jax.__version__}, backend {jax.default_backend()}, device {device.device_kind}")
    print(f"{args.runs} runs vmapped, d = {args.dims}, budget {args.budget}")
    print(f"{'learner':8s} {'max_batch':>9s} {'median s':>9s} {'min s':>9s} {'1st call s':>10s}")
    results = {}
    rules = [("", False), (" (LAPACK batched)", True)] if args.cpu_lapack else [("", False)]
    for name in args.learners.split(","):
        for suffix, lapack in rules:
            cpu_linalg.install(lapack=lapack)
            row = bench(name, args.runs, args.dims, args.budget, args.repeats)
            results[name + suffix] = row
            print(
                f"{name + suffix:8s} {row['max_batch']:9d} {row['median_s']:9.4f} "
                f"{row['min_s']:9.4f} {row['first_call_s']:10.2f}",
                flush=True,
            )
    cpu_linalg.install()
    report = {
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "device": device.device_kind,
        "runs": args.runs,
        "dims": args.dims,
        "budget": args.budget,
        "repeats": args.repeats,
        "results": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
