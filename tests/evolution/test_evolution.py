"""lsevo.evolution.genome: operators always give valid bodies within the limits, and do what they
say; selection keeps the fittest and lets only learned individuals reproduce."""

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lsevo.evolution import genome as ev
from lsevo.robots import suite
from lsevo.robots.body import Module, format, hinge_paths, layout, parse, walk

SEEDS = st.integers(0, 2**32 - 1)
MAX_MODULES = st.integers(2, 24)
SUITE = [suite.load(name) for name in ("spider", "gecko", "snake", "insect")]


def entries(body: Module) -> set[tuple]:
    """Every module as (path, kind, rotation mod 360): a body's identity, independent of
    lsevo.evolution.genome."""
    return {(path, m.kind, m.rotation % 360) for path, m in walk(body)}


def assert_good(body: Module, limits: ev.Limits) -> None:
    """Valid by the independent facts: one cell per module, the limits, and the notation."""
    cells = layout(body)  # raises for a non-planar brick child or a shared cell
    assert len(set(cells.values())) == len(cells) == len(walk(body))
    assert len(walk(body)) <= limits.max_modules
    assert len(hinge_paths(body)) >= limits.min_hinges
    assert parse(format(body)) == body


def grown(seed: int, max_modules: int) -> tuple[Module, ev.Limits, np.random.Generator]:
    rng = np.random.default_rng(seed)
    limits = ev.Limits(max_modules)
    return ev.random_body(rng, limits), limits, rng


@settings(max_examples=300, deadline=None)
@given(SEEDS, MAX_MODULES)
def test_random_bodies_are_valid_and_reproducible(seed, max_modules):
    body, limits, _ = grown(seed, max_modules)
    assert_good(body, limits)
    assert grown(seed, max_modules)[0] == body


@settings(max_examples=100, deadline=None)
@given(SEEDS, MAX_MODULES)
def test_chains_of_mutations_stay_valid(seed, max_modules):
    """3,000 mutations: 30 in a chain per example."""
    body, limits, rng = grown(seed, max_modules)
    for _ in range(30):
        body, name = ev.mutate(body, rng, limits)
        assert name in (*ev.MUTATIONS, "none")
        assert_good(body, limits)


def under(body: Module, root: tuple) -> set[tuple]:
    """The entries of the subtree at `root`, their paths relative to it."""
    return {(p[len(root) :], k, r) for p, k, r in entries(body) if p[: len(root)] == root}


def outside(body: Module, root: tuple) -> set[tuple]:
    """The entries not in the subtree at `root`."""
    return {entry for entry in entries(body) if entry[0][: len(root)] != root}


def is_graft(child: Module, first: Module, second: Module) -> bool:
    """Whether child is first with the subtree at some path p replaced by one of second's."""
    return any(
        outside(child, p) == outside(first, p)
        and any(under(child, p) == under(second, q) for q, _ in walk(second)[1:])
        for p, _ in walk(first)[1:]
    )


@settings(max_examples=150, deadline=None)
@given(SEEDS, SEEDS, MAX_MODULES)
def test_crossover_children_are_valid_grafts(seed_a, seed_b, max_modules):
    """1,500 crossovers; each child is the first parent with one subtree from the second."""
    first, limits, rng = grown(seed_a, max_modules)
    second = grown(seed_b, max_modules)[0]
    for _ in range(10):
        child = ev.crossover(first, second, rng, limits)
        if child is not None:
            assert_good(child, limits)
            assert is_graft(child, first, second)


@settings(max_examples=200, deadline=None)
@given(SEEDS, MAX_MODULES)
def test_each_mutation_does_what_it_says(seed, max_modules):
    body, limits, rng = grown(seed, max_modules)
    before = entries(body)
    added = ev.add_module(body, rng, limits)
    if added is not None:
        assert_good(added, limits)
        (new,) = entries(added) - before  # one more module, a leaf, the rest unchanged
        assert before < entries(added) and not ev.subtree(added, new[0]).children
    else:
        assert len(walk(body)) == max_modules or all(
            not ev.acceptable(ev.graft(body, p, Module(k)), limits)
            for p in ev.free_faces(body)
            for k in ev.KINDS
        )
    removed = ev.remove_subtree(body, rng, limits)
    if removed is not None:
        assert_good(removed, limits)
        gone = before - entries(removed)
        root = min((path for path, _, _ in gone), key=len)
        assert entries(removed) < before
        assert {p for p, _, _ in gone} == {p for p, _, _ in before if p[: len(root)] == root}
    rotated = ev.rotate_module(body, rng, limits)
    if rotated is not None:
        assert_good(rotated, limits)
        old = {path: rotation for path, _, rotation in before}
        new = {path: rotation for path, _, rotation in entries(rotated)}
        assert old.keys() == new.keys()
        assert sum(old[p] != new[p] for p in old) == 1
    swapped = ev.swap_subtrees(body, rng, limits)
    if swapped is not None:
        assert_good(swapped, limits)
        assert swapped != body
        assert Counter((k, r) for _, k, r in entries(swapped)) == Counter(
            (k, r) for _, k, r in before
        )


def test_operators_respect_the_limits_at_the_edges():
    rng = np.random.default_rng(0)
    lone = parse("core{front: H}")
    tight = ev.Limits(max_modules=2)
    assert ev.add_module(lone, rng, tight) is None  # full
    assert ev.remove_subtree(lone, rng, tight) is None  # would leave no hinge
    assert ev.mutate(lone, rng, tight)[1] in ("rotate", "none")
    with pytest.raises(ValueError, match="not acceptable"):
        ev.mutate(parse("core{front: B}"), rng, tight)  # no hinge
    with pytest.raises(ValueError):
        ev.Limits(max_modules=1)


def test_operators_on_the_suite_robots():
    """Bodies with rotated bricks and deep chains: 1,000 mutations and crossovers each."""
    rng = np.random.default_rng(1)
    limits = ev.Limits(max_modules=30)
    for _ in range(250):
        for body in SUITE:
            assert_good(ev.mutate(body, rng, limits)[0], limits)
            child = ev.crossover(body, SUITE[rng.integers(len(SUITE))], rng, limits)
            assert child is None or assert_good(child, limits) is None


def test_a_brick_turned_on_its_side_loses_no_planar_child():
    """Rotating the brick of core{front: B{left: H}} to 90 or 270 would point its left face
    up, so only 180 is acceptable (its left and right swap)."""
    body = parse("core{front: B{left: H}}")
    limits = ev.Limits(max_modules=5)
    seen = set()
    for seed in range(40):
        child = ev.rotate_module(body, np.random.default_rng(seed), limits)
        seen.add(format(child))
    assert "core{front: B(90){left: H}}" not in seen
    assert "core{front: B(270){left: H}}" not in seen
    assert "core{front: B(180){left: H}}" in seen


# --- selection ----------------------------------------------------------------------------


def individual(i: int, fitness: float | None) -> ev.Individual:
    return ev.Individual(i, parse("core{front: H}"), 0, fitness=fitness)


def test_survivors_are_the_best_mu_with_nan_last_and_ties_to_the_older():
    parents = [individual(0, 1.0), individual(1, float("nan")), individual(2, 3.0)]
    offspring = [individual(3, 3.0), individual(4, 0.5), individual(5, 2.0)]
    kept = ev.survivors(parents, offspring, 4)
    assert [x.id for x in kept] == [2, 3, 5, 0]
    assert [x.id for x in ev.survivors(parents, offspring, 6)][-1] == 1


def test_newborns_that_have_not_learned_can_neither_reproduce_nor_be_ranked():
    rng = np.random.default_rng(0)
    newborns = [individual(0, None), individual(1, None)]
    with pytest.raises(ValueError, match="fertile"):
        ev.tournament(newborns, rng)
    with pytest.raises(ValueError, match="not learned"):
        ev.survivors([individual(2, 1.0)], newborns, 1)
    mixed = [individual(0, None), individual(1, -5.0)]
    assert {ev.tournament(mixed, rng).id for _ in range(50)} == {1}


def test_tournaments_prefer_the_fitter():
    rng = np.random.default_rng(0)
    population = [individual(i, float(i)) for i in range(10)]
    wins = Counter(ev.tournament(population, rng, k=2).id for _ in range(4000))
    # P(win) of rank i (0 = worst) in a binary tournament with replacement: (2i + 1) / 100
    for i in range(10):
        assert abs(wins[i] / 4000 - (2 * i + 1) / 100) < 0.02


@settings(max_examples=60, deadline=None)
@given(SEEDS, st.floats(0, 1))
def test_reproduce_gives_valid_newborns_of_fertile_parents(seed, rate):
    rng = np.random.default_rng(seed)
    limits = ev.Limits(12)
    population = [
        ev.Individual(i, ev.random_body(rng, limits), 0, fitness=float(rng.normal()))
        for i in range(6)
    ]
    births = ev.reproduce(population, 20, rng, limits, crossover_rate=rate)
    assert len(births) == 20
    for birth in births:
        assert_good(birth.body, limits)
        assert set(birth.parents) <= {x.id for x in population}
        assert len(birth.parents) == (2 if birth.operators[0] == "crossover" else 1)
        assert birth.operators[-1] in (*ev.MUTATIONS, "none")


def test_reproduce_is_a_function_of_the_generator_state():
    limits = ev.Limits(12)
    population = [
        ev.Individual(i, ev.random_body(np.random.default_rng(i), limits), 0, fitness=float(i))
        for i in range(5)
    ]
    a = ev.reproduce(population, 30, np.random.default_rng(7), limits)
    b = ev.reproduce(population, 30, np.random.default_rng(7), limits)
    c = ev.reproduce(population, 30, np.random.default_rng(8), limits)
    assert a == b and a != c
