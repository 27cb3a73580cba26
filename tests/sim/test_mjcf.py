"""The MuJoCo model of a body: structure, V1 geometry and masses, servo settings, resting pose."""

import mujoco
import numpy as np
import pytest

from lsevo.robots import body, suite
from lsevo.sim.config import REFERENCE, SimConfig
from lsevo.sim.mjcf import mj_model

C = SimConfig(impl="c")  # MuJoCo C's model: boxes, lean
SPIDER_MASS = 0.250 + 8 * 0.030 + 8 * (0.011 + 0.058 + 0.020)  # core, bricks, hinges = 1.202 kg


@pytest.mark.parametrize("cfg", [SimConfig(), REFERENCE], ids=["spheres", "boxes"])
def test_spider_structure_and_mass(cfg):
    m = mj_model(suite.load("spider"), cfg)
    assert m.nbody == 10  # world, core, 8 servo bodies
    assert m.njnt == 9 and m.nu == 8 and m.nq == 7 + 8
    assert m.body_subtreemass[1] == pytest.approx(SPIDER_MASS)
    np.testing.assert_allclose(m.jnt_range[1:], [[-1.047, 1.047]] * 8)
    np.testing.assert_allclose(m.actuator_forcerange, [[-0.948, 0.948]] * 8)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 5.0)
    np.testing.assert_allclose(m.actuator_biasprm[:, 1:3], [[-5.0, -0.05]] * 8)
    np.testing.assert_allclose(m.dof_armature[6:], 0.002)
    assert m.opt.timestep == cfg.timestep


def test_every_suite_body_compiles_with_one_joint_per_hinge():
    for name in suite.names(include_extra=True):
        b = suite.load(name)
        m = mj_model(b)
        assert m.nu == len(body.hinge_paths(b)), name


def _world(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return d


def test_hinge_geometry_follows_the_v1_module_facts():
    # core{front: H[B]}: joint at 0.0445 + 0.034525; brick centre at slot + 0.052525 + 0.03115 +
    # 0.031443125 (revolve2 1.2.4's exact lengths, not the rounded 0.0345, 0.0525, 0.0314)
    m = mj_model(body.parse("core{front: H[B], left: H(90)}"))
    d = _world(m)
    z = d.xpos[1, 2]
    np.testing.assert_allclose(d.xanchor[1], [0.0445 + 0.034525, 0, z], atol=1e-9)
    np.testing.assert_allclose(abs(d.xaxis[1]), [0, 1, 0], atol=1e-9)  # H bends up/down
    np.testing.assert_allclose(d.xanchor[2], [0, 0.0445 + 0.034525, z], atol=1e-9)
    np.testing.assert_allclose(abs(d.xaxis[2]), [0, 0, 1], atol=1e-9)  # H(90) swings sideways
    boxes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
    brick = [g for g in boxes if np.isclose(m.geom_size[g, 0], 0.06288625 / 2)]
    x = 0.0445 + 0.052525 + 0.03115 + 0.031443125
    np.testing.assert_allclose(d.geom_xpos[brick[0]], [x, 0, z], atol=1e-9)


def test_robot_rests_on_the_floor():
    for cfg in (SimConfig(), REFERENCE):
        m = mj_model(suite.load("spider"), cfg)
        d = _world(m)
        for _ in range(int(1.0 / cfg.timestep)):
            mujoco.mj_step(m, d)
        # Core and bricks (0.0603 m tall) stand on the plane; nothing slides without control.
        assert d.qpos[2] == pytest.approx(0.0603 / 2, abs=1e-3)
        assert np.linalg.norm(d.qpos[:2]) < 1e-4


def test_floor_only_contacts_by_default_and_self_contacts_in_the_reference():
    fast, ref = mj_model(suite.load("snake")), mj_model(suite.load("snake"), REFERENCE)
    floor = 0
    fast_pairs = {
        (g1, g2)
        for g1 in range(fast.ngeom)
        for g2 in range(fast.ngeom)
        if g1 < g2 and fast.geom_contype[g1] & fast.geom_conaffinity[g2]
    }
    assert fast_pairs and all(floor in p for p in fast_pairs)
    assert (ref.geom_contype[1:] & ref.geom_conaffinity[1:]).all()


def test_four_corners_keep_each_box_s_lowest_corner_spheres():
    """corners = 4 keeps, of each part box's 8 corner spheres, the 4 lowest in the neutral
    pose: the same spheres at the same places, the upper ones gone."""
    spider = suite.load("spider")
    eight, four = mj_model(spider), mj_model(spider, SimConfig(corners=4))
    placed = []
    for m in (eight, four):
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        boxes = np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_BOX)
        # a part box's corner spheres follow it, up to the next box
        ends = [*boxes[1:], m.ngeom]
        placed.append([d.geom_xpos[b + 1 : e] for b, e in zip(boxes, ends, strict=True)])
    assert len(placed[0]) == len(placed[1])
    for all8, kept in zip(*placed, strict=True):
        if not len(all8):  # a hinge frame: no contact, no spheres
            assert not len(kept)
            continue
        assert all8.shape == (8, 3) and kept.shape == (4, 3)
        lowest = all8[np.argsort(all8[:, 2], kind="stable")[:4]]
        np.testing.assert_allclose(np.sort(kept, axis=0), np.sort(lowest, axis=0), atol=1e-12)
        assert kept[:, 2].max() < all8[:, 2].max()


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="whole number"):
        SimConfig(timestep=0.003)
    with pytest.raises(ValueError, match="collision"):
        SimConfig(collision="meshes")
    with pytest.raises(ValueError, match="corners must be 4 or 8"):
        SimConfig(corners=6)


def test_mujoco_c_s_lean_model_is_the_same_physics_bitwise():
    # explicit robot-floor pairs and no island pass give MuJoCo C the same contacts and steps
    from lsevo.sim.trial import step_c

    rng = np.random.default_rng(0)
    for name in suite.names():
        body = suite.load(name)
        full, lean = mj_model(body, SimConfig(collision="boxes")), mj_model(body, C)
        assert lean.npair > 0 and full.npair == 0 and not (lean.geom_contype.any())
        np.testing.assert_array_equal(lean.body_mass, full.body_mass)
        controls = np.clip(np.cumsum(rng.normal(0, 0.05, (1, 400, full.nu)), axis=1), -1, 1)
        np.testing.assert_array_equal(step_c(lean, controls, 1), step_c(full, controls, 1))


def test_the_floor_contacts_follow_the_simulator():
    spider = suite.load("spider")
    spheres, boxes = mj_model(spider, SimConfig(impl="jax")), mj_model(spider, C)
    sphere = mujoco.mjtGeom.mjGEOM_SPHERE
    parts = 1 + 8 + 8 + 8  # core, bricks, servos, plates touch the floor; hinge frames do not
    assert (spheres.geom_type == sphere).sum() == 8 * parts
    assert (boxes.geom_type == sphere).sum() == 0 and boxes.npair == parts
    assert SimConfig().geometry == "spheres" and C.geometry == "boxes"  # "auto": unresolved, C
    assert mj_model(spider, C.replace(collision="spheres")).npair == 8 * parts
