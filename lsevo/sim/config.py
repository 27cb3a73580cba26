"""SimConfig: the physics, servo and simulator settings of a trial, parsed once and passed on;
Lanes: how the simulators take a tick's trials into lanes; the options of both, and the CPG's
neighbour rule, as Literal types (here, without JAX, for every layer that parses them)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, get_args, get_origin, get_type_hints

from lsevo.runtime.checks import CheckError, check_keys, is_number

# The string-valued settings, each a Literal: its values are what SimConfig accepts.
Impl = Literal["auto", "jax", "warp", "c"]  # simulators: see SimConfig.impl, lsevo.sim.backend
Integrator = Literal["implicitfast", "RK4", "Euler"]
Collision = Literal["auto", "spheres", "boxes"]
MotorMapping = Literal["scaled", "code"]
OutputNeuron = Literal["x", "b"]
Servo = Literal["position", "velocity"]
IMPLS: tuple[Impl, ...] = get_args(Impl)
# The CPG's neighbour rule (lsevo.sim.cpg.network): hinges at grid distance <= 2 (the paper's
# text) or exactly 2 (the authors' code); DEFAULT_RULE is the default wherever a rule is taken.
Rule = Literal["within2", "exactly2"]
RULES: tuple[Rule, ...] = get_args(Rule)
DEFAULT_RULE: Rule = "within2"


def runs_c(impl: str) -> bool:
    """Whether `impl` is MuJoCo C, which steps each body's own model: built lean, its floor
    contacts boxes unless `collision` says otherwise. The one place that tells the simulators
    apart by name, with `runs_warp`; every other impl but "auto" is MJX's."""
    return impl == "c"


def runs_warp(impl: str) -> bool:
    """Whether `impl` is MJX on MuJoCo Warp, whose batches carry per-world model fields and
    whose data holds contact buffers sized for a batch (lsevo.sim.backend)."""
    return impl == "warp"


@dataclass(frozen=True)
class SimConfig:
    """Physics and servo settings of a trial; the defaults are lsevo's fast MJX settings."""

    timestep: float = 0.005
    # implicitfast: one forward pass a step (RK4 makes four) and, at 5 ms, as close to the
    # reference as RK4 (docs/fidelity.md, "Time step and integrator")
    integrator: Integrator = "implicitfast"
    solver: str = "Newton"
    iterations: int = 4
    ls_iterations: int = 8
    # floor contact: "spheres" (corner proxies, MJX's cheap primitive), "boxes" (the boxes
    # themselves, as the reference), or "auto": boxes on MuJoCo C, which collides boxes natively
    # and faster than 8 spheres a box, spheres on MJX (docs/fidelity.md, docs/performance.md)
    collision: Collision = "auto"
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
    # authors' code, 2 * clip(out, 0, 1) - 1, every negative output at -1 rad (docs/reproduction.md)
    motor_mapping: MotorMapping = "scaled"
    # CPG neuron that drives the servo: "x", the coupled neuron of the paper's equations, or "b",
    # the authors' code's B neuron: the uncoupled one, whose state in that code is -y (its
    # network runs from the opposite initial state, so every code state is -1 times lsevo's)
    output_neuron: OutputNeuron = "x"
    output_scale: float = 1.0  # s in the output s * tanh(neuron) (the code's signal_factor_all)
    # servo law: "position", a kp / kv position servo whose set-point slews to the target at
    # speed_limit; or "velocity", the authors' code: at every control update a velocity
    # command clip((target - angle) / control_period, +-speed_limit), held for the period,
    # tracked by a velocity servo of gain velocity_gain; both within +-torque_limit
    servo: Servo = "position"
    velocity_gain: float = 2.0  # N m s / rad: about 1 ms to track a step (armature 0.002)
    torque_limit: float = 0.948  # N m (revolve2); paper code 0.921
    speed_limit: float = 6.34  # rad/s servo set-point slew rate (revolve2); paper code 5.24
    kp: float = 5.0
    kv: float = 0.05
    armature: float = 0.002
    control_period: float = 0.125  # s, the CPG / motor update (8 Hz)
    start_height: float = 0.001  # gap (m) between the lowest box and the floor at reset
    start_yaw: float = 0.0  # heading (rad) of the core about the vertical at reset
    # physics steps per loop iteration within a control period (lax.scan's unroll): fewer loop
    # round trips for a longer compile; the same physics (docs/performance.md, the levers)
    unroll: int = 1
    # the simulator (lsevo.sim.backend): "jax" (MJX), "warp" (MJX on MuJoCo Warp), "c" (MuJoCo C),
    # or "auto": MuJoCo C where JAX runs on the CPU, MJX-JAX on an accelerator
    impl: Impl = "auto"

    def __post_init__(self) -> None:
        ratio = self.control_period / self.timestep
        if self.timestep <= 0 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"SimConfig: control_period {self.control_period} s must be a whole number "
                f"of timesteps ({self.timestep} s)"
            )
        if self.corners not in (4, 8):
            raise ValueError(f"SimConfig: corners must be 4 or 8, not {self.corners!r}")
        if not 1 <= self.unroll <= self.substeps:
            raise ValueError(
                f"SimConfig: unroll {self.unroll} must be between 1 and the {self.substeps} "
                "physics steps of a control period"
            )
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"SimConfig: {name} must be one of {', '.join(map(repr, allowed))}, "
                    f"not {getattr(self, name)!r}"
                )

    @property
    def geometry(self) -> Collision:
        """The floor-contact geometry a model is built with: `collision`, "auto" resolved by
        the simulator (boxes on MuJoCo C; spheres on MJX, or while impl is unresolved)."""
        if self.collision != "auto":
            return self.collision
        return "boxes" if runs_c(self.impl) else "spheres"

    @property
    def lean(self) -> bool:
        """Whether the model is built in MuJoCo C's lean form (lsevo.sim.mjcf): robot-floor
        contacts as explicit pairs, no island pass; the same physics, bitwise."""
        return runs_c(self.impl) and not self.self_collision

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.timestep)

    def replace(self, **changes) -> SimConfig:
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, table: Any, where: str) -> SimConfig:
        """The SimConfig of a [simulation] table (or `lsevo.learn`'s `simulation`), checked:
        CheckError, one line naming `where` and the key, for an unknown key, a value that does
        not fit its field (`check_value`) or settings that do not fit together. Lists become
        tuples (TOML and JSON have no tuples)."""
        if not isinstance(table, Mapping):
            raise CheckError(f"{where}: [simulation] must be a table, got {table!r}")
        check_keys(where, "simulation", table, (f.name for f in dataclasses.fields(cls)))
        for key, value in table.items():
            check_value(where, key, value)
        try:
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})
        except (TypeError, ValueError) as e:
            raise CheckError(f"{where}: [simulation]: {e}") from None


# The settings a [simulation] table must give a positive value.
POSITIVE = frozenset(
    {"timestep", "control_period", "iterations", "ls_iterations", "corners", "unroll", "kp"}
    | {"corner_radius", "joint_range", "torque_limit", "speed_limit"}
)


def check_value(where: str, key: str, value: Any) -> None:
    """CheckError unless `value` fits SimConfig field `key`: the type of its default (a number
    for a float, a list or tuple of as many numbers for a tuple), finite, and positive where
    POSITIVE says so."""
    default = getattr(SimConfig(), key)
    if isinstance(default, bool | str):
        meaning = "true or false" if isinstance(default, bool) else "a string"
        fits, numbers = isinstance(value, type(default)), []
    elif isinstance(default, tuple):
        meaning = f"a list of {len(default)} numbers"
        fits = isinstance(value, list | tuple) and len(value) == len(default)
        numbers = list(value) if fits else []
        fits = fits and all(map(is_number, numbers))
    else:
        meaning = "an integer" if isinstance(default, int) else "a number"
        fits = is_number(value) and (isinstance(value, int) or isinstance(default, float))
        numbers = [value]
    if fits and numbers:
        meaning += ", finite" + (" and > 0" if key in POSITIVE else "")
        fits = all(math.isfinite(v) and (v > 0 or key not in POSITIVE) for v in numbers)
    if not fits:
        raise CheckError(f"{where}: simulation.{key} must be {meaning}, got {value!r}")


# The string-valued settings and their values, from the fields' Literal types.
_CHOICES: dict[str, tuple[str, ...]] = {
    name: get_args(hint)
    for name, hint in get_type_hints(SimConfig).items()
    if get_origin(hint) is Literal
}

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


@dataclass(frozen=True)
class Lanes:
    """[engine] settings of how trials take lanes: lane counts 8 * lane_growth^k, the padding
    a batch may waste (lsevo.sim.union.group), and MuJoCo C's threads and Dask cluster (these
    two are not part of the experiment: not in to_dict, a resumed run may change them)."""

    lane_growth: int = 2
    max_waste: float = 2.0
    threads: int | None = None  # None: one per core
    cluster: str | None = None  # lsevo.sim.cluster's address, a scheduler file or local:N
