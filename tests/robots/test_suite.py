"""Tests of lsevo.robots.suite: the bundled robot files, lookup by name and spec resolution."""

import pytest

from lsevo.robots import suite
from lsevo.robots.body import BodyError, format, parse, save
from tests.robots.test_body import ROBOTS

# The paper's 20-robot test suite (the other two of test_body.ROBOTS are extras), by hand.
SUITE = [
    "babya", "babyb", "blokky", "garrix", "gecko", "insect", "linkin", "longleg", "penguin",
    "pentapod", "queen", "salamander", "snake", "spider", "squarish", "stingray", "tinlicker",
    "turtle", "ww", "zappa",
]  # fmt: skip


def test_names():
    assert suite.names() == SUITE
    assert suite.names(include_extra=True) == sorted([*SUITE, "ant", "park"])


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_load_matches_the_bodies_copied_by_hand(name):
    assert format(suite.load(name)) == ROBOTS[name][0]


def test_unknown_name_lists_the_valid_names():
    with pytest.raises(LookupError) as info:
        suite.load("spyder")
    assert "'spyder'" in str(info.value) and "spider" in str(info.value)
    assert "park" in str(info.value)


def test_resolve_name_file_and_notation(tmp_path):
    assert suite.resolve("park") == ("park", suite.load("park"))
    path = tmp_path / "mine.json"
    save(parse("core{front: H[B]}"), path, name="tiny")
    assert suite.resolve(str(path)) == ("tiny", parse("core{front: H[B]}"))
    assert suite.resolve(" core{left: B}") == (suite.CUSTOM_NAME, parse("core{left: B}"))


def test_resolve_errors(tmp_path):
    with pytest.raises(suite.UnknownRobotError, match="not a robot name.*spider"):
        suite.resolve(str(tmp_path / "missing.json"))
    with pytest.raises(BodyError, match="unknown module 'X'"):
        suite.resolve("core{front: X}")
