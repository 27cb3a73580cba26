"""Tests of lsevo.sim.padded: padded batches are exact, hinge maps are right, bad input is refused.

Exactness is proven mainly in MuJoCo C (float64, fast): every bundled robot, padded in one
union of all 22 and two small bodies (the most padding there is), follows its own model's
trajectory, under gait-like controls (5 s; faster sines make the 4-iteration solver, and
so the gait, chaotic: a 1e-10 nudge of the own model alone then grows past 1e-4). One short
MJX check runs three small bodies vmapped in one stacked batch against the unpadded model.
"""

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco import rollout as mj_rollout

from lsevo.robots import suite
from lsevo.robots.body import BodyError, Module, parse
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.padded import PaddedBatch, _reset_data, build, make_simulate, single
from lsevo.sim.trial import scatter
from lsevo.sim.union import Layout, costs, group, grown, waste

NAMES = suite.names(include_extra=True)
EXTRA = ["core{front: B}", "core{left: H(90)[H], right: B}"]  # no hinge; a short chain
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _bodies() -> list[Module]:
    return [suite.load(name) for name in NAMES] + [parse(text) for text in EXTRA]


def _controls(num_hinges: int, steps: int, cfg: SimConfig, seed: int) -> np.ndarray:
    """Servo set-points like a CPG gait's: slow sines over the joint range, held for each
    control period and slewed at the servo's speed limit, (steps, num_hinges)."""
    rng = np.random.default_rng(seed)
    freq, phase = rng.uniform(0.1, 0.5, num_hinges), rng.uniform(0, 2 * np.pi, num_hinges)
    held = np.arange(steps)[:, None] // cfg.substeps * cfg.control_period
    target = cfg.joint_range * np.sin(2 * np.pi * freq * held + phase)
    setpoint, out, max_delta = np.zeros(num_hinges), [], cfg.speed_limit * cfg.timestep
    for row in target:
        setpoint = setpoint + np.clip(row - setpoint, -max_delta, max_delta)
        out.append(setpoint)
    return np.array(out).reshape(steps, num_hinges)


def _qpos_c(model: mujoco.MjModel, controls: np.ndarray) -> np.ndarray:
    """qpos after every step of MuJoCo C from the reset state, (steps, nq)."""
    data = mujoco.MjData(model)
    state0 = np.zeros(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, state0, STATE)
    state, _ = mj_rollout.rollout(model, data, state0, controls[None])
    return state[0, :, 1 : 1 + model.nq]


@pytest.fixture(scope="module")
def union() -> PaddedBatch:
    return build(_bodies())


def test_every_robot_follows_its_own_model_in_c(union):
    cfg, steps = union.cfg, round(5.0 / union.cfg.timestep)
    assert cfg == SimConfig() and union.waste > 1  # much padding
    for r, body in enumerate(union.bodies):
        n, index = union.num_hinges[r], union.hinge_index[r, : union.num_hinges[r]]
        u = _controls(n, steps, cfg, seed=r)
        padded_u = np.zeros((steps, union.num_actuators))
        padded_u[:, index] = u
        own = _qpos_c(mj_model(body, cfg), u)
        padded = _qpos_c(union.mj_models[r], padded_u)
        # The spec is 1e-4; in float64 the padding is exact up to rounding, so ask for more.
        assert np.abs(padded[:, :3] - own[:, :3]).max() < 1e-8, r  # core position
        assert np.abs(padded[:, 3:7] - own[:, 3:7]).max() < 1e-8, r  # core orientation
        assert np.abs(padded[:, 7 + index] - own[:, 7:]).max(initial=0) < 1e-8, r  # joints
        unused = np.setdiff1d(np.arange(union.num_actuators), index)
        assert (padded[:, 7 + unused] == 0).all(), r  # padding joints never move
        assert np.linalg.norm(own[-1, :2] - own[0, :2]) > 0.01 or n == 0, r  # it did move


@pytest.mark.parametrize(
    "cfg",
    [SimConfig(collision="boxes"), SimConfig(self_collision=True, frames_collide=True)],
    ids=["boxes", "self-collision"],
)
def test_padding_is_inert_in_other_contact_settings(cfg):
    """Padding geoms touch nothing, not even each other, whatever may collide."""
    bodies = [suite.load(name) for name in ("spider", "salamander", "linkin", "blokky")]
    padded, steps = build(bodies, cfg), round(1.0 / cfg.timestep)
    for r, body in enumerate(bodies):
        n, index = padded.num_hinges[r], padded.hinge_index[r, : padded.num_hinges[r]]
        u = _controls(n, steps, cfg, seed=r)
        padded_u = np.zeros((steps, padded.num_actuators))
        padded_u[:, index] = u
        own = _qpos_c(mj_model(body, cfg), u)
        qpos = _qpos_c(padded.mj_models[r], padded_u)
        assert np.abs(qpos[:, :7] - own[:, :7]).max() < 1e-8, r
        assert np.abs(qpos[:, 7 + index] - own[:, 7:]).max() < 1e-8, r


def test_hinge_maps_and_masses(union):
    nu = union.num_actuators
    assert union.hinge_index.shape == (len(union.bodies), union.num_hinges.max())
    for r, body in enumerate(union.bodies):
        n = union.num_hinges[r]
        own = mj_model(body, union.cfg)
        assert n == own.nu and union.hinge_mask[r].sum() == n
        real, pad = union.hinge_index[r, :n], union.hinge_index[r, n:]
        assert len(set(real)) == n and (real >= 0).all() and (real < nu).all()
        assert (pad == nu).all()
        padded = union.mj_models[r]
        assert padded.body_subtreemass[1] == pytest.approx(own.body_subtreemass[1], rel=1e-12)
        np.testing.assert_array_equal(padded.jnt_range[1 + real], own.jnt_range[1:])
        unused = np.setdiff1d(np.arange(nu), real)
        assert (padded.jnt_axis[1 + unused] == 0).all()
        assert (padded.actuator_gainprm[unused] == 0).all()
    np.testing.assert_array_equal(
        scatter(jnp.array([2, 0, nu]), jnp.array([1.0, 2.0, 3.0]), nu)[:3], [2.0, 0, 1.0]
    )


def test_costs_and_groups():
    bodies = [suite.load(name) for name in suite.names()]
    union, own = costs(bodies)
    assert all(union.dofs >= c.dofs and union.contacts >= c.contacts for c in own)
    groups = group(bodies, max_waste=0.5)
    assert sorted(i for g in groups for i in g) == list(range(len(bodies)))
    assert 1 < len(groups) < len(bodies)
    for members in groups:
        cost, parts = costs([bodies[i] for i in members])
        assert waste(parts, cost) <= 0.5
    assert group(bodies, max_waste=float("inf")) == [list(range(len(bodies)))]
    spider, gecko = suite.load("spider"), suite.load("gecko")
    assert group([spider, gecko, spider], max_waste=0.0) == [[0, 2], [1]]
    alone = build([gecko])
    assert alone.waste == 0 and alone.cost == single(gecko).cost
    assert alone.num_actuators == alone.num_hinges[0] == 6


def test_bad_input_is_refused():
    spider = suite.load("spider")
    with pytest.raises(ValueError, match="non-empty"):
        build([])
    with pytest.raises(ValueError, match="non-empty"):
        build(spider)
    with pytest.raises(TypeError, match=r"bodies\[1\] is not a Module"):
        build([spider, "spider"])
    with pytest.raises(BodyError):
        build([Module("core", children=(("up", Module("hinge")),))])
    with pytest.raises(ValueError, match="max_waste"):
        group([spider], max_waste=-1)
    with pytest.raises(ValueError, match="non-empty"):
        group([])


@pytest.mark.slow
def test_mjx_batch_matches_the_unpadded_model():
    """Three small bodies in one stacked MJX batch, 1 s, against the unpadded MJX model.

    Euler keeps the two MJX compilations short; the padding does not depend on it.
    """
    cfg = SimConfig(integrator="Euler")
    bodies = [
        parse(text)
        for text in ["core{front: H[B]}", *EXTRA[1:], "core{back: H[B{front: H}], front: H}"]
    ]
    padded = build(bodies, cfg)
    r = 2  # not the first robot: its mjx.Model is assembled by lsevo.sim.padded, not put_model
    put = jax.tree.leaves(mjx.put_model(padded.mj_models[r]))
    stacked = jax.tree.leaves(padded.mjx_model)
    assert len(put) == len(stacked)
    assert all(np.array_equal(a, b[r]) for a, b in zip(put, stacked, strict=True))
    steps, every = round(1.0 / cfg.timestep), 20
    u = np.zeros((len(bodies), 1, steps, padded.max_hinges), np.float32)
    for k, n in enumerate(padded.num_hinges):
        u[k, 0, :, :n] = _controls(n, steps, cfg, seed=k)
    simulate = make_simulate(every)
    qpos = np.asarray(simulate(padded.mjx_model, padded.data0, padded.hinge_index, u))
    own = single(bodies[r], cfg)
    own_u = u[r : r + 1, :, :, : own.max_hinges]
    own_qpos = np.asarray(simulate(own.mjx_model, own.data0, own.hinge_index, own_u))
    index = padded.hinge_index[r]
    assert qpos.shape == (3, 1, steps // every, padded.mj_models[0].nq)
    assert np.isfinite(qpos).all()
    np.testing.assert_allclose(qpos[r, 0, :, :3], own_qpos[0, 0, :, :3], atol=1e-4)
    np.testing.assert_allclose(qpos[r, 0][:, 7 + index], own_qpos[0, 0][:, 7:], atol=1e-4)
    assert np.abs(own_qpos[0, 0, -1, :3] - own_qpos[0, 0, 0, :3]).max() > 0.01
    for k in range(len(bodies)):
        unused = np.setdiff1d(np.arange(padded.num_actuators), padded.hinge_index[k])
        assert (qpos[k, 0][:, 7 + unused] == 0).all()


def test_layouts_are_kept_where_the_bodies_fit_and_grow_where_they_do_not():
    spider, gecko, snake = (suite.load(name) for name in ("spider", "gecko", "snake"))
    small = parse("core{front: H[B], left: H(90)}")  # fits in the spider's slots
    first = build([spider, gecko])
    layout = first.layout
    data = json.loads(json.dumps(layout.to_data()))
    assert Layout.from_data(data) == layout
    # Other bodies that fit: exactly the same static structure, so one compiled program.
    second = build([small, gecko], base=layout)
    assert second.layout == layout
    assert jax.tree.structure(second.mjx_model) == jax.tree.structure(first.mjx_model)
    shapes = lambda m: [x.shape for x in jax.tree.leaves(m)]  # noqa: E731
    assert shapes(second.mjx_model) == shapes(first.mjx_model)
    # A grown batch is exact too: the small body follows its own model (MuJoCo C, 2 s).
    steps = round(2.0 / second.cfg.timestep)
    u = _controls(second.num_hinges[0], steps, second.cfg, seed=3)
    padded_u = np.zeros((steps, second.num_actuators))
    padded_u[:, second.hinge_index[0, : second.num_hinges[0]]] = u
    own, padded = _qpos_c(mj_model(small, second.cfg), u), _qpos_c(second.mj_models[0], padded_u)
    np.testing.assert_allclose(padded[:, :7], own[:, :7], atol=1e-8)
    # The snake does not fit: the union grows, and keeps every slot it had.
    deeper = build([snake], base=layout)
    assert deeper.layout != layout and deeper.num_actuators > first.num_actuators
    assert deeper.cost.total > first.cost.total
    # grown: the base grown while it costs little enough more than the bodies' own union.
    assert grown(layout, [small, gecko], max_growth=float("inf")) == layout
    # A step of the layout costs 16 dofs + 248 floor contacts, of small's and gecko's own
    # union 12 + 152: 264 / 164 = 1.61 times as much.
    assert first.cost.total == 264 and costs([small, gecko])[0].total == 164
    assert grown(layout, [small, gecko], max_growth=0.62) == layout
    own = build([small, gecko]).layout
    assert grown(layout, [small, gecko], max_growth=0.6) == own != layout
    assert grown(None, [small, gecko]) == build([small, gecko]).layout
    with pytest.raises(ValueError, match=r"malformed layout at layout.children\[0\]"):
        Layout.from_data({"parts": [], "children": [{"parts": 3}]})


def test_reset_states_equal_make_data_of_every_robot():
    """A batch's reset states (one robot's make_data, broadcast, with every robot's qpos0)
    against mjx.make_data vmapped over the robots, field by field; robot 1's qpos0 is changed
    (the bodies all start at the same pose) so that a broadcast of robot 0's would show."""
    padded = build([parse(text) for text in ["core{front: H[B]}", *EXTRA]])
    qpos0 = padded.mjx_model.qpos0.at[1, 2].add(0.5)
    mx = padded.mjx_model.replace(qpos0=qpos0)
    first = jax.tree.map(lambda x: x[0], mx)
    got, want = _reset_data(first, np.asarray(qpos0)), jax.vmap(mjx.make_data)(mx)
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    assert got.qpos[1, 2] == padded.data0.qpos[1, 2] + 0.5
