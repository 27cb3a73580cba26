"""lsevo.evolution.selection and `lsevo suite select`: max-min selection in trait space against
brute force."""

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from lsevo.evolution import selection as suite
from lsevo.robots import suite as robots
from lsevo.robots.body import format
from lsevo.robots.traits import traits


def distances(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points[:, None] - points[None], axis=-1)


def optimum(points: np.ndarray, n: int, fixed: tuple[int, ...] = ()) -> float:
    """The best smallest pairwise distance of any n points besides the fixed ones."""
    d = distances(points)
    others = [i for i in range(len(points)) if i not in fixed]
    return max(suite.spread(d, [*fixed, *chosen]) for chosen in itertools.combinations(others, n))


@pytest.mark.parametrize("seed", range(40))
def test_selection_is_within_half_the_brute_force_optimum(seed):
    rng = np.random.default_rng(seed)
    points = rng.uniform(size=(int(rng.integers(5, 11)), 7))
    d = distances(points)
    for n in range(2, 5):
        chosen = suite.select(points, n)
        assert len(set(chosen)) == n
        best = optimum(points, n)
        assert best / 2 <= suite.spread(d, chosen) <= best + 1e-12
    pair = suite.select(points, 2)  # two points: the farthest pair, exactly
    assert suite.spread(d, pair) == pytest.approx(d.max())


def test_selection_finds_the_optimum_where_greedy_alone_does_not():
    """On a line at 0, 4, 5, 6, 10, 11, farthest-point picks 0, 11, 5 and then 4 (spread 1);
    swapping 5 for 6 reaches the optimum of four points, 0, 4, 6, 10 or 11 (spread 2)."""
    points = np.array([[0.0], [4.0], [5.0], [6.0], [10.0], [11.0]])
    d = distances(points)
    assert suite.spread(d, suite._greedy(d, 4, [])) == 1.0
    assert suite.spread(d, suite.select(points, 4)) == optimum(points, 4) == 2.0
    assert suite.spread(d, suite.select(points, 3)) == optimum(points, 3) == 5.0


def test_fixed_points_come_first_and_count():
    rng = np.random.default_rng(1)
    points = rng.uniform(size=(9, 3))
    chosen = suite.select(points, 3, fixed=[4, 7])
    assert chosen[:2] == [4, 7] and len(set(chosen)) == 5
    assert suite.spread(distances(points), chosen) >= optimum(points, 3, (4, 7)) / 2
    with pytest.raises(ValueError, match="cannot choose"):
        suite.select(points, 8, fixed=[0, 1])
    with pytest.raises(ValueError, match="distinct"):
        suite.select(points, 2, fixed=[3, 3])


def test_the_seven_traits_scaled_by_their_range():
    bodies = [robots.load(name) for name in ("spider", "snake", "gecko")]
    points = suite.trait_points(bodies)
    assert points.shape == (3, 7)
    assert points[0].tolist() == [traits(bodies[0])[name] for name in suite.TRAITS]
    assert "length_of_limbs" not in suite.TRAITS  # the paper's seven
    scaled = suite.normalise(np.array([[1.0, 5.0], [3.0, 5.0], [2.0, 5.0]]))
    np.testing.assert_allclose(scaled, [[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]])


def test_population_files(tmp_path):
    path = tmp_path / "pop.txt"
    path.write_text("# evolved\ncore{front: H}\n\n  core{left: H[B]}  # a limb\n")
    assert [(label, format(body)) for label, body in suite.read_bodies(path)] == [
        (f"{path}:2", "core{front: H}"),
        (f"{path}:4", "core{left: H[B]}"),
    ]
    path.write_text("core{front: H}\ncore{front: H[B]\n")
    with pytest.raises(ValueError, match=r"pop.txt:2: unbalanced brackets"):
        suite.read_bodies(path)
    path.write_text("# nothing\n")
    with pytest.raises(ValueError, match="no bodies"):
        suite.read_bodies(path)


def lsevo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lsevo.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_the_command_picks_a_spread_out_suite(tmp_path):
    names = robots.names()
    population = tmp_path / "pop.txt"
    lines = [format(robots.load(name)) for name in names]
    population.write_text("\n".join([*lines, lines[0]]) + "\n")  # a duplicate is counted once
    out = tmp_path / "suite.txt"
    done = lsevo(
        "suite", "select", str(population), "--n", "5", "--with", "spider", "--json",
        "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["population"] == 21 and result["candidates"] == 19  # spider and its copy out
    selected = result["selected"]
    assert [row["fixed"] for row in selected] == [True] + [False] * 4  # --with counts toward N
    assert selected[0]["body"] == format(robots.load("spider"))
    bodies = [robots.load(name) for name in names]
    spider = names.index("spider")
    order = [spider] + [i for i in range(len(names)) if i != spider]
    points = suite.normalise(suite.trait_points([bodies[i] for i in order]))
    assert result["min_distance"] >= optimum(points, 4, (0,)) / 2
    written = [line.split("#")[0].strip() for line in out.read_text().splitlines()]
    assert written == [row["body"] for row in selected]


def test_the_command_names_the_bad_line_and_refuses_too_many(tmp_path):
    population = tmp_path / "pop.txt"
    population.write_text("core{front: H}\ncore{front: X}\n")
    done = lsevo("suite", "select", str(population), "--n", "1")
    assert done.returncode == 2 and f"{population}:2: unknown module 'X'" in done.stderr
    population.write_text("core{front: H}\ncore{left: H}\n")
    done = lsevo("suite", "select", str(population), "--n", "3")
    assert done.returncode == 2 and "cannot choose 3 of 2" in done.stderr
    done = lsevo("suite", "select", str(tmp_path / "missing.txt"), "--n", "3")
    assert done.returncode == 2 and "no such population file" in done.stderr
    done = lsevo(
        "suite", "select", str(population), "--n", "1", "--with", "spider", "--with", "gecko"
    )
    assert done.returncode == 2 and "fewer than the 2 --with bodies" in done.stderr
    done = lsevo(
        "suite", "select", str(population), "--n", "2", "--with", "spider", "--with", "spider"
    )
    assert done.returncode == 2 and "names one body twice" in done.stderr
