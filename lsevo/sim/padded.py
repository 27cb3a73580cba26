"""Padded batches: different bodies compiled into one MJX model whose static structure is shared.

MJX vmaps only models of identical static structure (kinematic tree, joint, geom and
actuator types and counts, contype/conaffinity, ...); positions, masses, sizes, axes and
gains are arrays and may differ per robot. `build` takes, for a group of bodies, their union
structure (lsevo.sim.union), writes one padded MjModel per robot of that structure, then stacks
them into a single `mjx.Model` whose leading axis is the robot. A robot fills the slots its
links map to with its own MJCF elements, attributes unchanged (the same geoms in the same moving
body with the same contacts), the rest with padding.

Inert padding, numerically (after compiling the robot's padded MJCF):
- every padding geom has the types and contact bits its union geom needs, but size 1e-4 m,
  mass 0, margin -1 m and gap 1 m: its contacts, with the floor or (self_collision) with
  anything, are never active, in MJX (active below margin1 + margin2) or in MuJoCo C (below
  max margin - max gap);
- a spare part set in a used slot: padding geoms around the link's origin (each on its own
  spot of a 3 mm grid), the centre of its core or servo box, well inside the robot;
- an unused slot: its body sits at its parent's origin with padding geoms only, its
  placeholder inertia (the compiler needs one) is set to mass 0 and inertia 0, its joint
  axis to 0 (a zero-axis hinge has no motion subspace: it stays at q = 0 exactly and couples
  to nothing), its dof armature to 1e-6 (keeps the mass matrix regular while adding little to
  the trace of M, which MJX's solver uses to scale its tolerances), its servo's gain and
  bias to 0 (its control does nothing);
- then `mujoco.mj_setConst` recomputes the derived constants (subtree masses, inverse
  weights, actuator_acc0).
`mjx.put_model` keeps some fields as static metadata, which must agree for models to stack.
Those MJX never reads (the "same frame" and "simple body" flags, hfield bounds) are set to
zeros; any other difference is an error naming the field.

Hinges. `hinge_index[r, i]` is the union actuator of robot r's hinge i (hinge_paths order);
union actuator a drives joint a + 1 (joint 0 is the core's free joint), qpos 7 + a, dof
6 + a. Rows are padded with `num_actuators`, an out-of-range index that `scatter` drops, so
padded servos get ctrl 0 (`lsevo.sim.trial.rollout` drives a padded model this way).
"""

from __future__ import annotations

import dataclasses
import itertools
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from lsevo.robots.body import Module
from lsevo.sim import backend
from lsevo.sim.backend import mjx
from lsevo.sim.config import SimConfig, runs_warp
from lsevo.sim.mjcf import mj_model
from lsevo.sim.trial import scatter
from lsevo.sim.union import (
    SIZES,
    Cost,
    Layout,
    Signature,
    Slot,
    own_slots,
    scenes,
    slot_cost,
    union,
    waste,
)

TINY = "0.0001"  # size (m) of a padding geom
SPACING = 3e-4  # m between padding geoms
INERT_ARMATURE = 1e-6  # armature of a padding dof
_DEFAULT = SimConfig()
# mjx.Model metadata that MJX never reads (mujoco-mjx 3.17: the "same frame" and "simple body"
# flags; the hfield bounds, which only height fields use); set to zeros so that models stack and
# batches of one structure share their compiled code.
_UNREAD = ("body_sameframe", "geom_sameframe", "site_sameframe", "body_simple", "dof_simplenum")
_UNREAD_IMPL = ("geom_rbound_hfield",)


# --- padded models -----------------------------------------------------------------------


@dataclass(frozen=True)
class _Templates:
    """Elements that padding slots copy: a hinge joint and its servo."""

    joint: ET.Element | None
    actuator: ET.Element | None


def _templates(root: Slot) -> _Templates:
    links = [link for slot in root.preorder() for link in slot.links.values()]
    hinge = next((link for link in links if link.hinge >= 0), None)
    if hinge is None and len(root.preorder()) > 1:
        raise ValueError("a layout with hinge slots needs at least one body with a hinge")
    return _Templates(hinge and hinge.joint, hinge and hinge.actuator)


def _copy(element: ET.Element, **attrib: str) -> ET.Element:
    """A childless copy of an element (its name dropped), attributes updated."""
    kept = {k: v for k, v in element.attrib.items() if k != "name"}
    return ET.Element(element.tag, {**kept, **attrib})


@dataclass
class _Writer:
    """Writes robot r's padded MJCF bodies; servos go to `servos`."""

    r: int
    names: dict[int, str]
    templates: _Templates
    servos: ET.Element
    spots: Iterator[int] = field(default_factory=itertools.count)

    def body(self, slot: Slot) -> ET.Element:
        """The <body> of a slot, with its children's."""
        link, name = slot.links.get(self.r), self.names[id(slot)]
        if link is not None:
            body = _copy(link.body, name=name)
            body.append(_copy(link.joint, name=name))
        else:
            body = ET.Element("body", {"name": name})
            ET.SubElement(body, "inertial", {"pos": "0 0 0", "mass": "1", "diaginertia": "1 1 1"})
            body.append(_copy(self.templates.joint, name=name))
        if body[-1].tag == "joint":
            servo = link.actuator if link is not None else self.templates.actuator
            self.servos.append(_copy(servo, name=name, joint=name))
        for sig, count in slot.counts.items():
            own = link.parts.get(sig, []) if link is not None else []
            body.extend(_copy(geom) for part in own for geom in part)
            for _ in range(count - len(own)):
                body.extend(self.padding(sig))
        body.extend(self.body(child) for child in slot.children)
        return body

    def padding(self, sig: Signature) -> list[ET.Element]:
        """Padding geoms of a part set's signature (types, contype, conaffinity; module
        docstring).

        Each sits at its own spot of a 3 mm grid around the body origin, so that padding
        geoms do not overlap: MuJoCo C would list every overlapping pair as a contact.
        """
        geoms = []
        for kind, contype, conaffinity in sig:
            k = next(self.spots)
            spot = [SPACING * (k // 10**axis % 10 - 4.5) for axis in range(3)]
            geoms.append(
                ET.Element(
                    "geom",
                    {
                        "type": kind,
                        "contype": contype,
                        "conaffinity": conaffinity,
                        "mass": "0",
                        "size": " ".join([TINY] * SIZES[kind]),
                        "pos": " ".join(f"{x:.6g}" for x in spot),
                        "margin": "-1",
                        "gap": "1",
                    },
                )
            )
        return geoms


def _padded_model(
    scene: ET.Element, root: Slot, r: int, names: dict[int, str], templates: _Templates
) -> mujoco.MjModel:
    """Compile robot r's padded MJCF, then make its unused slots inert (module docstring)."""
    writer = _Writer(r, names, templates, scene.find("actuator"))
    scene.find("worldbody").append(writer.body(root))
    model = mujoco.MjModel.from_xml_string(ET.tostring(scene, encoding="unicode"))
    for slot in root.preorder()[1:]:
        if r not in slot.links:
            name = names[id(slot)]
            body, joint, servo = model.body(name).id, model.joint(name).id, model.actuator(name).id
            model.body_mass[body], model.body_inertia[body] = 0.0, 0.0
            model.jnt_axis[joint] = 0.0
            model.dof_armature[model.jnt_dofadr[joint]] = INERT_ARMATURE
            model.actuator_gainprm[servo], model.actuator_biasprm[servo] = 0.0, 0.0
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def _check_structure(first: mjx.Model, models: Sequence[mujoco.MjModel]) -> None:
    """Raise if the models differ in a field that mjx.Model keeps as static metadata."""
    for f in dataclasses.fields(first):
        if f.name in _UNREAD or not isinstance(getattr(first, f.name), np.ndarray):
            continue
        for r, model in enumerate(models[1:], 1):
            if not np.array_equal(getattr(model, f.name), getattr(models[0], f.name)):
                raise ValueError(f"padded models differ in static field {f.name} (robot {r})")
    for r, model in enumerate(models[1:], 1):
        if not np.array_equal(model.dof_frictionloss > 0, models[0].dof_frictionloss > 0):
            raise ValueError(f"padded models differ in dof_hasfrictionloss (robot {r})")


def _put(first: mjx.Model, model: mujoco.MjModel) -> mjx.Model:
    """`model` as an mjx.Model with `first`'s static metadata (put_model's numeric fields).

    mjx.put_model checks every geom pair in Python, seconds for a large union; the padded
    models share their structure, so only the first one goes through it.
    """

    def numeric(source: object, like: object) -> dict[str, np.ndarray]:
        arrays = {}
        for f in dataclasses.fields(like):
            old = getattr(like, f.name)
            if isinstance(old, jax.Array):
                new = np.asarray(getattr(source, f.name)).reshape(old.shape)
                arrays[f.name] = new.astype(old.dtype)
        return arrays

    stat = first.stat.replace(**numeric(model.stat, first.stat))
    return first.replace(**numeric(model, first), stat=stat)


def _stack(trees: Sequence) -> object:
    """Stack pytrees of identical structure along a new leading axis."""
    return jax.tree.map(lambda *xs: jnp.asarray(np.stack(xs)), *trees)


def _canonical(mx: mjx.Model) -> mjx.Model:
    """mx with its unread static metadata zeroed: a function of the structure alone."""
    if np.any(np.asarray(mx.geom_type) == mujoco.mjtGeom.mjGEOM_HFIELD):
        raise ValueError("height fields are not supported in padded batches")
    zero = lambda obj, names: {n: np.zeros_like(getattr(obj, n)) for n in names}  # noqa: E731
    return mx.replace(**zero(mx, _UNREAD), _impl=mx._impl.replace(**zero(mx._impl, _UNREAD_IMPL)))


def _stack_models(models: Sequence[mujoco.MjModel]) -> tuple[mjx.Model, mjx.Model]:
    """(the first robot's mjx.Model, one mjx.Model of all, leading axis = robot) of models that
    share their structure."""
    first = _canonical(mjx.put_model(models[0], device=jax.local_devices()[0]))  # this process's
    _check_structure(first, models)
    return first, _stack([_put(first, model) for model in models])


@dataclass(frozen=True)
class PaddedBatch:
    """Bodies compiled to one union structure; index r is bodies[r] everywhere."""

    bodies: tuple[Module, ...]
    cfg: SimConfig
    mj_models: tuple[mujoco.MjModel, ...]  # padded, one per robot, for MuJoCo C
    # the padded models stacked, leading axis = robot; on Warp (cfg.impl) one model whose
    # per-robot fields have that axis (lsevo.sim.backend.stack_warp)
    mjx_model: mjx.Model
    # each robot's reset state, stacked; None on Warp, whose reset data is sized for a lane count
    # (lsevo.sim.backend.reset_data)
    data0: mjx.Data | None
    hinge_index: np.ndarray  # (robots, max hinges) int32 union actuators, padded num_actuators
    num_hinges: np.ndarray  # (robots,) int32
    layout: Layout  # the union's structure
    cost: Cost  # of the union
    costs: tuple[Cost, ...]  # of each robot's own model

    @property
    def num_actuators(self) -> int:
        return self.mj_models[0].nu

    @property
    def max_hinges(self) -> int:
        return self.hinge_index.shape[1]

    @property
    def hinge_mask(self) -> np.ndarray:
        """(robots, max hinges) bool: True where hinge_index is a real hinge."""
        return np.arange(self.max_hinges) < self.num_hinges[:, None]

    @property
    def waste(self) -> float:
        return waste(self.costs, self.cost)


def _reset_data(first: mjx.Model, qpos0: np.ndarray) -> mjx.Data:
    """The robots' reset states, stacked, from the first robot's model and every robot's qpos0
    (robots, nq). Of a model's numeric (per-robot) fields mjx.make_data reads qpos0 alone
    (mujoco-mjx 3.17; tests/sim/test_padded.py compares it with make_data vmapped over the robots),
    so one robot's is broadcast on the host. Vmapping make_data instead checks the geom pairs in
    Python, seconds for a large union, and compiles an XLA op per new field shape."""
    one = jax.tree.map(np.asarray, mjx.make_data(first, device=jax.local_devices()[0]))
    data = jax.tree.map(lambda x: np.broadcast_to(x, (len(qpos0), *x.shape)), one)
    data = data.replace(qpos=np.asarray(qpos0, one.qpos.dtype))
    return jax.device_put(data, jax.local_devices()[0])


def _batch(
    bodies: Sequence[Module],
    cfg: SimConfig,
    models: Sequence[mujoco.MjModel],
    hinge_index: np.ndarray,
    num_hinges: np.ndarray,
    layout: Layout,
    cost: Cost,
    costs: Sequence[Cost],
) -> PaddedBatch:
    """A PaddedBatch of these models, with the stacked mjx.Model and reset states."""
    if runs_warp(cfg.impl):
        mjx_model, data0 = backend.stack_warp(models), None
    else:
        first, mjx_model = _stack_models(models)
        data0 = _reset_data(first, np.stack([model.qpos0 for model in models]))
    return PaddedBatch(
        tuple(bodies),
        cfg,
        tuple(models),
        mjx_model,
        data0,
        hinge_index,
        num_hinges,
        layout,
        cost,
        tuple(costs),
    )


def build(
    bodies: Sequence[Module], cfg: SimConfig = _DEFAULT, base: Layout | None = None
) -> PaddedBatch:
    """One padded batch of these bodies: union structure, per-robot models, hinge maps.

    With `base`, the union grows from that layout (an earlier batch's `layout`): where the
    bodies fit in it, the batch has exactly its structure.
    """
    parsed = scenes(bodies, cfg)
    root = union([link for _, link in parsed], base)
    slots = root.preorder()
    names = {id(slot): "core" if k == 0 else f"slot{k - 1}" for k, slot in enumerate(slots)}
    templates = _templates(root)
    num_hinges = np.array([link.num_hinges for _, link in parsed], np.int32)
    index = np.full((len(bodies), num_hinges.max()), len(slots) - 1, np.int32)
    models = []
    for r, (scene, _) in enumerate(parsed):
        models.append(_padded_model(scene, root, r, names, templates))
        for k, slot in enumerate(slots[1:]):
            if r in slot.links:
                index[r, slot.links[r].hinge] = k
    own = [slot_cost(own_slots(link, 0)) for _, link in parsed]
    return _batch(bodies, cfg, models, index, num_hinges, Layout.of(root), slot_cost(root), own)


def single(body: Module, cfg: SimConfig = _DEFAULT) -> PaddedBatch:
    """A robot's own, unpadded model (lsevo.sim.mjcf.mj_model) as a batch of one."""
    ((_, link),) = scenes([body], cfg)
    model = mj_model(body, cfg)
    root, index = own_slots(link, 0), np.arange(model.nu, dtype=np.int32)[None]
    hinges, cost = np.array([model.nu], np.int32), slot_cost(root)
    return _batch([body], cfg, [model], index, hinges, Layout.of(root), cost, [cost])


# --- stepping a padded batch with given controls ------------------------------------------


def simulate(
    mx: mjx.Model, data0: mjx.Data, hinge_index: jax.Array, controls: jax.Array, every: int = 1
) -> jax.Array:
    """qpos after every `every`-th step, (steps // every, nq), of one robot's (padded) model.

    Steps from data0 with per-hinge controls (steps, max hinges): hinge i's servo (actuator
    hinge_index[i]) gets controls[:, i], padded servos 0.
    """

    def step(data, ctrl):
        data = mjx.step(mx, data.replace(ctrl=scatter(hinge_index, ctrl, mx.nu)))
        return data, None

    def block(data, ctrls):
        data = jax.lax.scan(step, data, ctrls)[0]
        return data, data.qpos

    blocks = controls[: len(controls) // every * every].reshape(-1, every, controls.shape[-1])
    return jax.lax.scan(block, data0, blocks)[1]


def make_simulate(every: int = 1) -> Callable[..., jax.Array]:
    """`simulate` jitted and vmapped over robots, then runs: (mx, data0, hinge_index, controls)
    of a batch (PaddedBatch.mjx_model, .data0, .hinge_index) and controls (robots,
    runs, steps, max hinges) -> qpos (robots, runs, steps // every, nq)."""
    one = partial(simulate, every=every)
    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, None, None, 0))))
