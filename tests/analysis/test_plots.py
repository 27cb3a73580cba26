"""Tests of lsevo.analysis.plots: real PNG files from synthetic results, colours, labels."""

import pandas as pd
import pytest

from lsevo.analysis import measures, plots
from lsevo.analysis.landscape import robot_traits
from lsevo.robots import suite
from tests.store.test_results import evaluations

LEARNERS = ("bo", "nipes", "revde")


@pytest.fixture(scope="module")
def results() -> pd.DataFrame:
    learners = (*LEARNERS, "random", "cmaes")
    return evaluations(suite.names(), learners, repetitions=3, budget=40)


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
    table = robot_traits(suite.names())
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


def _texts_inside(figure) -> list:
    """The figure's visible texts, once drawn: everything drawn must lie inside the figure
    (no title, label or legend clipped)."""
    from matplotlib.text import Text

    figure.draw_without_rendering()
    drawn = figure.get_tightbbox(figure.canvas.get_renderer())  # inches
    width, height = figure.get_size_inches()
    assert drawn.x0 >= -0.01 and drawn.y0 >= -0.01, drawn
    assert drawn.x1 <= width + 0.01 and drawn.y1 <= height + 0.01, (drawn, width, height)
    return [t for t in figure.findobj(Text) if t.get_visible() and t.get_text().strip()]


@pytest.mark.parametrize("count", [1, 2, 20])
@pytest.mark.parametrize("repetitions", [1, 3])
def test_learning_curves_fit_and_promise_a_band_only_where_there_is_one(count, repetitions):
    from matplotlib.collections import PolyCollection

    frame = evaluations(suite.names()[:count], LEARNERS, repetitions=repetitions, budget=40)
    figure = plots.learning_curves_figure(measures.learning_curves(frame, 40))
    texts = " ".join(t.get_text() for t in _texts_inside(figure))
    bands = [c for ax in figure.axes for c in ax.collections if isinstance(c, PolyCollection)]
    if repetitions == 1:
        assert not bands and "95 %" not in texts and "no band: one run per curve" in texts
    else:
        assert len(bands) == count * len(LEARNERS) and "95 % CI" in texts


def _overlapping(texts) -> list:
    """Pairs of the texts whose drawn boxes intersect."""
    renderer = texts[0].get_figure().canvas.get_renderer()
    boxes = [t.get_window_extent(renderer) for t in texts]
    return [
        (a.get_text(), b.get_text())
        for i, (a, p) in enumerate(zip(texts, boxes, strict=True))
        for b, q in zip(texts[i + 1 :], boxes[i + 1 :], strict=True)
        if p.overlaps(q)
    ]


@pytest.mark.parametrize("count", [1, 2, 20])
def test_a_landscape_is_drawn_only_where_robots_say_something(count):
    from matplotlib.contour import ContourSet

    names = suite.names()[:count]
    frame = evaluations(names, LEARNERS, repetitions=2, budget=40)
    figure = plots.landscape_figure(measures.robot_measures(frame, 40), robot_traits(names))
    texts = _texts_inside(figure)
    panels, colourbar = figure.axes[: len(LEARNERS)], figure.axes[-1]
    contours = [c for ax in panels for c in ax.collections if isinstance(c, ContourSet)]
    ticks = [t.get_text() for t in colourbar.get_yticklabels() if t.get_visible()]
    assert len(ticks) >= 3 and len(set(ticks)) == len(ticks)  # no repeated tick label
    if count < plots.MIN_ROBOTS:
        assert not contours and "too few to interpolate" in figure.get_suptitle()
        labels = [t for t in texts if t.get_text() in names]
        assert len(labels) == count * len(LEARNERS) and not _overlapping(labels)
    else:
        assert len(contours) == len(LEARNERS) and "blank beyond 3σ" in figure.get_suptitle()


def test_a_figure_of_robots_has_no_empty_column():
    from lsevo.analysis.render import grid

    assert [grid(n, 5) for n in (1, 2, 5, 6, 20)] == [(1, 1), (1, 2), (1, 5), (2, 5), (4, 5)]
