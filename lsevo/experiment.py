"""Running an experiment into a results directory: store, checkpoint, resume, progress.

    DIR/manifest.json              config, package versions, device, git commit
    DIR/evaluations/tick-*.parquet one part per tick: every evaluation of that tick
    DIR/checkpoint.json            the last completed tick and the parts it covers
    DIR/state-<tick>.npz           the learner states after that tick

Every file is written atomically (temporary file, then rename) and checkpoint.json is written
last, so it is the commit point: on resume, parts newer than the checkpoint (from a tick that
was in flight when the process died) are deleted and their tick is run again with the same
keys, giving results identical to an uninterrupted run. Ctrl-C stops after the current tick.
"""

from __future__ import annotations

import dataclasses
import io
import json
import platform
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import jax
import numpy as np

from lsevo import backend, results
from lsevo.config import ExperimentConfig, sim_config
from lsevo.engine import Engine, PhaseClock, any_process, is_key, to_host

CHECKPOINT = "checkpoint.json"


class ExperimentError(ValueError):
    """A results directory that cannot take this experiment (made by another config, damaged)."""


class TickStat(NamedTuple):
    """One tick as it ran: lanes per padded batch, evaluations stored, wall seconds, and with
    `run(profile=True)` the seconds of each phase (Engine.tick's, then store)."""

    tick: int
    lanes: tuple[int, ...]
    evaluations: int
    seconds: float
    phases: dict[str, float] | None = None


@dataclass(frozen=True)
class Summary:
    ticks: int
    finished_runs: int
    total_runs: int
    evaluations: int
    interrupted: bool
    wall_s: float
    lane_utilisation: float
    tick_log: tuple[TickStat, ...] = ()  # the ticks this call ran


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except OSError:
        return None
    return out.stdout.strip() or None


def _versions() -> dict[str, str]:
    names = ("lsevo", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "optax", "brax", "flax")
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return found


class Configured(Protocol):
    """A configuration that gives back its TOML structure (ExperimentConfig, EvolveConfig)."""

    def to_dict(self) -> dict[str, Any]: ...


def physics(cfg: Configured, impl: str | None = None) -> dict[str, Any]:
    """Every SimConfig field the config's trials run with, defaults included, the simulator
    resolved (or `impl`), as JSON data: a change of lsevo's defaults, or of the machine that
    "auto" picks a simulator for, must not slip into a resumed experiment."""
    sim = sim_config(cfg.to_dict().get("simulation", {}))
    sim = backend.resolved(sim if impl is None else sim.replace(impl=impl))
    return json.loads(json.dumps(dataclasses.asdict(sim)))


def manifest(cfg: Configured) -> dict[str, Any]:
    """A results directory's manifest: the config and where and with what it ran."""
    return {
        "config": cfg.to_dict(),
        "physics": physics(cfg),
        "versions": _versions(),
        "python": platform.python_version(),
        "device": [str(d) for d in jax.devices()],
        "git_commit": _git_commit(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def open_directory(
    cfg: Configured, out: Path, write: Callable[[Path, dict], Any] = results.write_manifest
) -> str:
    """Create DIR with its manifest (by `write`), or check that an existing DIR holds `cfg`;
    returns the simulator (impl) to run on: where cfg says "auto", the one DIR started with.

    Processes that start on one DIR together (shards) may all write the manifest: it is
    written atomically, each one the same config."""
    path = out / results.MANIFEST
    if not path.exists():
        others = [p for p in out.iterdir() if p.name != path.name] if out.exists() else []
        if not others:
            written = manifest(cfg)
            write(out, written)
            return written["physics"]["impl"]
        if not path.exists():  # not written in the meantime by a process beside this one
            raise ExperimentError(f"{out} exists, is not empty and has no {results.MANIFEST}")
    try:
        stored = json.loads(path.read_text())
        old, then = stored["config"], stored.get("physics")  # no physics before 2026-12-15
        if not isinstance(then, dict | None):
            raise ValueError(f"'physics' is {then!r}, not a table")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise ExperimentError(f"{path} is unreadable: {e}") from e
    new = json.loads(json.dumps(cfg.to_dict()))
    if old != new:
        diff = sorted(
            f"{s}.{k}"
            for s in set(old) | set(new)
            for k in set(old.get(s, {})) | set(new.get(s, {}))
            if old.get(s, {}).get(k) != new.get(s, {}).get(k)
        )
        raise ExperimentError(
            f"{out} holds an experiment made with a different config "
            f"(differs in {', '.join(diff)}); use another --out"
        )
    if then is not None:
        then = {"impl": "jax", **then}  # MJX-JAX was the only simulator before impl existed
    asked = sim_config(cfg.to_dict().get("simulation", {})).impl
    now = physics(cfg, then["impl"] if then is not None and asked == "auto" else None)
    if then is not None and then != now:
        changed = ", ".join(
            f"{k} {then.get(k)!r} -> {now.get(k)!r}" for k in now if then.get(k) != now.get(k)
        )
        raise ExperimentError(
            f"{out} was made with other physics settings than this lsevo's defaults give "
            f"({changed}); set them in [simulation] to resume, or use another --out"
        )
    return now["impl"]


def _save_state(out: Path, tick: int, states: list[Any], parts: list[str]) -> None:
    """Checkpoint: the learner states after `tick` (from every process), then the commit
    point; written by the first process only."""
    leaves = jax.tree.leaves(to_host(states))
    if jax.process_index() != 0:
        return
    arrays = {f"leaf{i}": x for i, x in enumerate(leaves)}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    name = f"state-{tick:06d}.npz"
    results.atomic_write(out / name, lambda f: f.write(buffer.getvalue()))
    results.write_json(out / CHECKPOINT, {"tick": tick, "state": name, "parts": parts})
    for old in out.glob("state-*.npz"):
        if old.name != name:
            old.unlink()


def _restore(out: Path, template: list[Any], tidy: bool) -> tuple[int, list[Any], list[str]]:
    """(next tick, states, parts) from the checkpoint; (0, template, []) when there is none.
    With `tidy`, parts the checkpoint does not cover (a tick in flight at a crash) are deleted."""
    path = out / CHECKPOINT
    if not path.exists():
        for part in results.parts(out) if tidy else ():  # a first tick never checkpointed
            part.unlink()
        return 0, template, []
    try:
        check = json.loads(path.read_text())
        with np.load(out / check["state"]) as saved:
            arrays = [saved[f"leaf{i}"] for i in range(len(saved.files))]
    except (OSError, ValueError, KeyError) as e:
        raise ExperimentError(f"{path}: damaged checkpoint ({e}); start a new --out") from e
    leaves, treedef = jax.tree.flatten(template)
    if len(arrays) != len(leaves):
        raise ExperimentError(f"{path}: checkpoint does not fit this experiment's learners")
    restored = [
        jax.random.wrap_key_data(a, impl=jax.random.key_impl(t))
        if is_key(t)
        else np.asarray(a, dtype=t.dtype)
        for a, t in zip(arrays, leaves, strict=True)
    ]
    keep = set(check["parts"])
    for part in results.parts(out) if tidy else ():
        if part.name not in keep:
            part.unlink()
    return check["tick"] + 1, jax.tree.unflatten(treedef, restored), list(check["parts"])


class _Stop:
    """Ctrl-C sets a flag; the loop stops after the tick in flight."""

    def __init__(self) -> None:
        self.requested = False

    def agreed(self) -> bool:
        """Whether to stop now: under jax.distributed, as soon as any process was asked to,
        so that every process leaves the loop after the same tick."""
        self.requested = any_process(self.requested)
        return self.requested

    def __call__(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nstopping after this tick (Ctrl-C again to abort)", file=sys.stderr)


def _progress(
    engine: Engine, done_evals: int, finished: int, rate: float, sim_rate: float, util: float
) -> str:
    total = len(engine.runs) * engine.cfg.budget
    eta = (total - done_evals) / rate if rate > 0 else float("inf")
    bar = "#" * round(30 * done_evals / total)
    return (
        f"[{bar:<30}] runs {finished}/{len(engine.runs)}  evals {done_evals}/{total}  "
        f"{rate:,.0f} evals/s  {sim_rate:,.0f} sim s/s  lanes {util:.0%}  "
        f"ETA {eta / 60:,.1f} min"
    )


def run(
    cfg: ExperimentConfig, out: str | Path, show_progress: bool = True, profile: bool = False
) -> Summary:
    """Start or resume the experiment `cfg` in `out`; `profile` times every tick's phases
    (waiting for each, so the run is a little slower) into its TickStat.

    Under jax.distributed every process calls this with the same arguments (`out` on a shared
    file system); the first process writes the directory, all of them compute.
    """
    out, first = Path(out), jax.process_index() == 0
    show_progress &= first
    impl = open_directory(cfg, out) if first else None
    engine = Engine(cfg, impl=impl)
    tick, states, parts = _restore(out, engine.init(), tidy=first)
    states = engine.place(states)
    done = engine.evaluations(states)
    stop = _Stop()
    previous = signal.signal(signal.SIGINT, stop)
    t0, evals, lanes_used, saved, log = time.perf_counter(), 0, 0, tick - 1, []
    finished = engine.finished(states)  # every process computes it: a collective
    try:
        while finished < len(engine.runs) and tick < engine.max_ticks:
            started, phases = time.perf_counter(), {} if profile else None
            states, rows, lanes = engine.tick(states, tick, phases)
            clock = PhaseClock(phases)
            if len(rows):
                name = f"tick-{tick:06d}.parquet"
                if first:
                    results.write_evaluations(out, rows, name)
                parts.append(name)
            evals, lanes_used = evals + len(rows), lanes_used + sum(lanes)
            if (tick + 1) % cfg.checkpoint_every == 0 or stop.agreed():
                _save_state(out, tick, states, parts)
                saved = tick
            clock("store")
            log.append(TickStat(tick, lanes, len(rows), time.perf_counter() - started, phases))
            finished = engine.finished(states)
            if show_progress:
                wall = time.perf_counter() - t0
                rate = evals / wall if wall else 0.0
                line = _progress(
                    engine,
                    done + evals,
                    finished,
                    rate,
                    rate * cfg.trial_seconds,
                    evals / max(lanes_used, 1),
                )
                print(
                    "\r" + line if sys.stderr.isatty() else line,
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
                if not sys.stderr.isatty():
                    print(file=sys.stderr)
            tick += 1
            if stop.agreed():
                break
        if saved < tick - 1:
            _save_state(out, tick - 1, states, parts)
    finally:
        signal.signal(signal.SIGINT, previous)
        if show_progress and sys.stderr.isatty():
            print(file=sys.stderr)
    return Summary(
        ticks=tick,
        finished_runs=finished,
        total_runs=len(engine.runs),
        evaluations=done + evals,
        interrupted=stop.requested,
        wall_s=time.perf_counter() - t0,
        lane_utilisation=evals / max(lanes_used, 1),
        tick_log=tuple(log),
    )
