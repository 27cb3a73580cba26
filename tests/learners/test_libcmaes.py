"""experiments/libcmaes/compare.py: its functions against their known minima, the problem file
it hands the driver, and (where the driver is built: LIBCMAES_DRIVER names the binary; see
experiments/libcmaes/build.sh) the driver's f against the script's and tiny runs of both sides.
Without the driver those tests skip: CI does not need libcmaes."""

import os
import subprocess
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests import scripts

SCRIPT = Path(__file__).parents[2] / "experiments" / "libcmaes" / "compare.py"
DRIVER = Path(os.environ.get("LIBCMAES_DRIVER", "/nonexistent/libcmaes-driver"))
needs_driver = pytest.mark.skipif(
    not DRIVER.is_file(), reason="no libcmaes driver (set LIBCMAES_DRIVER; see build.sh)"
)


@pytest.fixture(scope="module")
def compare():
    return scripts.load(SCRIPT)


@pytest.mark.parametrize("dims", [2, 10])
def test_every_function_is_smallest_at_its_shift(compare, dims):
    """f(x*) is the base function's minimum (0, or -39.16617 d for Styblinski-Tang), and random
    points of the box are above it."""
    minima = {"ackley": 0.0, "rastrigin": 0.0, "rosenbrock": 0.0, "styblinski_tang": -39.16617}
    points = np.random.default_rng(0).uniform(size=(200, dims))
    with jax.enable_x64(True):
        for name, minimum in minima.items():
            p = compare.problem(name, dims)
            best = (p.shift - p.low) / (p.high - p.low)
            assert np.all((best > 0.19) & (best < 0.81)), "the minimiser lies inside the box"
            at_best = float(compare.value(p, jnp.asarray(best[None]))[0])
            assert at_best == pytest.approx(minimum * (dims if minimum else 1), abs=1e-4)
            assert np.all(np.asarray(compare.value(p, jnp.asarray(points))) > at_best)


def test_the_styblinski_tang_minimiser_is_a_root_of_its_derivative(compare):
    z = compare.ST_MINIMISER
    assert 4 * z**3 - 32 * z + 5 == pytest.approx(0.0, abs=1e-12) and -3 < z < -2.8


def test_problems_are_fixed_rotations(compare):
    p, again = compare.problem("rastrigin", 20), compare.problem("rastrigin", 20)
    np.testing.assert_array_equal(p.rotation, again.rotation)
    np.testing.assert_allclose(p.rotation @ p.rotation.T, np.eye(20), atol=1e-12)
    assert not np.allclose(p.rotation, compare.problem("ackley", 20).rotation)


def test_the_problem_file_holds_every_number_exactly(compare, tmp_path):
    p = compare.problem("rosenbrock", 3)
    compare.write_problem("rosenbrock", p, tmp_path / "p.txt")
    lines = (tmp_path / "p.txt").read_text().splitlines()
    assert lines[0].split() == ["rosenbrock", "3", "-5.0", "10.0"] and len(lines) == 6
    values = np.array([line.split() for line in lines[1:]], float)
    np.testing.assert_array_equal(values[0], p.shift)
    np.testing.assert_array_equal(values[1], p.optimum)
    np.testing.assert_array_equal(values[2:], p.rotation)


@needs_driver
@pytest.mark.parametrize("dims", [3, 20])
def test_the_driver_computes_the_same_f(compare, dims):
    points = np.random.default_rng(1).uniform(size=(50, dims))
    with jax.enable_x64(True):
        for name in compare.FUNCTIONS:
            p = compare.problem(name, dims)
            ours = np.asarray(compare.value(p, jnp.asarray(points)))
            np.testing.assert_allclose(compare.driver_values(DRIVER, name, p, points), ours, 1e-12)


@needs_driver
def test_tiny_runs_of_both_sides(compare):
    """Three runs of 40 evaluations: every driver mode spends exactly the budget; under the
    code's rule both sides restart on Ackley (fitness stds x 0.01 are below 0.05 at once), and
    without restarts libcmaes never restarts."""
    p = compare.problem("ackley", 3)
    for label, (mode, rule, _) in compare.COMPARISONS.items():
        best, restarts = compare.driver_runs(DRIVER, "ackley", p, mode, rule, 1, 3, 40, 1.0)
        assert np.all(best > 0) and np.all((restarts > 0) == (label == "code rule")), label
    settings = {**compare.COMPARISONS["code rule"][2], "sigma": 1.0}
    best, restarted = compare.lsevo_runs("nipes", p, settings, 1, 3, 40)
    assert np.all(best > 0) and np.all(restarted)


@needs_driver
def test_the_driver_refuses_a_bad_mode(compare, tmp_path):
    compare.write_problem("ackley", compare.problem("ackley", 2), tmp_path / "p.txt")
    args = [str(DRIVER), "run", str(tmp_path / "p.txt"), "bipop", "1", "1", "10", "1.0", "10"]
    out = subprocess.run(args, capture_output=True, text=True)
    assert out.returncode == 1 and "unknown mode bipop" in out.stderr
