"""lsevo.evolution.loop and `lsevo evolve`: config checks, the generation loop, resume,
report."""

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy import stats as scipy_stats

from lsevo.analysis import stats
from lsevo.evolution import conditions
from lsevo.evolution import loop as evolve
from lsevo.evolution import report as evolve_report
from lsevo.evolution.learn import Learned, inherit
from lsevo.evolution.selection import TRAITS
from lsevo.experiment.config import ConfigError
from lsevo.experiment.runner import ExperimentError
from lsevo.robots.body import parse, walk
from lsevo.sim import cpg
from lsevo.sim.union import Layout, grown
from lsevo.store import directory, generations

ROOT = Path(__file__).parents[2]
QUICK = ROOT / "experiments" / "evolve_quick.toml"

SMALL = {
    "evolution": {
        "population": 4,
        "offspring": 3,
        "generations": 4,
        "max_modules": 8,
        "mode": "lamarckian",
        "seed": 5,
    },
    "learning": {"learner": "revde", "budget": 40, "trial_seconds": 1.0},
}


def config(**changes) -> evolve.EvolveConfig:
    data = json.loads(json.dumps(SMALL))
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        data.setdefault(section, {})[key] = value
    return evolve.from_dict(data, "small.toml")


class FakeLearn:
    """lsevo.learn without simulation: a newborn's controller is its inheritance (or a draw
    from its key) averaged with a draw, its fitness a fixed function of body and controller."""

    def __init__(self, crash_at: int | None = None):
        self.calls: list[dict] = []
        self.crash_at = crash_at

    def __call__(self, bodies, learner, *, key, budget, inherited, **settings):
        self.calls.append({"bodies": bodies, "key": key, "inherited": inherited, **settings})
        if len(self.calls) == self.crash_at:
            raise KeyboardInterrupt  # the process dies in the middle of a generation
        out = []
        for body, k, parent in zip(bodies, key, inherited, strict=True):
            d = cpg.network(body).num_params
            draw = np.random.default_rng(np.asarray(jax.random.key_data(k))).uniform(size=d)
            if parent is not None:
                start = inherit(parent[0], parent[1], body)
                draw = np.where(np.isfinite(start), (start + draw) / 2, draw)
            fitness = float(10 * draw.mean() + 0.1 * len(walk(body)))
            # a learning curve that rises to the fitness: the first trial is half of it
            curve = fitness * np.linspace(0.5, 1.0, budget) if budget > 1 else np.full(1, fitness)
            out.append(Learned(body, draw, fitness, curve))
        return out


def timeless(out: Path) -> list[dict]:
    """The generation records without their wall times."""
    records = generations.read(out)
    clocks = ("seconds", "learn_seconds", "cpu_seconds")
    return [{k: v for k, v in r.items() if k not in clocks} for r in records]


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("evolve") / "whole"
    learn = FakeLearn()
    done = evolve.run(config(), out, learn_fn=learn, log=lambda line: None)
    assert done.complete and done.ran == 4
    return out, learn


def test_generations_select_the_best_and_count_their_newborns(whole):
    out, _ = whole
    records = generations.read(out)
    assert [len(r["born"]) for r in records] == [4, 3, 3, 3]
    ids = [b["id"] for r in records for b in r["born"]]
    assert ids == list(range(13))
    fitness = {b["id"]: b["fitness"] for r in records for b in r["born"]}
    alive: list[int] = []
    for record in records:
        pool = alive + [b["id"] for b in record["born"]]
        alive = sorted(pool, key=lambda i: (-fitness[i], i))[:4]
        assert record["population"] == alive
        for b in record["born"]:
            assert set(b["parents"]) <= set(pool) - {x["id"] for x in record["born"]}
            assert parse(b["body"]) is not None and len(walk(parse(b["body"]))) <= 8
            assert b["traits"]["size"] == len(walk(parse(b["body"])))


def test_newborns_learn_together_with_their_own_keys_and_inherit_in_lamarckian_mode(whole):
    out, learn = whole
    records = generations.read(out)
    params = {b["id"]: b["params"] for r in records for b in r["born"]}
    assert len(learn.calls) == 4
    for call, record in zip(learn.calls, records, strict=True):
        keys = {tuple(np.asarray(jax.random.key_data(k))) for k in call["key"]}
        assert len(keys) == len(record["born"])  # every newborn its own key
        for parent, born in zip(call["inherited"], record["born"], strict=True):
            if not born["parents"]:
                assert parent is None  # generation 0
            else:
                mother = born["parents"][0]
                assert parent[1].tolist() == params[mother]
    darwinian = FakeLearn()
    evolve.run(
        config(evolution__mode="darwinian", evolution__generations=2),
        out.parent / "darwinian",
        learn_fn=darwinian,
        log=lambda line: None,
    )
    assert all(parent is None for call in darwinian.calls for parent in call["inherited"])


def test_with_union_grow_each_generation_learns_on_the_last_layout_grown_to_fit(tmp_path, capsys):
    out, learn = tmp_path / "grow", FakeLearn()
    evolve.run(config(engine__union="grow"), out, learn_fn=learn, log=print)
    records = generations.read(out)
    previous = None
    for call, record in zip(learn.calls, records, strict=True):
        layout = Layout.from_data(record["layout"])
        assert call["layout"] == layout
        assert grown(layout, call["bodies"], max_growth=float("inf")) == layout  # all fit
        if previous is not None and grown(previous, call["bodies"]) != layout:
            assert layout == grown(None, call["bodies"])  # grew too much: afresh
        previous = layout
    # experiments/layouts.py replays the run: at the run's own max_growth (1.0) it finds the
    # layouts the run recorded; at 0 every layout is the newborns' own union.
    layouts = [None] + [r["layout"] for r in records]
    changes = sum(a != b for a, b in zip(layouts[:-1], layouts[1:], strict=True))
    replay = subprocess.run(
        [sys.executable, str(ROOT / "experiments" / "layouts.py"), str(out), "--growth", "0,1,inf"]
        + ["--out", str(tmp_path / "layouts.json")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert replay.returncode == 0, replay.stderr
    at_zero, at_one, at_inf = json.loads((tmp_path / "layouts.json").read_text())
    assert at_one["new_layouts"] == changes and at_one["generations"] == len(records)
    assert at_zero["cost_ratio_max"] == 1.0 and at_inf["new_layouts"] <= changes
    # A damaged layout: readers refuse the directory, naming the file; a rerun sets it aside
    # with the generation after it (which derives from it) and makes both again, the same.
    before = timeless(out)
    path = out / "generations" / "gen-0002.json"
    record = json.loads(path.read_text())
    record["layout"]["children"] = "three"
    path.write_text(json.dumps(record))
    damaged = r"gen-0002.json: damaged generation file .*layout"
    with pytest.raises(ExperimentError, match=damaged):
        generations.read(out)
    capsys.readouterr()
    assert evolve.run(config(engine__union="grow"), out, learn_fn=learn, log=print).ran == 2
    err = capsys.readouterr().err
    assert "gen-0003.json: follows generation 2, missing or damaged" in err
    assert re.search(damaged, err) and "going on from generation 2" in err
    aside = sorted(p.name for p in (out / "generations").glob("_damaged-*"))
    assert aside == ["_damaged-gen-0002.json", "_damaged-gen-0003.json"]
    assert timeless(out) == before


def test_by_default_each_generation_is_grouped_anew(whole):
    out, learn = whole
    assert all(call["layout"] is None for call in learn.calls)
    assert all("layout" not in r for r in generations.read(out))


def test_a_run_split_by_max_minutes_or_killed_equals_an_uninterrupted_one(whole, tmp_path):
    out, _ = whole
    split = tmp_path / "split"
    calls = 0
    while not evolve.run(config(), split, max_minutes=0, learn_fn=FakeLearn(), log=print).complete:
        calls += 1  # max_minutes=0: exactly one generation per call
        assert len(generations.read(split)) == calls
    assert timeless(split) == timeless(out)
    killed = tmp_path / "killed"
    with pytest.raises(KeyboardInterrupt):
        evolve.run(config(), killed, learn_fn=FakeLearn(crash_at=3), log=print)
    assert len(generations.read(killed)) == 2
    assert evolve.run(config(), killed, learn_fn=FakeLearn(), log=print).ran == 2
    assert timeless(killed) == timeless(out)
    halted = tmp_path / "halted"
    first = evolve.run(config(), halted, learn_fn=FakeLearn(), log=print, until=3)
    assert (first.generations, first.ran, first.complete) == (3, 3, False)
    assert evolve.run(config(), halted, learn_fn=FakeLearn(), log=print, until=3).ran == 0
    assert evolve.run(config(), halted, learn_fn=FakeLearn(), log=print, until=9).ran == 1
    assert timeless(halted) == timeless(out)


WEDGED = textwrap.dedent(
    """
    import sys, threading
    from tests.evolution.test_evolve import FakeLearn, config
    from lsevo.evolution import loop

    class Wedged(FakeLearn):
        def __call__(self, *args, **kwargs):
            if len(self.calls) == 2:  # generation 2: a computation that never ends
                threading.Event().wait()
            return super().__call__(*args, **kwargs)

    loop.run(config(), sys.argv[1], learn_fn=Wedged(), log=print, stall_s=1.0)
    """
)


def test_a_stalled_generation_exits_75_in_one_line_and_resumes_to_the_same_records(whole, tmp_path):
    out, stalled = whole[0], tmp_path / "stalled"
    wedged = subprocess.run(
        [sys.executable, "-c", WEDGED, str(stalled)], capture_output=True, text=True, timeout=120
    )
    assert wedged.returncode == 75
    assert (
        wedged.stderr.strip()
        .splitlines()[-1]
        .startswith(f"{stalled}: generation 2 stalled: the process used no CPU time for ")
    )
    assert len(generations.read(stalled)) == 2
    assert evolve.run(config(), stalled, learn_fn=FakeLearn(), log=print).ran == 2
    assert timeless(stalled) == timeless(out)


def test_a_directory_takes_only_its_own_config(whole):
    out, _ = whole
    with pytest.raises(ExperimentError, match="evolution.offspring"):
        evolve.run(config(evolution__offspring=5), out, learn_fn=FakeLearn())
    (out / generations.GENERATIONS / "gen-0001.json").rename(out / "moved.json")
    try:
        with pytest.raises(ExperimentError, match="generation 1 is missing"):
            generations.read(out)
    finally:
        (out / "moved.json").rename(out / generations.GENERATIONS / "gen-0001.json")


def test_a_second_writer_is_refused_while_the_first_holds_the_directory(whole):
    out, _ = whole
    before, learn = timeless(out), FakeLearn()
    busy = pytest.raises(ExperimentError, match=f"in use by pid {os.getpid()} ")
    with directory.locked(out), busy:
        evolve.run(config(), out, learn_fn=learn, log=print)
    assert timeless(out) == before and not learn.calls  # refused before anything ran
    assert evolve.run(config(), out, learn_fn=learn, log=print).complete  # released


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"evolution__mode": "baldwinian"}, "small.toml: evolution.mode must be one of"),
        ({"evolution__population": 0}, "small.toml: evolution.population must be an integer"),
        ({"evolution__crossover": 1.5}, "small.toml: evolution.crossover must be a number"),
        ({"evolution__elite": 1}, r"unknown key\(s\) in \[evolution\]: \['elite'\]"),
        ({"learning__learner": "pso"}, "learning.learner: unknown learner 'pso'"),
        ({"learning__budget": 20}, r"\[learners.revde\] / budget: budget 20 is smaller"),
        ({"learning__trial_seconds": 0.3}, "multiple of the control period"),
        ({"learners__revde": {"F": 5.0}}, "F must be in"),
        ({"simulation__timestep": "fast"}, "small.toml"),
        ({"engine__checkpoint_every": 2}, r"\[engine\] takes only lane_growth, max_waste, union"),
        ({"engine__union": "always"}, r"engine.union must be one of \('group', 'grow'\)"),
        ({"engine__max_growth": -1}, "small.toml: engine.max_growth must be a number"),
    ],
)
def test_config_mistakes_name_the_file_and_key(changes, message):
    with pytest.raises(ConfigError, match=message):
        config(**changes)


def test_budget_zero_is_one_trial_of_the_starting_controller():
    cfg = config(learning__budget=0, learners__revde={"init_size": 50})
    assert cfg.learning() == ("random", 1, {})
    assert cfg.to_dict()["learners"] == {"revde": {"init_size": 50}}
    with pytest.raises(ConfigError, match=r"missing \[learning\]"):
        evolve.from_dict({"evolution": SMALL["evolution"]}, "small.toml")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    """Three seeds of a learning condition (4 trials of 1 s, 4 generations) and of a baseline
    (no learning, 6 generations: by its end it simulated 19 s, the learning runs 16 s in
    generation 0)."""
    root = tmp_path_factory.mktemp("experiment")
    revde = {"num_parents": 2, "init_size": 4}
    learning = {"learning__budget": 4, "evolution__mode": "darwinian", "learners__revde": revde}
    baseline = {"learning__budget": 0, "evolution__mode": "darwinian", "evolution__generations": 6}
    dirs = []
    for name, changes in (("learning", learning), ("baseline", baseline)):
        for seed in (5, 6, 7):
            out = root / f"{name}-{seed}"
            cfg = config(**changes, evolution__seed=seed)
            evolve.run(cfg, out, learn_fn=FakeLearn(), log=lambda line: None)
            dirs.append(out)
    return dirs


def population_values(out: Path, generation: int) -> dict[str, float]:
    """The best and median fitness and the trait means of a run's population, from its files."""
    records = generations.read(out)
    born = {b["id"]: b for r in records for b in r["born"]}
    members = [born[i] for i in records[generation]["population"]]
    fitness = [b["fitness"] for b in members]
    traits = {t: float(np.mean([b["traits"][t] for b in members])) for t in TRAITS}
    return {"best": max(fitness), "median": float(np.median(fitness))} | traits


def test_runs_group_into_conditions_by_their_config_without_the_seed(experiment):
    runs = [conditions.read_run(d) for d in experiment]
    found = conditions.group(runs)
    assert [c.label for c in found] == ["darwinian, revde x 4 trials", "no learning"]
    assert [[r.seed for r in c.runs] for c in found] == [[5, 6, 7], [5, 6, 7]]
    assert [c.generations for c in found] == [4, 6]
    learning, baseline = found[0].runs[0], found[1].runs[0]
    # births x trials x 1 s: 4 + 3 g newborns, 4 trials each with learning, 1 without
    assert [learning.simulated(g) for g in range(4)] == [16.0, 28.0, 40.0, 52.0]
    assert [baseline.simulated(g) for g in range(6)] == [4.0, 7.0, 10.0, 13.0, 16.0, 19.0]
    with pytest.raises(ExperimentError, match="learning-5 and .*learning-5.*seed \\(5\\)"):
        conditions.group([runs[0], runs[1], runs[0]])


def test_a_learning_runs_timeline_starts_with_generation_0_after_each_trial(experiment):
    run = conditions.read_run(experiment[0])
    timeline = run.timeline()
    curves = np.array([b["curve"] for b in run.records[0]["born"]])  # 4 newborns x 4 trials
    assert timeline.simulated.tolist() == [4.0, 8.0, 12.0, 16.0, 28.0, 40.0, 52.0]
    assert timeline.best.tolist()[:4] == pytest.approx(curves.max(axis=0))
    assert timeline["median"].tolist()[:4] == pytest.approx(np.median(curves, axis=0))
    for g in range(4):
        expected = population_values(experiment[0], g)
        row = timeline[(timeline.generation == g) & (timeline.trials == 4)].iloc[0]
        assert (row.best, row["median"]) == pytest.approx((expected["best"], expected["median"]))
    table = run.per_generation()
    born = run.records[2]["born"]
    gains = [b["fitness"] - b["curve"][0] for b in born]
    assert table.gain[2] == pytest.approx(np.mean(gains))
    assert table.share[2] == pytest.approx(np.mean(gains) / np.mean([b["fitness"] for b in born]))
    assert table.gain[0] > 0  # FakeLearn's first trial is half the learned fitness


def test_a_condition_stops_where_its_shortest_run_stops(experiment, tmp_path):
    """A run that went further than the others adds nothing past the shortest run's last
    generation: every point of the over-runs tables is the mean of all the runs."""
    shorter = tmp_path / experiment[0].name
    shutil.copytree(experiment[0], shorter)
    generations.path(shorter, 3).unlink()
    runs = [conditions.read_run(d) for d in [shorter, *experiment[1:3]]]
    (condition,) = conditions.group(runs)
    assert condition.generations == 3 and [r.generations for r in runs] == [3, 4, 4]
    best = condition.per_generation("best")
    assert best.generation.tolist() == [0, 1, 2] and best.runs.tolist() == [3, 3, 3]
    expected = [population_values(d, 2)["best"] for d in experiment[:3]]
    assert best["mean"].iloc[-1] == pytest.approx(np.mean(expected))
    timeline = condition.timeline("best")
    assert timeline.simulated.max() == runs[0].simulated(2) and set(timeline.runs) == {3}
    for table in condition.traits().values():
        assert table.generation.tolist() == [0, 1, 2] and set(table.runs) == {3}


def test_revdes_first_trials_do_not_depend_on_its_budget():
    """What the timeline assumes: generation 0 after k trials is a budget of k."""
    from lsevo import learners

    def objective(x):
        return -jax.numpy.sum((x - 0.3) ** 2, axis=1)

    key, settings = jax.random.key(3), {"num_parents": 2, "init_size": 6}
    short = learners.run("revde", objective, 5, key, budget=14, **settings)[0]
    full = learners.run("revde", objective, 5, key, budget=30, **settings)[0]
    assert np.array_equal(np.asarray(short), np.asarray(full)[:14])


def test_conditions_are_compared_at_equal_generations_and_equal_simulated_time(experiment):
    found = conditions.group([conditions.read_run(d) for d in experiment])
    by_generation, by_time = conditions.comparisons(found)
    assert by_generation.where == "generation 3"
    learning = [population_values(d, 3) for d in experiment[:3]]
    baseline = [population_values(d, 3) for d in experiment[3:]]
    measures = {m.measure: m for m in by_generation.measures}
    assert list(measures) == ["best", "median", *TRAITS]
    for family, names in (("fitness", ["best", "median"]), ("traits", list(TRAITS))):
        p = []
        for name in names:
            first, second = [v[name] for v in learning], [v[name] for v in baseline]
            m = measures[name]
            assert m.family == family and m.first == pytest.approx(first)
            assert m.second == pytest.approx(second)
            expected = scipy_stats.mannwhitneyu(first, second, alternative="two-sided")
            assert m.test.p_value == pytest.approx(expected.pvalue)
            assert m.effect == pytest.approx(expected.statistic / 9)
            p.append(m.test.p_value)
        assert [measures[n].p_adjusted for n in names] == pytest.approx(stats.holm(p))
    # equal simulated time: the baseline's end (19 s) against generation 0's end (16 s)
    assert by_time.at_first == {"generation": 0, "trials": 4, "simulated": 16.0}
    assert by_time.at_second == {"generation": 5, "trials": 1, "simulated": 19.0}
    assert "19 simulated s per run" in by_time.where
    best = {m.measure: m for m in by_time.measures}["best"]
    assert best.first == pytest.approx([population_values(d, 0)["best"] for d in experiment[:3]])
    assert best.second == pytest.approx([population_values(d, 5)["best"] for d in experiment[3:]])


def test_the_report_shows_conditions_tests_and_best_bodies(experiment, tmp_path):
    report = tmp_path / "report"
    written = evolve_report.write(experiment, report, best=3)
    summary = json.loads((report / "summary.json").read_text())
    texts = [report / name for name in ("report.md", "index.html", "summary.json")]
    assert written == texts + [report / path for path in summary["figures"].values()]
    assert list(summary["figures"]) == ["fitness", "traits", "learning", "best-0", "best-1"]
    for name in ("fitness", "traits", "learning"):
        assert (report / summary["figures"][name]).stat().st_size > 20_000
    text, page = (report / "report.md").read_text(), (report / "index.html").read_text()
    for path in summary["figures"].values():
        assert f"]({path})" in text and f'<img src="{path}"' in page
    assert "| darwinian, revde x 4 trials | 5, 6, 7 | 4 of 4 | 4 + 3 | 4 x 1 s |" in text
    assert "| no learning | 5, 6, 7 | 6 of 6 | 4 + 3 | 1 x 1 s |" in text
    heading = "### darwinian, revde x 4 trials against no learning: generation 3\n"
    assert heading in text
    by_generation = summary["tests"][0]["measures"]
    best = by_generation[0]
    assert best["measure"] == "best" and f"| {best['p']:.3g} |" in text
    assert [m["measure"] for m in by_generation] == ["best", "median", *TRAITS]
    # The best bodies of a condition: each run's fittest, the fittest of them first.
    fittest = sorted((population_values(d, 3)["best"], d.name) for d in experiment[:3])[::-1]
    rows = [line for line in text.splitlines() if line.startswith("| learning-") and "`" in line]
    assert [row.split(" | ")[0][2:] for row in rows] == [name for _, name in fittest]
    assert f"| {fittest[0][0]:.3f} | `" in rows[0]


def test_one_run_reports_without_tests(whole, tmp_path):
    out, _ = whole
    written = evolve_report.write([out], tmp_path / "report", best=3)
    text = (tmp_path / "report" / "report.md").read_text()
    assert "## Tests" not in text and "| lamarckian, revde x 40 trials | 5 |" in text
    records = generations.read(out)
    born = {b["id"]: b for record in records for b in record["born"]}
    ranked = sorted(records[-1]["population"], key=lambda i: (-born[i]["fitness"], i))[:3]
    for i in ranked:  # a single run's best bodies: its three fittest
        assert f"| whole | {i} | " in text and f"`{born[i]['body']}`" in text
    assert all(path.exists() for path in written)


def test_the_report_says_why_bodies_are_not_rendered(whole, tmp_path, monkeypatch):
    from lsevo.analysis import render

    def no_gl(*args, **kwargs):
        raise render.RenderError("no OpenGL")

    monkeypatch.setattr(render, "bodies_figure", no_gl)
    out, _ = whole
    written = evolve_report.write([out], tmp_path / "report", best=3)
    text = (tmp_path / "report" / "report.md").read_text()
    assert ": the fittest bodies of generation 3, each run's fittest first: not drawn: no OpenGL."
    assert "not drawn: no OpenGL" in text
    assert "best-0" not in text and not (tmp_path / "report" / "figures" / "best-0.png").exists()
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert list(summary["figures"]) == ["fitness", "traits", "learning"]
    assert [path.name for path in written[3:]] == ["fitness.png", "traits.png", "learning.png"]


def test_the_quick_config_runs_resumes_and_feeds_suite_select(tmp_path):
    """The real thing on the CPU: two generations in two calls, then a report and a suite."""
    out = tmp_path / "quick"
    script = [sys.executable, "-m", "lsevo.cli", "evolve"]
    first = subprocess.run(
        [*script, "run", str(QUICK), "--out", str(out), "--max-minutes", "0", "--no-report"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert first.returncode == 0, first.stderr
    assert "1/2 generations, 1 in this call" in first.stdout and "rerun" in first.stdout
    second = subprocess.run(
        [*script, "run", str(QUICK), "--out", str(out)], capture_output=True, text=True, timeout=900
    )
    assert second.returncode == 0, second.stderr
    assert "2/2 generations, 1 in this call" in second.stdout and "complete" in second.stdout
    records = generations.read(out)
    for record in records:
        for born in record["born"]:
            assert len(born["curve"]) == 12 and born["curve"][-1] == born["fitness"]
            assert born["fitness"] > 0
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["runs"][0]["generations"] == 2
    chosen = subprocess.run(
        [sys.executable, "-m", "lsevo.cli", "suite", "select", str(out), "--n", "2", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert chosen.returncode == 0, chosen.stderr
    bodies = {b["body"] for b in records[-1]["born"] + records[0]["born"]}
    assert {row["body"] for row in json.loads(chosen.stdout)["selected"]} <= bodies


def test_lsevo_evolve_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path, capsys):
    from lsevo import cli

    missing = tmp_path / "missing"
    assert cli.main(["evolve", "report", str(missing)]) == cli.EXIT_USAGE
    assert f"{missing / 'manifest.json'}: unreadable" in capsys.readouterr().err
    assert not missing.exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("[evolution]\npopulation = 0\n")
    out = tmp_path / "out"
    assert cli.main(["evolve", "run", str(bad), "--out", str(out)]) == cli.EXIT_USAGE
    error = capsys.readouterr().err
    assert error.startswith("lsevo evolve: error: ") and "[evolution] lacks" in error
    assert error.count("\n") == 1 and not out.exists()
