"""The simulator behind a trial: MJX's JAX implementation, MJX on MuJoCo Warp, or MuJoCo C.

`SimConfig.impl` names it. "jax" and "warp" run inside jitted JAX code (`lsevo.sim.trial.rollout`
serves both); "c" steps each robot's own model in MuJoCo's C simulator on a thread pool
(`lsevo.sim.trial.speeds_c`), from set-points computed in JAX. "auto" is MuJoCo C where JAX runs on
the CPU (several times MJX's speed there, docs/performance.md) and MJX-JAX on an accelerator
or under jax.distributed (Warp becomes the accelerator's default once a GPU has measured it
faster at the same fidelity).

MuJoCo Warp keeps the contacts of all worlds of a batch in one buffer of `naconmax` and
`njmax` constraint rows per world; `capacity` sizes both from the model's candidate geom pairs,
so a trial can never run out of room, and `overflowed` tells the trials that did anyway (they
count as unstable). Warp's solver stops at `iterations` like MuJoCo C; it would print a line
each time, so its overflow warnings are switched off and overflows read from the data instead.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

with contextlib.redirect_stdout(io.StringIO()):  # MJX prints to stdout when warp is absent
    from mujoco import mjx

from lsevo.sim.config import IMPLS, Impl, Lanes, SimConfig, runs_c, runs_warp

# Most contacts MuJoCo's collision functions make for a pair of geom types (plane, sphere,
# capsule, box); any other pair may make up to mjMAXCONPAIR.
_G = mujoco.mjtGeom
_PAIR_CONTACTS = {
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE]): 2,
    frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_BOX]): 4,
    frozenset([_G.mjGEOM_CAPSULE]): 2,
    frozenset([_G.mjGEOM_CAPSULE, _G.mjGEOM_BOX]): 2,
    frozenset([_G.mjGEOM_BOX]): 8,
}


def resolve(impl: str) -> Impl:
    """The simulator "auto" stands for here: MuJoCo C for one process on the CPU, else MJX-JAX
    (under jax.distributed the engine spreads MJX lanes over every host's devices); other
    names are returned checked."""
    if impl not in IMPLS:
        raise ValueError(f"unknown simulator impl {impl!r}; choose one of {', '.join(IMPLS)}")
    if impl != "auto":
        return impl
    return "c" if jax.default_backend() == "cpu" and jax.process_count() == 1 else "jax"


def resolved(cfg: SimConfig, impl: Impl | None = None) -> SimConfig:
    """cfg with its impl, or `impl` in its place, resolved (`resolve`), and the settings that
    "auto" leaves to the simulator (the floor contacts) resolved for it: the physics it runs."""
    cfg = cfg.replace(impl=resolve(cfg.impl if impl is None else impl))
    return cfg.replace(collision=cfg.geometry)


def on_host_cpu(cfg: SimConfig, lanes: Lanes) -> bool:
    """Whether the trials of `cfg` (impl resolved) run on this process's CPU cores: MuJoCo C
    without a Dask cluster, MJX where JAX runs on the CPU (then a process that uses no CPU
    time is stuck: lsevo.runtime.stall)."""
    if runs_c(cfg.impl):
        return lanes.cluster is None
    return jax.default_backend() == "cpu"


def check_available(impl: Impl) -> None:
    """Raise a clear error if the simulator cannot run here (Warp not installed)."""
    if runs_warp(impl):
        try:
            import warp  # noqa: F401
        except ImportError:
            raise RuntimeError(
                'impl = "warp" needs MuJoCo Warp: pip install "lsevo[warp]"'
            ) from None


def _pair_contacts(type1: int, type2: int) -> int:
    if _G.mjGEOM_SPHERE in (type1, type2):
        return 1
    return _PAIR_CONTACTS.get(frozenset([type1, type2]), mujoco.mjMAXCONPAIR)


def _rows_per_contact(condim: int, cone: int) -> int:
    """Constraint rows of one contact: 2 (condim - 1) under the pyramidal cone, else condim."""
    if condim == 1:
        return 1
    return 2 * (condim - 1) if cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else condim


def capacity(model: mujoco.MjModel, pairs: np.ndarray) -> tuple[int, int]:
    """(contacts, constraint rows) one world of `model` can need at most, from its candidate
    geom pairs (P, 2): the most contacts each pair's types make, the rows each contact's cone
    makes, plus one row per limited joint and per dof with friction loss."""
    contacts = rows = 0
    for g1, g2 in np.asarray(pairs).reshape(-1, 2):
        n = _pair_contacts(model.geom_type[g1], model.geom_type[g2])
        condim = max(model.geom_condim[g1], model.geom_condim[g2])
        contacts += n
        rows += n * _rows_per_contact(int(condim), model.opt.cone)
    rows += int(np.sum(model.jnt_limited)) + int(np.sum(model.dof_frictionloss > 0))
    return max(contacts, 1), max(rows, 1)


def put_model(model: mujoco.MjModel, impl: Impl, batch_sizes: dict[str, int] | None = None):
    """The mjx.Model of `model` for an MJX implementation (Warp: overflow prints off)."""
    if not runs_warp(impl):
        return mjx.put_model(model)
    check_available(impl)
    mx = mjx.put_model(model, impl="warp", batch_sizes=batch_sizes)
    return mx.replace(opt=mx.opt.replace(_impl=mx.opt._impl.replace(warn_overflow=0)))


def candidate_pairs(mx) -> np.ndarray:
    """The geom pairs (P, 2) Warp's collision detection tests (its filtered pair list)."""
    return np.asarray(mx._impl.nxn_geom_pair_filtered).reshape(-1, 2)


def reset_data(model: mujoco.MjModel, mx, lanes: int):
    """Reset data of `model` for a vmapped batch of `lanes` trials on the model's impl: Warp's
    contact and constraint buffers sized by `capacity` for that many worlds."""
    if not is_warp(mx):
        return mjx.make_data(mx)
    contacts, rows = capacity(model, candidate_pairs(mx))
    return mjx.make_data(model, impl="warp", naconmax=lanes * contacts, njmax=rows)


def is_warp(mx) -> bool:
    """Whether an mjx.Model runs on MuJoCo Warp."""
    return runs_warp(mx.impl.value)


# Warp's overflow bits that mean a trial's physics went wrong (buffers, collision); solver
# and line-search iteration limits are not faults (MuJoCo C stops there silently too).
_FAULTS = ~(1 << 9 | 1 << 10)  # OverflowType.ITERATIONS, OverflowType.LS_ITERATIONS


def overflowed(data) -> jax.Array:
    """Whether a trial ran out of Warp's buffers or collision room (False on MJX-JAX)."""
    flags = getattr(data._impl, "overflow", None)
    if flags is None:
        return jnp.array(False)
    return (jnp.asarray(flags) & _FAULTS) != 0


# Model fields that may differ between the padded robots of one Warp batch though Warp cannot
# batch them per world, because its physics never reads them (mujoco-mjx 3.17: the "same frame"
# flags, the rendering BVH, dof_M0; dof_length only with sleeping islands, which are off).
_WARP_UNREAD = (
    "body_sameframe",
    "geom_sameframe",
    "bvh_aabb",
    "bvh_nodeid",
    "dof_M0",
    "dof_length",
)


def _warp_batch_dims() -> tuple[dict[str, bool], dict[str, int]]:
    from mujoco.mjx.warp import types as warp_types

    return warp_types._BATCH_DIM["Model"], warp_types._NDIM["Model"]


def stack_warp(models: Sequence[mujoco.MjModel]):
    """One Warp mjx.Model of padded models that share their structure: every field that differs
    between them carries a leading robot axis (a per-world batched field); `lane_model` then
    gives each lane its robot's values. ValueError for a differing field Warp cannot batch."""
    batchable, _ = _warp_batch_dims()
    first = models[0]
    differ = [
        name
        for name in dir(first)
        if not name.startswith("_")
        and isinstance(getattr(first, name), np.ndarray)
        and any(not np.array_equal(getattr(m, name), getattr(first, name)) for m in models[1:])
    ]
    unbatchable = [f for f in differ if not batchable.get(f) and f not in _WARP_UNREAD]
    if unbatchable:
        raise ValueError(f"padded models differ in fields Warp cannot batch: {unbatchable}")
    fields = [f for f in differ if batchable.get(f)]
    warps = [put_model(m, "warp", batch_sizes={f: 1 for f in fields}) for m in models]
    return warps[0].replace(**{f: jnp.concatenate([getattr(w, f) for w in warps]) for f in fields})


def lane_model(mx, slots: jax.Array):
    """A Warp model whose world i is robot slots[i] of `stack_warp`'s model: its per-robot
    fields gathered along the lanes (Warp's world w reads a batched field at w % its length)."""
    batchable, ndim = _warp_batch_dims()
    public = {f.name for f in dataclasses.fields(mx)}
    gathered = {}
    for name, batched in batchable.items():
        value = getattr(mx, name) if name in public else None
        # ndim counts the world axis: a field has it only where put_model was given its size
        if batched and isinstance(value, jax.Array) and value.ndim == ndim.get(name, -1):
            gathered[name] = value[slots]
    return mx.replace(**gathered)
