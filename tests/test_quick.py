"""The README's main job end to end: the quick experiment, then its report."""

import json
import subprocess
import sys
from pathlib import Path

QUICK = Path(__file__).parent.parent / "experiments" / "quick.toml"


def test_quick_experiment_and_its_report(tmp_path):
    out = tmp_path / "quick"
    run = subprocess.run(
        [sys.executable, "-m", "lsevo.cli", "run", str(QUICK), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert run.returncode == 0, run.stderr
    assert "6/6 runs finished, 240 evaluations" in run.stdout
    report = subprocess.run(
        [sys.executable, "-m", "lsevo.cli", "report", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert report.returncode == 0, report.stderr
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["progress"]["status"] == "complete"
    assert set(summary["learners"]) == {"bo", "nipes", "revde"}
    for learner in summary["learners"].values():
        assert 0 < learner["MBF"] < 50 and 1 <= learner["AES"] <= 40
    assert summary["tests"]["MBF"]["test"] in ("f_oneway", "kruskal")
    for figure in summary["figures"].values():
        assert (out / "report" / figure).stat().st_size > 20_000
