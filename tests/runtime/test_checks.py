"""The shared setting checks: what each accepts, and its one-line message naming the key."""

import math

import numpy as np
import pytest

from lsevo.runtime import checks
from lsevo.runtime.checks import CheckError


def test_the_predicates_take_plain_values_and_refuse_bools():
    assert checks.is_integer(3) and not checks.is_integer(True) and not checks.is_integer(3.0)
    assert checks.is_number(2.5) and checks.is_number(2) and not checks.is_number(False)
    assert checks.is_names(["a", "b"])
    assert not any(map(checks.is_names, [[], ["a", "a"], ["a", 1], "ab", None]))


@pytest.mark.parametrize(
    "check, value, message",
    [
        (lambda v: checks.integer("k", v, 2), 1, "k must be an integer >= 2, got 1"),
        (lambda v: checks.integer("k", v), 2.0, "k must be an integer, got 2.0"),
        (lambda v: checks.integer("k", v), True, "k must be an integer >= 1, got True"),
        (lambda v: checks.positive_integer("k", v), 0, "k must be a positive integer, got 0"),
        (lambda v: checks.number("k", v, 0, 1), 1.5, "k must be a number in [0, 1], got 1.5"),
        (lambda v: checks.positive_finite("k", v), math.inf, "k must be a positive, finite number"),
        (lambda v: checks.names("k", v), [], "k must be a non-empty list of strings, got []"),
        (lambda v: checks.names("k", v), ["a", "a"], "k lists a name twice: ['a', 'a']"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_key(check, value, message):
    with pytest.raises(CheckError) as caught:
        check(value)
    assert str(caught.value).startswith(message) and "\n" not in str(caught.value)
    assert isinstance(caught.value, ValueError)


def test_a_good_value_comes_back_as_its_type():
    assert checks.integer("k", np.int64(3)) == 3 and type(checks.integer("k", np.int64(3))) is int
    assert checks.number("k", 1, 0, 1) == 1.0 and checks.positive_finite("k", 2) == 2.0
    assert checks.names("k", ["a", "b"]) == ("a", "b")


def test_an_unknown_key_names_what_it_misspells():
    with pytest.raises(CheckError) as caught:
        checks.check_keys("f.toml", "experiment", {"budjet": 1, "zzz": 2}, {"budget", "seed"})
    assert str(caught.value) == (
        "f.toml: unknown key(s) in [experiment]: ['budjet', 'zzz'] "
        "('budjet': did you mean 'budget'?); valid: ['budget', 'seed']"
    )
    checks.check_keys("f.toml", "experiment", {"seed": 1}, {"budget", "seed"})
