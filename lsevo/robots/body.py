"""Modular robot bodies: the compact notation, the module tree and its 2-D grid layout.

A body is a tree of `Module`s rooted at the core. The compact notation (docs/bodies.md) is

    body   := "core" "{" slots "}"          -- "core{}" is a lone core
    slots  := slot ("," slot)*
    slot   := face ":" module
    module := "H" rot? ("[" module "]")?     -- hinge; its one attachment is face "front"
            | "B" rot? ("{" slots "}")?      -- brick; faces front, left, right
    rot    := "(" integer ")"                -- degrees, a multiple of 90, default 0

A module is addressed by its `Path`, the faces taken from the core to reach it (the core is
`()`, written "core"; `("right", "front")` is written "core.right.front").

Hinge order: `hinge_paths` lists the hinges in `walk` order, a depth-first pre-order walk
that starts at the core and visits a module's children in the order written (revolve2's
convention). Joint i of the controller is hinge i of this list.

Grid layout: every module takes one cell of a 2-D grid, the core at (0, 0) with its faces
front = +x, left = +y, back = -x, right = -y. Each module has a heading (a unit vector): a
child on face "front" keeps its parent's heading, on a brick's "left"/"right" it turns by
+90/-90 degrees, and its cell is the parent's cell plus its heading. A module's cumulative
roll is the sum of the rotations from the core to it (itself included), mod 360. A brick of
roll 180 is upside down, so its left and right swap (left turns -90); a brick of roll 90 or
270 has its left/right faces pointing up/down, so a child there is not planar (an error).

Depth: a module's depth is its path's length; a body may be at most MAX_DEPTH modules deep
(parse, from_dict and validate refuse a deeper one before any other work; walks and the
layout are iterative, so no Python recursion limit is reached below it).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from importlib.resources.abc import Traversable
from pathlib import Path as FilePath
from typing import Literal, get_args

Kind = Literal["core", "brick", "hinge"]  # the module kinds
KINDS: tuple[Kind, ...] = get_args(Kind)
FACES: dict[Kind, tuple[str, ...]] = {
    "core": ("front", "right", "back", "left"),
    "brick": ("front", "left", "right"),
    "hinge": ("front",),
}
Path = tuple[str, ...]
MAX_DEPTH = 100  # modules from the core to the farthest one; the paper's bodies are under 15

_LETTERS = {"core": "core", "brick": "B", "hinge": "H"}
_KINDS = {letter: kind for kind, letter in _LETTERS.items()}
_ALL_FACES = frozenset(face for faces in FACES.values() for face in faces)
_TURN = {"front": 0, "left": 90, "back": 180, "right": -90}
_STEP = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}
_OPENER = {"core": "{", "brick": "{", "hinge": "["}
_CLOSE = {"{": "}", "[": "]", "(": ")"}
_INTEGER = re.compile(r"[+-]?\d+")
_ROTATION_END = re.compile(r"[()\[\]{},:]")
_WORD = re.compile(r"[A-Za-z_]+")
_TREE_KEYS = frozenset({"kind", "rotation", "children"})


def path_name(path: Path) -> str:
    """Human-readable module address, e.g. "core.right.front"."""
    return ".".join(("core", *path))


class BodyError(ValueError):
    """An invalid body; names the module's path and, from parse, the text column (1-based)."""

    def __init__(
        self, message: str, path: Path = (), *, text: str | None = None, column: int | None = None
    ):
        self.message, self.path, self.text, self.column = message, path, text, column
        shown = f"{message} (at {path_name(path)})"
        if text is not None and column is not None:
            shown = f"{message} (at {path_name(path)}, column {column}):\n    {text}\n"
            shown += " " * (column + 3) + "^"
        super().__init__(shown)

    def line(self) -> str:
        """The message, its path and column on one line (str() adds the text and a caret)."""
        where = path_name(self.path) if len(self.path) <= 8 else f"a module {len(self.path)} deep"
        column = "" if self.column is None else f", column {self.column}"
        return f"{self.message} (at {where}{column})"

    def located(self, text: str, column: int) -> BodyError:
        """The same error pointing at `column` of `text`."""
        return BodyError(self.message, self.path, text=text, column=column)


@dataclass(frozen=True)
class Module:
    """One module: its kind, its rotation about its attachment axis, and its children."""

    kind: Kind
    rotation: int = 0
    children: tuple[tuple[str, Module], ...] = ()


# --- compact notation ---------------------------------------------------------------------


class _Parser:
    """Recursive-descent parser that records the text column of every module's path."""

    def __init__(self, text: str):
        self.text, self.pos = text, 0
        self.columns: dict[Path, int] = {}

    def fail(self, message: str, path: Path, pos: int | None = None) -> BodyError:
        """A BodyError at `pos` (default: the current position)."""
        column = (self.pos if pos is None else pos) + 1
        return BodyError(message, path, text=self.text, column=column)

    def peek(self) -> str:
        """Next non-blank character ("" at the end), skipping the blanks."""
        while self.pos < len(self.text) and self.text[self.pos].isspace():
            self.pos += 1
        return self.text[self.pos : self.pos + 1]

    def word(self, what: str, path: Path) -> str:
        """The next run of letters (a module letter or a face name)."""
        self.peek()
        match = _WORD.match(self.text, self.pos)
        if match is None:
            found = repr(self.peek()) if self.peek() else "the end"
            raise self.fail(f"expected {what}, found {found}", path)
        self.pos = match.end()
        return match.group()

    def expect(self, char: str, path: Path, opened: int | None = None) -> None:
        """Consume `char`; `opened` is where the bracket it closes was opened."""
        if self.peek() == char:
            self.pos += 1
            return
        found = repr(self.peek()) if self.peek() else "the end"
        closes = "" if opened is None else f" to close the one at column {opened + 1}"
        raise self.fail(f"unbalanced brackets: expected {char!r}{closes}, found {found}", path)

    def module(self, path: Path) -> Module:
        """module := letter rot? children?, the children in the kind's own brackets."""
        self.peek()
        start = self.pos
        if len(path) > MAX_DEPTH:
            raise self.fail(_too_deep(), (), start)
        self.columns.setdefault(path, start + 1)
        letter = self.word("a module (core, H or B)", path)
        if letter not in _KINDS:
            raise self.fail(f"unknown module {letter!r} (expected core, H or B)", path, start)
        kind = _KINDS[letter]
        rotation = self.rotation(path)
        opener = _OPENER[kind]
        if self.peek() in ("{", "[") and self.peek() != opener:
            raise self.fail(f"a {kind}'s children go in {opener}{_CLOSE[opener]}", path)
        if kind == "core" and self.peek() != "{":
            raise self.fail("expected '{' after core", path)
        if self.peek() != opener:
            return Module(kind, rotation)
        opened = self.pos
        self.pos += 1
        if kind == "hinge":
            children = (("front", self.module((*path, "front"))),)
        else:
            children = self.slots(path, allow_empty=kind == "core")
        self.expect(_CLOSE[opener], path, opened)
        return Module(kind, rotation, children)

    def rotation(self, path: Path) -> int:
        """rot := "(" integer ")", 0 when absent; the integer is kept as written."""
        if self.peek() != "(":
            return 0
        opened = self.pos
        self.pos += 1
        end = _ROTATION_END.search(self.text, self.pos)
        if end is None or end.group() != ")":
            raise self.fail("unbalanced brackets: '(' is never closed", path, opened)
        value = self.text[self.pos : end.start()].strip()
        if not _INTEGER.fullmatch(value):
            raise self.fail(f"rotation {value!r} is not an integer", path)
        self.pos = end.end()
        return int(value)

    def slots(self, path: Path, allow_empty: bool) -> tuple[tuple[str, Module], ...]:
        """slots := face ":" module ("," face ":" module)*; each face's column is recorded."""
        if self.peek() == "}" and allow_empty:
            return ()
        children = []
        while True:
            self.peek()
            start = self.pos
            face = self.word("a face name", path)
            self.columns[(*path, face)] = start + 1
            self.expect(":", (*path, face))
            children.append((face, self.module((*path, face))))
            if self.peek() != ",":
                return tuple(children)
            self.pos += 1


def parse(text: str) -> Module:
    """Compact notation -> validated module tree; any problem is a BodyError."""
    if not text.strip():
        raise BodyError("empty input", text=text, column=1)
    parser = _Parser(text)
    body = parser.module(())
    trailing = parser.peek()
    if trailing in _CLOSE.values():
        raise parser.fail(f"unbalanced brackets: nothing to close with {trailing!r}", ())
    if trailing:
        raise parser.fail("trailing text after the body", ())
    try:
        validate(body)
    except BodyError as error:
        raise error.located(text, parser.columns[error.path]) from None
    return body


def format(body: Module) -> str:
    """Module tree -> canonical compact notation (", " and ": ", 0 rotations omitted)."""
    text = _LETTERS[body.kind] + (f"({body.rotation})" if body.rotation else "")
    if body.kind == "hinge":
        return text + "".join(f"[{format(child)}]" for _, child in body.children)
    if body.children or body.kind == "core":
        slots = ", ".join(f"{face}: {format(child)}" for face, child in body.children)
        text += "{" + slots + "}"
    return text


# --- tree walks and checks ----------------------------------------------------------------


def _too_deep() -> str:
    """The message for a body deeper than MAX_DEPTH."""
    return f"the body is nested more than {MAX_DEPTH} modules deep (lsevo's limit)"


def walk(body: Module) -> list[tuple[Path, Module]]:
    """Every module with its path: depth-first pre-order, core first, children as written."""
    found, stack = [], [((), body)]
    while stack:
        path, module = stack.pop()
        found.append((path, module))
        children = module.children if isinstance(module, Module) else ()
        stack += [((*path, face), child) for face, child in reversed(children)]
    return found


def hinge_paths(body: Module) -> list[Path]:
    """The hinge order: the paths of the hinges in walk() order."""
    return [path for path, module in walk(body) if module.kind == "hinge"]


def _check_module(module: Module, path: Path) -> None:
    """Check one module's kind, rotation and faces (not its place in the grid)."""
    if not isinstance(module, Module):
        raise BodyError(f"not a module: {module!r}", path)
    if module.kind not in KINDS:
        raise BodyError(f"unknown module kind {module.kind!r}", path)
    if (module.kind == "core") != (path == ()):
        raise BodyError("the body must be rooted at the core, and only there", path)
    rotation = module.rotation
    if not isinstance(rotation, int) or isinstance(rotation, bool):
        raise BodyError(f"rotation {rotation!r} is not an integer", path)
    if module.kind == "core" and rotation:
        raise BodyError("the core takes no rotation", path)
    if rotation % 90:
        raise BodyError(f"rotation {rotation} is not a multiple of 90", path)
    seen: set[str] = set()
    for face, _ in module.children:
        child_path = (*path, face)
        if face not in _ALL_FACES:
            raise BodyError(f"unknown face {face!r}", child_path)
        if face not in FACES[module.kind]:
            faces = ", ".join(FACES[module.kind])
            raise BodyError(f"a {module.kind} has no face {face!r} (only {faces})", child_path)
        if face in seen:
            raise BodyError(f"face {face!r} used twice", child_path)
        seen.add(face)


def _heading(parent: Module, face: str, heading: int, roll: int, path: Path) -> int:
    """The heading of the child on `face` of `parent` (heading, roll), docstring's rule."""
    turn = _TURN[face]
    if parent.kind == "brick" and face != "front":
        if roll in (90, 270):
            raise BodyError(f"not planar: the brick's {face} face points up/down", path)
        turn = -turn if roll == 180 else turn
    return (heading + turn) % 360


def layout(body: Module) -> dict[Path, tuple[int, int]]:
    """Grid cell of every module, in walk() order; BodyError if the body is invalid."""
    modules = walk(body)
    for path, module in modules:
        if len(path) > MAX_DEPTH:
            raise BodyError(_too_deep())
        _check_module(module, path)
    by_path = dict(modules)
    cells: dict[Path, tuple[int, int]] = {(): (0, 0)}
    owner = {(0, 0): ()}
    turns: dict[Path, tuple[int, int]] = {(): (0, 0)}  # path -> (heading, roll)
    for path, module in modules[1:]:  # pre-order: a parent is placed before its children
        parent, face = path[:-1], path[-1]
        heading, roll = turns[parent]
        heading = _heading(by_path[parent], face, heading, roll, path)
        dx, dy = _STEP[heading]
        cell = (cells[parent][0] + dx, cells[parent][1] + dy)
        if cell in owner:
            raise BodyError(f"shares cell {cell} with {path_name(owner[cell])}", path)
        cells[path], owner[cell] = cell, path
        turns[path] = (heading, (roll + module.rotation) % 360)
    return cells


def validate(body: Module) -> None:
    """Raise BodyError naming the first problem: bad kind, rotation, face, or grid place."""
    layout(body)


# --- JSON forms ---------------------------------------------------------------------------


def to_dict(body: Module) -> dict:
    """JSON tree: {"kind", "rotation", "children": [{"face", "module"}, ...]} (order kept)."""
    return {
        "kind": body.kind,
        "rotation": body.rotation,
        "children": [{"face": face, "module": to_dict(child)} for face, child in body.children],
    }


def _from_dict(data: object, path: Path) -> Module:
    """The module tree of a JSON tree at `path`; BodyError naming what is malformed."""
    if len(path) > MAX_DEPTH:
        raise BodyError(_too_deep())
    if not isinstance(data, dict) or "kind" not in data or not set(data) <= _TREE_KEYS:
        raise BodyError(f"expected an object with 'kind', 'rotation', 'children': {data!r}", path)
    children = []
    slots = data.get("children", [])
    if not isinstance(slots, list):
        raise BodyError(f"'children' must be a list, got {slots!r}", path)
    for slot in slots:
        if not isinstance(slot, dict) or set(slot) != {"face", "module"}:
            raise BodyError(f"expected a child {{'face', 'module'}}: {slot!r}", path)
        face = slot["face"]
        children.append((face, _from_dict(slot["module"], (*path, str(face)))))
    return Module(data["kind"], data.get("rotation", 0), tuple(children))


def from_dict(data: dict) -> Module:
    """Inverse of to_dict ("rotation" and "children" default to 0 and []); validated."""
    body = _from_dict(data, ())
    validate(body)
    return body


@dataclass(frozen=True)
class RobotFile:
    """The contents of a robot file."""

    name: str
    suite: bool
    body: Module


def read(source: str | os.PathLike | Traversable) -> RobotFile:
    """Read a robot file: {"name", "suite", "notation" (optional, checked), "body": tree}."""
    file = FilePath(source) if isinstance(source, str | os.PathLike) else source
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except RecursionError:
        raise BodyError(f"{file}: not valid JSON (nested too deeply)") from None
    except ValueError as e:  # JSONDecodeError, UnicodeDecodeError
        raise BodyError(f"{file}: not valid JSON ({e})") from None
    if not isinstance(data, dict) or not {"name", "body"} <= set(data):
        raise BodyError(f"{file}: a robot file needs 'name' and 'body'")
    try:
        body = from_dict(data["body"])
    except BodyError as e:
        raise BodyError(f"{file}: {e.message}", e.path) from None
    notation = data.get("notation", format(body))
    if notation != format(body):
        raise BodyError(f"{file}: 'notation' {notation!r} does not match 'body'")
    return RobotFile(str(data["name"]), bool(data.get("suite", False)), body)


def load(path: str | os.PathLike | Traversable) -> Module:
    """The body of a robot file."""
    return read(path).body


def save(
    body: Module, path: str | os.PathLike, name: str | None = None, *, suite: bool = False
) -> None:
    """Write a robot file atomically (temp file + os.replace); name defaults to the file stem."""
    validate(body)
    target = FilePath(path)
    record = {
        "name": target.stem if name is None else name,
        "suite": suite,
        "notation": format(body),
        "body": to_dict(body),
    }
    temp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with temp.open("w", encoding="utf-8") as out:
            json.dump(record, out, indent=1)
            out.write("\n")
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
