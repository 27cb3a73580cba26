"""NIPES against random search under both protocol presets' settings, at the paper's sigma of 1.

The settings are read from experiments/paper.toml and experiments/paper-code.toml themselves.
libcmaes, the authors' CMA-ES, takes sigma as given under its pwq box transform (no cap, no
rescaling; docs/learners.md, "NIPES's initial step under bounds"), so sigma stays 1 over the
unit box here. The benchmarks and their mappings are those of test_statistical_checks.py.

Where a preset's NIPES cannot beat random search, the test asserts that it does not (p >= 0.01)
and prints the measured p: docs/learners.md explains why from the algorithm. A change that made
NIPES beat random search there would fail the test and must update the explanation.
"""

import functools
import tomllib
from pathlib import Path

import jax
import numpy as np
import pytest
import scipy.stats

from lsevo import learners
from tests.learners.test_statistical_checks import BENCHMARKS

PRESETS = ("paper", "paper-code")
SEEDS = jax.random.split(jax.random.key(28), 20)
# (preset, benchmark) -> does NIPES beat random search at p < 0.01 with 20 seeds?
BEATS = {
    ("paper", "branin"): True,
    ("paper", "hartmann6"): False,
    ("paper", "rastrigin20"): False,
    ("paper-code", "branin"): False,
    ("paper-code", "hartmann6"): False,
    ("paper-code", "rastrigin20"): False,
}


def preset_settings(preset: str, learner: str) -> dict:
    """The [learners.<learner>] table of experiments/<preset>.toml."""
    path = Path(__file__).parents[2] / "experiments" / f"{preset}.toml"
    return tomllib.loads(path.read_text())["learners"].get(learner, {})


@functools.cache
def best_fitness(name: str, benchmark: str, preset: str) -> np.ndarray:
    """Best fitness of 20 runs of 300 evaluations under the preset's settings."""
    objective, dims = BENCHMARKS[benchmark]
    overrides = preset_settings(preset, name) if name == "nipes" else {}
    go = jax.jit(jax.vmap(lambda k: learners.run(name, objective, dims, k, **overrides)))
    return np.asarray(go(SEEDS)[2])


def test_presets_keep_the_papers_sigma():
    assert [preset_settings(p, "nipes")["sigma"] for p in PRESETS] == [1.0, 1.0]


@pytest.mark.parametrize("benchmark", list(BENCHMARKS))
@pytest.mark.parametrize("preset", PRESETS)
def test_nipes_against_random_search(preset, benchmark):
    ours, floor = best_fitness("nipes", benchmark, preset), best_fitness("random", benchmark, "")
    p = scipy.stats.mannwhitneyu(ours, floor, alternative="greater").pvalue
    print(
        f"NIPES ({preset}) on {benchmark}: median best {np.median(ours):.4f} vs random "
        f"{np.median(floor):.4f}, one-sided Mann-Whitney p = {p:.2e}"
    )
    assert (p < 0.01) == BEATS[preset, benchmark], f"measured p = {p:.2e}"
