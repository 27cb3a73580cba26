"""A watch over a process that has stopped working: no CPU time used for a long while.

A computation that never finishes (on XLA:CPU a tick can wait for good with every thread
asleep: docs/performance.md) cannot be interrupted from inside the process, and nothing
outside it notices: the run just halts. Where a process does its work on its own CPU cores,
a process that uses (almost) no CPU time for minutes is stuck, however slow the machine or
busy its other jobs. `watch` runs a thread that samples the process's CPU time (all its
threads) and calls `on_stall` once such a stall lasts `seconds`; the caller decides what to
do then (`ending`: `lsevo run` and `lsevo evolve` end the process with `EXIT_STALLED`, to be
resumed from their last checkpoint).

Time in which the process could not run is nobody's stall: a sample that comes late (the
process was stopped by SIGSTOP, the machine suspended) starts the count again.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import NoReturn

EXIT_STALLED = 75  # EX_TEMPFAIL: nothing is wrong with the command; run it again
MIN_CPU_S = 1.0  # a stall uses less CPU time than this in all (or a tenth of a short one)
LATE = 3.0  # a sample this many intervals after the last one: the process was not running


@dataclass
class Idle:
    """How long a process has gone without CPU time, from samples of (wall, cpu) seconds
    taken about every `interval` seconds (a pure state machine: `observe` one sample)."""

    interval: float
    min_cpu: float  # CPU seconds that end an idle spell
    since_wall: float  # the start of the idle spell
    since_cpu: float  # the CPU time at its start
    last_wall: float  # the last sample

    @classmethod
    def start(cls, interval: float, min_cpu: float, wall: float, cpu: float) -> Idle:
        return cls(interval, min_cpu, wall, cpu, wall)

    def observe(self, wall: float, cpu: float) -> float:
        """Take a sample; the wall seconds the idle spell has lasted so far (0 once the
        process has worked, or after a gap in the samples)."""
        late = wall - self.last_wall > LATE * self.interval
        self.last_wall = wall
        if late or cpu - self.since_cpu >= self.min_cpu:
            self.since_wall, self.since_cpu = wall, cpu
            return 0.0
        return wall - self.since_wall


@contextlib.contextmanager
def watch(
    seconds: float | None,
    on_stall: Callable[[float], None],
    interval: float | None = None,
) -> Iterator[None]:
    """While the block runs, call `on_stall(idle seconds)` (from the watch's thread, once) if
    the process uses less than `MIN_CPU_S` (at most a tenth of `seconds`) of CPU time in
    `seconds` of wall time; `None`: no watch. Samples every `interval` seconds (default a
    tenth of `seconds`, at most 30) of the monotonic clock and the process's CPU time."""
    if seconds is None:
        yield
        return
    if not seconds > 0:
        raise ValueError(f"a stall timeout must be a positive number of seconds, not {seconds!r}")
    every = min(seconds / 10, 30.0) if interval is None else interval
    wall, cpu = time.monotonic, time.process_time
    done = threading.Event()

    def sample() -> None:
        idle = Idle.start(every, min(MIN_CPU_S, seconds / 10), wall(), cpu())
        while not done.wait(every):
            spell = idle.observe(wall(), cpu())
            if spell >= seconds:
                on_stall(spell)
                return

    thread = threading.Thread(target=sample, name="lsevo-stall-watch", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def said(what: str, idle: float, resume: str) -> str:
    """The line a stalled `what` ("DIR: tick 3") ends with, and where a rerun resumes."""
    return (
        f"{what} stalled: the process used no CPU time for {idle:.0f} s (a computation that "
        f"never ends, docs/performance.md); stopped with exit status {EXIT_STALLED}: rerun the "
        f"same command to resume {resume}"
    )


def ending(line: Callable[[float], str]) -> Callable[[float], NoReturn]:
    """An `on_stall` that ends the process: every thread's Python stack on stderr (for a
    report), then `line(idle seconds)`, then exit status `EXIT_STALLED`. For a process whose
    files are consistent at every instant, so that a rerun resumes."""

    def end(idle: float) -> NoReturn:
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        print(f"\n{line(idle)}", file=sys.stderr, flush=True)
        os._exit(EXIT_STALLED)

    return end
