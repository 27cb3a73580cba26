"""The fusion barrier between body-tree levels: applied where it should be, changing no value."""

import jax
import numpy as np
import pytest
from mujoco.mjx._src import scan, smooth

from lsevo.robots import suite
from lsevo.runtime import tree_barrier
from lsevo.sim.backend import mjx
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model


@pytest.fixture(scope="module")
def snake():
    """The snake (8 hinges deep) in its own model, with a bent pose so every level matters."""
    mx = mjx.put_model(mj_model(suite.load("snake"), SimConfig()))
    data = mjx.make_data(mx)
    qpos = np.asarray(data.qpos).copy()
    qpos[7:] = np.linspace(-0.9, 0.9, mx.nq - 7)
    return mx, data.replace(qpos=jax.numpy.asarray(qpos))


def _kinematics(mx, data, mode, monkeypatch):
    """Kinematics lowered and run with LSEVO_TREE_BARRIER=mode: (HLO text, body positions)."""
    monkeypatch.setenv("LSEVO_TREE_BARRIER", mode)
    fn = jax.jit(lambda m, d: smooth.kinematics(m, d))  # a new function: traced in this mode
    return fn.lower(mx, data).as_text(), np.asarray(fn(mx, data).xpos)


def test_lsevo_model_installs_the_barrier():
    assert scan.body_tree is tree_barrier._body_tree


def test_barrier_is_in_the_program_on_the_cpu_and_changes_no_value(snake, monkeypatch):
    assert jax.default_backend() == "cpu"
    hlo_cpu, xpos_cpu = _kinematics(*snake, "cpu", monkeypatch)
    hlo_off, xpos_off = _kinematics(*snake, "off", monkeypatch)
    assert "optimization_barrier" in hlo_cpu
    assert "optimization_barrier" not in hlo_off
    np.testing.assert_allclose(xpos_cpu, xpos_off, rtol=0, atol=1e-6)
    # the chain is bent: its last link is far from where a straight chain puts it
    assert np.ptp(xpos_off[1:, 2]) > 0.01


def test_unknown_mode_is_refused_with_the_variable_named(monkeypatch):
    monkeypatch.setenv("LSEVO_TREE_BARRIER", "sometimes")
    with pytest.raises(ValueError, match="LSEVO_TREE_BARRIER"):
        tree_barrier.active()
