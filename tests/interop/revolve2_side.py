"""The revolve2 half of tests/interop/test_revolve2.py, run by a Python that has revolve2.

revolve2 1.2.4 needs numpy < 2 and JAX numpy >= 2, so the test runs this script in revolve2's
environment (lsevo's repository on PYTHONPATH: it imports only lsevo.robots and
lsevo.interop.revolve2). It reads a JSON request on stdin and writes what revolve2 makes of it
on stdout:

    request  {"bodies": {name: notation}, "controller": record of export_cpg or null,
              "calls": control calls to record, "period": control period (s)}
    response {"bodies": {name: {"back", "standard", "cells", "neighbours", "anchors", "axes"}},
              "controller": {"states", "targets", "warnings"} or null, "versions"}
"""

from __future__ import annotations

import json
import sys
import warnings
from importlib import metadata

import numpy as np
from revolve2.modular_robot import ModularRobotControlInterface
from revolve2.modular_robot.body.base import ActiveHinge
from revolve2.modular_robot.brain.cpg import active_hinges_to_cpg_network_structure_neighbor

from lsevo.interop import revolve2 as interop
from lsevo.robots.body import format, parse


def standard(name: str) -> str | None:
    """The lsevo notation of revolve2's own standard body of that name, if it has one."""
    try:
        from revolve2.standards import modular_robots_v1
    except ImportError:
        return None
    make = getattr(modular_robots_v1, f"{name}_v1", None)
    return None if make is None else format(interop.from_revolve2(make()))


def joints(body) -> tuple[list, list] | tuple[None, None]:
    """Anchors and axes of every hinge joint of revolve2's own MuJoCo model of `body`, in the
    core's frame (origin at its centre), in revolve2's hinge order, at the neutral pose."""
    try:
        import mujoco
        from revolve2.modular_robot_simulation._build_multi_body_systems import (
            BodyToMultiBodySystemConverter,
        )
        from revolve2.simulation.scene import Pose, Scene, UUIDKey
        from revolve2.simulators.mujoco_simulator._scene_to_model import scene_to_model
    except ImportError:
        return None, None
    system, mapping = BodyToMultiBodySystemConverter().convert_robot_body(
        body=body, pose=Pose(), translate_z_aabb=False
    )
    scene = Scene(handler=None)
    scene.add_multi_body_system(system)
    model, where = scene_to_model(scene, 0.001, cast_shadows=False, fast_sim=True)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    core = where.multi_body_system[UUIDKey(system)].id
    frame = data.xmat[core].reshape(3, 3)  # the core's frame: the robot's own axes
    anchors, axes = [], []
    for hinge in body.find_modules_of_type(ActiveHinge):
        joint = mapping.active_hinge_to_joint_hinge[UUIDKey(hinge)]
        j = where.hinge_joint[UUIDKey(joint)].id
        anchors.append((frame.T @ (data.xanchor[j] - data.xpos[core])).tolist())
        axes.append((frame.T @ data.xaxis[j]).tolist())
    return anchors, axes


def describe(notation: str) -> dict:
    """What revolve2 makes of one lsevo body."""
    body = interop.to_revolve2(parse(notation))
    structure, _ = active_hinges_to_cpg_network_structure_neighbor(
        body.find_modules_of_type(ActiveHinge)
    )
    anchors, axes = joints(body)
    return {
        "back": format(interop.from_revolve2(body)),
        "cells": interop.grid_cells(body),
        "neighbours": sorted(interop._key(pair) for pair in structure.connections),
        "anchors": anchors,
        "axes": axes,
    }


class Recorder(ModularRobotControlInterface):
    """revolve2's control interface that records each hinge's target."""

    def __init__(self, hinges: list):
        self.index = {id(h): i for i, h in enumerate(hinges)}
        self.targets = [float("nan")] * len(hinges)

    def set_active_hinge_target(self, active_hinge, target: float) -> None:
        self.targets[self.index[id(active_hinge)]] = target


def run_controller(record: dict, calls: int, period: float) -> dict:
    """revolve2's BrainCpgNetworkStatic and the replay brain of the record, each called
    `calls` times, every state and target recorded, with the warnings they gave; the targets
    are keyed by the hinges' grid cells in revolve2's body."""
    body = interop.to_revolve2(parse(record["body"]))
    hinges = body.find_modules_of_type(ActiveHinge)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        brain = interop.static_brain(record, body)
    instance, replay = brain.make_instance(), interop.replay_brain(record, body).make_instance()
    recorder, replayed = Recorder(hinges), Recorder(hinges)
    states, targets, replay_targets = [], [], []
    for _ in range(calls):
        instance.control(period, sensor_state=None, control_interface=recorder)
        replay.control(period, sensor_state=None, control_interface=replayed)
        states.append(np.asarray(instance._state, dtype=float).tolist())
        targets.append(list(recorder.targets))
        replay_targets.append(list(replayed.targets))
    structure, _ = interop.structure_of(record, hinges)
    return {
        "states": states,
        "targets": targets,
        "replay_targets": replay_targets,
        "cells": interop.grid_cells(body),
        "warnings": [str(w.message) for w in caught],
        "matrix": np.asarray(brain._weight_matrix, dtype=float).tolist(),
        "flat_matrix": structure.make_connection_weights_matrix_from_params(
            interop.revolve2_params(record, structure)
        ).tolist(),
    }


def main() -> None:
    request = json.load(sys.stdin)
    bodies = {name: describe(text) for name, text in request["bodies"].items()}
    for name, facts in bodies.items():
        facts["standard"] = standard(name)
    record = request.get("controller")
    controller = (
        None if record is None else run_controller(record, request["calls"], request["period"])
    )
    versions = {p: metadata.version(p) for p in ("revolve2-modular-robot", "numpy")}
    json.dump({"bodies": bodies, "controller": controller, "versions": versions}, sys.stdout)


if __name__ == "__main__":
    main()
