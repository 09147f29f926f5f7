"""A run log that keeps nothing: ``log: {enabled: false}``.

For measuring what logging costs the loop (bench/loop_timing.py runs each rate with and
without it) and for dry runs. It has RunLog's surface and counts what it was given, so
the summary still says how many ticks there were; the summary's ``log_path`` is empty.
"""

from __future__ import annotations

from daemon.log.run_log import LogStats


class NullRunLog:
    __slots__ = ("ticks_pushed", "events_pushed", "ticks_dropped", "events_dropped")

    def __init__(self) -> None:
        self.ticks_pushed = self.events_pushed = 0
        self.ticks_dropped = self.events_dropped = 0

    def push_tick(self, values: tuple) -> bool:
        self.ticks_pushed += 1
        return True

    def push_event(self, t_ns: int, k: int, level: int, code: str, text: str) -> bool:
        self.events_pushed += 1
        return True

    def logger_ok(self) -> bool:
        return True

    def close(self, timeout_s: float = 10.0, final_metadata: dict | None = None) -> LogStats:
        return LogStats(path="", ticks_pushed=self.ticks_pushed, ticks_dropped=0,
                        events_pushed=self.events_pushed, events_dropped=0,
                        ticks_written=0, logger_failed=False, failure="")
