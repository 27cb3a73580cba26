"""MJX on MuJoCo Warp (impl "warp") on the CPU: the trial, padded batches, capacity, the engine.

Warp compiles its kernels on the first call (slowly on a CPU: docs/performance.md; cached in
~/.cache/warp), so these tests share short trials and few shapes.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("warp")

from mujoco import mjx  # noqa: E402

from lsevo.engine import Engine  # noqa: E402
from lsevo.experiment import config, plan
from lsevo.robots import suite  # noqa: E402
from lsevo.robots.body import parse  # noqa: E402
from lsevo.sim import (  # noqa: E402
    backend,
    cpg,
    padded,
    simulators,
)
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model  # noqa: E402
from lsevo.sim.trial import make_trial, num_periods, rollout, speeds_c  # noqa: E402

WARP = SimConfig(impl="warp")


def one_batch(names, bodies) -> simulators.Simulator:
    """The Warp simulator of these bodies in one padded batch, for trials of SECONDS."""
    periods = num_periods(SECONDS, WARP)
    return simulators.build(WARP, periods, names, bodies, groups=[list(range(len(bodies)))])


def simulate(simulator, slots, params) -> np.ndarray:
    """Speeds of lanes that are all real requests, in the simulator's first batch."""
    return np.asarray(simulator.simulate(0, slots, params, len(slots)))


SECONDS = 0.5


@pytest.mark.parametrize(
    ("collision", "contacts"),
    [("spheres", 8), ("boxes", 4)],  # 8 corner spheres on the floor; a box on a plane: 4
)
def test_capacity_counts_the_contacts_a_world_can_make(collision, contacts):
    model = mj_model(parse("core{}"), SimConfig(collision=collision))
    pairs = backend.candidate_pairs(backend.put_model(model, "warp"))
    assert len(pairs) == contacts // (4 if collision == "boxes" else 1)
    # condim 3, pyramidal cone: 4 rows per contact; the free joint has no limit
    assert backend.capacity(model, pairs) == (contacts, 4 * contacts)


def test_capacity_counts_limited_joints():
    model = mj_model(suite.load("spider"), WARP)
    pairs = backend.candidate_pairs(backend.put_model(model, "warp"))
    contacts, rows = backend.capacity(model, pairs)
    assert rows == 4 * contacts + model.nu  # one limit row per hinge


def test_warp_trial_follows_mujoco_c_with_a_converged_solver():
    # With Newton 20 / line search 20, Warp's trials are MuJoCo C's (float32 against float64):
    # at lsevo's Newton 4 / line search 8, single trials differ more (docs/fidelity.md, (f)).
    body = suite.load("gecko")
    converged = WARP.replace(iterations=20, ls_iterations=20)
    params = jax.random.uniform(jax.random.key(0), (4, 13))
    warp = np.asarray(make_trial(body, converged, SECONDS)(params))
    same = converged.replace(impl="c", collision=converged.geometry)  # Warp's corner spheres
    c = speeds_c(body, np.asarray(params), same, SECONDS)
    np.testing.assert_allclose(warp, c, rtol=0.05, atol=0.02)
    assert (warp > 0.1).all()


@pytest.fixture(scope="module")
def pair():
    names = ["spider", "gecko"]
    simulator = one_batch(names, [suite.load(n) for n in names])
    sim = simulator.batches[0]
    params = jax.random.uniform(jax.random.key(1), (4, sim.max_params))
    slots = np.array([0, 1, 1, 0])
    return sim, slots, params, simulate(simulator, slots, params)


def test_a_padded_warp_batch_runs_each_lane_on_its_own_robot(pair):
    sim, slots, params, speeds = pair
    periods = num_periods(SECONDS, WARP)
    for r, model in enumerate(sim.batch.mj_models):
        mx = backend.put_model(model, "warp")  # robot r's padded model alone
        data0 = backend.reset_data(model, mx, 2)
        lanes = np.flatnonzero(slots == r)

        def one(p, r=r, mx=mx, data0=data0):
            wiring = jax.tree.map(lambda a: a[r], sim.wiring)
            return rollout(mx, data0, wiring, jnp.asarray(sim.hinge_index[r]), WARP, periods, p)

        alone = jax.jit(jax.vmap(one))(params[lanes])
        np.testing.assert_array_equal(speeds[lanes], np.asarray(alone))
    assert np.isfinite(speeds).all() and speeds[0] != speeds[3]


def test_only_fields_warp_can_batch_may_differ_between_padded_robots(pair):
    sim, *_ = pair
    mx = sim.batch.mjx_model
    assert backend.is_warp(mx) and sim.batch.data0 is None
    assert mx.body_pos.shape[0] == 2 and mx.geom_size.shape[0] == 2  # per-robot fields
    assert mx.geom_type.shape == sim.batch.mj_models[0].geom_type.shape  # shared structure
    first = sim.batch.mj_models[0]
    other = padded.build([suite.load("spider"), suite.load("gecko")], WARP).mj_models[0]
    other.geom_condim[1] = 1  # a field Warp reads but cannot batch per world
    with pytest.raises(ValueError, match="geom_condim"):
        backend.stack_warp([first, other])


def test_running_out_of_contact_room_marks_the_trial_unstable():
    body = suite.load("spider")
    model = mj_model(body, WARP)
    mx = backend.put_model(model, "warp")
    net = cpg.network(body)
    wiring, hinges = cpg.wiring(net), jnp.arange(net.num_hinges)
    periods = num_periods(0.25, WARP)
    params = jax.random.uniform(jax.random.key(2), (2, net.num_params))

    def speeds(data0):
        fn = jax.vmap(lambda p: rollout(mx, data0, wiring, hinges, WARP, periods, p))
        return np.asarray(jax.jit(fn)(params))

    tight = mjx.make_data(model, impl="warp", naconmax=2, njmax=8)
    assert np.isnan(speeds(tight)).all()
    assert np.isfinite(speeds(backend.reset_data(model, mx, 2))).all()


def test_the_engine_runs_on_warp(tmp_path, pair):
    sim, *_ = pair
    path = tmp_path / "warp.toml"
    path.write_text(
        '[experiment]\nlearners = ["random"]\nrobots = ["spider", "gecko"]\nrepetitions = 1\n'
        'budget = 4\ntrial_seconds = 0.5\n[simulation]\nimpl = "warp"\n'
        '[engine]\nmax_waste = "inf"\n'
    )
    engine = Engine(plan.experiment(config.load(path)))
    assert isinstance(engine.simulator, simulators.SIMULATORS["warp"])
    (batch,) = engine.simulator.batches
    _, evaluations, lanes = engine.tick(engine.init(), 0)
    frame = engine.rows(evaluations)
    assert lanes == (8,) and len(frame) == 8
    slots = np.array([batch.robots.index(r) for r in frame.robot])
    params = np.zeros((8, batch.max_params), np.float32)
    for i, row in enumerate(frame.params):
        params[i, : len(row)] = row
    expected = simulate(engine.simulator, slots, params)
    np.testing.assert_array_equal(frame.fitness.to_numpy(), np.asarray(expected, np.float64))
    assert np.isfinite(frame.fitness).all() and set(frame.robot) == {"spider", "gecko"}


def test_a_padded_warp_batch_follows_each_robots_unpadded_model():
    # as tests/sim/test_padded.py checks the JAX batches: three small bodies padded into one union
    texts = ["core{front: H[B]}", "core{left: H(90)[H], right: B}", "core{back: H[B], front: H}"]
    bodies = [parse(t) for t in texts]
    simulator = one_batch(texts, bodies)
    slots = np.array([0, 1, 2, 0, 1, 2])
    width = simulator.batches[0].max_params
    params = np.asarray(jax.random.uniform(jax.random.key(5), (6, width)), np.float32)
    speeds = simulate(simulator, slots, params)
    for r, body in enumerate(bodies):
        d = cpg.network(body).num_params
        own = np.asarray(make_trial(body, WARP, SECONDS)(params[slots == r, :d]))
        np.testing.assert_allclose(speeds[slots == r], own, rtol=1e-3, atol=1e-4)
    assert speeds.max() > 0.5  # and the trials are not all standing still
