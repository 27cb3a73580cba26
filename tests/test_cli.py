"""The command line: machine-readable output, the suite's counts, clean user errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lsevo.cli import main

# The suite's counts, copied by hand as test_body.ROBOTS's: modules (core included), hinges,
# bricks.
COUNTS = {
    "babya": (16, 8, 7),
    "babyb": (21, 10, 10),
    "blokky": (15, 5, 9),
    "garrix": (15, 10, 4),
    "gecko": (13, 6, 6),
    "insect": (12, 9, 2),
    "linkin": (15, 12, 2),
    "longleg": (15, 12, 2),
    "penguin": (19, 12, 6),
    "pentapod": (15, 10, 4),
    "queen": (14, 9, 4),
    "salamander": (25, 14, 10),
    "squarish": (13, 6, 6),
    "snake": (16, 8, 7),
    "spider": (17, 8, 8),
    "stingray": (15, 9, 5),
    "tinlicker": (15, 8, 6),
    "turtle": (20, 13, 6),
    "ww": (15, 10, 4),
    "zappa": (15, 11, 3),
}
TRAITS = {
    "size",
    "joints",
    "branching",
    "limbs",
    "length_of_limbs",
    "coverage",
    "proportion",
    "symmetry",
}


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_robots_json_lists_the_suite_with_its_counts(capsys):
    rows = _json(capsys, ["robots", "--json"])
    assert {r["name"]: (r["modules"], r["hinges"], r["bricks"]) for r in rows} == COUNTS
    for r in rows:
        assert set(r) == {
            "name",
            "body",
            "modules",
            "hinges",
            "bricks",
            "cpg_connections",
            "cpg_params",
            "traits",
        }
        assert set(r["traits"]) == TRAITS
        assert r["cpg_params"] == r["hinges"] + r["cpg_connections"]


def test_show_accepts_name_notation_and_file(capsys, tmp_path):
    spider = _json(capsys, ["show", "spider", "--json"])
    assert (spider["hinges"], spider["cpg_connections"]) == (8, 10)
    same = _json(capsys, ["show", spider["body"], "--json"])
    assert {k: v for k, v in same.items() if k != "name"} == {
        k: v for k, v in spider.items() if k != "name"
    }
    from lsevo.robots import body
    from lsevo.robots import suite as robots

    path = tmp_path / "mine.json"
    body.save(robots.load("gecko"), path, name="mine")
    assert _json(capsys, ["show", str(path), "--json"])["name"] == "mine"


def test_show_neighbour_rule_changes_connections(capsys):
    within = _json(capsys, ["show", "core{front: H[H]}", "--json"])
    exactly = _json(capsys, ["show", "core{front: H[H]}", "--json", "--neighbours", "exactly2"])
    assert (within["cpg_connections"], exactly["cpg_connections"]) == (1, 0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["show", "core{front: H[B], back: X}"], "column"),
        (["show", "nosuchrobot"], "robot names"),
        (["evaluate", "spider", "--params", "/nonexistent.json"], "cannot read"),
        (["evaluate", "spider", "--random", "2", "--seconds", "0.3"], "control period"),
    ],
)
def test_user_errors_exit_2_with_a_message_and_no_traceback(argv, message):
    r = subprocess.run([sys.executable, "-m", "lsevo.cli", *argv], capture_output=True, text=True)
    assert r.returncode == 2
    assert message in r.stderr and "Traceback" not in r.stderr


def test_params_file_is_checked(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([[0.5] * 17]))
    assert main(["evaluate", "spider", "--params", str(bad)]) == 2
    assert "18 parameters" in capsys.readouterr().err
    bad.write_text(json.dumps([[0.5] * 17 + [1.5]]))
    assert main(["evaluate", "spider", "--params", str(bad)]) == 2
    assert "outside [0, 1]" in capsys.readouterr().err


def test_evaluate_json_reports_speeds_and_summary(capsys, tmp_path):
    params = tmp_path / "p.npy"
    np.save(params, np.full((4, 18), 0.5))
    assert main(["evaluate", "spider", "--params", str(params), "--seconds", "1", "--json"]) == 0
    printed = capsys.readouterr()
    assert "spider: compiling the MuJoCo C trial and running 4 controllers" in printed.err
    out = json.loads(printed.out)
    assert out["impl"] == "c"  # "auto" on a CPU
    assert len(out["speeds"]) == 4 and out["summary"]["n"] == 4
    assert out["summary"]["unstable"] == 0
    assert out["summary"]["max"] < 0.2  # zero weights: the robot stands still


def _results_dir(tmp_path):
    import pandas as pd

    from lsevo.store import results

    out = tmp_path / "res"
    rng = np.random.default_rng(0)
    rows = [
        {
            "learner": "random",
            "robot": "spider",
            "repetition": 0,
            "evaluation": i,
            "fitness": f,
            "unstable": np.isnan(f),
            "params": list(rng.uniform(size=18)),
        }
        for i, f in enumerate([1.0, 3.0, np.nan, 2.0])
    ]
    results.write_evaluations(out, pd.DataFrame(rows), "part")
    experiment = {
        "learners": ["random"],
        "robots": ["spider"],
        "repetitions": 1,
        "budget": 60,
        "trial_seconds": 1.0,
        "seed": 0,
    }
    results.write_manifest(out, {"config": {"experiment": experiment}})
    return out, rows


def test_render_films_the_fastest_controller(tmp_path, capsys):
    from lsevo.robots import suite as robots
    from lsevo.sim.config import SimConfig
    from lsevo.sim.trial import speeds_c

    out, rows = _results_dir(tmp_path)
    gif = tmp_path / "best.gif"
    assert main(["render", str(out), "--robot", "spider", "--out", str(gif)]) == 0
    text = capsys.readouterr().out
    assert "evaluation 1" in text and gif.stat().st_size > 10_000
    replayed = float(text.split("cm/s in the experiment, ")[1].split(" cm/s")[0])
    expected = speeds_c(robots.load("spider"), np.array([rows[1]["params"]]), SimConfig(), 1.0)
    assert replayed == pytest.approx(expected[0], abs=1e-3)


def test_render_without_matching_runs_is_a_user_error(tmp_path, capsys):
    out, _ = _results_dir(tmp_path)
    assert main(["render", str(out), "--robot", "spider", "--learner", "bo"]) == 2
    assert "no stable evaluation" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "nothing"), "--robot", "spider"]) == 2


def _one_line_error(capsys, argv, status=2):
    """Run `argv` in-process; its stderr, which must be one line, and no traceback."""
    assert main(argv) == status
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "spider", "--random", "2", "--seconds", "nan"], "positive, finite"),
        (["evaluate", "spider", "--random", "2", "--seconds", "inf"], "positive, finite"),
        (["evaluate", "spider", "--random", "2", "--seconds", "-1"], "positive, finite"),
        (["evaluate", "spider", "--random", "2", "--seconds", "x"], "not a number"),
        (["evaluate", "spider", "--random", "0"], "must be at least 1"),
        (["evaluate", "spider", "--random", "2", "--seed", "-1"], "must not be negative"),
        (["evaluate", "spider"], "one of the arguments --random --params is required"),
        (["nosuch"], "invalid choice"),
        ([], "required"),
        (["suite", "select", "pop.txt", "--n", "0"], "must be at least 1"),
        (["render", "dir", "--robot", "spider", "--seconds", "0"], "positive, finite"),
        (["render", "dir", "--robot", "spider", "--seconds", "-1"], "positive, finite"),
        (["render", "dir", "--robot", "spider", "--repetition", "-2"], "must not be negative"),
        (["run", "x.toml", "--out", "o", "--num-processes", "0"], "must be at least 1"),
        (["run", "x.toml", "--out", "o", "--stall-timeout", "-3"], "or 0 for none"),
        (["evolve", "run", "x.toml", "--out", "o", "--stall-timeout", "nan"], "or 0 for none"),
        (["run", "x.toml", "--out", "o", "--stall-timeout", "soon"], "not a number"),
    ],
)
def test_argument_mistakes_are_one_line_with_status_2(capsys, argv, message):
    assert message in _one_line_error(capsys, argv)


def test_evaluate_names_its_simulator_and_refuses_an_unknown_one(capsys):
    err = _one_line_error(capsys, ["evaluate", "spider", "--random", "1", "--impl", "mjx"])
    assert "impl must be one of 'auto', 'jax', 'warp', 'c'" in err
    argv = ["evaluate", "spider", "--random", "2", "--seconds", "0.5", "--json"]
    assert main([*argv, "--impl", "jax"]) == 0
    assert json.loads(capsys.readouterr().out)["impl"] == "jax"


def test_version_and_exit_statuses_in_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("lsevo ")
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "130 interrupted (Ctrl-C); rerun the same command to resume" in text
    assert "75 stalled: no CPU time used for --stall-timeout seconds" in text
    assert "3 a storage fault" in text and "2 a mistake" in text


def test_an_empty_or_odd_parameter_file_is_one_clean_line(tmp_path, capsys):
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    err = _one_line_error(capsys, ["evaluate", "spider", "--params", str(empty)])
    assert f"{empty}: holds no parameters" in err and "Warning" not in err
    for name, text in [("deep.json", "[" * 100_000), ("keys.json", '{"x": 1}')]:
        odd = tmp_path / name
        odd.write_text(text)
        assert f"cannot read parameters from {odd}" in _one_line_error(
            capsys, ["evaluate", "spider", "--params", str(odd)]
        )


def test_invalid_robot_json_names_the_file(tmp_path, capsys):
    robot = tmp_path / "robot.json"
    robot.write_text('{"name": "x", "body": ')
    assert f"{robot}: not valid JSON" in _one_line_error(capsys, ["show", str(robot)])
    robot.write_text('{"name": "x", "body": {"kind": "core", "children": [{"face": "up"}]}}')
    assert f"{robot}: " in _one_line_error(capsys, ["show", str(robot)])


def test_the_readme_documents_every_exit_status():
    from pathlib import Path

    from lsevo.cli import EXIT

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    section = readme.split("### Exit statuses")[1].split("\n## ")[0]
    rows = [line.split("|")[1].strip() for line in section.splitlines() if line.startswith("| ")]
    assert {int(row) for row in rows if row.isdigit()} == set(EXIT)


def test_report_into_a_file_is_a_usage_error(tmp_path, capsys):
    out, _ = _results_dir(tmp_path)
    target = tmp_path / "taken"
    target.write_text("mine")
    err = _one_line_error(capsys, ["report", str(out), "--out", str(target)])
    assert f"{target} is a file, not a report directory" in err and target.read_text() == "mine"
