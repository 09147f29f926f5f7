"""``sliderctl compare LOG LOG...``: one table, one row per log.

Each row is taken from the log's replay summary (:func:`~daemon.replay.report.
replay_summary`), so its numbers are the ones ``sliderctl run`` printed for that run:

    log, experiment, controller, rms_error_m, max_abs_error_m, ise_total, overruns,
    saturated_ticks, ticks, log_complete

The text table shows errors in mm; ``--json`` prints ``{"logs": [row, ...], "errors":
[{"log", "error", "exit_code"}, ...]}`` with SI values (NaN → null).
"""

from __future__ import annotations

import math
from pathlib import Path

from daemon.replay.report import replay_summary
from daemon.replay.source import ReplayError, open_log

ROW_KEYS = ("log", "experiment", "controller", "rms_error_m", "max_abs_error_m",
            "ise_total", "overruns", "saturated_ticks", "ticks", "log_complete")


def compare_row(path: str | Path) -> dict:
    """The table row of one log (raises :class:`ReplayError` on bad input)."""
    log = open_log(path)
    s = replay_summary(log)
    return {
        "log": str(path),
        "experiment": s["experiment"],
        "controller": s["controller"],
        "rms_error_m": s["rms_error_m"],
        "max_abs_error_m": s["max_abs_error_m"],
        "ise_total": s["ise_total"],
        "overruns": s["overruns"],
        "saturated_ticks": s["saturated_ticks"],
        "ticks": s["ticks"],
        "log_complete": s["log_complete"],
    }


def compare_logs(paths: list[str]) -> tuple[list[dict], list[dict]]:
    """Rows of the readable logs, and one error entry per unreadable one."""
    rows: list[dict] = []
    errors: list[dict] = []
    for path in paths:
        try:
            rows.append(compare_row(path))
        except ReplayError as exc:
            errors.append({"log": str(path), "error": str(exc), "exit_code": exc.exit_code})
    return rows, errors


def format_table(rows: list[dict]) -> str:
    """A fixed-width text table (errors in mm)."""
    header = ("log", "experiment", "controller", "RMS [mm]", "max|e| [mm]", "ISE total",
              "overruns", "saturated")
    body = []
    for r in rows:
        name = Path(r["log"]).name + ("" if r["log_complete"] else " (truncated)")
        body.append((name, str(r["experiment"]), str(r["controller"]),
                     _num(r["rms_error_m"], 1e3), _num(r["max_abs_error_m"], 1e3),
                     _num(r["ise_total"], 1.0), str(r["overruns"]),
                     str(r["saturated_ticks"])))
    widths = [max(len(h), *(len(row[i]) for row in body)) if body else len(h)
              for i, h in enumerate(header)]
    numeric = {3, 4, 5, 6, 7}

    def fmt(cells) -> str:
        return "  ".join(c.rjust(w) if i in numeric else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    lines = [fmt(header), fmt(tuple("-" * w for w in widths))]
    lines.extend(fmt(row) for row in body)
    return "\n".join(lines)


def _num(v: float, scale: float) -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return f"{v * scale:.4g}"
