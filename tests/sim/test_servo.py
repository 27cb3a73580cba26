"""The authors' velocity servo and start pose, against their laws worked out by hand."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lsevo.robots import body, suite
from lsevo.sim import cpg
from lsevo.sim.backend import mjx
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.trial import (
    held_velocity,
    period_step,
    reset_state,
    rollout_c,
    speeds_c,
    velocity_command,
)

# the authors' code: velocity servo, joint range 1 rad, 5.236 rad/s, 0.921 N m
CODE = SimConfig(impl="c", servo="velocity", joint_range=1.0, speed_limit=5.236, torque_limit=0.921)
ARM = body.parse("core{front: H[B]}")  # one hinge lifting a brick
HINGE_Q, HINGE_V = 8, 15  # full-physics state: time, qpos (7 free + hinge), qvel (6 + hinge)


def _step_response(target: float, periods: int = 3) -> tuple[np.ndarray, mujoco.MjData]:
    model = mj_model(ARM, CODE)
    data = mujoco.MjData(model)
    state0 = reset_state(model)
    states = np.empty((periods * CODE.substeps, len(state0)))
    held_velocity(model, data, state0, np.full((periods, 1), target), CODE, states)
    return states, data


def test_velocity_command_is_the_dead_beat_law_within_the_speed_limit():
    angle = np.array([0.0, 0.0, 0.2, -0.9])
    target = np.array([0.5, 1.0, -0.6, 0.9])
    # (target - angle) / 0.125 s: 4, 8 -> 5.236, -6.4 -> -5.236, 14.4 -> 5.236
    np.testing.assert_allclose(
        velocity_command(target, angle, CODE), [4.0, 5.236, -5.236, 5.236], rtol=1e-12
    )


@pytest.mark.parametrize("target", [0.5, -0.5, 1.0])
def test_a_step_target_is_tracked_at_the_commanded_speed_for_a_period(target):
    states, _ = _step_response(target)
    k = CODE.substeps
    law = np.clip(target / CODE.control_period, -CODE.speed_limit, CODE.speed_limit)
    # after the servo's short transient the joint turns at the commanded speed (4 or 5.236
    # rad/s), a few per cent slower under the load of the brick
    speed = states[k // 2 : k, HINGE_V].mean()
    assert speed == pytest.approx(law, rel=0.05)
    assert abs(speed) <= abs(law) + 1e-9


def test_each_period_commands_the_law_of_the_angle_at_its_start():
    for target in (0.5, 1.0):
        states, data = _step_response(target)
        k = CODE.substeps
        start = states[2 * k - 1, HINGE_Q]  # the angle as the third period begins
        expected = np.clip((target - start) / CODE.control_period, -5.236, 5.236)
        assert data.ctrl[0] == expected  # the same arithmetic, bitwise
        # the second period: from 0.654 rad the remaining 0.346 rad at 2.77 rad/s (target 1)
        second = (target - states[k - 1, HINGE_Q]) / CODE.control_period
        assert states[2 * k - 5 : 2 * k, HINGE_V].mean() == pytest.approx(second, abs=0.1)


def test_the_velocity_servo_holds_its_torque_limit():
    model = mj_model(ARM, CODE)
    assert model.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_AFFINE  # kv (ctrl - qvel)
    np.testing.assert_allclose(model.actuator_forcerange[0], [-0.921, 0.921])
    np.testing.assert_allclose(model.actuator_ctrlrange[0], [-5.236, 5.236])
    np.testing.assert_allclose(model.actuator_gainprm[0, 0], CODE.velocity_gain)


def test_mjx_steps_the_velocity_servo_as_mujoco_c_does():
    # RK4 at 1 ms on both: MJX's implicitfast, unlike MuJoCo C's, keeps a force-clamped
    # actuator's damping in its implicit step, so a saturated servo differs there
    cfg = CODE.replace(impl="jax", integrator="RK4", timestep=0.001)
    mx = mjx.put_model(mj_model(ARM, cfg))
    step = jax.jit(lambda d: period_step(mx, d, jnp.zeros(1), jnp.ones(1), jnp.arange(1), cfg))
    data, angles = mjx.make_data(mx), []
    for _ in range(3):
        data, _ = step(data)
        angles.append(float(data.qpos[7]))
    c = cfg.replace(impl="c")
    model = mj_model(ARM, c)
    states = np.empty(
        (3 * c.substeps, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    )
    held_velocity(model, mujoco.MjData(model), reset_state(model), np.ones((3, 1)), c, states)
    np.testing.assert_allclose(angles, states[c.substeps - 1 :: c.substeps, HINGE_Q], atol=0.01)


def test_trials_under_the_velocity_servo_are_finite_and_replay_to_their_speeds():
    spider = suite.load("spider")
    net = cpg.network(spider)
    params = np.asarray(jax.random.uniform(jax.random.key(3), (3, net.num_params)))
    cfg = CODE.replace(output_neuron="b", motor_mapping="code")
    speeds = speeds_c(spider, params, cfg, seconds=2.0, threads=2)
    assert np.isfinite(speeds).all() and (speeds > 0).all()
    states, replayed = rollout_c(spider, params, cfg, seconds=2.0)
    np.testing.assert_array_equal(replayed, speeds)  # one trial, stepped the same way twice
    assert states.shape[1] == 2.0 / cfg.timestep + 1


def test_the_start_pose_turns_the_robot_and_lifts_it():
    spider = suite.load("spider")
    plain, turned = mj_model(spider, CODE), mj_model(spider, CODE.replace(start_yaw=-0.1))
    w, x, y, z = turned.qpos0[3:7]
    assert np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(-0.1)
    assert turned.qpos0[2] == pytest.approx(plain.qpos0[2])  # a turn about z keeps the height
    higher = mj_model(spider, CODE.replace(start_height=0.005))
    assert higher.qpos0[2] - plain.qpos0[2] == pytest.approx(0.005 - CODE.start_height)


def test_bad_servo_settings_are_refused():
    with pytest.raises(ValueError, match="servo must be one of 'position', 'velocity'"):
        SimConfig(servo="torque")
    with pytest.raises(ValueError, match="output_neuron must be one of 'x', 'b'"):
        SimConfig(output_neuron="y")
