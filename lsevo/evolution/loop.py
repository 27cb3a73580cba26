"""Body evolution with lifetime learning (the Triangle of Life), resumable: `lsevo evolve`.

Generation 0 is `population` random bodies; every later generation `offspring` newborns made by
`lsevo.evolution.genome.reproduce` from the population. Every newborn learns its controller
(`lsevo.evolution.learn.learn`: all newborns of a generation in one batched run) before it may
reproduce, and (mu + lambda) selection keeps the best `population` of parents and newborns by
learned fitness. Darwinian mode: newborns learn from scratch; Lamarckian: a newborn's learner
starts from its first parent's learned controller, mapped by hinge identity. Budget 0 is the
no-learning baseline: a newborn's fitness is one trial of its starting controller (uniformly
random, or in Lamarckian mode the inherited one).

Config (TOML; every mistake is a ConfigError naming the file and the key):

    [evolution]
    population = 50          # mu, also the size of generation 0
    offspring = 50           # lambda, newborns per generation
    generations = 30         # generation 0 included
    max_modules = 20         # core included
    mode = "darwinian"       # or "lamarckian"
    crossover = 0.5          # optional: share of newborns made by crossover (then mutated)
    tournament = 2           # optional: tournament size of parent selection
    seed = 0                 # optional

    [learning]
    learner = "revde"        # bo, nipes, revde, random
    budget = 120             # trials per newborn; 0: no learning
    trial_seconds = 60.0

    # optional, as in lsevo.experiment.config: [learners.<learner>], [simulation], [controller]
    # neighbours, [engine] lane_growth and max_waste, and here also
    #   union = "group"       # every generation's newborns grouped anew by max_waste
    #                         # (lsevo.sim.union.group); or "grow": in one padded batch whose
    #                         # layout grows from the previous generation's (lsevo.sim.union.grown),
    #                         # so that a generation whose newborns fit reuses the compiled
    #                         # simulation (docs/evolution.md measures both)
    #   max_growth = 1.0      # "grow" starts afresh where a step of the grown layout would
    #                         # cost more than 1 + max_growth times the newborns' own union

Results directory: lsevo.store.generations (the manifest and one file per finished generation,
its commit record, written atomically once the generation is complete), in the
resumable-directory protocol of lsevo.store.directory (one writer, which holds the lock; a
damaged generation file is set aside on resume with those after it, and made again).
Every generation's randomness derives from the seed and its number alone, so a run resumed
after an interruption (which loses at most the generation in flight) equals an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import jax
import numpy as np

from lsevo import learners
from lsevo.evolution import genome
from lsevo.evolution.genome import Birth, Individual, Limits
from lsevo.evolution.learn import Learned, learn
from lsevo.experiment import config
from lsevo.experiment.config import ConfigError
from lsevo.experiment.runner import open_directory
from lsevo.robots.body import Module, parse
from lsevo.robots.body import format as notation
from lsevo.robots.traits import traits
from lsevo.runtime import checks, stall
from lsevo.sim import backend
from lsevo.sim.union import Layout, grown
from lsevo.store import directory, generations
from lsevo.store.files import json_value

Mode = Literal["darwinian", "lamarckian"]  # what a newborn learns from
UnionMode = Literal["group", "grow"]  # how a generation's newborns are batched
MODES: tuple[Mode, ...] = get_args(Mode)
UNIONS: tuple[UnionMode, ...] = get_args(UnionMode)
_NO_LEARNING = ("random", 1)  # budget 0: one trial of the starting controller


@dataclass(frozen=True)
class EvolveConfig:
    """An evolution experiment; see the module docstring for the meaning of each field."""

    population: int
    offspring: int
    generations: int
    max_modules: int
    mode: Mode
    learner: str
    budget: int
    shared: config.Shared  # [learners.*], [simulation], [controller], [engine] lanes, trial
    crossover: float = 0.5
    tournament: int = 2
    seed: int = 0
    union: UnionMode = "group"
    max_growth: float = 1.0

    @property
    def limits(self) -> Limits:
        return Limits(self.max_modules)

    def learning(self) -> tuple[str, int, dict[str, Any]]:
        """(learner, budget, settings) a newborn learns with: budget 0 is one random trial."""
        if self.budget == 0:
            return (*_NO_LEARNING, {})
        return self.learner, self.budget, self.shared.settings.get(self.learner, {})

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure back, as plain data (for the manifest and resume checks)."""
        sections = self.shared.to_dict()
        return {
            "evolution": {
                "population": self.population,
                "offspring": self.offspring,
                "generations": self.generations,
                "max_modules": self.max_modules,
                "mode": self.mode,
                "crossover": self.crossover,
                "tournament": self.tournament,
                "seed": self.seed,
            },
            "learning": {
                "learner": self.learner,
                "budget": self.budget,
                "trial_seconds": self.shared.trial_seconds,
            },
            **sections,
            "engine": sections["engine"] | {"union": self.union, "max_growth": self.max_growth},
        }


_EVOLUTION = {"population", "offspring", "generations", "max_modules", "mode"}
_EVOLUTION_OPTIONAL = {"crossover", "tournament", "seed"}
_LEARNING = {"learner", "budget", "trial_seconds"}
_ENGINE = ("lane_growth", "max_waste", "union", "max_growth")  # [engine] here: no checkpoints


def _section(data: dict, name: str, required: set[str], optional: set[str], where: str) -> dict:
    """A table with exactly the required keys and some of the optional ones."""
    table = data.get(name)
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: missing [{name}] section")
    checks.check_keys(where, name, table, required | optional)
    missing = sorted(required - set(table))
    if missing:
        raise ConfigError(f"{where}: [{name}] lacks {', '.join(missing)}")
    return table


@config.config_errors
def from_dict(data: dict[str, Any], where: str = "config") -> EvolveConfig:
    """Check a parsed TOML document and build the configuration; ConfigError names the key."""
    known = {"evolution", "learning", *config.SHARED}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown section(s) {unknown}{checks.misspelt(unknown, known)}")
    evo = _section(data, "evolution", _EVOLUTION, _EVOLUTION_OPTIONAL, where)
    learning = _section(data, "learning", _LEARNING, set(), where)
    if evo["mode"] not in MODES:
        raise ConfigError(f"{where}: evolution.mode must be one of {MODES}, got {evo['mode']!r}")
    if learning["learner"] not in learners.NAMES:
        raise ConfigError(
            f"{where}: learning.learner: unknown learner {learning['learner']!r}; "
            f"valid: {list(learners.NAMES)}"
        )
    budget = checks.integer(f"{where}: learning.budget", learning["budget"], 0)
    # The shared sections and the trial, checked with the learner and budget the newborns
    # use: budget 0 uses none of [learners.*], which is kept as written.
    learner, trials = (learning["learner"], budget) if budget else _NO_LEARNING
    sections = data if budget else {k: v for k, v in data.items() if k != "learners"}
    seconds = learning["trial_seconds"]
    shared = config.shared(
        sections, where, seconds, "learning.trial_seconds", [learner], trials, _ENGINE
    )
    if not budget:
        shared = dataclasses.replace(shared, settings=data.get("learners", {}))
    engine = data.get("engine", {})
    union = engine.get("union", "group")
    if union not in UNIONS:
        raise ConfigError(f"{where}: engine.union must be one of {UNIONS}, got {union!r}")
    return EvolveConfig(
        population=checks.integer(f"{where}: evolution.population", evo["population"], 1),
        offspring=checks.integer(f"{where}: evolution.offspring", evo["offspring"], 1),
        generations=checks.integer(f"{where}: evolution.generations", evo["generations"], 1),
        max_modules=checks.integer(f"{where}: evolution.max_modules", evo["max_modules"], 2),
        mode=evo["mode"],
        crossover=checks.number(f"{where}: evolution.crossover", evo.get("crossover", 0.5), 0, 1),
        tournament=checks.integer(f"{where}: evolution.tournament", evo.get("tournament", 2), 1),
        seed=checks.integer(f"{where}: evolution.seed", evo.get("seed", 0), 0),
        learner=learning["learner"],
        budget=budget,
        shared=shared,
        union=union,
        max_growth=checks.number(f"{where}: engine.max_growth", engine.get("max_growth", 1.0), 0),
    )


def load(path: str | Path) -> EvolveConfig:
    """Read and check an evolution TOML file."""
    return from_dict(config.read_toml(path), str(path))


# --- the run ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Summary:
    """What one call of `run` did."""

    generations: int  # finished generations in the directory
    total: int  # generations the config asks for
    ran: int  # generations this call ran
    wall_s: float

    @property
    def complete(self) -> bool:
        return self.generations >= self.total


def _births(
    cfg: EvolveConfig, generation: int, born: dict[int, Individual], alive: list[int]
) -> list[Birth]:
    """Generation 0's random bodies, or the newborns of the current population."""
    rng = np.random.default_rng([cfg.seed, generation])
    if generation == 0:
        return [
            Birth(genome.random_body(rng, cfg.limits), (), ("random",))
            for _ in range(cfg.population)
        ]
    return genome.reproduce(
        [born[i] for i in alive], cfg.offspring, rng, cfg.limits, cfg.crossover, cfg.tournament
    )


def _first_id(cfg: EvolveConfig, generation: int) -> int:
    return 0 if generation == 0 else cfg.population + (generation - 1) * cfg.offspring


def generation_key(cfg: EvolveConfig, generation: int) -> jax.Array:
    """The PRNG key of a generation's learning; newborn i learns with fold_in(it, id)."""
    return jax.random.fold_in(jax.random.key(cfg.seed), generation)


def _layout(cfg: EvolveConfig, records: list[dict[str, Any]], bodies: list[Module]):
    """The padded layout of a generation's learning (union "grow"), or None ("group")."""
    if cfg.union == "group":
        return None
    previous = records[-1].get("layout") if records else None  # checked by generations.verify
    if previous is not None:
        previous = Layout.from_data(previous)
    return grown(previous, bodies, cfg.shared.sim, cfg.max_growth)


def _generation(
    cfg: EvolveConfig,
    records: list[dict[str, Any]],
    born: dict[int, Individual],
    alive: list[int],
    learn_fn: Callable[..., list[Learned]],
) -> dict[str, Any]:
    """Make, learn and select the generation after `records`; its record."""
    started, cpu_started = time.perf_counter(), time.process_time()
    generation = len(records)
    births = _births(cfg, generation, born, alive)
    ids = [_first_id(cfg, generation) + k for k in range(len(births))]
    key = generation_key(cfg, generation)
    lamarckian = cfg.mode == "lamarckian"
    inherited = [
        (born[b.parents[0]].body, born[b.parents[0]].params) if lamarckian and b.parents else None
        for b in births
    ]
    learner, budget, settings = cfg.learning()
    layout = _layout(cfg, records, [b.body for b in births])
    learn_started = time.perf_counter()
    learned = learn_fn(
        [b.body for b in births],
        learner,
        key=jax.numpy.stack([jax.random.fold_in(key, i) for i in ids]),
        budget=budget,
        trial_seconds=cfg.shared.trial_seconds,
        inherited=inherited,
        settings=settings,
        simulation=cfg.shared.sim,
        neighbours=cfg.shared.neighbours,
        lane_growth=cfg.shared.lanes.lane_growth,
        max_waste=cfg.shared.lanes.max_waste,
        layout=layout,
    )
    learn_seconds = time.perf_counter() - learn_started
    newborns = [
        Individual(i, b.body, generation, b.parents, b.operators, r.best_fitness, r.best_params)
        for i, b, r in zip(ids, births, learned, strict=True)
    ]
    kept = genome.survivors([born[i] for i in alive], newborns, cfg.population)
    record = {
        "generation": generation,
        "seconds": time.perf_counter() - started,
        "learn_seconds": learn_seconds,
        "cpu_seconds": time.process_time() - cpu_started,
        "born": [born_record(n, r.curve) for n, r in zip(newborns, learned, strict=True)],
        "population": [individual.id for individual in kept],
    }
    return record if layout is None else record | {"layout": layout.to_data()}


def _line(cfg: EvolveConfig, record: dict[str, Any]) -> str:
    """A generation's progress line; generations are numbered from 0, as their files are."""
    fitness = np.array([np.nan if b["fitness"] is None else b["fitness"] for b in record["born"]])
    generation = record["generation"]
    return (
        f"generation {generation} ({generation + 1} of {cfg.generations}): "
        f"{len(fitness)} newborns, "
        f"best {np.nanmax(fitness, initial=-np.inf):.3f} mean {np.nanmean(fitness):.3f} cm/s, "
        f"{record['seconds']:.1f} s ({record['learn_seconds']:.1f} s learning)"
    )


def born_record(individual: Individual, curve: Sequence[float]) -> dict[str, Any]:
    """One learned newborn as its generation file stores it; `curve` is its learning curve."""
    return {
        "id": individual.id,
        "body": notation(individual.body),
        "parents": list(individual.parents),
        "operators": list(individual.operators),
        "traits": traits(individual.body),
        "fitness": json_value(individual.fitness),
        "params": individual.params.tolist(),
        "curve": [json_value(float(v)) for v in curve],
    }


def individual_of(record: dict[str, Any], generation: int) -> Individual:
    """A newborn's record (`born`) of generation `generation` as an Individual."""
    fitness = record["fitness"]
    return Individual(
        id=record["id"],
        body=parse(record["body"]),
        generation=generation,
        parents=tuple(record["parents"]),
        operators=tuple(record["operators"]),
        fitness=float("nan") if fitness is None else float(fitness),
        params=np.asarray(record["params"], np.float64),
    )


def history(records: list[dict[str, Any]]) -> tuple[dict[int, Individual], list[int]]:
    """Every individual ever born, by id, and the ids of the latest population."""
    every = {
        record["id"]: individual_of(record, generation["generation"])
        for generation in records
        for record in generation["born"]
    }
    return every, list(records[-1]["population"]) if records else []


def run(
    cfg: EvolveConfig,
    out: str | Path,
    max_minutes: float | None = None,
    learn_fn: Callable[..., list[Learned]] = learn,
    log: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True),
    until: int | None = None,
    stall_s: float | None = None,
) -> Summary:
    """Start or resume the evolution `cfg` in `out`, holding its lock (ExperimentError while
    another process holds it, lsevo.store.directory.locked).

    With `max_minutes`, stop after the generation at which the next one (expected to take as
    long as the last) would end past that wall time; every call runs at least one generation.
    With `until`, stop once the directory holds that many generations (a later call with a
    larger one, or none, goes on: the generations are those of one uninterrupted run).
    `learn_fn` stands in for lsevo.evolution.learn.learn (tests give a cheap one). `stall_s`:
    where the trials run on this process's CPU cores, end the process (exit status
    `lsevo.runtime.stall.EXIT_STALLED`) once it has used no CPU time for that many seconds, a
    generation that never ends (None: wait for ever).
    """
    out = Path(out)
    with directory.locked(out):  # one writer at a time, as `lsevo run`
        open_directory(cfg, out, generations.write_manifest)
        records = generations.resume(out)
        born, alive = history(records)
        started = time.perf_counter()
        expected = records[-1]["seconds"] if records else 0.0
        generation, ran = len(records), 0
        stop = cfg.generations if until is None else min(until, cfg.generations)
        here = backend.on_host_cpu(backend.resolved(cfg.shared.sim), cfg.shared.lanes)
        end = stall.ending(
            lambda idle: stall.said(
                f"{out}: generation {generation}", idle, f"from generation {generation}"
            )
        )
        with stall.watch(stall_s if here else None, end):
            while generation < stop:
                elapsed = time.perf_counter() - started
                if max_minutes is not None and ran and elapsed + expected > 60 * max_minutes:
                    break
                record = _generation(cfg, records, born, alive, learn_fn)
                generations.write(out, record)
                records.append(record)
                born.update((b["id"], individual_of(b, generation)) for b in record["born"])
                alive, expected = record["population"], record["seconds"]
                log(_line(cfg, record))
                generation, ran = generation + 1, ran + 1
    return Summary(generation, cfg.generations, ran, time.perf_counter() - started)
