"""The per-tick callback (lsevo.experiment.track) of `lsevo run` and `lsevo.learn`, and the CSV
tracker: counts and best-so-far checked against the stored evaluations, resumes against an
uninterrupted run."""

import math
import os
import signal

import jax
import numpy as np
import pandas as pd
import pytest

import lsevo
from lsevo.cli import main
from lsevo.experiment import config, runner, track
from lsevo.robots import suite
from lsevo.store import results

TOML = """
[experiment]
learners = ["revde", "random"]
robots = ["spider", "gecko"]
repetitions = 1
budget = 20
trial_seconds = 0.25
seed = 3
[simulation]
impl = "c"
[learners.revde]
num_parents = 2
init_size = 6
"""
# the columns that do not depend on the wall clock
STEADY = ["tick", "evaluations", "total", "finished_runs", "total_runs", "best"]


@pytest.fixture()
def experiment(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(TOML)
    return config.load(path)


def _rows(fitness) -> pd.DataFrame:
    return pd.DataFrame({"fitness": np.asarray(fitness, np.float64)})


def test_ticks_count_evaluations_and_keep_the_best_finite_fitness():
    ticks = track.Ticks(total=10, total_runs=2, trial_seconds=0.5)
    first = ticks.report(0, _rows([1.0, np.nan, 3.0]), finished=0, seconds=2.0)
    assert (first.evaluations, first.best, first.sim_seconds_per_second) == (3, 3.0, 0.75)
    second = ticks.report(1, _rows([2.0, -np.inf]), finished=1, seconds=0.5)
    assert (second.evaluations, second.best, second.finished_runs) == (5, 3.0, 1)
    assert second.sim_seconds_per_second == 2.0  # 2 trials of 0.5 s in 0.5 s
    unstable = track.Ticks(4, 1, 1.0).report(0, _rows([np.nan]), 0, 1.0)
    assert math.isnan(unstable.best)
    resumed = track.Ticks(10, 2, 1.0, evaluations=6, best=7.0).report(4, _rows([5.0]), 2, 1.0)
    assert (resumed.evaluations, resumed.best) == (7, 7.0)


def test_the_runner_reports_every_tick_as_stored(experiment, tmp_path):
    reports = []
    done = runner.run(experiment, tmp_path / "out", show_progress=False, on_tick=reports.append)
    stored = pd.read_parquet(tmp_path / "out" / "evaluations")
    assert [r.tick for r in reports] == list(range(done.ticks))
    assert [r.evaluations for r in reports] == list(np.cumsum([len(r.rows) for r in reports]))
    last = reports[-1]
    assert last.evaluations == last.total == len(stored) == 4 * 20
    assert last.finished_runs == last.total_runs == 4
    assert last.best == stored["fitness"].max()
    assert all(r.tick_seconds > 0 and r.sim_seconds_per_second > 0 for r in reports)
    for report in reports:
        ticked = pd.concat([r.rows for r in reports if r.tick <= report.tick])
        assert report.best == ticked["fitness"].max()


def test_a_resumed_run_tracks_what_an_uninterrupted_one_does(experiment, tmp_path):
    whole = track.CsvTracker(tmp_path / "whole.csv")
    runner.run(experiment, tmp_path / "a", show_progress=False, on_tick=whole)
    whole.close()

    interrupted = track.CsvTracker(tmp_path / "b.csv")

    def interrupt_at_tick_1(report):
        interrupted(report)
        if report.tick == 1:  # as Ctrl-C does: the run stops after this tick, checkpointed
            os.kill(os.getpid(), signal.SIGINT)

    stopped = runner.run(experiment, tmp_path / "b", False, on_tick=interrupt_at_tick_1)
    assert stopped.interrupted and stopped.ticks == 2
    interrupted.close()
    with (tmp_path / "b.csv").open("a") as file:  # a tick that ran after the last checkpoint
        file.write("2,999,80,4,4,99.0,1.0,1.0,0.0\n")
    resumed = track.CsvTracker(tmp_path / "b.csv")
    runner.run(experiment, tmp_path / "b", show_progress=False, on_tick=resumed)
    resumed.close()
    expected, got = pd.read_csv(tmp_path / "whole.csv"), pd.read_csv(tmp_path / "b.csv")
    assert list(got.columns) == list(track.CSV_COLUMNS)
    pd.testing.assert_frame_equal(got[STEADY], expected[STEADY])


def test_a_tracker_refuses_a_file_that_is_not_its_own(tmp_path):
    path = tmp_path / "notes.csv"
    path.write_text("a,b\n1,2\n")
    report = track.Ticks(1, 1, 1.0).report(0, _rows([1.0]), 1, 1.0)
    with pytest.raises(ValueError, match="not a tracker CSV"):
        track.CsvTracker(path)(report)
    assert path.read_text() == "a,b\n1,2\n"


def test_lsevo_run_track_csv_writes_one_line_per_tick(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(TOML)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--track", "csv"]) == 0
    table = pd.read_csv(out / "track.csv")
    stored = pd.read_parquet(out / "evaluations")
    assert list(table["tick"]) == list(range(len(table)))
    assert table["evaluations"].iloc[-1] == len(stored) and table["finished_runs"].iloc[-1] == 4
    assert table["best"].iloc[-1] == pytest.approx(stored["fitness"].max())
    frame, _ = results.load([out])  # the results directory reads as before
    assert len(frame) == len(stored)


def test_lsevo_learn_reports_its_ticks():
    bodies = [suite.load("spider"), suite.load("gecko")]
    reports = []
    learned = lsevo.learn(
        bodies,
        "random",
        key=jax.random.key(0),
        budget=12,
        trial_seconds=0.25,
        simulation={"impl": "c"},
        on_tick=reports.append,
    )
    assert reports[-1].evaluations == reports[-1].total == 24
    assert reports[-1].finished_runs == reports[-1].total_runs == 2
    assert reports[-1].best == max(r.best_fitness for r in learned)
    assert {tuple(r.rows.columns) for r in reports} == {tuple(reports[0].rows.columns)}
