"""Clocks: absolute-deadline sleeping, the spin tail, EINTR, simulated time."""

from __future__ import annotations

import errno
import signal
import time

import pytest

from daemon.loop.clock import FakeClock, MonotonicClock, SimClock


class _RecordingNanosleep:
    """Stands in for libc's clock_nanosleep: records every (clock, flags, timespec)."""

    def __init__(self, results: list[int] | None = None) -> None:
        self.calls: list[tuple[int, int, int]] = []
        self.results = list(results or [])

    def __call__(self, clock_id, flags, ts_ptr, remain) -> int:
        ts = ts_ptr.contents
        self.calls.append((clock_id, flags, ts.tv_sec * 1_000_000_000 + ts.tv_nsec))
        return self.results.pop(0) if self.results else 0


def test_now_is_clock_monotonic() -> None:
    clock = MonotonicClock()
    before = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
    now = clock.now_ns()
    after = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
    assert before <= now <= after


def test_asks_the_kernel_for_an_absolute_monotonic_deadline() -> None:
    clock = MonotonicClock()
    fake = _RecordingNanosleep()
    clock._nanosleep = fake  # returns at once: no real sleep happens
    deadline = clock.now_ns() + 3_600 * 10**9
    clock.sleep_until_ns(deadline)
    assert fake.calls == [(time.CLOCK_MONOTONIC, 1, deadline)]  # TIMER_ABSTIME = 1


def test_spin_tail_sleeps_to_deadline_minus_spin_then_busy_waits() -> None:
    spin_ns = 3_000_000
    clock = MonotonicClock(spin_ns=spin_ns)
    fake = _RecordingNanosleep()
    clock._nanosleep = fake  # returns at once: the whole wait is then the spin
    deadline = time.monotonic_ns() + 5_000_000
    clock.sleep_until_ns(deadline)
    assert time.monotonic_ns() >= deadline
    assert fake.calls == [(time.CLOCK_MONOTONIC, 1, deadline - spin_ns)]


@pytest.mark.parametrize("spin_ns", [0, 200_000])
def test_real_sleeps_never_return_before_their_deadline(spin_ns: int) -> None:
    clock = MonotonicClock(spin_ns=spin_ns)
    t0 = clock.now_ns() + 1_000_000
    for k in range(50):
        deadline = t0 + k * 500_000
        clock.sleep_until_ns(deadline)
        assert clock.now_ns() >= deadline


@pytest.mark.parametrize("spin_ns", [0, 100_000])
def test_a_past_deadline_returns_without_a_syscall(spin_ns: int) -> None:
    clock = MonotonicClock(spin_ns=spin_ns)
    fake = _RecordingNanosleep()
    clock._nanosleep = fake
    past = clock.now_ns() - 10_000_000
    clock.sleep_until_ns(past)
    assert clock.now_ns() >= past
    assert fake.calls == []


def test_eintr_resumes_to_the_same_absolute_deadline() -> None:
    clock = MonotonicClock()
    fake = _RecordingNanosleep(results=[errno.EINTR, errno.EINTR, 0])
    clock._nanosleep = fake
    deadline = clock.now_ns() + 3_600 * 10**9
    clock.sleep_until_ns(deadline)
    assert [c[2] for c in fake.calls] == [deadline] * 3
    assert clock.interruptions == 2


def test_other_errors_raise() -> None:
    clock = MonotonicClock()
    clock._nanosleep = _RecordingNanosleep(results=[errno.EINVAL])
    with pytest.raises(OSError, match="clock_nanosleep"):
        clock.sleep_until_ns(clock.now_ns() + 10**9)


def test_bad_spin_is_rejected() -> None:
    with pytest.raises(ValueError, match="spin_ns"):
        MonotonicClock(spin_ns=-1)


@pytest.fixture
def alarm():
    """SIGALRM via setitimer, restored afterwards."""
    old = signal.getsignal(signal.SIGALRM)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, old)


def test_signal_during_a_long_sleep_runs_the_handler_and_the_sleep_ends_at_its_deadline(
    alarm,
) -> None:
    """The runner's case: a flag-setting handler runs mid-sleep; the sleep still ends on
    its deadline (never early), so the tick stays on the grid and sees the flag."""
    handled_ns: list[int] = []
    signal.signal(signal.SIGALRM, lambda *_: handled_ns.append(time.monotonic_ns()))
    clock = MonotonicClock()
    deadline = clock.now_ns() + 400_000_000
    signal.setitimer(signal.ITIMER_REAL, 0.05)
    clock.sleep_until_ns(deadline)
    returned_ns = clock.now_ns()
    assert len(handled_ns) == 1
    assert handled_ns[0] < deadline  # it ran during the sleep, not after it
    assert returned_ns >= deadline
    assert clock.interruptions == 1


def test_a_raising_handler_ends_the_sleep_early_with_its_exception(alarm) -> None:
    class Stop(Exception):
        pass

    def handler(*_):
        raise Stop

    signal.signal(signal.SIGALRM, handler)
    clock = MonotonicClock(spin_ns=1_000_000)
    deadline = clock.now_ns() + 5_000_000_000
    signal.setitimer(signal.ITIMER_REAL, 0.05)
    with pytest.raises(Stop):
        clock.sleep_until_ns(deadline)
    assert clock.now_ns() < deadline


def test_sim_clock_jumps_to_the_deadline_and_never_goes_back() -> None:
    clock = SimClock(start_ns=1_000)
    clock.sleep_until_ns(5_000)
    assert clock.now_ns() == 5_000
    clock.sleep_until_ns(4_000)
    assert clock.now_ns() == 5_000
    clock.advance(250)
    assert clock.now_ns() == 5_250
    with pytest.raises(ValueError):
        clock.advance(-1)


def test_fake_clock_scripts_wake_latency_and_records_sleeps() -> None:
    clock = FakeClock(start_ns=0, wake_latency_ns=[7, 11])
    clock.sleep_until_ns(100)
    assert clock.now_ns() == 107
    clock.advance(200)            # work past the next deadline
    clock.sleep_until_ns(200)     # late: wakes latency after *now*, like a kernel
    assert clock.now_ns() == 318
    clock.sleep_until_ns(400)     # script exhausted: no latency
    assert clock.now_ns() == 400
    assert clock.sleeps == [100, 200, 400]
    constant = FakeClock(wake_latency_ns=5)
    for deadline in (10, 20, 30):
        constant.sleep_until_ns(deadline)
        assert constant.now_ns() == deadline + 5
