"""The files of a results directory: atomic writes, JSON without NaN, formats read through
their migrations, and the error of a directory that cannot be used. Every store module writes
through `atomic_write`."""

from __future__ import annotations

import json
import math
import os
import re
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any


class ExperimentError(ValueError):
    """A results directory that cannot take this experiment (made by another config, damaged)."""


TEMPORARY = re.compile(r"\..+\.[0-9a-f]{32}\.tmp")  # the name `atomic_write` writes through


def atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Write `path` through a hidden temporary file in its folder, synced, then renamed.

    The file gets the permissions the umask allows, as any new file would. An OSError that
    names no file (a full disk, seen by write) is raised again naming `path`.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.parent / f".{path.name}.{uuid.uuid4().hex}.tmp"
    try:
        with open(temporary, "xb") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        if error.filename is None and error.errno is not None:
            raise OSError(error.errno, error.strerror, str(path)) from error
        raise
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return path


def stray_temporaries(folder: Path) -> list[Path]:
    """The temporary files in `folder` that `atomic_write` never renamed: a process killed
    mid-write leaves one. Only the writer of `folder` may delete them."""
    return sorted(p for p in folder.glob(".*.tmp") if TEMPORARY.fullmatch(p.name))


def write_json(path: Path, data: Any, allow_nan: bool = True) -> Path:
    """Write `data` to `path` as indented JSON, atomically (`atomic_write`)."""
    text = json.dumps(data, indent=1, allow_nan=allow_nan) + "\n"
    return atomic_write(path, lambda file: file.write(text.encode()))


def json_value(value: Any) -> Any:
    """A JSON value: numpy scalars as Python ones, NaN and infinities (JSON has none) as None."""
    value = value.item() if hasattr(value, "item") else value
    return None if isinstance(value, float) and not math.isfinite(value) else value


Migrations = Mapping[int, Callable[[dict], dict]]  # format v -> a function reading v as v + 1


def migrated(document: dict, version: Any, current: int, migrations: Migrations, what: str) -> dict:
    """`document`, of format `version`, read as format `current`: `migrations[v]` applied for
    each v from `version` up to `current`, then "format_version" set to `current`.

    Raises:
        ValueError: naming `what`, for a version that is not an integer from 0 to `current`
            (a newer lsevo's file, or a damaged one).
    """
    if isinstance(version, bool) or not isinstance(version, int) or not 0 <= version <= current:
        raise ValueError(
            f"{what}: format_version {version!r} is not one this lsevo reads (0 to {current}; "
            "a newer lsevo's?)"
        )
    for older in range(version, current):
        document = migrations[older](document)
    return {**document, "format_version": current}
