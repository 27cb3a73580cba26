"""A short trial on MJX-JAX and MJX-Warp (CPU) against MuJoCo's C simulator, invariants and
bad input."""

import jax
import numpy as np
import pytest

from lsevo.robots import suite
from lsevo.robots.body import parse
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.trial import make_trial, num_periods, speeds_c

SECONDS = 1.0  # short: these tests simulate MJX on a CPU
MJX = SimConfig(impl="jax")  # "auto" is MuJoCo C on a CPU


@pytest.fixture(scope="module", params=["jax", "warp"])
def spider_trial(request):
    if request.param == "warp":
        pytest.importorskip("warp")
    return make_trial(suite.load("spider"), MJX.replace(impl=request.param), SECONDS)


@pytest.fixture(scope="module")
def batch():
    p = np.array(jax.random.uniform(jax.random.key(1), (4, 18)))
    p[1] = 0.5  # zero weights: the CPG holds its reset state
    p[2, 0] = np.nan  # a poisoned controller must not break the batch
    return p


@pytest.fixture(scope="module")
def speeds(spider_trial, batch):
    return np.asarray(spider_trial(batch))


def test_trial_matches_mujoco_c_with_the_same_settings(spider_trial, speeds, batch):
    if spider_trial.cfg.impl == "warp":  # 4 Newton iterations: up to 30 % apart per trial here
        pytest.skip("Warp against MuJoCo C: tests/sim/test_warp.py, with a converged solver")
    ok = np.isfinite(batch).all(axis=1)
    same = spider_trial.cfg.replace(impl="c", collision=spider_trial.cfg.geometry)  # MJX's spheres
    c = speeds_c(suite.load("spider"), batch[ok], same, SECONDS)
    # float32 MJX against float64 C: contact dynamics amplify rounding (gait speed is chaotic,
    # docs/fidelity.md), so single trials agree to ~10 % and the batch mean more closely.
    np.testing.assert_allclose(speeds[ok], c, rtol=0.15, atol=0.02)
    assert speeds[ok].mean() == pytest.approx(c.mean(), rel=0.05)
    assert speeds[0] > 0.1  # a random controller moves the robot


def test_zero_weight_controller_stands_still(speeds):
    # Constant targets: the legs bend once, then nothing moves the core much.
    assert 0 <= speeds[1] < 0.2


def test_non_finite_trial_returns_nan_without_raising(speeds):
    assert np.isnan(speeds[2])
    assert np.isfinite(speeds[[0, 1, 3]]).all()


def test_same_controllers_give_bitwise_the_same_speeds(spider_trial, batch, speeds):
    np.testing.assert_array_equal(np.asarray(spider_trial(batch)), speeds)


def test_wrong_parameter_count_is_refused(spider_trial):
    with pytest.raises(ValueError, match=r"\(batch, 18\)"):
        spider_trial(np.zeros((2, 17)))


def test_trial_length_must_be_whole_control_periods():
    assert num_periods(60.0, SimConfig()) == 480
    with pytest.raises(ValueError, match="multiple of the control period"):
        num_periods(1.01, SimConfig())


def test_unrolled_physics_loop_gives_the_same_speeds():
    body = parse("core{front: H[B], back: H[B]}")
    params = jax.random.uniform(jax.random.key(1), (3, cpg.network(body).num_params))
    plain = make_trial(body, MJX, 0.5)(params)
    unrolled = make_trial(body, MJX.replace(unroll=5), 0.5)(params)
    np.testing.assert_allclose(unrolled, plain, rtol=1e-5)
    with pytest.raises(ValueError, match="unroll 26 must be between 1 and the 25"):
        SimConfig(unroll=26)
