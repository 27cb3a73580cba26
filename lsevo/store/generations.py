"""The results directory of a body evolution (lsevo.evolution.loop): written, read and checked.

    DIR/manifest.json              config, package versions, device, git commit
    DIR/generations/gen-NNNN.json  one per finished generation: "generation", "seconds" (wall
                                   time), "learn_seconds", "cpu_seconds" (the process's CPU
                                   time, every thread), "born" (every newborn: id, body in
                                   compact notation, parents, operators, traits, fitness in
                                   cm/s or null if unstable, params, curve), "population"
                                   (the ids of the survivors) and, with union "grow", "layout"
                                   (lsevo.sim.union.Layout of its padded batch)

A generation's file is its commit record (lsevo.store.directory), written atomically once the
generation is complete. Resuming (`resume`) reads every file back in order: a missing or damaged
one is set aside as ``_damaged-NAME`` with every later one (which derive from it), and the
evolution goes on from it; readers (`read`) refuse such a directory instead.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from lsevo.robots.body import Module, parse
from lsevo.sim.union import Layout
from lsevo.store import directory, files
from lsevo.store.directory import Damage
from lsevo.store.files import ExperimentError
from lsevo.store.results import MANIFEST

GENERATIONS = "generations"


def write_manifest(out: Path, manifest: dict[str, Any]) -> Path:
    """Write DIR/manifest.json atomically (no NaN)."""
    return files.write_json(out / MANIFEST, manifest, allow_nan=False)


def read_manifest(out: Path) -> dict[str, Any]:
    """DIR/manifest.json; ExperimentError naming it if unreadable."""
    try:
        return json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError) as e:
        raise ExperimentError(f"{out / MANIFEST}: unreadable ({e})") from e


def path(out: Path, generation: int) -> Path:
    """The file of generation number `generation`."""
    return out / GENERATIONS / f"gen-{generation:04d}.json"


def write(out: Path, record: dict[str, Any]) -> Path:
    """Write a finished generation's record atomically: the generation's commit record."""
    return directory.commit(path(out, record["generation"]), record)


def _checked(found: Path, number: int) -> dict[str, Any]:
    """The record of generation `number` in file `found`; Damage if it is unreadable, of
    another generation or holds a layout that is none."""
    record = directory.read_record(found, "generation file")
    try:
        if record["generation"] != number:
            raise ValueError(f"holds generation {record['generation']}")
        if "layout" in record:
            Layout.from_data(record["layout"])
    except (ValueError, KeyError, TypeError) as e:
        raise Damage(found, f"{found}: damaged generation file ({e})") from e
    return record


def verify(out: Path) -> tuple[list[dict[str, Any]], list[Damage]]:
    """The sound records of DIR, in order up to the first missing or damaged generation, and
    what is wrong: that generation's file and every later one, which derive from it."""
    paths = sorted((out / GENERATIONS).glob("gen-*.json"))
    records: list[dict[str, Any]] = []
    for number, found in enumerate(paths):
        expected = path(out, number)
        try:
            if found != expected:
                raise Damage(expected, f"{out / GENERATIONS}: generation {number} is missing")
            records.append(_checked(found, number))
        except Damage as e:
            after = f"follows generation {number}, missing or damaged"
            later = [Damage(p, f"{p}: {after}") for p in paths[number:] if p != e.path]
            return records, [e, *later]
    return records, []


def read(out: str | Path) -> list[dict[str, Any]]:
    """The finished generations' records, in order; ExperimentError if one is missing or bad."""
    records, problems = verify(Path(out))
    if problems:
        raise ExperimentError(str(problems[0])) from problems[0]
    return records


def resume(out: Path) -> list[dict[str, Any]]:
    """The records an evolution resumes from (`verify`), DIR repaired: the damaged generation
    and those after it set aside (lsevo.store.directory.set_aside), to be made again."""
    records, problems = verify(out)
    if problems:
        redo = f"going on from generation {len(records)} (the same seed gives the same ones)"
        directory.set_aside(out, problems, redo)
    return records


def population(out: str | Path) -> list[tuple[str, Module]]:
    """(label "DIR#id", body) of the latest population of a results directory."""
    records = read(out)
    if not records:
        raise ExperimentError(f"{out}: no finished generation in {Path(out) / GENERATIONS}")
    bodies = {born["id"]: born["body"] for record in records for born in record["born"]}
    return [(f"{out}#{i}", parse(bodies[i])) for i in records[-1]["population"]]
