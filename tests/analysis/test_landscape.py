"""Tests of lsevo.analysis.landscape: the Gaussian-mask interpolation, hand-checked, and trait
scaling."""

import math

import numpy as np
import pandas as pd
import pytest

from lsevo.analysis.landscape import interpolate, landscape, robot_traits, scale_traits
from lsevo.robots import suite
from lsevo.robots.traits import traits

FAR = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # 1 apart: 10 sigma
NEAR = np.array([[0.5, 0.5], [0.7, 0.5], [0.5, 0.9]])
VALUES = np.array([1.0, 3.0, 10.0])


def test_far_apart_robots_keep_their_own_value():
    # At a robot, another 1 away weighs exp(-1 / (2 * 0.1^2)) = exp(-50) ~ 2e-22 of its own.
    assert interpolate(FAR, VALUES, FAR[:, 0], FAR[:, 1]) == pytest.approx(VALUES, abs=1e-12)


def test_between_robots_a_weighted_mean():
    # At (0.6, 0.5): squared distances 0.01, 0.01, 0.01 + 0.4^2 = 0.17, so the weights are
    # exp(-0.5), exp(-0.5), exp(-8.5); times exp(0.5): 1, 1, exp(-8).
    expected = (1 + 3 + 10 * math.exp(-8)) / (2 + math.exp(-8))
    assert interpolate(NEAR, VALUES, 0.6, 0.5) == pytest.approx(expected, rel=1e-12)
    # Halfway between the first two far robots: equal weights, the third exp(-50) as heavy.
    assert interpolate(FAR, VALUES, 0.5, 0.0) == pytest.approx(2.0)


def test_far_from_every_robot_the_nearest_dominates():
    # At (5, 0) plain Gaussians all underflow to 0; relative weights stay finite.
    assert interpolate(FAR, VALUES, 5.0, 0.0) == pytest.approx(3.0)


def test_broadcasts_over_a_grid():
    grid = np.linspace(0, 1, 5)
    values = interpolate(NEAR, VALUES, grid[None, :], grid[:, None])
    assert values.shape == (5, 5)
    assert values[2, 2] == pytest.approx(interpolate(NEAR, VALUES, 0.5, 0.5))


def test_robot_traits():
    table = robot_traits(["snake", "spider"])
    assert list(table.index) == ["snake", "spider"]
    assert table.loc["spider"].to_dict() == traits(suite.load("spider"))


def test_scale_traits():
    table = pd.DataFrame({"size": [12.0, 16.0, 22.0], "joints": [0.2, 0.5, 0.4]})
    with pytest.raises(ValueError, match=r"\['size'\].*minmax"):
        scale_traits(table)
    pd.testing.assert_frame_equal(scale_traits(table[["joints"]]), table[["joints"]])
    scaled = scale_traits(table, "minmax")
    # size: (12, 16, 22) - 12, / 10;  joints: (0.2, 0.5, 0.4) - 0.2, / 0.3
    assert scaled["size"].to_numpy() == pytest.approx([0.0, 0.4, 1.0])
    assert scaled["joints"].to_numpy() == pytest.approx([0.0, 1.0, 2 / 3])
    with pytest.raises(ValueError, match="one value"):
        scale_traits(table.assign(joints=0.5), "minmax")
    with pytest.raises(ValueError, match="scale must be"):
        scale_traits(table, "zscore")


def test_landscape():
    table = robot_traits(suite.names())
    fitness = {"snake": 6.0, "spider": 5.0, "blokky": 1.0}
    surface = landscape(fitness, table, resolution=11)
    assert (surface.x_trait, surface.y_trait, surface.scale) == ("joints", "symmetry", "natural")
    assert surface.values.shape == (11, 11) and surface.x[[0, -1]].tolist() == [0.0, 1.0]
    assert surface.robots == ("snake", "spider", "blokky")
    assert surface.points[0] == pytest.approx([7 / 14, 0.0])  # snake: joints 7/14, symmetry 0
    assert 1.0 <= surface.minimum <= surface.maximum <= 6.0
    # values[i, j] is at (x[j], y[i]): the top-left corner (0, 1) is nearest to the spider
    # (8/15, 1), far nearer than to blokky (2/13, 0).
    assert surface.values[-1, 0] == pytest.approx(5.0)


def test_landscape_bad_input():
    table = robot_traits(["snake", "spider"])
    with pytest.raises(ValueError, match=r"no traits for robot\(s\) \['gecko'\]"):
        landscape({"snake": 1.0, "gecko": 2.0}, table)
    with pytest.raises(ValueError, match=r"unknown trait\(s\) \['legs'\]"):
        landscape({"snake": 1.0}, table, axes=("joints", "legs"))
    with pytest.raises(ValueError, match=r"NaN\) for robot\(s\) \['spider'\]"):
        landscape({"snake": 1.0, "spider": math.nan}, table)
