"""experiments/table2.py: the verdicts on the paper's findings from hand-made report summaries,
and the side-by-side table's cells."""

import json
from pathlib import Path

import pytest

from tests import scripts

SCRIPT = Path(__file__).parents[2] / "experiments" / "table2.py"


@pytest.fixture(scope="module")
def script():
    return scripts.load(SCRIPT)


def _test(p, significant, posthoc=()):
    pairs = [
        {"first": a, "second": b, "p_value": q / 3, "p_adjusted": q, "significant": q < 0.05}
        for a, b, q in posthoc
    ]
    return {"p_value": p, "significant": significant, "posthoc": pairs}


def _summary(values, tests):
    """A report summary: per learner a value of every measure (its std half of it)."""
    learners = {}
    for learner, value in values.items():
        row = {m: value for m in ("MBF", "AES", "ROB_MBF", "ROB_AES", "CON_MBF", "CON_AES")}
        learners[learner] = row | {f"{m}_std": value / 2 for m in ("MBF", "AES", "CON_MBF")}
    return {
        "experiment": {"robots": ["snake", "spider"], "repetitions": 5, "preset": "paper"},
        "learners": learners,
        "tests": tests,
        "curves": {"robots": {"snake": _robot("nipes"), "spider": _robot(None)}},
        "landscape": _landscape(),
        "champions": {
            "top_speed": {"overall": [{"robot": "snake", "fitness": 9.5}]},
            "mbf": {"overall": [{"robot": "spider", "MBF": 4.25}]},
        },
    }


def _robot(winner, above=None):
    """A report's curves entry for one robot: `winner` above both others, or `above` given."""
    if above is None:
        above = {x: [] for x in ("bo", "nipes", "revde")}
        if winner:
            above[winner] = [x for x in above if x != winner]
    return {"winner": winner, "above": above}


def _rho(statistic, p=0.01):
    return {"test": "spearmanr", "statistic": statistic, "p_value": p}


def _landscape(alike=(0.2, 0.9, 0.3), spans=(1.0, 3.0, 2.0), joints=(0.1, 0.6, -0.2)):
    """A report's landscape readings: likeness of (BO/NIPES, BO/RevDE, NIPES/RevDE), each
    learner's span and MBF ~ joints correlation (BO, NIPES, RevDE)."""
    pairs = ("bo/nipes", "bo/revde", "nipes/revde")
    learners = {
        x: {"span": span, "traits": {"joints": _rho(rho), "symmetry": _rho(0.0)}}
        for x, span, rho in zip(("bo", "nipes", "revde"), spans, joints, strict=True)
    }
    return {
        "traits": ["joints", "symmetry"],
        "learners": learners,
        "likeness": {pair: _rho(rho) for pair, rho in zip(pairs, alike, strict=True)},
    }


NIPES_HIGH = {"bo": 1.0, "nipes": 3.0, "revde": 2.0}


def test_a_difference_holds_only_with_both_post_hoc_pairs_significant_the_right_way(script):
    finding = script.Finding("NIPES's AES higher", "AES", differs=True, higher=True)
    both = _test(0.0004, True, [("bo", "nipes", 0.002), ("nipes", "revde", 0.03)])
    assert script.verdict(_summary(NIPES_HIGH, {"AES": both}), finding) == (
        "holds (p < 0.001; vs BO: higher, p = 0.002 (corrected); "
        "vs RevDE: higher, p = 0.030 (corrected))"
    )
    one = _test(0.01, True, [("bo", "nipes", 0.002), ("nipes", "revde", 0.2)])
    assert script.verdict(_summary(NIPES_HIGH, {"AES": one}), finding).startswith(
        "does not hold (p = 0.010; vs BO: higher"
    )
    lower = script.Finding("NIPES's AES lower", "AES", differs=True, higher=False)
    assert script.verdict(_summary(NIPES_HIGH, {"AES": both}), lower).startswith("does not hold")
    flat = _test(0.3, False)
    assert script.verdict(_summary(NIPES_HIGH, {"AES": flat}), finding) == (
        "does not hold (p = 0.300, not significant)"
    )


def test_no_difference_holds_where_the_test_finds_none(script):
    finding = script.FINDINGS[0]
    assert finding.measure == "MBF" and not finding.differs
    assert script.verdict(_summary(NIPES_HIGH, {"MBF": _test(0.48, False)}), finding) == (
        "holds (p = 0.480)"
    )
    assert script.verdict(_summary(NIPES_HIGH, {"MBF": _test(0.01, True)}), finding) == (
        "does not hold (p = 0.010; no post-hoc comparison)"
    )
    pairs = [("bo", "nipes", 0.6), ("nipes", "revde", 0.054)]
    assert script.verdict(_summary(NIPES_HIGH, {"MBF": _test(0.046, True, pairs)}), finding) == (
        "does not hold (p = 0.046; no pair apart after correction; the closest NIPES vs RevDE, "
        "p = 0.054)"
    )
    pairs = [("bo", "nipes", 0.6), ("nipes", "revde", 0.01)]
    assert script.verdict(_summary(NIPES_HIGH, {"MBF": _test(0.02, True, pairs)}), finding) == (
        "does not hold (p = 0.020; apart after correction: NIPES vs RevDE, p = 0.010)"
    )


def test_the_table_puts_the_paper_beside_each_report(script, tmp_path, capsys):
    tests = {m: _test(0.5, False) for m in script.MEASURES}
    report = tmp_path / "report"
    report.mkdir()
    (report / "summary.json").write_text(json.dumps(_summary(NIPES_HIGH, tests)))
    out = tmp_path / "table2.md"
    script.main([str(report), "--out", str(out)])
    text = out.read_text()
    assert "| MBF | NIPES | 4.40 ± 1.00 | 3.00 ± 1.50 |" in text
    assert "| ROB-AES | NIPES | 456 | 3 |" in text  # no std for a variance
    assert "| | p | 0.48 | 0.500 |" in text
    assert "(paper: 2 robots x 5 repetitions)" in text
    assert text.count("| does not hold") == 4 and "| holds (p = 0.500) |" in text
    assert "| the same as the paper's | of 2 named | 2 |" in text
    assert "| Fastest by top speed | snake 17.76, insect 14.71, spider 14.33 | snake 9.50 |" in text
    assert "| Fastest by MBF | snake 6.07, pentapod 5.93, spider 5.86 | spider 4.25 |" in text
    with pytest.raises(SystemExit):
        script.main([str(tmp_path), "--out", str(out)])  # a folder with no summary.json
    assert "summary.json: not a report's summary" in capsys.readouterr().err


def test_a_robots_curves_read_in_the_papers_words(script):
    assert script.paper_reading("penguin") == "NIPES above both others"
    assert script.paper_reading("turtle") == "BO above both others"
    assert script.paper_reading("gecko") == "no difference"
    assert script.paper_reading("blokky") == "not named"
    summary = _summary(NIPES_HIGH, {})
    assert script.reading(summary, "snake") == "NIPES above both others"
    assert script.reading(summary, "spider") == "no difference"
    assert script.reading(summary, "gecko") == "-"  # not in the report
    summary["curves"]["robots"]["spider"] = _robot(
        None, {"bo": ["nipes"], "nipes": [], "revde": []}
    )
    assert script.reading(summary, "spider") == "apart, none above both others"


def test_the_curve_table_counts_the_robots_read_as_the_paper_does(script):
    lines = script.curve_lines({"paper": _summary(NIPES_HIGH, {})})
    assert "| snake | NIPES above both others | NIPES above both others |" in lines
    assert "| spider | no difference | no difference |" in lines
    assert lines[-1] == "| the same as the paper's | of 2 named | 2 |"


def test_the_landscape_claims_hold_only_as_the_paper_states_them(script):
    claims = dict(script.landscape_claims({"landscape": _landscape()}))
    assert [verdict.split(" (")[0] for verdict in claims.values()] == ["holds"] * 3
    assert "BO and RevDE ρ = 0.90 (p = 0.010)" in claims[next(iter(claims))]
    unlike = _landscape(alike=(0.95, 0.9, 0.3), spans=(1.0, 3.0, 4.0), joints=(0.1, -0.1, -0.2))
    verdicts = [
        v.split(" (")[0] for v in dict(script.landscape_claims({"landscape": unlike})).values()
    ]
    assert verdicts == ["does not hold"] * 3
    assert script.landscape_claims({"landscape": {}}) == []  # a report with no reading
    faint = _landscape()
    faint["learners"]["nipes"]["traits"]["joints"]["p_value"] = 0.9  # the most, but by chance
    verdicts = [
        v.split(" (")[0] for v in dict(script.landscape_claims({"landscape": faint})).values()
    ]
    assert verdicts == ["holds", "holds", "does not hold"]
