"""Tests of `lsevo report`: its numbers against lsevo.analysis.measures and lsevo.analysis.stats,
its figures, partial and merged experiments, and clear errors (exit 2) for results it cannot use."""

import json

import numpy as np
import pandas as pd
import pytest

from lsevo.analysis import measures, stats
from lsevo.analysis.plots import learner_label
from lsevo.cli import main
from lsevo.store import results
from tests.store.test_results import (
    BUDGET,
    LEARNERS,
    ROBOTS,
    evaluations,
    manifest,
    write_experiment,
)

PARTIAL = ("revde", "snake", 2)  # the run that is still going: 7 of BUDGET evaluations
DONE = 7


def of_run(frame: pd.DataFrame, run: tuple) -> np.ndarray:
    """Which rows of `frame` belong to `run`, a (learner, robot, repetition)."""
    return pd.MultiIndex.from_frame(frame[measures.RUN]).isin([run])


def with_partial_run(frame: pd.DataFrame) -> pd.DataFrame:
    """`frame` with the PARTIAL run cut after DONE evaluations."""
    return frame[~of_run(frame, PARTIAL) | (frame["evaluation"] < DONE)]


def report(argv, capsys) -> None:
    """Run `lsevo report` and check that it succeeds."""
    assert main(["report", *map(str, argv)]) == 0, capsys.readouterr().err


def read(out):
    """report.md, index.html and summary.json of a report folder."""
    return (
        (out / "report.md").read_text(),
        (out / "index.html").read_text(),
        json.loads((out / "summary.json").read_text()),
    )


@pytest.fixture(scope="module")
def running(tmp_path_factory):
    """A running experiment split over two directories (two robots each) and its report."""
    root = tmp_path_factory.mktemp("running")
    frame = with_partial_run(evaluations())
    for name, robots in {"a": ROBOTS[:2], "b": ROBOTS[2:]}.items():
        share = frame[frame["robot"].isin(robots)]
        write_experiment(root / name, share, manifest(robots=robots))
    assert main(["report", str(root / "a"), str(root / "b"), "--out", str(root / "report")]) == 0
    loaded, _ = results.load([root / "a", root / "b"])
    return root / "report", loaded


def test_summary_holds_the_measures(running):
    out, frame = running
    _, _, summary = read(out)
    expected = measures.learner_measures(measures.robot_measures(frame, BUDGET))
    assert list(summary["learners"]) == list(LEARNERS)
    for learner, numbers in summary["learners"].items():
        row = expected.loc[learner]
        assert numbers == pytest.approx(
            {
                "MBF": row["mbf"],
                "MBF_std": row["mbf_std"],
                "AES": row["aes"],
                "AES_std": row["aes_std"],
                "ROB_MBF": row["rob_mbf"],
                "ROB_AES": row["rob_aes"],
                "CON_MBF": row["con_mbf"],
                "CON_MBF_std": row["con_mbf_std"],
                "CON_AES": row["con_aes"],
                "CON_AES_std": row["con_aes_std"],
                "robots": 4,
                "runs": 11 if learner == PARTIAL[0] else 12,
                "partial_runs": 1 if learner == PARTIAL[0] else 0,
            }
        )


def test_summary_holds_the_tests(running):
    out, frame = running
    markdown, _, summary = read(out)
    robots = measures.robot_measures(frame, BUDGET)
    comparisons = stats.compare_learners(robots, name=learner_label)  # the report's words
    assert list(summary["tests"]) == ["MBF", "AES", "ROB_MBF", "ROB_AES", "CON_MBF", "CON_AES"]
    for measure, comparison in comparisons.items():
        test = summary["tests"][measure.replace("-", "_")]
        assert test["test"] == comparison.test.name
        assert test["statistic"] == pytest.approx(comparison.test.statistic)
        assert test["p_value"] == pytest.approx(comparison.test.p_value)
        assert test["reason"] == comparison.reason
        assert [(t["first"], t["second"], t["p_adjusted"]) for t in test["posthoc"]] == [
            (pair.first, pair.second, pytest.approx(pair.p_adjusted)) for pair in comparison.posthoc
        ]
        assert f"Choice: {comparison.reason}." in markdown  # each choice is in the report
    assert summary["tests"]["MBF"]["posthoc"]  # the learners' speeds differ: post hoc tests
    assert "Post hoc: pairwise Student t-test, Bonferroni-corrected over 3 pairs" in markdown


def test_the_table_is_the_papers(running):
    out, _ = running
    markdown, _, summary = read(out)
    bo = summary["learners"]["bo"]
    p_mbf = summary["tests"]["MBF"]["p_value"]
    p_text = "< 0.001" if p_mbf < 0.001 else f"{p_mbf:.3f}"
    assert "| measure | BO | NIPES | RevDE | test | p |" in markdown
    assert f"| MBF | {bo['MBF']:.2f} ± {bo['MBF_std']:.2f} |" in markdown
    assert f"| ROB-AES | {bo['ROB_AES']:.1f} |" in markdown
    assert f"one-way ANOVA | {p_text} |" in markdown


def test_the_curves_are_read_at_the_budget(running):
    """Each robot's bands at the budget: the finished runs' best fitness, mean -+ 1.96 SE."""
    out, frame = running
    markdown, _, summary = read(out)
    run_table = measures.runs(frame, BUDGET)
    done = run_table[run_table["finished"]]
    curves = summary["curves"]
    assert curves["evaluations"] == BUDGET and list(curves["robots"]) == sorted(ROBOTS)
    for (learner, robot), runs in done.groupby(["learner", "robot"]):
        best = runs["best_fitness"].to_numpy()
        mean, half = best.mean(), 1.96 * best.std(ddof=1) / np.sqrt(len(best))
        entry = curves["robots"][robot]
        assert entry["means"][learner] == pytest.approx(mean)
        assert entry["bands"][learner] == pytest.approx([mean - half, mean + half])
    for robot, entry in curves["robots"].items():
        lower = {name: band[0] for name, band in entry["bands"].items()}
        for name, below in entry["above"].items():
            assert below == [o for o, band in entry["bands"].items() if band[1] < lower[name]]
        if entry["winner"]:
            assert robot in curves["winners"][entry["winner"]]
            assert len(entry["above"][entry["winner"]]) == len(LEARNERS) - 1
    calm = [robot for robot, entry in curves["robots"].items() if not any(entry["above"].values())]
    assert curves["no_difference"] == calm
    assert "Read as the paper reads its curves" in markdown
    assert f"No two bands apart: {', '.join(calm) or 'none'}" in markdown


def test_the_landscape_is_read(running):
    out, frame = running
    markdown, _, summary = read(out)
    robots = measures.robot_measures(frame, BUDGET)
    mbf = robots["mbf"].unstack("learner")
    likeness = summary["landscape"]["likeness"]
    assert list(likeness) == ["bo/nipes", "bo/revde", "nipes/revde"]
    for pair, test in likeness.items():
        first, second = pair.split("/")
        expected = stats.rank_correlation(mbf[first].to_numpy(), mbf[second].to_numpy())
        assert test["statistic"] == pytest.approx(expected.statistic, nan_ok=True)
    for learner, relief in summary["landscape"]["learners"].items():
        assert relief["span"] == pytest.approx(relief["max"] - relief["min"])
        assert relief["min"] <= mbf[learner].max() and relief["max"] >= mbf[learner].min()
        assert f"| {learner_label(learner)} | {relief['min']:.2f} | {relief['max']:.2f} |" in (
            markdown
        )
    assert "the rank correlation of their per-robot MBF: BO and NIPES ρ = " in markdown


def png_size(path) -> tuple[int, int]:
    """Width and height from a PNG's header, after checking its signature."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_figures_are_real_pngs_shown_in_both_texts(running):
    out, _ = running
    markdown, html, summary = read(out)
    assert summary["figures"] == {
        "suite": "figures/suite.png",
        "learning_curves": "figures/learning_curves.png",
        "landscape": "figures/landscape_joints_symmetry.png",
    }
    for path in summary["figures"].values():
        width, height = png_size(out / path)
        assert (out / path).stat().st_size > 30_000 and width > 1000 and height > 250
        assert f"]({path})" in markdown and f'<img src="{path}"' in html
    assert summary["landscape"]["traits"] == ["joints", "symmetry"]
    assert summary["landscape"]["scale"] == "natural"


def test_html_says_what_markdown_says(running):
    out, _ = running
    markdown, html, _ = read(out)
    headings = [line.lstrip("#").strip() for line in markdown.splitlines() if line.startswith("#")]
    assert len(headings) > 10
    for heading in headings:
        assert heading.replace("'", "&#x27;") in html
    rules = [line for line in markdown.splitlines() if line.startswith("| --- |")]
    assert html.startswith("<!DOCTYPE html>") and html.count("<table>") == len(rules)


def test_partial_runs_are_reported(running):
    out, _ = running
    markdown, _, summary = read(out)
    assert "Incomplete (still running, or stopped): 35 of 36 runs finished, 1 partial" in markdown
    assert f"| RevDE | snake | 2 | {DONE} of {BUDGET} |" in markdown
    assert summary["progress"]["status"] == "incomplete"
    assert summary["progress"]["partial"] == [
        {"learner": "revde", "robot": "snake", "repetition": 2, "evaluations": DONE}
    ]
    assert summary["progress"]["learners"]["revde"] == {
        "finished": 11,
        "partial": 1,
        "not_started": 0,
        "expected": 12,
    }


def test_directories_are_merged(running):
    out, _ = running
    _, _, summary = read(out)
    assert len(summary["sources"]) == 2
    assert summary["experiment"]["robots"] == list(ROBOTS)
    assert summary["progress"]["expected_runs"] == len(LEARNERS) * len(ROBOTS) * 3


def test_champions(running):
    out, frame = running
    markdown, _, summary = read(out)
    run_table = measures.runs(frame, BUDGET)
    finished = run_table[run_table["finished"]]
    fastest = finished.loc[finished["best_fitness"].idxmax()]
    top = summary["champions"]["top_speed"]["overall"][0]
    assert (top["learner"], top["robot"], top["repetition"]) == tuple(fastest[measures.RUN])
    assert top["fitness"] == pytest.approx(fastest["best_fitness"])
    trial = frame[of_run(frame, tuple(fastest[measures.RUN]))]
    assert trial["fitness"].iloc[top["evaluation"]] == pytest.approx(top["fitness"])
    mbf = measures.robot_measures(frame, BUDGET)["mbf"]
    for learner in LEARNERS:
        best = summary["champions"]["mbf"]["learners"][learner]
        assert best[0]["robot"] == mbf.loc[learner].idxmax()
        assert [entry["MBF"] for entry in best] == sorted(mbf.loc[learner], reverse=True)[:3]
    assert summary["champions"]["mbf"]["overall"][0]["MBF"] == pytest.approx(mbf.max())
    assert f"| all learners | {top['robot']} {top['fitness']:.2f} cm/s" in markdown


def test_a_finished_experiment_and_another_plane(tmp_path, capsys):
    write_experiment(tmp_path)
    report([tmp_path, "--traits", "size,joints"], capsys)
    printed = capsys.readouterr().out.split()
    out = tmp_path / "report"  # the default
    markdown, _, summary = read(out)
    assert printed[:3] == [str(out / name) for name in ("report.md", "index.html", "summary.json")]
    assert "Complete: all 36 runs finished." in markdown and "Partial runs" not in markdown
    assert summary["progress"]["status"] == "complete"
    assert {k: summary["landscape"][k] for k in ("traits", "scale")} == {
        "traits": ["size", "joints"],
        "scale": "minmax",
    }
    assert set(summary["landscape"]["learners"]["bo"]["traits"]) == {"size", "joints"}
    assert "MBF ~ size" in markdown
    png_size(out / "figures" / "landscape_size_joints.png")
    assert "min-max scaled" in markdown


def test_learners_without_a_finished_run(tmp_path, capsys):
    frame = evaluations()
    write_experiment(tmp_path, frame[frame["evaluation"] < 5])  # all partial: nothing finished
    report([tmp_path], capsys)
    markdown, _, summary = read(tmp_path / "report")
    assert summary["learners"] == {} and summary["figures"] == {
        "suite": "figures/suite.png",  # the robots are known before any run finishes
        "learning_curves": None,
        "landscape": None,
    }
    assert summary["tests"]["MBF"] == {
        "test": None,
        "statistic": None,
        "p_value": None,
        "posthoc": [],
        "reason": "no learner has a finished run yet",
    }
    assert "No measures: no learner has a finished run yet." in markdown
    assert "0 of 36 runs finished, 36 partial, 0 not started" in markdown
    assert "Without a finished run, left out below: BO, NIPES, RevDE." in markdown
    assert "... and 16 more (summary.json lists them all)." in markdown  # 20 listed
    assert len(summary["progress"]["partial"]) == 36
    assert [p.name for p in (tmp_path / "report" / "figures").iterdir()] == ["suite.png"]


def test_one_learner_is_not_tested(tmp_path, capsys):
    write_experiment(tmp_path, evaluations(learners=("nipes",)))
    report([tmp_path, "--out", tmp_path / "r"], capsys)
    markdown, _, summary = read(tmp_path / "r")
    assert list(summary["learners"]) == ["nipes"]
    assert "needs at least 2 groups" in summary["tests"]["AES"]["reason"]
    assert "AES not tested: " in markdown and "| MBF | " in markdown and "not tested" in markdown
    assert "Without a finished run, left out below: BO, RevDE." in markdown
    assert summary["progress"]["not_started_runs"] == 24


def corrupt(directory):
    write_experiment(directory)
    (directory / "evaluations" / "part-1.parquet").write_bytes(b"\x00garbage" * 100)
    return [directory], "part-1.parquet: not a readable Parquet file"


def no_manifest(directory):
    directory.mkdir(exist_ok=True)
    return [directory], "manifest.json: no manifest"


def no_evaluations(directory):
    results.write_manifest(directory, manifest())
    return [directory], "no evaluations"


def mismatched(directory):
    write_experiment(directory / "a")
    write_experiment(directory / "b", manifest_=manifest(trial_seconds=30.0))
    return [directory / "a", directory / "b", "--out", directory / "r"], (
        "not the same experiment: config.experiment.trial_seconds is 60.0 in"
    )


def duplicated(directory):
    write_experiment(directory / "a")
    write_experiment(directory / "b")
    return [directory / "a", directory / "b", "--out", directory / "r"], "repeat an evaluation"


def gap(directory):
    frame = evaluations()
    write_experiment(directory, frame[frame["evaluation"] != 3])
    return [directory], "lack evaluation indices 0..n-1"


def bad_traits(directory):
    write_experiment(directory)
    return [directory, "--traits", "joints,height"], "unknown trait(s) in ['joints', 'height']"


def one_trait(directory):
    write_experiment(directory)
    return [directory, "--traits", "joints"], "two different traits"


def no_out(directory):
    return [directory / "a", directory / "b"], "several result directories need --out"


@pytest.mark.parametrize(
    "setup",
    [
        corrupt,
        no_manifest,
        no_evaluations,
        mismatched,
        duplicated,
        gap,
        bad_traits,
        one_trait,
        no_out,
    ],
)
def test_bad_results_exit_2_with_a_clear_message(tmp_path, capsys, setup):
    argv, message = setup(tmp_path / "results")
    assert main(["report", *map(str, argv)]) == 2
    error = capsys.readouterr().err
    assert error.startswith("lsevo report: error: ") and message in error
    assert not (tmp_path / "results" / "report" / "report.md").exists()


def test_a_measure_that_cannot_be_tested_leaves_the_others_tested(tmp_path, capsys):
    # One repetition per robot: CON (std over runs) is undefined, MBF and AES still tested.
    frame = evaluations()
    write_experiment(tmp_path, frame[frame["repetition"] == 0])
    report([tmp_path, "--out", tmp_path / "r"], capsys)
    markdown, _, summary = read(tmp_path / "r")
    assert summary["tests"]["CON_MBF"]["test"] is None
    assert summary["tests"]["MBF"]["test"] in ("f_oneway", "kruskal")
    assert "CON-MBF not tested: " in markdown
