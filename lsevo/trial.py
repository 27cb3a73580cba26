"""A trial: a robot runs its CPG for T seconds from the neutral pose; fitness is gait speed.

Speed (cm/s) = planar (x, y) displacement of the core between start and end / T. The CPG is
stepped once per control period; within a period the servo set-point slews towards the CPG
target at the servo's speed limit each physics step. A trial whose state goes non-finite
returns NaN; it never raises inside a batch. The same controls drive MJX (`make_trial`) and
MuJoCo's C simulator (`speeds_c`), so the two can be compared one for one.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from lsevo import cpg
from lsevo.body import Module
from lsevo.model import SimConfig, mj_model, mjx


def num_periods(seconds: float, cfg: SimConfig) -> int:
    """Control periods in a trial of `seconds`; it must be a whole number of periods."""
    periods = seconds / cfg.control_period
    if seconds <= 0 or abs(periods - round(periods)) > 1e-6:
        raise ValueError(
            f"trial length {seconds} s must be a positive multiple of the control period "
            f"({cfg.control_period} s)"
        )
    return round(periods)


def _slew(setpoint: jax.Array, target: jax.Array, max_delta: float) -> jax.Array:
    """Servo set-point one physics step later: towards the target, at most max_delta."""
    return setpoint + jnp.clip(target - setpoint, -max_delta, max_delta)


def scatter(hinge_index: jax.Array, values: jax.Array, num_actuators: int) -> jax.Array:
    """A control vector (num_actuators,) from per-hinge values; indices >= nu (padding) drop."""
    return jnp.zeros(num_actuators, values.dtype).at[hinge_index].set(values, mode="drop")


def period_step(
    mx: mjx.Model,
    data: mjx.Data,
    setpoint: jax.Array,
    target: jax.Array,
    hinge_index: jax.Array,
    cfg: SimConfig,
) -> tuple[mjx.Data, jax.Array]:
    """One control period: `substeps` MJX steps, the servo set-points slewing to `target`.

    Per hinge, set-point and target are angles (rad); returns (data, set-points) after the
    period. Trials and the RL environment (lsevo.envs) share it, so their physics is one.
    """
    max_delta = cfg.speed_limit * cfg.timestep

    def physics(carry, _):
        data, setpoint, target = carry
        setpoint = _slew(setpoint, target, max_delta)
        ctrl = scatter(hinge_index, setpoint, mx.nu)
        return (mjx.step(mx, data.replace(ctrl=ctrl)), setpoint, target), None

    (data, setpoint, _), _ = jax.lax.scan(
        physics, (data, setpoint, target), None, length=cfg.substeps, unroll=cfg.unroll
    )
    return data, setpoint


def is_finite(data: mjx.Data) -> jax.Array:
    """Whether the physics state is finite; a trial whose state is not is unstable."""
    return jnp.isfinite(data.qpos).all() & jnp.isfinite(data.qvel).all()


def planar_speed(qpos: jax.Array, qpos0: jax.Array, seconds: float) -> jax.Array:
    """Speed (cm/s): the core's planar (x, y) displacement from qpos0 to qpos over `seconds`."""
    return 100.0 * jnp.linalg.norm(qpos[:2] - qpos0[:2]) / seconds


def _check_params(params: jax.Array, net: cpg.Network) -> None:
    if params.ndim != 2 or params.shape[1] != net.num_params:
        raise ValueError(
            f"params must have shape (batch, {net.num_params}) for this body "
            f"({net.num_hinges} hinges + {len(net.pairs)} connections), got {params.shape}"
        )


def rollout(
    mx: mjx.Model,
    data0: mjx.Data,
    wiring: cpg.Wiring,
    hinge_index: jax.Array,
    cfg: SimConfig,
    periods: int,
    params: jax.Array,
) -> jax.Array:
    """Speed (cm/s, NaN if unstable) of one controller on MJX.

    Hinge i of the CPG drives actuator `hinge_index[i]`; indices >= nu (padding) are dropped,
    so the same function serves a robot's own model and its slot in a padded batch.
    """
    m = cpg.system_matrix(wiring, params)

    def period(carry, _):
        data, s, setpoint, finite = carry
        target = jnp.where(wiring.hinge_mask, cpg.output(s) * cfg.joint_range, 0.0)
        data, setpoint = period_step(mx, data, setpoint, target, hinge_index, cfg)
        finite &= is_finite(data)
        return (data, cpg.rk4_step(m, s, cfg.control_period), setpoint, finite), None

    n = wiring.hinge_mask.shape[0]
    init = (data0, cpg.initial_state(n, params.dtype), jnp.zeros(n, params.dtype), jnp.array(True))
    (data, _, _, finite), _ = jax.lax.scan(period, init, None, length=periods)
    speed = planar_speed(data.qpos, data0.qpos, periods * cfg.control_period)
    return jnp.where(finite, speed, jnp.nan)


def make_trial(
    body: Module, cfg: SimConfig = SimConfig(), seconds: float = 60.0, rule: cpg.Rule = "within2"
) -> Callable[[jax.Array], jax.Array]:
    """A jitted function params (B, d) in [0, 1] -> speeds (B,) in cm/s, vmapped on MJX."""
    net = cpg.network(body, rule)
    periods = num_periods(seconds, cfg)
    model = mj_model(body, cfg)
    mx = mjx.put_model(model)
    data0 = mjx.make_data(mx)
    wiring, hinges = cpg.wiring(net), jnp.arange(net.num_hinges)
    run = jax.jit(jax.vmap(lambda p: rollout(mx, data0, wiring, hinges, cfg, periods, p)))

    def trial(params: jax.Array) -> jax.Array:
        params = jnp.asarray(params, jnp.float32)
        _check_params(params, net)
        return run(params)

    trial.network = net
    trial.model = model
    return trial


def setpoints(net: cpg.Network, cfg: SimConfig, periods: int, params: jax.Array) -> jax.Array:
    """Servo set-points of every physics step, (periods * substeps, n), for MuJoCo C."""
    states = cpg.trajectory(cpg.wiring(net), params, periods, cfg.control_period)
    targets = jax.vmap(cpg.output)(states)
    max_delta = cfg.speed_limit * cfg.timestep

    def physics(setpoint, target):
        setpoint = _slew(setpoint, target, max_delta)
        return setpoint, setpoint

    per_step = jnp.repeat(targets * cfg.joint_range, cfg.substeps, axis=0)
    return jax.lax.scan(physics, jnp.zeros(net.num_hinges, params.dtype), per_step)[1]


def batch_setpoints(
    net: cpg.Network, cfg: SimConfig, periods: int, params: jax.Array
) -> np.ndarray:
    """`setpoints` of a batch of controllers (B, d): (B, periods * substeps, n) on the host,
    the precomputed controls of MuJoCo C and of bare MJX stepping."""
    return np.asarray(jax.jit(jax.vmap(lambda p: setpoints(net, cfg, periods, p)))(params))


def rollout_c(
    body: Module,
    params: np.ndarray,
    cfg: SimConfig,
    seconds: float = 60.0,
    rule: cpg.Rule = "within2",
    threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Trials in MuJoCo's C simulator (float64), one thread per core.

    Returns (states (B, steps + 1, nstate): full-physics states from the reset state on,
    speeds (B,) in cm/s, NaN where the simulation went non-finite).
    """
    net = cpg.network(body, rule)
    params = jnp.asarray(params, jnp.float64 if jax.config.x64_enabled else jnp.float32)
    _check_params(params, net)
    periods = num_periods(seconds, cfg)
    model = mj_model(body, cfg)
    controls = batch_setpoints(net, cfg, periods, params).astype(np.float64)
    states = step_c(model, controls, threads)
    # Full-physics state: time, then qpos (free joint first: x, y, z, quaternion, hinges).
    finite = np.isfinite(states).all(axis=(1, 2))
    moved = np.linalg.norm(states[:, -1, 1:3] - states[:, 0, 1:3], axis=1)
    speed = 100.0 * moved / (periods * cfg.control_period)
    return states, np.where(finite, speed, np.nan)


def step_c(model: mujoco.MjModel, controls: np.ndarray, threads: int | None = None) -> np.ndarray:
    """Full-physics states (B, steps + 1, nstate) of `model` driven by controls (B, steps, nu)
    from its reset state, stepped by MuJoCo C with one thread per core (`threads` to cap)."""
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    threads = min(threads or os.cpu_count() or 1, len(controls))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    with mj_rollout.Rollout(nthread=threads) as pool:
        state, _ = pool.rollout(model, datas, np.tile(state0, (len(controls), 1)), controls)
    return np.concatenate([np.broadcast_to(state0, (len(controls), 1, len(state0))), state], axis=1)


def speeds_c(
    body: Module,
    params: np.ndarray,
    cfg: SimConfig,
    seconds: float = 60.0,
    rule: cpg.Rule = "within2",
    threads: int | None = None,
) -> np.ndarray:
    """Speeds (cm/s) of the same trials stepped by MuJoCo's C simulator; see `rollout_c`."""
    return rollout_c(body, params, cfg, seconds, rule, threads)[1]
