"""Padded batches: different bodies compiled into one MJX model whose static structure is shared.

MJX vmaps only models of identical static structure (kinematic tree, joint, geom and
actuator types and counts, contype/conaffinity, ...); positions, masses, sizes, axes and
gains are arrays and may differ per robot. `compile` builds, for a group of bodies, one
*union* structure that covers all of them and one padded MjModel per robot of that
structure, then stacks them into a single `mjx.Model` whose leading axis is the robot.

Union structure. A robot's own model (`lsevo.model.mjcf`) is a tree of *links* (moving
bodies: the core, then one per active hinge); each link holds *part sets*, the geoms that
`model._Builder.part` writes for one box (the box, plus its 8 corner spheres when it takes
part in contacts; each set starts with a named geom). A part set's *signature* is its
sequence of (geom type, contype, conaffinity): bricks, servos, plates and the core share
one, hinge frames have their own unless `frames_collide`. Faces and rotations are only
numbers (body poses), so the union is built from the shape of the link trees alone: every
union slot below the core is a body with one hinge joint and one position servo, and holds
per signature as many part sets as the most any robot puts there. The robots' link trees
are added one by one, the largest first (to a `base` layout where given), each matched to
the union so far level by level
(children paired by a least-work assignment, `scipy.optimize.linear_sum_assignment`). A
robot fills the slots its links map to with its own MJCF elements, attributes unchanged
(the same geoms in the same moving body with the same contacts), the rest with padding.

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

Layouts. A batch's `layout` is its union's structure alone. `compile(bodies, base=layout)`
grows the union from it, so a loop that compiles new bodies batch after batch (body
evolution) keeps one structure, and one compiled simulation, for as long as its bodies fit
(`grown` decides when a grown union costs too much and to start afresh).

Hinges. `hinge_index[r, i]` is the union actuator of robot r's hinge i (hinge_paths order);
union actuator a drives joint a + 1 (joint 0 is the core's free joint), qpos 7 + a, dof
6 + a. Rows are padded with `num_actuators`, an out-of-range index that `scatter` drops, so
padded servos get ctrl 0 (`lsevo.trial.rollout` drives a padded model this way).

Cost and grouping. The work of a physics step is modelled as dofs + candidate floor
contacts (MJX evaluates every candidate contact every step: 1 per sphere, 4 per box, 2 per
capsule). The padding waste of a group is R * work(union) / sum of work(robot) - 1.
`group` merges bodies greedily (the cheapest merge first) while the waste stays at or below
`max_waste`.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from scipy.optimize import linear_sum_assignment

from lsevo import backend
from lsevo.body import Module, validate
from lsevo.model import SimConfig, mj_model, mjcf, mjx
from lsevo.trial import scatter

Signature = tuple[tuple[str, str, str], ...]
PartSet = tuple[ET.Element, ...]

TINY = "0.0001"  # size (m) of a padding geom
SPACING = 3e-4  # m between padding geoms
INERT_ARMATURE = 1e-6  # armature of a padding dof
FLOOR_CONTACTS = {"sphere": 1, "capsule": 2, "box": 4}  # candidate contacts with a plane
SIZES = {"sphere": 1, "capsule": 2, "box": 3}  # size parameters of a geom type
_DEFAULT = SimConfig()
# mjx.Model metadata that MJX never reads (mujoco-mjx 3.17: the "same frame" and "simple body"
# flags; the hfield bounds, which only height fields use); set to zeros so that models stack and
# batches of one structure share their compiled code.
_UNREAD = ("body_sameframe", "geom_sameframe", "site_sameframe", "body_simple", "dof_simplenum")
_UNREAD_IMPL = ("geom_rbound_hfield",)


# --- links: a robot's own moving bodies, read from its MJCF ------------------------------


@dataclass(frozen=True, eq=False)
class _Link:
    """One moving body of a robot's MJCF: its <body>, joint, servo, part sets, children."""

    body: ET.Element
    joint: ET.Element  # <freejoint> of the core, <joint> of a hinge
    actuator: ET.Element | None  # the hinge's <position>; None for the core
    parts: dict[Signature, list[PartSet]]
    children: tuple[_Link, ...]
    hinge: int  # index in hinge order; -1 for the core

    @property
    def num_hinges(self) -> int:
        return sum(1 + child.num_hinges for child in self.children)


def _part_sets(body: ET.Element) -> dict[Signature, list[PartSet]]:
    """The body's geoms grouped into part sets (each named geom starts one), by signature."""
    sets: list[list[ET.Element]] = []
    for geom in body.findall("geom"):
        if geom.get("name") is not None or not sets:
            sets.append([])
        sets[-1].append(geom)
    found: dict[Signature, list[PartSet]] = {}
    for part in sets:
        sig = tuple(
            (g.get("type", "sphere"), g.get("contype", "1"), g.get("conaffinity", "1"))
            for g in part
        )
        found.setdefault(sig, []).append(tuple(part))
    return found


def _link(body: ET.Element, actuators: dict[str, ET.Element]) -> _Link:
    """The link tree below an MJCF <body>; hinge i is the joint named hinge{i}."""
    joint = body.find("freejoint")
    if joint is None:
        joint = body.find("joint")
    name = joint.get("name")
    hinge = int(name.removeprefix("hinge")) if name.startswith("hinge") else -1
    children = tuple(_link(child, actuators) for child in body.findall("body"))
    return _Link(body, joint, actuators.get(name), _part_sets(body), children, hinge)


def _scene(body: Module, cfg: SimConfig) -> tuple[ET.Element, _Link]:
    """A robot's own MJCF, parsed: the scene without core and servos, and its link tree."""
    root = ET.fromstring(mjcf(body, cfg))
    world, servos = root.find("worldbody"), root.find("actuator")
    core = world.find("body")
    links = _link(core, {servo.get("joint"): servo for servo in servos})
    world.remove(core)
    for servo in list(servos):
        servos.remove(servo)
    return root, links


def _scenes(bodies: Sequence[Module], cfg: SimConfig) -> list[tuple[ET.Element, _Link]]:
    """_scene of every body, after checking the input."""
    if isinstance(bodies, Module) or not len(bodies):
        raise ValueError("need a non-empty sequence of bodies")
    for i, body in enumerate(bodies):
        if not isinstance(body, Module):
            raise TypeError(f"bodies[{i}] is not a Module: {body!r}")
        validate(body)
    return [_scene(body, cfg) for body in bodies]


# --- the union of several link trees, and its cost -----------------------------------------


@dataclass(eq=False)
class _Slot:
    """A union slot: part sets per signature, child slots, and each robot's link there."""

    counts: dict[Signature, int]
    children: list[_Slot]
    links: dict[int, _Link]  # robot index -> its link in this slot (absent: unused)

    def preorder(self) -> list[_Slot]:
        return [self] + [s for child in self.children for s in child.preorder()]


def _new(link: _Link, r: int) -> _Slot:
    """A slot tree holding robot r's link tree alone."""
    counts = {sig: len(sets) for sig, sets in sorted(link.parts.items())}  # as _joined's
    return _Slot(counts, [_new(child, r) for child in link.children], {r: link})


def _joined(counts: dict[Signature, int], link: _Link) -> dict[Signature, int]:
    return {
        sig: max(counts.get(sig, 0), len(link.parts.get(sig, ())))
        for sig in sorted({*counts, *link.parts})
    }


@dataclass(frozen=True)
class Cost:
    """Work of one physics step of a model: dofs and candidate floor contacts."""

    dofs: int
    contacts: int

    @property
    def total(self) -> int:
        return self.dofs + self.contacts


@functools.cache  # called for every slot of every candidate union (lsevo.batch.group)
def _contacts(sig: Signature) -> int:
    """Candidate floor contacts of one part set (geoms with contype or conaffinity bit 1)."""
    return sum(FLOOR_CONTACTS.get(t, 1) for t, ct, ca in sig if (int(ct) | int(ca)) & 1)


def _work(counts: dict[Signature, int]) -> int:
    """A slot's work: its hinge dof and its part sets' candidate floor contacts."""
    return 1 + sum(n * _contacts(sig) for sig, n in counts.items())


def _cost(root: _Slot) -> Cost:
    """Cost of the model of a slot tree (the core's free joint has 6 dofs)."""
    slots = root.preorder()
    contacts = sum(n * _contacts(sig) for slot in slots for sig, n in slot.counts.items())
    return Cost(6 + len(slots) - 1, contacts)


def _alone(tree: _Slot | _Link) -> int:
    """Work of a subtree by itself."""
    slots = (_new(tree, 0) if isinstance(tree, _Link) else tree).preorder()
    return sum(_work(slot.counts) for slot in slots)


Match = list[tuple[int | None, int | None]]  # (slot child, link child); None: unmatched


def _merged(slot: _Slot, link: _Link, memo: dict) -> tuple[int, Match]:
    """Least work of a slot subtree joined with a link subtree, and its child matching."""
    key = (id(slot), id(link))
    if key not in memo:
        a, b = len(slot.children), len(link.children)
        table = np.zeros((a + b, a + b))
        for i, child in enumerate(slot.children):
            table[i, :b] = [_merged(child, other, memo)[0] for other in link.children]
            table[i, b:] = _alone(child)  # slot child i keeps no link of this robot
        table[a:, :b] = [_alone(other) for other in link.children]  # link child j: new slot
        rows, cols = linear_sum_assignment(table)
        match = [
            (i if i < a else None, j if j < b else None) for i, j in zip(rows, cols, strict=True)
        ]
        match = [(i, j) for i, j in match if i is not None or j is not None]
        memo[key] = (_work(_joined(slot.counts, link)) + int(table[rows, cols].sum()), match)
    return memo[key]


def _add(slot: _Slot, link: _Link, r: int, memo: dict) -> None:
    """Put robot r's link tree into the slot tree along the least-work matching."""
    match = _merged(slot, link, memo)[1]
    slot.counts, slot.links[r] = _joined(slot.counts, link), link
    for i, j in match:
        if i is None:
            slot.children.append(_new(link.children[j], r))
        elif j is not None:
            _add(slot.children[i], link.children[j], r, memo)


def _union(links: Sequence[_Link], base: Layout | None = None) -> _Slot:
    """The union slot tree of the robots' link trees, added one by one, the largest first,
    to `base` (a union of earlier robots) where given."""
    order = sorted(range(len(links)), key=lambda r: (-_alone(links[r]), r))
    if base is None:
        root, order = _new(links[order[0]], order[0]), order[1:]
    else:
        root = base.slots()
    for r in order:
        _add(root, links[r], r, {})
    return root


@dataclass(frozen=True)
class Layout:
    """A union's structure without its robots: the root slot's part-set counts, its children.

    Two padded batches of one layout, one cfg and as many robots share their static MJX
    structure, so one compiled simulation serves both (`compile(..., base=layout)`).
    """

    counts: tuple[tuple[Signature, int], ...]
    children: tuple[Layout, ...]

    @classmethod
    def of(cls, slot: _Slot) -> Layout:
        return cls(tuple(sorted(slot.counts.items())), tuple(map(cls.of, slot.children)))

    @property
    def cost(self) -> Cost:
        """Work of one physics step of a model of this layout."""
        return _cost(self.slots())

    def slots(self) -> _Slot:
        """A slot tree of this structure, holding no robot."""
        return _Slot(dict(self.counts), [child.slots() for child in self.children], {})

    def to_data(self) -> dict:
        """JSON-ready nested lists (from_data reads them back)."""
        return {
            "parts": [[[list(g) for g in sig], n] for sig, n in self.counts],
            "children": [child.to_data() for child in self.children],
        }

    @classmethod
    def from_data(cls, data: dict, where: str = "layout") -> Layout:
        """The layout of `to_data`'s output; ValueError naming `where` if malformed."""
        try:
            counts = tuple(
                (tuple((str(t), str(ct), str(ca)) for t, ct, ca in sig), int(n))
                for sig, n in data["parts"]
            )
            kids = list(data["children"])
            unknown = {t for sig, _ in counts for t, _, _ in sig} - set(SIZES)
            if unknown:
                raise ValueError(f"geom types {sorted(unknown)} (known: {sorted(SIZES)})")
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"malformed layout at {where}: {error!r}") from None
        children = tuple(cls.from_data(c, f"{where}.children[{i}]") for i, c in enumerate(kids))
        return cls(counts, children)


def waste(costs: Sequence[Cost], union: Cost) -> float:
    """Padding waste of a group: len(costs) * work of the union / the robots' own work - 1."""
    return len(costs) * union.total / sum(c.total for c in costs) - 1.0


# --- padded models -----------------------------------------------------------------------


@dataclass(frozen=True)
class _Templates:
    """Elements that padding slots copy: a hinge joint and its servo."""

    joint: ET.Element | None
    actuator: ET.Element | None


def _templates(root: _Slot) -> _Templates:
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

    def body(self, slot: _Slot) -> ET.Element:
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
    scene: ET.Element, root: _Slot, r: int, names: dict[int, str], templates: _Templates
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
    # per-robot fields have that axis (lsevo.backend.stack_warp)
    mjx_model: mjx.Model
    # each robot's reset state, stacked; None on Warp, whose reset data is sized for a lane count
    # (lsevo.backend.reset_data)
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
    (mujoco-mjx 3.17; tests/test_batch.py compares it with make_data vmapped over the robots),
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
    if cfg.impl == "warp":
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


def compile(
    bodies: Sequence[Module], cfg: SimConfig = _DEFAULT, base: Layout | None = None
) -> PaddedBatch:
    """One padded batch of these bodies: union structure, per-robot models, hinge maps.

    With `base`, the union grows from that layout (an earlier batch's `layout`): where the
    bodies fit in it, the batch has exactly its structure.
    """
    scenes = _scenes(bodies, cfg)
    root = _union([link for _, link in scenes], base)
    slots = root.preorder()
    names = {id(slot): "core" if k == 0 else f"slot{k - 1}" for k, slot in enumerate(slots)}
    templates = _templates(root)
    num_hinges = np.array([link.num_hinges for _, link in scenes], np.int32)
    index = np.full((len(bodies), num_hinges.max()), len(slots) - 1, np.int32)
    models = []
    for r, (scene, _) in enumerate(scenes):
        models.append(_padded_model(scene, root, r, names, templates))
        for k, slot in enumerate(slots[1:]):
            if r in slot.links:
                index[r, slot.links[r].hinge] = k
    own = [_cost(_new(link, 0)) for _, link in scenes]
    return _batch(bodies, cfg, models, index, num_hinges, Layout.of(root), _cost(root), own)


def single(body: Module, cfg: SimConfig = _DEFAULT) -> PaddedBatch:
    """A robot's own, unpadded model (lsevo.model.mj_model) as a batch of one."""
    ((_, link),) = _scenes([body], cfg)
    model = mj_model(body, cfg)
    root, index = _new(link, 0), np.arange(model.nu, dtype=np.int32)[None]
    hinges, cost = np.array([model.nu], np.int32), _cost(root)
    return _batch([body], cfg, [model], index, hinges, Layout.of(root), cost, [cost])


# --- grouping ----------------------------------------------------------------------------


def grown(
    base: Layout | None, bodies: Sequence[Module], cfg: SimConfig = _DEFAULT, max_growth=1.0
) -> Layout:
    """The layout for one padded batch of `bodies`: `base` grown by them while a step of it
    costs at most 1 + `max_growth` times one of the bodies' own union, else that union."""
    links = [link for _, link in _scenes(bodies, cfg)]
    fresh = _union(links)
    if base is not None:
        root = _union(links, base)
        if _cost(root).total <= (1 + max_growth) * _cost(fresh).total:
            return Layout.of(root)
    return Layout.of(fresh)


def costs(bodies: Sequence[Module], cfg: SimConfig = _DEFAULT) -> tuple[Cost, tuple[Cost, ...]]:
    """Cost of the union of these bodies and of each body's own model, without compiling."""
    links = [link for _, link in _scenes(bodies, cfg)]
    return _cost(_union(links)), tuple(_cost(_new(link, 0)) for link in links)


def group(
    bodies: Sequence[Module], cfg: SimConfig = _DEFAULT, max_waste: float = 2.0
) -> list[list[int]]:
    """Split bodies into groups (lists of indices) whose padded unions waste <= max_waste.

    Agglomerative: from singletons, repeatedly merge the two groups whose union wastes
    least while that waste is at most max_waste. Groups are sorted by their first index.
    The default is generous because small batches are latency-bound on a GPU (mjx-notes:
    600 lanes ran at about a third of the per-lane rate of 32,768), where one more
    sequential batch can cost more than padding; experiments/padding.py measures both.
    For the 20 suite robots it gives 2 groups (one union wastes 3.2).
    """
    if not max_waste >= 0:
        raise ValueError(f"max_waste must be >= 0, got {max_waste}")
    links = [link for _, link in _scenes(bodies, cfg)]
    own = [_cost(_new(link, 0)) for link in links]
    groups = {i: [i] for i in range(len(bodies))}

    def merged_waste(a: int, b: int) -> float:
        members = groups[a] + groups[b]
        return waste([own[i] for i in members], _cost(_union([links[i] for i in members])))

    pairs = {(a, b): merged_waste(a, b) for a in groups for b in groups if a < b}
    while pairs:
        (a, b), best = min(pairs.items(), key=lambda item: (item[1], item[0]))
        if best > max_waste:
            break
        groups[a] += groups.pop(b)
        pairs = {p: w for p, w in pairs.items() if a not in p and b not in p}
        pairs.update(
            {(min(a, c), max(a, c)): merged_waste(min(a, c), max(a, c)) for c in groups if c != a}
        )
    return sorted(sorted(members) for members in groups.values())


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


def pad_hinges(controls: Sequence[np.ndarray], width: int) -> np.ndarray:
    """Robots' set-points (trials, steps, own hinges) stacked, zero-padded to `width` hinges:
    (robots, trials, steps, width), the `controls` of `make_simulate`."""
    padded = np.zeros((len(controls), *controls[0].shape[:2], width), controls[0].dtype)
    for r, u in enumerate(controls):
        padded[r, :, :, : u.shape[-1]] = u
    return padded


def make_simulate(every: int = 1) -> Callable[..., jax.Array]:
    """`simulate` jitted and vmapped over robots, then runs: (mx, data0, hinge_index, controls)
    of a batch (PaddedBatch.mjx_model, .data0, .hinge_index) and controls (robots,
    runs, steps, max hinges) -> qpos (robots, runs, steps // every, nq)."""
    one = partial(simulate, every=every)
    return jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, None, None, 0))))
