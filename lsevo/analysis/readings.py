"""What the paper reads off its figures, computed, so that a report can state it and a
reproduction can check it.

Learning curves: the paper calls two learners different on a robot where their 95 % bands do
not overlap, and names the robots on which one learner outperforms both others (`final_bands`,
at the budget). The landscape: it compares the learners' relief, the spread between the
landscape's lowest and highest point (`relief`), the traits a learner's fitness leans towards
(its MBF's rank correlation with each trait of the plane) and which learners "perform well on
similar types of morphologies" (`likeness`: the rank correlation of two learners' per-robot
MBF).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import pandas as pd

from lsevo.analysis import stats
from lsevo.analysis.landscape import AXES, Scale, landscape


@dataclass(frozen=True)
class Bands:
    """One robot's learning curves at one number of evaluations: each learner's mean best fitness
    so far and its 95 % band (lower, upper). Two learners differ where their bands do not
    overlap; a band that is not defined (NaN: a single run) overlaps every band."""

    robot: str
    evaluations: int
    means: dict[str, float]
    bands: dict[str, tuple[float, float]]

    def above(self, learner: str) -> tuple[str, ...]:
        """The learners whose band lies wholly below `learner`'s, in the bands' order."""
        lower = self.bands[learner][0]
        return tuple(other for other, (_, upper) in self.bands.items() if upper < lower)

    @property
    def winner(self) -> str | None:
        """The learner whose band lies above every other learner's band, if one does."""
        others = len(self.bands) - 1
        return next((x for x in self.bands if others and len(self.above(x)) == others), None)

    @property
    def apart(self) -> bool:
        """Whether the bands of any two learners do not overlap."""
        return any(self.above(learner) for learner in self.bands)


def final_bands(curves: pd.DataFrame, learners: Sequence[str] | None = None) -> list[Bands]:
    """Each robot's `Bands` at its curves' last number of evaluations (the budget).

    `curves` is `lsevo.analysis.measures.learning_curves`; robots in its order, learners in
    `learners`' order (default: the curves' order).
    """
    order = list(curves["learner"].unique()) if learners is None else list(learners)
    out = []
    for robot, rows in curves.groupby("robot", sort=False):
        end = int(rows["evaluations"].max())
        last = rows[rows["evaluations"] == end].set_index("learner")
        present = [learner for learner in order if learner in last.index]
        means = {learner: float(last.at[learner, "mean"]) for learner in present}
        bands = {
            learner: (float(last.at[learner, "lower"]), float(last.at[learner, "upper"]))
            for learner in present
        }
        out.append(Bands(str(robot), end, means, bands))
    return out


def winners(bands: Sequence[Bands]) -> dict[str, list[str]]:
    """Per learner that is some robot's winner, those robots, in `bands`' order."""
    out: dict[str, list[str]] = {}
    for robot in bands:
        if robot.winner:
            out.setdefault(robot.winner, []).append(robot.robot)
    return out


def calm(bands: Sequence[Bands]) -> list[str]:
    """The robots on which no two learners' bands are apart."""
    return [robot.robot for robot in bands if not robot.apart]


@dataclass(frozen=True)
class Relief:
    """A learner's landscape over two traits: its lowest and highest interpolated MBF, and the
    rank correlation of the robots' MBF with each trait (positive: faster where it is high)."""

    learner: str
    minimum: float
    maximum: float
    traits: dict[str, stats.Test]

    @property
    def span(self) -> float:
        """Highest minus lowest point: how much the landscape's height varies."""
        return self.maximum - self.minimum


def relief(
    robots: pd.DataFrame,
    traits: pd.DataFrame,
    axes: tuple[str, str] = AXES,
    scale: Scale = "natural",
) -> dict[str, Relief]:
    """Each learner's `Relief`, from `robot_measures` (robots with no MBF left out, and learners
    with none) and the experiment robots' trait table (`lsevo.analysis.landscape.robot_traits`);
    the landscape is the one the report draws (`lsevo.analysis.landscape.landscape`, the same
    plane and scale)."""
    out = {}
    for learner, rows in robots.groupby(level="learner", sort=False):
        mbf = rows.droplevel("learner")["mbf"].dropna()
        if mbf.empty:
            continue
        surface = landscape(mbf, traits, axes, scale)
        leanings = {
            trait: stats.rank_correlation(mbf.to_numpy(), traits.loc[mbf.index, trait].to_numpy())
            for trait in axes
        }
        out[str(learner)] = Relief(str(learner), surface.minimum, surface.maximum, leanings)
    return out


def likeness(robots: pd.DataFrame, learners: Sequence[str]) -> dict[tuple[str, str], stats.Test]:
    """For each pair of `learners` (in their order), the rank correlation of their per-robot MBF
    over the robots both have one for: high where the two do well on the same robots."""
    mbf = robots["mbf"].unstack("learner")
    return {
        (first, second): stats.rank_correlation(mbf[first].to_numpy(), mbf[second].to_numpy())
        for first, second in combinations(learners, 2)
    }
