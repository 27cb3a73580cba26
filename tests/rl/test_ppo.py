"""PPO through Brax: a short CPU run learns; its results directory resumes and reports."""

import json
import os
from pathlib import Path

import jax
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from lsevo.cli import main as lsevo
from lsevo.experiment import config, runner
from lsevo.rl import ppo
from lsevo.store import directory, results
from tests import scripts
from tests.store.test_results import BUDGET, REPETITIONS, ROBOTS, manifest, write_experiment

RL = Path(__file__).parents[2] / "experiments" / "rl.py"
TOML = """
[experiment]
robots = ["core{left: H, right: H}"]  # two hinges: cheap to simulate
repetitions = 1
budget = 512
trial_seconds = 1.0
seed = 0

[ppo]
num_envs = 16
unroll_length = 8
batch_size = 16
num_minibatches = 2  # 256 steps per update: the first 32 episodes run the initial policy
num_updates_per_batch = 8
learning_rate = 1e-2
policy_hidden = [16, 16]
value_hidden = [16, 16]

[simulation]
timestep = 0.025  # 5 physics steps per control period, to keep the CPU run short
"""
BEFORE_UPDATE = 32  # episodes before PPO's first update: 256 steps / 8 per episode


rl = scripts.load(RL)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One short PPO run on the CPU, stored by experiments/rl.py: (config file, results)."""
    root = tmp_path_factory.mktemp("ppo")
    (root / "ppo.toml").write_text(TOML)
    assert rl.main([str(root / "ppo.toml"), "--out", str(root / "out")]) == 0
    return root / "ppo.toml", root / "out"


def test_a_short_run_improves_on_the_random_initial_policy(trained):
    frame, _ = results.load(trained[1])
    fitness = frame["fitness"].to_numpy()
    assert list(frame["evaluation"]) == list(range(512)) and not frame["unstable"].any()
    # Speed rises over the run's 512 episodes (one-sided Spearman test against the episode
    # index), and the last 32 beat the first 32, which ran the initial, random policy. On the
    # CPU the mean of the last 64 over the first 32 was 2.1 and 2.0 (seeds 0 and 1, LAPACK
    # Cholesky) and 1.47 (seed 0, lsevo.runtime.cpu_linalg's HLO Cholesky: other rounding, another
    # run), where Spearman's rho was 0.12, p = 0.003.
    trend = stats.spearmanr(np.arange(len(fitness)), fitness, alternative="greater")
    assert trend.statistic > 0 and trend.pvalue < 0.01, trend
    assert fitness[-BEFORE_UPDATE:].mean() > fitness[:BEFORE_UPDATE].mean()


def test_a_rerun_skips_the_stored_run(trained, capsys):
    config, out = trained
    capsys.readouterr()
    assert rl.main([str(config), "--out", str(out)]) == 0
    assert " 1/1 " in capsys.readouterr().out  # the stored run, not run again
    summary = json.loads(
        (out / rl.RUNS / f"{rl.part(rl.load(config).robots[0], 0)}.json").read_text()
    )
    assert summary["wall_s"] > 0 and np.isfinite(summary["final_speed"])


def test_a_spent_time_budget_starts_no_run(trained, tmp_path, capsys):
    out = tmp_path / "out"
    assert rl.main([str(trained[0]), "--out", str(out), "--max-minutes", "0"]) == 0
    assert "rerun to resume" in capsys.readouterr().err
    assert (out / results.MANIFEST).exists() and not results.parts(out)


@pytest.fixture
def untrained(tmp_path, monkeypatch):
    """experiments/rl.py without training, a run's speeds drawn from its key: the config file
    (two robots, two repetitions) and the keys of the runs trained."""
    calls = []

    def train(env, cfg, episodes, key):
        calls.append(key)
        rng = np.random.default_rng(np.asarray(jax.random.key_data(key)))
        return ppo.Run(rng.uniform(0, 5, episodes), 1.0, None)

    monkeypatch.setattr(rl.ppo, "train", train)
    monkeypatch.setattr(rl, "RobotEnv", lambda *args: None)
    path = tmp_path / "two.toml"
    robots = 'robots = ["core{left: H, right: H}", "spider"]'
    path.write_text(
        TOML.replace('robots = ["core{left: H, right: H}"]', robots, 1).replace(
            "repetitions = 1", "repetitions = 2", 1
        )
    )
    return path, calls


def test_a_second_writer_is_refused_and_each_shard_writes_its_own_directory(
    untrained, tmp_path, capsys
):
    toml, calls = untrained
    out = tmp_path / "rl"
    with directory.locked(out):
        assert rl.main([str(toml), "--out", str(out)]) == 2
    assert f"in use by pid {os.getpid()} " in capsys.readouterr().err
    assert not calls and not out.exists()  # refused before anything ran or was written
    first = out / "shard-0-of-2"
    with directory.locked(first):
        assert rl.main([str(toml), "--out", str(out), "--shard", "0/2"]) == 2
        assert rl.main([str(toml), "--out", str(out), "--shard", "1/2"]) == 0  # its own
    assert rl.main([str(toml), "--out", str(out), "--shard", "0/2"]) == 0  # released
    assert len(calls) == 4
    frame, manifest = results.load([first, out / "shard-1-of-2"])  # read as one experiment
    assert frame.groupby(results.RUN).size().tolist() == [512] * 4
    whole = tmp_path / "whole"
    assert rl.main([str(toml), "--out", str(whole)]) == 0
    pd.testing.assert_frame_equal(frame, results.load(whole)[0])


def test_a_damaged_run_is_set_aside_and_run_again(untrained, tmp_path, capsys):
    toml, calls = untrained
    out = tmp_path / "rl"
    assert rl.main([str(toml), "--out", str(out)]) == 0
    before = results.load(out)[0]
    names = [rl.part(robot, 0) for robot in rl.load(toml).robots]
    part = out / "evaluations" / f"{names[0]}.parquet"
    part.write_bytes(part.read_bytes()[:100])  # a damaged part
    summary = out / rl.RUNS / f"{names[1]}.json"
    summary.write_text("{")  # a damaged commit record: its part is no run's now
    in_flight = out / rl.RUNS / f"{rl.part('spider', 1)}.json"
    in_flight.unlink()  # a run whose part was written but not its summary
    capsys.readouterr()
    calls.clear()
    assert rl.main([str(toml), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"{part}: not a readable Parquet file" in err and "those runs start afresh" in err
    assert f"{summary}: unreadable run summary" in err
    assert (part.parent / f"_damaged-{part.name}").is_file()
    assert (summary.parent / f"_damaged-{summary.name}").is_file()
    assert len(calls) == 3  # the three runs not soundly stored, and no other
    pd.testing.assert_frame_equal(results.load(out)[0], before)
    calls.clear()
    assert rl.main([str(toml), "--out", str(out)]) == 0  # sound: nothing runs again
    assert not calls and "damaged" not in capsys.readouterr().err


def test_ppo_results_report_beside_the_cpg_learners(tmp_path, capsys):
    write_experiment(tmp_path / "cpg", manifest_=manifest())
    trial = config.shared({}, "rl.toml", 60.0, "experiment.trial_seconds")
    cfg = rl.Config(ROBOTS, REPETITIONS, BUDGET, trial, seed=1)
    runner.open_directory(cfg, tmp_path / "ppo")
    rng = np.random.default_rng(0)
    for robot in ROBOTS:
        for repetition in range(REPETITIONS):
            run = ppo.Run(rng.uniform(0, 5, BUDGET), 1.0, None)
            name = rl.part(robot, repetition)
            results.write_evaluations(
                tmp_path / "ppo", ppo.evaluations(run, robot, repetition), name
            )
    dirs = [tmp_path / "cpg", tmp_path / "ppo"]
    assert lsevo(["report", *map(str, dirs), "--out", str(tmp_path / "report")]) == 0
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert list(summary["learners"]) == ["bo", "nipes", "revde", "ppo"]
    assert summary["progress"]["status"] == "complete"
    assert summary["learners"]["ppo"]["runs"] == len(ROBOTS) * REPETITIONS
    capsys.readouterr()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"num_envs": 12}, "multiple of num_envs"),
        ({"num_envs": 64, "batch_size": 64}, "fill waves"),
        ({"unroll_length": 7}, "whole number of PPO updates"),
    ],
)
def test_a_budget_that_does_not_split_is_refused(change, message):
    with pytest.raises(ValueError, match=message):
        ppo.PPOConfig.from_dict({"num_envs": 16, "batch_size": 16} | change).check(16 * 10, 8)


def test_unknown_ppo_settings_are_named():
    with pytest.raises(ValueError, match="unknown PPO setting"):
        ppo.PPOConfig.from_dict({"learning_rat": 1e-3})
