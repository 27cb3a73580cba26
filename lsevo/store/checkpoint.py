"""Checkpoints of an experiment's results directory (lsevo.experiment.runner): its commit
record and what it covers, in the resumable-directory protocol of lsevo.store.directory.

    DIR/checkpoint.json   {"format_version": `FORMAT_VERSION`, "tick": the last completed
                          tick, "state": its state file, "parts": the evaluation parts it
                          covers, "rows": {part: row count}}
    DIR/state-<tick>.npz  the learner states after that tick, their leaves as leaf0, leaf1, ...

The state is written first and checkpoint.json last: it is the commit point. Resuming reads the
checkpoint back and verifies every part it counts; damaged files are set aside as
``_damaged-NAME`` (which `lsevo.store.results.parts` skips) and the run starts again from
tick 0. Reading gives numpy arrays; the runner turns them into learner states. `seal` compacts a
directory (one part, a compressed state) for git or a carry to another machine; `archive`
shrinks a finished, sealed one further to what reports and replays read (an archive is final:
its checkpoint says "archived" and names no state).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from lsevo.store import directory, files, results
from lsevo.store.directory import Damage
from lsevo.store.files import ExperimentError

CHECKPOINT = "checkpoint.json"
SEALED = "sealed.parquet"  # the one part of a sealed directory (`seal`)
# checkpoint.json's format, recorded as "format_version". A checkpoint that records none is of
# version 1 if it counts its parts' rows, else of version 0.
FORMAT_VERSION = 1


def _rows_uncounted(check: dict) -> dict:
    """Version 0 -> 1. Version 0 counts no rows: "rows" None, so that `verify` checks its parts
    for readability and fit alone."""
    return {**check, "rows": None}


MIGRATIONS: files.Migrations = {0: _rows_uncounted}


class Saved(NamedTuple):
    """A verified checkpoint: its tick, its learner state's leaves and each part's rows."""

    tick: int
    leaves: list[np.ndarray]
    rows: dict[str, int]


def write(
    out: Path,
    tick: int,
    leaves: Sequence[np.ndarray],
    parts: dict[str, int],
    compress: bool = False,
) -> None:
    """Checkpoint DIR after `tick`: the learner state's `leaves` (`compress`ed for `seal`),
    then the commit point (with each part's row count); older states are deleted."""
    buffer = io.BytesIO()
    save = np.savez_compressed if compress else np.savez
    save(buffer, **{f"leaf{i}": x for i, x in enumerate(leaves)})
    name = f"state-{tick:06d}.npz"
    files.atomic_write(out / name, lambda f: f.write(buffer.getvalue()))
    check = {
        "format_version": FORMAT_VERSION,
        "tick": tick,
        "state": name,
        "parts": list(parts),
        "rows": parts,
    }
    directory.commit(out / CHECKPOINT, check)
    for old in out.glob("state-*.npz"):
        if old.name != name:
            old.unlink()


class Archived(ExperimentError):
    """A results directory that `archive` made final: there is no learner state to resume."""


def read(out: Path) -> tuple[dict[str, Any], list[np.ndarray]]:
    """checkpoint.json, read as the current format (`MIGRATIONS`), and its state's arrays;
    Damage saying what is wrong with them, Archived for an archive (`archive`), ExperimentError
    for a newer format."""
    path = out / CHECKPOINT
    check = directory.read_record(path, "checkpoint")
    if check.get("archived") is True:
        raise Archived(
            f"{out} is an archive (every row's fitness, the parameters of each run's best "
            "alone, no learner state): it cannot be resumed; the same config, --robots and "
            "--repetitions run into another --out give back every row"
        )
    version = check.get("format_version", 1 if "rows" in check else 0)
    if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION:
        raise ExperimentError(  # not Damage: nothing is set aside or recomputed
            f"{path}: checkpoint format {version} is newer than this lsevo reads "
            f"({FORMAT_VERSION}); resume it with the lsevo that wrote it"
        )
    try:
        check = files.migrated(check, version, FORMAT_VERSION, MIGRATIONS, "checkpoint")
        names, rows = check["parts"], check["rows"]  # rows None: uncounted (version 0)
        if not (isinstance(check["tick"], int) and isinstance(check["state"], str)):
            raise ValueError("'tick' or 'state' is of the wrong type")
        if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            raise ValueError("'parts' is not a list of names")
        if rows is not None and not (isinstance(rows, dict) and set(rows) == set(names)):
            raise ValueError("'rows' does not count the parts")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise Damage(path, f"{path}: unreadable checkpoint ({e})") from e
    state = out / Path(check["state"]).name
    try:
        with np.load(state) as saved:
            arrays = [saved[f"leaf{i}"] for i in range(len(saved.files))]
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise Damage(state, f"{state}: unreadable learner state ({e})") from e
    return check, arrays


def verify(
    out: Path, check: dict[str, Any], section: dict[str, Any]
) -> tuple[dict[str, int], list[Damage]]:
    """The rows of each part checkpoint `check` counts, and what is wrong with them (each part
    must be readable, fit the experiment `section` and hold the rows the checkpoint counts)."""
    rows, found = {}, []
    for name in check["parts"]:
        counted = (check["rows"] or {}).get(name)
        path = out / results.EVALUATIONS / name
        count, problems = directory.check_part(path, section, counted, "the checkpoint")
        if count is not None:
            rows[name] = count
        found += problems
    return rows, found


def resume(out: Path, leaves: int, section: dict[str, Any], tidy: bool) -> Saved | None:
    """The verified checkpoint to resume from, or None to start from tick 0.

    Args:
        out: the results directory.
        leaves: how many leaves this experiment's learner states have.
        section: the experiment's config.experiment, which every counted part must fit.
        tidy: whether to repair DIR (the process that writes it): damaged files are set aside
            and reported on stderr, parts the checkpoint does not cover (a tick in flight at a
            crash) are deleted.

    Returns:
        The checkpoint, or None where there is none or it is damaged.
    """
    if not (out / CHECKPOINT).exists():
        for part in results.parts(out) if tidy else ():  # a first tick never checkpointed
            part.unlink()
        return None
    try:
        check, arrays = read(out)  # Archived goes to the caller: nothing to repair
        rows, problems = verify(out, check, section)
        if len(arrays) != leaves:
            state = out / Path(check["state"]).name
            problems.append(Damage(state, f"{state}: does not fit this experiment's learners"))
    except Damage as e:
        problems = [e]
    if problems:
        if tidy:
            directory.set_aside(
                out,
                problems,
                "recomputing from tick 0 (only the last state is kept; the same keys give the "
                "same results)",
            )
        return None
    keep = set(check["parts"])
    for part in results.parts(out) if tidy else ():
        if part.name not in keep:
            part.unlink()
    return Saved(check["tick"], arrays, rows)


def seal(out: Path) -> bool:
    """Compact a checkpointed directory for git or a carry to another machine: the parts the
    checkpoint counts become one, ``evaluations/sealed.parquet`` (the same rows in the same
    order), and the learner state is stored compressed (the same arrays). Reading and resuming
    give the same results; a resumed run adds tick parts beside it. The new checkpoint is the
    commit point: an interrupted seal leaves the directory as it was, or sealed, with strays
    that the next resume deletes. Hold `directory.locked(out)` around it.

    Returns:
        False if there was nothing to compact (no parts, or sealed already).

    Raises:
        Damage: the checkpoint, its state or a part is damaged (`lsevo run` repairs it).
    """
    check, arrays = read(out)
    if check["parts"] in ([], [SEALED]):
        return False
    _, problems = verify(out, check, results.experiment(results.read_manifest(out)))
    if problems:
        raise problems[0]
    folder = out / results.EVALUATIONS
    frame = pd.concat(
        [pd.read_parquet(folder / name) for name in check["parts"]], ignore_index=True
    )
    results.write_evaluations(out, frame, SEALED)
    write(out, check["tick"], arrays, {SEALED: len(frame)}, compress=True)
    for name in check["parts"]:
        if name != SEALED:  # a sealed directory resumed: its old part is the new one now
            (folder / name).unlink(missing_ok=True)
    return True


def archive(out: Path) -> bool:
    """Shrink a finished, sealed directory to what a report, the ablation and a replay of each
    run's best controller read: every row with its fitness, the parameters of each run's
    fastest stable row alone (`results.best_rows`; the others null), and no learner state.
    The checkpoint, rewritten last, says "archived" (`read` refuses to resume it). The same
    config and keys regenerate every row, parameters included. Hold `directory.locked(out)`
    around it.

    Returns:
        False if the directory is an archive already.

    Raises:
        Damage: its checkpoint, state or part is damaged.
        ExperimentError: it is not sealed (`seal`) or not every run has spent its budget.
    """
    try:
        check, _ = read(out)
    except Archived:
        return False
    if check["parts"] != [SEALED]:
        raise ExperimentError(f"{out} is not sealed; `lsevo seal` it first")
    section = results.experiment(results.read_manifest(out))
    _, problems = verify(out, check, section)
    if problems:
        raise problems[0]
    frame = pd.read_parquet(out / results.EVALUATIONS / SEALED)
    counts = frame.groupby(results.RUN).size()
    runs = len(section["learners"]) * len(section["robots"]) * section["repetitions"]
    if len(counts) != runs or (counts < section["budget"]).any():
        raise ExperimentError(f"{out} is not finished: only a finished experiment is archived")
    keep = frame.index.isin(results.best_rows(frame))
    frame["params"] = [p if k else None for p, k in zip(frame["params"], keep, strict=True)]
    results.write_evaluations(out, frame, SEALED)
    final = {
        "format_version": FORMAT_VERSION,
        "tick": check["tick"],
        "archived": True,
        "parts": [SEALED],
        "rows": check["rows"],
    }
    directory.commit(out / CHECKPOINT, final)
    for state in out.glob("state-*.npz"):
        state.unlink()
    return True
