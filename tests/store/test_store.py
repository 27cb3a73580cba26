"""lsevo.store: checkpoints and generation records written, read back and checked, and every
results directory readable without JAX."""

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lsevo.evolution import loop
from lsevo.evolution.genome import Individual
from lsevo.robots import suite
from lsevo.robots.body import format as notation
from lsevo.robots.traits import traits
from lsevo.sim.config import SimConfig
from lsevo.sim.union import grown
from lsevo.store import checkpoint, files, generations, results

ROOT = Path(__file__).parents[2]
SNAKE = ROOT / "docs" / "reproduction" / "paper" / "r2-snake"  # written by an earlier lsevo
SECTION = {
    "learners": ["revde"],
    "robots": ["spider"],
    "repetitions": 1,
    "budget": 4,
    "trial_seconds": 1.0,
    "seed": 0,
}


def rows(evaluations: range) -> pd.DataFrame:
    """Evaluation rows of the one run of SECTION."""
    return pd.DataFrame(
        {
            "learner": "revde",
            "robot": "spider",
            "repetition": 0,
            "evaluation": list(evaluations),
            "fitness": [float(e) for e in evaluations],
            "unstable": False,
            "params": [[0.5, float(e)] for e in evaluations],
        }
    )


@pytest.fixture
def experiment(tmp_path) -> Path:
    """A results directory of two ticks of two evaluations each, checkpointed after both."""
    out = tmp_path / "experiment"
    results.write_manifest(out, {"config": {"experiment": SECTION}})
    results.write_evaluations(out, rows(range(2)), "tick-000000")
    checkpoint.write(out, 0, [np.zeros(3)], {"tick-000000.parquet": 2})
    results.write_evaluations(out, rows(range(2, 4)), "tick-000001")
    leaves = [np.arange(3, dtype=np.int64), np.array([[1.5, -2.0]], np.float32)]
    checkpoint.write(out, 1, leaves, {"tick-000000.parquet": 2, "tick-000001.parquet": 2})
    return out


def test_a_checkpoint_is_its_json_and_the_last_state_alone(experiment):
    assert json.loads((experiment / "checkpoint.json").read_text()) == {
        "format_version": 1,
        "tick": 1,
        "state": "state-000001.npz",
        "parts": ["tick-000000.parquet", "tick-000001.parquet"],
        "rows": {"tick-000000.parquet": 2, "tick-000001.parquet": 2},
    }
    assert [p.name for p in experiment.glob("state-*.npz")] == ["state-000001.npz"]
    with np.load(experiment / "state-000001.npz") as saved:
        assert saved.files == ["leaf0", "leaf1"]
        assert saved["leaf1"].dtype == np.float32 and saved["leaf1"].tolist() == [[1.5, -2.0]]
    check, arrays = checkpoint.read(experiment)
    assert check["tick"] == 1 and all(isinstance(a, np.ndarray) for a in arrays)
    assert arrays[0].tolist() == [0, 1, 2] and arrays[0].dtype == np.int64


def test_resume_deletes_the_tick_in_flight_and_gives_the_checkpoint(experiment):
    results.write_evaluations(experiment, rows(range(2)), "tick-000002")  # never checkpointed
    saved = checkpoint.resume(experiment, 2, SECTION, tidy=True)
    assert saved.tick == 1 and saved.rows == {"tick-000000.parquet": 2, "tick-000001.parquet": 2}
    assert [p.name for p in results.parts(experiment)] == [
        "tick-000000.parquet",
        "tick-000001.parquet",
    ]


def test_resume_without_a_checkpoint_starts_afresh_and_drops_its_parts(tmp_path):
    out = tmp_path / "fresh"
    results.write_evaluations(out, rows(range(2)), "tick-000000")
    assert checkpoint.resume(out, 1, SECTION, tidy=False) is None
    assert len(results.parts(out)) == 1  # only the writing process tidies
    assert checkpoint.resume(out, 1, SECTION, tidy=True) is None
    assert results.parts(out) == []


def test_damage_is_named_set_aside_and_starts_afresh(experiment, capsys):
    part = experiment / "evaluations" / "tick-000001.parquet"
    results.write_evaluations(experiment, rows(range(2, 3)), part.name)
    check, _ = checkpoint.read(experiment)
    found, problems = checkpoint.verify(experiment, check, SECTION)
    assert found == {"tick-000000.parquet": 2, "tick-000001.parquet": 1}
    assert [str(p) for p in problems] == [f"{part}: holds 1 rows, the checkpoint counts 2"]
    assert checkpoint.resume(experiment, 2, SECTION, tidy=True) is None
    assert "recomputing from tick 0" in capsys.readouterr().err
    assert (part.parent / "_damaged-tick-000001.parquet").is_file() and not part.exists()


def test_a_state_of_other_learners_is_damage(experiment, capsys):
    assert checkpoint.resume(experiment, 3, SECTION, tidy=True) is None
    assert "does not fit this experiment's learners" in capsys.readouterr().err
    assert (experiment / "_damaged-state-000001.npz").is_file()


def test_a_checkpoint_written_by_an_earlier_lsevo_reads_and_verifies():
    check, arrays = checkpoint.read(SNAKE)
    section = results.experiment(results.read_manifest(SNAKE))
    counted, problems = checkpoint.verify(SNAKE, check, section)
    assert check["tick"] == 250 and problems == [] and len(counted) == len(check["parts"])
    saved = checkpoint.resume(SNAKE, len(arrays), section, tidy=False)
    assert saved.tick == 250 and len(saved.leaves) == len(arrays)


def test_a_checkpoint_that_counts_no_rows_is_read_as_format_0(experiment):
    path = experiment / "checkpoint.json"
    written = json.loads(path.read_text())
    uncounted = {k: v for k, v in written.items() if k not in ("format_version", "rows")}
    path.write_text(json.dumps(uncounted))
    check, _ = checkpoint.read(experiment)
    assert check == uncounted | {"format_version": 1, "rows": None}
    counts = {"tick-000000.parquet": 2, "tick-000001.parquet": 2}
    assert checkpoint.verify(experiment, check, SECTION) == (counts, [])
    assert checkpoint.resume(experiment, 2, SECTION, tidy=True).rows == counts
    # Format 1 as written before formats were numbered: its counts are checked.
    path.write_text(json.dumps(uncounted | {"rows": counts | {"tick-000001.parquet": 3}}))
    check, _ = checkpoint.read(experiment)
    part = experiment / "evaluations" / "tick-000001.parquet"
    assert check["format_version"] == 1
    assert [str(p) for p in checkpoint.verify(experiment, check, SECTION)[1]] == [
        f"{part}: holds 2 rows, the checkpoint counts 3"
    ]


def test_a_checkpoint_of_a_newer_format_is_refused_and_kept(experiment):
    path = experiment / "checkpoint.json"
    path.write_text(json.dumps(json.loads(path.read_text()) | {"format_version": 2}))
    with pytest.raises(files.ExperimentError, match="checkpoint format 2 is newer than this"):
        checkpoint.resume(experiment, 2, SECTION, tidy=True)
    assert path.is_file() and len(results.parts(experiment)) == 2


# The physics settings the first manifests to record them hold: SimConfig's fields then.
FIRST_PHYSICS = [
    "armature",
    "collision",
    "cone",
    "control_period",
    "corner_radius",
    "frames_collide",
    "friction",
    "integrator",
    "iterations",
    "joint_range",
    "kp",
    "kv",
    "ls_iterations",
    "self_collision",
    "solver",
    "speed_limit",
    "start_height",
    "timestep",
    "torque_limit",
]


def test_a_manifest_of_each_older_format_reads_as_the_current_one():
    now = json.loads(json.dumps(dataclasses.asdict(SimConfig())))
    config = {"experiment": SECTION}
    assert results.upgraded({"config": config}) == {
        "format_version": 2,
        "config": config,
        "physics": None,  # format 0: unknown
    }
    first = results.upgraded({"config": config, "physics": {k: now[k] for k in FIRST_PHYSICS}})
    assert first["format_version"] == 2 and set(first["physics"]) == set(now)
    assert {k: first["physics"][k] for k in ("impl", "motor_mapping", "corners", "unroll")} == {
        "impl": "jax",
        "motor_mapping": "scaled",
        "corners": 8,
        "unroll": 1,
    }
    snake = json.loads((SNAKE / "manifest.json").read_text())  # format 1, by an earlier lsevo
    assert "format_version" not in snake and "servo" not in snake["physics"]
    assert results.read_manifest(SNAKE)["physics"] == snake["physics"] | {
        "output_neuron": "x",
        "output_scale": 1.0,
        "servo": "position",
        "velocity_gain": 2.0,
        "start_yaw": 0.0,
    }
    current = {"format_version": 2, "config": config, "physics": now}
    assert results.upgraded(current) == current


@pytest.mark.parametrize(
    "manifest, message",
    [
        ({"format_version": 3, "physics": {}}, "format_version 3 is not one this lsevo reads"),
        ({"format_version": "2", "physics": {}}, "format_version '2' is not one"),
        ({"physics": "fast"}, "'physics' is 'fast', not a table"),
        ({"format_version": 2}, "manifest of format 2 lacks 'physics'"),
        ([], "manifest is list, not a JSON object"),
    ],
)
def test_a_manifest_of_an_unknown_or_broken_format_is_named(manifest, message, tmp_path):
    with pytest.raises(results.ResultsError, match=message):
        results.upgraded(manifest)
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(results.ResultsError, match="manifest.json: "):
        results.read_manifest(tmp_path)


def test_json_value_turns_numpy_scalars_into_python_and_non_finite_into_none():
    assert files.json_value(2) == 2 and isinstance(files.json_value(np.int64(2)), int)
    assert [files.json_value(v) for v in (math.nan, -math.inf, None, np.float32("nan"))] == [
        None
    ] * 4
    assert (
        files.json_value(np.float64(0.25)) == 0.25
        and type(files.json_value(np.float32(0.5))) is float
    )
    assert files.json_value(np.bool_(True)) is True and files.json_value("a") == "a"


def newborn(id_: int, name: str, fitness: float, parents: tuple[int, ...] = ()) -> Individual:
    """A learned newborn with a robot of the suite for a body."""
    return Individual(id_, suite.load(name), 0, parents, ("random",), fitness, np.array([0.25]))


@pytest.fixture
def evolution(tmp_path) -> Path:
    """An evolution directory of two generations (the second with a layout)."""
    out = tmp_path / "evolution"
    config = {
        "evolution": {"mode": "darwinian", "generations": 2, "population": 2, "offspring": 1},
        "learning": {"learner": "revde", "budget": 4, "trial_seconds": 1.0},
    }
    generations.write_manifest(out, {"config": config, "device": ["cpu"]})
    first = [newborn(0, "spider", 1.0), newborn(1, "gecko", math.nan)]
    records = [
        {
            "generation": 0,
            "seconds": 1.0,
            "learn_seconds": 0.5,
            "born": [loop.born_record(n, [n.fitness]) for n in first],
            "population": [0, 1],
        },
        {
            "generation": 1,
            "seconds": 1.0,
            "learn_seconds": 0.5,
            "born": [loop.born_record(newborn(2, "snake", 2.0, (0,)), [1.0, 2.0])],
            "population": [2, 0],
            "layout": grown(None, [suite.load("snake")]).to_data(),
        },
    ]
    for record in records:
        generations.write(out, record)
    return out


def test_a_newborn_record_is_the_file_format(evolution):
    first = json.loads((evolution / "generations" / "gen-0000.json").read_text())
    assert first["born"][1] == {
        "id": 1,
        "body": notation(suite.load("gecko")),
        "parents": [],
        "operators": ["random"],
        "traits": traits(suite.load("gecko")),
        "fitness": None,
        "params": [0.25],
        "curve": [None],
    }
    again = loop.individual_of(first["born"][0], 0)
    assert again.body == suite.load("spider") and again.fitness == 1.0
    assert again.params.dtype == np.float64 and again.params.tolist() == [0.25]
    assert math.isnan(loop.individual_of(first["born"][1], 0).fitness)


def test_generations_read_back_in_order_with_the_latest_population(evolution):
    records = generations.read(evolution)
    assert [r["generation"] for r in records] == [0, 1]
    born, alive = loop.history(records)
    assert sorted(born) == [0, 1, 2] and alive == [2, 0] and born[2].generation == 1
    assert generations.population(evolution) == [
        (f"{evolution}#2", suite.load("snake")),
        (f"{evolution}#0", suite.load("spider")),
    ]


def test_a_missing_or_damaged_generation_is_an_experiment_error(evolution, tmp_path):
    path = evolution / "generations" / "gen-0001.json"
    record = json.loads(path.read_text())
    files.write_json(path, record | {"layout": {"parts": 3}})
    with pytest.raises(files.ExperimentError, match="gen-0001.json: damaged generation file"):
        generations.read(evolution)
    (evolution / "generations" / "gen-0000.json").unlink()
    with pytest.raises(files.ExperimentError, match="generation 0 is missing"):
        generations.read(evolution)
    with pytest.raises(files.ExperimentError, match="no finished generation"):
        generations.population(tmp_path)
    with pytest.raises(files.ExperimentError, match="manifest.json: unreadable"):
        generations.read_manifest(tmp_path)


def test_resume_sets_aside_a_missing_or_damaged_generation_with_those_after_it(evolution, capsys):
    folder = evolution / "generations"
    assert generations.resume(evolution) == generations.read(evolution)  # sound: kept
    (folder / "gen-0001.json").write_text("[]")
    assert [r["generation"] for r in generations.resume(evolution)] == [0]
    assert "gen-0001.json: unreadable generation file" in capsys.readouterr().err
    assert sorted(p.name for p in folder.iterdir()) == ["_damaged-gen-0001.json", "gen-0000.json"]
    (folder / "gen-0000.json").rename(folder / "gen-0002.json")  # generations 0 and 1 missing
    assert generations.resume(evolution) == []
    err = capsys.readouterr().err
    assert "generation 0 is missing" in err and "gen-0002.json: follows generation 0" in err
    assert (folder / "_damaged-gen-0002.json").is_file() and generations.read(evolution) == []


READ = """
import sys
from pathlib import Path

from lsevo.evolution import conditions
from lsevo.store import checkpoint, generations, results

experiment, evolution, snake = map(Path, sys.argv[1:])
for out in (experiment, snake):
    frame, manifest = results.load(out)
    check, arrays = checkpoint.read(out)
    assert checkpoint.verify(out, check, results.experiment(manifest))[1] == []
records = generations.read(evolution)
run = conditions.read_run(evolution)
table, label = run.population, conditions.condition_label(run.config)
assert len(run.per_generation()) == len(run.timeline()) == len(records)  # curves of 1
print(len(frame), len(table), len(generations.population(evolution)), label)
assert "jax" not in sys.modules, "reading a results directory imported JAX"
"""


def test_results_directories_read_without_jax(experiment, evolution):
    done = subprocess.run(
        [sys.executable, "-c", READ, str(experiment), str(evolution), str(SNAKE)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    frame, _ = results.load(SNAKE)
    assert done.stdout.split()[:3] == [str(len(frame)), "4", "2"]
