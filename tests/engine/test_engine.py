"""The experiment engine: run keys, config checks, resume after SIGKILL, sharding."""

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import pytest

from lsevo.engine import Engine, RunId, run_key
from lsevo.experiment import config, plan, runner
from lsevo.sim.simulators import lane_count
from lsevo.store import checkpoint, results

TINY = """
[experiment]
learners = ["revde"]
robots = ["spider", "gecko"]
repetitions = 1
budget = 120
trial_seconds = 0.25
seed = 3
[simulation]
impl = "jax"  # the MJX engine: lanes, sharding, jax.distributed (MuJoCo C: sim/test_mujoco_c.py)
"""


# A valid [experiment] section that the config tests vary.
MINIMAL = {
    "learners": ["revde"],
    "robots": ["spider"],
    "repetitions": 1,
    "budget": 60,
    "trial_seconds": 1.0,
}


def _lsevo(*args, env=None, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "lsevo.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _evaluations(out: Path) -> pd.DataFrame:
    frame = pd.read_parquet(out / "evaluations")
    frame["params"] = frame["params"].map(tuple)
    return frame.sort_values(["learner", "robot", "repetition", "evaluation"]).reset_index(
        drop=True
    )


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def uninterrupted(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "whole"
    proc = _lsevo("run", str(tiny), "--out", str(out))
    assert proc.wait(timeout=900) == 0, proc.stderr.read()
    return out


def test_run_keys_depend_on_the_run_identity_only():
    a = run_key(0, RunId("bo", "spider", 3))
    assert (
        jax.random.key_data(a) == jax.random.key_data(run_key(0, RunId("bo", "spider", 3)))
    ).all()
    others = [RunId("bo", "spider", 4), RunId("bo", "gecko", 3), RunId("revde", "spider", 3)]
    for other in others:
        assert not (jax.random.key_data(a) == jax.random.key_data(run_key(0, other))).all()


def test_lane_counts_are_powers_of_two():
    assert [lane_count(n) for n in (0, 1, 8, 9, 600, 1024)] == [0, 8, 8, 16, 1024, 1024]
    assert [lane_count(n, 8) for n in (0, 1, 9, 65, 600)] == [0, 8, 64, 512, 4096]


def test_uninterrupted_run_stores_every_evaluation_once(uninterrupted):
    frame = _evaluations(uninterrupted)
    assert len(frame) == 2 * 120
    assert (
        frame.groupby("robot").evaluation.apply(sorted).map(list) == [list(range(120))] * 2
    ).all()
    assert frame.fitness.notna().all() and not frame.unstable.any()
    assert all(len(p) in (13, 18) for p in frame.params)  # gecko 13, spider 18 parameters


def test_resume_after_sigkill_gives_identical_results(tiny, uninterrupted, tmp_path):
    out = tmp_path / "killed"
    proc = _lsevo("run", str(tiny), "--out", str(out))
    deadline = time.time() + 900
    while not (out / checkpoint.CHECKPOINT).exists():
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = len(pd.read_parquet(out / "evaluations"))
    assert 0 < partial < 240
    resumed = _lsevo("run", str(tiny), "--out", str(out))
    assert resumed.wait(timeout=900) == 0, resumed.stderr.read()
    pd.testing.assert_frame_equal(_evaluations(out), _evaluations(uninterrupted))


def test_rerun_of_a_finished_experiment_adds_nothing(tiny, uninterrupted):
    before = _evaluations(uninterrupted)
    proc = _lsevo("run", str(tiny), "--out", str(uninterrupted))
    assert proc.wait(timeout=900) == 0
    pd.testing.assert_frame_equal(_evaluations(uninterrupted), before)


def test_profiled_run_times_every_phase_and_changes_no_result(tiny, uninterrupted, tmp_path):
    done = runner.run(config.load(tiny), tmp_path / "profiled", False, profile=True)
    pd.testing.assert_frame_equal(_evaluations(tmp_path / "profiled"), _evaluations(uninterrupted))
    for t in done.tick_log:
        assert list(t.phases) == ["ask", "lanes", "simulate", "tell", "evaluations", "store"]
        assert all(s >= 0 for s in t.phases.values())
        assert sum(t.phases.values()) <= t.seconds
    assert runner.run(config.load(tiny), tmp_path / "plain", False).tick_log[0].phases is None


def _assert_like_one_device(out: Path, uninterrupted: Path) -> None:
    """The same evaluations as the one-device run: XLA compiles the per-device program for a
    quarter of the lanes, with other float32 rounding (~1e-6); gait dynamics are chaotic, so
    a few later trials drift further apart."""
    sharded, single = _evaluations(out), _evaluations(uninterrupted)
    key = ["learner", "robot", "repetition", "evaluation"]
    pd.testing.assert_frame_equal(sharded[key], single[key])
    first = (sharded.evaluation < 30).to_numpy()  # RevDE's first generation: same points
    assert list(sharded.params[first]) == list(single.params[first])
    np.testing.assert_allclose(sharded.fitness[first], single.fitness[first], rtol=1e-4)
    close = np.isclose(sharded.fitness, single.fitness, rtol=1e-3)
    assert close.mean() > 0.9


def test_sharded_over_four_devices_equals_one_device(tiny, uninterrupted, tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    out = tmp_path / "sharded"
    proc = _lsevo("run", str(tiny), "--out", str(out), env=env)
    assert proc.wait(timeout=900) == 0, proc.stderr.read()
    manifest = (out / "manifest.json").read_text()
    assert manifest.count('"cpu:') == 4
    _assert_like_one_device(out, uninterrupted)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_two_processes_of_two_devices_equal_one_device(tiny, uninterrupted, tmp_path):
    """jax.distributed on one machine: two CPU processes share one 4-device mesh."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out, port = tmp_path / "two", _free_port()
    procs = [
        _lsevo(
            *("run", str(tiny), "--out", str(out), "--distributed"),
            *("--coordinator", f"localhost:{port}", "--num-processes", "2"),
            *("--process-id", str(i)),
            env=env,
        )
        for i in range(2)
    ]
    for proc in procs:
        assert proc.wait(timeout=900) == 0, proc.stderr.read()
    assert "runs finished" in procs[0].stdout.read()  # only the first process reports
    assert "runs finished" not in procs[1].stdout.read()
    assert len(json.loads((out / "manifest.json").read_text())["device"]) == 4
    _assert_like_one_device(out, uninterrupted)


def test_a_directory_made_with_another_config_is_refused(tiny, uninterrupted, tmp_path):
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("seed = 3", "seed = 4"))
    proc = _lsevo("run", str(other), "--out", str(uninterrupted))
    assert proc.wait(timeout=300) == 2
    err = proc.stderr.read()
    assert "different config" in err and "experiment.seed" in err and "Traceback" not in err


def test_open_directory_creates_and_checks(tmp_path):
    cfg = config.from_dict({"experiment": MINIMAL})
    fresh = tmp_path / "fresh"
    runner.open_directory(cfg, fresh)
    runner.open_directory(cfg, fresh)  # the same config again: resumes
    other = config.from_dict({"experiment": MINIMAL | {"seed": 9}})
    with pytest.raises(runner.ExperimentError, match="experiment.seed"):
        runner.open_directory(other, fresh)
    (tmp_path / "full" / "x").mkdir(parents=True)
    with pytest.raises(runner.ExperimentError, match="has no manifest.json"):
        runner.open_directory(cfg, tmp_path / "full")
    # A change of lsevo's physics defaults since the directory was made is caught.
    path = fresh / "manifest.json"
    made = json.loads(path.read_text())
    assert made["format_version"] == results.FORMAT_VERSION
    assert made["physics"]["integrator"] == "implicitfast" and made["physics"]["timestep"] == 0.005
    ran = dataclasses.asdict(runner.ran_with(made, "fresh"))
    assert json.loads(json.dumps(ran)) == made["physics"]
    results.write_manifest(fresh, made | {"physics": made["physics"] | {"integrator": "RK4"}})
    with pytest.raises(runner.ExperimentError, match="integrator 'RK4' -> 'implicitfast'"):
        runner.open_directory(cfg, fresh)
    results.write_manifest(fresh, made | {"physics": "implicitfast"})
    with pytest.raises(runner.ExperimentError, match="'physics' is 'implicitfast'"):
        runner.open_directory(cfg, fresh)
    unknown = {k: v for k, v in made.items() if k not in ("physics", "format_version")}
    results.write_manifest(fresh, unknown)  # format 0, before physics were recorded
    runner.open_directory(cfg, fresh)  # not checked
    with pytest.raises(runner.ExperimentError, match="fresh: the manifest records no physics"):
        runner.ran_with(unknown, "fresh")
    older = made | {"physics": {k: v for k, v in made["physics"].items() if k != "start_yaw"}}
    results.write_manifest(fresh, {k: v for k, v in older.items() if k != "format_version"})
    runner.open_directory(cfg, fresh)  # format 1 without start_yaw: it ran as 0, the default


@pytest.mark.parametrize(
    "change, message",
    [
        ({"experiment": {"learners": ["sgd"]}}, "unknown learner 'sgd'"),
        ({"experiment": {"robots": ["spidr"]}}, "spidr"),
        ({"experiment": {"repetitions": 0}}, "repetitions must be a positive integer"),
        ({"experiment": {"budget": 20, "learners": ["bo"]}}, "initial design"),
        ({"experiment": {"trial_seconds": 0.3}}, "multiple of the control period"),
        ({"experiment": {"colour": "red"}}, "unknown key(s) in [experiment]"),
        ({"simulation": {"timestep": 0.003}}, "whole number"),
        ({"simulation": {"gravity": 1}}, "unknown key(s) in [simulation]"),
        ({"learners": {"bo": {"alpha": 1}}}, "[learners.bo]"),
        ({"controller": {"neighbours": "within3"}}, "[controller]"),
        ({"engine": {"lane_growth": 1}}, "lane_growth must be at least 2"),
        ({"engine": {"max_waste": -1}}, "max_waste must be a number >= 0 or inf"),
        ({"results": {}}, "unknown section"),
    ],
)
def test_config_errors_name_the_key(change, message):
    base = {"experiment": dict(MINIMAL)}
    for section, values in change.items():
        base.setdefault(section, {}).update(values)
    with pytest.raises(config.ConfigError) as e:
        config.from_dict(base, "x.toml")
    assert message in str(e.value) and "x.toml" in str(e.value)


def test_shipped_configs_are_valid():
    root = Path(__file__).parents[2] / "experiments"
    paper = config.load(root / "paper.toml")
    assert (len(paper.robots), paper.repetitions, paper.budget, paper.shared.trial_seconds) == (
        20,
        30,
        300,
        60.0,
    )
    assert config.load(root / "quick.toml").learners == ("bo", "nipes", "revde")


def test_engine_settings_reach_the_config():
    engine = {"lane_growth": 8, "checkpoint_every": 3, "max_waste": float("inf")}
    cfg = config.from_dict({"experiment": dict(MINIMAL), "engine": engine})
    lanes = cfg.shared.lanes
    assert (lanes.lane_growth, cfg.checkpoint_every, lanes.max_waste) == (8, 3, float("inf"))
    # the manifest is JSON, which has no infinity: "inf" stands for it and reads back
    assert cfg.to_dict()["engine"] == dict(engine, max_waste="inf")
    assert config.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_max_waste_decides_the_padded_batches():
    cfg = config.from_dict({"experiment": dict(MINIMAL, robots=["spider", "gecko", "snake"])})
    grouped = plan.experiment(cfg, impl="jax")
    alone = Engine(dataclasses.replace(grouped, lanes=config.Lanes(max_waste=0.0)))
    union = Engine(dataclasses.replace(grouped, lanes=config.Lanes(max_waste=float("inf"))))
    assert [s.robots for s in alone.simulator.batches] == [("spider",), ("gecko",), ("snake",)]
    assert [s.robots for s in union.simulator.batches] == [("spider", "gecko", "snake")]
    assert union.simulator.on_host_cpu  # MJX on the CPU: its trials use this process's cores


def test_unreadable_config_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[experiment\nlearners = 3")
    with pytest.raises(config.ConfigError, match="not valid TOML"):
        config.load(bad)
    with pytest.raises(config.ConfigError, match="cannot read"):
        config.load(tmp_path / "missing.toml")
