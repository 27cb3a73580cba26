"""The experiment TOML parser: every mistake one ConfigError line naming the file and key."""

import textwrap
import tomllib

import pytest

from lsevo import cli
from lsevo.experiment import config

EXPERIMENT = """
[experiment]
learners = ["revde"]
robots = ["spider"]
repetitions = 1
budget = 60
trial_seconds = 1.0
"""


def test_the_documented_example_is_a_valid_config():
    block = config.__doc__.split("Every mistake")[0].split("\n", 1)[1]
    cfg = config.from_dict(tomllib.loads(textwrap.dedent(block)), "docstring")
    assert cfg.shared.settings == {"nipes": {"fitness_scale": 0.01}}
    assert cfg.shared.sim.timestep == 0.005 and cfg.shared.lanes.max_waste == 2.0


@pytest.mark.parametrize(
    "extra, message",
    [
        ('[simulation]\ntimestep = "x"', "simulation.timestep must be a number, got 'x'"),
        ("[simulation]\ntimestep = -0.005", "simulation.timestep must be a number, finite and > 0"),
        ("[simulation]\ntimestep = 0", "simulation.timestep must be a number, finite and > 0"),
        ("[simulation]\ntimestep = nan", "must be a number, finite and > 0, got nan"),
        ("[simulation]\niterations = 2.5", "simulation.iterations must be an integer, got 2.5"),
        ("[simulation]\nself_collision = 1", "simulation.self_collision must be true or false"),
        ("[simulation]\nintegrator = 4", "simulation.integrator must be a string, got 4"),
        ("[simulation]\nfriction = [1, 2]", "simulation.friction must be a list of 3 numbers"),
        ('[simulation]\nfriction = [1, "a", 2]', "simulation.friction must be a list of 3"),
        ('[simulation]\nintegrator = "RK5"', "integrator must be one of"),
        ("simulation = 3", "[simulation] must be a table, got 3"),
        ("learners = 3", "[learners] must be a table, got 3"),
        ('controller = "x"', "[controller] must be a table"),
        ("engine = 5", "[engine] must be a table, got 5"),
    ],
)
def test_a_bad_value_is_named_with_its_key(tmp_path, extra, message):
    path = tmp_path / "bad.toml"
    table = extra.startswith("[")  # a top-level key must come before the tables
    path.write_text(EXPERIMENT + "\n" + extra if table else extra + "\n" + EXPERIMENT)
    with pytest.raises(config.ConfigError) as caught:
        config.load(path)
    assert message in str(caught.value) and str(path) in str(caught.value)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    "change, message",
    [
        ("trial_seconds = 1.0", "trial_seconds = nan"),
        ("trial_seconds = 1.0", "trial_seconds = inf"),
        ('robots = ["spider"]', 'robots = ["core{front: X}"]'),
    ],
)
def test_a_bad_experiment_is_one_line_on_the_command_line(tmp_path, capsys, change, message):
    path = tmp_path / "bad.toml"
    path.write_text(EXPERIMENT.replace(change, message))
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err
    assert not out.exists()  # refused before anything is written


def test_an_unreadable_config_is_one_line(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"# caf\xe9\n")
    with pytest.raises(config.ConfigError, match="not UTF-8 text"):
        config.load(path)
    with pytest.raises(config.ConfigError, match="cannot read"):
        config.load(tmp_path)


def test_a_simulation_setting_is_checked_like_the_file():
    assert config.simulation_changes('integrator = "Euler", timestep = 0.0025') == {
        "integrator": "Euler",
        "timestep": 0.0025,
    }
    with pytest.raises(config.ConfigError, match="simulation.timestep must be a number"):
        config.simulation_changes('timestep = "x"')


def test_the_config_holds_each_robots_body_and_the_plan_takes_them(tmp_path):
    from lsevo.experiment import plan
    from lsevo.robots import suite

    path = tmp_path / "two.toml"
    path.write_text(
        EXPERIMENT.replace('robots = ["spider"]', 'robots = ["spider", "core{front: H}"]')
    )
    cfg = config.load(path)
    assert cfg.bodies == tuple(suite.resolve(name)[1] for name in cfg.robots)
    robots = plan.experiment(cfg).robots
    assert [r.name for r in robots] == list(cfg.robots)
    assert all(r.body is body for r, body in zip(robots, cfg.bodies, strict=True))


def test_a_config_mistake_below_the_toml_layer_is_a_config_error(tmp_path):
    """The shared checks (lsevo.runtime.checks) raise CheckError; a config says ConfigError."""
    path = tmp_path / "bad.toml"
    path.write_text(EXPERIMENT.replace("budget = 60", "budget = 0"))
    with pytest.raises(config.ConfigError, match="experiment.budget must be a positive integer"):
        config.load(path)
