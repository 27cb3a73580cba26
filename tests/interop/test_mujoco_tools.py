"""MuJoCo's tools: `lsevo show BODY --mjcf` (a standalone MJCF), `lsevo render --viewer` (the
interactive viewer's replay; the window itself needs a desktop, which the tests have not) and
`lsevo report --gaits` (the champions walking in the HTML page)."""

import json
from contextlib import nullcontext

import mujoco
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from lsevo import cli
from lsevo.analysis import viewer
from lsevo.robots import body as bodies
from lsevo.robots import suite
from lsevo.sim import geometry
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.trial import speeds_c

HINGE_MASS = geometry.FRAME_MASS + geometry.SERVO_MASS + geometry.PLATE_MASS


@pytest.mark.parametrize("name", suite.names(include_extra=True))
def test_show_mjcf_compiles_alone_to_lsevo_s_model(name, capsys):
    assert cli.main(["show", name, "--mjcf"]) == 0
    text = capsys.readouterr().out
    printed = mujoco.MjModel.from_xml_string(text)
    own = mj_model(suite.load(name), SimConfig(impl="c"))  # the model MuJoCo C trials step
    kinds = [m.kind for _, m in bodies.walk(suite.load(name))]
    total = geometry.CORE_MASS + kinds.count("brick") * geometry.BRICK_MASS
    assert printed.body_mass.sum() == pytest.approx(total + kinds.count("hinge") * HINGE_MASS)
    same = ("body_mass", "body_pos", "body_quat", "body_inertia", "jnt_axis", "jnt_range")
    same += ("geom_size", "geom_pos", "geom_contype", "geom_conaffinity", "actuator_gainprm")
    same += ("pair_geom1", "pair_geom2", "pair_friction")  # MuJoCo C's explicit floor contacts
    for field in same:
        np.testing.assert_array_equal(getattr(printed, field), getattr(own, field), err_msg=field)
    assert (printed.nbody, printed.nu) == (own.nbody, own.nu)
    assert printed.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    # and what a viewer needs: a light, the modules' colours (MuJoCo's default is grey)
    assert printed.nlight == 1 and printed.geom("part0").rgba.tolist() != [0.5, 0.5, 0.5, 1]
    assert printed.opt.timestep == SimConfig().timestep
    assert printed.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_show_mjcf_and_json_together_is_a_usage_error(capsys):
    assert cli.main(["show", "spider", "--mjcf", "--json"]) == cli.EXIT_USAGE
    assert "choose one" in capsys.readouterr().err


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny finished experiment: random search, the spider, 8 trials of 0.25 s."""
    root = tmp_path_factory.mktemp("tiny")
    config = root / "tiny.toml"
    config.write_text(
        '[experiment]\nlearners = ["random"]\nrobots = ["spider"]\nrepetitions = 1\n'
        "budget = 8\ntrial_seconds = 0.25\nseed = 0\n\n[learners.random]\nbatch_size = 4\n"
    )
    assert cli.main(["run", str(config), "--out", str(root / "run"), "--quiet"]) == 0
    return root / "run"


def champion(run) -> pd.Series:
    rows = pd.read_parquet(run / "evaluations")
    return rows.loc[rows.fitness.idxmax()]


def test_render_viewer_without_a_desktop_is_one_clear_error(run, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli.main(["render", str(run), "--robot", "spider", "--viewer"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "the viewer needs a desktop: no $DISPLAY" in err and len(err.splitlines()) == 2
    assert not (run / "render").exists()
    out = str(run / "x.gif")
    assert cli.main(["render", str(run), "--robot", "spider", "--viewer", "--out", out]) == 2
    assert "choose one" in capsys.readouterr().err


class Window:
    """A stand-in for mujoco.viewer's passive handle: open for `frames` syncs."""

    def __init__(self, frames: int):
        self.left, self.synced = frames, 0

    def is_running(self) -> bool:
        return self.synced < self.left

    def lock(self):
        return nullcontext()

    def sync(self) -> None:
        self.synced += 1


def test_the_viewer_replays_the_champion_s_trial_in_real_time(run):
    best = champion(run)
    shown = viewer.replay(suite.load("spider"), np.asarray(best.params), 0.25)
    (trial,) = speeds_c(suite.load("spider"), np.asarray(best.params)[None], SimConfig(), 0.25)
    assert shown.speed == trial == pytest.approx(best.fitness, rel=1e-5)
    assert len(shown.states) == 51 and shown.model.nq == mj_model(suite.load("spider")).nq
    ticks = iter(np.arange(0.0, 10.0, 0.04))  # the clock: 40 ms per reading
    data, seen = mujoco.MjData(shown.model), []
    frames = viewer.play(
        Window(7), shown, data, clock=lambda: next(ticks), pause=lambda _: seen.append(data.time)
    )
    assert frames == 7
    # frame k reads the clock at 0.04 (k + 1) s after the start: state round(t / 5 ms) mod 51,
    # the trial looping after its 0.25 s
    expected = [shown.states[round(0.04 * (k + 1) / 0.005) % 51][0] for k in range(7)]
    np.testing.assert_allclose(seen, expected)


def test_report_gaits_shows_each_top_speed_champion_walking(run, tmp_path, capsys):
    out = tmp_path / "report"
    assert cli.main(["report", str(run), "--out", str(out), "--gaits"]) == 0, capsys.readouterr()
    assert '<img src="figures/gait-1.gif"' in (out / "index.html").read_text()
    assert "](figures/gait-1.gif)" in (out / "report.md").read_text()
    gif = Image.open(out / "figures" / "gait-1.gif")
    assert gif.format == "GIF" and gif.n_frames == round(0.25 * 10)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["figures"]["gait_1"] == "figures/gait-1.gif"
    plain = tmp_path / "plain"
    assert cli.main(["report", str(run), "--out", str(plain)]) == 0
    assert not list((plain / "figures").glob("gait-*"))
