"""lsevo.learn: a mixed batch learns as each body alone; inheritance by hinge identity."""

import contextlib
from collections.abc import Iterator

import jax
import numpy as np
import pytest

import lsevo
from lsevo.engine import Evaluations
from lsevo.evolution import genome
from lsevo.evolution.learn import History, body_keys, inherit
from lsevo.robots.body import Module, hinge_paths, parse
from lsevo.sim import backend, cpg, union
from lsevo.sim.config import SimConfig
from lsevo.sim.trial import speeds_c

SMALL = parse("core{front: H}")
OTHER = parse("core{front: H[B], left: H(90)}")
# RevDE asking 6 rows at each of its 2 generations: one lane count, one compilation per batch.
QUICK = {
    "learner": "revde",
    "budget": 12,
    "trial_seconds": 0.25,
    "settings": {"num_parents": 2, "init_size": 6},
}
MJX = {"impl": "jax"}  # "auto" is MuJoCo C on a CPU, which never runs the MJX simulation


def couplings(body, params) -> dict:
    """The CPG's weights by hinge identity, read off the system matrix M (independent of the
    parameter layout): w_xy per hinge path, and the x_a -> x_b coupling per ordered path pair."""
    net = cpg.network(body)
    m = np.asarray(cpg.system_matrix(cpg.wiring(net), np.asarray(params, np.float32)))
    paths, n = hinge_paths(body), net.num_hinges
    found = {("w_xy", p): m[n + i, i] for i, p in enumerate(paths)}
    for i, j in net.pairs:
        found[(paths[i], paths[j])] = m[j, i]  # row: receiving oscillator
        found[(paths[j], paths[i])] = m[i, j]
    return found


def test_inheritance_keeps_every_shared_weight_even_when_the_hinge_order_changes():
    parent = parse("core{front: H[B{front: H, left: H(90)}], back: H(90)[H], left: H[B{right: H}]}")
    params = np.random.default_rng(0).uniform(size=cpg.network(parent).num_params)
    rng = np.random.default_rng(3)
    limits = genome.Limits(max_modules=20)
    children = [genome.swap_subtrees(parent, rng, limits) for _ in range(5)]
    children += [
        genome.add_module(parent, rng, limits),
        genome.remove_subtree(parent, rng, limits),
        Module("core", 0, tuple(reversed(parent.children))),  # the same body, written backwards
    ]
    flipped = 0
    for child in children:
        x = inherit(parent, params, child)
        assert x.shape == (cpg.network(child).num_params,)
        known = couplings(parent, params)
        mine = couplings(child, np.where(np.isfinite(x), x, 0.5))
        shared = set(known) & set(mine)
        for name in shared:
            assert mine[name] == pytest.approx(known[name], abs=1e-6), name
        # exactly the weights of what the child has and the parent lacks are unknown
        child_paths, parent_paths = hinge_paths(child), set(hinge_paths(parent))
        n = len(child_paths)
        assert np.isnan(x[:n]).tolist() == [p not in parent_paths for p in child_paths]
        pairs = cpg.network(child).pairs
        assert np.isnan(x[n:]).tolist() == [
            (child_paths[i], child_paths[j]) not in known for i, j in pairs
        ]
        order = {p: k for k, p in enumerate(hinge_paths(parent))}
        flipped += sum(
            order[child_paths[i]] > order[child_paths[j]]
            for i, j in pairs
            if (child_paths[i], child_paths[j]) in known
        )
    assert flipped  # some shared connection changed its order: the weight's sign flipped
    np.testing.assert_array_equal(inherit(parent, params, parent), params)


def test_inheritance_checks_the_parents_parameters():
    with pytest.raises(ValueError, match="shape"):
        inherit(SMALL, [0.5, 0.5], SMALL)


def test_keys_follow_the_body_not_its_place():
    key = jax.random.key(0)
    a, b, c = body_keys(key, [SMALL, OTHER, SMALL])
    data = jax.random.key_data
    assert (data(a) == data(c)).all() and not (data(a) == data(b)).all()
    own = jax.random.split(key, 3)
    assert all(
        (data(k) == data(o)).all() for k, o in zip(body_keys(own, [SMALL] * 3), own, strict=True)
    )
    with pytest.raises(ValueError, match="one per body"):
        body_keys(own, [SMALL])
    legacy = body_keys(jax.random.PRNGKey(0), [SMALL, OTHER])  # raw uint32 key data
    assert all((data(k) == data(o)).all() for k, o in zip(legacy, [a, b], strict=True))
    stacked = body_keys(jax.random.key_data(own), [SMALL] * 3)
    assert all((data(k) == data(o)).all() for k, o in zip(stacked, own, strict=True))
    for bad in (0, np.zeros(2, np.float32), np.zeros(3, np.uint32)):
        with pytest.raises(TypeError, match="jax.random.key or jax.random.PRNGKey"):
            body_keys(bad, [SMALL])


def test_bad_inputs_are_refused_before_any_simulation():
    key = jax.random.key(0)
    with pytest.raises(ValueError, match="no hinges"):
        lsevo.learn([SMALL, parse("core{front: B}")], key=key, **QUICK)
    with pytest.raises(ValueError, match="inherited"):
        lsevo.learn([SMALL], key=key, inherited=[None, None], **QUICK)


def test_a_mixed_batch_learns_as_each_body_alone():
    """One padded batch of two shapes (and a copy) against each body alone: the same trials
    to float32 rounding (the padded model sums in another order), so the same learning."""
    key = jax.random.key(7)
    mixed = lsevo.learn([SMALL, OTHER, SMALL], key=key, **QUICK)
    alone = [lsevo.learn([body], key=key, **QUICK)[0] for body in (SMALL, OTHER)]
    for got, want in zip(mixed, [alone[0], alone[1], alone[0]], strict=True):
        assert got.body == want.body
        np.testing.assert_array_equal(got.best_params, want.best_params)
        np.testing.assert_allclose(got.curve, want.curve, rtol=1e-4)
        assert got.best_fitness == pytest.approx(want.best_fitness, rel=1e-4)
        assert got.curve.shape == (12,) and np.all(np.diff(got.curve) >= 0)
        assert got.best_fitness == got.curve[-1]
    # A child seeded with OTHER's learned controller evaluates it first: its fitness at once.
    seeded = lsevo.learn(
        [OTHER], key=jax.random.key(8), inherited=[(OTHER, alone[1].best_params)], **QUICK
    )[0]
    assert seeded.curve[0] == pytest.approx(alone[1].best_fitness, rel=1e-5)


TRACED = "/jax/core/compile/jaxpr_trace_duration"  # jax.monitoring's event of one trace


@contextlib.contextmanager
def traces(name: str) -> Iterator[list[int]]:
    """Counts, in its one entry, the traces (a trace, then a compilation, for each new shape)
    of jitted functions called `name` inside the block, from JAX's public monitoring events."""
    count = [0]

    def listen(event: str, seconds: float, **info) -> None:
        count[0] += event == TRACED and info.get("fun_name") == name

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        yield count
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


def test_calls_that_share_a_layout_share_one_compiled_simulation():
    """Two learning calls on MJX on one layout with other bodies that fit it: the first compiles
    the simulation once, the second not at all, and a body learns in the second as it did in
    the first (its padded model is the same)."""
    fits = parse("core{back: H(90)[B]}")  # other faces and rotation, same structure as OTHER's
    layout = union.grown(None, [OTHER, SMALL])
    key = jax.random.key(3)
    with traces("lanes") as compiled:  # the MJX simulation (MjxJax.simulation)
        first = lsevo.learn([SMALL, OTHER], key=key, layout=layout, simulation=MJX, **QUICK)
    assert compiled == [1]
    with traces("lanes") as compiled:
        second = lsevo.learn([fits, SMALL], key=key, layout=layout, simulation=MJX, **QUICK)
    assert compiled == [0]
    np.testing.assert_array_equal(second[1].best_params, first[0].best_params)
    np.testing.assert_allclose(second[1].curve, first[0].curve, rtol=1e-6)
    assert np.isfinite(second[0].curve).all() and second[0].body == fits


def test_learning_on_mjx_simulates_as_mujoco_c_does():
    """lsevo.learn on MJX-JAX: its trials run in the engine's MJX simulation, and the first
    one, the inherited controller, is as fast as MuJoCo C makes it with the same physics."""
    params = np.random.default_rng(4).uniform(size=cpg.network(OTHER).num_params)
    with traces("lanes") as compiled:
        (learned,) = lsevo.learn(
            [OTHER], key=jax.random.key(5), inherited=[(OTHER, params)], simulation=MJX, **QUICK
        )
    assert compiled == [1]  # its trials ran in the MJX simulation
    same_physics = backend.resolved(SimConfig(**MJX)).replace(impl="c")
    c = speeds_c(OTHER, params[None], same_physics, QUICK["trial_seconds"])[0]
    assert learned.curve[0] == pytest.approx(c, rel=0.05)
    assert learned.curve.shape == (12,) and np.all(np.diff(learned.curve) >= 0)
    assert learned.best_fitness == learned.curve[-1] > learned.curve[0]


def test_a_runs_result_is_its_first_best_evaluation():
    """History against hand-computed results: the curve is the best-so-far of the stable
    trials, the best point the first evaluation that reached it; ticks may come in any order."""
    history = History([2, 1], budget=4)
    first = Evaluations(
        run=np.array([0, 0, 1, 1]),
        index=np.array([2, 3, 0, 1]),
        fitness=np.array([3.0, 3.0, np.nan, np.nan]),
        params=[np.array([0.3, 0.3]), np.array([0.4, 0.4]), np.array([0.9]), np.array([0.8])],
    )
    second = Evaluations(
        run=np.array([0, 0, 1, 1]),
        index=np.array([0, 1, 2, 3]),
        fitness=np.array([np.nan, 1.0, np.inf, np.nan]),
        params=[np.array([0.1, 0.1]), np.array([0.2, 0.2]), np.array([0.7]), np.array([0.6])],
    )
    history.add(first)
    history.add(second)
    learned = history.learned(0, SMALL)
    np.testing.assert_array_equal(learned.curve, [np.nan, 1.0, 3.0, 3.0])
    assert learned.best_fitness == 3.0 and learned.best_params.tolist() == [0.3, 0.3]
    unstable = history.learned(1, OTHER)  # no stable trial: no best fitness, no curve
    assert np.isnan(unstable.best_fitness) and np.isnan(unstable.curve).all()
    partial = History([2], budget=4)
    partial.add(Evaluations(np.array([0]), np.array([1]), np.array([1.0]), [np.zeros(2)]))
    with pytest.raises(RuntimeError, match="3 of its evaluations never ran"):
        partial.learned(0, SMALL)
