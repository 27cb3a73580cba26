"""The Brax environment: the trial's physics for the trial's actions, rewards, instability."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lsevo.rl.envs import RobotEnv
from lsevo.robots import body
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.trial import make_trial

BODY = body.parse("core{front: H[B], back: H[B]}")  # two legs: cheap to compile
SECONDS = 1.0  # 8 control periods


@pytest.fixture(scope="module")
def params():
    p = np.array(jax.random.uniform(jax.random.key(3), (8, cpg.network(BODY).num_params)))
    p = p[[0, 4, 7]]  # controllers that move this robot within SECONDS
    p[2, 0] = np.nan  # NaN actions from the second period: unstable, without raising
    return p


@pytest.fixture(scope="module")
def episodes(params):
    """The env driven by the CPG's own actions: (final speeds, rewards, observations)."""
    env = RobotEnv(BODY, SimConfig(), SECONDS)
    wiring = cpg.wiring(cpg.network(BODY))

    def episode(p):
        states = cpg.trajectory(wiring, p, env.periods, env.cfg.control_period)

        def step(state, action):
            state = env.step(state, action)
            return state, (state.reward, state.obs)

        state, (rewards, obs) = jax.lax.scan(
            step, env.reset(jax.random.key(0)), jax.vmap(cpg.output)(states)
        )
        return env.speed(state.pipeline_state), rewards, obs

    return jax.jit(jax.vmap(episode))(jnp.asarray(params, jnp.float32))


def test_env_physics_is_the_trials_for_the_same_actions(params, episodes):
    trial = make_trial(BODY, SimConfig(impl="jax"), SECONDS)  # the env steps MJX-JAX
    np.testing.assert_array_equal(np.asarray(episodes[0]), np.asarray(trial(params)))


def test_mean_reward_is_the_gait_speed(episodes):
    speeds, rewards, _ = map(np.asarray, episodes)
    np.testing.assert_allclose(rewards[:2].mean(axis=1), speeds[:2], rtol=1e-4, atol=1e-6)
    assert (speeds[:2] > 0.1).all()


def test_an_unstable_episode_is_frozen_with_speed_nan(episodes):
    speeds, rewards, obs = map(np.asarray, episodes)
    assert np.isnan(speeds[2])
    assert np.isfinite(obs[2]).all() and np.isfinite(rewards[2]).all()
    np.testing.assert_allclose(rewards[2, 1:], 0.0, atol=1e-9)  # frozen from the first NaN


def test_sizes_and_a_deterministic_reset():
    env = RobotEnv(BODY, SimConfig(), SECONDS)
    first, second = env.reset(jax.random.key(0)), env.reset(jax.random.key(1))
    assert env.action_size == 2 and env.observation_size == 3 * 2 + 12
    np.testing.assert_array_equal(first.obs, second.obs)
    assert env.periods == 8 and env.dt == pytest.approx(0.125)


def test_the_env_refuses_simulators_brax_cannot_step():
    for impl in ("c", "warp"):
        with pytest.raises(ValueError, match="RobotEnv steps MJX-JAX"):
            RobotEnv(BODY, SimConfig(impl=impl), SECONDS)
