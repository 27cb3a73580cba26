"""experiments/ablation.py: the settings it switches and its table, checked by hand; and a replay
of a small finished experiment gives back the stored best fitness under its own settings."""

from pathlib import Path

import pytest

from lsevo.experiment import config, runner
from lsevo.sim.config import SimConfig
from tests import scripts

SCRIPT = Path(__file__).parents[2] / "experiments" / "ablation.py"
TOML = """
[experiment]
learners = ["random"]
robots = ["spider"]
repetitions = 2
budget = 4
trial_seconds = 0.5
"""


@pytest.fixture(scope="module")
def script():
    return scripts.load(SCRIPT)


def test_switches_are_own_each_differing_field_alone_and_all(script):
    own = SimConfig(impl="c")
    other = own.replace(joint_range=1.0, motor_mapping="code", impl="jax")  # impl is not physics
    assert script.switches(own, other) == {
        "own": {},
        "joint_range": {"joint_range": 1.0},
        "motor_mapping": {"motor_mapping": "code"},
        "all": {"joint_range": 1.0, "motor_mapping": "code"},
    }
    assert script.switches(own, own) == {"own": {}}


def test_the_table_averages_per_robot_and_overall(script):
    rows = [
        {"setting": s, "changes": c, "robot": r, "learner": "bo", "speed": v}
        for s, c, r, v in [
            ("own", {}, "a", 2.0),
            ("own", {}, "b", 4.0),
            ("x", {"kp": 1.0}, "a", 1.0),
            ("x", {"kp": 1.0}, "b", None),  # unstable: left out
        ]
    ]
    lines = script.table({"rows": rows}).splitlines()
    assert lines[2] == "| own: the experiment's own settings | 2.00 | 4.00 | 3.00 | +0% |"
    assert lines[3] == "| x: kp = 1.0 | 1.00 | nan | 1.00 | -67% |"


def test_a_replay_under_its_own_settings_gives_back_the_stored_fitness(script, tmp_path):
    toml = tmp_path / "exp.toml"
    toml.write_text(TOML)
    out = tmp_path / "run"
    runner.run(config.load(toml), out, show_progress=False)
    other = tmp_path / "other.toml"
    other.write_text(TOML + "[simulation]\nmotor_mapping = 'code'\n")
    result = script.replay([str(out)], other, threads=1)
    assert result["max_abs_diff_own_vs_stored"] < 1e-5
    assert {r["setting"] for r in result["rows"]} == {"own", "motor_mapping", "all"}
    assert len(result["rows"]) == 3 * 2  # three settings x two runs' best controllers
