"""SimConfig's options: each a Literal type whose values are exactly what SimConfig accepts."""

import dataclasses
import typing

import pytest

from lsevo.sim import config
from lsevo.sim.config import SimConfig

# The string-valued settings as the paper's setups and MuJoCo name them, written out by hand.
OPTIONS = {
    "integrator": {"implicitfast", "RK4", "Euler"},
    "collision": {"auto", "spheres", "boxes"},
    "motor_mapping": {"scaled", "code"},
    "output_neuron": {"x", "b"},
    "servo": {"position", "velocity"},
    "impl": {"auto", "jax", "warp", "c"},
}


def _literal_fields() -> dict[str, tuple[str, ...]]:
    """SimConfig's fields typed as a Literal, and the Literal's values."""
    hints = typing.get_type_hints(SimConfig)
    return {
        f.name: typing.get_args(hints[f.name])
        for f in dataclasses.fields(SimConfig)
        if typing.get_origin(hints[f.name]) is typing.Literal
    }


def test_every_option_is_a_literal_of_its_values():
    assert {name: set(values) for name, values in _literal_fields().items()} == OPTIONS


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_simconfig_accepts_exactly_the_literals_values(name):
    values = _literal_fields()[name]
    for value in values:
        assert getattr(SimConfig(**{name: value}), name) == value
    with pytest.raises(ValueError) as caught:
        SimConfig(**{name: "other"})
    listed = ", ".join(map(repr, values))
    assert str(caught.value) == f"SimConfig: {name} must be one of {listed}, not 'other'"


def test_the_impls_and_rules_are_their_literals_values():
    assert config.IMPLS == typing.get_args(config.Impl) == ("auto", "jax", "warp", "c")
    assert config.RULES == typing.get_args(config.Rule) == ("within2", "exactly2")
    assert config.DEFAULT_RULE in config.RULES
