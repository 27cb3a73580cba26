"""The paper's Table 2 beside lsevo's, per preset, and a verdict on each of the paper's findings;
then its readings of its learning curves, landscape and champions beside each report's.

    python experiments/table2.py docs/reproduction/paper/report-r5 \
        docs/reproduction/paper-code/report-r5 --out docs/reproduction/table2.md

Each argument is a report directory of `lsevo report` (its summary.json); the table gives the
paper's value and each report's for every measure and learner, the p-value of each test, and
the paper's findings about the learners each with the verdict of each report: whether the same
test and post-hoc comparisons find the same thing at the same alpha, and the p-values that
decide it. Then the paper's reading of its learning curves robot by robot (which learner's
95 % band lies above both others', or no difference) beside each report's (section 3 of the
report, the same rule at the budget); its claims about the landscape (section 4: which learners
do well on the same robots, whose landscape varies most, NIPES's leaning to many joints) with
each report's numbers; and its fastest robots beside each report's. The paper's values are
those of its Table 2 and its text (van Diggelen, Ferrante and Eiben, GECCO 2021, section 4).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ALPHA = 0.05
LEARNERS = ("bo", "nipes", "revde")
LABELS = {"bo": "BO", "nipes": "NIPES", "revde": "RevDE"}
MEASURES = ("MBF", "AES", "ROB_MBF", "ROB_AES", "CON_MBF", "CON_AES")
DIGITS = {"MBF": 2, "AES": 0, "ROB_MBF": 2, "ROB_AES": 0, "CON_MBF": 2, "CON_AES": 0}

# The paper's Table 2: per measure, each learner's (mean, std or None), and the p-value as printed.
PAPER: dict[str, tuple[dict[str, tuple[float, float | None]], str]] = {
    "MBF": ({"bo": (4.11, 0.73), "nipes": (4.40, 1.0), "revde": (4.12, 0.77)}, "0.48"),
    "AES": ({"bo": (149, 10), "nipes": (171, 21), "revde": (151, 13)}, "<= 0.001 (Kruskal-Wallis)"),
    "ROB_MBF": ({"bo": (0.54, None), "nipes": (1.0, None), "revde": (0.63, None)}, "0.48"),
    "ROB_AES": ({"bo": (96, None), "nipes": (456, None), "revde": (173, None)}, "<= 0.001"),
    "CON_MBF": ({"bo": (0.66, 0.16), "nipes": (1.24, 0.70), "revde": (0.86, 0.28)}, "<= 0.001"),
    "CON_AES": ({"bo": (83, 9), "nipes": (75, 9), "revde": (85, 6)}, "<= 0.001"),
}


# The paper's reading of its learning curves (section 4): the robots on which a learner's band
# lies above both others', and those with no difference; it names 15 of its 20 robots.
PAPER_WINNERS = {
    "nipes": ("babyb", "longleg", "penguin", "pentapod", "snake", "tinlicker"),
    "bo": ("turtle",),
}
PAPER_CALM = ("babya", "gecko", "insect", "linkin", "spider", "stingray", "ww", "zappa")
# Its champions: the fastest robots by top speed and by MBF (cm/s).
PAPER_CHAMPIONS = {
    "top_speed": (("snake", 17.76), ("insect", 14.71), ("spider", 14.33)),
    "mbf": (("snake", 6.07), ("pentapod", 5.93), ("spider", 5.86)),
}
RANKINGS = {"top_speed": ("fitness", "Fastest by top speed"), "mbf": ("MBF", "Fastest by MBF")}


@dataclass(frozen=True)
class Finding:
    """A claim of the paper: `measure` differs (or, `differs` False, does not) between the
    learners; with `higher`, NIPES's is higher (True) or lower (False) than both BO's and
    RevDE's, each post-hoc comparison significant."""

    text: str
    measure: str
    differs: bool
    higher: bool | None = None


FINDINGS = (
    Finding("No difference in MBF between the learners", "MBF", differs=False),
    Finding("NIPES's AES higher than BO's and RevDE's", "AES", differs=True, higher=True),
    Finding("NIPES's ROB-AES higher than BO's and RevDE's", "ROB_AES", differs=True, higher=True),
    Finding("NIPES's CON-MBF higher than BO's and RevDE's", "CON_MBF", differs=True, higher=True),
    Finding("NIPES's CON-AES lower than BO's and RevDE's", "CON_AES", differs=True, higher=False),
)


def _p(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _is(p: float) -> str:
    """'p < 0.001' or 'p = 0.019'."""
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def _value(mean: float, std: float | None, digits: int) -> str:
    text = f"{mean:.{digits}f}"
    return text if std is None else f"{text} ± {std:.{digits}f}"


def _pair(test: dict[str, Any], other: str) -> dict[str, Any] | None:
    """The post-hoc comparison of NIPES with `other`, if the test made one."""
    for pair in test.get("posthoc", []):
        if {pair["first"], pair["second"]} == {"nipes", other}:
            return pair
    return None


def _corrected(pair: dict[str, Any]) -> float:
    """A post-hoc pair's p-value after the correction."""
    return pair.get("p_adjusted", pair["p_value"])


def _named(pair: dict[str, Any]) -> str:
    """'NIPES vs RevDE, p = 0.054 (corrected)'."""
    return f"{LABELS[pair['first']]} vs {LABELS[pair['second']]}, {_is(_corrected(pair))}"


def _pairs_apart(test: dict[str, Any]) -> str:
    """Which post-hoc pairs differ after correction, or that none does and the closest."""
    pairs = test.get("posthoc", [])
    if not pairs:
        return "no post-hoc comparison"
    apart = [pair for pair in pairs if pair["significant"]]
    if apart:
        return "apart after correction: " + "; ".join(map(_named, apart))
    return f"no pair apart after correction; the closest {_named(min(pairs, key=_corrected))}"


def verdict(summary: dict[str, Any], finding: Finding) -> str:
    """'holds' or 'does not hold', and the p-values that decide it."""
    test = summary["tests"][finding.measure]
    overall = _is(test["p_value"])
    if not finding.differs:
        if not test["significant"]:
            return f"holds ({overall})"
        return f"does not hold ({overall}; {_pairs_apart(test)})"
    if not test["significant"]:
        return f"does not hold ({overall}, not significant)"
    values = summary["learners"]
    reasons, holds = [overall], True
    for other in ("bo", "revde"):
        pair = _pair(test, other)
        side = values["nipes"][finding.measure] > values[other][finding.measure]
        if pair is None:
            return f"does not hold ({overall}; no post-hoc comparison with {LABELS[other]})"
        adjusted = _corrected(pair)
        holds &= bool(pair["significant"]) and side == finding.higher
        way = "higher" if side else "lower"
        reasons.append(f"vs {LABELS[other]}: {way}, {_is(adjusted)} (corrected)")
    return ("holds" if holds else "does not hold") + f" ({'; '.join(reasons)})"


def _section(title: str, intro: str, columns: list[str], reports: dict[str, Any]) -> list[str]:
    """A section's heading, its introduction and its table's header: `columns`, then one
    column per report."""
    names = [*columns, *reports]
    return [title, "", intro, "", "| " + " | ".join(names) + " |", "|" + "---|" * len(names)]


def paper_reading(robot: str) -> str:
    """What the paper says of a robot's learning curves."""
    for learner, robots in PAPER_WINNERS.items():
        if robot in robots:
            return f"{LABELS[learner]} above both others"
    return "no difference" if robot in PAPER_CALM else "not named"


def reading(summary: dict[str, Any], robot: str) -> str:
    """What a report's curves say of a robot, in the paper's words; '-' if it has no such robot."""
    entry = summary.get("curves", {}).get("robots", {}).get(robot)
    if entry is None:
        return "-"
    if entry["winner"]:
        return f"{LABELS.get(entry['winner'], entry['winner'])} above both others"
    if not any(entry["above"].values()):
        return "no difference"
    return "apart, none above both others"


def curve_lines(reports: dict[str, dict[str, Any]]) -> list[str]:
    """Robot by robot, the paper's reading of its curves beside each report's, and how many of
    the robots the paper names each report reads the same way."""
    robots = sorted({r for s in reports.values() for r in s.get("curves", {}).get("robots", {})})
    lines = _section(
        "## The learning curves, robot by robot",
        "Read as the paper reads its curves (its section 4): two learners differ on a robot where "
        "their 95 % bands do not overlap; 'X above both others' where X's band lies above both "
        "other learners' bands (each report's section 3, at the budget). The paper names 15 of "
        "its 20 robots.",
        ["robot", "the paper"],
        reports,
    )
    for robot in robots:
        cells = [reading(summary, robot) for summary in reports.values()]
        lines.append(f"| {robot} | {paper_reading(robot)} | " + " | ".join(cells) + " |")
    named = [robot for robot in robots if paper_reading(robot) != "not named"]
    same = [
        sum(reading(summary, robot) == paper_reading(robot) for robot in named)
        for summary in reports.values()
    ]
    lines.append(
        f"| the same as the paper's | of {len(named)} named | "
        + " | ".join(str(count) for count in same)
        + " |"
    )
    return lines


def _rho(test: dict[str, Any]) -> str:
    """'ρ = 0.82 (p = 0.004)'."""
    return f"ρ = {test['statistic']:.2f} ({_is(test['p_value'])})"


def landscape_claims(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """The paper's three claims about its landscape (section 4), each with a report's verdict
    and the numbers that decide it; empty where the report has no reading of its landscape.

    BO's and RevDE's per-robot MBF must be the most alike of the three pairs, and NIPES's
    landscape the one that varies most (the paper compares them by eye); NIPES's MBF must rise
    with the number of joints (rank correlation positive at p <= ALPHA) and more than BO's and
    RevDE's."""
    land = summary.get("landscape", {})
    relief, likeness = land.get("learners", {}), land.get("likeness", {})
    if not all(learner in relief for learner in LEARNERS) or len(likeness) < 3:
        return []
    alike = likeness["bo/revde"]["statistic"]
    others = (likeness["bo/nipes"]["statistic"], likeness["nipes/revde"]["statistic"])
    pairs = "; ".join(
        f"{' and '.join(LABELS[x] for x in pair.split('/'))} {_rho(test)}"
        for pair, test in likeness.items()
    )
    spans = {learner: relief[learner]["span"] for learner in LEARNERS}
    spread = ", ".join(f"{LABELS[x]} {spans[x]:.2f}" for x in LEARNERS)
    claims = [
        (
            "BO and RevDE do well on similar robots, NIPES less so",
            f"{_holds(alike > max(others))} (per-robot MBF: {pairs})",
        ),
        (
            "NIPES's landscape varies most between its lowest and highest point",
            f"{_holds(spans['nipes'] == max(spans.values()))} (highest − lowest: {spread} cm/s)",
        ),
    ]
    if "joints" in land.get("traits", []):
        joints = {learner: relief[learner]["traits"]["joints"] for learner in LEARNERS}
        nipes = joints["nipes"]
        most = nipes["statistic"] > max(joints[x]["statistic"] for x in ("bo", "revde"))
        leans = most and nipes["statistic"] > 0 and nipes["p_value"] <= ALPHA
        leaning = "; ".join(f"{LABELS[x]} {_rho(joints[x])}" for x in LEARNERS)
        claims.append(
            (
                "NIPES leans towards robots with many joints, more than BO and RevDE",
                f"{_holds(leans)} (MBF ~ joints: {leaning})",
            )
        )
    return claims


def _holds(true: bool) -> str:
    return "holds" if true else "does not hold"


def landscape_lines(reports: dict[str, dict[str, Any]]) -> list[str]:
    """The paper's claims about its landscape, with each report's verdict."""
    claims = {name: dict(landscape_claims(summary)) for name, summary in reports.items()}
    texts = list(dict.fromkeys(text for found in claims.values() for text in found))
    lines = _section(
        "## The landscape",
        "The paper's claims about its fitness landscape over joints × symmetry (its section 4), "
        "each with the numbers of each report's section 4: the rank correlation (Spearman) of two "
        "learners' per-robot MBF, the landscape's highest minus lowest point, and the rank "
        "correlation of a learner's MBF with the number of joints (a leaning holds where it is "
        f"positive at p <= {ALPHA}).",
        ["the paper's claim"],
        reports,
    )
    for text in texts:
        cells = [found.get(text, "-") for found in claims.values()]
        lines.append(f"| {text} | " + " | ".join(cells) + " |")
    return lines


def champion_lines(reports: dict[str, dict[str, Any]]) -> list[str]:
    """The paper's three fastest robots by top speed and by MBF beside each report's."""
    lines = _section(
        "## The champions",
        "The fastest robots over all learners (cm/s): by top speed, a run's best trial; by MBF, "
        "a learner's mean best fitness on the robot.",
        ["ranking", "the paper"],
        reports,
    )
    for ranking, (value, title) in RANKINGS.items():
        paper = ", ".join(f"{robot} {speed:.2f}" for robot, speed in PAPER_CHAMPIONS[ranking])
        cells = [
            ", ".join(
                f"{entry['robot']} {entry[value]:.2f}"
                for entry in summary["champions"][ranking]["overall"]
            )
            for summary in reports.values()
        ]
        lines.append(f"| {title} | {paper} | " + " | ".join(cells) + " |")
    return lines


def table(reports: dict[str, dict[str, Any]]) -> str:
    """The markdown page: the measures side by side, the findings and their verdicts, then the
    curves, the landscape and the champions."""
    names = list(reports)
    counts = ", ".join(
        f"{name}: {len(s['experiment']['robots'])} robots x {s['experiment']['repetitions']} "
        "repetitions"
        for name, s in reports.items()
    )
    lines = _section(
        "# The paper's Table 2 beside lsevo's",
        f"Generated by `experiments/table2.py` from the reports' summary.json ({counts}). "
        "Mean ± std over robots (ROB-: the variance over robots); p: each report's test of "
        "the learners (section 2 of its report names the test).",
        ["measure", "learner", "the paper"],
        reports,
    )
    for measure in MEASURES:
        digits, (paper, paper_p) = DIGITS[measure], PAPER[measure]
        for learner in LEARNERS:
            cells = []
            for summary in reports.values():
                row = summary["learners"][learner]
                cells.append(_value(row[measure], row.get(f"{measure}_std"), digits))
            lines.append(
                f"| {measure.replace('_', '-')} | {LABELS[learner]} | "
                f"{_value(*paper[learner], digits)} | " + " | ".join(cells) + " |"
            )
        ps = [_p(s["tests"][measure]["p_value"]) for s in reports.values()]
        lines.append(f"| | p | {paper_p} | " + " | ".join(ps) + " |")
    lines += ["", "| the paper's finding | " + " | ".join(names) + " |"]
    lines.append("|---|" + "---|" * len(names))
    for finding in FINDINGS:
        cells = [verdict(summary, finding) for summary in reports.values()]
        lines.append(f"| {finding.text} | " + " | ".join(cells) + " |")
    for part in (curve_lines, landscape_lines, champion_lines):
        lines += ["", *part(reports)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+", type=Path, help="report directories")
    parser.add_argument("--out", type=Path, required=True, help="markdown file to write")
    args = parser.parse_args(argv)
    reports = {}
    for directory in args.reports:
        path = directory / "summary.json"
        try:
            summary = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            parser.error(f"{path}: not a report's summary ({e})")
        reports[summary["experiment"].get("preset") or directory.name] = summary
    args.out.write_text(table(reports))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
