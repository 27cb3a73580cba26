"""lsevo.store.directory, the resumable-directory protocol: the manifest opened or checked,
commit records written and read back, the parts they name checked, damage set aside. The lock
and each runner's use of the protocol are tested with the runners (test_experiment.py,
test_evolve.py, test_ppo.py)."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from lsevo.store import directory, files, results
from lsevo.store.files import ExperimentError
from tests.store.test_store import SECTION, rows

ROOT = Path(__file__).parents[2]
CONFIG = {"experiment": SECTION}


def opened(out, config=CONFIG):
    """open_manifest of `config` holding DIR's lock, writing {"config": CONFIG} if DIR is new."""
    with directory.locked(out):
        return directory.open_manifest(
            out, config, lambda: {"config": CONFIG}, results.write_manifest
        )


def test_a_new_directory_gets_its_manifest_and_an_existing_one_must_hold_the_config(tmp_path):
    out = tmp_path / "out"
    assert opened(out) == {"config": CONFIG}
    assert json.loads((out / results.MANIFEST).read_text()) == {"config": CONFIG}
    assert opened(out)["config"] == CONFIG  # resumed: the stored manifest, upgraded
    other = {"experiment": SECTION | {"seed": 1, "budget": 8}}
    with pytest.raises(ExperimentError, match=r"differs in experiment.budget, experiment.seed"):
        opened(out, other)
    (out / results.MANIFEST).write_text("{")
    with pytest.raises(ExperimentError, match="manifest.json is unreadable"):
        opened(out)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(ExperimentError, match="is not empty and has no manifest.json"):
        opened(tmp_path / "full")
    (tmp_path / "file").write_text("")
    with pytest.raises(ExperimentError, match="is a file, not a results directory"):
        directory.open_manifest(tmp_path / "file", CONFIG, dict, results.write_manifest)


def test_a_commit_record_reads_back_and_damage_names_its_file(tmp_path):
    path = tmp_path / "unit.json"
    directory.commit(path, {"covers": ["a.parquet"]})
    assert directory.read_record(path, "record") == {"covers": ["a.parquet"]}
    with pytest.raises(ValueError, match="Out of range float values"):
        directory.commit(path, {"covers": float("nan")})  # no NaN: every reader parses it
    for text, reason in (("{", "Expecting"), ("[]", "list, not a JSON object")):
        path.write_text(text)
        with pytest.raises(directory.Damage, match=f"unit.json: unreadable record .*{reason}"):
            directory.read_record(path, "record")
    with pytest.raises(directory.Damage) as missing:
        directory.read_record(tmp_path / "none.json", "record")
    assert missing.value.path == tmp_path / "none.json"


def test_a_named_part_must_be_readable_fit_and_hold_its_rows(tmp_path, capsys):
    part = results.write_evaluations(tmp_path, rows(range(3)), "tick-000000")
    assert directory.check_part(part, SECTION, 3, "the checkpoint") == (3, [])
    assert directory.check_part(part, SECTION, None, "the checkpoint") == (3, [])
    count, problems = directory.check_part(part, SECTION, 4, "the budget")
    assert count == 3 and [str(p) for p in problems] == [
        f"{part}: holds 3 rows, the budget counts 4"
    ]
    count, problems = directory.check_part(part, SECTION | {"robots": ["gecko"]}, 3, "")
    assert count is None and "robot(s) ['spider'] not in the manifest's ['gecko']" in str(
        problems[0]
    )
    missing = tmp_path / "evaluations" / "tick-000001.parquet"
    count, problems = directory.check_part(missing, SECTION, 3, "")
    assert count is None and problems[0].path == missing and str(problems[0]).endswith("missing")
    directory.set_aside(tmp_path, [*problems, directory.Damage(part, f"{part}: bad")], "again")
    err = capsys.readouterr().err
    assert f"{part}: bad" in err and f"{missing}: missing" in err and err.endswith("again\n")
    assert [p.name for p in (tmp_path / "evaluations").iterdir()] == [
        "_damaged-tick-000000.parquet"
    ]
    assert results.parts(tmp_path) == []  # readers skip what is set aside


KILLED_MID_WRITE = """
import os, signal, sys
from pathlib import Path
from lsevo.store import files

def write(file):
    file.write(b"half a file")
    file.flush()
    os.kill(os.getpid(), signal.SIGKILL)

files.atomic_write(Path(sys.argv[1]), write)
"""


def test_taking_the_lock_deletes_what_a_write_killed_midway_left(tmp_path):
    out = tmp_path / "out"
    opened(out)
    for target in (out / "state-000003.npz", out / results.EVALUATIONS / "tick-000003.parquet"):
        target.parent.mkdir(exist_ok=True)
        killed = subprocess.run([sys.executable, "-c", KILLED_MID_WRITE, str(target)], cwd=ROOT)
        assert killed.returncode == -signal.SIGKILL and not target.exists()
        assert len(files.stray_temporaries(target.parent)) == 1
    own = [out / ".notes.tmp", out / "draft.tmp"]  # not atomic_write's: left be
    for path in own:
        path.write_text("mine")
    with directory.locked(out):
        assert files.stray_temporaries(out) == []
        assert files.stray_temporaries(out / results.EVALUATIONS) == []
    assert all(path.read_text() == "mine" for path in own)
    other = tmp_path / "not-results"  # no manifest: passed by mistake, its files left be
    other.mkdir()
    stray = other / f".{'a' * 4}.{'0' * 32}.tmp"
    stray.write_text("")
    assert files.stray_temporaries(other) == [stray]
    with directory.locked(other):
        assert stray.exists()
