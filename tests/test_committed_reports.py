"""Every report committed under docs/ is what lsevo writes today from the results it names.

The reports are generated files: this checks that regenerating one from the committed results
directories (its summary.json names them) gives its text back byte for byte, so a change to the
analysis or its wording cannot leave a committed report behind it. The figures are images, drawn
by whichever matplotlib and renderer are installed, so only the text files are compared:
report.md and index.html byte for byte (their numbers are rounded), summary.json value for value
with its unrounded floats to 1e-9 relative (another numpy or scipy may differ in the last bits).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from lsevo.analysis import report
from lsevo.evolution import report as evolution_report
from lsevo.store import results

ROOT = Path(__file__).resolve().parent.parent
STUDY = sorted(ROOT.glob("docs/reproduction/*/report-*"))
EVOLUTION = sorted(ROOT.glob("docs/evolution/report"))


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def _approx(value):
    """`value` with every float (NaN included) compared to 1e-9 relative."""
    if isinstance(value, dict):
        return {key: _approx(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_approx(item) for item in value]
    if isinstance(value, float):
        return pytest.approx(value, rel=1e-9, nan_ok=True)
    return value


def _same_texts(committed: Path, written: Path) -> None:
    behind = (
        f"{committed.relative_to(ROOT)}/%s is not what lsevo writes from its results today; "
        "regenerate it with the command in its docs page"
    )
    for name in ("report.md", "index.html"):
        assert (written / name).read_bytes() == (committed / name).read_bytes(), behind % name
    assert _summary(written) == _approx(_summary(committed)), behind % "summary.json"


@pytest.fixture
def at_root(monkeypatch):
    """Sources are named relative to the repository root, as the reports were written."""
    monkeypatch.chdir(ROOT)


def test_there_are_reports_to_check():
    assert len(STUDY) >= 4 and EVOLUTION, "the committed reports moved: update this test"


@pytest.mark.parametrize("committed", STUDY, ids=lambda p: str(p.relative_to(ROOT / "docs")))
def test_a_study_report_regenerates_from_its_chunks(committed, at_root, tmp_path):
    sources = _summary(committed)["sources"]
    assert sources and all(os.path.isdir(source) for source in sources)
    frame, manifest = results.load(sources)
    axes = _summary(committed)["landscape"]["traits"]
    report.write(frame, manifest, tmp_path, axes, sources)
    _same_texts(committed, tmp_path)


@pytest.mark.parametrize("committed", EVOLUTION, ids=lambda p: str(p.relative_to(ROOT / "docs")))
def test_the_evolution_report_regenerates_from_its_runs(committed, at_root, tmp_path):
    runs = [run["directory"] for run in _summary(committed)["runs"]]
    assert runs and all(os.path.isdir(run) for run in runs)
    evolution_report.write(runs, tmp_path)
    _same_texts(committed, tmp_path)
