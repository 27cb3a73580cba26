"""A trial: a robot runs its CPG for T seconds from the neutral pose; fitness is gait speed.

Speed (cm/s) = planar (x, y) displacement of the core between start and end / T. The CPG is
stepped once per control period; within a period the servo set-point slews towards the CPG
target at the servo's speed limit each physics step. A trial whose state goes non-finite (or
that MuJoCo C reset after a blow-up, or that overflowed MuJoCo Warp's buffers) returns NaN; it
never raises inside a batch. The same controls drive MJX (`rollout`, on MJX-JAX or MJX-Warp)
and MuJoCo's C simulator (`speeds_c`: the CPG is open-loop, so a trial's set-points are a
function of its parameters and are computed in JAX before the physics runs), so the
simulators can be compared one for one; `make_trial` runs whichever `SimConfig.impl` names.
"""

from __future__ import annotations

import os
import threading
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from functools import cache

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from lsevo.robots.body import Module
from lsevo.sim import backend, cpg
from lsevo.sim.backend import mjx
from lsevo.sim.config import SimConfig, runs_c
from lsevo.sim.mjcf import mj_model


def num_periods(seconds: float, cfg: SimConfig) -> int:
    """Control periods in a trial of `seconds`; it must be a whole number of periods."""
    periods = seconds / cfg.control_period
    if seconds <= 0 or abs(periods - round(periods)) > 1e-6:
        raise ValueError(
            f"trial length {seconds} s must be a positive multiple of the control period "
            f"({cfg.control_period} s)"
        )
    return round(periods)


def slew(setpoint: jax.Array, target: jax.Array, max_delta: float) -> jax.Array:
    """The position servo's set-point one physics step later: towards the target, at most
    max_delta (rad). The arrays' own clip: one law for traced JAX arrays and for the numpy
    arrays of the Gymnasium environment's stepping, in their dtype."""
    return setpoint + (target - setpoint).clip(-max_delta, max_delta)


def scatter(hinge_index: jax.Array, values: jax.Array, num_actuators: int) -> jax.Array:
    """A control vector (num_actuators,) from per-hinge values; indices >= nu (padding) drop."""
    return jnp.zeros(num_actuators, values.dtype).at[hinge_index].set(values, mode="drop")


# The authors' code clipped its motor output to [1e-5, 0.99999] before mapping it to an angle.
CODE_OUTPUT_RANGE = (1e-5, 0.99999)


def motor_target(out: jax.Array, cfg: SimConfig) -> jax.Array:
    """Servo target angles (rad) of CPG outputs under cfg.motor_mapping: "scaled" out times
    the joint range; "code" 2 clip(out, 1e-5, 0.99999) - 1, every negative output at the
    lower end."""
    if cfg.motor_mapping == "code":
        return 2.0 * jnp.clip(out, *CODE_OUTPUT_RANGE) - 1.0
    return out * cfg.joint_range


def servo_targets(state: jax.Array, cfg: SimConfig) -> jax.Array:
    """Servo target angles (rad) of a CPG state (2n,): its output neurons, scaled and mapped."""
    return motor_target(cpg.output(state, cfg.output_neuron, cfg.output_scale), cfg)


def velocity_command(target: jax.Array, angle: jax.Array, cfg: SimConfig) -> jax.Array:
    """The authors' velocity servo law (rad/s): the speed that would reach the target angle in
    one control period, within the speed limit; commanded at each update, held for the period."""
    # the arrays' own clip: the same law on traced JAX arrays and on MuJoCo C's numpy arrays
    return ((target - angle) / cfg.control_period).clip(-cfg.speed_limit, cfg.speed_limit)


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
    period. Trials and the RL environment (lsevo.rl.envs) share it, so their physics is one.
    Under the velocity servo the set-points are not used (returned as they came): the period's
    command is `velocity_command` from the joint angles at its start.
    """
    if cfg.servo == "velocity":
        angles = data.qpos[mx.jnt_qposadr[mx.actuator_trnid[:, 0]]]
        ctrl = velocity_command(scatter(hinge_index, target, mx.nu), angles, cfg)

        def held(data, _):
            return mjx.step(mx, data.replace(ctrl=ctrl)), None

        data, _ = jax.lax.scan(held, data, None, length=cfg.substeps, unroll=cfg.unroll)
        return data, setpoint
    max_delta = cfg.speed_limit * cfg.timestep

    def physics(carry, _):
        data, setpoint, target = carry
        setpoint = slew(setpoint, target, max_delta)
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
        target = jnp.where(wiring.hinge_mask, servo_targets(s, cfg), 0.0)
        data, setpoint = period_step(mx, data, setpoint, target, hinge_index, cfg)
        finite &= is_finite(data)
        return (data, cpg.rk4_step(m, s, cfg.control_period), setpoint, finite), None

    n = wiring.hinge_mask.shape[0]
    # a poisoned controller is unstable on every simulator (Warp clamps a NaN control to range)
    finite = jnp.isfinite(params).all()
    init = (data0, cpg.initial_state(n, params.dtype), jnp.zeros(n, params.dtype), finite)
    (data, _, _, finite), _ = jax.lax.scan(period, init, None, length=periods)
    finite &= ~backend.overflowed(data)
    speed = planar_speed(data.qpos, data0.qpos, periods * cfg.control_period)
    return jnp.where(finite, speed, jnp.nan)


def make_trial(
    body: Module,
    cfg: SimConfig = SimConfig(),
    seconds: float = 60.0,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
    threads: int | None = None,
) -> Callable[[jax.Array], jax.Array]:
    """A function params (B, d) in [0, 1] -> speeds (B,) in cm/s on cfg's simulator: jitted and
    vmapped on MJX ("jax", "warp"), or MuJoCo C on `threads` threads (default: every core)."""
    cfg = backend.resolved(cfg)
    net = cpg.network(body, rule)
    periods = num_periods(seconds, cfg)
    model = mj_model(body, cfg)
    if runs_c(cfg.impl):
        run = lambda p: speeds_c_many([(model, net, np.asarray(p))], cfg, periods, threads)[0]  # noqa: E731
    else:
        mx = backend.put_model(model, cfg.impl)
        wiring, hinges = cpg.wiring(net), jnp.arange(net.num_hinges)
        lanes = jax.jit(
            jax.vmap(lambda d0, p: rollout(mx, d0, wiring, hinges, cfg, periods, p), (None, 0))
        )
        data0 = cache(lambda n: backend.reset_data(model, mx, n))  # Warp: sized per batch
        run = lambda p: lanes(data0(len(p)), p)  # noqa: E731

    def trial(params: jax.Array) -> jax.Array:
        params = jnp.asarray(params, jnp.float32)
        _check_params(params, net)
        return run(params)

    trial.network = net
    trial.model = model
    trial.cfg = cfg
    return trial


# Set-points are computed this many controllers at a time (the last call padded): one shape,
# so a controller's set-points do not depend on the batch it came in, and memory stays bounded.
SETPOINT_ROWS = 32


def setpoints(net: cpg.Network, cfg: SimConfig, periods: int, params: jax.Array) -> jax.Array:
    """The open-loop controls of a trial in MuJoCo C: under the position servo the set-point of
    every physics step, (periods * substeps, n); under the velocity servo, whose command needs
    the joint angles, the target angle of every control period, (periods, n)."""
    states = cpg.trajectory(cpg.wiring(net), params, periods, cfg.control_period)
    targets = jax.vmap(lambda s: servo_targets(s, cfg))(states)
    if cfg.servo == "velocity":
        return targets
    max_delta = cfg.speed_limit * cfg.timestep

    def physics(setpoint, target):
        setpoint = slew(setpoint, target, max_delta)
        return setpoint, setpoint

    per_step = jnp.repeat(targets, cfg.substeps, axis=0)
    return jax.lax.scan(physics, jnp.zeros(net.num_hinges, params.dtype), per_step)[1]


@cache
def _setpoints_fn(net: cpg.Network, cfg: SimConfig, periods: int) -> Callable:
    return jax.jit(jax.vmap(lambda p: setpoints(net, cfg, periods, p)))


def _setpoint_chunks(net: cpg.Network, cfg: SimConfig, periods: int, params: np.ndarray):
    """(first row, set-points (rows, steps, n) float64) of `params`, SETPOINT_ROWS at a time."""
    fn = _setpoints_fn(net, cfg, periods)
    params = np.asarray(params, np.float64 if jax.config.x64_enabled else np.float32)
    for start in range(0, len(params), SETPOINT_ROWS):
        chunk = params[start : start + SETPOINT_ROWS]
        padded = np.zeros((SETPOINT_ROWS, params.shape[1]), params.dtype)
        padded[: len(chunk)] = chunk
        yield start, np.asarray(fn(padded), np.float64)[: len(chunk)]


def batch_setpoints(
    net: cpg.Network, cfg: SimConfig, periods: int, params: jax.Array
) -> np.ndarray:
    """`setpoints` of a batch of controllers (B, d) on the host, float64: (B, periods *
    substeps, n) set-points under the position servo (the controls of MuJoCo C and of bare MJX
    stepping), (B, periods, n) targets under the velocity servo."""
    chunks = [u for _, u in _setpoint_chunks(net, cfg, periods, np.asarray(params))]
    steps = periods if cfg.servo == "velocity" else periods * cfg.substeps
    return np.concatenate(chunks) if chunks else np.zeros((0, steps, net.num_hinges))


_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def held_velocity(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    state0: np.ndarray,
    targets: np.ndarray,
    cfg: SimConfig,
    states: np.ndarray | None = None,
) -> np.ndarray:
    """A MuJoCo C trial under the velocity servo from full-physics state `state0`: each control
    period commands `velocity_command` of its target (targets (periods, nu)) and the joint
    angles at its start, held for its physics steps. Returns the final full-physics state; with
    `states` ((periods * substeps, nstate)), fills it with the state after every step."""
    mujoco.mj_resetData(model, data)  # nothing of an earlier trial on this data (warm start)
    mujoco.mj_setState(model, data, state0, _FULL)
    angle = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    for k, target in enumerate(targets):
        data.ctrl[:] = velocity_command(target, data.qpos[angle], cfg)
        if states is None:
            mujoco.mj_step(model, data, nstep=cfg.substeps)
            continue
        for i in range(k * cfg.substeps, (k + 1) * cfg.substeps):
            mujoco.mj_step(model, data)
            mujoco.mj_getState(model, data, states[i], _FULL)
    final = np.empty(mujoco.mj_stateSize(model, _FULL))
    mujoco.mj_getState(model, data, final, _FULL)
    return final


def reset_state(model: mujoco.MjModel) -> np.ndarray:
    """The model's full-physics state at reset (time, qpos, qvel, ...)."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, mujoco.MjData(model), state, spec)
    return state


def speed_c(
    state0: np.ndarray,
    final: np.ndarray,
    steps: int,
    cfg: SimConfig,
    controls: np.ndarray | None = None,
) -> float:
    """Speed (cm/s) of a MuJoCo C trial from its first and last full-physics states; NaN if
    the state is not finite, MuJoCo reset the simulation on the way (its clock restarted), or
    a control was not finite (MuJoCo zeroes it and goes on; a poisoned controller is unstable
    on every simulator)."""
    seconds = steps * cfg.timestep
    if not np.isfinite(final).all() or abs(final[0] - state0[0] - seconds) > cfg.timestep / 2:
        return float("nan")
    if controls is not None and not np.isfinite(controls).all():
        return float("nan")
    # Full-physics state: time, then qpos (free joint first: x, y, z, quaternion, hinges).
    return float(100.0 * np.linalg.norm(final[1:3] - state0[1:3]) / seconds)


def speeds_c_many(
    jobs: Sequence[tuple[mujoco.MjModel, cpg.Network, np.ndarray]],
    cfg: SimConfig,
    periods: int,
    threads: int | None = None,
) -> list[np.ndarray]:
    """Speeds (cm/s, NaN if unstable) of each job's controllers (B_k, d_k) on its own model in
    MuJoCo C. Every trial of every job goes to one pool of `threads` threads (default: one per
    core), one `mujoco.rollout` each; set-points are computed SETPOINT_ROWS at a time while the
    pool steps the previous ones, so memory holds a few chunks, whatever the batch."""
    steps = periods * cfg.substeps
    out = [np.full(len(params), np.nan) for _, _, params in jobs]
    local = threading.local()

    def trial(k: int, model: mujoco.MjModel, state0: np.ndarray, controls: np.ndarray, i: int):
        datas = local.__dict__.setdefault("datas", {})
        data = datas.setdefault(id(model), mujoco.MjData(model))
        if cfg.servo == "velocity":
            final = held_velocity(model, data, state0, controls, cfg)
        else:
            final = mj_rollout.rollout(model, data, state0[None], controls[None], nstep=steps)[0]
            final = final[0, -1]
        out[k][i] = speed_c(state0, final, steps, cfg, controls)

    threads = max(1, min(threads or os.cpu_count() or 1, sum(len(p) for _, _, p in jobs)))
    pending: deque[list[Future]] = deque()
    with ThreadPoolExecutor(threads) as pool:
        for k, (model, net, params) in enumerate(jobs):
            if model.nu != net.num_hinges:
                raise ValueError(
                    f"job {k}: the model has {model.nu} servos for {net.num_hinges} hinges"
                )
            state0 = reset_state(model)
            for start, controls in _setpoint_chunks(net, cfg, periods, params):
                pending.append(
                    [
                        pool.submit(trial, k, model, state0, u, start + i)
                        for i, u in enumerate(controls)
                    ]
                )
                while len(pending) > 2:
                    [f.result() for f in pending.popleft()]
        for futures in pending:
            [f.result() for f in futures]
    return out


def rollout_c(
    body: Module,
    params: np.ndarray,
    cfg: SimConfig,
    seconds: float = 60.0,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
    threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Trials in MuJoCo's C simulator (float64), one thread per core, keeping every state.

    Returns (states (B, steps + 1, nstate): full-physics states from the reset state on,
    speeds (B,) in cm/s, NaN where the simulation went unstable, as `speeds_c` gives them).
    """
    cfg = cfg.replace(impl="c")  # the model MuJoCo C runs ("auto" settings resolved for it)
    net = cpg.network(body, rule)
    params = np.asarray(params, np.float64 if jax.config.x64_enabled else np.float32)
    _check_params(params, net)
    periods = num_periods(seconds, cfg)
    model = mj_model(body, cfg)
    controls = batch_setpoints(net, cfg, periods, params)
    if cfg.servo == "velocity":
        states = held_velocity_states(model, controls, cfg)
    else:
        states = step_c(model, controls, threads)
    steps = states.shape[1] - 1
    speeds = np.array(
        [speed_c(s[0], s[-1], steps, cfg, u) for s, u in zip(states, controls, strict=True)]
    )
    return states, speeds


def step_c(model: mujoco.MjModel, controls: np.ndarray, threads: int | None = None) -> np.ndarray:
    """Full-physics states (B, steps + 1, nstate) of `model` driven by controls (B, steps, nu)
    from its reset state, stepped by MuJoCo C with one thread per core (`threads` to cap)."""
    state0 = reset_state(model)
    threads = min(threads or os.cpu_count() or 1, len(controls))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    with mj_rollout.Rollout(nthread=threads) as pool:
        state, _ = pool.rollout(model, datas, np.tile(state0, (len(controls), 1)), controls)
    return np.concatenate([np.broadcast_to(state0, (len(controls), 1, len(state0))), state], axis=1)


def held_velocity_states(model: mujoco.MjModel, targets: np.ndarray, cfg: SimConfig) -> np.ndarray:
    """Full-physics states (B, steps + 1, nstate) of `model` under the velocity servo, driven by
    targets (B, periods, nu) from its reset state (`held_velocity`, one trial after another)."""
    state0, data = reset_state(model), mujoco.MjData(model)
    states = np.empty((len(targets), len(targets[0]) * cfg.substeps + 1, len(state0)))
    for b, target in enumerate(targets):
        states[b, 0] = state0
        held_velocity(model, data, state0, target, cfg, states[b, 1:])
    return states


def speeds_c(
    body: Module,
    params: np.ndarray,
    cfg: SimConfig,
    seconds: float = 60.0,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
    threads: int | None = None,
) -> np.ndarray:
    """Speeds (cm/s, NaN if unstable) of trials in MuJoCo's C simulator (`speeds_c_many`)."""
    cfg = cfg.replace(impl="c")  # the model MuJoCo C runs ("auto" settings resolved for it)
    net = cpg.network(body, rule)
    params = np.asarray(params)
    _check_params(params, net)
    model = mj_model(body, cfg)
    return speeds_c_many([(model, net, params)], cfg, num_periods(seconds, cfg), threads)[0]
