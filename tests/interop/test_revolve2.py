"""revolve2 interop (lsevo.interop.revolve2): the controller mapping against revolve2's own
equations, and, where a Python with revolve2 is at hand, against revolve2 itself.

revolve2 1.2.4 needs numpy < 2, JAX numpy >= 2: the against-revolve2 tests run
tests/interop/revolve2_side.py in revolve2's environment, found as the current interpreter if it
imports revolve2, else as $LSEVO_REVOLVE2_PYTHON (docs/interop.md: how to make one); without
either they are skipped.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lsevo.interop import revolve2 as interop
from lsevo.robots import body as bodies
from lsevo.robots import suite
from lsevo.robots.traits import traits
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.trial import servo_targets

ROOT = Path(__file__).parents[2]
LEARNED = json.loads((ROOT / "docs" / "fidelity-c-60s-learned-controllers.json").read_text())
SPIDER = np.array(LEARNED["robots"]["spider"]["params"][0])  # RevDE-learned (docs/fidelity.md)
CALLS = 479  # revolve2's control calls in a 60 s simulation at 8 Hz (the first at 0.125 s)


def revolve2_matrix(record: dict) -> np.ndarray:
    """revolve2's CPG weight matrix of a record, by revolve2's construction
    (CpgNetworkStructure.make_connection_weights_matrix): W[i, n+i] = w_i, W[n+i, i] = -w_i,
    W[lo, hi] = w, W[hi, lo] = -w."""
    n = len(record["internal"])
    w = np.zeros((2 * n, 2 * n))
    for i, weight in enumerate(record["internal"]):
        w[i, n + i], w[n + i, i] = weight, -weight
    for i, j, weight in record["connections"]:
        w[i, j], w[j, i] = weight, -weight
    return w


def lsevo_matrix(body: bodies.Module, params: np.ndarray) -> np.ndarray:
    with jax.enable_x64(True):
        wiring = cpg.wiring(cpg.network(body))
        return np.asarray(cpg.system_matrix(wiring, jnp.asarray(params, jnp.float64)))


def test_exported_weights_give_lsevo_s_matrix_and_reset_under_revolve2_s_equations():
    """revolve2's matrix of the exported weights is lsevo's, and its state starts at lsevo's."""
    spider = suite.load("spider")
    record = interop.export_cpg(spider, SPIDER)
    np.testing.assert_array_equal(revolve2_matrix(record), lsevo_matrix(spider, SPIDER))
    with jax.enable_x64(True):
        np.testing.assert_array_equal(record["initial_state"], cpg.initial_state(8, jnp.float64))
    assert record["hinges"] == [bodies.path_name(p) for p in bodies.hinge_paths(spider)]
    assert [(i, j) for i, j, _ in record["connections"]] == list(cpg.network(spider).pairs)
    # the same weights would give -1 times lsevo's matrix (revolve2's sign convention)
    flipped = dict(record, internal=(2 * SPIDER[:8] - 1).tolist())
    flipped["connections"] = [[i, j, -w] for i, j, w in record["connections"]]
    np.testing.assert_array_equal(revolve2_matrix(flipped), -lsevo_matrix(spider, SPIDER))


def test_the_record_s_targets_are_the_trial_s():
    spider, cfg = suite.load("spider"), SimConfig()
    record = interop.export_cpg(spider, SPIDER, seconds=2.0)
    states = cpg.trajectory(
        cpg.wiring(cpg.network(spider)), jnp.asarray(SPIDER, jnp.float32), 16, 0.125
    )
    expected = jax.vmap(lambda state: servo_targets(state, cfg))(states)
    np.testing.assert_array_equal(record["targets"], np.asarray(expected, float))
    assert json.loads(json.dumps(record)) == record


@pytest.mark.parametrize(
    ("params", "message"),
    [(np.full(17, 0.5), "expected 18 parameters"), (np.full(18, 1.5), "in \\[0, 1\\]")],
)
def test_export_refuses_a_wrong_controller(params, message):
    with pytest.raises(interop.InteropError, match=message):
        interop.export_cpg(suite.load("spider"), params)


class _Part:
    """A stand-in with revolve2's module interface, named like a revolve2 class."""

    def __init__(self, orientation=(0.0, 0.0, 0.0, 1.0), children=None):
        self.orientation, self.children = orientation, children or {}


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (type("CoreV2", (_Part,), {})(), "CoreV2 is not a revolve2 V1 module"),
        (
            type("CoreV1", (_Part,), {})(
                children={0: type("ActiveHingeV1", (_Part,), {})((0.383, 0, 0, 0.924))}
            ),
            "not a right-angle turn .* \\(at core.front\\)",
        ),
    ],
)
def test_a_body_lsevo_cannot_model_is_a_clear_error(body, message):
    with pytest.raises(interop.InteropError, match=message):
        interop.from_revolve2(body)


# --- against revolve2 itself ------------------------------------------------------------------


def _revolve2_python() -> str | None:
    """A Python interpreter that imports revolve2.modular_robot, if there is one."""
    for python in (sys.executable, os.environ.get("LSEVO_REVOLVE2_PYTHON")):
        if python and Path(python).exists():
            probe = [python, "-c", "import revolve2.modular_robot"]
            if subprocess.run(probe, capture_output=True).returncode == 0:
                return python
    return None


@pytest.fixture(scope="module")
def revolve2():
    """revolve2's answers (tests/interop/revolve2_side.py) for every bundled body and the learned
    spider gait over a 60 s simulation's control calls."""
    python = _revolve2_python()
    if python is None:
        pytest.skip("no Python with revolve2 (set LSEVO_REVOLVE2_PYTHON; docs/interop.md)")
    names = suite.names(include_extra=True)
    request = {
        "bodies": {name: bodies.format(suite.load(name)) for name in names},
        "controller": interop.export_cpg(suite.load("spider"), SPIDER),
        "calls": CALLS,
        "period": 0.125,
    }
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "disable"}
    done = subprocess.run(
        [python, str(ROOT / "tests" / "interop" / "revolve2_side.py")],
        input=json.dumps(request),
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _canonical(module: bodies.Module) -> bodies.Module:
    """The body with every module's children sorted by face (revolve2's standards attach them
    in another order than lsevo's files list them)."""
    children = sorted((face, _canonical(child)) for face, child in module.children)
    return bodies.Module(module.kind, module.rotation, tuple(children))


def test_every_bundled_body_round_trips_through_revolve2_with_its_traits(revolve2):
    for name, facts in revolve2["bodies"].items():
        body = suite.load(name)
        back = bodies.parse(facts["back"])
        assert back == body, name
        assert traits(back) == traits(body), name


def test_revolve2_s_own_standard_bodies_are_lsevo_s_suite(revolve2):
    """revolve2.standards' 22 V1 bodies, read into lsevo, are the bundled robots."""
    for name, facts in revolve2["bodies"].items():
        assert facts["standard"] is not None, name
        theirs = bodies.parse(facts["standard"])
        assert _canonical(theirs) == _canonical(suite.load(name)), name
        assert traits(theirs) == traits(suite.load(name)), name


def test_hinges_are_where_revolve2_puts_them(revolve2):
    """Hinge i: the same grid cell (revolve2's grid_position), and the same joint anchor and
    axis in revolve2's own MuJoCo model as in lsevo's, in the core's frame."""
    for name, facts in revolve2["bodies"].items():
        body = suite.load(name)
        cells = bodies.layout(body)
        expected = [(*cells[path], 0) for path in bodies.hinge_paths(body)]
        assert [tuple(c) for c in facts["cells"]] == expected, name
        model = mj_model(body)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        core = model.body("core").id
        frame = data.xmat[core].reshape(3, 3)
        joints = [model.joint(f"hinge{i}").id for i in range(model.nu)]
        anchors = [frame.T @ (data.xanchor[j] - data.xpos[core]) for j in joints]
        axes = [frame.T @ data.xaxis[j] for j in joints]
        # revolve2 writes its MJCF positions to 1e-6 m, body by body: 2 um down the snake
        np.testing.assert_allclose(facts["anchors"], anchors, atol=5e-6, err_msg=name)
        np.testing.assert_allclose(facts["axes"], axes, atol=1e-9, err_msg=name)


def test_revolve2_s_neighbour_rule_differs_and_the_export_says_so(revolve2):
    spider = revolve2["bodies"]["spider"]
    assert len(spider["neighbours"]) == 4 and len(cpg.network(suite.load("spider")).pairs) == 10
    (warning,) = revolve2["controller"]["warnings"]
    assert "connects 4 hinge pairs of this body, lsevo's within2 rule 10" in warning


def test_revolve2_s_static_brain_steps_the_exported_matrix(revolve2):
    """BrainCpgNetworkStatic: lsevo's matrix (to 1e-15, also from the flat parameter order),
    lsevo's first state clipped to [-1, 1] (the learned gait leaves it at once), and then
    revolve2's clipped recurrence of the same matrix; its targets are x times revolve2's range."""
    spider = suite.load("spider")
    controller = revolve2["controller"]
    matrix = lsevo_matrix(spider, SPIDER)
    np.testing.assert_allclose(controller["matrix"], matrix, rtol=0, atol=1e-15)
    np.testing.assert_allclose(controller["flat_matrix"], matrix, rtol=0, atol=1e-15)
    with jax.enable_x64(True):
        free = np.asarray(
            cpg.trajectory(cpg.wiring(cpg.network(spider)), jnp.asarray(SPIDER), CALLS + 1, 0.125)
        )
    states = np.asarray(controller["states"])
    assert np.abs(free[1]).max() > 1, "the learned gait's state leaves [-1, 1] in one period"
    np.testing.assert_allclose(states[0], np.clip(free[1], -1, 1), atol=1e-14)
    clipped, s = [], free[0]
    for _ in range(CALLS):
        s = np.clip(cpg.rk4_step(matrix, s, 0.125), -1.0, 1.0)
        clipped.append(s)
    np.testing.assert_allclose(states, clipped, atol=1e-12)
    np.testing.assert_allclose(controller["targets"], states[:, :8] * 1.047197551, atol=1e-12)


def test_the_replay_brain_gives_revolve2_lsevo_s_joint_targets(revolve2):
    """replay_brain: on revolve2's k-th call, lsevo's period-k targets on the same hinges."""
    controller = revolve2["controller"]
    record = interop.export_cpg(suite.load("spider"), SPIDER)
    assert controller["cells"] == revolve2["bodies"]["spider"]["cells"]
    np.testing.assert_array_equal(controller["replay_targets"], record["targets"][1 : CALLS + 1])
