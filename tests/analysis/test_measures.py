"""Tests of lsevo.analysis.measures on a small results table worked out by hand."""

import math

import numpy as np
import pandas as pd
import pytest

from lsevo.analysis import measures

NAN = math.nan
BUDGET = 4
# (learner, robot, repetition): fitness per evaluation; a (value, True) pair is unstable.
TRIALS = {
    ("bo", "a", 0): [1, 3, 2, (100, True)],  # best 3 at evaluation 2 (the 100 is unstable)
    ("bo", "a", 1): [2, NAN, 5, 4],  # best 5 at 3
    ("bo", "b", 0): [4, 4, 4, 4],  # best 4 at 1 (the first time it is reached)
    ("bo", "b", 1): [(NAN, True), 1, 2, 6],  # best 6 at 4
    ("nipes", "a", 0): [0, 0, 0, 2],  # best 2 at 4
    ("nipes", "a", 1): [2, 1, 1, 1],  # best 2 at 1
    ("nipes", "b", 0): [1, 7, 7, 3],  # best 7 at 2
    ("nipes", "b", 1): [3, 5, 1, 1],  # best 5 at 2
    ("nipes", "b", 2): [9, 9],  # partial: 2 of 4 evaluations, left out of every measure
}
ROOT2, ROOT_HALF = math.sqrt(2), math.sqrt(0.5)


def table(trials=TRIALS) -> pd.DataFrame:
    """The results table of `trials`, rows in a shuffled order."""
    rows = []
    for (learner, robot, repetition), values in trials.items():
        for evaluation, value in enumerate(values):
            fitness, unstable = value if isinstance(value, tuple) else (value, False)
            rows.append(
                {
                    "learner": learner,
                    "robot": robot,
                    "repetition": repetition,
                    "evaluation": evaluation,
                    "fitness": float(fitness),
                    "unstable": unstable,
                    "params": [0.1, 0.2],
                }
            )
    return pd.DataFrame(rows).sample(frac=1.0, random_state=0)


def test_runs():
    run_table = measures.runs(table(), BUDGET).set_index(measures.RUN)
    assert run_table["best_fitness"].tolist() == [3, 5, 4, 6, 2, 2, 7, 5, 9]
    assert run_table["evaluations_to_solution"].tolist() == [2, 3, 1, 4, 4, 1, 2, 2, 1]
    assert run_table["evaluations"].tolist() == [4] * 8 + [2]
    assert run_table["finished"].tolist() == [True] * 8 + [False]


def test_robot_measures():
    robots = measures.robot_measures(table(), BUDGET)
    expected = pd.DataFrame(
        {
            # bo/a: best 3, 5 -> mean 4, std sqrt(((3-4)^2 + (5-4)^2) / 1) = sqrt 2
            # bo/b: best 4, 6 -> 5, sqrt 2;  nipes/a: 2, 2 -> 2, 0;  nipes/b: 7, 5 -> 6, sqrt 2
            "mbf": [4.0, 5.0, 2.0, 6.0],
            "mbf_std": [ROOT2, ROOT2, 0.0, ROOT2],
            # AES bo/a: 2, 3 -> 2.5, sqrt(0.5);  bo/b: 1, 4 -> 2.5, sqrt((1.5^2 + 1.5^2) / 1)
            # nipes/a: 4, 1 -> 2.5, sqrt 4.5;  nipes/b: 2, 2 -> 2, 0
            "aes": [2.5, 2.5, 2.5, 2.0],
            "aes_std": [ROOT_HALF, math.sqrt(4.5), math.sqrt(4.5), 0.0],
            "runs": [2, 2, 2, 2],
            "partial_runs": [0, 0, 0, 1],
        },
        index=pd.MultiIndex.from_tuples(
            [("bo", "a"), ("bo", "b"), ("nipes", "a"), ("nipes", "b")], names=["learner", "robot"]
        ),
    )
    pd.testing.assert_frame_equal(robots, expected)


def test_learner_measures():
    learners = measures.learner_measures(measures.robot_measures(table(), BUDGET))
    # bo: MBF of robots 4, 5 -> mean 4.5, std |5 - 4| / sqrt 2 = sqrt 0.5, variance 0.5.
    #     AES 2.5, 2.5 -> 2.5, std 0, variance 0.
    #     CON-MBF: per-robot std sqrt 2, sqrt 2 -> mean sqrt 2, std 0.
    #     CON-AES: sqrt 0.5 and sqrt 4.5 = 3 sqrt 0.5 -> mean 2 sqrt 0.5 = sqrt 2,
    #     std (3 - 1) sqrt 0.5 / sqrt 2 = 1.
    # nipes: MBF 2, 6 -> mean 4, std 4 / sqrt 2 = 2 sqrt 2, variance 8.
    #     AES 2.5, 2 -> mean 2.25, std 0.5 / sqrt 2 = sqrt 0.125, variance 0.125.
    #     CON-MBF: 0, sqrt 2 -> mean sqrt 2 / 2, std 1.
    #     CON-AES: 3 sqrt 0.5, 0 -> mean 1.5 sqrt 0.5, std 3 sqrt 0.5 / sqrt 2 = 1.5.
    expected = pd.DataFrame(
        {
            "mbf": [4.5, 4.0],
            "mbf_std": [ROOT_HALF, 2 * ROOT2],
            "aes": [2.5, 2.25],
            "aes_std": [0.0, math.sqrt(0.125)],
            "rob_mbf": [0.5, 8.0],
            "rob_aes": [0.0, 0.125],
            "con_mbf": [ROOT2, ROOT2 / 2],
            "con_mbf_std": [0.0, 1.0],
            "con_aes": [ROOT2, 1.5 * ROOT_HALF],
            "con_aes_std": [1.0, 1.5],
            "robots": [2, 2],
            "runs": [4, 4],
            "partial_runs": [0, 1],
        },
        index=pd.Index(["bo", "nipes"], name="learner"),
    )
    pd.testing.assert_frame_equal(learners, expected)


def test_learning_curves():
    curves = measures.learning_curves(table(), BUDGET).set_index(["learner", "robot"])
    bo_a = curves.loc[("bo", "a")]
    # best so far: run 0 is 1, 3, 3, 3 (the unstable 100 counts as worst); run 1 is 2, 2, 5, 5.
    # mean 1.5, 2.5, 4, 4; std 0.71, 0.71, 1.41, 1.41 over 2 runs -> SE 0.5, 0.5, 1, 1.
    assert bo_a["evaluations"].tolist() == [1, 2, 3, 4]
    assert bo_a["mean"].tolist() == [1.5, 2.5, 4.0, 4.0]
    assert bo_a["se"].to_numpy() == pytest.approx([0.5, 0.5, 1.0, 1.0])
    assert bo_a["lower"].to_numpy() == pytest.approx([0.52, 1.52, 2.04, 2.04])
    assert bo_a["upper"].to_numpy() == pytest.approx([2.48, 3.48, 5.96, 5.96])
    # bo/b: run 1 has no stable trial at evaluation 1, so only run 0 (4) counts there.
    bo_b = curves.loc[("bo", "b")]
    assert bo_b["runs"].tolist() == [1, 2, 2, 2]
    assert bo_b["mean"].tolist() == [4.0, 2.5, 3.0, 5.0]
    assert math.isnan(bo_b["se"].iloc[0])
    # The partial nipes/b run (9, 9) is left out: the curve ends at the finished runs' 6.
    assert curves.loc[("nipes", "b"), "mean"].tolist() == [2.0, 6.0, 6.0, 6.0]


def test_run_without_a_stable_trial():
    trials = {**TRIALS, ("bo", "a", 2): [NAN, NAN, (1, True), NAN]}
    run = measures.runs(table(trials), BUDGET).set_index(measures.RUN).loc[("bo", "a", 2)]
    assert math.isnan(run["best_fitness"]) and math.isnan(run["evaluations_to_solution"])
    # Left out of the means: bo/a keeps MBF 4 from its two other runs.
    robots = measures.robot_measures(table(trials), BUDGET)
    assert robots.loc[("bo", "a"), "mbf"] == 4.0


def test_empty_table():
    with pytest.raises(ValueError, match="empty"):
        measures.runs(table().iloc[:0], BUDGET)


def test_missing_columns_are_named():
    with pytest.raises(ValueError, match=r"\['repetition', 'unstable'\]"):
        measures.robot_measures(table().drop(columns=["repetition", "unstable"]), BUDGET)


def test_not_a_dataframe():
    with pytest.raises(ValueError, match="DataFrame"):
        measures.runs([{"learner": "bo"}], BUDGET)


def test_learner_without_finished_runs_is_named():
    trials = {**TRIALS, ("revde", "a", 0): [1, 2, 3]}
    with pytest.raises(ValueError, match=r"'revde' \(longest run 3\)"):
        measures.robot_measures(table(trials), BUDGET)
    with pytest.raises(ValueError, match="'revde'"):
        measures.learning_curves(table(trials), BUDGET)


def test_robot_without_finished_runs_has_nan_measures():
    trials = {**TRIALS, ("bo", "c", 0): [1, 2]}
    row = measures.robot_measures(table(trials), BUDGET).loc[("bo", "c")]
    assert np.isnan(row[["mbf", "mbf_std", "aes", "aes_std"]].to_numpy(float)).all()
    assert (row["runs"], row["partial_runs"]) == (0, 1)


def test_over_budget():
    with pytest.raises(ValueError, match="more than budget = 4"):
        measures.runs(table({("bo", "a", 0): [1, 2, 3, 4, 5]}), BUDGET)


def test_repeated_or_missing_evaluations():
    results = table()
    with pytest.raises(ValueError, match="recorded twice"):
        measures.runs(pd.concat([results, results.iloc[:1]]), BUDGET)
    gap = results[~((results["learner"] == "bo") & (results["evaluation"] == 1))]
    with pytest.raises(ValueError, match=r"lack evaluation indices 0..n-1"):
        measures.runs(gap, BUDGET)
