"""The one vocabulary of setting checks: predicates on plain values (as TOML, JSON or a Python
caller gives them) and checkers that return the value or raise a CheckError.

Every config and entry point checks its settings with these (the TOML experiment, the evolution
and RL configs, `lsevo.learn`, the learners, the results manifest), so that one mistake reads
the same wherever it is made: one line that names the key, what it must be and what it got
("config.toml: experiment.budget must be a positive integer, got 0"). Pure Python, the lowest
layer, so that any layer may import it.
"""

from __future__ import annotations

import difflib
import math
import operator
from collections.abc import Iterable, Mapping
from typing import Any


class CheckError(ValueError):
    """A setting that is malformed or out of range; its message is one line naming the key."""


def is_integer(value: Any) -> bool:
    """An int, not a bool (TOML and JSON integers)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """An int or a float, not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def is_names(value: Any) -> bool:
    """A non-empty list of distinct strings."""
    return (
        isinstance(value, list)
        and bool(value)
        and all(isinstance(item, str) for item in value)
        and len(set(value)) == len(value)
    )


def require(fits: bool, what: str, meaning: str, value: Any) -> None:
    """CheckError "`what` must be `meaning`, got `value`" unless `fits`."""
    if not fits:
        raise CheckError(f"{what} must be {meaning}, got {value!r}")


def integer(what: str, value: Any, minimum: int = 1) -> int:
    """`value` as an int >= `minimum`: an int or anything `operator.index` takes (a NumPy
    integer), never a bool; CheckError naming `what` otherwise."""
    try:
        number = operator.index(value)
    except TypeError:
        raise CheckError(f"{what} must be an integer, got {value!r}") from None
    require(
        not isinstance(value, bool) and number >= minimum, what, f"an integer >= {minimum}", value
    )
    return number


def positive_integer(what: str, value: Any) -> int:
    """`value`, an int >= 1 (not a bool); CheckError naming `what` otherwise."""
    require(is_integer(value) and value >= 1, what, "a positive integer", value)
    return value


def number(what: str, value: Any, low: float, high: float = math.inf) -> float:
    """`value` as a float in [low, high]; CheckError naming `what` otherwise."""
    require(is_number(value) and low <= value <= high, what, f"a number in [{low}, {high}]", value)
    return float(value)


def positive_finite(what: str, value: Any) -> float:
    """`value` as a float, positive and finite (a length of time); CheckError otherwise."""
    fits = is_number(value) and math.isfinite(value) and value > 0
    require(fits, what, "a positive, finite number", value)
    return float(value)


def names(what: str, value: Any) -> tuple[str, ...]:
    """A non-empty list of distinct strings as a tuple; CheckError naming `what` otherwise."""
    fits = isinstance(value, list) and bool(value) and all(isinstance(v, str) for v in value)
    require(fits, what, "a non-empty list of strings", value)
    if not is_names(value):
        raise CheckError(f"{what} lists a name twice: {value!r}")
    return tuple(value)


def misspelt(unknown: Iterable[str], valid: Iterable[str]) -> str:
    """What each unknown name most likely misspells, for a message: " ('budjet': did you mean
    'budget'?)", or "" where none is close."""
    valid = sorted(valid)
    hints = [
        f"{name!r}: did you mean {close[0]!r}?"
        for name in sorted(unknown)
        if (close := difflib.get_close_matches(name, valid, n=1))
    ]
    return f" ({'; '.join(hints)})" if hints else ""


def check_keys(where: str, section: str, table: Mapping[str, Any], valid: Iterable[str]) -> None:
    """CheckError naming the keys of [section] outside `valid`, and what they misspell."""
    valid = set(valid)
    unknown = sorted(set(table) - valid)
    if unknown:
        raise CheckError(
            f"{where}: unknown key(s) in [{section}]: {unknown}{misspelt(unknown, valid)}; "
            f"valid: {sorted(valid)}"
        )
