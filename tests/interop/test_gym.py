"""The Gymnasium environment (lsevo.interop.gym): Gymnasium's own checker, and the physics and
reward of lsevo's MuJoCo C trial (skipped without the gym extra; the test extra installs it)."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lsevo.robots import suite
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.trial import speeds_c

gymnasium = pytest.importorskip("gymnasium")
lsevo_gym = pytest.importorskip("lsevo.interop.gym")

SECONDS = 2.0  # 16 control periods


def spider_controller(seed: int = 3) -> np.ndarray:
    d = cpg.network(suite.load("spider")).num_params
    return np.asarray(jax.random.uniform(jax.random.key(seed), (d,)))


@pytest.mark.parametrize(
    ("env_id", "body"), [("lsevo/Joints-v0", "spider"), ("lsevo/CPG-v0", "gecko")]
)
def test_gymnasium_s_checker_passes(env_id, body):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(env_id, body=body, seconds=0.5)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*A Box observation space m")  # unbounded, as in RL
        check_env(env.unwrapped)
    assert env.spec.id == env_id


def test_joint_targets_from_a_cpg_give_the_trial_s_speed_as_mean_reward():
    """Acting with the CPG's own outputs every period is lsevo's MuJoCo C trial, bit for bit."""
    params = spider_controller()
    net = cpg.network(suite.load("spider"))
    states = cpg.trajectory(cpg.wiring(net), jnp.asarray(params, jnp.float32), 16, 0.125)
    outputs = np.asarray(jax.vmap(cpg.output)(states))
    env = lsevo_gym.RobotEnv("spider", seconds=SECONDS)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3 * 8 + 12,) and info["speed"] == 0.0
    rewards, truncated = [], False
    for k in range(16):
        obs, reward, terminated, truncated, info = env.step(outputs[k])
        rewards.append(reward)
        assert not terminated and truncated == (k == 15)
    (trial,) = speeds_c(suite.load("spider"), params[None], SimConfig(), SECONDS)
    assert np.mean(rewards) == info["speed"] == trial
    assert 100 * np.linalg.norm(obs[-2:]) / SECONDS == pytest.approx(trial, rel=1e-12)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(outputs[0])


def test_the_authors_velocity_servo_and_b_neuron_give_the_trial_s_speed_too():
    """The paper's code: B neuron, "code" motor mapping, velocity servo (SimConfig settings)."""
    cfg = SimConfig(servo="velocity", motor_mapping="code", output_neuron="b", speed_limit=5.24)
    params = spider_controller(5)
    net = cpg.network(suite.load("spider"))
    states = cpg.trajectory(cpg.wiring(net), jnp.asarray(params, jnp.float32), 16, 0.125)
    outputs = np.asarray(jax.vmap(lambda s: cpg.output(s, "b"))(states))
    env = lsevo_gym.RobotEnv("spider", seconds=SECONDS, cfg=cfg)
    env.reset()
    rewards = [env.step(outputs[k])[1] for k in range(16)]
    (trial,) = speeds_c(suite.load("spider"), params[None], cfg, SECONDS)
    assert np.mean(rewards) == pytest.approx(trial, rel=1e-12) and trial > 0


def test_a_cpg_action_is_one_whole_trial():
    params = spider_controller(4)
    env = lsevo_gym.RobotEnv(suite.load("spider"), control="cpg", seconds=SECONDS)
    first, _ = env.reset()
    obs, reward, terminated, truncated, info = env.step(params.astype(np.float32))
    (trial,) = speeds_c(suite.load("spider"), params[None], SimConfig(), SECONDS)
    assert (reward, terminated, truncated) == (trial, True, False) and info["time"] == SECONDS
    again, _ = env.reset()
    np.testing.assert_array_equal(first, again)  # the reset is deterministic


def test_a_blow_up_ends_the_episode_as_unstable():
    cfg = SimConfig(timestep=0.03125, integrator="Euler", kp=1e5, kv=0.0, torque_limit=1e6)
    env = lsevo_gym.RobotEnv("spider", seconds=SECONDS, cfg=cfg)
    env.reset()
    _, reward, terminated, _, info = env.step(np.ones(8, np.float32))
    assert (reward, terminated, info["unstable"]) == (0.0, True, True)
    assert np.isnan(speeds_c(suite.load("spider"), spider_controller()[None], cfg, SECONDS)[0])


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"control": "torques"}, ValueError, "control must be one of"),
        ({"body": "nosuchbot"}, LookupError, "nosuchbot"),
        ({"seconds": 0.1}, ValueError, "multiple of the control period"),
    ],
)
def test_bad_settings_are_one_clear_error(kwargs, error, message):
    with pytest.raises(error, match=message):
        lsevo_gym.RobotEnv(**kwargs)
