"""The engine layer: a `Plan` of learning runs and the `Engine` that advances them together.

Below the entry points that build plans (the TOML experiment, `lsevo.learn`, the evolution
loop) and above the simulators and learners it drives: `plan.py` the typed plan and the run
keys, `engine.py` the batched tick.
"""

from lsevo.engine.engine import Engine, Evaluations, PhaseClock
from lsevo.engine.plan import Plan, Robot, Run, RunId, run_key, typed_key

__all__ = [
    "Engine",
    "Evaluations",
    "PhaseClock",
    "Plan",
    "Robot",
    "Run",
    "RunId",
    "run_key",
    "typed_key",
]
