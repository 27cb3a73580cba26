"""The `lsevo` command line: the robot suite, one body's facts, and trials of controllers.

Output is meant for scripts as much as people: `--json` prints one JSON document on stdout and
nothing else, whatever the simulator (while a --json command runs, stdout, the file descriptor
included, points at stderr, so that libraries' banners and log lines go there: `Document`);
progress and errors go to stderr. Exit statuses (`EXIT`): 0 done; 2 a mistake in the command
or its inputs (an unknown robot, a malformed body, a bad parameter file or config, a results
directory another run is writing), refused before anything is written; 3 a storage fault (a
read-only file system, a full disk), what was already written kept consistent; 75 a run that
stalled (`--stall-timeout` of `lsevo run` and `lsevo evolve run`), 130 stopped by Ctrl-C:
rerun the same command to resume; 141 stdout closed by its reader (`| head`). Each error is
one line on stderr, no traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from lsevo import runtime
from lsevo.robots import body as bodies
from lsevo.robots import suite
from lsevo.robots.traits import traits
from lsevo.runtime.stall import EXIT_STALLED
from lsevo.runtime.version import version
from lsevo.sim.config import DEFAULT_RULE, RULES, Rule

EXIT_USAGE, EXIT_STORAGE, EXIT_INTERRUPTED, EXIT_PIPE = 2, 3, 130, 141
STALL_TIMEOUT_S = 600.0  # `lsevo run --stall-timeout`: a tick always uses CPU time within this
STALL_HELP = (
    f"where the trials run on this machine's CPU, stop (exit status {EXIT_STALLED}, resumable) "
    "once the process has used no CPU time for S seconds, a computation that never ends "
    f"(default {STALL_TIMEOUT_S:.0f}; 0: wait for ever)"
)
TRACKS = {"csv": "track.csv"}  # `lsevo run --track`: the tracker's file in the results directory
RESUMABLE = ("lsevo run", "lsevo evolve")  # commands whose work a rerun resumes
KEPT = "; what was written is kept, rerun to resume"
EXIT = {
    0: "done",
    EXIT_USAGE: "a mistake in the command or its inputs, or a results directory in use; "
    "nothing written",
    EXIT_STORAGE: "a storage fault (read-only, full disk); what was written is kept consistent",
    EXIT_STALLED: "stalled: no CPU time used for --stall-timeout seconds (a computation that "
    "never ends); rerun the same command to resume",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); rerun the same command to resume",
    EXIT_PIPE: "stdout was closed before all of it was written (a reader such as `head` that "
    "stops early), as a shell reports a program SIGPIPE stopped",
}


class UsageError(Exception):
    """A mistake in what the user asked for; reported without a traceback."""


class Document(NamedTuple):
    """What a --json command returns: `main` prints it, as the one thing on stdout."""

    data: Any


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Point stdout at stderr while inside: sys.stdout and file descriptor 1, so that what
    libraries print from Python (Warp's banner and module loads) or from C goes to stderr."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _plural(count: int, word: str, words: str | None = None) -> str:
    """ "1 trial", "2 trials" (`words`: an irregular plural)."""
    return f"{count} {word if count == 1 else words or word + 's'}"


def _neighbour_rule(text: str) -> Rule:
    """--neighbours checked against lsevo.sim.config.RULES; a command checks it after its
    body, so that a misspelt robot is reported first."""
    if text not in RULES:
        raise UsageError(f"argument --neighbours: {text!r} is not one of {', '.join(RULES)}")
    return text


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose mistakes are a UsageError (one line, status 2), not an exit."""

    def error(self, message: str):
        raise UsageError(f"{message} (see {self.prog} --help)")


def seconds(text: str) -> float:
    """An argparse type: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive, finite number of seconds")
    return value


def seconds_or_off(text: str) -> float:
    """An argparse type: a positive, finite number of seconds, or 0 for none."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(
            f"{text!r} must be a positive, finite number of seconds, or 0 for none"
        )
    return value


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= `minimum`."""

    def integer(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            limit = "must not be negative" if minimum == 0 else f"must be at least {minimum}"
            raise argparse.ArgumentTypeError(f"{text!r} {limit}")
        return value

    return integer


count, natural = at_least(1), at_least(0)


def describe(name: str, body: bodies.Module, rule: Rule = DEFAULT_RULE) -> dict:
    """The facts `robots --json` and `show --json` print for one body."""
    from lsevo.sim import cpg

    kinds = [m.kind for _, m in bodies.walk(body)]
    net = cpg.network(body, rule)
    return {
        "name": name,
        "body": bodies.format(body),
        "modules": len(kinds),
        "hinges": kinds.count("hinge"),
        "bricks": kinds.count("brick"),
        "cpg_connections": len(net.pairs),
        "cpg_params": net.num_params,
        "traits": traits(body),
    }


def _table(rows: list[dict]) -> str:
    """The bodies' counts and traits (each trait's name cut to 6 letters), one line each."""
    names = list(rows[0]["traits"])
    head = f"{'name':<12} {'modules':>7} {'hinges':>6} {'bricks':>6} {'conns':>5} {'params':>6}"
    head += "".join(f" {trait[:6]:>6}" for trait in names)
    lines = [head] + [
        f"{r['name']:<12} {r['modules']:>7} {r['hinges']:>6} {r['bricks']:>6} "
        f"{r['cpg_connections']:>5} {r['cpg_params']:>6}"
        + "".join(f" {r['traits'][trait]:>6.2f}" for trait in names)
        for r in rows
    ]
    return "\n".join(lines)


def cmd_robots(args: argparse.Namespace) -> Document | None:
    rule = _neighbour_rule(args.neighbours)
    rows = [describe(n, suite.load(n), rule) for n in suite.names(args.extra)]
    if args.json:
        return Document(rows)
    print(_table(rows))
    return None


def cmd_show(args: argparse.Namespace) -> Document | None:
    name, body = _resolve(args.body)
    if args.mjcf:
        if args.json:
            raise UsageError("--mjcf and --json each print one document: choose one")
        from lsevo.analysis.render import scene_mjcf

        print(scene_mjcf(body, name=name))  # the trials' model, lit and coloured for a viewer
        return None
    from lsevo.sim import cpg  # JAX: once the body is known to be one

    info = describe(name, body, _neighbour_rule(args.neighbours))
    if args.json:
        return Document(info)
    print(_table([info]))
    print(f"body: {info['body']}")
    print("traits: " + ", ".join(f"{k} {v:.3f}" for k, v in info["traits"].items()))
    net = cpg.network(body, args.neighbours)
    order = ", ".join(f"{i}={bodies.path_name(p)}" for i, p in enumerate(bodies.hinge_paths(body)))
    print(f"hinge order: {order}")
    print(f"cpg connections ({args.neighbours}): {list(net.pairs)}")
    return None


def _resolve(spec: str) -> tuple[str, bodies.Module]:
    try:
        return suite.resolve(spec)
    except bodies.BodyError as e:
        raise UsageError(e.line()) from e
    except (LookupError, OSError, ValueError) as e:
        raise UsageError(str(e.args[0]) if e.args else str(e)) from e


def load_params(path: str, num_params: int) -> np.ndarray:
    """Controllers from a file: JSON (a list of vectors, or {"params": [...]}), .npy or text."""
    file = Path(path)
    try:
        with warnings.catch_warnings():  # numpy warns of an empty text file: an error below
            warnings.simplefilter("ignore")
            if file.suffix == ".json":
                data = json.loads(file.read_text())
                data = data["params"] if isinstance(data, dict) else data
            elif file.suffix == ".npy":
                data = np.load(file)
            else:
                data = np.loadtxt(file, ndmin=2)
            params = np.atleast_2d(np.asarray(data, dtype=np.float64))
    except (OSError, EOFError, ValueError, KeyError, TypeError, RecursionError) as e:
        lines = str(e).splitlines() or [type(e).__name__]
        reason = f"no 'params' key {e}" if isinstance(e, KeyError) else lines[0]
        raise UsageError(f"cannot read parameters from {path}: {reason}") from e
    if params.size == 0:
        raise UsageError(f"{path}: holds no parameters (expected rows of {num_params})")
    if params.ndim != 2 or params.shape[1] != num_params:
        raise UsageError(
            f"{path}: expected rows of {num_params} parameters for this body, got shape "
            f"{params.shape}"
        )
    bad = np.argwhere(~np.isfinite(params) | (params < 0) | (params > 1))
    if len(bad):
        row, col = bad[0]
        raise UsageError(f"{path}: parameter [{row}, {col}] = {params[row, col]} is outside [0, 1]")
    return params


def summary(speeds: np.ndarray) -> dict:
    """Summary statistics of a batch of trial speeds (cm/s), unstable (NaN) trials apart."""
    ok = speeds[np.isfinite(speeds)]
    stat = {"n": int(speeds.size), "unstable": int(speeds.size - ok.size)}
    if ok.size:
        stat.update(
            mean=float(ok.mean()),
            std=float(ok.std()),
            min=float(ok.min()),
            median=float(np.median(ok)),
            max=float(ok.max()),
        )
    return stat


def cmd_evaluate(args: argparse.Namespace) -> Document | None:
    name, body = _resolve(args.body)
    _neighbour_rule(args.neighbours)
    runtime.setup()
    import jax

    from lsevo.sim import backend, cpg, simulators
    from lsevo.sim.config import SimConfig
    from lsevo.sim.trial import make_trial, num_periods
    from lsevo.store.files import json_value

    net = cpg.network(body, args.neighbours)
    try:
        cfg = backend.resolved(SimConfig(impl=args.impl))
        backend.check_available(cfg.impl)
        num_periods(args.seconds, cfg)
    except (ValueError, RuntimeError) as e:
        raise UsageError(str(e)) from e
    if args.params:
        params = load_params(args.params, net.num_params)
    else:
        params = np.asarray(
            jax.random.uniform(jax.random.key(args.seed), (args.random, net.num_params))
        )
    simulator = simulators.kind(cfg.impl)
    compiling = " (compiling takes 15 to 40 s on a CPU)" if simulator.compiles else ""
    print(
        f"{name}: compiling the {simulator.title} trial and running "
        f"{_plural(len(params), 'controller')} for {args.seconds:g} s{compiling} ...",
        file=sys.stderr,
        flush=True,
    )
    t0 = time.perf_counter()
    speeds = np.asarray(make_trial(body, cfg, args.seconds, args.neighbours)(params))
    wall = time.perf_counter() - t0
    speed_list = [json_value(v) for v in speeds]
    result = {
        "robot": name,
        "seconds": args.seconds,
        "speeds": speed_list,
        "summary": summary(speeds),
        "wall_s": wall,
        "impl": cfg.impl,
    }
    if args.json:
        return Document(result)
    for i, s in enumerate(speeds):
        print(f"{i:4d} {s:8.3f} cm/s")
    st = result["summary"]
    line = f"{name}: {_plural(st['n'], 'trial')} of {args.seconds:g} s, {st['unstable']} unstable"
    if "mean" in st:
        line += (
            f"; speed mean {st['mean']:.3f} std {st['std']:.3f} min {st['min']:.3f} "
            f"median {st['median']:.3f} max {st['max']:.3f} cm/s"
        )
    print(f"{line} ({wall:.1f} s wall, compilation included)")
    return None


def _start_distributed(args: argparse.Namespace) -> None:
    """Join a jax.distributed job (one process per host) before anything uses a device.

    Without --coordinator etc. JAX detects the cluster (Slurm, Open MPI, Kubernetes, ...).
    """
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU-only jobs
    given = {
        "coordinator_address": args.coordinator,
        "num_processes": args.num_processes,
        "process_id": args.process_id,
    }
    try:
        jax.distributed.initialize(**{k: v for k, v in given.items() if v is not None})
    except (RuntimeError, ValueError) as e:
        raise UsageError(f"--distributed: cannot join the job: {e}") from e


def cmd_run(args: argparse.Namespace) -> int:
    from lsevo.experiment import config

    if args.distributed:  # the job is joined before anything else touches JAX
        runtime.setup()
        _start_distributed(args)
    try:  # then the config: its mistakes are reported before the simulators load
        chunk = {"robots": args.robots, "repetitions": args.repetitions}
        cfg = config.load(args.config, {k: v for k, v in chunk.items() if v is not None})
    except config.ConfigError as e:
        raise UsageError(str(e)) from e
    runtime.setup()
    import jax

    from lsevo.experiment import runner, track

    tracker = track.CsvTracker(Path(args.out) / TRACKS[args.track]) if args.track else None
    try:
        done = runner.run(
            cfg,
            args.out,
            show_progress=not args.quiet,
            on_tick=tracker,
            stall_s=args.stall_timeout or None,
        )
    except runner.ExperimentError as e:
        raise UsageError(str(e)) from e
    finally:
        if tracker is not None:
            tracker.close()

    status = EXIT_INTERRUPTED if done.interrupted else 0
    if jax.process_index() != 0:
        return status
    state = "interrupted; rerun the same command to resume" if done.interrupted else "done"
    print(
        f"{args.out}: {state}: {done.finished_runs}/{done.total_runs} runs finished, "
        f"{_plural(done.evaluations, 'evaluation')}, {_plural(done.ticks, 'tick')}, "
        f"{done.wall_s:.1f} s, lane utilisation {done.lane_utilisation:.0%}"
    )
    return status


def cmd_report(args: argparse.Namespace) -> None:
    from lsevo.analysis import report
    from lsevo.store import results

    if args.out is None and len(args.dirs) > 1:
        raise UsageError("several result directories need --out REPORT_DIR")
    out = Path(args.out) if args.out else Path(args.dirs[0]) / "report"
    try:
        frame, manifest = results.load(args.dirs)
        axes = [name.strip() for name in args.traits.split(",")]
        written = report.write(frame, manifest, out, axes, args.dirs, gaits=args.gaits)
    except ValueError as e:  # results.ResultsError is a ValueError; OSError: EXIT_STORAGE
        raise UsageError(str(e)) from e
    print("\n".join(map(str, written)))


def cmd_render(args: argparse.Namespace) -> None:
    from lsevo.analysis import measures, render
    from lsevo.experiment.config import ConfigError, from_dict
    from lsevo.store import results

    try:
        frame, manifest = results.load([args.dir])
        cfg = from_dict(manifest["config"], str(Path(args.dir) / results.MANIFEST))
    except (ValueError, OSError, ConfigError) as e:
        raise UsageError(str(e)) from e
    try:
        best = measures.best_evaluation(frame, args.robot, args.learner, args.repetition)
    except LookupError as e:
        raise UsageError(str(e.args[0])) from e
    name, body = _resolve(args.robot)
    seconds = cfg.shared.trial_seconds if args.seconds is None else args.seconds
    if args.viewer:
        _view_champion(args, best, name, body, seconds, cfg.shared)
        return
    out = Path(args.out or Path(args.dir) / "render" / f"{name}-{best.learner}.gif")
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        path, speed = render.gait_video(
            body, np.asarray(best.params), out, seconds, cfg.shared.sim, rule=cfg.shared.neighbours
        )
    except render.RenderError as e:
        raise UsageError(str(e)) from e
    print(
        f"{path}: {name}, {best.learner} repetition {best.repetition} evaluation "
        f"{best.evaluation}: {best.fitness:.3f} cm/s in the experiment, {speed:.3f} cm/s "
        f"in this {seconds:g} s MuJoCo C replay"
    )


def _view_champion(args, best, name: str, body: bodies.Module, seconds: float, shared) -> None:
    """`render --viewer`: the champion's replay in MuJoCo's interactive viewer."""
    from lsevo.analysis import render, viewer

    if args.out:
        raise UsageError("--viewer shows the gait in a window, --out films it: choose one")
    try:
        shown = viewer.replay(body, np.asarray(best.params), seconds, shared.sim, shared.neighbours)
        print(
            f"{name}, {best.learner} repetition {best.repetition} evaluation {best.evaluation}: "
            f"{shown.speed:.3f} cm/s in this {seconds:g} s MuJoCo C replay, looping; close the "
            "window to stop",
            file=sys.stderr,
        )
        viewer.view(shown)
    except render.RenderError as e:
        raise UsageError(str(e)) from e


def cmd_suite_select(args: argparse.Namespace) -> Document | None:
    from lsevo.evolution import selection

    fixed = [_resolve(spec) for spec in args.fixed]
    seen = {bodies.format(body) for _, body in fixed}
    if len(seen) < len(fixed):
        raise UsageError(f"--with names one body twice: {args.fixed}")
    if args.n < len(fixed):
        raise UsageError(f"--n {args.n} is fewer than the {len(fixed)} --with bodies, which count")
    candidates = []
    try:
        population = selection.read_population(args.population)
    except (ValueError, OSError) as e:  # ExperimentError is a ValueError
        raise UsageError(str(e)) from e
    for label, body in population:
        if bodies.format(body) not in seen:
            seen.add(bodies.format(body))
            candidates.append((label, body))
    every = fixed + candidates
    points = selection.trait_points([body for _, body in every])
    scaled = selection.normalise(points)
    try:  # the --with bodies count toward N
        more = args.n - len(fixed)
        chosen = (
            selection.select(scaled, more, range(len(fixed))) if more else list(range(len(fixed)))
        )
    except ValueError as e:
        raise UsageError(f"{e.args[0]} (a duplicate counts once)") from e
    distances = np.linalg.norm(scaled[:, None] - scaled[None], axis=-1)
    rows = [
        {
            "label": every[i][0],
            "body": bodies.format(every[i][1]),
            "fixed": i < len(fixed),
            "traits": dict(zip(selection.TRAITS, points[i].tolist(), strict=True)),
        }
        for i in chosen
    ]
    result = {
        "traits": list(selection.TRAITS),
        "population": len(population),
        "candidates": len(candidates),
        "min_distance": selection.spread(distances, chosen),
        "selected": rows,
    }
    if args.out:
        from lsevo.store.files import atomic_write

        text = "".join(f"{row['body']}  # {row['label']}\n" for row in rows)
        atomic_write(Path(args.out), lambda file: file.write(text.encode()))
    if args.json:
        return Document(result)
    head = " ".join(f"{name[:6]:>6}" for name in selection.TRAITS)
    print(f"{'#':>3} {head}  body (label)")
    for k, row in enumerate(rows):
        values = " ".join(f"{v:6.2f}" for v in row["traits"].values())
        mark = " fixed" if row["fixed"] else ""
        print(f"{k:>3} {values}  {row['body']} ({row['label']}{mark})")
    print(
        f"{_plural(len(rows), 'body', 'bodies')} from {len(candidates)} distinct candidates; "
        f"smallest pairwise distance {result['min_distance']:.3f} in the min-max scaled 7-D "
        "trait space"
    )
    return None


def cmd_evolve_run(args: argparse.Namespace) -> None:
    from lsevo.evolution import loop, report
    from lsevo.experiment.config import ConfigError
    from lsevo.experiment.runner import ExperimentError

    try:
        cfg = loop.load(args.config)
        runtime.setup()
        done = loop.run(cfg, args.out, args.max_minutes, stall_s=args.stall_timeout or None)
    except (ConfigError, ExperimentError) as e:
        raise UsageError(str(e)) from e
    state = "complete" if done.complete else "not finished; rerun the same command to resume"
    print(
        f"{args.out}: {done.generations}/{done.total} generations, {done.ran} in this call "
        f"({done.wall_s:.1f} s): {state}"
    )
    if not args.no_report:
        print("\n".join(map(str, report.write([args.out], Path(args.out) / "report"))))


def cmd_evolve_report(args: argparse.Namespace) -> None:
    from lsevo.evolution import report
    from lsevo.experiment.runner import ExperimentError

    try:
        written = report.write(args.dirs, args.out or Path(args.dirs[0]) / "report")
    except ExperimentError as e:
        raise UsageError(str(e)) from e
    print("\n".join(map(str, written)))


def cmd_seal(args: argparse.Namespace) -> None:
    from lsevo.store import checkpoint, results
    from lsevo.store.directory import Damage, locked

    for directory in map(Path, args.dirs):
        before = _bytes(directory)
        try:
            with locked(directory):
                if not (directory / checkpoint.CHECKPOINT).is_file():
                    raise UsageError(f"{directory}: no checkpoint.json: not a results directory")
                parts = len(results.parts(directory))
                sealed = checkpoint.seal(directory)
                archived = args.archive and checkpoint.archive(directory)
        except checkpoint.Archived:
            print(f"{directory}: an archive already, {before / 1e6:.2f} MB")
            continue
        except Damage as e:
            raise UsageError(f"{e}; rerun its `lsevo run` to repair it") from e
        except ValueError as e:  # ExperimentError (held by another run), ResultsError
            raise UsageError(str(e)) from e
        state = f"{_plural(parts, 'part')} -> 1" if sealed else "sealed already"
        state += ", archived" if archived else ""
        print(f"{directory}: {state}, {before / 1e6:.2f} MB -> {_bytes(directory) / 1e6:.2f} MB")


def _bytes(directory: Path) -> int:
    """The bytes of the files under a directory."""
    return sum(f.stat().st_size for f in directory.rglob("*") if f.is_file())


def parser() -> argparse.ArgumentParser:
    """The `lsevo` argument parser; its mistakes raise UsageError."""
    statuses = " | ".join(f"{code} {meaning}" for code, meaning in EXIT.items())
    p = _Parser(
        prog="lsevo",
        description="Lifetime learning for modular robots.",
        epilog=f"exit statuses: {statuses}.",
    )
    p.add_argument("--version", action="version", version=f"lsevo {version()}")
    sub = p.add_subparsers(dest="command", required=True)
    neighbours = argparse.ArgumentParser(add_help=False)
    neighbours.add_argument(
        "--neighbours",
        default=DEFAULT_RULE,
        help="CPG neighbour rule: within2 (paper) or exactly2 (authors' code)",
    )
    r = sub.add_parser("robots", parents=[neighbours], help="list the test suite")
    r.add_argument("--json", action="store_true")
    r.add_argument("--extra", action="store_true", help="include ant and park")
    r.set_defaults(func=cmd_robots)
    s = sub.add_parser("show", parents=[neighbours], help="facts about one body")
    s.add_argument("body", help="suite name, compact-notation string or robot file")
    s.add_argument("--json", action="store_true")
    s.add_argument(
        "--mjcf",
        action="store_true",
        help="print the body's standalone MJCF (floor, light, colours, the trials' settings)",
    )
    s.set_defaults(func=cmd_show)
    e = sub.add_parser("evaluate", parents=[neighbours], help="run trials of CPG controllers")
    e.add_argument("body", help="suite name, compact-notation string or robot file")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("--random", type=count, metavar="N", help="N uniform random controllers")
    src.add_argument("--params", metavar="FILE", help="controllers in [0,1]^d: .json, .npy or text")
    e.add_argument("--seconds", type=seconds, default=60.0, help="trial length (default 60)")
    e.add_argument("--seed", type=natural, default=0, help="for --random (default 0)")
    e.add_argument("--json", action="store_true")
    e.add_argument(
        "--impl",
        default="auto",
        help="simulator: c (MuJoCo C), jax (MJX), warp (MJX on MuJoCo Warp); auto: C on a CPU",
    )
    e.set_defaults(func=cmd_evaluate)
    run = sub.add_parser(
        "run",
        help="start or resume an experiment (TOML config)",
        description="Start or resume an experiment in a results directory; one process at a "
        "time may write it. Ctrl-C stops after the current tick (exit status 130); rerunning "
        "the same command resumes, repairing a damaged directory by recomputing what was lost.",
        epilog=f"exit statuses: {statuses}.",
    )
    run.add_argument("config", help="experiment TOML, e.g. experiments/quick.toml")
    run.add_argument("--out", required=True, metavar="DIR", help="results directory")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--track",
        choices=sorted(TRACKS),
        help="also log every tick (evaluations, best so far, sim s per s) to DIR/track.csv",
    )
    run.add_argument(
        "--robots",
        type=lambda text: [name.strip() for name in text.split(",") if name.strip()],
        metavar="A,B",
        help="run only these robots of the config (a chunk: `lsevo report` joins chunks)",
    )
    run.add_argument(
        "--repetitions", type=int, metavar="N", help="in place of the config's repetitions"
    )
    run.add_argument(
        "--stall-timeout",
        type=seconds_or_off,
        default=STALL_TIMEOUT_S,
        metavar="S",
        help=STALL_HELP,
    )
    dist = run.add_argument_group("several hosts (docs/scaling.md)")
    dist.add_argument(
        "--distributed", action="store_true", help="one process per host, jax.distributed"
    )
    dist.add_argument("--coordinator", metavar="HOST:PORT", help="process 0's address")
    dist.add_argument("--num-processes", type=count, metavar="N")
    dist.add_argument("--process-id", type=natural, metavar="I")
    run.set_defaults(func=cmd_run)
    ren = sub.add_parser("render", help="film the best controller found for a robot (GIF/MP4)")
    ren.add_argument("dir", help="results directory")
    ren.add_argument("--robot", required=True)
    ren.add_argument("--learner", help="only this learner's runs")
    ren.add_argument("--repetition", type=natural, help="only this run (with --learner)")
    ren.add_argument("--seconds", type=seconds, help="replay length (default: the trial length)")
    ren.add_argument("--out", metavar="FILE", help="default DIR/render/ROBOT-LEARNER.gif")
    ren.add_argument(
        "--viewer", action="store_true", help="replay it in MuJoCo's interactive viewer instead"
    )
    ren.set_defaults(func=cmd_render)
    rep = sub.add_parser("report", help="report on an experiment's results (Markdown, HTML, JSON)")
    rep.add_argument(
        "dirs",
        nargs="+",
        metavar="DIR",
        help="results directory; several are read as one experiment",
    )
    rep.add_argument("--out", metavar="REPORT_DIR", help="where to write (default DIR/report)")
    rep.add_argument(
        "--traits",
        default="joints,symmetry",
        metavar="X,Y",
        help="the landscape's two traits (default joints,symmetry)",
    )
    rep.add_argument(
        "--gaits", action="store_true", help="also film each top-speed champion walking (GIF)"
    )
    rep.set_defaults(func=cmd_report)
    seal = sub.add_parser(
        "seal",
        help="compact results directories for git or a carry: one evaluations part, a "
        "compressed state; the same results",
    )
    seal.add_argument("dirs", nargs="+", metavar="DIR", help="results directory of `lsevo run`")
    seal.add_argument(
        "--archive",
        action="store_true",
        help="then keep only what reports and replays read (finished directories): every "
        "row's fitness, each run's best parameters, no learner state; final, not resumable",
    )
    seal.set_defaults(func=cmd_seal)
    evo = sub.add_parser("evolve", help="body evolution with lifetime learning (docs/evolution.md)")
    evo_sub = evo.add_subparsers(dest="evolve_command", required=True)
    er = evo_sub.add_parser(
        "run",
        help="start or resume an evolution",
        description="Start or resume the evolution of CONFIG in DIR. With --max-minutes it stops "
        "after the generation at which the next one would end past that wall time (each call "
        "runs at least one generation): rerun the same command to go on. Then it writes "
        "DIR/report (unless --no-report).",
    )
    er.add_argument("config", help="evolution TOML, e.g. experiments/evolve.toml")
    er.add_argument("--out", required=True, metavar="DIR", help="results directory")
    er.add_argument("--max-minutes", type=float, metavar="M", help="wall budget of this call")
    er.add_argument("--no-report", action="store_true", help="do not write DIR/report")
    er.add_argument(
        "--stall-timeout",
        type=seconds_or_off,
        default=STALL_TIMEOUT_S,
        metavar="S",
        help=STALL_HELP,
    )
    er.set_defaults(func=cmd_evolve_run)
    erep = evo_sub.add_parser("report", help="one report of one or several evolution runs")
    erep.add_argument("dirs", nargs="+", metavar="DIR", help="evolution results directories")
    erep.add_argument("--out", metavar="REPORT_DIR", help="default: the first DIR/report")
    erep.set_defaults(func=cmd_evolve_report)
    sui = sub.add_parser("suite", help="build a test suite of your own (the paper's method)")
    sui_sub = sui.add_subparsers(dest="suite_command", required=True)
    sel = sui_sub.add_parser(
        "select",
        help="choose N bodies of a population spread out in the 7-D trait space",
        description="Choose N bodies of a population that maximise their smallest pairwise "
        "distance in the paper's 7-D trait space (lsevo/evolution/selection.py).",
    )
    sel.add_argument(
        "population",
        nargs="+",
        metavar="POPULATION",
        help="a text file with one compact-notation body per line ('#' comments), or an "
        "evolution results directory (its latest population)",
    )
    sel.add_argument(
        "--n", type=count, required=True, help="the suite's size, the --with bodies included"
    )
    sel.add_argument(
        "--with",
        dest="fixed",
        action="append",
        default=[],
        metavar="BODY",
        help="a body the suite starts with (suite name, notation or robot file); repeatable",
    )
    sel.add_argument("--out", metavar="FILE", help="also write the chosen bodies, one per line")
    sel.add_argument("--json", action="store_true")
    sel.set_defaults(func=cmd_suite_select)
    return p


def simulation_setting(text: str) -> dict:
    """An argparse type: SimConfig overrides as the fields of a TOML inline table, for the
    benchmark scripts' repeatable setting options (`integrator = "Euler", timestep = 0.0025`)."""
    from lsevo.experiment.config import ConfigError, simulation_changes

    try:
        return simulation_changes(text)
    except ConfigError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _storage_fault(error: OSError) -> str:
    """An OSError in one line: the file and the system's reason."""
    reason = error.strerror or str(error)
    return f"{error.filename}: {reason}" if error.filename else reason


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status (`EXIT`), every error one line on stderr."""
    command = "lsevo"
    try:
        try:
            args = parser().parse_args(argv)
        except SystemExit as done:  # --help, --version
            return done.code if isinstance(done.code, int) else 0
        command = f"lsevo {args.command}"
        if getattr(args, "json", False):
            with _stdout_to_stderr():
                document = args.func(args)
            print(json.dumps(document.data, indent=1))
            status = 0
        else:
            status = args.func(args) or 0
        sys.stdout.flush()  # here, where a closed pipe is caught, not at exit
        return status
    except UsageError as e:
        print(f"{command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # not a storage fault: whoever read stdout has stopped reading
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python flushes at exit
        return EXIT_PIPE
    except OSError as e:
        kept = KEPT if command in RESUMABLE else ""
        print(f"{command}: storage error: {_storage_fault(e)}{kept}", file=sys.stderr)
        return EXIT_STORAGE
    except KeyboardInterrupt:
        kept = KEPT if command in RESUMABLE else ""
        print(f"\n{command}: interrupted{kept}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
