"""A Gymnasium environment of one lsevo body on MuJoCo C (the `gym` extra: gymnasium >= 1).

Importing this module registers two ids (or name it in make: "lsevo.interop.gym:lsevo/CPG-v0"):

    gymnasium.make("lsevo/Joints-v0", body="spider")  # joint targets every control period
    gymnasium.make("lsevo/CPG-v0", body="spider")     # CPG parameters for a whole trial

`body` is anything `lsevo show` takes (a suite name, a robot file, compact notation) or a
`lsevo.robots.body.Module`; `seconds`, `cfg` (a SimConfig) and `rule` (the CPG neighbour rule)
are the trial's. The physics is the MuJoCo C trials' model (`mj_model(body, cfg)` with impl "c")
with the trials' servo model (`SimConfig.servo`): under the position servo the set-points slew
towards the targets at the servo's speed limit within a control period (`lsevo.sim.trial.slew`,
in float32 as `lsevo.sim.trial.setpoints` computes them); under the velocity servo each period holds
`lsevo.sim.trial.velocity_command`. So an action sequence gives the physics of
`lsevo evaluate`'s MuJoCo C trial.

- "joints": one step is one control period (0.125 s); the action in [-1, 1]^n is the CPG's
  output in a trial: hinge i's servo target is `lsevo.sim.trial.motor_target(action, cfg)`
  (action_i * joint range under the default mapping). An episode lasts `seconds` (truncated at
  the end).
- "cpg": one step is a whole trial of the CPG controller the action gives (d = hinges +
  connections values in [0, 1], `lsevo evaluate`'s parameters); the episode ends with it.

Observation (3 n + 12 floats; `lsevo.rl.envs.RobotEnv`'s layout): hinge angles, hinge
velocities, servo set-points (zeros under the velocity servo, which has none), the core's
orientation (quaternion), linear velocity (world frame) and angular velocity (core frame), and
its planar (x, y) displacement from the start. Reward:
the trial's fitness, planar speed in cm/s: in "cpg" the trial's speed; in "joints" the growth in
the step of the core's planar distance from its start, in cm per second of the step, which
telescopes, so an episode's mean reward is its gait speed as a trial scores it. A simulation that
goes non-finite, or that MuJoCo resets after a blow-up, ends the episode (terminated, reward 0,
info["unstable"] True), where a trial's speed is NaN. The reset is deterministic (the neutral
pose at rest); `info["speed"]` is the episode's speed so far (cm/s).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from lsevo.robots import suite
from lsevo.robots.body import Module
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig
from lsevo.sim.mjcf import mj_model
from lsevo.sim.trial import (
    batch_setpoints,
    motor_target,
    num_periods,
    rollout_c,
    slew,
    velocity_command,
)

CONTROLS = ("joints", "cpg")
IDS = {"joints": "lsevo/Joints-v0", "cpg": "lsevo/CPG-v0"}


class RobotEnv(gymnasium.Env):
    """One body on the flat plane in MuJoCo C: joint targets or a CPG in, planar speed out."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        body: str | Module = "spider",
        control: str = "joints",
        seconds: float = 60.0,
        cfg: SimConfig = SimConfig(),
        rule: cpg.Rule = cpg.DEFAULT_RULE,
    ):
        if control not in CONTROLS:
            raise ValueError(f"control must be one of {CONTROLS}, not {control!r}")
        self.name, self.body = ("robot", body) if isinstance(body, Module) else suite.resolve(body)
        cfg = cfg.replace(impl="c")  # the model MuJoCo C runs ("auto" settings resolved for it)
        self.control, self.cfg, self.rule = control, cfg, rule
        self.periods = num_periods(seconds, cfg)
        self.seconds = self.periods * cfg.control_period
        self.model = mj_model(self.body, cfg)
        self.angles = self.model.jnt_qposadr[self.model.actuator_trnid[:, 0]]
        self.data = mujoco.MjData(self.model)
        self.network = cpg.network(self.body, rule)
        n = self.model.nu
        self.observation_space = spaces.Box(-np.inf, np.inf, (3 * n + 12,), np.float64)
        if control == "joints":
            self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        else:
            self.action_space = spaces.Box(0.0, 1.0, (self.network.num_params,), np.float32)
        mujoco.mj_forward(self.model, self.data)
        self.start = self.data.qpos[:2].copy()
        self._begin()

    def _begin(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self.setpoint = np.zeros(self.model.nu, np.float32)
        self.period, self.distance, self.over = 0, 0.0, False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The neutral pose at rest, set-points 0 (deterministic: `seed` seeds only the action
        space's sampling)."""
        super().reset(seed=seed)
        self._begin()
        return self.observe(), self._info(False)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.over:
            raise RuntimeError("the episode is over: call reset()")
        action = np.asarray(action, np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape}, got {action.shape}"
            )
        stable = self._trial(action) if self.control == "cpg" else self._period(action)
        before, self.distance = self.distance, self._distance()
        if not stable:
            self.over = True
            return self.observe(), 0.0, True, False, self._info(True)
        if self.control == "cpg":
            self.over = True
            return self.observe(), self._speed(), True, False, self._info(False)
        self.period += 1
        reward = 100.0 * (self.distance - before) / self.cfg.control_period
        self.over = self.period == self.periods
        return self.observe(), float(reward), False, self.over, self._info(False)

    def _period(self, action: np.ndarray) -> bool:
        """One control period towards the servo targets of `action`; False if it blew up."""
        target = np.asarray(motor_target(np.clip(action, -1.0, 1.0), self.cfg), np.float32)
        if self.cfg.servo == "velocity":  # one command from the angles at the period's start
            self.data.ctrl[:] = velocity_command(target, self.data.qpos[self.angles], self.cfg)
        max_delta = self.cfg.speed_limit * self.cfg.timestep
        for _ in range(self.cfg.substeps):
            time = self.data.time
            if self.cfg.servo != "velocity":
                self.setpoint = slew(self.setpoint, target, max_delta)
                self.data.ctrl[:] = self.setpoint
            mujoco.mj_step(self.model, self.data)
            if not (np.isfinite(self.data.qpos).all() and self.data.time > time):
                return False
        return True

    def _trial(self, params: np.ndarray) -> bool:
        """A whole trial of the CPG `params` (lsevo's MuJoCo C trial); False if unstable."""
        if not np.all((params >= 0) & (params <= 1)):
            raise ValueError("CPG parameters must be in [0, 1]")
        states, speeds = rollout_c(self.body, params[None], self.cfg, self.seconds, self.rule, 1)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        mujoco.mj_setState(self.model, self.data, states[0, -1], spec)
        mujoco.mj_forward(self.model, self.data)
        if self.cfg.servo != "velocity":  # the last set-point of the trial's controls
            controls = batch_setpoints(self.network, self.cfg, self.periods, params[None])
            self.setpoint = controls[0, -1].astype(np.float32)
        self.period = self.periods
        return bool(np.isfinite(speeds[0]))

    def _distance(self) -> float:
        return float(np.linalg.norm(self.data.qpos[:2] - self.start))

    def _speed(self) -> float:
        elapsed = self.period * self.cfg.control_period
        return 100.0 * self.distance / elapsed if elapsed else 0.0

    def _info(self, unstable: bool) -> dict[str, Any]:
        speed = float("nan") if unstable else self._speed()
        return {"speed": speed, "time": self.period * self.cfg.control_period, "unstable": unstable}

    def observe(self) -> np.ndarray:
        """Hinge angles, velocities, set-points; core quaternion, velocities, planar offset."""
        qpos, qvel = self.data.qpos, self.data.qvel
        parts = [qpos[7:], qvel[6:], self.setpoint, qpos[3:7], qvel[:6], qpos[:2] - self.start]
        return np.concatenate(parts).astype(np.float64)


def register() -> None:
    """Register the two ids (done on import)."""
    for control, env_id in IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=RobotEnv, kwargs={"control": control})


register()
