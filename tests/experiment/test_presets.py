"""The two protocol presets load, are complete, and differ exactly where the authors' code did."""

from pathlib import Path

import pytest

from lsevo.experiment import config

EXPERIMENTS = Path(__file__).parents[2] / "experiments"


@pytest.fixture(scope="module")
def presets() -> dict[str, config.ExperimentConfig]:
    return {name: config.load(EXPERIMENTS / f"{name}.toml") for name in ("paper", "paper-code")}


def test_presets_name_themselves_in_the_manifest(presets):
    for name, cfg in presets.items():
        assert cfg.preset == name and cfg.to_dict()["experiment"]["preset"] == name


def test_paper_preset_is_the_defaults(presets):
    from lsevo import learners

    paper = presets["paper"]
    for name in paper.learners:
        default = learners.make(name, 2, paper.budget).config
        assert learners.make(name, 2, paper.budget, **paper.shared.settings[name]).config == default
    assert paper.shared.neighbours == "within2" and paper.shared.simulation == {}


def test_code_preset_switches_the_codes_behaviours(presets):
    code = presets["paper-code"].shared.settings
    assert code["bo"]["fitness_scale"] == code["nipes"]["fitness_scale"] == 0.01  # m/s
    assert code["nipes"]["novelty_ratio"] == 0.0 and code["nipes"]["restart_rule"] == "any"
    assert (code["revde"]["F"], code["revde"]["init_size"], code["revde"]["clip_each"]) == (
        0.3, 10, True,
    )  # fmt: skip
    assert code["revde"]["distinct_parents"] is False  # the code's independent shuffles
    cfg = presets["paper-code"]
    assert cfg.shared.neighbours == "exactly2"
    sim = cfg.shared.sim
    assert (sim.joint_range, sim.torque_limit, sim.speed_limit) == (1.0, 0.921, 5.235988)
    # the authors' controller and servo: the B neuron, scale 1, the velocity law, the start pose
    assert (sim.output_neuron, sim.output_scale, sim.servo) == ("b", 1.0, "velocity")
    assert (sim.motor_mapping, sim.start_height, sim.start_yaw) == ("code", 0.005, -0.1)


@pytest.mark.parametrize("name", ["paper", "paper-code"])
def test_every_preset_setting_is_read_back_from_the_manifest(presets, name, tmp_path):
    import json

    from lsevo.analysis.report import physics_fact
    from lsevo.experiment.runner import open_directory

    cfg = presets[name]
    assert (
        open_directory(
            cfg,
            tmp_path / "run",
        )
        == "c"
    )  # the CPU's simulator
    physics = json.loads((tmp_path / "run" / "manifest.json").read_text())["physics"]
    for key, value in cfg.shared.simulation.items():
        assert physics[key] == value, key
    assert physics["collision"] == "boxes" and physics["impl"] == "c"  # "auto", resolved
    listed = physics_fact(physics)
    for key, value in cfg.shared.simulation.items():
        assert f"{key} = {json.dumps(value)}" in listed or value == physics_default(key), key


def physics_default(key):
    from lsevo.sim.config import SimConfig

    value = getattr(SimConfig(), key)
    return list(value) if isinstance(value, tuple) else value
