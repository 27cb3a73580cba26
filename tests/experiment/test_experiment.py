"""The results directory's safety: verified resume and repair, the lock, exit statuses of an
interrupted run and of storage faults. A deterministic stand-in for the engine keeps these fast
(no MJX); tests/engine/test_engine.py runs the real one."""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import types

import numpy as np
import pandas as pd
import pytest

from lsevo import cli
from lsevo.engine import Engine, Evaluations
from lsevo.experiment import config
from lsevo.experiment import runner as experiment
from lsevo.store import checkpoint, directory, files, results

TOML = """
[experiment]
learners = ["revde"]
robots = ["spider", "gecko"]
repetitions = 2
budget = 40
trial_seconds = 1.0
seed = 3
"""
PER_TICK = 16  # evaluations a run makes per tick


class FakeEngine:
    """Engine's interface, with results a function of (run, evaluation) alone."""

    interrupt_at: int | None = None  # tick at which to deliver SIGINT (twice: `interrupts`)
    interrupts = 1
    simulator = types.SimpleNamespace(on_host_cpu=True)  # watched for stalls

    def __init__(self, plan):
        self.plan = plan
        self.runs = [plan.run_id(run) for run in plan.runs]
        self.max_ticks = -(-plan.budget // PER_TICK) + 1
        self.ticks_run = 0

    def init(self):
        return [np.zeros(len(self.runs), np.int64)]

    def place(self, states):
        return states

    def evaluations(self, states):
        return int(np.asarray(states[0]).sum())

    def finished(self, states):
        return int((np.asarray(states[0]) >= self.plan.budget).sum())

    def tick(self, states, tick, phases=None):
        if tick == self.interrupt_at:
            for _ in range(self.interrupts):
                signal.raise_signal(signal.SIGINT)
        done = np.asarray(states[0])
        run, index = [], []
        for i in range(len(self.runs)):
            for evaluation in range(done[i], min(done[i] + PER_TICK, self.plan.budget)):
                run.append(i)
                index.append(evaluation)
        run, index = np.array(run, np.int64), np.array(index, np.int64)
        fitness = run + index / 10
        params = [np.array([e, i], np.float64) for i, e in zip(run, index, strict=True)]
        self.ticks_run += 1
        step = np.minimum(done + PER_TICK, self.plan.budget)
        return [step], Evaluations(run, index, fitness, params), (len(run),)

    rows = Engine.rows


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(experiment, "Engine", FakeEngine)
    monkeypatch.setattr(FakeEngine, "interrupt_at", None)
    monkeypatch.setattr(FakeEngine, "interrupts", 1)
    return FakeEngine


@pytest.fixture
def toml(tmp_path):
    path = tmp_path / "exp.toml"
    path.write_text(TOML)
    return path


def _rows(out):
    frame, _ = results.load(out)
    frame["params"] = frame["params"].map(tuple)
    return frame


@pytest.fixture
def whole(fake, toml, tmp_path):
    out = tmp_path / "whole"
    done = experiment.run(config.load(toml), out, show_progress=False)
    assert done.finished_runs == done.total_runs == 4 and done.evaluations == 160
    return out


def test_a_truncated_part_is_reported_set_aside_and_recomputed(fake, toml, whole, tmp_path, capsys):
    out = tmp_path / "damaged"
    experiment.run(config.load(toml), out, show_progress=False)
    part = out / "evaluations" / "tick-000001.parquet"
    data = part.read_bytes()
    part.write_bytes(data[: len(data) // 2])
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"{part}: not a readable Parquet file" in err and "recomputing from tick 0" in err
    assert (out / "evaluations" / "_damaged-tick-000001.parquet").read_bytes() == data[
        : len(data) // 2
    ]
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0  # sound: no repair
    assert "damaged" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "harm, message",
    [
        (lambda out: (out / "evaluations" / "tick-000000.parquet").unlink(), "missing"),
        (lambda out: (out / checkpoint.CHECKPOINT).write_text("{"), "unreadable checkpoint"),
        (lambda out: next(out.glob("state-*.npz")).write_bytes(b"x"), "unreadable learner state"),
        (
            lambda out: results.write_evaluations(
                out,
                pd.read_parquet(out / "evaluations" / "tick-000000.parquet").iloc[:3],
                "tick-000000",
            ),
            "holds 3 rows, the checkpoint counts 64",
        ),
    ],
)
def test_every_kind_of_damage_is_named_and_repaired(
    fake, toml, whole, tmp_path, capsys, harm, message
):
    out = tmp_path / "damaged"
    experiment.run(config.load(toml), out, show_progress=False)
    harm(out)
    done = experiment.run(config.load(toml), out, show_progress=False)
    assert message in capsys.readouterr().err
    assert done.finished_runs == 4 and done.evaluations == 160
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))


def test_a_second_writer_is_refused_naming_the_holder(fake, toml, tmp_path, capsys):
    out = tmp_path / "busy"
    with directory.locked(out):
        assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"pid {os.getpid()} on " in err[0] and "in use by" in err[0]
    assert not (out / results.MANIFEST).exists()  # refused before writing anything
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0  # released


def test_a_killed_holder_leaves_no_stuck_lock(tmp_path):
    out = tmp_path / "killed"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path\n"
            "from lsevo.store.directory import locked\n"
            "with locked(Path(sys.argv[1])):\n print('held', flush=True); time.sleep(600)",
            str(out),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline() == "held\n"
    busy = pytest.raises(experiment.ExperimentError, match=f"in use by pid {holder.pid} ")
    with busy, directory.locked(out):
        pass
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    with directory.locked(out):  # free again, the stale holder's note notwithstanding
        assert (out / directory.LOCK).read_text().startswith(f"pid {os.getpid()} ")


def test_an_interrupted_run_exits_130_and_resumes_to_the_same_rows(
    fake, toml, whole, tmp_path, capsys
):
    out = tmp_path / "stopped"
    fake.interrupt_at = 1
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == cli.EXIT_INTERRUPTED
    assert "interrupted; rerun the same command to resume" in capsys.readouterr().out
    assert json.loads((out / checkpoint.CHECKPOINT).read_text())["tick"] == 1
    fake.interrupt_at = None
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))


def test_a_second_ctrl_c_stops_at_once_in_one_line(fake, toml, whole, tmp_path, capsys):
    out = tmp_path / "aborted"
    fake.interrupt_at, fake.interrupts = 1, 2  # e.g. while the tick compiles
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == cli.EXIT_INTERRUPTED
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == (
        "lsevo run: interrupted; what was written is kept, rerun to resume"
    )
    fake.interrupt_at = None
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))


WEDGED = textwrap.dedent(
    """
    import sys, threading
    from lsevo import cli
    from lsevo.experiment import runner
    from tests.experiment.test_experiment import FakeEngine

    class Wedged(FakeEngine):
        def tick(self, states, tick, phases=None):
            if tick == 2:  # a computation that never ends, every thread asleep
                threading.Event().wait()
            return super().tick(states, tick, phases)

    runner.Engine = Wedged
    sys.exit(cli.main(sys.argv[1:]))
    """
)


def test_a_stalled_tick_exits_75_in_one_line_and_resumes_to_the_same_rows(
    fake, toml, whole, tmp_path, capsys
):
    out = tmp_path / "stalled"
    command = ["run", str(toml), "--out", str(out), "--quiet", "--stall-timeout", "1"]
    wedged = subprocess.run(
        [sys.executable, "-c", WEDGED, *command], capture_output=True, text=True, timeout=120
    )
    assert wedged.returncode == cli.EXIT_STALLED == 75
    last = wedged.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{out}: tick 2 stalled: the process used no CPU time for ")
    assert last.endswith("rerun the same command to resume from the checkpoint of tick 1")
    assert "in tick" in wedged.stderr  # every thread's stack, the wedged one's included
    assert json.loads((out / checkpoint.CHECKPOINT).read_text())["tick"] == 1
    assert cli.main(command) == 0
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))


def _failing_writes(monkeypatch, after: int, error: int):
    """files.atomic_write fails (half a file written, then `error`) from its `after`-th call."""
    real, calls = files.atomic_write, [0]

    def write(path, content):
        calls[0] += 1
        if calls[0] <= after:
            return real(path, content)

        def half(file):
            file.write(b"PAR1")
            raise OSError(error, os.strerror(error))  # as write() raises it: no file name

        return real(path, half)

    monkeypatch.setattr(files, "atomic_write", write)


@pytest.mark.parametrize("error", [errno.ENOSPC, errno.EROFS])
@pytest.mark.parametrize("after", [0, 5])
def test_a_full_or_read_only_disk_is_one_line_and_leaves_a_consistent_directory(
    fake, toml, whole, tmp_path, capsys, monkeypatch, error, after
):
    out = tmp_path / "full"
    _failing_writes(monkeypatch, after, error)
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == cli.EXIT_STORAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rerun to resume" in err[0]
    assert f"{out}{os.sep}" in err[0] and f": {os.strerror(error)};" in err[0]  # names the file
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]  # no temporary left
    if (out / checkpoint.CHECKPOINT).exists():  # what is there is what the checkpoint counts
        check = json.loads((out / checkpoint.CHECKPOINT).read_text())
        assert sorted(p.name for p in results.parts(out))[: len(check["parts"])] == check["parts"]
        assert (
            checkpoint.verify(out, check, results.experiment(results.read_manifest(out)))[1] == []
        )
    monkeypatch.undo()
    monkeypatch.setattr(experiment, "Engine", FakeEngine)
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    assert "damaged" not in capsys.readouterr().err
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))


def test_an_out_that_is_a_file_is_a_usage_error(fake, toml, tmp_path, capsys):
    out = tmp_path / "file"
    out.write_text("mine")
    assert cli.main(["run", str(toml), "--out", str(out)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"lsevo run: error: {out} is a file, not a results directory; use another --out"]
    assert out.read_text() == "mine"


def test_progress_says_it_compiles_before_the_first_tick(fake, toml, tmp_path, capsys):
    cli.main(["run", str(toml), "--out", str(tmp_path / "loud")])
    err = capsys.readouterr().err.splitlines()
    assert "tick 0: compiling" in err[0] and "runs 1/4" not in err[0]
    assert sum("evals " in line for line in err) == 3  # then one line per tick


def test_git_commit_of_a_clone_the_run_started_in(tmp_path):
    clone = tmp_path / "clone"
    (clone / "lsevo" / "experiment").mkdir(parents=True)
    (clone / "lsevo" / "experiment" / "runner.py").write_text("")
    git = ["git", "-C", str(clone), "-c", "user.email=a@b", "-c", "user.name=a"]
    subprocess.run([*git[:3], "init", "-q"], check=True)
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-qm", "x"], check=True)
    head = subprocess.run([*git[:3], "rev-parse", "HEAD"], capture_output=True, text=True)
    installed = tmp_path / "site-packages" / "lsevo"
    installed.mkdir(parents=True)
    assert experiment._git_commit(installed, clone / "lsevo") == head.stdout.strip()
    assert experiment._git_commit(installed, tmp_path / "site-packages") is None


def test_the_real_engine_repairs_a_truncated_part_to_the_uninterrupted_rows(tmp_path):
    tiny = tmp_path / "tiny.toml"
    tiny.write_text(TOML.replace("repetitions = 2", "repetitions = 1").replace("1.0", "0.25"))
    whole, damaged = tmp_path / "whole", tmp_path / "damaged"

    def lsevo_run(out):
        command = [sys.executable, "-m", "lsevo.cli", "run", str(tiny), "--out", str(out)]
        return subprocess.run([*command, "--quiet"], capture_output=True, text=True, timeout=900)

    assert lsevo_run(whole).returncode == 0
    shutil.copytree(whole, damaged)
    part = sorted((damaged / results.EVALUATIONS).glob("tick-*.parquet"))[1]
    part.write_bytes(part.read_bytes()[:100])
    repaired = lsevo_run(damaged)
    assert repaired.returncode == 0 and f"{part}: not a readable Parquet file" in repaired.stderr
    pd.testing.assert_frame_equal(_rows(damaged), _rows(whole))


def test_a_refused_directory_is_left_as_it_was(fake, toml, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    assert cli.main(["run", str(toml), "--out", str(mine)]) == cli.EXIT_USAGE
    assert "is not empty and has no manifest.json" in capsys.readouterr().err
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]  # no lock file left in it


def _state(out):
    check = json.loads((out / checkpoint.CHECKPOINT).read_text())
    with np.load(out / check["state"]) as saved:
        return check, {name: saved[name] for name in saved.files}


def test_seal_keeps_the_rows_and_the_state_and_a_sealed_run_resumes_to_the_same_rows(
    fake, toml, whole, tmp_path, capsys
):
    out = tmp_path / "stopped"
    fake.interrupt_at = 1
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == cli.EXIT_INTERRUPTED
    fake.interrupt_at = None
    before, (check, state) = _rows(out), _state(out)
    assert len(check["parts"]) == 2
    assert cli.main(["seal", str(out)]) == 0
    assert "2 parts -> 1" in capsys.readouterr().out
    assert [p.name for p in results.parts(out)] == [checkpoint.SEALED]
    pd.testing.assert_frame_equal(_rows(out), before)
    sealed_check, sealed_state = _state(out)
    assert sealed_check["tick"] == check["tick"] and sealed_check["rows"] == {
        checkpoint.SEALED: len(before)
    }
    assert state.keys() == sealed_state.keys()
    assert all(np.array_equal(state[k], sealed_state[k]) for k in state)
    assert cli.main(["seal", str(out)]) == 0 and "sealed already" in capsys.readouterr().out
    assert cli.main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))
    assert checkpoint.SEALED in json.loads((out / checkpoint.CHECKPOINT).read_text())["parts"]
    # sealed again after the resume: the old sealed part and the new ones become one
    assert cli.main(["seal", str(out)]) == 0
    assert [p.name for p in results.parts(out)] == [checkpoint.SEALED]
    pd.testing.assert_frame_equal(_rows(out), _rows(whole))


def test_seal_refuses_a_damaged_directory_and_what_is_no_results_directory(
    fake, toml, whole, tmp_path, capsys
):
    part = results.parts(whole)[0]
    part.write_bytes(part.read_bytes()[:40])
    kept = sorted(p.name for p in results.parts(whole))
    assert cli.main(["seal", str(whole)]) == cli.EXIT_USAGE
    error = capsys.readouterr().err
    assert part.name in error and "rerun its `lsevo run` to repair it" in error
    assert sorted(p.name for p in results.parts(whole)) == kept
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["seal", str(empty)]) == cli.EXIT_USAGE
    assert "not a results directory" in capsys.readouterr().err
