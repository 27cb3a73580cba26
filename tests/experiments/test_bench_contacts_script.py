"""experiments/bench_contacts.py on tiny settings: its variants, its check and its table."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).parents[2] / "experiments" / "bench_contacts.py"


def test_the_variants_run_and_the_lean_model_is_checked_bitwise(tmp_path):
    out = tmp_path / "bench.json"
    argv = ["--robots", "snake,gecko", "--seconds", "0.25", "--trials", "2", "--rounds", "1"]
    run = subprocess.run(
        [sys.executable, str(SCRIPT), *argv, "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    rows = json.loads(out.read_text())["robots"]
    assert set(rows) == {"snake", "gecko"}
    for row in rows.values():
        assert set(row) == {"spheres", "boxes", "boxes, lean"} and min(row.values()) > 0
    assert "| mean over 2 robots |" in run.stdout
