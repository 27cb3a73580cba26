"""Body tree -> MJCF -> MuJoCo model, with the revolve2 V1 module geometry.

Every module is placed in an attachment frame: origin at the slot on its parent, x pointing
outward, z up before the module's own rotation (a turn about x). Bricks and hinge frames are
rigid parts of the nearest moving body; each active hinge starts a new body (servo + plate)
with one hinge joint about its local y and one position servo. Numbers follow robots.md.

Contacts are a switchable setting (`SimConfig.collision`): "spheres" puts a small sphere at
each corner of every part box (the lowest points of a box on a plane are its corners, so
this matches box-floor contact while MJX handles spheres cheaply and robustly; `corners = 4`
keeps the four lowest in the neutral pose); "boxes" lets
the boxes themselves collide (the reference). `self_collision` lets parts of different bodies
touch each other; off, only the floor touches the robot.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

with contextlib.redirect_stdout(io.StringIO()):  # MJX prints to stdout when warp is absent
    from mujoco import mjx  # noqa: F401  (re-exported: import mjx from here)

from lsevo import cpu_linalg, tree_barrier
from lsevo.body import Module, hinge_paths, walk

# Two XLA:CPU problems MJX runs into: see lsevo.tree_barrier and lsevo.cpu_linalg.
tree_barrier.install()
cpu_linalg.install()

# Part boxes: full size (x, y, z) in m and mass in kg (robots.md, "V1 module facts"). Lengths
# are revolve2 1.2.4's exact ones (issue 28): robots.md rounds three of them (0.0314, 0.0525,
# 0.0345), which adds up to 0.8 mm along the snake's chain.
CORE_SIZE, CORE_MASS, CORE_SLOT = (0.089, 0.089, 0.0603), 0.250, 0.0445
BRICK_SIZE, BRICK_MASS = (0.06288625, 0.06288625, 0.0603), 0.030
BRICK_SLOT = BRICK_SIZE[0] / 2  # 0.031443125: children on the brick's faces
FRAME_SIZE, FRAME_MASS, FRAME_X = (0.018, 0.053, 0.0165891), 0.011, 0.009
SERVO_SIZE, SERVO_MASS, SERVO_X = (0.0583, 0.0512, 0.020), 0.058, 0.052525
PLATE_SIZE, PLATE_MASS, PLATE_X = (0.002, 0.053, 0.053), 0.020, 0.03015
JOINT_X = 0.034525  # joint axis distance from the parent slot
HINGE_CHILD_X = 0.03115  # child slot beyond the servo origin
FACE_ANGLE = {"front": 0.0, "left": 90.0, "back": 180.0, "right": -90.0}
IMPLS = ("auto", "jax", "warp", "c")  # simulators: see SimConfig.impl and lsevo.backend


@dataclass(frozen=True)
class SimConfig:
    """Physics and servo settings of a trial; the defaults are lsevo's fast MJX settings."""

    timestep: float = 0.005
    # implicitfast: one forward pass a step (RK4 makes four) and, at 5 ms, as close to the
    # reference as RK4 (docs/fidelity.md, "Time step and integrator")
    integrator: str = "implicitfast"  # "implicitfast" | "RK4" | "Euler"
    solver: str = "Newton"
    iterations: int = 4
    ls_iterations: int = 8
    collision: str = "spheres"  # "spheres" (corner proxies) | "boxes"
    corner_radius: float = 0.002  # sphere radius of the corner proxies (m)
    # corner spheres per part box: 8, or 4 (those lowest in the neutral pose: half the floor
    # contacts, if no part turns upside down; docs/fidelity.md measures it)
    corners: int = 8
    self_collision: bool = False  # parts of different bodies may touch each other
    frames_collide: bool = False  # the small static hinge-frame boxes take part in contacts
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)  # MuJoCo's default
    cone: str = "pyramidal"
    joint_range: float = 1.047  # rad (revolve2); the paper's Gazebo code used 1.0
    # CPG output -> servo target (rad): "scaled" out * joint_range (the text); "code" the
    # authors' code, 2 * clip(out, 0, 1) - 1, every negative output at -1 rad (paper-details.md)
    motor_mapping: str = "scaled"
    torque_limit: float = 0.948  # N m (revolve2); paper code 0.921
    speed_limit: float = 6.34  # rad/s servo set-point slew rate (revolve2); paper code 5.24
    kp: float = 5.0
    kv: float = 0.05
    armature: float = 0.002
    control_period: float = 0.125  # s, the CPG / motor update (8 Hz)
    start_height: float = 0.001  # gap (m) between the lowest box and the floor at reset
    # physics steps per loop iteration within a control period (lax.scan's unroll): fewer loop
    # round trips for a longer compile; the same physics (docs/performance.md, the levers)
    unroll: int = 1
    # the simulator (lsevo.backend): "jax" (MJX), "warp" (MJX on MuJoCo Warp), "c" (MuJoCo C),
    # or "auto": MuJoCo C where JAX runs on the CPU, MJX-JAX on an accelerator
    impl: str = "auto"

    def __post_init__(self) -> None:
        ratio = self.control_period / self.timestep
        if self.timestep <= 0 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"SimConfig: control_period {self.control_period} s must be a whole number "
                f"of timesteps ({self.timestep} s)"
            )
        if self.integrator not in ("RK4", "Euler", "implicitfast"):
            raise ValueError(f"SimConfig: unknown integrator {self.integrator!r}")
        if self.corners not in (4, 8):
            raise ValueError(f"SimConfig: corners must be 4 or 8, not {self.corners!r}")
        if not 1 <= self.unroll <= self.substeps:
            raise ValueError(
                f"SimConfig: unroll {self.unroll} must be between 1 and the {self.substeps} "
                "physics steps of a control period"
            )
        if self.motor_mapping not in ("scaled", "code"):
            raise ValueError(
                f"SimConfig: motor_mapping must be 'scaled' or 'code', not {self.motor_mapping!r}"
            )
        if self.impl not in IMPLS:
            raise ValueError(
                f"SimConfig: impl must be one of {', '.join(map(repr, IMPLS))}, not {self.impl!r}"
            )
        if self.collision not in ("spheres", "boxes"):
            raise ValueError(
                f"SimConfig: collision must be 'spheres' or 'boxes', not {self.collision!r}"
            )

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.timestep)

    def replace(self, **changes) -> SimConfig:
        return dataclasses.replace(self, **changes)


# MuJoCo's C simulator at 1 ms with RK4, full box geometry and every contact: the reference.
REFERENCE = SimConfig(
    timestep=0.001,
    integrator="RK4",
    collision="boxes",
    self_collision=True,
    frames_collide=True,
    iterations=100,
    ls_iterations=50,
)


def _rot_x(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _pose(pos, rot) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, pos
    return t


def _fmt(values) -> str:
    return " ".join(f"{v:.9g}" for v in np.asarray(values, dtype=float).ravel())


def _quat(rot: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot).ravel())
    return q


class _Builder:
    """Writes parts into MJCF bodies; one instance builds one robot."""

    def __init__(self, cfg: SimConfig):
        self.cfg = cfg
        self.parts = 0
        self.lowest = np.inf  # lowest box corner (m) in the neutral pose, core centre at z = 0

    def part(
        self,
        body: ET.Element,
        world: np.ndarray,
        frame: np.ndarray,
        centre_x: float,
        size,
        mass: float,
        collides: bool,
    ) -> None:
        """A box part centred `centre_x` along the frame's x in `body` (whose world pose in the
        neutral pose is `world`); mass from the box, contact per cfg."""
        pose = frame @ _pose((centre_x, 0.0, 0.0), np.eye(3))
        half = np.asarray(size) / 2
        self.lowest = min(self.lowest, _lowest_corner(world @ pose, half))
        boxes_touch = collides and self.cfg.collision == "boxes"
        ET.SubElement(
            body,
            "geom",
            {
                "name": f"part{self.parts}",
                "type": "box",
                "size": _fmt(half),
                "mass": f"{mass:.9g}",
                "pos": _fmt(pose[:3, 3]),
                "quat": _fmt(_quat(pose[:3, :3])),
                **self._contact(boxes_touch),
            },
        )
        if collides and self.cfg.collision == "spheres":
            r = min(self.cfg.corner_radius, *half)
            corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)
            centres = [pose @ np.append(corner * (half - r), 1.0) for corner in corners]
            heights = [(world @ centre)[2] for centre in centres]
            for k in sorted(np.argsort(heights, kind="stable")[: self.cfg.corners]):
                centre = centres[k]
                ET.SubElement(
                    body,
                    "geom",
                    {
                        "type": "sphere",
                        "size": f"{r:.9g}",
                        "mass": "0",
                        "pos": _fmt(centre[:3]),
                        **self._contact(True),
                    },
                )
        self.parts += 1

    def _contact(self, touches: bool) -> dict[str, str]:
        """contype/conaffinity: the floor is contype 1; robot geoms touch it (and each other)."""
        if not touches:
            return {"contype": "0", "conaffinity": "0"}
        return {"contype": "1" if self.cfg.self_collision else "0", "conaffinity": "1"}


def _lowest_corner(pose: np.ndarray, half: np.ndarray) -> float:
    """Height of the lowest corner of a box of half-sizes ``half`` at world ``pose``."""
    return float(pose[2, 3] - np.abs(pose[2, :3]) @ half)


def mjcf(body: Module, cfg: SimConfig = SimConfig(), name: str = "robot") -> str:
    """The MJCF XML of a robot on a flat plane, one hinge joint and servo per active hinge."""
    root = ET.Element("mujoco", {"model": name})
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true"})
    ET.SubElement(
        root,
        "option",
        {
            "timestep": f"{cfg.timestep:.9g}",
            "integrator": cfg.integrator,
            "solver": cfg.solver,
            "iterations": str(cfg.iterations),
            "ls_iterations": str(cfg.ls_iterations),
            "cone": cfg.cone,
            "gravity": "0 0 -9.81",
        },
    )
    default = ET.SubElement(ET.SubElement(root, "default"), "geom")
    default.set("friction", _fmt(cfg.friction))
    default.set("condim", "3")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(
        world,
        "geom",
        {"name": "floor", "type": "plane", "size": "0 0 0.05", "contype": "1", "conaffinity": "1"},
    )
    # built with the core's centre at z = 0, then raised so that the lowest box of the whole body
    # (not always the core: a brick rolled 90 degrees is 62.9 mm tall) is start_height up
    core_pose = np.eye(4)
    core = ET.SubElement(world, "body", {"name": "core"})
    ET.SubElement(core, "freejoint", {"name": "root"})
    actuators = ET.SubElement(root, "actuator")
    build = _Builder(cfg)
    joint_names = {path: f"hinge{i}" for i, path in enumerate(hinge_paths(body))}
    # Each module's ((MJCF body, its world pose), pose of its child-slot frame for each face).
    slots: dict[tuple, tuple[tuple[ET.Element, np.ndarray], dict[str, np.ndarray]]] = {}
    for path, module in walk(body):
        if not path:
            build.part(core, core_pose, np.eye(4), 0.0, CORE_SIZE, CORE_MASS, True)
            slots[path] = (
                (core, core_pose),
                {f: _face(np.eye(4), CORE_SLOT, f) for f in FACE_ANGLE},
            )
            continue
        parent_body, faces = slots[path[:-1]]
        frame = faces[path[-1]] @ _pose((0, 0, 0), _rot_x(module.rotation))
        if module.kind == "brick":
            build.part(*parent_body, frame, BRICK_SLOT, BRICK_SIZE, BRICK_MASS, True)
            centre = frame @ _pose((BRICK_SLOT, 0, 0), np.eye(3))
            slots[path] = (
                parent_body,
                {f: _face(centre, BRICK_SLOT, f) for f in ("front", "left", "right")},
            )
        elif module.kind == "hinge":
            build.part(*parent_body, frame, FRAME_X, FRAME_SIZE, FRAME_MASS, cfg.frames_collide)
            servo_pose = frame @ _pose((SERVO_X, 0, 0), np.eye(3))
            joint = joint_names[path]
            servo = ET.SubElement(
                parent_body[0],
                "body",
                {
                    "name": joint,
                    "pos": _fmt(servo_pose[:3, 3]),
                    "quat": _fmt(_quat(servo_pose[:3, :3])),
                },
            )
            ET.SubElement(
                servo,
                "joint",
                {
                    "name": joint,
                    "type": "hinge",
                    "pos": _fmt((JOINT_X - SERVO_X, 0, 0)),
                    "axis": "0 1 0",
                    "range": _fmt((-cfg.joint_range, cfg.joint_range)),
                    "armature": f"{cfg.armature:.9g}",
                },
            )
            servo_body = (servo, parent_body[1] @ servo_pose)
            build.part(*servo_body, np.eye(4), 0.0, SERVO_SIZE, SERVO_MASS, True)
            build.part(*servo_body, np.eye(4), PLATE_X, PLATE_SIZE, PLATE_MASS, True)
            ET.SubElement(
                actuators,
                "position",
                {
                    "name": joint,
                    "joint": joint,
                    "kp": f"{cfg.kp:.9g}",
                    "kv": f"{cfg.kv:.9g}",
                    "ctrlrange": _fmt((-cfg.joint_range, cfg.joint_range)),
                    "forcerange": _fmt((-cfg.torque_limit, cfg.torque_limit)),
                },
            )
            slots[path] = (servo_body, {"front": _pose((HINGE_CHILD_X, 0, 0), np.eye(3))})
        else:
            raise ValueError(f"mjcf: unexpected module kind {module.kind!r} at {path}")
    core.set("pos", _fmt((0.0, 0.0, cfg.start_height - build.lowest)))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _face(centre: np.ndarray, offset: float, face: str) -> np.ndarray:
    """Frame of a child slot: `offset` from the centre along the face's direction, x outward."""
    rot = _rot_z(FACE_ANGLE[face])
    return centre @ _pose(rot @ np.array([offset, 0.0, 0.0]), rot)


def mj_model(body: Module, cfg: SimConfig = SimConfig(), name: str = "robot") -> mujoco.MjModel:
    """Compiled MuJoCo model of a robot."""
    return mujoco.MjModel.from_xml_string(mjcf(body, cfg, name))
