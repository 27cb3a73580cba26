"""revolve2 interop: V1 bodies both ways, and lsevo's CPG controllers as revolve2 brains.

revolve2 (ci-group/revolve2, `revolve2-modular-robot` 1.2.4) is not a dependency of lsevo: it
needs numpy < 2, and JAX needs numpy >= 2, so the two never share an environment. This module
therefore imports only the standard library, numpy and the pure-Python `lsevo.robots.body` at
module level, and revolve2 inside the functions that build revolve2 objects: it imports in
revolve2's environment (`pip install --no-deps lsevo` there, or lsevo on PYTHONPATH), where a
body or a controller arrives as JSON written in lsevo's (docs/interop.md, the worked example).

Bodies (`to_revolve2`, `from_revolve2`): module for module, lsevo's faces are revolve2's
attachment indices (core FRONT 0, RIGHT 1, BACK 2, LEFT 3; brick FRONT 0, RIGHT 1, LEFT 2;
hinge ATTACHMENT 0) and a rotation of r degrees is revolve2's rotation of r * pi / 180 about
the attachment axis. Children are attached in the order lsevo writes them and read back in the
order revolve2 holds them (the order they were attached), so lsevo's hinge order (a depth-first
walk, children in order) is revolve2's `body.find_modules_of_type(ActiveHinge)` order both ways:
joint i is the same hinge on either side. Rotations come back in (-180, 180] degrees (revolve2
keeps a quaternion, in which 270 and -90 are one rotation).

Controllers (`export_cpg` in lsevo's environment, then `static_brain` or `replay_brain` in
revolve2's): revolve2's CPG integrates X' = W X over X = (x_1..x_n, y_1..y_n) with
W[i, n+i] = w_i, W[n+i, i] = -w_i for hinge i and W[lo, hi] = w, W[hi, lo] = -w for a
connection; lsevo.sim.cpg has the opposite signs, so with the same weights revolve2's matrix is
-1 times lsevo's. A learned lsevo vector p in [0, 1]^d therefore becomes revolve2 weights
-(2 p - 1), each connection keyed by its hinge pair (revolve2 orders connections by a Python
set), with lsevo's reset (x, y) = (-1/sqrt 2, +1/sqrt 2) as the initial state (revolve2's
neighbour brains start at the opposite): revolve2's matrix and first state are then lsevo's.

What no weight mapping removes (revolve2's `BrainCpgInstance`): it clips the state to [-1, 1]
after every step, and its joint target is x * range where lsevo's is tanh(x) * range; it first
calls the brain one control period into the simulation (its targets of period 0 are 0); and it
drives its servos with the targets directly (lsevo slews its set-points at the servo's speed
limit). A learned gait's state leaves [-1, 1] in its first periods (the coupled oscillators
trade amplitude), so `static_brain` (revolve2's `BrainCpgNetworkStatic` of the exported weights)
runs revolve2's own CPG of those weights, not lsevo's gait; it warns when revolve2's neighbour
rule (`active_hinges_to_cpg_network_structure_neighbor`) connects other hinge pairs than the
exported network, whose connections it keeps. `replay_brain` is the exact alternative: a revolve2
brain that sets, on revolve2's k-th control call, lsevo's joint targets of period k (computed by
lsevo's trial code in `export_cpg`), so revolve2 drives lsevo's gait.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from lsevo.robots.body import (
    MAX_DEPTH,
    BodyError,
    Module,
    format,
    hinge_paths,
    parse,
    path_name,
    validate,
    walk,
)
from lsevo.sim.config import DEFAULT_RULE, Rule, SimConfig

# lsevo face -> revolve2 attachment index, per module kind (revolve2's Core, Brick, ActiveHinge)
INDEX: dict[str, dict[str, int]] = {
    "core": {"front": 0, "right": 1, "back": 2, "left": 3},
    "brick": {"front": 0, "right": 1, "left": 2},
    "hinge": {"front": 0},
}
FACE: dict[str, dict[int, str]] = {
    kind: {i: f for f, i in faces.items()} for kind, faces in INDEX.items()
}
V1_CLASS = {"core": "CoreV1", "brick": "BrickV1", "hinge": "ActiveHingeV1"}
KIND = {name: kind for kind, name in V1_CLASS.items()}
CPG_RESET = -math.sqrt(0.5)  # x of lsevo's reset (y is its negative): revolve2's uniform value
RECORD = "lsevo-cpg-for-revolve2"  # the "format" of an exported controller


class InteropError(ValueError):
    """A body or controller that cannot cross between lsevo and revolve2; says what and where."""


# --- bodies ---------------------------------------------------------------------------------


def to_revolve2(body: Module) -> Any:
    """The revolve2 `BodyV1` of an lsevo body (needs revolve2-modular-robot).

    Children are attached in the order written, so revolve2's hinge order is lsevo's.
    """
    from revolve2.modular_robot.body.v1 import ActiveHingeV1, BodyV1, BrickV1

    validate(body)
    made = {"brick": BrickV1, "hinge": ActiveHingeV1}
    result = BodyV1()
    modules: dict[tuple[str, ...], tuple[str, Any]] = {(): ("core", result.core_v1)}
    for path, module in walk(body)[1:]:  # pre-order: a parent is made before its children
        kind, parent = modules[path[:-1]]
        child = made[module.kind](module.rotation * math.pi / 180.0)
        parent.set_child(child, INDEX[kind][path[-1]])
        modules[path] = (module.kind, child)
    return result


def from_revolve2(body: Any) -> Module:
    """The lsevo body of a revolve2 V1 body (a `Body` or its core), validated.

    Duck-typed on revolve2's module interface (`children`, `orientation`), so it needs no
    import of revolve2; InteropError for a module that is not V1 or not a right-angle turn
    about its attachment axis, BodyError (lsevo.robots.body) for a body lsevo cannot lay out
    (a non-planar one).
    """
    core = getattr(body, "core", body)
    stack: list[tuple[Any, tuple[str, ...]]] = [(core, ())]
    built: dict[tuple[str, ...], tuple[str, int, list]] = {}
    while stack:  # pre-order, children in revolve2's order
        module, path = stack.pop()
        if len(path) > MAX_DEPTH:
            raise BodyError(
                f"the body is nested more than {MAX_DEPTH} modules deep (lsevo's limit)"
            )
        kind = _kind(module, path)
        rotation = 0 if kind == "core" else _rotation(module, path)
        built[path] = (kind, rotation, [])
        slots = []
        for index, child in module.children.items():
            if index not in FACE[kind]:
                raise InteropError(f"a {kind} has no attachment {index} (at {path_name(path)})")
            slots.append((child, (*path, FACE[kind][index])))
        if path:
            built[path[:-1]][2].append(path)
        stack += reversed(slots)
    result = _assemble(built, ())
    validate(result)
    return result


def _assemble(built: dict, path: tuple[str, ...]) -> Module:
    """The module at `path` of `from_revolve2`'s table (kind, rotation, child paths)."""
    kind, rotation, children = built[path]
    return Module(kind, rotation, tuple((c[-1], _assemble(built, c)) for c in children))


def _kind(module: Any, path: tuple[str, ...]) -> str:
    """lsevo's kind of a revolve2 V1 module (by its class or a base class's name)."""
    names = [cls.__name__ for cls in type(module).__mro__]
    kind = next((KIND[n] for n in names if n in KIND), None)
    if kind is None:
        raise InteropError(
            f"{type(module).__name__} is not a revolve2 V1 module (CoreV1, BrickV1, "
            f"ActiveHingeV1; lsevo models V1) (at {path_name(path)})"
        )
    if (kind == "core") != (path == ()):
        raise InteropError(f"a {kind} cannot be here (at {path_name(path)})")
    return kind


def _rotation(module: Any, path: tuple[str, ...]) -> int:
    """A revolve2 module's rotation about its attachment axis, in degrees, in (-180, 180]."""
    q = np.asarray(module.orientation, dtype=float)  # pyrr: (x, y, z, w)
    q = q / np.linalg.norm(q)
    angle = math.degrees(2.0 * math.atan2(q[0], q[3]))
    turns = round(angle / 90.0)
    if abs(q[1]) > 1e-6 or abs(q[2]) > 1e-6 or abs(angle - 90.0 * turns) > 1e-4:
        raise InteropError(
            f"orientation {q.round(6).tolist()} is not a right-angle turn about the attachment "
            f"axis (at {path_name(path)})"
        )
    degrees = (90 * turns) % 360
    return degrees - 360 if degrees > 180 else degrees


def grid_cells(body: Any) -> list[tuple[int, int, int]]:
    """revolve2's grid position (x, y, z) of every active hinge, in revolve2's hinge order."""
    from revolve2.modular_robot.body.base import ActiveHinge

    return [
        tuple(int(round(v)) for v in body.grid_position(h))
        for h in body.find_modules_of_type(ActiveHinge)
    ]


# --- controllers ----------------------------------------------------------------------------


def export_cpg(
    body: Module,
    params: Sequence[float],
    rule: Rule = DEFAULT_RULE,
    cfg: SimConfig = SimConfig(),
    seconds: float = 60.0,
) -> dict[str, Any]:
    """A learned controller for revolve2: a JSON-ready record for `static_brain`/`replay_brain`.

    Args:
        body: the robot.
        params: its lsevo controller, d = hinges + connections values in [0, 1] (hinge weights
            in hinge order, then connection weights in `lsevo.sim.cpg.network`'s pair order).
        rule: the CPG neighbour rule the controller was learned with.
        cfg: the trial settings whose control period and motor mapping give the targets.
        seconds: how long a gait the targets cover.

    Returns:
        {"format", "body" (notation), "rule", "hinges" (paths, revolve2's order too),
        "internal" (revolve2 weight per hinge), "connections" ([i, j, weight], i < j hinge
        indices), "initial_state" (revolve2's state layout), "params" (the lsevo vector),
        "output_neuron" (cfg's), "period" (s), "targets" (lsevo's joint targets in rad, one row
        per control period, `lsevo.sim.trial.servo_targets` of the CPG's states)}.

    Raises:
        InteropError: for params of the wrong length or outside [0, 1].
    """
    import jax  # lsevo's environment only

    from lsevo.sim import cpg
    from lsevo.sim.trial import num_periods, servo_targets

    net = cpg.network(body, rule)
    p = np.asarray(params, dtype=float)
    if p.shape != (net.num_params,):
        raise InteropError(
            f"expected {net.num_params} parameters ({net.num_hinges} hinges + "
            f"{len(net.pairs)} connections, rule {rule}), got shape {p.shape}"
        )
    if not (np.isfinite(p).all() and (p >= 0).all() and (p <= 1).all()):
        raise InteropError("controller parameters must be finite and in [0, 1]")
    weights = -(2.0 * p - 1.0)  # revolve2's signs are the opposite of lsevo's
    n = net.num_hinges
    dtype = np.float64 if jax.config.x64_enabled else np.float32  # as the trials compute them
    states = cpg.trajectory(
        cpg.wiring(net), p.astype(dtype), num_periods(seconds, cfg), cfg.control_period
    )
    targets = jax.vmap(lambda state: servo_targets(state, cfg))(states)
    return {
        "format": RECORD,
        "body": format(body),
        "rule": rule,
        "hinges": [path_name(path) for path in hinge_paths(body)],
        "internal": weights[:n].tolist(),
        "connections": [[i, j, float(w)] for (i, j), w in zip(net.pairs, weights[n:], strict=True)],
        "initial_state": [CPG_RESET] * n + [-CPG_RESET] * n,
        "params": p.tolist(),
        "output_neuron": cfg.output_neuron,
        "period": cfg.control_period,
        "targets": np.asarray(targets, dtype=float).tolist(),
    }


def _check_record(record: dict[str, Any], body: Any) -> list[Any]:
    """The record's hinges as revolve2 ActiveHinges of `body`, after checking they match."""
    from revolve2.modular_robot.body.base import ActiveHinge

    if not isinstance(record, dict) or record.get("format") != RECORD:
        raise InteropError(f"not an exported lsevo controller (expected format {RECORD!r})")
    mine = format(from_revolve2(body))
    if mine != format(parse(record["body"])):
        raise InteropError(f"the controller is for {record['body']}, the body is {mine}")
    return body.find_modules_of_type(ActiveHinge)


def static_brain(record: dict[str, Any], body: Any) -> Any:
    """revolve2's `BrainCpgNetworkStatic` of an exported controller, for the revolve2 `body` it
    was exported with (needs revolve2-modular-robot); warns where revolve2's neighbour rule
    connects other hinge pairs. Its state trajectory is lsevo's (module docstring: what
    differs)."""
    from revolve2.modular_robot.brain.cpg import (
        BrainCpgNetworkStatic,
        active_hinges_to_cpg_network_structure_neighbor,
    )

    hinges = _check_record(record, body)
    if record["output_neuron"] != "x":
        raise InteropError(
            f"revolve2's CPG drives its servos with x; this controller was exported with output "
            f"neuron {record['output_neuron']!r}: use replay_brain"
        )
    structure, mapping = structure_of(record, hinges)
    internal = dict(zip(structure.cpgs, record["internal"], strict=True))
    external = dict(zip(_pairs(record, structure.cpgs), _weights(record), strict=True))
    theirs, _ = active_hinges_to_cpg_network_structure_neighbor(hinges)
    _warn_rules(record, {_key(p) for p in theirs.connections})
    return BrainCpgNetworkStatic(
        initial_state=structure.make_uniform_state(CPG_RESET),
        weight_matrix=structure.make_connection_weights_matrix(internal, external),
        output_mapping=mapping,
    )


def structure_of(record: dict[str, Any], hinges: list[Any]) -> tuple[Any, list[tuple[int, Any]]]:
    """revolve2's `CpgNetworkStructure` of the record's network and its output mapping."""
    from revolve2.modular_robot.brain.cpg import CpgNetworkStructure

    cpgs = CpgNetworkStructure.make_cpgs(len(hinges))
    if len(cpgs) != len(record["internal"]):
        raise InteropError(f"{len(record['internal'])} hinge weights for {len(cpgs)} hinges")
    structure = CpgNetworkStructure(cpgs, set(_pairs(record, cpgs)))
    return structure, list(zip(structure.output_indices, hinges, strict=True))


def _pairs(record: dict[str, Any], cpgs: list) -> list:
    """revolve2 `CpgPair`s of the record's connections between `cpgs`, in the record's order."""
    from revolve2.modular_robot.brain.cpg._cpg_network_structure import CpgPair

    return [CpgPair(cpgs[i], cpgs[j]) for i, j, _ in record["connections"]]


def _weights(record: dict[str, Any]) -> list[float]:
    return [float(w) for _, _, w in record["connections"]]


def _key(pair: Any) -> tuple[int, int]:
    return (pair.cpg_index_lowest.index, pair.cpg_index_highest.index)


def _warn_rules(record: dict[str, Any], theirs: set[tuple[int, int]]) -> None:
    """Warn when revolve2's neighbour rule connects other pairs than the record's network."""
    ours = {(i, j) for i, j, _ in record["connections"]}
    if ours == theirs:
        return
    warnings.warn(
        f"revolve2's neighbour rule connects {len(theirs)} hinge pairs of this body, lsevo's "
        f"{record['rule']} rule {len(ours)} (only lsevo's: {sorted(ours - theirs)}, only "
        f"revolve2's: {sorted(theirs - ours)}); the brain keeps lsevo's connections, so it is "
        "not a BrainCpgNetworkNeighbor of revolve2's",
        stacklevel=3,
    )


def revolve2_params(record: dict[str, Any], structure: Any) -> list[float]:
    """The record's weights as the flat vector revolve2 reads for `structure`
    (`BrainCpgNetworkStatic.uniform_from_params`: hinge weights, then one per connection in
    the iteration order of `structure.connections`, a Python set)."""
    weights = dict(
        zip(((i, j) for i, j, _ in record["connections"]), _weights(record), strict=True)
    )
    keys = [_key(pair) for pair in structure.connections]
    if set(keys) != set(weights) or len(record["internal"]) != structure.num_cpgs:
        raise InteropError(
            f"the structure's {structure.num_cpgs} CPGs and connections {sorted(keys)} are not "
            f"the controller's ({len(record['internal'])}, {sorted(weights)})"
        )
    return [*map(float, record["internal"]), *(weights[k] for k in keys)]


def replay_brain(record: dict[str, Any], body: Any) -> Any:
    """A revolve2 `Brain` whose k-th control call (at k control periods) sets the record's
    targets of lsevo's period k on the same hinges: lsevo's joint targets exactly, for as long
    as the record lasts (needs revolve2-modular-robot). revolve2 must call it every `period`
    seconds (its `control_frequency` 1 / period); InteropError otherwise, or past the end."""
    from revolve2.modular_robot.brain import Brain, BrainInstance

    hinges = _check_record(record, body)
    targets, period = record["targets"], float(record["period"])

    class ReplayInstance(BrainInstance):
        """One replay: counts revolve2's control calls."""

        def __init__(self) -> None:
            self.calls = 0

        def control(self, dt: float, sensor_state: Any, control_interface: Any) -> None:
            if abs(dt - period) > 1e-9:
                raise InteropError(
                    f"the gait was exported at {period} s control periods; revolve2 calls every "
                    f"{dt} s (set its control_frequency to {1 / period:g})"
                )
            self.calls += 1
            if self.calls >= len(targets):
                raise InteropError(
                    f"the record holds {len(targets) * period:g} s of targets; export a longer "
                    "gait (export_cpg's seconds)"
                )
            for hinge, target in zip(hinges, targets[self.calls], strict=True):
                control_interface.set_active_hinge_target(hinge, target)

    class ReplayBrain(Brain):
        """lsevo's gait of the record, replayed."""

        def make_instance(self) -> BrainInstance:
            return ReplayInstance()

    return ReplayBrain()
