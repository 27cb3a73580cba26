"""What a new user met on a fresh clone: misspelt keys named, mistakes reported before the
simulators load, the traits `lsevo robots` promises, generations numbered as their files are,
video suffixes checked, plurals, a closed pipe, and a 2-robot landscape coloured by what it
draws."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lsevo.analysis import measures, plots, render
from lsevo.analysis.landscape import robot_traits
from lsevo.cli import EXIT_PIPE, main
from lsevo.evolution import loop
from lsevo.experiment.config import ConfigError, from_dict
from lsevo.robots import suite
from lsevo.robots.traits import traits
from lsevo.sim import cpg
from tests.evolution.test_evolve import FakeLearn, config
from tests.store.test_results import evaluations

ROOT = Path(__file__).parent.parent
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
EXPERIMENT = {
    "learners": ["revde"],
    "robots": ["spider"],
    "repetitions": 1,
    "budget": 40,
    "trial_seconds": 1.0,
}


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"experiment": {**EXPERIMENT, "budjet": 40}}, "'budjet': did you mean 'budget'?"),
        (
            {"experiment": {k: v for k, v in EXPERIMENT.items() if k != "budget"} | {"budjet": 4}},
            "'budjet': did you mean 'budget'?",
        ),
        ({"experiment": EXPERIMENT, "simulaton": {}}, "'simulaton': did you mean 'simulation'?"),
        (
            {"experiment": EXPERIMENT, "simulation": {"timestp": 0.005}},
            "'timestp': did you mean 'timestep'?",
        ),
        (
            {"experiment": EXPERIMENT, "engine": {"checkpoint_evry": 2}},
            "'checkpoint_evry': did you mean 'checkpoint_every'?",
        ),
        ({"experiment": {**EXPERIMENT, "learners": ["revd"]}}, "'revd': did you mean 'revde'?"),
    ],
)
def test_a_misspelt_key_is_named_with_what_it_misspells(data, named):
    with pytest.raises(ConfigError) as error:
        from_dict(data, "x.toml")
    assert named in str(error.value) and "lacks" not in str(error.value)


def test_an_evolution_config_names_its_misspellings_too():
    with pytest.raises(ConfigError, match="'populaton': did you mean 'population'"):
        config(evolution__populaton=4)


@pytest.mark.parametrize(
    ("argv", "toml", "error"),
    [
        (["run", "x.toml", "--out", "out"], "[experiment]\nbudjet = 1\n", "did you mean 'budget'"),
        (
            ["run", "x.toml", "--out", "out"],
            '[experiment]\nlearners = ["revde"]\nrobots = ["spidr"]\nrepetitions = 1\n'
            "budget = 40\ntrial_seconds = 1.0\n",
            "'spidr' is not a robot name",
        ),
        (["show", "spidr"], None, "'spidr' is not a robot name"),
        (["evaluate", "spidr", "--random", "1"], None, "'spidr' is not a robot name"),
        (["show", "core{front: H(45)}"], None, "rotation 45 is not a multiple of 90"),
    ],
)
def test_a_mistake_is_reported_before_jax_and_mujoco_load(tmp_path, argv, toml, error):
    if toml is not None:
        (tmp_path / "x.toml").write_text(toml)
    code = (
        "import sys; from lsevo.cli import main; status = main(sys.argv[1:]); "
        "print(status, sorted({'jax', 'mujoco'} & set(sys.modules)))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, env=ENV, cwd=tmp_path
    )
    assert done.stdout.split() == ["2", "[]"], done.stderr
    assert error in done.stderr and len(done.stderr.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_lsevo_robots_prints_the_traits(capsys):
    assert main(["robots"]) == 0
    head, *lines = capsys.readouterr().out.splitlines()
    columns = head.split()
    names = [trait[:6] for trait in traits(suite.load("spider"))]
    assert columns[6:] == names
    for line in lines:
        name, *values = line.split()
        expected = traits(suite.load(name)).values()
        np.testing.assert_allclose([float(v) for v in values[5:]], list(expected), atol=0.005)


def test_one_trial_is_one_trial(capsys):
    argv = ["evaluate", "snake", "--random", "1", "--seconds", "0.25", "--impl", "c"]
    assert main(argv) == 0
    printed = capsys.readouterr()
    assert "running 1 controller for" in printed.err and "1 trial of 0.25 s" in printed.out


def test_generations_are_numbered_from_0_on_stderr_as_in_their_files(tmp_path):
    lines = []
    cfg = config(evolution__generations=2)
    loop.run(cfg, tmp_path / "evo", learn_fn=FakeLearn(), log=lines.append)
    folder = tmp_path / "evo" / "generations"
    files = sorted(folder.iterdir())
    assert [p.name for p in files] == ["gen-0000.json", "gen-0001.json"]
    assert [json.loads(p.read_text())["generation"] for p in files] == [0, 1]
    assert [line.split(":")[0] for line in lines] == [
        "generation 0 (1 of 2)",
        "generation 1 (2 of 2)",
    ]


@pytest.mark.parametrize("name", ["x.png", "x", "x.GIF.txt"])
def test_a_video_is_a_gif_or_an_mp4(tmp_path, name):
    spider = suite.load("spider")
    params = np.full(cpg.network(spider).num_params, 0.5)
    with pytest.raises(render.RenderError, match=r"\.gif or \.mp4"):
        render.gait_video(spider, params, tmp_path / name, seconds=0.5)
    assert not list(tmp_path.iterdir())


def test_a_closed_pipe_is_no_storage_fault():
    read, write = os.pipe()
    os.close(read)  # the reader is gone before lsevo writes (`lsevo robots | head -0`)
    done = subprocess.run(
        [sys.executable, "-m", "lsevo.cli", "robots"], stdout=write, stderr=subprocess.PIPE, env=ENV
    )
    os.close(write)
    assert done.returncode == EXIT_PIPE and done.stderr == b""


def test_two_robots_are_coloured_and_titled_by_their_own_mbf():
    names = ["spider", "snake"]
    learners = ("bo", "nipes", "revde")
    table = measures.robot_measures(evaluations(names, learners, repetitions=2, budget=40), 40)
    figure = plots.landscape_figure(table, robot_traits(names))
    mbf = table["mbf"]
    panels = figure.axes[: len(learners)]
    dots = [panel.collections[0] for panel in panels]
    low, high = mbf.min(), mbf.max()
    margin = plots.DOTS_MARGIN * (high - low)  # no dot at an end of the scale
    np.testing.assert_allclose(
        [dots[0].norm.vmin, dots[0].norm.vmax], [low - margin, high + margin]
    )
    for panel, dot, learner in zip(panels, dots, learners, strict=True):
        own = mbf.loc[learner]
        np.testing.assert_allclose(np.sort(dot.get_array()), np.sort(own.to_numpy()))
        assert f"min {own.min():.2f}, max {own.max():.2f}" in panel.get_title()
