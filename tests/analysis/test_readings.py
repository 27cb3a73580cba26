"""lsevo.analysis.readings: the paper's readings of its curves and landscape, against hand-made
bands, hand-computed means and bands, scipy's Spearman correlation and the landscape itself."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from lsevo.analysis import measures, readings, stats
from lsevo.analysis.landscape import landscape, robot_traits


def bands(**learners) -> readings.Bands:
    """Bands of one robot from learner=(lower, upper); the mean is the midpoint."""
    means = {name: (low + high) / 2 for name, (low, high) in learners.items()}
    return readings.Bands("spider", 300, means, dict(learners))


def test_a_band_above_every_other_is_the_winner():
    b = bands(bo=(1.0, 2.0), nipes=(2.5, 3.0), revde=(0.0, 0.9))
    assert b.above("nipes") == ("bo", "revde")
    assert b.above("bo") == ("revde",) and b.above("revde") == ()
    assert b.winner == "nipes" and b.apart


def test_overlapping_bands_are_not_apart():
    b = bands(bo=(1.0, 2.0), nipes=(1.5, 3.0), revde=(1.9, 2.5))
    assert b.winner is None and not b.apart
    touching = bands(bo=(1.0, 2.0), nipes=(2.0, 3.0))  # sharing an end is overlapping
    assert touching.winner is None and not touching.apart


def test_apart_without_a_winner():
    b = bands(bo=(3.0, 4.0), nipes=(1.0, 2.0), revde=(2.5, 3.5))  # BO above NIPES alone
    assert b.apart and b.winner is None
    assert b.above("bo") == ("nipes",) and b.above("revde") == ("nipes",)


def test_an_undefined_band_overlaps_every_band():
    b = bands(bo=(math.nan, math.nan), nipes=(5.0, 6.0))
    assert not b.apart and b.winner is None
    assert bands(bo=(1.0, 2.0)).winner is None  # one learner outperforms no one


def results_table(fitness: dict[str, list[list[float]]]) -> pd.DataFrame:
    """A results table of one robot: learner -> each run's fitness per evaluation."""
    rows = [
        (learner, "spider", repetition, evaluation, value, False)
        for learner, runs in fitness.items()
        for repetition, run in enumerate(runs)
        for evaluation, value in enumerate(run)
    ]
    columns = ["learner", "robot", "repetition", "evaluation", "fitness", "unstable"]
    return pd.DataFrame(rows, columns=columns).assign(params=None)


def test_final_bands_are_the_curves_at_the_budget():
    fitness = {
        "bo": [[1.0, 2.0, 1.5], [0.5, 0.7, 3.0], [2.0, 1.0, 1.0]],  # bests 2, 3, 2
        "nipes": [[4.0, 5.0, 6.0], [6.0, 1.0, 1.0], [5.0, 7.0, 0.0]],  # bests 6, 6, 7
    }
    curves = measures.learning_curves(results_table(fitness), budget=3)
    (found,) = readings.final_bands(curves, ["nipes", "bo"])
    assert found.robot == "spider" and found.evaluations == 3
    assert list(found.bands) == ["nipes", "bo"]  # the order asked for
    for learner, best in {"bo": [2.0, 3.0, 2.0], "nipes": [6.0, 6.0, 7.0]}.items():
        mean, half = np.mean(best), 1.96 * np.std(best, ddof=1) / math.sqrt(3)
        assert found.means[learner] == pytest.approx(mean)
        assert found.bands[learner] == pytest.approx((mean - half, mean + half))
    assert found.winner == "nipes"


def test_rank_correlation_is_scipys_spearman():
    a, b = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), np.array([2.0, 1.0, 4.0, 3.0, 6.0, 5.0])
    test = stats.rank_correlation(a, b)
    expected = scipy_stats.spearmanr(a, b)
    assert test.name == "spearmanr" and test.title == "Spearman rank correlation"
    assert test.statistic == pytest.approx(expected.statistic)
    assert test.p_value == pytest.approx(expected.pvalue) and test.df == (4,)
    with_nan = stats.rank_correlation(np.append(a, np.nan), np.append(b, 9.0))
    assert with_nan.statistic == pytest.approx(expected.statistic)  # the pair with NaN dropped


def test_rank_correlation_is_undefined_where_ranks_say_nothing():
    assert math.isnan(stats.rank_correlation([1.0, 2.0], [2.0, 1.0]).statistic)  # 2 pairs
    assert math.isnan(stats.rank_correlation([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]).p_value)
    with pytest.raises(ValueError, match="paired values; shapes"):
        stats.rank_correlation([1.0, 2.0, 3.0], [1.0, 2.0])


ROBOTS = ["spider", "gecko", "snake", "babya", "insect"]
MBF = {
    "bo": [4.0, 5.0, 6.0, 3.0, 2.0],
    "nipes": [4.5, 5.5, 7.0, 2.0, 1.0],
    "revde": [1.0, 3.0, 2.0, 5.0, 4.0],
}


def robot_table() -> pd.DataFrame:
    """robot_measures-like rows (learner, robot) with an mbf column."""
    index = pd.MultiIndex.from_product([list(MBF), ROBOTS], names=["learner", "robot"])
    return pd.DataFrame({"mbf": np.concatenate(list(MBF.values()))}, index=index)


def test_relief_is_the_drawn_landscape_and_its_leanings():
    traits = robot_traits(ROBOTS)
    found = readings.relief(robot_table(), traits)
    assert list(found) == ["bo", "nipes", "revde"]
    for learner, values in MBF.items():
        surface = landscape(pd.Series(values, index=ROBOTS), traits)
        relief = found[learner]
        assert (relief.minimum, relief.maximum) == (surface.minimum, surface.maximum)
        assert relief.span == pytest.approx(surface.maximum - surface.minimum)
        for trait in ("joints", "symmetry"):
            expected = scipy_stats.spearmanr(values, traits.loc[ROBOTS, trait]).statistic
            assert relief.traits[trait].statistic == pytest.approx(expected)


def test_a_learner_without_an_mbf_has_no_relief():
    table = robot_table()
    table.loc["revde", "mbf"] = np.nan  # every revde run unstable: no best fitness
    assert list(readings.relief(table, robot_traits(ROBOTS))) == ["bo", "nipes"]


def test_likeness_ranks_each_pair_of_learners():
    found = readings.likeness(robot_table(), ["bo", "nipes", "revde"])
    assert list(found) == [("bo", "nipes"), ("bo", "revde"), ("nipes", "revde")]
    assert found[("bo", "nipes")].statistic == pytest.approx(1.0)  # the same order of robots
    expected = scipy_stats.spearmanr(MBF["bo"], MBF["revde"]).statistic
    assert found[("bo", "revde")].statistic == pytest.approx(expected)
