"""Tests of lsevo.plots: real PNG files from synthetic results, colours, labels."""

import pandas as pd
import pytest
from test_results import evaluations

from lsevo import measures, plots, robots
from lsevo.landscape import robot_traits

LEARNERS = ("bo", "nipes", "revde")


@pytest.fixture(scope="module")
def results() -> pd.DataFrame:
    learners = (*LEARNERS, "random", "cmaes")
    return evaluations(robots.names(), learners, repetitions=3, budget=40)


def png_size(path) -> tuple[int, int]:
    """Width and height from a PNG's header, after checking its signature."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_learning_curves_png(results, tmp_path):
    path = plots.plot_learning_curves(measures.learning_curves(results, 40), tmp_path / "c.png")
    width, height = png_size(path)
    assert path.stat().st_size > 50_000
    assert width > 1500 and height > 1000  # 4 rows x 5 panels, readable


def test_landscape_png(results, tmp_path):
    robot_table = measures.robot_measures(results, 40)
    table = robot_traits(robots.names())
    path = plots.plot_landscapes(robot_table, table, tmp_path / "sub" / "l.png")
    width, height = png_size(path)
    assert path.stat().st_size > 50_000
    assert width > 2000 and height > 1000  # 5 learners: 4 panels, then 1
    minmax = plots.plot_landscapes(
        robot_table, table, tmp_path / "m.png", axes=("size", "joints"), scale="minmax"
    )
    assert minmax.stat().st_size > 50_000


def test_colours_and_labels():
    colours = plots.learner_colours(["revde", "zeta", "random", "NIPES", "bo", "alpha"])
    assert colours == {
        "bo": "tab:blue",
        "NIPES": "tab:red",
        "revde": "tab:green",
        "random": "tab:grey",
        "alpha": plots.PALETTE[0],
        "zeta": plots.PALETTE[1],
    }
    assert list(colours) == plots.learner_order(colours)
    assert [plots.learner_label(name) for name in ("bo", "revde", "zeta")] == [
        "BO",
        "RevDE",
        "zeta",
    ]


def test_empty_curves():
    with pytest.raises(ValueError, match="no learning curves"):
        plots.plot_learning_curves(pd.DataFrame(columns=["robot", "learner"]), "x.png")
