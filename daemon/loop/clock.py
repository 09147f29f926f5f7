"""Clocks for the loop: the one place that reads time or sleeps (DESIGN.md §3, §9).

Time is integer nanoseconds of ``CLOCK_MONOTONIC`` (``time.monotonic_ns`` reads the same
clock on Linux). Sleeping is always to an *absolute* deadline: the scheduler computes
``t_k = t_0 + k·T`` and asks to be woken at ``t_k``; a relative ``sleep(T)`` would add
each tick's wake-up delay and work to the grid and drift (+67 µs a tick measured here).

Three clocks share the :class:`Clock` protocol:

- :class:`MonotonicClock` — the real one: ctypes
  ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, …)`` to ``deadline − spin_ns``, then a
  busy-wait on ``monotonic_ns`` to the deadline. The spin tail trades CPU for wake latency
  (≈0.2 µs instead of ≈10 µs p50 under SCHED_FIFO); keep it short, because RT throttling
  (``sched_rt_runtime_us`` = 950 000) stops a FIFO task that never sleeps for 50 ms a
  second.
- :class:`SimClock` — simulated time: sleeping jumps ``now`` to the deadline, so a
  simulated run goes as fast as the CPU allows and is exactly repeatable.
- :class:`FakeClock` — a :class:`SimClock` for tests, with scripted wake-up latencies and
  a record of every sleep.

Signals (SIGINT/SIGTERM) and :meth:`MonotonicClock.sleep_until_ns`: CPython's C-level
handler only sets a flag, and ``clock_nanosleep`` returns ``EINTR`` (it is never
restarted, whatever ``SA_RESTART`` says). The sleep then runs the pending Python handlers
at once (``PyErr_CheckSignals``) and **resumes sleeping to the same absolute deadline**:
it never returns before its deadline. A handler that only sets a flag (the runner's) has
therefore run before the sleep returns, and the runner sees the flag at the top of that
very tick — at most one period after the signal. A handler that raises (the default
SIGINT handler raises KeyboardInterrupt) propagates out of the sleep immediately.
"""

from __future__ import annotations

import ctypes
import errno
import os
import time
from collections.abc import Iterable, Iterator
from itertools import repeat
from typing import Protocol

_CLOCK_MONOTONIC = time.CLOCK_MONOTONIC
_TIMER_ABSTIME = 1  # <linux/time.h>
_NS_PER_S = 1_000_000_000


class Clock(Protocol):
    """What the scheduler needs: read the time, sleep to an absolute deadline."""

    def now_ns(self) -> int:
        """``CLOCK_MONOTONIC`` in ns (or the simulated equivalent)."""
        ...

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Return at or after ``deadline_ns``; return at once if it has passed."""
        ...


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _load_clock_nanosleep():  # -> ctypes function pointer
    libc = ctypes.CDLL(None, use_errno=False)  # the process's own libc symbols
    fn = libc.clock_nanosleep
    # int clock_nanosleep(clockid_t, int flags, const struct timespec *req, struct timespec *rem)
    # It returns the error number itself (it does not set errno).
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    return fn


def _load_check_signals():  # -> ctypes function pointer
    # A PyDLL call keeps the GIL and raises whatever exception a handler raised.
    fn = ctypes.pythonapi.PyErr_CheckSignals
    fn.argtypes = []
    fn.restype = ctypes.c_int
    return fn


class MonotonicClock:
    """The real clock: absolute-deadline sleep on ``CLOCK_MONOTONIC``, then a spin tail.

    ``spin_ns`` = 0 sleeps all the way to the deadline. Otherwise the kernel wakes the
    loop at ``deadline − spin_ns`` and the rest is a busy-wait, which removes the
    scheduler's wake-up latency as long as the kernel wake-up is less late than
    ``spin_ns``. A kernel wake-up later than the deadline itself shows up as latency.

    Allocation: one ``timespec`` is allocated here and reused for every sleep.
    """

    __slots__ = ("spin_ns", "_ts", "_ts_ptr", "_nanosleep", "_check_signals", "interruptions")

    def __init__(self, spin_ns: int = 0) -> None:
        if isinstance(spin_ns, bool) or not isinstance(spin_ns, int) or spin_ns < 0:
            raise ValueError(f"MonotonicClock: spin_ns must be an int >= 0, got {spin_ns!r}")
        self.spin_ns = spin_ns
        self._ts = _Timespec(0, 0)
        self._ts_ptr = ctypes.pointer(self._ts)  # built once: byref() would allocate per call
        self._nanosleep = _load_clock_nanosleep()
        self._check_signals = _load_check_signals()
        #: sleeps interrupted by a signal (EINTR), each resumed to its deadline
        self.interruptions = 0

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Sleep until ``deadline_ns`` (``CLOCK_MONOTONIC`` ns); never returns early.

        EINTR: the pending Python signal handlers run here, then the sleep resumes to the
        same absolute deadline (see the module docstring). An exception raised by a
        handler propagates.
        """
        wake_ns = deadline_ns - self.spin_ns
        now = time.monotonic_ns
        # A deadline already passed skips the syscall: the kernel would still arm a timer
        # and reschedule (≈20 µs on a VM, measured here): a fifth of a 10 kHz period.
        if wake_ns > now():
            ts = self._ts
            ts.tv_sec = wake_ns // _NS_PER_S
            ts.tv_nsec = wake_ns % _NS_PER_S
            nanosleep = self._nanosleep
            ptr = self._ts_ptr
            while True:
                rc = nanosleep(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ptr, None)
                if rc == 0:
                    break
                if rc != errno.EINTR:
                    # EINVAL/EFAULT: a bad deadline, i.e. a programming error, not a state
                    raise OSError(rc, f"clock_nanosleep: {os.strerror(rc)}")
                self.interruptions += 1
                self._check_signals()  # run the Python handlers now (may raise)
        if self.spin_ns:
            while now() < deadline_ns:
                pass


class SimClock:
    """Simulated time: ``sleep_until_ns`` jumps ``now`` to the deadline.

    ``now`` never goes backwards: sleeping to a deadline that has passed changes
    nothing. :meth:`advance` adds simulated work.
    """

    __slots__ = ("_now_ns",)

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = int(start_ns)

    def now_ns(self) -> int:
        return self._now_ns

    def sleep_until_ns(self, deadline_ns: int) -> None:
        if deadline_ns > self._now_ns:
            self._now_ns = deadline_ns

    def advance(self, ns: int) -> None:
        """Let ``ns`` of simulated time pass (a tick's work, a stall)."""
        if ns < 0:
            raise ValueError(f"SimClock.advance: ns must be >= 0, got {ns}")
        self._now_ns += ns


class FakeClock(SimClock):
    """A :class:`SimClock` for tests: each sleep wakes ``latency`` ns after its target.

    ``wake_latency_ns`` is consumed one value per sleep (an int repeats for ever; an
    iterable ends in zeros once exhausted). The wake-up latency is added to the later of
    the deadline and ``now`` — like a real kernel, which is late even when asked to wake
    in the past. Every requested deadline is kept in :attr:`sleeps`.
    """

    __slots__ = ("_latencies", "sleeps")

    def __init__(self, start_ns: int = 0, wake_latency_ns: int | Iterable[int] = 0) -> None:
        super().__init__(start_ns)
        self._latencies: Iterator[int] = (
            repeat(wake_latency_ns) if isinstance(wake_latency_ns, int) else iter(wake_latency_ns)
        )
        self.sleeps: list[int] = []

    def sleep_until_ns(self, deadline_ns: int) -> None:
        self.sleeps.append(deadline_ns)
        latency_ns = next(self._latencies, 0)
        if latency_ns < 0:
            raise ValueError(f"FakeClock: wake latency must be >= 0, got {latency_ns}")
        self._now_ns = max(self._now_ns, deadline_ns) + latency_ns
