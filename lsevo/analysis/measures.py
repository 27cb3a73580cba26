"""The paper's learner performance measures, computed from a results table.

The results table has one row per evaluation: ``learner``, ``robot``, ``repetition``,
``evaluation`` (0-based index of the trial in its run), ``fitness`` (cm/s, NaN for an unstable
trial), ``unstable`` and ``params``. A run is one (learner, robot, repetition); it is finished
when it holds ``budget`` evaluations. Partial runs are counted and reported but left out of
every measure, so that all measures describe the same, complete runs.

Per run: the best fitness, and the evaluations to solution (the 1-based count of evaluations
at which the run first reached that best). Unstable or non-finite fitness counts as worst; a
run with no stable trial has neither and is left out of the means.

Per (learner, robot): MBF and AES, the means over the runs, and their standard deviations over
the runs (the robot's consistency). Per learner: MBF and AES as mean and std over the robots;
ROB-MBF and ROB-AES, the variance over the robots of the per-robot MBF / AES; CON-MBF and
CON-AES, the per-robot std summarised as mean and std over the robots. Every std and
variance is the sample one (ddof = 1).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from lsevo.store.results import COLUMNS, RUN  # the store's row schema; the columns of a run

PAPER_BUDGET = 300
REQUIRED = tuple(name for name in COLUMNS if name != "params")  # what the measures read
BAND = 1.96  # half-width of the 95 % band, in standard errors


def _evaluations(results: pd.DataFrame) -> pd.DataFrame:
    """The used columns, sorted, fitness cleaned (NaN where unstable or non-finite)."""
    if not isinstance(results, pd.DataFrame):
        raise ValueError(f"results must be a pandas DataFrame, got {type(results).__name__}")
    missing = [column for column in REQUIRED if column not in results.columns]
    if missing:
        raise ValueError(f"results table lacks column(s) {missing}; required: {list(REQUIRED)}")
    if results.empty:
        raise ValueError("results table is empty: it holds no evaluations")
    table = results.loc[:, list(REQUIRED)].sort_values([*RUN, "evaluation"], ignore_index=True)
    fitness = table["fitness"].astype(float)
    table["fitness"] = fitness.where(np.isfinite(fitness) & ~table["unstable"].astype(bool))
    repeated = table.duplicated([*RUN, "evaluation"])
    if repeated.any():
        first = table.loc[repeated, [*RUN, "evaluation"]].iloc[0].tolist()
        raise ValueError(f"evaluation recorded twice: (learner, robot, repetition, index) {first}")
    return table


def runs(results: pd.DataFrame, budget: int = PAPER_BUDGET) -> pd.DataFrame:
    """One row per run: evaluations, finished, best_fitness, evaluations_to_solution.

    A run's evaluation indices must be 0, 1, ..., n - 1 with n <= budget, else ValueError.
    """
    return _runs(_evaluations(results), budget)


def _runs(table: pd.DataFrame, budget: int) -> pd.DataFrame:
    """`runs` of a table already passed through `_evaluations`."""
    grouped = table.groupby(RUN)
    index = grouped["evaluation"]
    summary = pd.DataFrame({"evaluations": index.size(), "first": index.min(), "last": index.max()})
    gaps = summary[(summary["first"] != 0) | (summary["last"] != summary["evaluations"] - 1)]
    if len(gaps):
        raise ValueError(f"run(s) {list(gaps.index)} lack evaluation indices 0..n-1")
    over = summary[summary["evaluations"] > budget]
    if len(over):
        raise ValueError(f"run(s) {list(over.index)} hold more than budget = {budget} evaluations")
    summary["finished"] = summary["evaluations"] == budget
    summary["best_fitness"] = grouped["fitness"].max()
    best = table.join(summary["best_fitness"], on=RUN)
    at_best = best[best["fitness"] == best["best_fitness"]]
    summary["evaluations_to_solution"] = at_best.groupby(RUN)["evaluation"].min() + 1
    return summary.drop(columns=["first", "last"]).reset_index()


def _check_finished(run_table: pd.DataFrame, budget: int) -> None:
    """ValueError naming every learner that has no finished run."""
    longest = run_table.groupby("learner")["evaluations"].max()
    lacking = longest[longest < budget]
    if len(lacking):
        detail = ", ".join(f"{name!r} (longest run {n})" for name, n in lacking.items())
        raise ValueError(f"learner(s) with no finished run of {budget} evaluations: {detail}")


def robot_measures(results: pd.DataFrame, budget: int = PAPER_BUDGET) -> pd.DataFrame:
    """Per (learner, robot): mbf, mbf_std, aes, aes_std over finished runs; runs, partial_runs.

    Every (learner, robot) in the table gets a row; without a finished run its measures are
    NaN. ValueError if a learner has no finished run at all.
    """
    run_table = runs(results, budget)
    _check_finished(run_table, budget)
    finished = run_table["finished"]
    done = run_table[finished].groupby(["learner", "robot"])
    best, steps = done["best_fitness"], done["evaluations_to_solution"]
    measures = pd.DataFrame(
        {"mbf": best.mean(), "mbf_std": best.std(), "aes": steps.mean(), "aes_std": steps.std()}
    )
    pairs = [run_table["learner"], run_table["robot"]]
    counts = pd.DataFrame(
        {"runs": finished.groupby(pairs).sum(), "partial_runs": (~finished).groupby(pairs).sum()}
    )
    measures = measures.reindex(counts.index).join(counts.astype(int))
    return measures


def learner_measures(robots: pd.DataFrame) -> pd.DataFrame:
    """Per learner, from `robot_measures`: the paper's table (MBF, AES, ROB-*, CON-*).

    Columns mbf, mbf_std, aes, aes_std (mean, std over robots), rob_mbf, rob_aes (variance
    over robots), con_mbf, con_mbf_std, con_aes, con_aes_std (mean, std over robots of the
    per-robot std), robots (with a finished run), runs, partial_runs.
    """
    grouped = robots.groupby(level="learner")
    return pd.DataFrame(
        {
            "mbf": grouped["mbf"].mean(),
            "mbf_std": grouped["mbf"].std(),
            "aes": grouped["aes"].mean(),
            "aes_std": grouped["aes"].std(),
            "rob_mbf": grouped["mbf"].var(),
            "rob_aes": grouped["aes"].var(),
            "con_mbf": grouped["mbf_std"].mean(),
            "con_mbf_std": grouped["mbf_std"].std(),
            "con_aes": grouped["aes_std"].mean(),
            "con_aes_std": grouped["aes_std"].std(),
            "robots": grouped["mbf"].count(),
            "runs": grouped["runs"].sum(),
            "partial_runs": grouped["partial_runs"].sum(),
        }
    )


def learning_curves(results: pd.DataFrame, budget: int = PAPER_BUDGET) -> pd.DataFrame:
    """Mean best-so-far fitness per (learner, robot, evaluations done), with its 95 % band.

    Columns learner, robot, evaluations (1..budget), mean, se, lower, upper (mean -+ 1.96 SE),
    runs (finished runs with a stable trial so far). Finished runs only, as for the measures.
    """
    table = _evaluations(results)
    run_table = _runs(table, budget)
    _check_finished(run_table, budget)
    table = table.join(run_table.set_index(RUN)["finished"], on=RUN)
    table = table[table["finished"]]
    so_far = table["fitness"].fillna(-np.inf).groupby([table[key] for key in RUN]).cummax()
    table["best"] = so_far.replace(-np.inf, np.nan)
    table["evaluations"] = table["evaluation"] + 1
    stats = table.groupby(["learner", "robot", "evaluations"])["best"].agg(["mean", "std", "count"])
    se = stats["std"] / np.sqrt(stats["count"])
    curves = pd.DataFrame(
        {
            "mean": stats["mean"],
            "se": se,
            "lower": stats["mean"] - BAND * se,
            "upper": stats["mean"] + BAND * se,
            "runs": stats["count"],
        }
    )
    return curves.reset_index()


def best_evaluation(
    frame: pd.DataFrame, robot: str, learner: str | None = None, repetition: int | None = None
) -> pd.Series:
    """The fastest stable evaluation of a robot (optionally of one learner and repetition).

    Raises:
        LookupError: no stable evaluation matches.
    """
    pick = frame[(frame.robot == robot) & ~frame.unstable & frame.fitness.notna()]
    for column, value in (("learner", learner), ("repetition", repetition)):
        if value is not None:
            pick = pick[pick[column] == value]
    if pick.empty:
        what = ", ".join(
            f"{k} {v}"
            for k, v in (("robot", robot), ("learner", learner), ("repetition", repetition))
            if v is not None
        )
        raise LookupError(f"no stable evaluation of {what} in the results")
    return pick.loc[pick.fitness.idxmax()]
