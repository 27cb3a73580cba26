"""The report of an experiment: report.md, index.html (same text, figures inline), summary.json
and figures/*.png, built from `lsevo.store.results.load`'s table and manifest.

Sections: the experiment and its progress (partial and missing runs), the paper's Table 2
(MBF, AES, ROB-*, CON-* per learner, with the test and p-value), the statistics behind it
(each test's choice in words, post-hoc tests), learning curves, the fitness landscape over two
traits (each with its reading, `lsevo.analysis.readings`: whose 95 % bands stand apart on which
robot; each learner's relief and leanings, and which learners do well on the same robots), and
the champions (fastest robots by top speed and by MBF; with `gaits`, a GIF of each
overall top-speed champion walking). As in `lsevo.analysis.measures`, only finished runs count;
learners without one are listed but left out.

The text is built once as blocks of `lsevo.analysis.document`, which renders and writes it.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from lsevo.analysis import measures, readings, stats
from lsevo.analysis.document import (
    FIGURES,
    Block,
    Heading,
    Items,
    Plot,
    Table,
    Text,
    figure_file,
    number,
    plot_blocks,
    write_report,
)
from lsevo.analysis.landscape import AXES, SIGMA, Scale, robot_traits, scale_traits
from lsevo.analysis.plots import (
    MIN_ROBOTS,
    UNIT,
    band_note,
    learner_label,
    learner_order,
    plot_landscapes,
    plot_learning_curves,
)
from lsevo.sim.config import SimConfig
from lsevo.store.files import json_value
from lsevo.store.results import experiment

TITLE = "lsevo report"
CHAMPIONS = 3  # robots named per ranking, as the paper names three
LISTED_PARTIAL = 20  # partial runs listed one by one in the text (summary.json lists all)
GAIT_SECONDS, GAIT_FPS, GAIT_SIZE = 4.0, 10, (240, 180)  # the champions' gait clips (GIF)
# Table 2's rows: measure, its column in learner_measures, the column of its std (or None).
TABLE: tuple[tuple[str, str, str | None], ...] = (
    ("MBF", "mbf", "mbf_std"),
    ("AES", "aes", "aes_std"),
    ("ROB-MBF", "rob_mbf", None),
    ("ROB-AES", "rob_aes", None),
    ("CON-MBF", "con_mbf", "con_mbf_std"),
    ("CON-AES", "con_aes", "con_aes_std"),
)
COUNTS = ("robots", "runs", "partial_runs")  # learner_measures' counts, kept in summary.json
PROGRESS = ("finished", "partial", "not_started", "expected")  # run counts per learner
NOTHING = "no learner has a finished run yet"


# --- the analysis ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Analysis:
    """What the report says: runs, measures and tests of the learners with a finished run."""

    experiment: dict
    sources: tuple[str, ...]
    runs: pd.DataFrame  # measures.runs of every run
    learners: list[str]  # those with a finished run, in the paper's order
    evaluations: pd.DataFrame  # those learners' rows
    robots: pd.DataFrame | None  # robot_measures; None without a finished run
    curves: pd.DataFrame | None  # learning_curves; None without a finished run
    table: pd.DataFrame | None  # learner_measures; None without a finished run
    tests: dict[str, stats.Comparison]  # empty when untested
    untested: dict[str, str]  # measure -> why it was not tested
    physics: dict = dataclasses.field(default_factory=dict)  # the manifest's; {} if it has none


def analyse(results: pd.DataFrame, manifest: dict, sources: Sequence[str] = ()) -> Analysis:
    """Runs, measures and tests of `results` (as `lsevo.store.results.load` returns it)."""
    section = experiment(manifest)
    budget = section["budget"]
    run_table = measures.runs(results, budget)
    learners = learner_order(run_table.loc[run_table["finished"], "learner"])
    evaluations = results[results["learner"].isin(learners)]
    facts = (section, tuple(sources), run_table, learners, evaluations)
    physics = manifest.get("physics") or {}
    if not learners:
        untested = {m: NOTHING for m in stats.MEASURES}
        return Analysis(*facts, None, None, None, {}, untested, physics=physics)
    robots = measures.robot_measures(evaluations, budget)
    curves = measures.learning_curves(evaluations, budget)
    tests, untested = {}, {}
    for measure in stats.MEASURES:  # a measure that cannot be tested leaves the others be
        try:
            tests |= stats.compare_learners(robots, measures=(measure,), name=learner_label)
        except ValueError as e:
            untested[measure] = str(e)
    table = measures.learner_measures(robots)
    return Analysis(*facts, robots, curves, table, tests, untested, physics=physics)


SIMULATORS = {"c": "MuJoCo C", "jax": "MJX (JAX)", "warp": "MJX on MuJoCo Warp"}


def physics_fact(physics: dict) -> str:
    """The simulator a results directory ran on and each physics setting that differs from
    lsevo's defaults, as `[simulation]` keys."""
    defaults = json.loads(json.dumps(dataclasses.asdict(SimConfig())))
    changed = [
        f"{key} = {json.dumps(value)}"
        for key, value in physics.items()
        if key in defaults and key != "impl" and value != defaults[key]
    ]
    simulator = SIMULATORS.get(physics.get("impl"), str(physics.get("impl")))
    return f"Simulator: {simulator}; settings other than lsevo's defaults: " + (
        ", ".join(changed) or "none"
    )


def _records(table: pd.DataFrame) -> list[dict[str, Any]]:
    """The rows of `table` as JSON-ready dicts."""
    return [
        {key: json_value(value) for key, value in row.items()} for row in table.to_dict("records")
    ]


def progress(analysis: Analysis) -> dict[str, Any]:
    """Finished, partial and not started runs, in all and per learner; every partial run."""
    section, run_table = analysis.experiment, analysis.runs
    expected = len(section["robots"]) * section["repetitions"]
    learners = {}
    for learner in learner_order(section["learners"]):
        own = run_table[run_table["learner"] == learner]
        finished = int(own["finished"].sum())
        learners[learner] = {
            "finished": finished,
            "partial": len(own) - finished,
            "not_started": expected - len(own),
            "expected": expected,
        }
    total = {key: sum(counts[key] for counts in learners.values()) for key in PROGRESS}
    partial = run_table.loc[~run_table["finished"], [*measures.RUN, "evaluations"]]
    return {
        "status": "complete" if total["finished"] == total["expected"] else "incomplete",
        **{f"{key}_runs": count for key, count in total.items()},
        "learners": learners,
        "partial": _records(partial),
    }


def _top(table: pd.DataFrame, value: str) -> list[dict[str, Any]]:
    """The CHAMPIONS best distinct robots of `table` by `value`, as records."""
    best = table.sort_values(value, ascending=False, kind="stable").drop_duplicates("robot")
    return _records(best.head(CHAMPIONS))


def _rankings(table: pd.DataFrame, value: str, learners: list[str]) -> dict[str, Any]:
    """`_top` over all learners, and per learner."""
    own = {learner: _top(table[table["learner"] == learner], value) for learner in learners}
    return {"overall": _top(table, value), "learners": own}


def champions(analysis: Analysis) -> dict[str, Any]:
    """The fastest robots by top speed (a finished run's best trial) and by MBF."""
    if analysis.robots is None:
        return {ranking: {"overall": [], "learners": {}} for ranking in ("top_speed", "mbf")}
    run_table = analysis.runs
    done = run_table[run_table["finished"] & run_table["learner"].isin(analysis.learners)]
    done = done.dropna(subset=["best_fitness"])
    trials = pd.DataFrame(
        {
            "learner": done["learner"],
            "robot": done["robot"],
            "fitness": done["best_fitness"],
            "repetition": done["repetition"],
            "evaluation": done["evaluations_to_solution"].astype(int) - 1,
        }
    )
    robots = analysis.robots.dropna(subset=["mbf"]).reset_index()
    robots = robots.rename(columns={"mbf": "MBF", "mbf_std": "MBF_std"})
    robots = robots[["learner", "robot", "MBF", "MBF_std", "runs"]]
    return {
        "top_speed": _rankings(trials, "fitness", analysis.learners),
        "mbf": _rankings(robots, "MBF", analysis.learners),
    }


# --- figures -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Traits:
    """The landscape's plane: two traits, the experiment robots' trait table and its scale."""

    axes: tuple[str, str]
    table: pd.DataFrame | None  # None when a robot has no known traits
    scale: Scale
    note: str


def plane(robots: Sequence[str], axes: Sequence[str] = AXES) -> Traits:
    """The landscape plane of two traits; ValueError unless they are two different traits.

    Traits outside [0, 1] (size) are min-max scaled over the robots, as are both then.
    """
    if len(axes) != 2 or len(set(axes)) != 2:
        raise ValueError(f"the landscape needs two different traits, got {list(axes)}")
    try:
        table = robot_traits(robots)
    except LookupError as e:
        return Traits(tuple(axes), None, "natural", f"not drawn: {e.args[0]}")
    if not set(axes) <= set(table.columns):
        raise ValueError(f"unknown trait(s) in {list(axes)}; traits: {list(table.columns)}")
    try:
        scale_traits(table[list(axes)], "natural")
    except ValueError as e:
        note = f"min-max scaled over the experiment's {len(table)} robots ({e.args[0]})"
        return Traits(tuple(axes), table, "minmax", note)
    return Traits(tuple(axes), table, "natural", "traits on their natural [0, 1] range")


def _suite_plot(names: Sequence[str], out: Path) -> Plot:
    """Section 6: a rendered image of every robot of the experiment, named."""
    from lsevo.analysis.render import RenderError, suite_figure

    caption = "The robots of this experiment in their neutral pose"
    path = figure_file("suite")
    (out / FIGURES).mkdir(parents=True, exist_ok=True)
    try:
        suite_figure(names, out / path)
    except (RenderError, LookupError) as e:
        return Plot(caption, note=f"not drawn: {e.args[0] if e.args else e}")
    return Plot(caption, path)


def draw(analysis: Analysis, traits: Traits, out: Path) -> dict[str, Plot]:
    """The learning curves, the landscape and the robots as PNG files under out/figures."""
    x, y = traits.axes
    captions = {
        "learning_curves": "Mean best-so-far fitness per robot, 95 % band (±1.96 SE)",
        "landscape": f"Fitness landscape of the robots' MBF over {x} × {y}, per learner",
    }
    suite = {"suite": _suite_plot(analysis.experiment["robots"], out)}
    if analysis.robots is None:
        return suite | {
            name: Plot(caption, note=f"not drawn: {NOTHING}") for name, caption in captions.items()
        }
    curves = analysis.curves
    curves_file = figure_file("learning_curves")
    plot_learning_curves(curves, out / curves_file)
    caption = f"Mean best-so-far fitness per robot; {band_note(curves)}"
    plots = suite | {"learning_curves": Plot(caption, curves_file)}
    if traits.table is None:
        return {**plots, "landscape": Plot(captions["landscape"], note=traits.note)}
    landscape_file = figure_file(f"landscape_{x}_{y}")
    plot_landscapes(analysis.robots, traits.table, out / landscape_file, traits.axes, traits.scale)
    caption = captions["landscape"]
    if len(traits.table) < MIN_ROBOTS:  # what plot_landscapes draws then: the robots alone
        caption = f"The robots' MBF at their {x} × {y}, per learner (no landscape: too few robots)"
    return {**plots, "landscape": Plot(caption, landscape_file, traits.note)}


def gait_plots(analysis: Analysis, best: dict[str, Any], manifest: dict, out: Path) -> dict:
    """Section 5's gaits: each overall top-speed champion's best trial replayed in MuJoCo C
    (`lsevo.analysis.render.gait_video`) for its first GAIT_SECONDS s, as figures/gait-K.gif."""
    from lsevo.analysis.render import RenderError, gait_video
    from lsevo.experiment.config import ConfigError, from_dict

    try:
        cfg = from_dict(manifest["config"], "manifest.json")
    except (ConfigError, KeyError) as e:
        return {"gait_1": Plot("The champions' gaits", note=f"not drawn: {e}")}
    shared, bodies = cfg.shared, dict(zip(cfg.robots, cfg.bodies, strict=True))
    trial = analysis.experiment["trial_seconds"]
    seconds = min(GAIT_SECONDS, trial)
    shown = "its best trial" if seconds == trial else f"the first {seconds:g} s of its best trial"
    plots = {}
    for rank, entry in enumerate(best["top_speed"]["overall"], 1):
        run = (entry["robot"], entry["learner"], entry["repetition"])
        caption = (
            f"#{rank} {run[0]} ({learner_label(run[1])}, repetition {run[2]}), "
            f"{entry['fitness']:.2f} {UNIT}: {shown}, replayed in MuJoCo C"
        )
        path = f"{FIGURES}/gait-{rank}.gif"
        try:
            row = measures.best_evaluation(analysis.evaluations, *run)
            body = bodies[run[0]]
            gait_video(
                body,
                np.asarray(row.params),
                out / path,
                seconds,
                shared.sim,
                fps=GAIT_FPS,
                rule=shared.neighbours,
                size=GAIT_SIZE,
            )
        except (RenderError, LookupError, ValueError) as e:
            plots[f"gait_{rank}"] = Plot(caption, note=f"not drawn: {e.args[0] if e.args else e}")
            continue
        plots[f"gait_{rank}"] = Plot(caption, path)
    return plots


def _gait_blocks(plots: dict[str, Plot]) -> list[Block]:
    """The champions' gaits, when drawn (`gaits`)."""
    gaits = [plot for name, plot in plots.items() if name.startswith("gait_")]
    if not gaits:
        return []
    return [
        Text("The fastest robots walking: each one's best trial (a looping GIF)."),
        *(block for plot in gaits for block in plot_blocks(plot)),
    ]


@dataclass(frozen=True)
class Readings:
    """What the paper reads off its figures, computed (`lsevo.analysis.readings`): each robot's
    curve bands at the budget; each learner's landscape relief and the learners' likeness (empty,
    with `note` saying why, where the landscape is not drawn)."""

    bands: tuple[readings.Bands, ...] = ()
    relief: dict[str, readings.Relief] = dataclasses.field(default_factory=dict)
    likeness: dict[tuple[str, str], stats.Test] = dataclasses.field(default_factory=dict)
    note: str = ""


def read(analysis: Analysis, traits: Traits) -> Readings:
    """The readings of the learning curves and of the landscape of `traits`' plane."""
    if analysis.robots is None:
        return Readings(note=NOTHING)
    bands = tuple(readings.final_bands(analysis.curves, analysis.learners))
    if traits.table is None:
        return Readings(bands, note=traits.note)
    if len(traits.table) < MIN_ROBOTS:
        return Readings(bands, note=f"fewer than {MIN_ROBOTS} robots: no landscape")
    relief = readings.relief(analysis.robots, traits.table, traits.axes, traits.scale)
    likeness = readings.likeness(analysis.robots, analysis.learners)
    ordered = {learner: relief[learner] for learner in analysis.learners if learner in relief}
    return Readings(bands, ordered, likeness)


@dataclass(frozen=True)
class Report:
    """Everything the report shows."""

    analysis: Analysis
    progress: dict[str, Any]
    champions: dict[str, Any]
    traits: Traits
    plots: dict[str, Plot]
    readings: Readings


# --- summary.json ------------------------------------------------------------------------------


def _key(measure: str) -> str:
    """A measure's key in summary.json: ROB-MBF -> ROB_MBF."""
    return measure.replace("-", "_")


def _summarise_learners(analysis: Analysis) -> dict[str, dict[str, Any]]:
    """Per learner with a finished run: Table 2's numbers (keys MBF, MBF_std, ...) and counts."""
    summary = {}
    for learner in analysis.learners:
        row = analysis.table.loc[learner]
        entry = {}
        for measure, mean, std in TABLE:
            entry[_key(measure)] = json_value(row[mean])
            if std:
                entry[_key(measure) + "_std"] = json_value(row[std])
        summary[learner] = entry | {count: int(row[count]) for count in COUNTS}
    return summary


def _test(test: stats.Test) -> dict[str, Any]:
    """One test as JSON."""
    return {
        "test": test.name,
        "statistic": json_value(test.statistic),
        "p_value": json_value(test.p_value),
        "df": list(test.df),
    }


def _summarise_tests(analysis: Analysis) -> dict[str, dict[str, Any]]:
    """Per measure: the test, statistic, p-value, post-hoc tests, and the checks behind them."""
    empty = {"test": None, "statistic": None, "p_value": None, "posthoc": []}
    untested = {_key(m): empty | {"reason": why} for m, why in analysis.untested.items()}
    return untested | {
        _key(measure): _test(comparison.test)
        | {
            "significant": comparison.significant,
            "alpha": comparison.alpha,
            "reason": comparison.reason,
            "sizes": comparison.sizes,
            "normality": {name: _test(test) for name, test in comparison.normality.items()},
            "equal_variance": comparison.equal_variance and _test(comparison.equal_variance),
            "correction": comparison.correction,
            "posthoc": [
                {"first": pair.first, "second": pair.second}
                | _test(pair.test)
                | {"p_adjusted": json_value(pair.p_adjusted), "significant": pair.significant}
                for pair in comparison.posthoc
            ],
        }
        for measure, comparison in analysis.tests.items()
    }


def _summarise_curves(found: Readings) -> dict[str, Any]:
    """Per robot: each learner's mean and band at the budget, and the learners each one's band
    lies above; the robots on which a learner's band lies above all others', and those with no
    two bands apart."""
    robots = {
        bands.robot: {
            "means": {name: json_value(mean) for name, mean in bands.means.items()},
            "bands": {name: [json_value(x) for x in band] for name, band in bands.bands.items()},
            "above": {name: list(bands.above(name)) for name in bands.bands},
            "winner": bands.winner,
        }
        for bands in found.bands
    }
    return {
        "evaluations": found.bands[0].evaluations if found.bands else None,
        "robots": robots,
        "winners": readings.winners(found.bands),
        "no_difference": readings.calm(found.bands),
    }


def _summarise_landscape(report: Report) -> dict[str, Any]:
    """The plane, and per learner the landscape's lowest and highest point and its MBF's rank
    correlation with each trait; per pair of learners, the rank correlation of their MBF."""
    found = report.readings
    learners = {
        name: {
            "min": json_value(relief.minimum),
            "max": json_value(relief.maximum),
            "span": json_value(relief.span),
            "traits": {trait: _test(test) for trait, test in relief.traits.items()},
        }
        for name, relief in found.relief.items()
    }
    likeness = {f"{a}/{b}": _test(test) for (a, b), test in found.likeness.items()}
    plane_ = {"traits": list(report.traits.axes), "scale": report.traits.scale}
    return plane_ | {"learners": learners, "likeness": likeness, "note": found.note or None}


def summary(report: Report) -> dict[str, Any]:
    """summary.json: the experiment, its progress, Table 2, the tests, the readings of the
    curves and the landscape, champions, figures."""
    analysis = report.analysis
    return {
        "experiment": analysis.experiment,
        "sources": list(analysis.sources),
        "progress": report.progress,
        "learners": _summarise_learners(analysis),
        "tests": _summarise_tests(analysis),
        "curves": _summarise_curves(report.readings),
        "champions": report.champions,
        "landscape": _summarise_landscape(report),
        "figures": {name: plot.path or None for name, plot in report.plots.items()},
    }


# --- the text ----------------------------------------------------------------------------------


def _p(p: float) -> str:
    """A p-value for a table cell."""
    return "< 0.001" if p < 0.001 else number(p, 3)


def _p_text(p: float) -> str:
    """A p-value in a sentence."""
    return "p < 0.001" if p < 0.001 else f"p = {number(p, 3)}"


def _statistic(test: stats.Test) -> str:
    """E.g. 'F(2, 57) = 1.23, p = 0.301'."""
    symbol = stats.TESTS[test.name][1]
    df = f"({', '.join(map(str, test.df))})" if test.df else ""
    return f"{symbol}{df} = {number(test.statistic, 3)}, {_p_text(test.p_value)}"


def _labels(learners: Iterable[str]) -> str:
    """The learners as the paper names them, comma-separated."""
    return ", ".join(map(learner_label, learners))


def _experiment_blocks(analysis: Analysis, done: dict[str, Any]) -> list[Block]:
    """The experiment's configuration and progress, partial runs listed."""
    section = analysis.experiment
    facts = [
        f"Learners: {_labels(learner_order(section['learners']))}",
        f"Robots ({len(section['robots'])}): {', '.join(section['robots'])}",
        f"Repetitions: {section['repetitions']}; budget: {section['budget']} evaluations per "
        f"run; trial: {section['trial_seconds']:g} s; seed: {section['seed']}",
    ]
    if section.get("preset"):
        facts.insert(0, f"Preset: {section['preset']}")
    if analysis.physics:
        facts.append(physics_fact(analysis.physics))
    if analysis.sources:
        facts.insert(0, f"Results: {', '.join(analysis.sources)}")
    if done["status"] == "complete":
        status = f"Complete: all {done['expected_runs']} runs finished."
    else:
        status = (
            f"Incomplete (still running, or stopped): {done['finished_runs']} of "
            f"{done['expected_runs']} runs finished, {done['partial_runs']} partial, "
            f"{done['not_started_runs']} not started. Only finished runs are measured, "
            f"tested and drawn."
        )
    rows = tuple(
        (learner_label(learner), *(str(counts[key]) for key in PROGRESS))
        for learner, counts in done["learners"].items()
    )
    blocks: list[Block] = [
        Heading("Experiment"),
        Items(tuple(facts)),
        Heading("Progress"),
        Text(status),
        Table(("learner", "finished", "partial", "not started", "expected"), rows),
    ]
    left_out = [name for name in done["learners"] if name not in analysis.learners]
    if left_out:
        blocks.append(Text(f"Without a finished run, left out below: {_labels(left_out)}."))
    partial = done["partial"]
    if partial:
        budget = section["budget"]
        listed = tuple(
            (
                learner_label(run["learner"]),
                run["robot"],
                str(run["repetition"]),
                f"{run['evaluations']} of {budget}",
            )
            for run in partial[:LISTED_PARTIAL]
        )
        blocks += [
            Text(f"Partial runs ({len(partial)}), left out of every measure:"),
            Table(("learner", "robot", "repetition", "evaluations done"), listed),
        ]
        if len(partial) > LISTED_PARTIAL:
            more = len(partial) - LISTED_PARTIAL
            blocks.append(Text(f"... and {more} more (summary.json lists them all)."))
    return blocks


def _cell(row: pd.Series, mean: str, std: str | None, digits: int) -> str:
    """'4.11 ± 0.73', or the mean alone where the paper gives no std."""
    value = number(row[mean], digits)
    return f"{value} ± {number(row[std], digits)}" if std else value


def _table_blocks(analysis: Analysis) -> list[Block]:
    """Table 2: the six measures per learner, with the test used and its p-value."""
    blocks: list[Block] = [Heading("1. Measures per learner (the paper's Table 2)")]
    if analysis.table is None:
        return [*blocks, Text(f"No measures: {NOTHING}.")]
    blocks.append(
        Text(
            f"Over the robots with a finished run: MBF (mean best fitness, {UNIT}) and AES "
            "(average evaluations to solution) as mean ± std over robots; ROB-MBF and ROB-AES "
            "the variance over robots of the per-robot MBF and AES; CON-MBF and CON-AES the "
            "per-robot std over runs, as mean ± std over robots. p: the test named (section 2)."
        )
    )
    rows = []
    for measure, mean, std in TABLE:
        digits = 2 if measure.endswith("MBF") else 1
        cells = [
            _cell(analysis.table.loc[learner], mean, std, digits) for learner in analysis.learners
        ]
        comparison = analysis.tests.get(measure)
        test = (
            (comparison.test.title, _p(comparison.test.p_value))
            if comparison
            else ("not tested", "")
        )
        rows.append((measure, *cells, *test))
    counts = [
        f"{analysis.table.loc[learner, 'robots']} / {analysis.table.loc[learner, 'runs']}"
        for learner in analysis.learners
    ]
    rows.append(("robots / runs", *counts, "", ""))
    header = ("measure", *map(learner_label, analysis.learners), "test", "p")
    return [*blocks, Table(header, tuple(rows))]


def _comparison_blocks(comparison: stats.Comparison) -> list[Block]:
    """One measure's test: what was chosen and why, the checks, the post-hoc tests."""
    verdict = "significant" if comparison.significant else "not significant"
    facts = [
        f"Test: {comparison.test.title}, {_statistic(comparison.test)}: {verdict} "
        f"at α = {comparison.alpha:g}.",
        f"Choice: {comparison.reason}.",
    ]
    if comparison.normality:
        checks = "; ".join(
            f"{learner_label(name)} {_statistic(test)}"
            for name, test in comparison.normality.items()
        )
        facts.append(f"Normality, Shapiro-Wilk: {checks}.")
    if comparison.equal_variance:
        spread = comparison.equal_variance
        facts.append(f"Equal variances, {spread.title}: {_statistic(spread)}.")
    if not comparison.posthoc:
        facts.append("Post hoc: none (the test is not significant).")
        return [Heading(comparison.measure, 3), Items(tuple(facts))]
    facts.append(
        f"Post hoc: pairwise {comparison.posthoc[0].test.title}, "
        f"{comparison.correction.capitalize()}-corrected over {len(comparison.posthoc)} pairs:"
    )
    rows = tuple(
        (
            f"{learner_label(pair.first)} vs {learner_label(pair.second)}",
            _statistic(pair.test),
            _p(pair.p_adjusted),
            "yes" if pair.significant else "no",
        )
        for pair in comparison.posthoc
    )
    header = ("pair", "test", f"p, {comparison.correction.capitalize()}", "significant")
    return [Heading(comparison.measure, 3), Items(tuple(facts)), Table(header, rows)]


def _statistics_blocks(analysis: Analysis) -> list[Block]:
    """How each measure was tested, and the outcome."""
    blocks: list[Block] = [
        Heading("2. Statistics"),
        Text(
            "Per measure, one value per robot and learner. For MBF, AES, CON-MBF and CON-AES, "
            "Shapiro-Wilk normality per learner and a Brown-Forsythe (median-centred Levene) "
            "equal-variance check decide between one-way ANOVA (both hold) and Kruskal-Wallis "
            "(either fails). ROB-MBF and ROB-AES, variances, are compared by a Brown-Forsythe "
            "test. A significant result gets pairwise post-hoc tests, Bonferroni-corrected."
        ),
    ]
    untested = [Text(f"{m} not tested: {why}.") for m, why in analysis.untested.items()]
    return (
        blocks
        + untested
        + [
            block
            for comparison in analysis.tests.values()
            for block in _comparison_blocks(comparison)
        ]
    )


def _band(mean: float, band: tuple[float, float]) -> str:
    """'4.82 [3.91, 5.73]'."""
    return f"{number(mean, 2)} [{number(band[0], 2)}, {number(band[1], 2)}]"


def _reading(bands: readings.Bands) -> str:
    """A robot's bands in words: who lies above whom, or that no two are apart."""
    if bands.winner:
        return f"{learner_label(bands.winner)} above all others"
    if not bands.apart:
        return "no two bands apart"
    return "; ".join(
        f"{learner_label(name)} above {_labels(bands.above(name))}"
        for name in bands.bands
        if bands.above(name)
    )


def _curve_blocks(analysis: Analysis, found: Readings) -> list[Block]:
    """Section 3's reading: each robot's bands at the budget, and who outperforms where."""
    if not found.bands:
        return []
    end = found.bands[0].evaluations
    items = []
    won = readings.winners(found.bands)
    for learner in analysis.learners:
        if learner in won:
            items.append(f"{learner_label(learner)} above all others: {', '.join(won[learner])}")
    items.append(f"No two bands apart: {', '.join(readings.calm(found.bands)) or 'none'}")
    mixed = [f"{b.robot} ({_reading(b)})" for b in found.bands if b.apart and not b.winner]
    if mixed:
        items.append(f"Apart, no learner above all others: {', '.join(mixed)}")
    header = ("robot", *map(learner_label, analysis.learners), "reading")
    rows = tuple(
        (
            bands.robot,
            *(
                _band(bands.means[name], bands.bands[name]) if name in bands.means else "-"
                for name in analysis.learners
            ),
            _reading(bands),
        )
        for bands in found.bands
    )
    return [
        Text(
            f"Read as the paper reads its curves: two learners differ on a robot where their 95 % "
            f"bands do not overlap, here at the budget ({end} evaluations). Mean best fitness "
            f"[band], {UNIT}:"
        ),
        Table(header, rows),
        Items(tuple(items)),
    ]


def _correlation(test: stats.Test) -> str:
    """'ρ = 0.41 (p = 0.241)'."""
    return f"ρ = {number(test.statistic, 2)} ({_p_text(test.p_value)})"


def _landscape_blocks(analysis: Analysis, traits: Traits, found: Readings) -> list[Block]:
    """Section 4's reading: each learner's relief and leanings, and the learners' likeness."""
    if not found.relief:
        return [Text(f"No reading of the landscape: {found.note}.")] if found.note else []
    x, y = traits.axes
    header = ("learner", "lowest", "highest", "highest − lowest", f"MBF ~ {x}", f"MBF ~ {y}")
    rows = tuple(
        (
            learner_label(name),
            number(relief.minimum, 2),
            number(relief.maximum, 2),
            number(relief.span, 2),
            _correlation(relief.traits[x]),
            _correlation(relief.traits[y]),
        )
        for name, relief in found.relief.items()
    )
    pairs = "; ".join(
        f"{learner_label(a)} and {learner_label(b)} {_correlation(test)}"
        for (a, b), test in found.likeness.items()
    )
    return [
        Text(
            f"The landscape's lowest and highest point ({UNIT}), and the rank correlation "
            "(Spearman) of the robots' MBF with each trait of the plane (positive: faster "
            "where the trait is higher):"
        ),
        Table(header, rows),
        Text(
            "Whether two learners do well on the same robots, the rank correlation of their "
            f"per-robot MBF: {pairs}."
        ),
    ]


def _figure_blocks(report: Report) -> list[Block]:
    """Sections 3 and 4: learning curves and the fitness landscape, each with its reading."""
    plots, traits = report.plots, report.traits
    x, y = traits.axes
    return [
        Heading("3. Learning curves"),
        *plot_blocks(plots["learning_curves"]),
        *_curve_blocks(report.analysis, report.readings),
        Heading("4. Fitness landscape"),
        Text(
            f"Each robot is a point in the plane of two traits, {x} × {y}; the landscape is "
            f"the Gaussian-weighted mean (σ = {SIGMA}) of the robots' MBF. Another pair: "
            "lsevo report ... --traits X,Y."
        ),
        *plot_blocks(plots["landscape"]),
        *_landscape_blocks(report.analysis, traits, report.readings),
    ]


def _ranking_rows(
    ranking: dict[str, Any], cell: Callable[[dict], str]
) -> tuple[tuple[str, ...], ...]:
    """One row per learner, then one for all learners: the ranked robots' cells."""

    def row(name: str, entries: list[dict], overall: bool) -> tuple[str, ...]:
        cells = [
            cell(e) + (f" ({learner_label(e['learner'])})" if overall else "") for e in entries
        ]
        return (name, *cells, *[""] * (CHAMPIONS - len(cells)))

    rows = [
        row(learner_label(learner), entries, False)
        for learner, entries in ranking["learners"].items()
    ]
    return (*rows, row("all learners", ranking["overall"], True))


def _champion_blocks(best: dict[str, Any]) -> list[Block]:
    """Section 5: the fastest robots, by top speed and by MBF, per learner and overall."""
    blocks: list[Block] = [Heading("5. Champions")]
    if not best["top_speed"]["overall"]:
        return [*blocks, Text(f"No champions: {NOTHING}.")]
    header = ("learner", *(f"#{rank}" for rank in range(1, CHAMPIONS + 1)))
    speed = _ranking_rows(best["top_speed"], lambda e: f"{e['robot']} {e['fitness']:.2f} {UNIT}")
    mbf = _ranking_rows(best["mbf"], lambda e: f"{e['robot']} {e['MBF']:.2f} {UNIT}")
    return [
        *blocks,
        Text("Fastest robots by top speed: the best single trial of any finished run."),
        Table(header, speed),
        Text("Fastest robots by MBF: the mean over runs of a run's best fitness."),
        Table(header, mbf),
    ]


def document(report: Report) -> list[Block]:
    """The whole report as blocks."""
    return [
        Heading(TITLE, 1),
        *_experiment_blocks(report.analysis, report.progress),
        *_table_blocks(report.analysis),
        *_statistics_blocks(report.analysis),
        *_figure_blocks(report),
        *_champion_blocks(report.champions),
        *_gait_blocks(report.plots),
        Heading("6. The robots"),
        *plot_blocks(report.plots["suite"]),
    ]


def write(
    results: pd.DataFrame,
    manifest: dict,
    out: str | Path,
    axes: Sequence[str] = AXES,
    sources: Sequence[str] = (),
    gaits: bool = False,
) -> list[Path]:
    """Write report.md, index.html, summary.json and figures/*.png into `out`; their paths.
    With `gaits`, also figures/gait-K.gif, the top-speed champions walking (`gait_plots`).

    ValueError for bad results (see `lsevo.analysis.measures.runs`), an unknown pair of traits or an
    `out` that is a file. Every file is written atomically (`lsevo.analysis.document.write_report`).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} is a file, not a report directory; use another --out")
    analysis = analyse(results, manifest, [str(source) for source in sources])
    traits = plane(analysis.experiment["robots"], axes)
    out.mkdir(parents=True, exist_ok=True)
    plots, best = draw(analysis, traits, out), champions(analysis)
    if gaits:
        plots |= gait_plots(analysis, best, manifest, out)
    report = Report(analysis, progress(analysis), best, traits, plots, read(analysis, traits))
    return write_report(out, TITLE, document(report), summary(report), plots)
