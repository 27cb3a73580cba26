"""The resumable-directory protocol, which every writer of a results directory follows: `lsevo
run` (lsevo.experiment.runner, its records lsevo.store.checkpoint), `lsevo evolve`
(lsevo.evolution.loop, lsevo.store.generations) and the PPO runner (experiments/rl.py).

    DIR/.lock          held (flock) by the one process writing DIR; names it
    DIR/manifest.json  what DIR holds: written once, when DIR is new; checked on every resume
    commit records     small JSON files, each naming the unit of work it covers (a tick's
                       checkpoint.json, a generation's gen-NNNN.json, a PPO run's runs/*.json)

A writer takes the lock (`locked`; a second writer gets ExperimentError naming the holder), then
opens the manifest (`open_manifest`: a new DIR gets one, an existing DIR must hold the same
config). A unit of work writes its files atomically, then its commit record (`commit`), last.
Resuming reads every commit record (`read_record`) and checks what it names (`check_part` for
evaluation parts): damaged files are set aside as ``_damaged-NAME`` (`set_aside`; readers skip
names starting "_"), files that no sound record covers (a unit in flight at a crash, the
temporary file of a write cut short) are deleted, and the writer redoes every unit not soundly
committed, with the same keys: the results equal an uninterrupted run's.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from lsevo.store import files, results
from lsevo.store.files import ExperimentError

LOCK = ".lock"
DAMAGED = "_damaged-"  # prefix of files set aside (results.parts skips names starting "_")


class Damage(ValueError):
    """A damaged file of a results directory: `path`, and the message, which names it."""

    def __init__(self, path: Path, message: str) -> None:
        super().__init__(message)
        self.path = path


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold DIR/.lock while writing DIR; ExperimentError naming the holder if another process
    holds it. The lock is an flock, which the system drops when its process ends (SIGKILL too).
    A DIR left without a manifest (refused) keeps no lock file, nor is it left behind if this
    call made it. Taking the lock of a results DIR (one with a manifest) deletes the temporary
    files of atomic writes that a killed writer left in DIR and its folders
    (`files.stray_temporaries`): they are never read, and their unit of work is redone."""
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out} is a file, not a results directory; use another --out")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 1000, 0).decode(errors="replace").strip() or "another process"
            raise ExperimentError(
                f"{out} is in use by {holder}; wait for it to end or stop it, or use another --out"
            ) from None
        try:
            since = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            os.ftruncate(fd, 0)
            note = f"pid {os.getpid()} on {socket.gethostname()} since {since}\n"
            os.pwrite(fd, note.encode(), 0)
            if (out / results.MANIFEST).exists():  # a results directory, not one passed by mistake
                for folder in (out, *(p for p in out.iterdir() if p.is_dir())):
                    for stray in files.stray_temporaries(folder):
                        stray.unlink()
            yield
        finally:
            if not (out / results.MANIFEST).exists():  # refused before writing anything
                path.unlink(missing_ok=True)
                if created:
                    with contextlib.suppress(OSError):
                        out.rmdir()
    finally:
        os.close(fd)  # releases the flock


def _differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """The "section.key" entries in which two configs (TOML structures) differ, sorted."""
    return sorted(
        f"{s}.{k}"
        for s in set(old) | set(new)
        for k in set(old.get(s, {})) | set(new.get(s, {}))
        if old.get(s, {}).get(k) != new.get(s, {}).get(k)
    )


def open_manifest(
    out: Path,
    config: dict[str, Any],
    new: Callable[[], dict[str, Any]],
    write: Callable[[Path, dict[str, Any]], Any],
) -> dict[str, Any]:
    """DIR's manifest: for a new DIR (none, or empty but for its lock) `new()`, written by
    `write`; else the stored one, read as the current format (lsevo.store.results.upgraded),
    which must hold `config` (the TOML structure). Call it holding `locked(out)`.

    Raises:
        ExperimentError: DIR is a file, holds other files but no manifest, has an unreadable
            manifest, or holds an experiment of another config.
    """
    path = out / results.MANIFEST
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out} is a file, not a results directory; use another --out")
    if not path.exists():
        if out.exists() and {p.name for p in out.iterdir()} - {LOCK}:
            raise ExperimentError(f"{out} exists, is not empty and has no {results.MANIFEST}")
        manifest = new()
        write(out, manifest)
        return manifest
    try:
        stored = results.upgraded(json.loads(path.read_text()))
        old = stored["config"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ExperimentError(
            f"{path} is unreadable ({e}); restore it from a backup or use another --out"
        ) from e
    config = json.loads(json.dumps(config))
    if old != config:
        raise ExperimentError(
            f"{out} holds an experiment made with a different config "
            f"(differs in {', '.join(_differences(old, config))}); use another --out"
        )
    return stored


def commit(path: Path, record: dict[str, Any]) -> Path:
    """Write a commit record atomically, after every file it names: the unit of work it covers
    is then complete. JSON without NaN, which every JSON reader parses."""
    return files.write_json(path, record, allow_nan=False)


def read_record(path: Path, what: str) -> dict[str, Any]:
    """A commit record's JSON object; Damage naming `path` and `what` it is if the file is
    missing, unreadable or holds no JSON object."""
    try:
        record = json.loads(path.read_text())
        if not isinstance(record, dict):
            raise ValueError(f"{type(record).__name__}, not a JSON object")
    except (OSError, ValueError) as e:
        raise Damage(path, f"{path}: unreadable {what} ({e})") from e
    return record


def check_part(
    path: Path, section: dict[str, Any], counted: int | None, counter: str
) -> tuple[int | None, list[Damage]]:
    """An evaluation part that a commit record names: its rows (None where it is unreadable)
    and what is wrong with it. It must be readable, fit the experiment `section`
    (lsevo.store.results.read_part) and hold the `counted` rows (None: any count), which
    `counter` ("the checkpoint") counts."""
    try:
        rows = len(results.read_part(path, section))
    except results.ResultsError as e:
        return None, [Damage(path, str(e))]
    if counted is not None and rows != counted:
        return rows, [Damage(path, f"{path}: holds {rows} rows, {counter} counts {counted}")]
    return rows, []


def set_aside(out: Path, problems: Sequence[Damage], redo: str) -> None:
    """Repair DIR before resuming it: rename each damaged file to _damaged-NAME beside it
    (kept, but no longer read) and say on stderr what was damaged and what is redone (`redo`,
    "recomputing from tick 0")."""
    for path in {problem.path for problem in problems}:
        if path.is_file():
            os.replace(path, path.with_name(DAMAGED + path.name))
    print(
        f"{out}: damaged:\n  " + "\n  ".join(map(str, problems)) + f"\n{out}: the damaged "
        f"files are set aside as {DAMAGED}*; {redo}",
        file=sys.stderr,
    )
