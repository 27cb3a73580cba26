"""Tests of lsevo.store.results: atomic writes, loading one or several directories, clear errors."""

import json
import os

import numpy as np
import pandas as pd
import pytest

from lsevo.store import results
from lsevo.store.results import ResultsError

LEARNERS = ("bo", "nipes", "revde")
ROBOTS = ("spider", "gecko", "snake", "insect")
REPETITIONS, BUDGET = 3, 20
LEVEL = {"bo": 4.0, "nipes": 6.0, "revde": 5.0}  # a learner's typical best speed, cm/s


def manifest(robots=ROBOTS, **changes) -> dict:
    """A manifest of the small test experiment; `changes` override config.experiment keys."""
    experiment = {
        "learners": list(LEARNERS),
        "robots": list(robots),
        "repetitions": REPETITIONS,
        "budget": BUDGET,
        "trial_seconds": 60.0,
        "seed": 1,
    }
    return {"config": {"experiment": experiment | changes, "sim": {"dt": 0.005}}}


def evaluations(
    robots=ROBOTS, learners=LEARNERS, seed=0, repetitions=REPETITIONS, budget=BUDGET
) -> pd.DataFrame:
    """Complete runs that climb towards a learner- and robot-specific speed, a few unstable
    (a learner without a LEVEL gets a random one, 2.5 to 10 cm/s)."""
    rng = np.random.default_rng(seed)
    steps = np.arange(budget)
    frames = []
    for learner in learners:
        for robot in robots:
            level = LEVEL[learner] if learner in LEVEL else rng.uniform(2.5, 10.0)
            speed = level * rng.uniform(0.8, 1.2)
            for repetition in range(repetitions):
                fitness = speed * (1 - np.exp(-(steps + 1) / 5)) * rng.uniform(0.5, 1, budget)
                unstable = rng.random(budget) < 0.05
                frames.append(
                    pd.DataFrame(
                        {
                            "learner": learner,
                            "robot": robot,
                            "repetition": repetition,
                            "evaluation": steps,
                            "fitness": np.where(unstable, np.nan, fitness),
                            "unstable": unstable,
                            "params": [list(rng.random(3))] * budget,
                        }
                    )
                )
    return pd.concat(frames, ignore_index=True)


def write_experiment(directory, frame=None, manifest_=None, parts=2):
    """A results directory: the manifest and `frame` split into `parts` Parquet parts."""
    frame = evaluations() if frame is None else frame
    results.write_manifest(directory, manifest() if manifest_ is None else manifest_)
    for index, part in enumerate(np.array_split(np.arange(len(frame)), parts)):
        results.write_evaluations(directory, frame.iloc[part], f"part-{index}")
    return directory


def test_round_trip(tmp_path):
    frame = evaluations()
    write_experiment(tmp_path, frame.sample(frac=1.0, random_state=0), parts=3)
    loaded, loaded_manifest = results.load(tmp_path)
    # written without a format_version, as before formats were numbered: read as the current
    # format, its physics unknown
    current = {"format_version": results.FORMAT_VERSION, "physics": None}
    assert loaded_manifest == manifest() | current
    expected = frame.sort_values(results.KEY, ignore_index=True)
    pd.testing.assert_frame_equal(
        loaded.drop(columns="params"), expected.drop(columns="params"), check_dtype=False
    )
    assert np.allclose(np.stack(loaded["params"]), np.stack(expected["params"]))
    # what the store promises: pandas reads the folder directly, too
    assert len(pd.read_parquet(tmp_path / "evaluations")) == len(frame)


def test_writes_are_atomic_and_leave_no_temporary_files(tmp_path):
    path = results.write_evaluations(tmp_path, evaluations().head(5), "part")
    assert path == tmp_path / "evaluations" / "part.parquet"
    results.write_evaluations(tmp_path, evaluations().head(7), "part.parquet")  # replaces it
    results.write_manifest(tmp_path, manifest())
    assert len(pd.read_parquet(path)) == 7
    assert sorted(p.name for p in tmp_path.rglob("*")) == [
        "evaluations",
        "manifest.json",
        "part.parquet",
    ]
    assert json.loads((tmp_path / "manifest.json").read_text()) == manifest()
    umask = os.umask(0o022)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # as a plain new file, not 0600


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = results.write_evaluations(tmp_path, evaluations().head(5), "part")

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", broken)
    with pytest.raises(OSError, match="disk full"):
        results.write_evaluations(tmp_path, evaluations().head(9), "part")
    assert [p.name for p in path.parent.iterdir()] == ["part.parquet"]
    assert len(pd.read_parquet(path)) == 5


@pytest.mark.parametrize(
    "frame, name, message",
    [
        (evaluations().drop(columns="params"), "p", r"lacks column\(s\) \['params'\]"),
        (evaluations().astype({"fitness": str}), "p", "fitness must hold floats"),
        (evaluations(), "../p", "plain file name"),
        (evaluations(), ".hidden", "plain file name"),
    ],
)
def test_write_evaluations_checks_its_input(tmp_path, frame, name, message):
    with pytest.raises(ResultsError, match=message):
        results.write_evaluations(tmp_path, frame, name)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"budget": 0}, "budget must be a positive integer"),
        ({"robots": []}, "robots must be a non-empty list"),
        ({"seed": "1"}, "seed must be an integer"),
    ],
)
def test_write_manifest_checks_the_experiment(tmp_path, change, message):
    with pytest.raises(ResultsError, match=message):
        results.write_manifest(tmp_path, manifest(**change))
    with pytest.raises(ResultsError, match="no config.experiment"):
        results.write_manifest(tmp_path, {"config": {}})
    assert not (tmp_path / "manifest.json").exists()


def test_several_directories_are_one_experiment(tmp_path):
    frame = evaluations()
    halves = {"a": ROBOTS[:2], "b": ROBOTS[2:]}
    for name, robots in halves.items():
        part = frame[frame["robot"].isin(robots)]
        write_experiment(tmp_path / name, part, manifest(robots=robots))
    loaded, merged = results.load([tmp_path / "a", str(tmp_path / "b")])
    assert len(loaded) == len(frame)
    assert merged["config"]["experiment"]["robots"] == list(ROBOTS)
    assert merged["config"]["sim"] == manifest()["config"]["sim"]


def test_directories_of_different_experiments_are_refused(tmp_path):
    write_experiment(tmp_path / "a")
    other = manifest(budget=30)
    other["config"]["sim"]["dt"] = 0.001
    write_experiment(tmp_path / "b", manifest_=other)
    with pytest.raises(ResultsError, match="not the same experiment") as error:
        results.load([tmp_path / "a", tmp_path / "b"])
    assert "config.experiment.budget is 20 in" in str(error.value)
    assert "config.sim.dt is 0.005 in" in str(error.value)


def test_directories_of_different_learners_are_one_experiment(tmp_path):
    frame = evaluations()
    engine = manifest(learners=["bo", "nipes"])
    engine["config"] |= {"learners": {"nipes": {"sigma": 0.1}}, "engine": {"lane_growth": 2}}
    other = manifest(learners=["revde"])  # its own learner settings, no engine section
    other["config"]["learners"] = {"revde": {"population": 10}}
    write_experiment(tmp_path / "a", frame[frame["learner"] != "revde"], engine)
    write_experiment(tmp_path / "b", frame[frame["learner"] == "revde"], other)
    loaded, merged = results.load([tmp_path / "a", tmp_path / "b"])
    assert len(loaded) == len(frame)
    assert merged["config"]["experiment"]["learners"] == list(LEARNERS)


def test_a_learners_settings_must_agree_where_both_directories_run_it(tmp_path):
    frame = evaluations()
    for name, learners, robots, sigma in (
        ("a", ["bo", "nipes"], ROBOTS[:2], 0.1),
        ("b", ["nipes", "revde"], ROBOTS[2:], 0.2),
    ):
        own = manifest(robots=robots, learners=learners)
        own["config"]["learners"] = {"nipes": {"sigma": sigma}}
        rows = frame[frame["learner"].isin(learners) & frame["robot"].isin(robots)]
        write_experiment(tmp_path / name, rows, own)
    with pytest.raises(ResultsError, match="config.learners.nipes.sigma is 0.1 in"):
        results.load([tmp_path / "a", tmp_path / "b"])


def test_duplicate_evaluations_are_refused_naming_the_files(tmp_path):
    frame = evaluations()
    write_experiment(tmp_path / "a", frame)
    write_experiment(tmp_path / "b", frame[frame["robot"] == "gecko"], parts=1)
    with pytest.raises(ResultsError, match="repeat an evaluation") as error:
        results.load([tmp_path / "a", tmp_path / "b"])
    assert "gecko" in str(error.value) and str(tmp_path / "b" / "evaluations") in str(error.value)
    with pytest.raises(ResultsError, match="given twice"):
        results.load([tmp_path / "a", tmp_path / "a" / ".." / "a"])


def test_missing_manifest_or_evaluations(tmp_path):
    with pytest.raises(ResultsError, match="manifest.json: no manifest"):
        results.load(tmp_path)
    results.write_manifest(tmp_path, manifest())
    with pytest.raises(ResultsError, match="no evaluations"):
        results.load(tmp_path)
    results.write_evaluations(tmp_path, evaluations().head(0), "empty")
    with pytest.raises(ResultsError, match="every part .* is empty"):
        results.load(tmp_path)
    with pytest.raises(ResultsError, match="no results directory"):
        results.load([])


def test_unreadable_manifest(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ResultsError, match="manifest.json: Expecting property name"):
        results.load(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps(manifest(repetitions=-1)))
    with pytest.raises(ResultsError, match="repetitions must be a positive integer"):
        results.load(tmp_path)


def test_corrupt_parquet_is_named(tmp_path):
    write_experiment(tmp_path)
    bad = tmp_path / "evaluations" / "part-9.parquet"
    bad.write_bytes(b"this is not a parquet file" * 10)
    with pytest.raises(ResultsError, match="part-9.parquet: not a readable Parquet file"):
        results.load(tmp_path)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda f: f.assign(learner="cmaes"), r"learner\(s\) \['cmaes'\] not in the manifest"),
        (lambda f: f.assign(robot="ant"), r"robot\(s\) \['ant'\] not in the manifest"),
        (lambda f: f.assign(repetition=REPETITIONS), "repetition 3 outside 0..2"),
        (lambda f: f.drop(columns="unstable"), r"lacks column\(s\) \['unstable'\]"),
    ],
)
def test_rows_outside_the_manifest_are_refused(tmp_path, change, message):
    write_experiment(tmp_path, parts=1)
    part = tmp_path / "evaluations" / "odd.parquet"
    change(evaluations().head(3)).to_parquet(part)
    with pytest.raises(ResultsError, match=message) as error:
        results.load(tmp_path)
    assert str(part) in str(error.value)


def test_rows_are_made_in_the_stores_schema(tmp_path):
    runs = [("bo", "spider", 0), ("nipes", "gecko", 2)]
    fitness = np.array([1.5, np.nan, np.inf], np.float32)
    params = [np.array([0.25, 0.5], np.float32), np.array([1.0]), np.zeros(0)]
    frame = results.rows(runs, [1, 0, 1], [5, 0, 6], fitness, params)
    assert frame["learner"].tolist() == ["nipes", "bo", "nipes"]
    assert frame["robot"].tolist() == ["gecko", "spider", "gecko"]
    assert frame["repetition"].tolist() == [2, 0, 2]
    assert frame["evaluation"].tolist() == [5, 0, 6]
    assert frame["fitness"].dtype == np.float64 and frame["fitness"].iloc[0] == 1.5
    assert frame["unstable"].tolist() == [False, True, True]
    assert [p.dtype for p in frame["params"]] == [np.float64] * 3
    assert frame["params"].iloc[0].tolist() == [0.25, 0.5]
    assert list(frame.columns) == list(results.COLUMNS)
    results.write_evaluations(tmp_path, frame, "part")  # the store's own check passes them


def test_rows_need_one_entry_of_each_column_per_row():
    with pytest.raises(ValueError, match="one run, evaluation, fitness and params each"):
        results.rows([("bo", "spider", 0)], [0, 0], [0, 1], [1.0], [np.zeros(1)] * 2)
