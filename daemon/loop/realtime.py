"""Real-time set-up of the loop process (DESIGN.md §6), from ``loop.priority``,
``loop.cpu`` and ``loop.lock_memory``.

Steps, in order, each tried independently and recorded, never raised:

1. ``timer_slack`` — ``prctl(PR_SET_TIMERSLACK, 1 ns)``: SCHED_OTHER wake-ups are
   otherwise deferred by up to 50 µs to batch timers (real-time tasks have none). Always
   allowed; it is what keeps a normal-user run close to its grid.
2. ``sched_fifo`` — ``SCHED_FIFO`` at ``priority`` (1..99): the loop pre-empts every
   normal task. Needs root, ``CAP_SYS_NICE`` or ``RLIMIT_RTPRIO`` ≥ priority
   (systemd ``LimitRTPRIO=``, PAM ``limits.d`` ``rtprio``).
3. ``affinity`` — pin to ``cpu``: no migrations, warm caches.
4. ``mlockall`` — ``MCL_CURRENT | MCL_FUTURE``: no page faults to disk in the loop.
   Needs ``CAP_IPC_LOCK`` or ``RLIMIT_MEMLOCK`` large enough (systemd's default is
   8 MiB; the unit sets ``LimitMEMLOCK=infinity``).
5. ``single_thread`` — a check, not a setting: the loop's process must run no other
   Python thread (the GIL's 5 ms switch interval would be jitter).

A refused step is said once, at start, by the caller (it gets a :class:`RealtimeReport`
with the errno text and a hint); ``loop.require_realtime: true`` turns a refusal into an
error (:meth:`RealtimeReport.require` raises :class:`RealtimeError`, a
:class:`~drivers.errors.DriverError`, so the CLI exits 4).

:class:`GcPause` is the garbage-collector half: ``gc.collect(); gc.freeze();
gc.disable()`` for the run, with a count of the collections that still happened.
"""

from __future__ import annotations

import ctypes
import errno
import gc
import os
import resource
import threading
import time
from dataclasses import dataclass
from typing import Self

from drivers.errors import DriverError

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29  # <linux/prctl.h>


class RealtimeError(DriverError):
    """A real-time step was refused and ``loop.require_realtime`` is set (exit 4)."""


@dataclass(frozen=True)
class RealtimeStep:
    name: str        # timer_slack | sched_fifo | affinity | mlockall | single_thread
    requested: str   # what was asked, for a human
    ok: bool
    detail: str      # what happened; on refusal the errno text and what would allow it


@dataclass(frozen=True)
class RealtimeReport:
    steps: tuple[RealtimeStep, ...]
    #: scheduling before apply_realtime, for restore_scheduling
    previous_policy: int = os.SCHED_OTHER
    previous_priority: int = 0
    previous_cpus: frozenset[int] = frozenset()

    @property
    def all_ok(self) -> bool:
        return all(step.ok for step in self.steps)

    @property
    def refused(self) -> tuple[RealtimeStep, ...]:
        return tuple(step for step in self.steps if not step.ok)

    def refusal_text(self) -> str:
        """Every refused step, named, with what happened."""
        return "; ".join(f"{s.name} ({s.requested}): {s.detail}" for s in self.refused)

    def require(self) -> None:
        """Raise :class:`RealtimeError` naming every refused step (``require_realtime``)."""
        if self.refused:
            raise RealtimeError("real-time set-up refused (loop.require_realtime is true): "
                                + self.refusal_text())


_libc = ctypes.CDLL(None, use_errno=True)
_last_report: RealtimeReport | None = None


def _errno_text(exc_errno: int) -> str:
    name = errno.errorcode.get(exc_errno, str(exc_errno))
    return f"{name}: {os.strerror(exc_errno)}"


def _rlimit_text(limit: int) -> str:
    return "unlimited" if limit == resource.RLIM_INFINITY else str(limit)


def _set_timer_slack(slack_ns: int) -> RealtimeStep:
    requested = f"timer slack {slack_ns} ns"
    if _libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) != 0:
        return RealtimeStep("timer_slack", requested, False, _errno_text(ctypes.get_errno()))
    return RealtimeStep("timer_slack", requested, True, "set")


def _set_fifo(priority: int) -> RealtimeStep:
    requested = f"SCHED_FIFO priority {priority}"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        if exc.errno == errno.EPERM:
            soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
            hint = (
                f"RLIMIT_RTPRIO is {_rlimit_text(soft)}: run as root, give CAP_SYS_NICE, or "
                f"raise rtprio to >= {priority} (systemd LimitRTPRIO=, limits.d); a cgroup "
                "with no real-time runtime refuses too (docs/realtime.md)"
            )
        else:
            hint = f"priority range here {os.sched_get_priority_min(os.SCHED_FIFO)}.." \
                   f"{os.sched_get_priority_max(os.SCHED_FIFO)}"
        return RealtimeStep("sched_fifo", requested, False,
                            f"{_errno_text(exc.errno or 0)}; {hint}")
    policy = "SCHED_FIFO" if os.sched_getscheduler(0) == os.SCHED_FIFO else "not SCHED_FIFO?"
    return RealtimeStep("sched_fifo", requested, True,
                        f"{policy}, priority {os.sched_getparam(0).sched_priority}")


def _set_affinity(cpu: int) -> RealtimeStep:
    requested = f"CPU {cpu}"
    allowed = sorted(os.sched_getaffinity(0))
    try:
        os.sched_setaffinity(0, {cpu})
    except (OSError, ValueError) as exc:
        code = getattr(exc, "errno", None) or errno.EINVAL
        return RealtimeStep("affinity", requested, False,
                            f"{_errno_text(code)}; CPUs allowed here: {allowed}")
    return RealtimeStep("affinity", requested, True, f"pinned (was {allowed})")


def _lock_memory() -> RealtimeStep:
    requested = "mlockall(MCL_CURRENT | MCL_FUTURE)"
    if _libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        code = ctypes.get_errno()
        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        return RealtimeStep(
            "mlockall", requested, False,
            f"{_errno_text(code)}; RLIMIT_MEMLOCK is {_rlimit_text(soft)} bytes: set "
            "LimitMEMLOCK=infinity (systemd) or memlock unlimited (limits.d), or CAP_IPC_LOCK",
        )
    return RealtimeStep("mlockall", requested, True, "locked")


def _single_thread() -> RealtimeStep:
    others = [t.name for t in threading.enumerate() if t is not threading.current_thread()]
    requested = "no other Python thread in the loop's process"
    if others:
        return RealtimeStep("single_thread", requested, False,
                            f"{len(others)} other thread(s) running: {', '.join(others)}")
    return RealtimeStep("single_thread", requested, True, "1 thread")


def apply_realtime(
    priority: int | None,
    cpu: int | None,
    lock_memory: bool,
    *,
    timer_slack_ns: int | None = 1,
) -> RealtimeReport:
    """Apply what is asked (``None``/``False`` = leave alone) and report every step.

    OS refusals are recorded in the report, never raised. Arguments out of range are
    programming errors (the config layer checks them) and raise ``ValueError``.
    Call it from the loop's thread, after start-up (imports, driver open, the logger
    process started) so that none of that runs at real-time priority.
    """
    global _last_report
    if priority is not None and not 1 <= priority <= 99:
        raise ValueError(f"apply_realtime: priority must be 1..99, got {priority}")
    if cpu is not None and cpu < 0:
        raise ValueError(f"apply_realtime: cpu must be >= 0, got {cpu}")
    previous_policy = os.sched_getscheduler(0)
    previous_priority = os.sched_getparam(0).sched_priority
    previous_cpus = frozenset(os.sched_getaffinity(0))
    steps = []
    if timer_slack_ns is not None:
        steps.append(_set_timer_slack(timer_slack_ns))
    if priority is not None:
        steps.append(_set_fifo(priority))
    if cpu is not None:
        steps.append(_set_affinity(cpu))
    if lock_memory:
        steps.append(_lock_memory())
    steps.append(_single_thread())
    _last_report = RealtimeReport(tuple(steps), previous_policy, previous_priority,
                                  previous_cpus)
    return _last_report


def restore_scheduling(report: RealtimeReport | None = None) -> None:
    """Back to the scheduling before :func:`apply_realtime` (default: its last call;
    with none, SCHED_OTHER): the logger hand-off and exit I/O must not run at FIFO.

    Memory stays locked (harmless until exit). Never raises.
    """
    report = report or _last_report
    policy = report.previous_policy if report else os.SCHED_OTHER
    priority = report.previous_priority if report else 0
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except OSError:
        pass  # dropping priority is always allowed; anything else is not worth a crash
    if report and report.previous_cpus:
        try:
            os.sched_setaffinity(0, report.previous_cpus)
        except OSError:
            pass


class GcPause:
    """``with GcPause() as pause:`` — no cyclic garbage collection during the run.

    Enter: ``gc.collect()`` (start clean), ``gc.freeze()`` (the start-up objects are never
    scanned again), ``gc.disable()``. Exit: ``gc.enable()`` if it was enabled before and
    ``gc.unfreeze()``. A loop that creates no reference cycles leaks nothing meanwhile.

    ``collections`` counts the collections that still happened inside (an explicit
    ``gc.collect()`` somewhere), ``collected_s`` their total duration; both are measured
    by a ``gc.callbacks`` hook, which costs nothing unless a collection runs.
    """

    def __init__(self) -> None:
        self.collections = 0
        self.collected_s = 0.0
        self._start_ns = 0
        self._was_enabled = True

    def _callback(self, phase: str, info: dict) -> None:
        # runs only when a collection does: that tick is an outlier already
        if phase == "start":
            self._start_ns = time.monotonic_ns()
        else:
            self.collections += 1
            self.collected_s += (time.monotonic_ns() - self._start_ns) * 1e-9

    def __enter__(self) -> Self:
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        gc.callbacks.append(self._callback)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._callback in gc.callbacks:
            gc.callbacks.remove(self._callback)
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
