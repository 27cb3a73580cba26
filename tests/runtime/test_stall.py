"""The stall watch: an idle spell counted from hand-made samples, and the watch's thread on
a sleeping and on a working process."""

import time

import pytest

from lsevo.runtime import stall


def _spells(samples, interval=1.0, min_cpu=1.0):
    """The spell lengths `Idle.observe` gives for (wall, cpu) samples after one at (0, 0)."""
    idle = stall.Idle.start(interval, min_cpu, 0.0, 0.0)
    return [idle.observe(wall, cpu) for wall, cpu in samples]


def test_a_spell_grows_while_no_cpu_time_is_used():
    assert _spells([(1, 0), (2, 0.2), (3, 0.5)]) == [1, 2, 3]


def test_cpu_time_used_ends_the_spell_and_the_next_counts_from_there():
    # 1.2 CPU seconds by wall 2 end the spell; the next one counts from (2, 1.2)
    assert _spells([(1, 0.4), (2, 1.2), (3, 1.7), (4, 2.1)]) == [1, 0, 1, 2]
    # a little CPU time each sample, adding up to min_cpu, ends a spell too
    assert _spells([(1, 0.3), (2, 0.6), (3, 0.9), (4, 1.0)]) == [1, 2, 3, 0]


def test_a_late_sample_starts_again_as_after_sigstop():
    # three intervals and more between samples: the process was not running
    assert _spells([(1, 0), (2, 0), (30, 0), (31, 0)]) == [1, 2, 0, 1]
    assert _spells([(1, 0), (4, 0)]) == [1, 4]  # three intervals exactly: still on time


def _watched(seconds: float, block) -> list[float]:
    calls: list[float] = []
    with stall.watch(seconds, calls.append, interval=seconds / 10):
        block(3 * seconds)
    return calls


def _spin(for_s: float) -> None:
    end = time.monotonic() + for_s
    while time.monotonic() < end:
        pass


def test_the_watch_calls_once_for_a_sleeping_process_and_never_for_a_working_one():
    (spell,) = _watched(0.5, time.sleep)
    assert 0.5 <= spell < 1.0
    assert _watched(0.5, _spin) == []


def test_no_watch_for_none_and_a_clear_error_for_a_bad_timeout():
    with stall.watch(None, lambda spell: pytest.fail("watched")):
        time.sleep(0.05)
    bad = pytest.raises(ValueError, match="positive number of seconds, not -1")
    with bad, stall.watch(-1, print):
        pass
