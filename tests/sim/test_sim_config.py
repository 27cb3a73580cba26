"""SimConfig's options: each a Literal type whose values are exactly what SimConfig accepts."""

import dataclasses
import json
import typing

import pytest

from lsevo.runtime.checks import CheckError
from lsevo.sim import config
from lsevo.sim.config import SimConfig

EXPERIMENT = """
[experiment]
learners = ["revde"]
robots = ["spider"]
repetitions = 1
budget = 60
trial_seconds = 1.0
"""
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


@pytest.mark.parametrize(
    "simulation",
    [
        {"timestep": -1},
        {"timestep": "x"},
        {"friction": [1, 2]},
        {"integrator": "RK5"},
        {"control_period": 0.013},
        {"timestpe": 0.005},
    ],
)
def test_lsevo_learn_refuses_a_bad_simulation_as_a_toml_file_does(tmp_path, simulation):
    """The same one-line message after the place it names (the file, or lsevo.learn)."""
    import jax

    import lsevo
    from lsevo.experiment import config as experiment_config
    from lsevo.robots.body import parse

    path = tmp_path / "bad.toml"
    lines = [f"{key} = {json.dumps(value)}" for key, value in simulation.items()]
    path.write_text(EXPERIMENT + "[simulation]\n" + "\n".join(lines) + "\n")
    with pytest.raises(experiment_config.ConfigError) as from_file:
        experiment_config.load(path)
    with pytest.raises(CheckError) as from_call:
        lsevo.learn([parse("core{front: H}")], key=jax.random.key(0), simulation=simulation)
    message = str(from_call.value)
    assert "\n" not in message and message.startswith("lsevo.learn: ")
    assert message.removeprefix("lsevo.learn: ") == str(from_file.value).removeprefix(f"{path}: ")


def test_from_dict_takes_a_python_tuple_and_gives_the_simconfig():
    table = {"friction": (1.0, 0.01, 0.0), "integrator": "RK4", "iterations": 10}
    assert SimConfig.from_dict(table, "here") == SimConfig(
        friction=(1.0, 0.01, 0.0), integrator="RK4", iterations=10
    )
    assert SimConfig.from_dict({"friction": [1, 2, 3]}, "here").friction == (1, 2, 3)
    with pytest.raises(CheckError, match=r"^here: \[simulation\] must be a table, got 3$"):
        SimConfig.from_dict(3, "here")
