"""MuJoCo's interactive viewer replaying a gait (`lsevo render DIR --robot R --viewer`).

The replay is `lsevo.analysis.render.replay`'s MuJoCo C trial (the trial's model, set-points
and simulator), shown on `render.scene_model`'s coloured copy of the model: `play` sets the
viewer's state to the trial's state at the wall-clock time since it started (real time, looping
at the end), so what the window shows is the trial `lsevo evaluate` scores. `view` opens the
window (`mujoco.viewer.launch_passive`, which needs a desktop: $DISPLAY and libglfw3; on macOS
run it under mjpython), the camera tracking the core, and plays until the window is closed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from lsevo.analysis import render
from lsevo.robots.body import Module
from lsevo.sim import cpg
from lsevo.sim.config import SimConfig

FRAME_SECONDS = 1 / 60  # wall time between two frames the viewer shows
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class Replay:
    """A trial to show: the rendering model, its full-physics states, its speed (cm/s)."""

    model: mujoco.MjModel
    states: np.ndarray  # (steps + 1, nstate), from the reset state on
    timestep: float
    speed: float

    def index(self, seconds: float) -> int:
        """The state at `seconds` of wall time since the start, looping over the trial."""
        return round(seconds / self.timestep) % len(self.states)


def replay(
    body: Module,
    params: np.ndarray,
    seconds: float,
    cfg: SimConfig = render.DEFAULT_CFG,
    rule: cpg.Rule = cpg.DEFAULT_RULE,
) -> Replay:
    """The MuJoCo C trial of one controller, ready to show."""
    states, speed = render.replay(body, params, seconds, cfg, rule)
    return Replay(render.scene_model(body, cfg), states, cfg.timestep, speed)


def play(
    handle: Any,
    shown: Replay,
    data: mujoco.MjData,
    clock: Callable[[], float] = time.perf_counter,
    pause: Callable[[float], None] = time.sleep,
) -> int:
    """Show the replay in a passive viewer `handle` until it closes; the frames shown.

    Each frame sets `data` (the viewer's) to the state at the clock's time since the start,
    under the viewer's lock, and syncs the window.
    """
    start, frames = clock(), 0
    while handle.is_running():
        with handle.lock():
            mujoco.mj_setState(shown.model, data, shown.states[shown.index(clock() - start)], STATE)
            mujoco.mj_forward(shown.model, data)
        handle.sync()
        frames += 1
        pause(FRAME_SECONDS)
    return frames


def view(shown: Replay) -> int:
    """Open MuJoCo's viewer on the replay and play it until the window is closed.

    Raises:
        render.RenderError: no desktop to open a window on.
    """
    import mujoco.viewer

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise render.RenderError(
            f"the viewer needs a desktop: no $DISPLAY; it needs {render.GL_NEEDS['glfw']} "
            "(without one, film the gait: lsevo render without --viewer)"
        )
    data = mujoco.MjData(shown.model)
    with mujoco.viewer.launch_passive(shown.model, data) as handle:
        handle.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        handle.cam.trackbodyid = shown.model.body("core").id
        return play(handle, shown, data)
