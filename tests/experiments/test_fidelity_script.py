"""Tests of experiments/fidelity.py's phases on a tiny selection (MuJoCo C, and MJX once)."""

import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from lsevo.robots import suite
from lsevo.sim.config import SimConfig
from lsevo.sim.trial import make_trial, speeds_c
from tests import scripts

SCRIPT = Path(__file__).parents[2] / "experiments" / "fidelity.py"


def fidelity(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=False
    )


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    """Paths of a selection of 3 spider controllers (0.5 s trials) and its reference file."""
    tmp = tmp_path_factory.mktemp("fidelity")
    selected, reference = tmp / "sel.json", tmp / "ref.json"
    done = fidelity(
        *("select", "--engine", "c", "--robots", "spider", "--candidates", "4"),
        *("--random", "2", "--good", "1", "--seconds", "0.5", "--out", str(selected)),
    )
    assert done.returncode == 0, done.stderr
    done = fidelity("reference", str(selected), "--out", str(reference))
    assert done.returncode == 0, done.stderr
    return selected, reference


def test_settings_rerun_the_controllers_under_each_setting(measured, tmp_path):
    selected, reference = measured
    out = tmp_path / "settings.json"
    rk4 = ("--try", 'integrator = "RK4"')
    done = fidelity("settings", str(selected), str(reference), *rk4, "--out", str(out))
    assert done.returncode == 0, done.stderr
    rows = json.loads(out.read_text())["settings"]
    assert [row["changes"] for row in rows] == [{}, {"integrator": "RK4"}]
    assert [row["forwards_per_s"] for row in rows] == [200, 800]  # 1 / 5 ms, 4 / 5 ms
    params = np.asarray(json.loads(selected.read_text())["robots"]["spider"]["params"])
    ref = np.asarray(json.loads(reference.read_text())["robots"]["spider"]["reference"])
    rk4 = SimConfig(collision="spheres", integrator="RK4")  # the fast MJX settings, RK4
    rk4_speeds = speeds_c(suite.load("spider"), params, rk4, 0.5)
    spider = rows[1]["robots"]["spider"]
    np.testing.assert_allclose(spider["speeds"], rk4_speeds, rtol=1e-12)
    assert spider["rel_diff"] == pytest.approx((rk4_speeds.mean() - ref.mean()) / ref.mean())
    assert "| integrator = RK4 | 800 |" in done.stdout


def test_settings_on_mjx_run_the_controllers_in_mjx(measured, tmp_path):
    selected, reference = measured
    out = tmp_path / "mjx.json"
    args = ("--engine", "mjx", "--robots", "spider", str(selected), str(reference))
    done = fidelity("settings", *args, "--out", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["engine"] == "mjx" and result["device"] == str(jax.devices()[0])
    params = np.asarray(json.loads(selected.read_text())["robots"]["spider"]["params"])
    mjx_speeds = make_trial(suite.load("spider"), SimConfig(impl="jax"), 0.5)(params)
    spider = result["settings"][0]["robots"]["spider"]
    np.testing.assert_allclose(spider["speeds"], mjx_speeds, rtol=1e-6)


def test_settings_refuse_controllers_that_the_reference_did_not_measure(measured, tmp_path):
    selected, reference = measured
    other = json.loads(selected.read_text())
    params = np.asarray(other["robots"]["spider"]["params"])
    other["robots"]["spider"]["params"] = (1.0 - params).tolist()
    changed = tmp_path / "changed.json"
    changed.write_text(json.dumps(other))
    done = fidelity("settings", str(changed), str(reference), "--out", str(tmp_path / "s.json"))
    assert done.returncode != 0
    assert "not the ones it measured" in done.stderr


def test_settings_name_a_robot_the_files_lack(measured, tmp_path):
    selected, reference = measured
    out = str(tmp_path / "s.json")
    done = fidelity(
        "settings", "--robots", "spider,gecko", str(selected), str(reference), "--out", out
    )
    assert done.returncode != 0
    assert f"{selected} has no robot ['gecko']" in done.stderr


def test_a_malformed_setting_is_named(measured, tmp_path):
    selected, reference = measured
    for bad in ("integrator = ", 'integrator = "Verlet"', "colour = 3"):
        done = fidelity("settings", str(selected), str(reference), "--try", bad, "--out", "x")
        assert done.returncode == 2
        assert f"simulation setting {bad!r}" in done.stderr


def test_a_file_that_is_no_fidelity_output_is_named(measured, tmp_path):
    selected, reference = measured
    broken = tmp_path / "broken.json"
    for text in ("{not json", '{"seconds": 0.5}', "[1, 2]"):
        broken.write_text(text)
        done = fidelity("settings", str(broken), str(reference), "--out", str(tmp_path / "s"))
        assert done.returncode == 1 and "Traceback" not in done.stderr
        assert f"{broken}: not an output of fidelity.py" in done.stderr
    done = fidelity("reference", str(tmp_path / "missing.json"), "--out", str(tmp_path / "r"))
    assert done.returncode == 1 and "missing.json: not an output of fidelity.py" in done.stderr


def test_learned_controllers_are_the_best_of_the_learning_run(tmp_path, monkeypatch):
    """select --learned: the learned rows are the fastest distinct controllers that the learning
    run tried (every trial it made recorded here), each nudged by about 1e-4."""
    script = scripts.load(SCRIPT)
    learned, runs = script.learned, []

    def recorded(key, trial, d, budget, count):
        tried = []

        def recording(params):
            speeds = trial(params)
            tried.append((np.array(params), np.array(speeds)))
            return speeds

        best = learned(key, recording, d, budget, count)
        runs.append((tried, best, budget))
        return best

    monkeypatch.setattr(script, "learned", recorded)
    out = tmp_path / "sel.json"
    args = ("select", "--engine", "c", "--robots", "spider", "--candidates", "1", "--random")
    args += ("0", "--good", "0", "--learned", "3", "--learn-budget", "40", "--seconds", "0.5")
    monkeypatch.setattr(sys, "argv", ["fidelity.py", *args, "--threads", "1", "--out", str(out)])
    script.main()
    [(tried, best, budget)] = runs
    params = np.concatenate([p for p, _ in tried])
    speeds = np.concatenate([s for _, s in tried])
    assert len(params) == budget == 40
    distinct, first = np.unique(params, axis=0, return_index=True)
    top = np.argsort(-np.nan_to_num(speeds[first], nan=-np.inf))[:3]
    np.testing.assert_array_equal(best, distinct[top])
    spider = json.loads(out.read_text())["robots"]["spider"]
    assert spider["kind"] == ["learned"] * 3
    assert np.max(np.abs(np.asarray(spider["params"]) - best)) < 1e-3  # the nudge, no more
    assert not np.array_equal(np.asarray(spider["params"]), best)
