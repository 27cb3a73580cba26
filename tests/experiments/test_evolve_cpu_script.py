"""experiments/evolve_cpu.py: its rounds keep the runs as long as each other and end each at its
config's generations; its compacted copies read back as the runs themselves."""

from pathlib import Path

import numpy as np
import pytest

from lsevo.evolution import loop
from lsevo.evolution.genome import Individual
from lsevo.robots import suite
from lsevo.store import generations
from tests import scripts

SCRIPT = Path(__file__).parents[2] / "experiments" / "evolve_cpu.py"


@pytest.fixture(scope="module")
def script():
    return scripts.load(SCRIPT)


def test_the_arms_configs_differ_in_learning_alone_and_name_their_physics(script):
    revde, baseline, lamarckian = (loop.load(path) for path in script.ARMS.values())
    assert (revde.budget, baseline.budget, lamarckian.budget) == (30, 0, 30)
    assert (revde.mode, baseline.mode, lamarckian.mode) == ("darwinian", "darwinian", "lamarckian")
    assert (revde.generations, baseline.generations) == (12, 30)
    for cfg in (revde, baseline, lamarckian):
        assert cfg.shared.simulation == {"impl": "c", "collision": "boxes"}
        assert (cfg.population, cfg.offspring, cfg.max_modules) == (12, 12, 20)
    # the baseline's 30 generations simulate as much as the learning arm's first
    assert baseline.generations * baseline.offspring == revde.population * revde.budget


def test_rounds_keep_the_runs_even_and_end_each_at_its_generations(script):
    assert script.seeds("2-4") == [2, 3, 4] and script.seeds("1,5") == [1, 5]
    steps = script.schedule(["revde", "baseline", "lamarckian"], [1, 2], step=5)
    done: dict[tuple[str, int], int] = {}
    for arm, seed, until in steps:
        assert until > done.get((arm, seed), 0)  # every step goes further
        done[(arm, seed)] = until
        if arm in ("revde", "baseline") and until <= 12:
            # within the paired rounds no run is a round ahead of another
            paired = [v for (a, _), v in done.items() if a in ("revde", "baseline")]
            assert max(paired) - min(paired) <= 5
    assert done == {
        ("revde", 1): 12,
        ("revde", 2): 12,
        ("baseline", 1): 30,
        ("baseline", 2): 30,
        ("lamarckian", 1): 12,
        ("lamarckian", 2): 12,
    }
    assert [until for arm, seed, until in steps if (arm, seed) == ("baseline", 1)] == [
        5,
        10,
        12,
        17,
        22,
        27,
        30,
    ]
    assert [a for a, _, _ in steps[:4]] == ["revde", "baseline", "revde", "baseline"]


def test_compacted_runs_read_back_unchanged_and_smaller(script, tmp_path):
    root = tmp_path / "runs"
    run = root / "revde-3"
    config = {"evolution": {"seed": 3}, "learning": {"budget": 2}}
    generations.write_manifest(run, {"config": config, "device": ["cpu"]})
    spider = Individual(0, suite.load("spider"), 0, (), ("random",), 1.5, np.full(4, 0.25))
    record = {
        "generation": 0,
        "seconds": 1.0,
        "learn_seconds": 0.5,
        "cpu_seconds": 0.9,
        "born": [loop.born_record(spider, [1.0, 1.5])],
        "population": [0],
    }
    generations.write(run, record)
    (root / "logs").mkdir()  # not a run: left out
    script.compact(root, tmp_path / "dest")
    copy = tmp_path / "dest" / "revde-3"
    assert sorted(p.name for p in (tmp_path / "dest").iterdir()) == ["revde-3"]
    assert generations.read(copy) == generations.read(run)
    assert generations.read_manifest(copy) == generations.read_manifest(run)
    original, compacted = (generations.path(d, 0).stat().st_size for d in (run, copy))
    assert compacted < 0.8 * original
