"""Tests of lsevo.plots: real PNG files from synthetic results, colours, labels."""

import numpy as np
import pandas as pd
import pytest

from lsevo import measures, plots, robots
from lsevo.landscape import robot_traits

LEARNERS = ("bo", "nipes", "revde")


def synthetic_results(
    learners=LEARNERS, names=None, repetitions=5, budget=40, seed=0
) -> pd.DataFrame:
    """A plausible results table: each run's trials climb towards a robot-and-learner speed."""
    rng = np.random.default_rng(seed)
    names = names or robots.names()
    steps = np.arange(budget)
    frames = []
    for learner in learners:
        for robot in names:
            speed = rng.uniform(2.0, 8.0)
            for repetition in range(repetitions):
                climb = speed * (1 - np.exp(-steps / rng.uniform(5, 15)))
                fitness = climb * rng.uniform(0.3, 1.0, budget)
                unstable = rng.random(budget) < 0.02
                frames.append(
                    pd.DataFrame(
                        {
                            "learner": learner,
                            "robot": robot,
                            "repetition": repetition,
                            "evaluation": steps,
                            "fitness": np.where(unstable, np.nan, fitness),
                            "unstable": unstable,
                            "params": [[0.5, 0.5]] * budget,
                        }
                    )
                )
    return pd.concat(frames, ignore_index=True)
