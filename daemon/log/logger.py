"""The logger process: drains the rings into the MCAP file (DESIGN.md §6).

Started by :meth:`daemon.log.run_log.RunLog.start` as ``python -m daemon.log.logger``
with the ring's fd inherited and a JSON spec on stdin. It

- ignores SIGINT and SIGTERM (systemd signals the whole cgroup on stop; the loop
  decides when the run ends), and drops any real-time policy it inherited;
- polls the rings every ``poll_s`` (5 ms by default) and writes what it finds in
  batches; every ``flush_s`` it closes the open chunk and fsyncs (bounded loss);
- finishes — drains everything left, writes the summary and footer — when the loop
  sets the stop word or when the loop's process is gone (its parent pid changed), so
  a SIGKILLed loop still leaves a complete, indexed file;
- on a write error (disk full, …) publishes FAILED and a reason in the ring, cuts the
  file back to its last good flush and exits (status 1).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

from daemon.log.log_file import FdStream, LogFileWriter
from daemon.log.record import Level
from daemon.log.ring import LoggerState, RingReader, SharedRing

#: ticks per drain; bounds the memory of one batch (≈ 1.2 MB)
MAX_BATCH = 8192


@dataclass(frozen=True)
class LoggerSpec:
    """What the loop tells the logger (sent as JSON on stdin)."""

    ring_fd: int
    path: str
    metadata: dict[str, str]
    yaml_text: str
    yaml_name: str
    start_wall_ns: int
    period_ns: int
    flush_s: float
    parent_pid: int
    poll_s: float = 0.005

    def to_json(self) -> bytes:
        return json.dumps(self.__dict__).encode("utf-8")

    @classmethod
    def from_json(cls, raw: bytes) -> LoggerSpec:
        return cls(**json.loads(raw))


def describe_os_error(exc: OSError) -> str:
    """A short reason for the ring: disk full is named as such."""
    what = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"disk full: {what}"
    return f"write error: {what} (errno {exc.errno})"


class LoggerCore:
    """The drain/write/flush loop, independent of how the process was started."""

    def __init__(
        self,
        reader: RingReader,
        writer: LogFileWriter,
        *,
        flush_s: float,
        poll_s: float,
        parent_alive: Callable[[], bool],
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self._reader = reader
        self._writer = writer
        self._flush_s = flush_s
        self._poll_s = poll_s
        self._parent_alive = parent_alive
        self._clock = clock
        self._sleep = sleep
        self._drops_reported = 0

    def run(self) -> int:
        """Returns the process exit status: 0 finished, 1 failed (reason in the ring)."""
        try:
            next_flush = self._clock() + self._flush_s
            while True:
                # Read the end condition *before* draining: whatever the loop pushed
                # before it set stop (or died) is then visible to this drain.
                ended = self._end_reason()
                moved = self._drain_once()
                now = self._clock()
                if now >= next_flush:
                    self._flush()
                    next_flush = now + self._flush_s
                if ended:
                    while self._drain_once():
                        pass
                    self._finish(ended)
                    return 0
                if not moved:
                    self._sleep(self._poll_s)
        except OSError as exc:
            self._fail(describe_os_error(exc))
            return 1

    def _end_reason(self) -> str:
        if self._reader.stop_requested():
            return "stop requested"
        if not self._parent_alive():
            return "loop process gone"
        return ""

    def _drain_once(self) -> int:
        """Move what is in the rings into the writer; returns how many records."""
        events = self._reader.drain_events()
        for event in events:
            self._writer.add_event(*event)
        ticks = self._reader.drain_ticks(MAX_BATCH)
        self._writer.add_ticks(ticks)
        self._report()
        return len(ticks) + len(events)

    def _flush(self) -> None:
        self._note_drops()
        self._writer.flush()
        self._report()

    def _note_drops(self) -> None:
        """A warning event in the log when the loop dropped ticks since the last one."""
        dropped = self._reader.ticks_dropped()
        if dropped > self._drops_reported:
            t_s, k = self._writer.last_tick
            self._writer.add_event(
                round(t_s * 1e9), k, Level.WARNING, "log_ring_full",
                f"{dropped - self._drops_reported} tick records dropped (log ring full); "
                f"{dropped} in total",
            )
            self._drops_reported = dropped

    def _finish(self, ended: str) -> None:
        self._note_drops()
        w = self._writer
        summary = {
            "ticks_dropped": str(self._reader.ticks_dropped()),
            "events_dropped": str(self._reader.events_dropped()),
            "ended": ended,
        }
        w.finish(summary)
        self._report()
        self._reader.set_state(LoggerState.FINISHED)

    def _report(self) -> None:
        w = self._writer
        self._reader.report(
            ticks_written=w.ticks_written, ticks_flushed=w.ticks_flushed,
            events_written=w.events_written, events_flushed=w.events_flushed,
        )

    def _fail(self, reason: str) -> None:
        self._writer.salvage()
        self._report()
        self._reader.fail(reason)


def _drop_realtime() -> None:
    """The logger must never compete with the loop at real-time priority."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):  # pragma: no cover - not permitted / not Linux
        pass


def _fsync_dir(path: str) -> None:
    """Make the new file's directory entry durable too."""
    fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def serve(spec: LoggerSpec) -> int:
    """Open the file, publish RUNNING, run the core; every failure goes to the ring."""
    ring = SharedRing.attach(spec.ring_fd)
    reader = RingReader(ring)
    writer: LogFileWriter | None = None
    try:
        try:
            fd = os.open(spec.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            reader.fail(f"cannot create {spec.path}: {exc.strerror}")
            return 1
        writer = LogFileWriter(FdStream(fd), start_wall_ns=spec.start_wall_ns,
                               period_ns=spec.period_ns)
        try:
            writer.start(spec.metadata, spec.yaml_text, spec.yaml_name)
            _fsync_dir(spec.path)
        except OSError as exc:
            writer.salvage()
            reader.fail(f"cannot write {spec.path}: {describe_os_error(exc)}")
            return 1
        reader.set_state(LoggerState.RUNNING)
        parent = spec.parent_pid
        core = LoggerCore(reader, writer, flush_s=spec.flush_s, poll_s=spec.poll_s,
                          parent_alive=lambda: os.getppid() == parent)
        return core.run()
    except Exception as exc:  # a bug: keep the file readable and say so in the ring
        traceback.print_exc()
        if writer is not None:
            writer.salvage()
        reader.fail(f"logger error: {exc!r}")
        return 1
    finally:
        ring.close()


def main() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _drop_realtime()
    spec = LoggerSpec.from_json(sys.stdin.buffer.read())
    return serve(spec)


if __name__ == "__main__":
    sys.exit(main())
