"""Statistical comparison of learners over the robot suite, as in the paper's table.

Means (MBF, AES, CON-MBF, CON-AES; one value per robot and learner): Shapiro-Wilk normality
per learner and a Levene equal-variance check decide between one-way ANOVA (both hold) and
Kruskal-Wallis (either fails, or a group is too small to check). A significant result gets
pairwise post-hoc tests with Bonferroni correction: Student t-tests after ANOVA, two-sided
Mann-Whitney U after Kruskal-Wallis.

Variances (ROB-MBF, ROB-AES): a Levene test of the per-robot values (median-centred by
default, i.e. Brown-Forsythe; df = (k - 1, N - k), (2, 57) in the paper), with pairwise
Levene tests and Bonferroni correction when significant.

Every decision is kept in the returned :class:`Comparison` so that a report can state it.

Paired values (a learner's MBF and a trait over the robots, two learners' MBF):
`rank_correlation` (Spearman).

Two conditions over several measures (an evolution's conditions, one value per run):
`rank_test` (two-sided Mann-Whitney U), its effect size `vargha_delaney` (A), and `holm`, the
family-wise correction over the measures.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
from scipy import stats

ALPHA = 0.05
Center = Literal["median", "mean"]
# measure name -> (column of robot_measures, compare the means or the variances)
MEASURES: dict[str, tuple[str, Literal["means", "variances"]]] = {
    "MBF": ("mbf", "means"),
    "AES": ("aes", "means"),
    "ROB-MBF": ("mbf", "variances"),
    "ROB-AES": ("aes", "variances"),
    "CON-MBF": ("mbf_std", "means"),
    "CON-AES": ("aes_std", "means"),
}
# Test.name (scipy's function, or the Levene variant) -> (its name in words, its statistic)
TESTS: dict[str, tuple[str, str]] = {
    "f_oneway": ("one-way ANOVA", "F"),
    "kruskal": ("Kruskal-Wallis", "H"),
    "brown-forsythe": ("Brown-Forsythe", "F"),
    "levene": ("Levene", "F"),
    "ttest_ind": ("Student t-test", "t"),
    "mannwhitneyu": ("Mann-Whitney U", "U"),
    "shapiro": ("Shapiro-Wilk", "W"),
    "spearmanr": ("Spearman rank correlation", "ρ"),
}


@dataclass(frozen=True)
class Test:
    """One test's outcome: scipy's name for it, its statistic, p-value and degrees of freedom."""

    name: str
    statistic: float
    p_value: float
    df: tuple[int, ...] = ()

    @property
    def title(self) -> str:
        """The test's name in words, as a report writes it."""
        return TESTS[self.name][0]


@dataclass(frozen=True)
class Pairwise:
    """A post-hoc comparison of two groups; p_adjusted = min(1, p * number of pairs)."""

    first: str
    second: str
    test: Test
    p_adjusted: float
    significant: bool


@dataclass(frozen=True)
class Comparison:
    """A comparison across groups, with the checks that chose the test and the post-hoc tests."""

    measure: str
    alpha: float
    sizes: dict[str, int]
    normality: dict[str, Test]  # Shapiro-Wilk per group (groups of 3 or more values)
    equal_variance: Test | None  # the Levene check before a comparison of means
    reason: str  # why this test, in words
    test: Test
    significant: bool
    posthoc: tuple[Pairwise, ...]  # empty unless significant
    correction: str = "bonferroni"


def _groups(groups: Mapping[str, ArrayLike], measure: str) -> dict[str, np.ndarray]:
    """Each group as a float array without NaN; ValueError unless >= 2 groups of >= 2 values."""
    clean = {name: np.asarray(values, dtype=float) for name, values in groups.items()}
    clean = {name: values[~np.isnan(values)] for name, values in clean.items()}
    sizes = {name: len(values) for name, values in clean.items()}
    if len(sizes) < 2 or min(sizes.values()) < 2:
        raise ValueError(
            f"{measure or 'comparison'} needs at least 2 groups of at least 2 values "
            f"(NaN dropped); sizes: {sizes}"
        )
    return clean


def _between_within(samples: list[np.ndarray]) -> tuple[int, int]:
    """Degrees of freedom (k - 1, N - k) of a one-way F statistic over k samples."""
    return len(samples) - 1, sum(len(sample) for sample in samples) - len(samples)


def _levene(samples: list[np.ndarray], center: Center) -> Test:
    """Levene's test (Brown-Forsythe with center='median'). Undefined (NaN, never
    significant) when no group's deviations from its centre vary, as with two values a group:
    scipy would divide by zero and report p = 0."""
    name = "brown-forsythe" if center == "median" else "levene"
    df = _between_within(samples)
    centre = np.median if center == "median" else np.mean
    if all(np.ptp(np.abs(s - centre(s))) == 0 for s in samples):
        return Test(name, math.nan, math.nan, df)
    result = stats.levene(*samples, center=center)
    return Test(name, float(result.statistic), float(result.pvalue), df)


def _posthoc(
    groups: dict[str, np.ndarray], pair_test: Callable[[np.ndarray, np.ndarray], Test], alpha: float
) -> tuple[Pairwise, ...]:
    """Every pair of groups under `pair_test`, Bonferroni-corrected."""
    pairs = list(combinations(groups, 2))
    results = []
    for first, second in pairs:
        test = pair_test(groups[first], groups[second])
        adjusted = min(1.0, test.p_value * len(pairs))
        results.append(Pairwise(first, second, test, adjusted, adjusted <= alpha))
    return tuple(results)


def _ttest(a: np.ndarray, b: np.ndarray) -> Test:
    """Student's two-sample t-test (equal variances, as ANOVA assumed)."""
    result = stats.ttest_ind(a, b, equal_var=True)
    return Test("ttest_ind", float(result.statistic), float(result.pvalue), (len(a) + len(b) - 2,))


def _mannwhitney(a: np.ndarray, b: np.ndarray) -> Test:
    """Two-sided Mann-Whitney U test."""
    result = stats.mannwhitneyu(a, b, alternative="two-sided")
    return Test("mannwhitneyu", float(result.statistic), float(result.pvalue))


def _choice(
    normality: dict[str, Test],
    small: list[str],
    spread: Test,
    alpha: float,
    name: Callable[[str], str],
) -> str:
    """Why the parametric test does or does not apply, in words, each group called by
    `name`; '' when it applies."""
    if small:
        return f"too few values to check normality for {', '.join(map(name, small))}"
    rejected = {group: test.p_value for group, test in normality.items() if test.p_value <= alpha}
    if rejected:
        detail = ", ".join(f"{name(group)} (p = {p:.3g})" for group, p in rejected.items())
        return f"Shapiro-Wilk rejects normality for {detail}"
    if spread.p_value <= alpha:
        return f"{spread.title} rejects equal variances (p = {spread.p_value:.3g})"
    return ""


def compare_means(
    groups: Mapping[str, ArrayLike],
    measure: str = "",
    alpha: float = ALPHA,
    center: Center = "median",
    name: Callable[[str], str] = str,
) -> Comparison:
    """One-way ANOVA or Kruskal-Wallis across the groups (NaN dropped), with post-hoc tests.

    `name` gives a group's name in the reason's words (the keys stay the groups' own)."""
    clean = _groups(groups, measure)
    samples = list(clean.values())
    normality = {
        group: Test("shapiro", float(result.statistic), float(result.pvalue))
        for group, values in clean.items()
        if len(values) >= 3
        for result in [stats.shapiro(values)]
    }
    small = [group for group, values in clean.items() if len(values) < 3]
    spread = _levene(samples, center)
    failure = _choice(normality, small, spread, alpha, name)
    if failure:
        result = stats.kruskal(*samples)
        test = Test("kruskal", float(result.statistic), float(result.pvalue), (len(samples) - 1,))
        reason, pair_test = f"{failure} -> Kruskal-Wallis, Mann-Whitney U post hoc", _mannwhitney
    else:
        result = stats.f_oneway(*samples)
        df = _between_within(samples)
        test = Test("f_oneway", float(result.statistic), float(result.pvalue), df)
        reason = (
            f"Shapiro-Wilk accepts normality for every group and {spread.title} accepts equal "
            f"variances (p = {spread.p_value:.3g}) -> one-way ANOVA, t-tests post hoc"
        )
        pair_test = _ttest
    significant = test.p_value <= alpha
    return Comparison(
        measure=measure,
        alpha=alpha,
        sizes={group: len(values) for group, values in clean.items()},
        normality=normality,
        equal_variance=spread,
        reason=reason,
        test=test,
        significant=significant,
        posthoc=_posthoc(clean, pair_test, alpha) if significant else (),
    )


def compare_variances(
    groups: Mapping[str, ArrayLike],
    measure: str = "",
    alpha: float = ALPHA,
    center: Center = "median",
    name: Callable[[str], str] = str,
) -> Comparison:
    """Levene / Brown-Forsythe test of equal variances across the groups, with post-hoc tests.

    Its reason names no group; `name` is taken so that both comparisons are called alike."""
    clean = _groups(groups, measure)
    test = _levene(list(clean.values()), center)
    significant, undefined = test.p_value <= alpha, math.isnan(test.p_value)

    def pair_test(a: np.ndarray, b: np.ndarray) -> Test:
        return _levene([a, b], center)

    return Comparison(
        measure=measure,
        alpha=alpha,
        sizes={group: len(values) for group, values in clean.items()},
        normality={},
        equal_variance=None,
        reason=f"variances compared by {test.title} (Levene, center = {center}), "
        f"pairwise {test.title} post hoc"
        + ("; undefined: no group's deviations from its centre vary" if undefined else ""),
        test=test,
        significant=significant,
        posthoc=_posthoc(clean, pair_test, alpha) if significant else (),
    )


def compare_learners(
    robots: pd.DataFrame,
    alpha: float = ALPHA,
    center: Center = "median",
    measures: Sequence[str] = tuple(MEASURES),
    name: Callable[[str], str] = str,
) -> dict[str, Comparison]:
    """The paper's tests (MBF, AES, ROB-MBF, ROB-AES, CON-MBF, CON-AES) on `robot_measures`.

    Each learner's group holds one value per robot; `name` gives a learner's name in the
    reasons' words.
    """
    compare = {"means": compare_means, "variances": compare_variances}
    by_learner = robots.groupby(level="learner")
    results = {}
    for measure in measures:
        column, kind = MEASURES[measure]
        groups = {group: values.to_numpy() for group, values in by_learner[column]}
        results[measure] = compare[kind](groups, measure, alpha, center, name)
    return results


# --- correlation ---------------------------------------------------------------------------------


def rank_correlation(first: ArrayLike, second: ArrayLike) -> Test:
    """Spearman's rank correlation of paired values (pairs with a NaN dropped), with its
    two-sided p-value; NaN for fewer than 3 pairs or a constant side, where it is undefined."""
    a, b = (np.asarray(x, dtype=float) for x in (first, second))
    if a.shape != b.shape:
        raise ValueError(f"a rank correlation needs paired values; shapes {a.shape}, {b.shape}")
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep], b[keep]
    if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return Test("spearmanr", math.nan, math.nan, (max(len(a) - 2, 0),))
    result = stats.spearmanr(a, b)
    return Test("spearmanr", float(result.statistic), float(result.pvalue), (len(a) - 2,))


# --- two samples, several measures: evolution's conditions -----------------------------------


def _present(first: ArrayLike, second: ArrayLike, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Both samples as float arrays without their NaN; ValueError naming `what` for a sample
    with no values left."""
    a, b = (np.asarray(x, dtype=float) for x in (first, second))
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    if not len(a) or not len(b):
        raise ValueError(f"{what} needs values in both samples; sizes {len(a)}, {len(b)}")
    return a, b


def rank_test(first: ArrayLike, second: ArrayLike) -> Test:
    """Two-sided Mann-Whitney U test of two samples (NaN dropped); `statistic` is the first
    sample's U. scipy computes the p-value exactly for small samples without ties, else from
    the normal approximation with its tie correction. ValueError for a sample of no values."""
    return _mannwhitney(*_present(first, second, "a rank test"))


def vargha_delaney(first: ArrayLike, second: ArrayLike) -> float:
    """Vargha and Delaney's A: P(X > Y) + P(X = Y) / 2 for X drawn from `first` and Y from
    `second` (NaN dropped), the effect size of a rank test: 0.5 no effect, 1 (0) every value
    of the first above (below) every value of the second. Equal to U1 / (n1 n2)."""
    a, b = _present(first, second, "A")
    difference = a[:, None] - b[None, :]
    return float(((difference > 0).sum() + 0.5 * (difference == 0).sum()) / difference.size)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of a family of m p-values, in their order: the k-th
    smallest becomes max over j <= k of min(1, (m - j + 1) p_(j)). Rejecting where the
    adjusted value is <= alpha keeps the family-wise error rate at alpha, as Bonferroni does,
    and rejects at least as often. NaN stays NaN and does not count in m."""
    p = np.asarray(p_values, dtype=float)
    finite = np.flatnonzero(~np.isnan(p))
    order = finite[np.argsort(p[finite], kind="stable")]
    m = len(order)
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.full(len(p), np.nan)
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted.tolist()
