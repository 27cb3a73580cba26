"""The V1 geometry: revolve2's exact lengths, and a start pose that clears the floor for any body.

The floor check reads MuJoCo's own compiled geometry (``mj_kinematics`` at qpos0), not the
builder's bookkeeping, so it is independent of how ``lsevo.sim.mjcf`` places the core.
"""

import mujoco
import numpy as np
import pytest

from lsevo.evolution import genome
from lsevo.robots import body as bodies
from lsevo.robots import suite
from lsevo.sim import config
from lsevo.sim.geometry import BRICK_SIZE, BRICK_SLOT, JOINT_X, SERVO_X
from lsevo.sim.mjcf import mj_model

BODIES = suite.names(include_extra=True)
RANDOM = 40  # random bodies of up to 20 modules
SETTINGS = {"fast": config.SimConfig(), "reference": config.REFERENCE}


def lowest_points(body, cfg: config.SimConfig) -> np.ndarray:
    """Height of the lowest point of every robot geom at reset (boxes: corners; spheres)."""
    m = mj_model(body, cfg)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    heights = []
    for g in range(m.ngeom):
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            rot = d.geom_xmat[g].reshape(3, 3)
            heights.append(d.geom_xpos[g, 2] - np.abs(rot[2]) @ m.geom_size[g])
        else:
            heights.append(d.geom_xpos[g, 2] - m.geom_size[g, 0])
    return np.asarray(heights)


def random_bodies() -> list:
    rng = np.random.default_rng(28)
    return [genome.random_body(rng, genome.Limits()) for _ in range(RANDOM)]


def test_exact_lengths():
    # revolve2 1.2.4's V1 lengths, not rounded ones
    assert SERVO_X == 0.052525 and JOINT_X == 0.034525
    assert pytest.approx(0.031443125, abs=1e-12) == BRICK_SLOT
    assert BRICK_SIZE[0] / 2 == BRICK_SLOT  # a brick's faces are its children's slots


def test_chain_positions_are_hand_computed():
    # core{front: H[B]} in the neutral pose, along +x from the core's centre (m): the servo
    # body's origin at 0.0445 + 0.052525, the joint axis at 0.0445 + 0.034525, the brick's centre
    # a further 0.03115 (child slot) + 0.031443125 (half a brick) beyond the servo origin.
    m = mj_model(bodies.parse("core{front: H[B]}"))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    core = d.xpos[m.body("core").id]
    servo = m.body("hinge0").id
    assert d.xpos[servo] - core == pytest.approx([0.097025, 0, 0], abs=1e-9)
    assert d.xanchor[m.joint("hinge0").id] - core == pytest.approx([0.079025, 0, 0], abs=1e-9)
    boxes = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
    brick = max(boxes, key=lambda g: d.geom_xpos[g, 0])
    assert d.geom_xpos[brick] - core == pytest.approx([0.159618125, 0, 0], abs=1e-9)


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_every_bundled_robot_starts_clear_of_the_floor(setting):
    cfg = SETTINGS[setting]
    for name in BODIES:
        heights = lowest_points(suite.load(name), cfg)
        assert heights.min() >= 0.0, f"{name}: a geom starts {-heights.min() * 1e3:.3f} mm deep"
        # the lowest box rests start_height above the floor, no higher
        assert heights.min() == pytest.approx(cfg.start_height, abs=1e-9) or (
            setting == "fast" and heights.min() >= cfg.start_height - 1e-9
        ), name


def test_babyb_rolled_brick_no_longer_starts_below_the_floor():
    # babyb has a brick rolled 90 degrees: 62.89 mm tall against the core's 60.3 mm. With the
    # core placed by its own height that brick started (62.88625 - 60.3) / 2 - 1 = 0.293 mm deep.
    heights = lowest_points(suite.load("babyb"), config.REFERENCE)
    assert heights.min() == pytest.approx(config.REFERENCE.start_height, abs=1e-9)
    m = mj_model(suite.load("babyb"), config.REFERENCE)
    core_z = m.body_pos[m.body("core").id, 2]
    expected = BRICK_SIZE[0] / 2 + config.REFERENCE.start_height
    assert core_z == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_random_bodies_start_clear_of_the_floor(setting):
    cfg = SETTINGS[setting]
    for body in random_bodies():
        heights = lowest_points(body, cfg)
        assert heights.min() >= -1e-12, f"a geom starts {-heights.min() * 1e3:.3f} mm deep"
        assert heights.min() <= cfg.start_height + 1e-9  # resting, not dropped from high up
