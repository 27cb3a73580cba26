"""Experiment configuration: a TOML file read into frozen dataclasses, checked up front.

    [experiment]                      # required
    preset = "paper"                  # optional: a name the report prints
    learners = ["bo", "nipes", "revde"]
    robots = "suite"                  # or a list of suite names / compact-notation bodies
    repetitions = 30
    budget = 300
    trial_seconds = 60.0
    seed = 0

    [learners.nipes]                  # optional: overrides of a learner's settings
    fitness_scale = 0.01              # (lsevo.learners.nipes.NIPESConfig): thresholds in m/s

    [simulation]                      # optional: overrides of lsevo.sim.config.SimConfig
    timestep = 0.005
    impl = "auto"                     # simulator: "c" (MuJoCo C), "jax" (MJX), "warp" (MJX on
                                      # MuJoCo Warp); "auto": C on a CPU, MJX-JAX on a GPU

    [controller]                      # optional
    neighbours = "within2"            # or "exactly2" (the authors' code)

    [engine]                          # optional
    checkpoint_every = 1              # ticks between checkpoints (1: lose at most one tick)
    lane_growth = 2                   # lane counts are 8 * lane_growth^k: larger, fewer compiles
    max_waste = 2.0                   # padding a batch may waste (lsevo.sim.union.group); inf or
                                      # "inf": every robot in one padded batch
    threads = 8                       # MuJoCo C (impl "c"): threads stepping trials; default
                                      # one per core. Not part of the experiment: a resumed
                                      # run may use another count, the results are the same
    cluster = "tcp://host:8786"       # MuJoCo C: the trials over a Dask cluster's workers
                                      # (lsevo.sim.cluster; a scheduler file, or local:N for N
                                      # processes here); not part of the experiment either

Every mistake is a ConfigError that names the file and the key (an unknown key with the valid
one it most likely misspells), found before JAX or a simulator is imported where the check
needs neither (keys, types, robots), so that a typo is reported at once. The checks are the
shared ones (lsevo.runtime.checks), [simulation] is SimConfig's own (`SimConfig.from_dict`,
which `lsevo.learn` calls too); `config_errors` raises their CheckError as a ConfigError.
The robots are resolved to their bodies once, here: the config holds both.

The sections [learners.*], [simulation], [controller] and the lane settings of [engine] are
shared with the evolution config (lsevo.evolution.loop) and the RL one (experiments/rl.py):
`shared` parses them, builds the SimConfig and counts the trial's control periods, once.
"""

from __future__ import annotations

import functools
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

from lsevo.robots import suite
from lsevo.robots.body import BodyError, Module
from lsevo.runtime import checks
from lsevo.runtime.checks import CheckError, check_keys, misspelt
from lsevo.sim.config import DEFAULT_RULE, RULES, Lanes, Rule, SimConfig

if TYPE_CHECKING:  # the learners import JAX, which reading a config does not need
    from lsevo.learners.base import Config


class ConfigError(CheckError):
    """A malformed or impossible experiment configuration: the TOML layer's CheckError."""


P, T = ParamSpec("P"), TypeVar("T")


def config_errors(parse: Callable[P, T]) -> Callable[P, T]:
    """`parse` with the CheckError of a check below it (lsevo.runtime.checks, SimConfig's)
    raised as a ConfigError of the same message: every mistake in a config is a ConfigError."""

    @functools.wraps(parse)
    def checked(*args: P.args, **kwargs: P.kwargs) -> T:
        try:
            return parse(*args, **kwargs)
        except ConfigError:
            raise
        except CheckError as e:
            raise ConfigError(str(e)) from None

    return checked


@dataclass(frozen=True)
class Shared:
    """What every config's learning runs share, parsed once (`shared`): the trial, the physics
    ([simulation]: as written, and as the SimConfig it makes), the learners' settings
    ([learners.*]), the CPG's neighbour rule ([controller]) and the lanes ([engine])."""

    trial_seconds: float
    periods: int  # control periods of a trial of trial_seconds
    sim: SimConfig
    simulation: dict[str, Any] = field(default_factory=dict)  # the [simulation] table as written
    settings: dict[str, dict[str, Any]] = field(default_factory=dict)  # [learners.<name>]
    learners: dict[str, Config] = field(default_factory=dict)  # checked (learners.configure)
    neighbours: Rule = DEFAULT_RULE
    lanes: Lanes = Lanes()

    def to_dict(self) -> dict[str, Any]:
        """The shared sections back, as plain data ([engine]: its lane settings alone)."""
        return {
            "learners": self.settings,
            "simulation": self.simulation,
            "controller": {"neighbours": self.neighbours},
            "engine": {
                "lane_growth": self.lanes.lane_growth,
                "max_waste": waste_to_data(self.lanes.max_waste),
            },
        }


@dataclass(frozen=True)
class ExperimentConfig:
    """What to run: learners x robots x repetitions, each a run of `budget` trials; the robots
    by name (as written) and as the bodies they resolved to, once, when the file was read."""

    learners: tuple[str, ...]
    robots: tuple[str, ...]
    bodies: tuple[Module, ...]  # robots[i]'s body
    repetitions: int
    budget: int
    shared: Shared
    seed: int = 0
    checkpoint_every: int = 1
    preset: str = ""  # the protocol preset's name ([experiment] preset), "" for none

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure back, as plain data (for the manifest and resume checks)."""
        sections = self.shared.to_dict()
        return {
            "experiment": {
                "learners": list(self.learners),
                "robots": list(self.robots),
                "repetitions": self.repetitions,
                "budget": self.budget,
                "trial_seconds": self.shared.trial_seconds,
                "seed": self.seed,
            }
            | ({"preset": self.preset} if self.preset else {}),
            **sections,
            "engine": {"checkpoint_every": self.checkpoint_every, **sections["engine"]},
        }


@config_errors
def check_simulation(where: str, table: Any) -> dict[str, Any]:
    """A [simulation] table as written, checked by `SimConfig.from_dict`; ConfigError naming
    the key."""
    SimConfig.from_dict(table, where)
    return table


@config_errors
def simulation_changes(text: str) -> dict[str, Any]:
    """Overrides of SimConfig written as the fields of a TOML inline table, as on a command
    line (`integrator = "Euler", timestep = 0.0025`); ConfigError naming the text."""
    try:
        changes = tomllib.loads(f"simulation = {{{text}}}")["simulation"]
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"simulation setting {text!r}: {e}") from None
    return check_simulation(f"simulation setting {text!r}", changes)


def setting_label(changes: dict[str, Any]) -> str:
    """`simulation_changes` written back for tables: "integrator = RK4", or "default"."""
    return ", ".join(f"{k} = {v}" for k, v in changes.items()) or "default"


def waste_to_data(max_waste: float) -> float | str:
    """engine.max_waste as plain data for JSON manifests, which have no infinity: "inf"."""
    return "inf" if max_waste == float("inf") else max_waste


SHARED = ("learners", "simulation", "controller", "engine")  # the sections `shared` parses
LANES = ("lane_growth", "max_waste", "threads", "cluster")  # the [engine] keys it parses
_REQUIRED = ("learners", "robots", "repetitions", "budget", "trial_seconds")


def _body(where: str, name: str) -> Module:
    """The body a robot name stands for (lsevo.robots.suite.resolve); ConfigError naming it."""
    try:
        return suite.resolve(name)[1]
    except BodyError as e:
        raise ConfigError(f"{where}: {e.line()}") from e
    except (LookupError, OSError, ValueError) as e:
        raise ConfigError(f"{where}: {e.args[0] if e.args else e}") from e


def _robots(where: str, value: Any) -> tuple[tuple[str, ...], tuple[Module, ...]]:
    """The robots' names ("suite": the bundled suite's) and their bodies, resolved once."""
    names = tuple(suite.names()) if value == "suite" else checks.names(where, value)
    return names, tuple(_body(where, name) for name in names)


def _learner_names(where: str, value: Any) -> tuple[str, ...]:
    """A list of learner names, each one of lsevo.learners.NAMES."""
    from lsevo import learners  # JAX: only once the cheaper checks have passed

    names = checks.names(where, value)
    for name in names:
        if name not in learners.NAMES:
            raise ConfigError(
                f"{where}: unknown learner {name!r}{misspelt([name], learners.NAMES)}; "
                f"valid: {list(learners.NAMES)}"
            )
    return names


def _tables(data: dict[str, Any], where: str, names: Sequence[str]) -> None:
    """ConfigError unless each of the sections `names` present in `data` is a table."""
    for section in names:
        if section in data and not isinstance(data[section], dict):
            raise ConfigError(f"{where}: [{section}] must be a table, got {data[section]!r}")


def _listed(keys: Sequence[str]) -> str:
    """Names as a sentence: "a, b and c"."""
    return f"{', '.join(keys[:-1])} and {keys[-1]}" if len(keys) > 1 else keys[0]


def _lanes(where: str, engine: dict[str, Any]) -> Lanes:
    """The lane settings of an [engine] table."""
    address = engine.get("cluster")
    if address is not None and (not isinstance(address, str) or not address):
        raise ConfigError(
            f"{where}: engine.cluster must be a Dask scheduler address, a scheduler file or "
            f"local:N, got {address!r}"
        )
    threads = engine.get("threads")
    if threads is not None:
        checks.positive_integer(f"{where}: engine.threads", threads)
    growth = checks.positive_integer(f"{where}: engine.lane_growth", engine.get("lane_growth", 2))
    if growth < 2:
        raise ConfigError(f"{where}: engine.lane_growth must be at least 2")
    max_waste = engine.get("max_waste", 2.0)
    max_waste = float("inf") if max_waste == "inf" else max_waste  # JSON has no infinity
    if not checks.is_number(max_waste) or not max_waste >= 0:
        raise ConfigError(f"{where}: engine.max_waste must be a number >= 0 or inf (one batch)")
    return Lanes(growth, float(max_waste), threads, address)


@config_errors
def shared(
    data: dict[str, Any],
    where: str,
    trial_seconds: Any,
    seconds_key: str,
    names: Sequence[str] = (),
    budget: int = 0,
    engine: Sequence[str] = ("checkpoint_every", *LANES),
) -> Shared:
    """The shared sections of a parsed TOML document, checked: ConfigError names the key.

    Args:
        data: the document; its [learners.*], [simulation], [controller] and [engine].
        where: the file, for messages.
        trial_seconds: the trial length in seconds.
        seconds_key: its key, for messages ("experiment.trial_seconds").
        names: the learners the runs use; [learners.<name>] may configure only these.
        budget: trials per run, which each learner's settings must allow.
        engine: the keys [engine] may hold, in the order its message lists them: the caller's
            own (such as checkpoint_every) and those of LANES that it takes.

    Returns:
        The sections parsed, the SimConfig built and the trial's periods counted once.
    """
    _tables(data, where, SHARED)
    trial_seconds = checks.positive_finite(f"{where}: {seconds_key}", trial_seconds)
    settings = data.get("learners", {})
    for name, values in settings.items():
        if name not in names or not isinstance(values, dict):
            raise ConfigError(
                f"{where}: [learners.{name}] is not a table of a learner the runs use {list(names)}"
            )
    simulation = data.get("simulation", {})
    sim = SimConfig.from_dict(simulation, where)
    table = data.get("engine", {})
    unknown = set(table) - set(engine)
    if unknown:
        hint = misspelt(unknown, engine)
        raise ConfigError(f"{where}: [engine] takes only {_listed(engine)}{hint}")
    lanes = _lanes(where, table)
    # The learners' and the trial's code (JAX, MuJoCo): only once the tables are read.
    from lsevo import learners
    from lsevo.sim.trial import num_periods

    controller = data.get("controller", {})
    if set(controller) - {"neighbours"} or controller.get("neighbours", DEFAULT_RULE) not in RULES:
        raise ConfigError(f"{where}: [controller] takes only neighbours = one of {RULES}")
    try:
        periods = num_periods(trial_seconds, sim)
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from e
    configs = {}
    for name in names:
        try:
            configs[name] = learners.configure(name, budget, **settings.get(name, {}))
        except (ValueError, TypeError) as e:
            raise ConfigError(f"{where}: [learners.{name}] / budget: {e}") from e
    return Shared(
        trial_seconds=trial_seconds,
        periods=periods,
        sim=sim,
        simulation=simulation,
        settings=settings,
        learners=configs,
        neighbours=controller.get("neighbours", DEFAULT_RULE),
        lanes=lanes,
    )


@config_errors
def from_dict(data: dict[str, Any], where: str = "config") -> ExperimentConfig:
    """Check a parsed TOML document and build the configuration; ConfigError names the key."""
    known = {"experiment", *SHARED}
    unknown = set(data) - known
    if unknown:
        raise ConfigError(
            f"{where}: unknown section(s) {sorted(unknown)}{misspelt(unknown, known)}; "
            f"valid: {sorted(known)}"
        )
    if "experiment" not in data:
        raise ConfigError(f"{where}: missing [experiment] section")
    _tables(data, where, ("experiment",))
    exp = data["experiment"]
    check_keys(where, "experiment", exp, {*_REQUIRED, "seed", "preset"})
    missing = [k for k in _REQUIRED if k not in exp]
    if missing:
        raise ConfigError(f"{where}: [experiment] lacks {', '.join(missing)}")
    robots, bodies = _robots(f"{where}: experiment.robots", exp["robots"])
    preset = exp.get("preset", "")
    if not isinstance(preset, str):
        raise ConfigError(f"{where}: experiment.preset must be a string, got {preset!r}")
    seed = exp.get("seed", 0)
    if not checks.is_integer(seed) or seed < 0:
        raise ConfigError(f"{where}: experiment.seed must be a non-negative integer")
    budget = checks.positive_integer(f"{where}: experiment.budget", exp["budget"])
    repetitions = checks.positive_integer(f"{where}: experiment.repetitions", exp["repetitions"])
    names = _learner_names(f"{where}: experiment.learners", exp["learners"])
    sections = shared(data, where, exp["trial_seconds"], "experiment.trial_seconds", names, budget)
    engine = data.get("engine", {})
    return ExperimentConfig(
        learners=names,
        robots=robots,
        bodies=bodies,
        repetitions=repetitions,
        budget=budget,
        shared=sections,
        seed=seed,
        checkpoint_every=checks.positive_integer(
            f"{where}: engine.checkpoint_every", engine.get("checkpoint_every", 1)
        ),
        preset=preset,
    )


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's contents; ConfigError if it cannot be read or is not TOML."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"cannot read {path}: {e.strerror or e}") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from e
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from e


def load(path: str | Path, experiment: dict[str, Any] | None = None) -> ExperimentConfig:
    """Read and check an experiment TOML file; `experiment` overrides keys of its
    [experiment] section (a chunk of a protocol: some robots, fewer repetitions)."""
    data = read_toml(path)
    if experiment:
        if not isinstance(data.get("experiment", {}), dict):
            raise ConfigError(f"{path}: [experiment] is not a table")
        data["experiment"] = {**data.get("experiment", {}), **experiment}
    return from_dict(data, str(path))
