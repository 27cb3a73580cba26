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
needs neither (keys, types, robots), so that a typo is reported at once. A [simulation] value must
have the type of its SimConfig default (a number for a float, a list of numbers for a tuple),
be finite, and positive where `POSITIVE` says so.

The sections [learners.*], [simulation], [controller] and the lane settings of [engine] are
shared with the evolution config (lsevo.evolution.loop) and the RL one (experiments/rl.py):
`shared` parses them, builds the SimConfig and counts the trial's control periods, once.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lsevo.robots import suite
from lsevo.robots.body import BodyError
from lsevo.sim.config import DEFAULT_RULE, RULES, Lanes, Rule, SimConfig


class ConfigError(ValueError):
    """A malformed or impossible experiment configuration."""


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
    """What to run: learners x robots x repetitions, each a run of `budget` trials."""

    learners: tuple[str, ...]
    robots: tuple[str, ...]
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


def sim_config(simulation: dict[str, Any]) -> SimConfig:
    """SimConfig from a [simulation] table (TOML arrays become tuples)."""
    return SimConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in simulation.items()})


POSITIVE = frozenset(
    {"timestep", "control_period", "iterations", "ls_iterations", "corners", "unroll", "kp"}
    | {"corner_radius", "joint_range", "torque_limit", "speed_limit"}
)


def _number(value: Any) -> bool:
    """An int or a float, not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def _simulation_value(where: str, key: str, value: Any) -> None:
    """ConfigError unless `value` fits SimConfig field `key` (module docstring)."""
    default = getattr(SimConfig(), key)
    if isinstance(default, bool | str):
        meaning = "true or false" if isinstance(default, bool) else "a string"
        fits, numbers = isinstance(value, type(default)), []
    elif isinstance(default, tuple):
        meaning = f"a list of {len(default)} numbers"
        fits = isinstance(value, list) and len(value) == len(default)
        numbers = list(value) if fits else []
        fits = fits and all(map(_number, numbers))
    else:
        meaning = "an integer" if isinstance(default, int) else "a number"
        fits = _number(value) and (isinstance(value, int) or isinstance(default, float))
        numbers = [value]
    if fits and numbers:
        meaning += ", finite" + (" and > 0" if key in POSITIVE else "")
        fits = all(math.isfinite(v) and (v > 0 or key not in POSITIVE) for v in numbers)
    if not fits:
        raise ConfigError(f"{where}: simulation.{key} must be {meaning}, got {value!r}")


def misspelt(unknown: Iterable[str], valid: Iterable[str]) -> str:
    """What each unknown name most likely misspells, for a message: " ('budjet': did you mean
    'budget'?)", or "" where none is close."""
    valid = sorted(valid)
    hints = [
        f"{name!r}: did you mean {close[0]!r}?"
        for name in sorted(unknown)
        if (close := difflib.get_close_matches(name, valid, n=1))
    ]
    return f" ({'; '.join(hints)})" if hints else ""


def check_keys(where: str, section: str, table: dict[str, Any], valid: Iterable[str]) -> None:
    """ConfigError naming the keys of [section] outside `valid`, and what they misspell."""
    valid = set(valid)
    unknown = sorted(set(table) - valid)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) in [{section}]: {unknown}{misspelt(unknown, valid)}; "
            f"valid: {sorted(valid)}"
        )


def check_simulation(where: str, table: Any) -> dict[str, Any]:
    """A [simulation] table, its keys and value types checked; ConfigError naming the key."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [simulation] must be a table, got {table!r}")
    check_keys(where, "simulation", table, _SIM_FIELDS)
    for key, value in table.items():
        _simulation_value(where, key, value)
    try:
        sim_config(table)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where}: [simulation]: {e}") from None
    return table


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
_SIM_FIELDS = {f.name for f in dataclasses.fields(SimConfig)}
_REQUIRED = ("learners", "robots", "repetitions", "budget", "trial_seconds")


def _positive_int(where: str, value: Any) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ConfigError(f"{where} must be a positive integer, got {value!r}")
    return value


def _names(where: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where} must be a non-empty list of strings, got {value!r}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{where} lists a name twice: {value!r}")
    return tuple(value)


def _robots(where: str, value: Any) -> tuple[str, ...]:
    names = tuple(suite.names()) if value == "suite" else _names(where, value)
    for name in names:
        try:
            suite.resolve(name)
        except BodyError as e:
            raise ConfigError(f"{where}: {e.line()}") from e
        except (LookupError, OSError, ValueError) as e:
            raise ConfigError(f"{where}: {e.args[0] if e.args else e}") from e
    return names


def _learner_names(where: str, value: Any) -> tuple[str, ...]:
    """A list of learner names, each one of lsevo.learners.NAMES."""
    from lsevo import learners  # JAX: only once the cheaper checks have passed

    names = _names(where, value)
    for name in names:
        if name not in learners.NAMES:
            raise ConfigError(
                f"{where}: unknown learner {name!r}{misspelt([name], learners.NAMES)}; "
                f"valid: {list(learners.NAMES)}"
            )
    return names


def _seconds(where: str, seconds: Any) -> float:
    """A trial length: a positive, finite number."""
    if not _number(seconds) or not (math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"{where} must be a positive, finite number, got {seconds!r}")
    return float(seconds)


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
        _positive_int(f"{where}: engine.threads", threads)
    growth = _positive_int(f"{where}: engine.lane_growth", engine.get("lane_growth", 2))
    if growth < 2:
        raise ConfigError(f"{where}: engine.lane_growth must be at least 2")
    max_waste = engine.get("max_waste", 2.0)
    max_waste = float("inf") if max_waste == "inf" else max_waste  # JSON has no infinity
    if not isinstance(max_waste, int | float) or isinstance(max_waste, bool) or not max_waste >= 0:
        raise ConfigError(f"{where}: engine.max_waste must be a number >= 0 or inf (one batch)")
    return Lanes(growth, float(max_waste), threads, address)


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
    trial_seconds = _seconds(f"{where}: {seconds_key}", trial_seconds)
    settings = data.get("learners", {})
    for name, values in settings.items():
        if name not in names or not isinstance(values, dict):
            raise ConfigError(
                f"{where}: [learners.{name}] is not a table of a learner the runs use {list(names)}"
            )
    simulation = check_simulation(where, data.get("simulation", {}))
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
    sim = sim_config(simulation)
    try:
        periods = num_periods(trial_seconds, sim)
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from e
    for name in names:
        try:
            learners.make(name, 2, budget, **settings.get(name, {}))
        except (ValueError, TypeError) as e:
            raise ConfigError(f"{where}: [learners.{name}] / budget: {e}") from e
    return Shared(
        trial_seconds,
        periods,
        sim,
        simulation,
        settings,
        controller.get("neighbours", DEFAULT_RULE),
        lanes,
    )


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
    robots = _robots(f"{where}: experiment.robots", exp["robots"])
    preset = exp.get("preset", "")
    if not isinstance(preset, str):
        raise ConfigError(f"{where}: experiment.preset must be a string, got {preset!r}")
    seed = exp.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"{where}: experiment.seed must be a non-negative integer")
    budget = _positive_int(f"{where}: experiment.budget", exp["budget"])
    repetitions = _positive_int(f"{where}: experiment.repetitions", exp["repetitions"])
    names = _learner_names(f"{where}: experiment.learners", exp["learners"])
    sections = shared(data, where, exp["trial_seconds"], "experiment.trial_seconds", names, budget)
    engine = data.get("engine", {})
    return ExperimentConfig(
        learners=names,
        robots=robots,
        repetitions=repetitions,
        budget=budget,
        shared=sections,
        seed=seed,
        checkpoint_every=_positive_int(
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
