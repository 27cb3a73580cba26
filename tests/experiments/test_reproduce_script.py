"""experiments/reproduce.sh: its walk over the chunks, with a stand-in `lsevo` on PATH that
logs each call and stalls (exit status 75) a given number of times."""

import os
import shutil
import stat
import subprocess
from pathlib import Path

from lsevo.runtime.stall import EXIT_STALLED
from tests import scripts

FAKE = """#!/usr/bin/env bash
echo "$*" >> "$LOG"
if [ "$1" = run ] && [ "$(grep -c '^run' "$LOG")" -le "$STALLS" ]; then exit 75; fi
"""


def _reproduce(tmp_path: Path, stalls: int, retries: int) -> tuple[int, list[str]]:
    """(exit status, the calls of lsevo) of reproduce.sh over one chunk, in a copy of the
    tree that holds only the script (its chunks' directories are made there)."""
    (tmp_path / "experiments").mkdir()
    shutil.copy(scripts.EXPERIMENTS / "reproduce.sh", tmp_path / "experiments")
    fake = tmp_path / "bin" / "lsevo"
    fake.parent.mkdir()
    fake.write_text(FAKE)
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    log = tmp_path / "calls.log"
    env = {
        **os.environ,
        "PATH": f"{fake.parent}{os.pathsep}{os.environ['PATH']}",
        "LOG": str(log),
        "STALLS": str(stalls),
        "RETRIES": str(retries),
        "REPS": "5",
        "CHUNKS": "snake,spider",
    }
    done = subprocess.run(
        ["bash", str(tmp_path / "experiments" / "reproduce.sh"), "paper"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    return done.returncode, log.read_text().splitlines()


RUN = (
    "run experiments/paper.toml --out docs/reproduction/paper/r5-snake-spider "
    "--robots snake,spider --repetitions 5"
)


def test_a_stalled_chunk_is_resumed_then_sealed(tmp_path):
    status, calls = _reproduce(tmp_path, stalls=2, retries=5)
    assert status == 0
    assert calls == [RUN] * 3 + ["seal --archive docs/reproduction/paper/r5-snake-spider"]


def test_a_chunk_that_keeps_stalling_stops_the_walk_after_its_retries(tmp_path):
    status, calls = _reproduce(tmp_path, stalls=9, retries=2)
    assert status == EXIT_STALLED
    assert calls == [RUN] * 3  # the first call and two retries, no seal
