"""Tests of lsevo.analysis.stats: the choice of test, and p-values against scipy called directly."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from lsevo.analysis import stats

# 20 evenly spaced quantiles: samples shaped exactly like their distribution.
QUANTILES = (np.arange(20) + 0.5) / 20
NORMAL = scipy_stats.norm.ppf(QUANTILES)
SKEWED = scipy_stats.lognorm.ppf(QUANTILES, s=1.5)  # long right tail: not normal


def test_normal_equal_variances_use_anova():
    groups = {"bo": NORMAL, "nipes": NORMAL + 0.3, "revde": NORMAL + 2.0}
    result = stats.compare_means(groups, "MBF")
    assert all(test.p_value > 0.05 for test in result.normality.values())
    assert result.equal_variance.p_value > 0.05
    assert result.test.name == "f_oneway" and result.test.df == (2, 57)
    assert "Brown-Forsythe accepts equal variances" in result.reason
    assert "one-way ANOVA" in result.reason
    assert result.test.p_value == pytest.approx(scipy_stats.f_oneway(*groups.values()).pvalue)
    assert result.significant
    # Post hoc: Student t-tests, Bonferroni over the 3 pairs.
    pairs = {(pair.first, pair.second): pair for pair in result.posthoc}
    assert list(pairs) == [("bo", "nipes"), ("bo", "revde"), ("nipes", "revde")]
    for (first, second), pair in pairs.items():
        p = scipy_stats.ttest_ind(groups[first], groups[second]).pvalue
        assert pair.test.name == "ttest_ind"
        assert pair.test.p_value == pytest.approx(p)
        assert pair.p_adjusted == pytest.approx(min(1.0, 3 * p))
    assert not pairs[("bo", "nipes")].significant and pairs[("bo", "revde")].significant


def test_non_normal_data_switch_to_kruskal_wallis():
    groups = {"bo": SKEWED, "nipes": SKEWED + 2, "revde": SKEWED + 0.1}
    result = stats.compare_means(groups, "AES")
    assert result.normality["bo"].p_value <= 0.05
    assert result.normality["bo"].p_value == pytest.approx(scipy_stats.shapiro(SKEWED).pvalue)
    assert result.test.name == "kruskal"
    assert "Shapiro-Wilk rejects normality" in result.reason and "Kruskal-Wallis" in result.reason
    assert result.test.p_value == pytest.approx(scipy_stats.kruskal(*groups.values()).pvalue)
    assert result.significant and len(result.posthoc) == 3
    for pair in result.posthoc:
        p = scipy_stats.mannwhitneyu(
            groups[pair.first], groups[pair.second], alternative="two-sided"
        ).pvalue
        assert pair.test.name == "mannwhitneyu"
        assert pair.test.p_value == pytest.approx(p)
        assert pair.p_adjusted == pytest.approx(min(1.0, 3 * p))


def test_unequal_variances_switch_to_kruskal_wallis():
    groups = {"bo": NORMAL, "nipes": 10 * NORMAL}
    result = stats.compare_means(groups)
    levene = scipy_stats.levene(NORMAL, 10 * NORMAL, center="median")
    assert result.equal_variance.p_value == pytest.approx(levene.pvalue)
    assert levene.pvalue < 0.05
    assert "Brown-Forsythe rejects equal variances" in result.reason
    assert result.test.name == "kruskal"


def test_no_posthoc_without_a_significant_difference():
    result = stats.compare_means({"bo": NORMAL, "nipes": NORMAL[::-1] + 0.01})
    assert not result.significant and result.posthoc == ()


def test_too_few_values_to_check_normality():
    result = stats.compare_means({"bo": [1.0, 2.0], "nipes": [3.0, 4.0, 5.0, np.nan]})
    assert result.sizes == {"bo": 2, "nipes": 3}  # the NaN is dropped
    assert list(result.normality) == ["nipes"]
    assert result.reason.startswith("too few values to check normality for bo -> ")
    assert result.test.name == "kruskal"


def test_the_reason_calls_groups_by_the_names_given():
    groups = {"bo": SKEWED, "nipes": SKEWED + 2, "revde": SKEWED + 0.1}
    result = stats.compare_means(groups, "AES", name=str.upper)
    p = scipy_stats.shapiro(SKEWED).pvalue
    assert result.reason.startswith(f"Shapiro-Wilk rejects normality for BO (p = {p:.3g})")
    assert list(result.normality) == ["bo", "nipes", "revde"]  # the keys stay the groups' own
    small = stats.compare_means({"bo": [1.0, 2.0], "nipes": [3.0, 4.0, 5.0]}, name=str.upper)
    assert "too few values to check normality for BO -> " in small.reason


def test_too_small_groups_are_a_value_error():
    with pytest.raises(ValueError, match=r"'nipes': 1"):
        stats.compare_means({"bo": [1.0, 2.0], "nipes": [3.0, np.nan]}, "MBF")
    with pytest.raises(ValueError, match="at least 2 groups"):
        stats.compare_variances({"bo": [1.0, 2.0, 3.0]})


def test_variances_of_two_values_a_group_are_undefined_not_different():
    # With two values a group, both deviations from the median are equal: Levene's W divides
    # by zero (scipy: W = inf, p = 0). It is reported as undefined and never significant.
    groups = {"bo": [1.0, 3.0], "nipes": [2.0, 12.0], "revde": [5.0, 5.5]}
    with np.errstate(divide="raise"):
        result = stats.compare_variances(groups, "ROB-MBF")
    assert np.isnan(result.test.statistic) and np.isnan(result.test.p_value)
    assert not result.significant and result.posthoc == ()
    assert "undefined" in result.reason
    with np.errstate(divide="ignore"):
        assert scipy_stats.levene(*groups.values()).pvalue == 0.0  # what scipy alone says


def test_compare_variances():
    groups = {"bo": NORMAL, "nipes": 4 * NORMAL, "revde": 1.2 * NORMAL}
    result = stats.compare_variances(groups, "ROB-AES")
    assert result.test.name == "brown-forsythe" and result.test.df == (2, 57)
    assert result.reason.startswith("variances compared by Brown-Forsythe (Levene")
    expected = scipy_stats.levene(*groups.values(), center="median")
    assert result.test.statistic == pytest.approx(expected.statistic)
    assert result.test.p_value == pytest.approx(expected.pvalue)
    assert result.normality == {} and result.equal_variance is None
    assert result.significant
    pairs = {(pair.first, pair.second): pair for pair in result.posthoc}
    p = scipy_stats.levene(NORMAL, 4 * NORMAL, center="median").pvalue
    assert pairs[("bo", "nipes")].p_adjusted == pytest.approx(min(1.0, 3 * p))
    assert pairs[("bo", "nipes")].significant and not pairs[("bo", "revde")].significant
    mean_centred = stats.compare_variances(groups, center="mean")
    assert mean_centred.test.name == "levene"
    assert mean_centred.test.p_value == pytest.approx(
        scipy_stats.levene(*groups.values(), center="mean").pvalue
    )


def test_compare_learners_runs_the_six_tests():
    robots = [f"r{i}" for i in range(20)]
    columns = {
        "mbf": {"bo": NORMAL + 4, "nipes": 2 * NORMAL + 4},
        "aes": {"bo": 150 + 10 * NORMAL, "nipes": 170 + 20 * SKEWED},
        "mbf_std": {"bo": 0.6 + 0.1 * NORMAL, "nipes": 1.2 + 0.1 * NORMAL},
        "aes_std": {"bo": 80 + NORMAL, "nipes": 75 + NORMAL},
    }
    frames = [
        pd.DataFrame(
            {column: values[learner] for column, values in columns.items()},
            index=pd.MultiIndex.from_product([[learner], robots], names=["learner", "robot"]),
        )
        for learner in ("bo", "nipes")
    ]
    results = stats.compare_learners(pd.concat(frames))
    assert list(results) == ["MBF", "AES", "ROB-MBF", "ROB-AES", "CON-MBF", "CON-AES"]
    assert results["MBF"].test.name == "kruskal"  # unequal variances (std 1 vs 2)
    assert results["AES"].test.name == "kruskal"  # skewed
    assert results["ROB-MBF"].test.name == "brown-forsythe"
    assert results["CON-MBF"].test.name == "f_oneway" and results["CON-MBF"].significant
    assert results["MBF"].test.p_value == pytest.approx(
        scipy_stats.kruskal(NORMAL + 4, 2 * NORMAL + 4).pvalue
    )
    assert all(result.sizes == {"bo": 20, "nipes": 20} for result in results.values())


def test_rank_test_is_scipys_two_sided_mann_whitney_exact_for_small_samples():
    apart = stats.rank_test([5.0, 6, 7, 8, 9], [0.0, 1, 2, 3, np.nan, 4])
    # Every value of the first above every value of the second: U = 25 of 5 x 5 pairs, and
    # the exact two-sided p is 2 / C(10, 5), the two extreme orderings of 252.
    assert apart.name == "mannwhitneyu" and apart.statistic == 25.0
    assert apart.p_value == pytest.approx(2 / 252)
    first, second = NORMAL[:12] + 0.4, SKEWED[::2]
    expected = scipy_stats.mannwhitneyu(first, second, alternative="two-sided")
    assert stats.rank_test(first, second).p_value == pytest.approx(expected.pvalue)
    with pytest.raises(ValueError, match="sizes 0, 2"):
        stats.rank_test([np.nan], [1.0, 2.0])


def test_vargha_delaney_counts_the_pairs():
    # pairs (x, y) with x in the first: 3 > 1, 3 > 2, 3 = 3; 1 = 1, 1 < 2, 1 < 3
    assert stats.vargha_delaney([3.0, 1.0], [1.0, 2.0, 3.0, np.nan]) == pytest.approx(3 / 6)
    assert stats.vargha_delaney([3.0, 2.5], [1.0, 2.0, 3.0]) == pytest.approx(4.5 / 6)
    assert stats.vargha_delaney([5.0, 6.0], [1.0, 2.0]) == 1.0
    first, second = NORMAL + 0.3, SKEWED
    u = scipy_stats.mannwhitneyu(first, second).statistic
    assert stats.vargha_delaney(first, second) == pytest.approx(u / (len(first) * len(second)))


def test_holm_steps_down_and_stays_monotone():
    # sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> 0.06
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    adjusted = stats.holm([0.5, np.nan, 0.2])  # m = 2: NaN is no test
    assert adjusted[0] == pytest.approx(0.5) and adjusted[2] == pytest.approx(0.4)
    assert np.isnan(adjusted[1])
    assert stats.holm([0.9, 0.8]) == [1.0, 1.0] and stats.holm([]) == []
    p = np.linspace(0.001, 0.2, 7)
    bonferroni = np.minimum(1, 7 * p)
    assert np.all(np.asarray(stats.holm(p)) <= bonferroni + 1e-15)
