"""The deadline grid: no drift, overrun detection, skipping (not bursting), counts."""

from __future__ import annotations

import numpy as np
import pytest

from daemon.loop.clock import FakeClock, MonotonicClock, SimClock
from daemon.loop.scheduler import DeadlineScheduler

T = 1_000_000  # 1 kHz


def test_grid_has_no_drift_over_many_ticks_with_jittery_wakeups_and_work() -> None:
    rng = np.random.default_rng(4)
    n = 100_000
    latency = rng.integers(0, T // 3, n)
    work = rng.integers(0, T // 2, n)  # latency + work < T: never an overrun
    clock = FakeClock(start_ns=12_345, wake_latency_ns=latency.tolist())
    sched = DeadlineScheduler(clock, T)
    sched.start()
    t0 = sched.t0_ns
    assert t0 == 12_345 + T
    for i in range(n):
        slot = sched.wait()
        assert slot.k == i
        assert slot.deadline_ns == t0 + i * T
        assert slot.wake_latency_ns == latency[i]
        clock.advance(int(work[i]))
        assert sched.end_tick() is False
    # the last tick woke exactly its own latency after t0 + (N-1)·T: no accumulated error
    assert slot.woke_ns - (t0 + (n - 1) * T) == latency[-1]
    assert sched.overruns == sched.skipped_ticks == sched.consecutive_overruns == 0


def test_a_relative_sleep_would_drift_by_the_sum_of_latencies() -> None:
    """Independent truth for the test above: the naive loop accumulates every delay."""
    rng = np.random.default_rng(4)
    latency = rng.integers(0, T // 3, 1000)
    clock = FakeClock(wake_latency_ns=latency.tolist())
    for _ in range(1000):
        clock.sleep_until_ns(clock.now_ns() + T)  # sleep(T)
    assert clock.now_ns() - 1000 * T == latency.sum()


def test_slow_tick_is_an_overrun_and_the_missed_ticks_are_skipped() -> None:
    clock = FakeClock()
    sched = DeadlineScheduler(clock, T)
    sched.start(t0_ns=0)
    for k in range(5):
        assert sched.wait().k == k
        assert sched.end_tick() is False
    slot = sched.wait()
    assert slot.k == 5 and slot.woke_ns == 5 * T
    clock.advance(3 * T + T // 2)  # ends at 8.5 T: ticks 6, 7, 8 are gone
    assert sched.end_tick() is True
    assert (sched.overruns, sched.consecutive_overruns) == (1, 1)
    slot = sched.wait()
    assert (slot.k, slot.skipped, slot.deadline_ns) == (9, 3, 9 * T)
    assert clock.sleeps[-1] == 9 * T  # it slept to the future deadline: no burst
    assert sched.skipped_ticks == 3
    assert sched.end_tick() is False
    assert sched.consecutive_overruns == 0
    assert sched.wait().skipped == 0


def test_ending_exactly_on_the_next_deadline_is_on_time() -> None:
    clock = FakeClock()
    sched = DeadlineScheduler(clock, T)
    sched.start(t0_ns=0)
    sched.wait()
    clock.advance(T)
    assert sched.end_tick() is False
    sched.wait()
    clock.advance(T + 1)
    assert sched.end_tick() is True


def test_consecutive_overruns_are_counted_and_reset() -> None:
    clock = FakeClock()
    sched = DeadlineScheduler(clock, T)
    sched.start(t0_ns=0)
    ks = []
    for _ in range(4):
        ks.append(sched.wait().k)
        clock.advance(T + T // 2)
        assert sched.end_tick() is True
    assert ks == [0, 2, 4, 6]  # each overrun skips one tick
    assert sched.consecutive_overruns == 4
    sched.wait()
    assert sched.end_tick() is False
    assert sched.consecutive_overruns == 0
    assert sched.max_consecutive_overruns_seen == 4
    assert (sched.overruns, sched.skipped_ticks) == (4, 4)


def _reference_ticks(work_ns: list[int], latency_ns: list[int], period: int) -> list[int]:
    """Which grid ticks run (and, last, the one that would run next), by scanning the
    deadlines one at a time. The rule in words: after a tick, the next runs on the
    following deadline unless the work ended after it, in which case on the first
    deadline after the end."""
    ran = []
    k, now = 0, 0
    for work, lat in zip(work_ns, latency_ns, strict=True):
        now = max(now, k * period) + lat
        ran.append(k)
        now += work
        nxt = k + 1
        if now > nxt * period:
            while nxt * period <= now:
                nxt += 1
        k = nxt
    return ran + [k]


def test_skipping_matches_a_scan_of_the_grid_for_random_work() -> None:
    rng = np.random.default_rng(7)
    n = 5000
    work = rng.choice([T // 10, T // 2, T - 1, T, T + 1, 2 * T, 5 * T + 3], n).tolist()
    latency = rng.integers(0, T // 5, n).tolist()
    clock = FakeClock(wake_latency_ns=latency)
    sched = DeadlineScheduler(clock, T)
    sched.start(t0_ns=0)
    ran, skipped_seen, overruns = [], 0, 0
    for w in work:
        slot = sched.wait()
        ran.append(slot.k)
        skipped_seen += slot.skipped
        clock.advance(w)
        overruns += sched.end_tick()
    expected = _reference_ticks(work, latency, T)
    assert ran == expected[:-1]
    gaps = np.diff(expected) - 1  # ticks skipped after each tick run
    assert sched.overruns == overruns == np.count_nonzero(gaps)
    # the skip after the last tick happens only at a next wait()
    assert sched.skipped_ticks == skipped_seen == gaps[:-1].sum()


def test_wait_without_end_tick_still_catches_the_overrun() -> None:
    clock = FakeClock()
    sched = DeadlineScheduler(clock, T)
    sched.start(t0_ns=0)
    sched.wait()
    clock.advance(2 * T + 1)
    slot = sched.wait()
    assert (slot.k, slot.skipped, sched.overruns) == (3, 2, 1)


def test_the_slot_is_reused() -> None:
    sched = DeadlineScheduler(SimClock(), T)
    sched.start()
    first = sched.wait()
    second = sched.wait()
    assert first is second and second.k == 1


def test_misuse_is_an_error() -> None:
    with pytest.raises(ValueError, match="period_ns"):
        DeadlineScheduler(SimClock(), 0)
    with pytest.raises(ValueError, match="period_ns"):
        DeadlineScheduler(SimClock(), 1e6)  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="start"):
        DeadlineScheduler(SimClock(), T).wait()


def test_on_the_real_clock_every_tick_wakes_on_or_after_its_grid_deadline() -> None:
    sched = DeadlineScheduler(MonotonicClock(spin_ns=50_000), 500_000)
    sched.start()
    prev_k = -1
    for _ in range(200):
        slot = sched.wait()
        assert slot.deadline_ns == sched.t0_ns + slot.k * 500_000
        assert slot.wake_latency_ns >= 0
        assert slot.k == prev_k + 1 + slot.skipped
        sched.end_tick()
        prev_k = slot.k
