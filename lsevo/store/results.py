"""The results store: a directory with ``manifest.json`` and Parquet parts in ``evaluations/``.

``DIR/manifest.json`` is a JSON object holding at least ``config.experiment`` with learners,
robots, repetitions, budget, trial_seconds and seed; a run's also records its format
(``format_version``, `FORMAT_VERSION`), the physics its trials ran with, package versions,
device and git commit. A manifest of an older format is read through `MIGRATIONS`.
``DIR/evaluations/*.parquet`` hold one row per evaluation with the columns of `COLUMNS`
(``pandas.read_parquet(DIR / "evaluations")`` reads them all). Writers replace files atomically
(`lsevo.store.files.atomic_write`): they write a temporary file whose name starts with a dot
(which Parquet dataset readers skip) in the same folder, then rename it.

An experiment may be split over several directories (e.g. one per share of the robots, or one
per learner: the CPG learners' engine run and a PPO run): their configurations must agree
except for the robot and learner lists, a learner's own settings (``config.learners.NAME``)
only between directories that both run it, and a section that only one directory's
configuration has (the engine's ``controller`` and ``engine``) is that directory's own; no
evaluation may appear twice.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
from pandas.api import types

from lsevo.runtime.checks import is_integer, is_names, is_number
from lsevo.store import files

MANIFEST = "manifest.json"
EVALUATIONS = "evaluations"
SUFFIX = ".parquet"
ABSENT = "(absent)"
KEY = ["learner", "robot", "repetition", "evaluation"]
UNIONS = ("config.experiment.robots", "config.experiment.learners")  # merged, not compared
# column -> (dtype check, what it must be)
COLUMNS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learner": (types.is_string_dtype, "strings"),
    "robot": (types.is_string_dtype, "strings"),
    "repetition": (types.is_integer_dtype, "integers"),
    "evaluation": (types.is_integer_dtype, "integers"),
    "fitness": (types.is_float_dtype, "floats"),
    "unstable": (types.is_bool_dtype, "booleans"),
    "params": (types.is_object_dtype, "lists of floats"),
}


class ResultsError(ValueError):
    """Results that cannot be read or do not fit together; the message names the file."""


def _count(value: Any) -> bool:
    """A positive integer."""
    return is_integer(value) and value > 0


def _seconds(value: Any) -> bool:
    """A positive number."""
    return is_number(value) and value > 0


EXPERIMENT: dict[str, tuple[Callable[[Any], bool], str]] = {  # key -> (check, meaning)
    "learners": (is_names, "a non-empty list of distinct names"),
    "robots": (is_names, "a non-empty list of distinct names"),
    "repetitions": (_count, "a positive integer"),
    "budget": (_count, "a positive integer"),
    "trial_seconds": (_seconds, "a positive number"),
    "seed": (is_integer, "an integer"),
}


def experiment(manifest: dict) -> dict:
    """``manifest["config"]["experiment"]``, checked; ResultsError saying what is wrong."""
    config = manifest.get("config") if isinstance(manifest, dict) else None
    section = config.get("experiment") if isinstance(config, dict) else None
    if not isinstance(section, dict):
        raise ResultsError("manifest has no config.experiment object")
    for key, (check, meaning) in EXPERIMENT.items():
        if key not in section:
            raise ResultsError(f"manifest lacks config.experiment.{key}")
        if not check(section[key]):
            raise ResultsError(
                f"manifest's config.experiment.{key} must be {meaning}, got {section[key]!r}"
            )
    return section


# The manifest's format, which every run records as "format_version". Manifests written before
# formats were numbered record none; `format_version` tells them apart by what they hold. What a
# manifest records changes only with a new version and its migration (a SimConfig field added
# to "physics": the value the runs of the version before ran with).
FORMAT_VERSION = 2

# The physics settings a version-1 manifest may lack (the SimConfig fields added after manifests
# began to record the physics, each recorded from its addition on) and the values the runs it
# records ran with: every corner sphere, one physics step a loop iteration, on MJX-JAX, with
# lsevo's motor mapping, CPG output and position servos, and no start yaw.
PHYSICS_V1_LACKS: dict[str, Any] = {
    "corners": 8,
    "unroll": 1,
    "impl": "jax",
    "motor_mapping": "scaled",
    "output_neuron": "x",
    "output_scale": 1.0,
    "servo": "position",
    "velocity_gain": 2.0,
    "start_yaw": 0.0,
}


def _physics_unknown(manifest: dict) -> dict:
    """Version 0 -> 1. Version 0 (written before the physics were recorded) holds no "physics":
    the settings its runs ran with are unknown, None."""
    return {**manifest, "physics": None}


def _physics_completed(manifest: dict) -> dict:
    """Version 1 -> 2. Version 1's "physics" may lack the settings of `PHYSICS_V1_LACKS`: its
    runs ran with those values."""
    physics = manifest["physics"]
    return {**manifest, "physics": None if physics is None else {**PHYSICS_V1_LACKS, **physics}}


MIGRATIONS: files.Migrations = {0: _physics_unknown, 1: _physics_completed}


def format_version(manifest: dict) -> Any:
    """The format a manifest records; for one that records none, 1 if it holds "physics" (the
    first format to), else 0."""
    return manifest.get("format_version", 1 if "physics" in manifest else 0)


def upgraded(manifest: Any) -> dict:
    """`manifest` read as the current format (`FORMAT_VERSION`) through `MIGRATIONS`: then its
    "physics" holds every setting its runs ran with, or is None where they are unknown.

    Raises:
        ResultsError: for a manifest that is no JSON object, a "physics" that is no table or
            that its format must hold, or a format this lsevo does not know.
    """
    if not isinstance(manifest, dict):
        raise ResultsError(f"manifest is {type(manifest).__name__}, not a JSON object")
    physics = manifest.get("physics")
    if not isinstance(physics, dict | None):
        raise ResultsError(f"'physics' is {physics!r}, not a table")
    version = format_version(manifest)
    try:
        manifest = files.migrated(manifest, version, FORMAT_VERSION, MIGRATIONS, "manifest")
    except ValueError as e:
        raise ResultsError(str(e)) from e
    if "physics" not in manifest:
        raise ResultsError(f"manifest of format {version} lacks 'physics'")
    return manifest


def _check_columns(frame: pd.DataFrame) -> None:
    """ResultsError unless `frame` has every column of `COLUMNS` with a fitting dtype."""
    missing = [name for name in COLUMNS if name not in frame.columns]
    if missing:
        raise ResultsError(f"lacks column(s) {missing}; the store needs {list(COLUMNS)}")
    wrong = [
        f"{name} must hold {meaning} (dtype {frame[name].dtype})"
        for name, (check, meaning) in COLUMNS.items()
        if len(frame) and not check(frame[name].dtype)
    ]
    if wrong:
        raise ResultsError("; ".join(wrong))


RUN = ["learner", "robot", "repetition"]  # the columns that name a run


def rows(
    runs: Sequence[tuple[str, str, int]],
    run: Any,
    evaluation: Any,
    fitness: Any,
    params: Sequence[Any],
) -> pd.DataFrame:
    """Evaluation rows in the schema of `COLUMNS`, the one place where rows are made: row i is
    evaluation `evaluation[i]` of run `runs[run[i]]` (learner, robot, repetition) with speed
    `fitness[i]` (cm/s, NaN or inf for an unstable trial) and parameter vector `params[i]`.
    Fitness and parameters are stored as float64, whatever dtype they were computed in."""
    run = np.asarray(run, np.int64)
    fitness = np.asarray(fitness, np.float64)
    if not run.shape == fitness.shape == np.shape(evaluation) == (len(params),):
        raise ValueError(
            f"rows need one run, evaluation, fitness and params each: got {run.shape}, "
            f"{np.shape(evaluation)}, {fitness.shape} and {len(params)}"
        )
    named = [runs[i] for i in run.tolist()]
    return pd.DataFrame(
        {
            "learner": [learner for learner, _, _ in named],
            "robot": [robot for _, robot, _ in named],
            "repetition": np.array([repetition for _, _, repetition in named], np.int64),
            "evaluation": np.asarray(evaluation, np.int64),
            "fitness": fitness,
            "unstable": ~np.isfinite(fitness),
            "params": [np.asarray(p, np.float64) for p in params],
        }
    )


def best_rows(frame: pd.DataFrame) -> pd.Index:
    """The index labels of each run's fastest stable row (the first, where several tie)."""
    stable = frame[~frame["unstable"] & frame["fitness"].notna()]
    return pd.Index(stable.groupby(RUN, sort=False)["fitness"].idxmax().to_numpy())


def write_manifest(directory: str | Path, manifest: dict) -> Path:
    """Write ``DIR/manifest.json`` atomically, after checking its config.experiment."""
    experiment(manifest)
    return files.write_json(Path(directory) / MANIFEST, manifest, allow_nan=False)


def write_evaluations(directory: str | Path, frame: pd.DataFrame, name: str) -> Path:
    """Write `frame` as the part ``DIR/evaluations/<name>.parquet`` atomically (replacing it)."""
    if not name or Path(name).name != name or name.startswith((".", "_")):
        raise ResultsError(f"part name {name!r} must be a plain file name not starting with . or _")
    _check_columns(frame)
    path = Path(directory) / EVALUATIONS / (name if name.endswith(SUFFIX) else name + SUFFIX)
    return files.atomic_write(path, lambda file: frame.to_parquet(file, index=False))


def read_manifest(directory: Path) -> dict:
    """``DIR/manifest.json``, checked, in the current format (`upgraded`); ResultsError naming
    the file."""
    path = directory / MANIFEST
    try:
        manifest = upgraded(json.loads(path.read_text()))
        experiment(manifest)
    except FileNotFoundError as e:
        raise ResultsError(f"{path}: no manifest; is {directory} a results directory?") from e
    except (OSError, ValueError) as e:  # JSONDecodeError and ResultsError are ValueErrors
        raise ResultsError(f"{path}: {e}") from e
    return manifest


def parts(directory: Path) -> list[Path]:
    """The Parquet parts of ``DIR/evaluations``, sorted (hidden temporary files left out)."""
    folder = directory / EVALUATIONS
    if not folder.is_dir():
        return []
    return sorted(
        path
        for path in folder.iterdir()
        if path.suffix == SUFFIX and not path.name.startswith((".", "_"))
    )


def read_part(path: Path, section: dict) -> pd.DataFrame:
    """One part, its columns and its rows' learners, robots and repetitions checked against
    the manifest's config.experiment `section`; ResultsError naming the file."""
    try:
        frame = pd.read_parquet(path)
    except FileNotFoundError as e:
        raise ResultsError(f"{path}: missing") from e
    except (OSError, ValueError, pa.ArrowException) as e:
        raise ResultsError(f"{path}: not a readable Parquet file ({e})") from e
    try:
        _check_columns(frame)
    except ResultsError as e:
        raise ResultsError(f"{path}: {e}") from e
    for column, known in (("learner", section["learners"]), ("robot", section["robots"])):
        strange = sorted(set(frame[column]) - set(known))
        if strange:
            raise ResultsError(f"{path}: {column}(s) {strange} not in the manifest's {known}")
    outside = frame[(frame["repetition"] < 0) | (frame["repetition"] >= section["repetitions"])]
    if len(outside):
        raise ResultsError(
            f"{path}: repetition {int(outside['repetition'].iloc[0])} outside "
            f"0..{section['repetitions'] - 1}"
        )
    return frame


def _flatten(value: Any, prefix: str) -> dict[str, Any]:
    """Nested dicts as {dotted.key: leaf}."""
    if not isinstance(value, dict):
        return {prefix: value}
    flat: dict[str, Any] = {}
    for key, item in value.items():
        flat.update(_flatten(item, f"{prefix}.{key}"))
    return flat


def _shared(manifest: dict, other: dict) -> dict[str, Any]:
    """The config entries of `manifest` that `other` must match (module docstring)."""
    config, sections = manifest["config"], manifest["config"].keys() & other["config"].keys()
    both = set(experiment(manifest)["learners"]) & set(experiment(other)["learners"])
    entries = {
        key: value
        for section in sections
        for key, value in _flatten(config[section], f"config.{section}").items()
    }
    return {
        key: value
        for key, value in entries.items()
        if key not in UNIONS
        and not (key.startswith("config.learners.") and key.split(".")[2] not in both)
    }


def _differences(first: Path, manifest: dict, other: Path, other_manifest: dict) -> list[str]:
    """The config entries in which two manifests of one experiment must not differ, in words."""
    left, right = _shared(manifest, other_manifest), _shared(other_manifest, manifest)
    keys = list({**left, **right})
    return [
        f"{key} is {left.get(key, ABSENT)!r} in {first} but {right.get(key, ABSENT)!r} in {other}"
        for key in keys
        if left.get(key, ABSENT) != right.get(key, ABSENT)
    ]


def _merge(manifests: dict[Path, dict]) -> dict:
    """The first manifest, its robot and learner lists the unions of all (in order of
    appearance)."""
    items = list(manifests.items())
    for i, (first, manifest) in enumerate(items):
        for other, other_manifest in items[i + 1 :]:
            differences = _differences(first, manifest, other, other_manifest)
            if differences:
                raise ResultsError("not the same experiment: " + "; ".join(differences))
    merged = copy.deepcopy(items[0][1])
    for key in ("robots", "learners"):
        names = [name for m in manifests.values() for name in experiment(m)[key]]
        merged["config"]["experiment"][key] = list(dict.fromkeys(names))
    return merged


def _check_duplicates(frame: pd.DataFrame) -> None:
    """ResultsError naming the first evaluation recorded twice and the files holding it."""
    repeated = frame.duplicated(KEY, keep=False)
    if not repeated.any():
        return
    rows = frame[repeated]
    first = rows[KEY].iloc[0]
    files = rows.loc[(rows[KEY] == first).all(axis=1), "file"].unique()
    raise ResultsError(
        f"{int(repeated.sum())} rows repeat an evaluation; (learner, robot, repetition, "
        f"evaluation) = {tuple(first.tolist())} is in {', '.join(map(str, files))}"
    )


def load(directories: str | Path | Iterable[str | Path]) -> tuple[pd.DataFrame, dict]:
    """The evaluations of one experiment from one or several results directories, and its manifest.

    Rows are sorted by (learner, robot, repetition, evaluation); the manifest is the first
    directory's, with the union of the robot lists. ResultsError (a ValueError, naming the
    file) for a missing or bad manifest, no evaluations, an unreadable Parquet part, mismatched
    experiments or an evaluation recorded twice.
    """
    if isinstance(directories, str | Path):
        directories = [directories]
    paths = [Path(directory) for directory in directories]
    if not paths:
        raise ResultsError("no results directory given")
    if len({path.resolve() for path in paths}) < len(paths):
        raise ResultsError(f"a results directory is given twice: {[str(p) for p in paths]}")
    manifests = {path: read_manifest(path) for path in paths}
    merged = _merge(manifests)
    frames = []
    for path, manifest in manifests.items():
        files = parts(path)
        if not files:
            raise ResultsError(f"{path / EVALUATIONS}: no evaluations (no {SUFFIX} files)")
        section = experiment(manifest)
        frames += [read_part(file, section).assign(file=str(file)) for file in files]
    frames = [frame for frame in frames if len(frame)]
    if not frames:
        raise ResultsError(f"no evaluations: every part in {[str(p) for p in paths]} is empty")
    frame = pd.concat(frames, ignore_index=True)
    _check_duplicates(frame)
    frame = frame.drop(columns="file").sort_values(KEY, ignore_index=True)
    return frame, merged
