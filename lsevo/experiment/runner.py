"""Running an experiment into a results directory: store, checkpoint, resume, progress.

    DIR/manifest.json              format, config, physics, package versions, device, git commit
    DIR/evaluations/tick-*.parquet one part per tick: every evaluation of that tick
    DIR/checkpoint.json            the last completed tick, the parts it covers, their rows
    DIR/state-<tick>.npz           the learner states after that tick
    DIR/.lock                      held (flock) by the one process writing DIR; names it

The directory follows the resumable-directory protocol (lsevo.store.directory): one writer,
which holds the lock; every file written atomically; checkpoint.json written last, the commit
point. On resume, parts newer than the checkpoint (from a tick that was in flight when the
process died) are deleted and their tick is run again with the same keys, giving results
identical to an uninterrupted run. Before resuming, every part the checkpoint counts is read
back and its rows counted: if one is missing or damaged (or the checkpoint or state is), the
damaged files are set aside as ``_damaged-*`` (which readers skip) and the run starts again from
tick 0, recomputing what was lost (only the last state is kept, and the results are
deterministic), so that a rerun repairs the directory. Ctrl-C stops after the current tick. A
second process on the same DIR is refused while the first one runs; the operating system
releases the lock when a process ends, SIGKILL included.
The files are written and read by lsevo.store.results and lsevo.store.checkpoint.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import platform
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import jax
import numpy as np
import pandas as pd

from lsevo.engine import Engine, PhaseClock
from lsevo.experiment import plan
from lsevo.experiment.config import ExperimentConfig, Shared
from lsevo.experiment.track import OnTick, Ticks, best_fitness
from lsevo.runtime import stall
from lsevo.runtime.checks import CheckError
from lsevo.runtime.hosts import any_process, is_key, to_host
from lsevo.sim import backend
from lsevo.sim.config import Impl, SimConfig
from lsevo.store import checkpoint, directory, results
from lsevo.store.files import ExperimentError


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


def _git(directory: Path, *args: str) -> str | None:
    """The output of `git args` run in `directory`, or None where git fails there."""
    try:
        out = subprocess.run(
            ["git", "-c", f"safe.directory={directory}", *args],
            cwd=directory,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def _git_commit(package: Path = Path(__file__).parents[1], start: Path | None = None) -> str | None:
    """The commit of the lsevo source that runs: of the package's own folder (an editable
    install or a clone), else of the clone of lsevo the run was started in (`start`, default
    the working directory; a `pip install .` copies the package out of it)."""
    found = _git(package, "rev-parse", "HEAD")
    if found:
        return found
    top = _git(Path.cwd() if start is None else start, "rev-parse", "--show-toplevel")
    if top and (Path(top) / "lsevo" / "experiment" / "runner.py").is_file():
        return _git(Path(top), "rev-parse", "HEAD")
    return None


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
    """A configuration with shared sections that gives back its TOML structure
    (ExperimentConfig, EvolveConfig)."""

    shared: Shared

    def to_dict(self) -> dict[str, Any]: ...


def ran_with(manifest: dict, where: str) -> SimConfig:
    """The physics a results directory's trials ran with, from its manifest (`where` names
    it), of any format (`lsevo.store.results.upgraded`); ExperimentError if it records none
    (format 0) or cannot be read."""
    try:
        then = results.upgraded(manifest)["physics"]
    except results.ResultsError as e:
        raise ExperimentError(f"{where}: {e}") from e
    if then is None:
        raise ExperimentError(f"{where}: the manifest records no physics settings")
    fields = {f.name for f in dataclasses.fields(SimConfig)}
    try:
        return SimConfig.from_dict({k: v for k, v in then.items() if k in fields}, where)
    except CheckError as e:
        raise ExperimentError(str(e)) from e


def physics(cfg: Configured, impl: Impl | None = None) -> dict[str, Any]:
    """Every SimConfig field the config's trials run with, defaults included, the simulator
    resolved (or `impl`), as JSON data: a change of lsevo's defaults, or of the machine that
    "auto" picks a simulator for, must not slip into a resumed experiment."""
    sim = backend.resolved(cfg.shared.sim, impl)
    return json.loads(json.dumps(dataclasses.asdict(sim)))


def manifest(
    cfg: Configured, config: dict[str, Any] | None = None, ran: dict[str, Any] | None = None
) -> dict[str, Any]:
    """A results directory's manifest: the config and where and with what it ran (`config`
    and `ran`: its `to_dict()` and `physics` where the caller made them already)."""
    return {
        "format_version": results.FORMAT_VERSION,
        "config": cfg.to_dict() if config is None else config,
        "physics": physics(cfg) if ran is None else ran,
        "versions": _versions(),
        "python": platform.python_version(),
        "device": [str(d) for d in jax.devices()],
        "git_commit": _git_commit(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def open_directory(
    cfg: Configured,
    out: Path,
    write: Callable[[Path, dict], Any] = results.write_manifest,
    config: dict[str, Any] | None = None,
) -> str:
    """Create DIR with its manifest (by `write`), or check that an existing DIR holds `cfg`
    (lsevo.store.directory.open_manifest) and was made with the physics it gives now; returns
    the simulator (impl) to run on: where cfg says "auto", the one DIR started with. `config`
    is `cfg.to_dict()` where the caller made it already. Call it holding the directory's
    lock."""
    config = cfg.to_dict() if config is None else config
    fresh = physics(cfg)  # what this lsevo and machine give: a new directory's
    stored = directory.open_manifest(out, config, lambda: manifest(cfg, config, fresh), write)
    then = stored["physics"]  # None: unknown (format 0)
    asked = cfg.shared.sim.impl
    kept = then is not None and asked == "auto" and then["impl"] != fresh["impl"]
    now = physics(cfg, then["impl"]) if kept else fresh
    if then is not None and then != now:
        changed = ", ".join(
            f"{k} {then.get(k)!r} -> {now.get(k)!r}"
            for k in sorted(then.keys() | now.keys())
            if then.get(k) != now.get(k)
        )
        raise ExperimentError(
            f"{out} was made with other physics settings than this lsevo's defaults give "
            f"({changed}); set them in [simulation] to resume, or use another --out"
        )
    return now["impl"]


def _save_state(out: Path, tick: int, states: list[Any], parts: dict[str, int]) -> None:
    """Checkpoint: the learner states after `tick` (from every process), then the commit
    point (with each part's row count); written by the first process only."""
    leaves = jax.tree.leaves(to_host(states))
    if jax.process_index() == 0:
        checkpoint.write(out, tick, leaves, parts)


def _restore(
    out: Path, template: list[Any], tidy: bool, section: dict[str, Any]
) -> tuple[int, list[Any], dict[str, int]]:
    """(next tick, states, {part: rows}) from the verified checkpoint (lsevo.store.checkpoint);
    (0, template, {}) when there is none or DIR is damaged (repaired when `tidy`)."""
    leaves, treedef = jax.tree.flatten(template)
    saved = checkpoint.resume(out, len(leaves), section, tidy)
    if saved is None:
        return 0, template, {}
    restored = [
        jax.random.wrap_key_data(a, impl=jax.random.key_impl(t))
        if is_key(t)
        else np.asarray(a, dtype=t.dtype)
        for a, t in zip(saved.leaves, leaves, strict=True)
    ]
    return saved.tick + 1, jax.tree.unflatten(treedef, restored), saved.rows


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


@contextlib.contextmanager
def _interruptible(stop: _Stop, tty: bool) -> Iterator[None]:
    """Ctrl-C sets `stop` while the block runs (then the handler before is back, and on a
    terminal the progress line is ended)."""
    previous = signal.signal(signal.SIGINT, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if tty:
            print(file=sys.stderr)


def _progress(
    engine: Engine, done_evals: int, finished: int, rate: float, sim_rate: float, util: float
) -> str:
    total = len(engine.runs) * engine.plan.budget
    eta = (total - done_evals) / rate if rate > 0 else float("inf")
    bar = "#" * round(30 * done_evals / total)
    return (
        f"[{bar:<30}] runs {finished}/{len(engine.runs)}  evals {done_evals}/{total}  "
        f"{rate:,.0f} evals/s  {sim_rate:,.0f} sim s/s  lanes {util:.0%}  "
        f"ETA {eta / 60:,.1f} min"
    )


def _stored_best(out: Path, parts: dict[str, int]) -> float:
    """The best fitness of the evaluation parts a resumed run starts from (NaN for none)."""
    best = float("nan")
    for name in parts:
        frame = pd.read_parquet(out / results.EVALUATIONS / name, columns=["fitness"])
        best = best_fitness(frame["fitness"].to_numpy(), best)
    return best


def _stalled(out: Path, tick: int, saved: int, idle: float) -> str:
    """The line a stalled run ends with (lsevo.runtime.stall.ending): tick `tick` in flight,
    the last checkpoint after tick `saved` (-1: none)."""
    resume = f"from the checkpoint of tick {saved}" if saved >= 0 else "from tick 0"
    return stall.said(f"{out}: tick {tick}", idle, resume)


def run(
    cfg: ExperimentConfig,
    out: str | Path,
    show_progress: bool = True,
    profile: bool = False,
    on_tick: OnTick | None = None,
    stall_s: float | None = None,
) -> Summary:
    """Start or resume the experiment `cfg` in `out`; `profile` times every tick's phases
    (waiting for each, so the run is a little slower) into its TickStat; `on_tick`, called
    after every tick once its evaluations are stored (by the first process only), gets a
    lsevo.experiment.track.TickReport. `stall_s`: where the trials run on this process's CPU
    cores, end the process (exit status `lsevo.runtime.stall.EXIT_STALLED`) once it has used no
    CPU time for that many seconds, a tick that never ends (None: wait for ever).

    Under jax.distributed every process calls this with the same arguments (`out` on a shared
    file system); the first process locks and writes the directory, all of them compute.
    """
    out = Path(out)
    with directory.locked(out) if jax.process_index() == 0 else contextlib.nullcontext():
        return _run(cfg, out, show_progress, profile, on_tick, stall_s)


def _run(
    cfg: ExperimentConfig,
    out: Path,
    show_progress: bool,
    profile: bool,
    on_tick: OnTick | None,
    stall_s: float | None,
) -> Summary:
    """`run` once the directory is this process's to write (or, on other processes, to read)."""
    first = jax.process_index() == 0
    show_progress &= first
    config = cfg.to_dict()  # once: the manifest's, the check against DIR's, the resume's
    impl = open_directory(cfg, out, config=config) if first else None
    engine = Engine(plan.experiment(cfg, impl))
    section = results.experiment({"config": config})
    tick, states, parts = _restore(out, engine.init(), tidy=first, section=section)
    states = engine.place(states)
    done = engine.evaluations(states)
    ticks = None
    if on_tick is not None and first:
        total = len(engine.runs) * engine.plan.budget
        best = _stored_best(out, parts)
        ticks = Ticks(total, len(engine.runs), engine.plan.trial_seconds, done, best)
    stop = _Stop()
    watched = stall_s if engine.simulator.on_host_cpu else None
    tty = show_progress and sys.stderr.isatty()
    end = stall.ending(lambda idle: _stalled(out, tick, saved, idle))
    with _interruptible(stop, tty), stall.watch(watched, end):
        t0, evals, lanes_used, saved, log = time.perf_counter(), 0, 0, tick - 1, []
        finished = engine.finished(states)  # every process computes it: a collective
        if show_progress and finished < len(engine.runs):
            print(
                f"{out}: tick {tick}: compiling the batched rollouts and running the first tick "
                "(a minute or more on a CPU; a new batch shape compiles again later)",
                file=sys.stderr,
                flush=True,
            )
        while finished < len(engine.runs) and tick < engine.max_ticks:
            started, phases = time.perf_counter(), {} if profile else None
            states, evaluations, lanes = engine.tick(states, tick, phases)
            clock = PhaseClock(phases)
            rows = engine.rows(evaluations)
            if len(rows):
                name = f"tick-{tick:06d}.parquet"
                if first:
                    results.write_evaluations(out, rows, name)
                parts[name] = len(rows)
            evals, lanes_used = evals + len(rows), lanes_used + sum(lanes)
            if (tick + 1) % cfg.checkpoint_every == 0 or stop.agreed():
                _save_state(out, tick, states, parts)
                saved = tick
            clock("store")
            seconds = time.perf_counter() - started
            log.append(TickStat(tick, lanes, len(rows), seconds, phases))
            finished = engine.finished(states)
            if ticks is not None:
                on_tick(ticks.report(tick, rows, finished, seconds))
            if show_progress:
                wall = time.perf_counter() - t0
                rate = evals / wall if wall else 0.0
                line = _progress(
                    engine,
                    done + evals,
                    finished,
                    rate,
                    rate * engine.plan.trial_seconds,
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
