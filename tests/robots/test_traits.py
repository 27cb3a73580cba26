"""Tests of lsevo.robots.traits against hand-computed values."""

import pytest

from lsevo.robots import suite
from lsevo.robots.body import parse
from lsevo.robots.traits import traits

KEYS = ["size", "joints", "branching", "limbs", "length_of_limbs", "coverage", "proportion",
        "symmetry"]  # fmt: skip


def test_spider():
    # S = 17; four limbs H(90) B H B along +x, -y, -x, +y: a plus of arm 4, W = H = 9.
    # joints: all 8 hinges have a child -> 8 / 15.
    # branching: no brick uses 3 faces, the core uses 4 -> 1 / floor(15 / 3) = 1 / 5.
    # limbs: 4 leaves (the end bricks); L = 2 floor(11 / 3) + 11 mod 3 + 4 = 12 -> 4 / 12.
    # length of limbs: H(90), B, H of each limb have one child -> 12 / 15.
    # coverage 17 / 81, proportion 1, symmetry 1 (the plus mirrors onto itself).
    assert traits(suite.load("spider")) == pytest.approx(
        dict(zip(KEYS, [17, 8 / 15, 1 / 5, 4 / 12, 12 / 15, 17 / 81, 1, 1], strict=True))
    )


def test_snake():
    # S = 16, a straight chain from the core along +y: cells (0, 0) .. (0, 15), W = 1, H = 16.
    # joints: 8 hinges, the last H(90) has no child -> 7 / 14.
    # branching: 0 / floor(14 / 3) = 0.  limbs: 1 leaf; L = 2 floor(10 / 3) + 1 + 4 = 11.
    # length of limbs: the 14 non-core modules before the tip have one child -> 14 / 14.
    # coverage 16 / 16, proportion 1 / 16; symmetry: no cell has x != 0 (h = 0) and no cell
    # (0, -y) is occupied (v = 0) -> 0.
    assert traits(suite.load("snake")) == pytest.approx(
        dict(zip(KEYS, [16, 7 / 14, 0, 1 / 11, 1, 1, 1 / 16, 0], strict=True))
    )


def test_gecko():
    # Cells: right H (0,-1) B (0,-2); left H (0,1) B (0,2); back H (-1,0) B (-2,0) H (-3,0)
    # B (-4,0), whose left/right limbs are H B at (-4,-1) (-4,-2) and (-4,1) (-4,2).
    # S = 13, W = H = 5.  joints: all 6 hinges have a child -> 6 / 11.
    # branching: no full brick, the core uses 3 faces -> 0 / 3.
    # limbs: 4 leaf bricks; L = 2 floor(7 / 3) + 1 + 4 = 9 -> 4 / 9.
    # length of limbs: the 6 hinges and the first back brick -> 7 / 11.
    # coverage 13 / 25, proportion 1; symmetry: h = 0 (nothing at x > 0), v = 8 / 8 -> 1.
    assert traits(suite.load("gecko")) == pytest.approx(
        dict(zip(KEYS, [13, 6 / 11, 0, 4 / 9, 7 / 11, 13 / 25, 1, 1], strict=True))
    )


def test_tiny():
    # Cells (0,0) core, (1,0) H, (2,0) B, (0,1) B, (0,-1) B: S = 5, W = H = 3.
    # joints 1 / 3; branching: core uses 3 faces -> 0 / floor(3 / 3) = 0.
    # limbs: 3 leaves, L = S - 1 = 4 -> 3 / 4.  length of limbs: only H -> 1 / 3.
    # coverage 5 / 9, proportion 1; symmetry: h = 0 / 2, v = 2 / 2 -> 1.
    assert traits(parse("core{front: H[B], left: B, right: B}")) == pytest.approx(
        dict(zip(KEYS, [5, 1 / 3, 0, 3 / 4, 1 / 3, 5 / 9, 1, 1], strict=True))
    )


def test_full_brick_and_zero_denominators():
    # S = 6: the front brick uses all 3 faces -> branching 1 / floor(4 / 3) = 1.
    assert traits(parse("core{front: B{front: B, left: B, right: H}, back: H}"))["branching"] == 1
    # A lone core: S = 1, every denominator is 0 or negative.
    lone = traits(parse("core{}"))
    assert lone == dict(zip(KEYS, [1, 0, 0, 0, 0, 1, 1, 0], strict=True))
    assert list(lone) == KEYS


@pytest.mark.parametrize("name", suite.names(include_extra=True))
def test_traits_in_range(name):
    values = traits(suite.load(name))
    assert list(values) == KEYS
    assert all(0 <= values[key] <= 1 for key in KEYS[1:])
