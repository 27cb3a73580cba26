"""PPO as a fourth lifetime learner: Brax's trainer on `lsevo.rl.envs.RobotEnv`, the CPG
learners' budget of experience.

A run gets `episodes` x `seconds` of simulated experience (300 x 60 s, as a BO, NIPES or RevDE
run gets 300 trials of 60 s): `brax.training.agents.ppo.train` with exactly that many
environment steps. Its `num_envs` environments start together in the neutral pose and all
episodes last `seconds`, so episodes end in waves of `num_envs`.

Evaluation i of a run is the i-th 60 s training episode, waves in order and environments by
index within a wave, and its fitness is that episode's gait speed (cm/s, NaN if it went
unstable): the trial the learner actually ran with that 60 s of experience, just as a CPG
learner's evaluation i is its i-th trial. So best-so-far curves, MBF and AES mean the same
for every learner. PPO's episodes are its stochastic training policy acting; the speed of
the deterministic (mean-action) policy after training is reported beside them
(`Run.final_speed`), outside the budget. The results store's ``params`` column is empty for
PPO: a policy is no point of [0, 1]^d, and no lsevo tool replays one.

The episodes' speeds reach the host through a debug callback once per wave, from a wrapper
between brax's episode and auto-reset wrappers (where the final state is still in hand).
Training uses one device (results do not depend on how many are visible).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from lsevo.rl.envs import RobotEnv  # before brax: MJX, which brax imports, is then imported quietly
from lsevo.store import results

# isort: split
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import AutoResetWrapper, EpisodeWrapper, VmapWrapper
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo

LEARNER = "ppo"  # the learner's name in the results store


def _device_put_replicated(tree: Any, devices: list) -> Any:
    """`jax.device_put_replicated`, removed in JAX 0.10: a copy of `tree` per device, stacked.

    brax 0.14.2's PPO trainer still calls it (google/brax#671); this is JAX's documented
    drop-in replacement (docs.jax.dev, migrate_pmap, "drop-in replacements").
    """
    sharding = NamedSharding(Mesh(np.array(devices), ("devices",)), PartitionSpec("devices"))
    return jax.tree.map(lambda x: jax.device_put(jnp.stack([x] * len(devices)), sharding), tree)


if "device_put_replicated" not in vars(jax):
    jax.device_put_replicated = _device_put_replicated


@dataclass(frozen=True)
class PPOConfig:
    """Brax PPO settings (names as in `brax.training.agents.ppo.train`) and network sizes."""

    num_envs: int = 20
    unroll_length: int = 20
    batch_size: int = 20
    num_minibatches: int = 4
    num_updates_per_batch: int = 8
    learning_rate: float = 1e-3
    entropy_cost: float = 1e-3
    discounting: float = 0.97
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.2
    reward_scaling: float = 0.1
    max_grad_norm: float = 1.0
    normalize_observations: bool = True
    policy_hidden: tuple[int, ...] = (64, 64)
    value_hidden: tuple[int, ...] = (128, 128)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PPOConfig:
        """From a TOML table; ValueError names an unknown key."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown PPO setting(s) {unknown}; valid: {sorted(names)}")
        lists = {k: tuple(v) for k, v in values.items() if isinstance(v, list)}
        return cls(**(values | lists))

    def to_dict(self) -> dict[str, Any]:
        """Plain data for the manifest (tuples as lists)."""
        return {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
        }

    @property
    def steps_per_update(self) -> int:
        """Environment steps per PPO update (brax: batch_size x num_minibatches x unroll)."""
        return self.batch_size * self.num_minibatches * self.unroll_length

    def check(self, episodes: int, periods: int) -> None:
        """ValueError unless `episodes` of `periods` steps split exactly into waves and updates."""
        if self.batch_size * self.num_minibatches % self.num_envs:
            raise ValueError("batch_size * num_minibatches must be a multiple of num_envs")
        if episodes % self.num_envs:
            raise ValueError(f"{episodes} episodes do not fill waves of num_envs={self.num_envs}")
        if episodes * periods % self.steps_per_update:
            raise ValueError(
                f"{episodes} episodes x {periods} steps are no whole number of PPO updates "
                f"of {self.steps_per_update} steps (batch_size x num_minibatches x unroll_length)"
            )


class Run(NamedTuple):
    """One PPO run: its training episodes' speeds and its final policy."""

    speeds: np.ndarray  # (episodes,) cm/s, NaN where unstable, in order of experience
    final_speed: float  # cm/s, the trained policy's mean action for one episode
    params: Any  # brax's (normaliser, policy, value) parameters


class _Recorder(Wrapper):
    """Hands every finished episode's gait speed and index in the run to `sink` (host)."""

    def __init__(self, env: Env, sink: Callable[[np.ndarray, np.ndarray, np.ndarray], None]):
        super().__init__(env)
        self.sink = sink

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        state.info["lane"] = jnp.arange(rng.shape[0])
        state.info["wave"] = jnp.zeros(rng.shape[0], jnp.int32)
        return state

    def step(self, state: State, action: jax.Array) -> State:
        state = self.env.step(state, action)
        done = state.done.astype(bool)
        index = state.info["wave"] * state.done.shape[0] + state.info["lane"]
        speeds = jax.vmap(self.unwrapped.speed)(state.pipeline_state)
        jax.lax.cond(
            done.any(), lambda: jax.debug.callback(self.sink, index, speeds, done), lambda: None
        )
        state.info["wave"] = state.info["wave"] + done
        return state


def _wrap(env: Env, episode_length: int, action_repeat: int, randomization_fn, sink) -> Env:
    """brax's training wrappers (vmap, episode, auto-reset), the recorder inside auto-reset."""
    if randomization_fn is not None:
        raise ValueError("lsevo's PPO runs use no domain randomisation")
    env = EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat)
    return AutoResetWrapper(_Recorder(env, sink))


def _episodes(records: list[tuple[np.ndarray, ...]], count: int) -> np.ndarray:
    """Speeds (count,) by episode index from the recorder's calls; ValueError if any is off."""
    speeds = np.full(count, np.nan)
    seen = np.zeros(count, bool)
    for index, speed, done in records:
        index, speed = index[done], speed[done]
        if (index >= count).any() or seen[index].any():
            raise ValueError(f"PPO recorded an episode twice or beyond the budget of {count}")
        speeds[index], seen[index] = speed, True
    if not seen.all():
        raise ValueError(f"PPO recorded {seen.sum()} of {count} episodes")
    return speeds


def _seed(key: jax.Array) -> int:
    """brax's integer seed, drawn from the run's key."""
    return int(jax.random.randint(key, (), 0, np.iinfo(np.int32).max))


def _final_speed(env: RobotEnv, policy: Callable) -> float:
    """Gait speed (cm/s) of one episode of a deterministic policy from the neutral pose."""

    def episode(key: jax.Array) -> jax.Array:
        def step(state, _):
            action, _ = policy(state.obs, key)
            return env.step(state, action), None

        state, _ = jax.lax.scan(step, env.reset(key), None, length=env.periods)
        return env.speed(state.pipeline_state)

    return float(jax.jit(episode)(jax.random.key(0)))


def train(env: RobotEnv, cfg: PPOConfig, episodes: int, key: jax.Array) -> Run:
    """One PPO run of exactly `episodes` episodes of experience on `env`."""
    cfg.check(episodes, env.periods)
    records: list[tuple[np.ndarray, ...]] = []
    network = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=cfg.policy_hidden,
        value_hidden_layer_sizes=cfg.value_hidden,
    )
    settings = dataclasses.asdict(cfg)
    for name in ("policy_hidden", "value_hidden"):
        del settings[name]
    make_policy, params, _ = ppo.train(
        env,
        num_timesteps=episodes * env.periods,
        episode_length=env.periods,
        wrap_env_fn=functools.partial(
            _wrap, sink=lambda *arrays: records.append(tuple(map(np.asarray, arrays)))
        ),
        network_factory=network,
        seed=_seed(key),
        num_evals=1,
        run_evals=False,
        num_eval_envs=cfg.num_envs,
        max_devices_per_host=1,
        **settings,
    )
    speeds = _episodes(records, episodes)
    return Run(speeds, _final_speed(env, make_policy(params, deterministic=True)), params)


def evaluations(run: Run, robot: str, repetition: int) -> pd.DataFrame:
    """The run's rows for the results store: one per episode, ``params`` empty."""
    count = len(run.speeds)
    runs = [(LEARNER, robot, repetition)]
    return results.rows(runs, np.zeros(count), np.arange(count), run.speeds, [np.zeros(0)] * count)
