"""The control process: arm, run the fixed-rate tick, stop safely (DESIGN.md §3, §6).

States: configured → armed → running → stopping → stopped, or → faulted.

Every path out — normal end, safety fault, driver error, SIGINT, SIGTERM, an exception
anywhere — writes the driver's safe output before it leaves (the ``finally`` of
:func:`run_experiment`, on top of whatever the tick already wrote) and records why.

Stop policies (``safety.stop_policy``):

- ``zero``: the safe output at once.
- ``hold``: the reference decelerates to rest from its current state (a quintic ramp at
  ``safety.hold_decel_m_s2``), the controller holds that position for ``safety.hold_s``,
  then the safe output. A vertical slider falls on ``zero``; ``hold`` lowers nothing but
  keeps it up for as long as asked.

Faults meaning the sensor or the chain cannot be trusted (``UNTRUSTED_FAULTS``) always
stop with zero. A second signal during a hold stops with zero at once.

The loop itself prints nothing and does no I/O but the driver's: events go into the log
ring; the logger process prints the terminal status line; structlog is used before and
after the loop only.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import structlog

from daemon import __version__
from daemon.chain import ControlChain
from daemon.config import Experiment
from daemon.control import HoldRamp, build_trajectory
from daemon.log import RunLog
from daemon.log.null_log import NullRunLog
from daemon.log.record import Level, TickFlag
from daemon.loop.clock import MonotonicClock, SimClock
from daemon.loop.columns import TickColumns
from daemon.loop.notify import SdNotify
from daemon.loop.realtime import GcPause, apply_realtime, restore_scheduling
from daemon.loop.safety import UNTRUSTED_FAULTS, SafetyMonitor
from daemon.loop.scheduler import DeadlineScheduler
from daemon.summary import (
    EXIT_COMPLETED,
    EXIT_DRIVER,
    EXIT_FAULT,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    RunFacts,
    summarize,
    timing_histograms,
)
from drivers.errors import DriverError

log = structlog.get_logger("sliderctl.run")

# run phases inside the loop
_RUNNING, _HOLDING, _ENDING = 0, 1, 2

#: overrun events logged one by one before they are only counted
MAX_OVERRUN_EVENTS = 1000


@dataclass
class RunResult:
    summary: dict
    exit_code: int


class _Stop:
    """Signal flags, set by the handlers between bytecodes (never inside C code)."""

    __slots__ = ("signum", "count")

    def __init__(self) -> None:
        self.signum = 0
        self.count = 0

    def handler(self, signum: int, _frame: object) -> None:
        self.signum = signum
        self.count += 1


def default_log_path(exp: Experiment) -> Path:
    """``log.dir/NAME-YYYYmmdd-HHMMSS-PID.mcap``; ``-2``, ``-3``... when runs of one
    process start within the same second (a log is never overwritten)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime())
    base = f"{exp.experiment.name}-{stamp}-{os.getpid()}"
    path = exp.log.dir / f"{base}.mcap"
    n = 1
    while path.exists():
        n += 1
        path = exp.log.dir / f"{base}-{n}.mcap"
    return path


def run_experiment(exp: Experiment, *, log_path: Path | None = None,
                   status: bool | None = None) -> RunResult:
    """Run one experiment to its end. Only the CLI turns the result into an exit."""
    log_path = Path(log_path) if log_path else default_log_path(exp)
    loop_cfg = exp.loop
    period_ns = loop_cfg.period_ns
    driver = exp.driver
    stop = _Stop()
    notify = SdNotify.from_env()
    facts = RunFacts(
        experiment=exp.experiment.name,
        controller=exp.controller_type,
        exit_reason="not started",
        exit_code=EXIT_DRIVER,
        log_path=str(log_path),
        period_s=period_ns * 1e-9,
        reference_period_s=None,
        duration_s=exp.experiment.duration_s,
        clock="monotonic" if loop_cfg.realtime else "simulated",
    )
    columns = TickColumns()
    if status is None:
        status = sys.stderr.isatty()

    start_wall_ns = time.time_ns()
    if not exp.log.enabled:
        runlog = NullRunLog()
        facts.log_path = ""
    else:
        runlog = _start_log(exp, log_path, start_wall_ns, status)
    old_handlers = {s: signal.signal(s, stop.handler) for s in (signal.SIGINT, signal.SIGTERM)}
    realtime_applied = False
    gc_pause = GcPause()
    try:
        try:
            driver.open()
            m0 = driver.read(0)
        except DriverError as exc:
            facts.exit_reason, facts.exit_code = f"driver_error: {exc}", EXIT_DRIVER
            facts.state = "faulted"
            _fault(facts, runlog, "driver_error", str(exc), 0, 0)
            return _finish(exp, facts, columns, runlog)

        trajectory = build_trajectory(exp.trajectory, m0.x_m)
        facts.reference_period_s = trajectory.period_s
        chain = ControlChain.from_configs(
            slider=exp.slider,
            estimator_cfg=exp.estimator,
            controller_cfg=exp.controller,
            compensator_cfg=exp.compensator,
            actuator_cfg=exp.actuator,
            rho_x=driver.rho_x(),
        )
        chain.reset(m0.x_m)
        safety = SafetyMonitor(exp.safety)
        safety.reset(m0.x_m)
        start_fault = safety.check_measurement(m0.x_m, 1)
        if start_fault is not None:
            facts.exit_reason, facts.exit_code = f"fault: {start_fault}", EXIT_FAULT
            facts.state = "faulted"
            _fault(facts, runlog, start_fault, "at arming: " + safety.text, 0, 0)
            return _finish(exp, facts, columns, runlog)

        # armed: the driver is open and safe, the chain starts from the measured position
        runlog.push_event(0, 0, Level.INFO, "armed",
                          f"armed at x = {m0.x_m:.6f} m; {driver.describe()}")
        log.info("armed", experiment=exp.experiment.name, x_m=m0.x_m, log=str(log_path))

        if loop_cfg.realtime:
            report = apply_realtime(loop_cfg.priority, loop_cfg.cpu, loop_cfg.lock_memory)
            realtime_applied = True
            facts.realtime = [
                {"name": s.name, "requested": s.requested, "ok": s.ok, "detail": s.detail}
                for s in report.steps
            ]
            for s in report.steps:
                if not s.ok:
                    log.warning("realtime step refused", step=s.name, requested=s.requested,
                                detail=s.detail)
                    runlog.push_event(0, 0, Level.WARNING, "realtime_refused",
                                      f"{s.name} ({s.requested}) refused: {s.detail}")
            if loop_cfg.require_realtime and not report.all_ok:
                refused = ", ".join(s.name for s in report.steps if not s.ok)
                facts.exit_reason = f"realtime_refused: {refused} (loop.require_realtime)"
                facts.exit_code, facts.state = EXIT_DRIVER, "faulted"
                return _finish(exp, facts, columns, runlog)
            clock = MonotonicClock(spin_ns=loop_cfg.spin_us * 1000)
        else:
            clock = SimClock()

        notify.ready()
        notify.status(f"running {exp.experiment.name}")
        with gc_pause:
            _tick_loop(exp, facts, driver, trajectory, chain, safety, runlog, columns,
                       clock, notify, stop)
        facts.gc_collections = gc_pause.collections
    except BaseException as exc:  # an exception anywhere: safe output first, then report
        facts.exit_reason = f"exception: {type(exc).__name__}: {exc}"
        facts.exit_code, facts.state = EXIT_FAULT, "faulted"
        _safe(driver)
        log.exception("run aborted by an exception")
        if not isinstance(exc, Exception):
            raise
    finally:
        _safe(driver)
        try:
            driver.close()
        except DriverError as exc:
            log.error("driver close failed", error=str(exc))
        if realtime_applied:
            restore_scheduling()
        for s, h in old_handlers.items():
            signal.signal(s, h)
        notify.stopping()
    return _finish(exp, facts, columns, runlog)


def _start_log(exp: Experiment, log_path: Path, start_wall_ns: int, status: bool) -> RunLog:
    """The logger process starts before anything real-time (it inherits the affinity)."""
    return RunLog.start(
        log_path,
        metadata=_metadata(exp, start_wall_ns),
        yaml_text=exp.yaml_text,
        yaml_name=exp.source,
        start_wall_ns=start_wall_ns,
        period_ns=exp.loop.period_ns,
        ring_ticks=exp.log.ring_ticks,
        flush_s=exp.log.flush_s,
        block_when_full=not exp.loop.realtime,
        status_interval_s=1.0 if status else 0.0,
        status_stream_tty=sys.stderr.isatty(),
    )


def _tick_loop(exp, facts, driver, trajectory, chain, safety, runlog, columns, clock,
               notify, stop) -> None:
    """The hot loop. Locals are cached; nothing here allocates beyond small floats and
    tuples, prints, or raises expected errors."""
    loop_cfg = exp.loop
    period_ns = loop_cfg.period_ns
    end_k = round(exp.experiment.duration_s * loop_cfg.rate_hz)
    policy_hold = exp.safety.stop_policy == "hold"
    hold_s = exp.safety.hold_s
    hold_decel = exp.safety.hold_decel_m_s2
    max_consecutive = loop_cfg.max_consecutive_overruns
    on_log_failure_stop = exp.log.on_failure == "stop"
    safe_volts = driver.safe_volts()
    perf = time.perf_counter_ns
    push_tick = runlog.push_tick
    logger_ok = runlog.logger_ok
    read, write = driver.read, driver.write
    step, applied = chain.step, chain.applied
    check_measurement, check_chain = safety.check_measurement, safety.check_chain
    append = columns.append
    maybe_watchdog = notify.maybe_watchdog
    status_every_k = max(1, round(loop_cfg.rate_hz))

    sched = DeadlineScheduler(clock, period_ns)
    sched.start()
    t0 = sched.t0_ns
    phase = _RUNNING
    ramp = None
    hold_end_k = 0
    zero_now = False     # write the safe output from this tick on, then end
    log_failed_seen = False
    overrun_events = 0
    signals_seen = 0
    k_prev = -1
    prev_sample_ns = 0
    facts.state = "running"

    while True:
        slot = sched.wait()
        k = slot.k
        c0 = perf()
        t_s = (slot.deadline_ns - t0) * 1e-9
        flags = TickFlag.SKIPPED_BEFORE if slot.skipped else 0
        # the measurement's own interval: the sensor is sampled when the tick wakes, so a
        # late wake is a longer interval for the estimator and the jump check (in
        # simulated time this is exactly the grid); replay recomputes it from the log
        # as k·T + wake_latency_ns
        sample_ns = slot.woke_ns - t0
        dt_ns = sample_ns - prev_sample_ns if k_prev >= 0 else period_ns
        fault = None
        stop_reason = None

        # -- stop requests: end of the experiment, signals, logger failure ---------------
        if phase == _RUNNING and k >= end_k:
            if not policy_hold:
                # the end of the grid: the safe output at the deadline, and no tick record
                # (a 10 s run at 1 kHz is 10 000 ticks)
                try:
                    write(safe_volts, slot.woke_ns - t0)
                except DriverError as exc:
                    _fault(facts, runlog, "driver_error", str(exc), t_s, k)
                    facts.exit_reason, facts.exit_code = f"driver_error: {exc}", EXIT_DRIVER
                    break
                facts.exit_reason, facts.exit_code = "completed", EXIT_COMPLETED
                runlog.push_event(t_s_ns(t_s), k, Level.INFO, "completed",
                                  "experiment completed; safe output written")
                break
            stop_reason = "completed"
        if stop.count != signals_seen:
            signals_seen = stop.count
            name = signal.Signals(stop.signum).name
            if phase == _HOLDING or not policy_hold or signals_seen > 1:
                zero_now = True
            facts.exit_reason = f"signal: {name}"
            facts.exit_code = EXIT_SIGINT if stop.signum == signal.SIGINT else EXIT_SIGTERM
            runlog.push_event(t_s_ns(t_s), k, Level.WARNING, "signal", f"{name} received")
            if phase == _RUNNING:
                stop_reason = stop_reason or "signal"
        if not logger_ok() and not log_failed_seen:
            log_failed_seen = True
            runlog.push_event(t_s_ns(t_s), k, Level.ERROR, "log_failure",
                              "the logger failed; records from here on are lost")
            if on_log_failure_stop:
                fault = "log_failure"
                safety.text = "the logger process failed (log.on_failure: stop)"

        # -- the tick ----------------------------------------------------------------------
        try:
            m = read(sample_ns)
        except DriverError as exc:
            _fault(facts, runlog, "driver_error", str(exc), t_s, k)
            facts.exit_reason, facts.exit_code = f"driver_error: {exc}", EXIT_DRIVER
            break
        x = m.x_m
        q = m.q_rad
        if k_prev < 0:
            # the chain starts from the first tick's own measurement, so replay --verify
            # can restart it from the log alone
            chain.reset(x)
        if fault is None:
            fault = check_measurement(x, dt_ns / period_ns)
        if phase == _RUNNING:
            r, dr, ddr = trajectory.sample(t_s)
            if trajectory.in_blend(t_s):
                flags |= TickFlag.BLEND
        else:
            r, dr, ddr = ramp.sample(t_s)
            flags |= TickFlag.STOPPING
        volts = step(x, q, r, dr, ddr, dt_ns * 1e-9)
        if fault is None:
            fault = check_chain(chain.x_hat, chain.dx_hat, chain.e, chain.u, chain.tau,
                                volts, chain.saturated)
        if chain.saturated:
            flags |= TickFlag.SATURATED
        if chain.floored:
            flags |= TickFlag.COMP_FLOOR

        if fault is not None:
            flags |= TickFlag.FAULT
            _fault(facts, runlog, fault, safety.text, t_s, k)
            if not facts.exit_reason.startswith("fault"):
                facts.exit_reason, facts.exit_code = f"fault: {fault}", EXIT_FAULT
            facts.state = "faulted"
            if fault in UNTRUSTED_FAULTS or not policy_hold or phase == _HOLDING:
                zero_now = True
            else:
                stop_reason = "fault"
        if stop_reason is not None and phase == _RUNNING:
            if stop_reason == "completed":
                facts.exit_reason, facts.exit_code = "completed", EXIT_COMPLETED
            if policy_hold and not zero_now:
                # from where the slider is (a fault may have left it behind its
                # reference), keeping the reference acceleration so the feed-forward
                # does not step
                ramp = HoldRamp(chain.x_hat, chain.dx_hat, ddr, t_s, hold_decel)
                hold_end_k = k + math.ceil((ramp.duration_s + hold_s) * loop_cfg.rate_hz)
                phase = _HOLDING
                if facts.state == "running":
                    facts.state = "stopping"
                runlog.push_event(t_s_ns(t_s), k, Level.INFO, "stopping",
                                  f"stop ({stop_reason}): hold ramp to rest, hold {hold_s:g} s")
            else:
                zero_now = True
        if phase == _HOLDING and k >= hold_end_k:
            zero_now = True

        if zero_now:
            volts = safe_volts
            flags |= TickFlag.SAFE_OUTPUT
        try:
            write(volts, slot.woke_ns - t0)
        except DriverError as exc:
            _fault(facts, runlog, "driver_error", str(exc), t_s, k)
            facts.exit_reason, facts.exit_code = f"driver_error: {exc}", EXIT_DRIVER
            break
        applied(volts, q)
        c1 = perf()
        if sched.end_tick():
            flags |= TickFlag.OVERRUN
            if overrun_events < MAX_OVERRUN_EVENTS:
                overrun_events += 1
                runlog.push_event(t_s_ns(t_s), k, Level.WARNING, "overrun",
                                  f"tick {k} ended {(clock.now_ns() - slot.deadline_ns) / 1e3:.1f}"
                                  f" µs after its deadline; next ticks skipped")
            if sched.consecutive_overruns > max_consecutive and not zero_now:
                zero_now = True
                text = (f"{sched.consecutive_overruns} consecutive overruns "
                        f"(loop.max_consecutive_overruns = {max_consecutive})")
                _fault(facts, runlog, "overruns", text, t_s, k)
                facts.exit_reason, facts.exit_code = "fault: overruns", EXIT_FAULT
                facts.state = "faulted"

        push_tick((t_s, k, r, dr, ddr, x, chain.x_hat, chain.dx_hat, chain.e, chain.de,
                   chain.u, chain.s, chain.tau, volts, m.counts, q, slot.wake_latency_ns,
                   c1 - c0, flags))
        append(t_s, k, chain.e, flags, slot.wake_latency_ns, c1 - c0)
        maybe_watchdog(c1)
        if k % status_every_k == 0 and notify.enabled:
            notify.status(f"t = {t_s:.1f} s, |e| = {abs(chain.e) * 1e3:.3f} mm, "
                          f"overruns {sched.overruns}")
        k_prev = k
        prev_sample_ns = sample_ns
        if zero_now:
            break

    if facts.state in ("running", "stopping"):
        facts.state = "stopped"
    if overrun_events >= MAX_OVERRUN_EVENTS and sched.overruns > overrun_events:
        runlog.push_event(t_s_ns(t_s), k, Level.WARNING, "overrun_events_suppressed",
                          f"{sched.overruns - overrun_events} further overruns not logged "
                          "one by one (see the flags of the tick records)")


def t_s_ns(t_s: float) -> int:
    return round(t_s * 1e9)


def _fault(facts: RunFacts, runlog: RunLog, code: str, text: str, t_s: float, k: int) -> None:
    facts.faults.append({"code": code, "text": text, "t": t_s, "k": k})
    runlog.push_event(t_s_ns(t_s), k, Level.ERROR, code, text)


def _safe(driver) -> None:
    """The safe output, whatever state the driver is in; never raises."""
    try:
        if driver.is_open:
            driver.write_safe()
    except Exception as exc:  # the last line of defence must not throw
        log.error("safe output failed", error=str(exc))


def _finish(exp: Experiment, facts: RunFacts, columns: TickColumns, runlog: RunLog) -> RunResult:
    cols = columns.arrays()
    if facts.state == "running":
        facts.state = "stopped"
    # The log's own losses are counted by the pushing side, so they are known before the
    # logger is told to finish; the summary record in the log then carries them too.
    facts.dropped_log_records = runlog.ticks_dropped
    facts.dropped_log_events = runlog.events_dropped
    summary = _summary(cols, facts)
    final = {"summary": _json(summary), "facts": _json(facts.to_dict()),
             "timing_histograms": _json(timing_histograms(cols["wake_latency_ns"],
                                                           cols["compute_ns"]))}
    stats = runlog.close(final_metadata=final)
    if stats.logger_failed or stats.ticks_dropped != facts.dropped_log_records:
        facts.dropped_log_records = stats.ticks_dropped
        facts.dropped_log_events = stats.events_dropped
        facts.log_failure = stats.failure
        summary = _summary(cols, facts)
    log.info("run ended", exit_reason=facts.exit_reason, exit_code=facts.exit_code,
             ticks=summary["ticks"], log=facts.log_path)
    return RunResult(summary=summary, exit_code=facts.exit_code)


def _summary(cols: dict, facts: RunFacts) -> dict:
    return summarize(cols["t"], cols["k"], cols["e"], cols["flags"], cols["wake_latency_ns"],
                     cols["compute_ns"], facts)


def _metadata(exp: Experiment, start_wall_ns: int) -> dict[str, str]:
    return {
        "experiment": exp.experiment.name,
        "config_file": exp.source,
        "resolved_config": exp.resolved_json(),
        "yaml": exp.yaml_text,
        "version": __version__,
        "host": socket.gethostname(),
        "driver": exp.driver.describe(),
        "start_wall_ns": str(start_wall_ns),
        "start_wall_iso": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(start_wall_ns / 1e9)),
        "period_ns": str(exp.loop.period_ns),
        "python": sys.version.split()[0],
        "gc_enabled_at_start": str(gc.isenabled()),
    }


def _json(value) -> str:
    import json

    return json.dumps(value, sort_keys=True, default=str)
