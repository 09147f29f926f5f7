"""Timing statistics of the loop: percentiles and log-spaced histograms (DESIGN.md §3 step 11).

Two timing signals are measured every tick, in integer ns:

- *wake latency* = time woken − absolute deadline (the scheduler's ``TickSlot``),
- *compute time* = the tick's work, read → write done.

The summary reports each as ``{"p50", "p99", "p999", "max"}`` in µs (floats), from
:func:`percentiles_us`; the log carries a :func:`histogram` of each on 1–2–5 bins.

Percentiles are nearest-rank (the ``ceil(q·n)``-th smallest value): every figure reported is a
latency that actually happened, and "p99 = 21 µs" means at least 99 % of the ticks woke
within 21 µs. An empty input gives NaN for every figure (there is nothing to report; NaN
is never mistaken for a measurement).

"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import pairwise

import numpy as np

PERCENTILE_KEYS = ("p50", "p99", "p999", "max")
_PER_MILLE = (500, 990, 999)  # integers: the rank ceil(q·n) is then exact


def _ranks(n: int) -> list[int]:
    """1-based nearest ranks ceil(q·n) of p50, p99, p99.9 among n values."""
    return [max(1, -(-q * n // 1000)) for q in _PER_MILLE]


def _edges_125(lo_us: float, hi_us: float) -> tuple[float, ...]:
    """0, then the 1–2–5 series from ``lo_us`` to ``hi_us`` inclusive."""
    out = [0.0]
    decade = lo_us
    while decade <= hi_us * (1 + 1e-9):
        for m in (1, 2, 5):
            v = float(f"{decade * m:.6g}")
            if lo_us * (1 - 1e-9) <= v <= hi_us * (1 + 1e-9):
                out.append(v)
        decade *= 10
    return tuple(out)


#: default histogram edges [µs]: 0, 0.1, 0.2, 0.5, 1, 2, 5, …, 500 000 (0.5 s)
DEFAULT_EDGES_US: tuple[float, ...] = _edges_125(0.1, 500_000.0)


def percentiles_us(values_ns: np.ndarray) -> dict[str, float]:
    """``{"p50", "p99", "p999", "max"}`` of ``values_ns`` in µs (nearest rank)."""
    v = np.asarray(values_ns).ravel()
    if v.size == 0:
        return {key: math.nan for key in PERCENTILE_KEYS}
    idx = [r - 1 for r in _ranks(v.size)]
    part = np.partition(v, idx)  # O(n), no full sort
    out = {key: float(part[i]) / 1e3 for key, i in zip(PERCENTILE_KEYS, idx, strict=False)}
    out["max"] = float(v.max()) / 1e3
    return out


def histogram(values_ns: np.ndarray, edges_us: Sequence[float] = DEFAULT_EDGES_US) -> dict:
    """Counts of ``values_ns`` on ``edges_us`` (bins ``[e_i, e_{i+1})``), JSON-able.

    ``{"edges_us": [...], "counts": [...], "below": n, "above": n, "n": total}``:
    ``counts[i]`` holds ``edges_us[i] ≤ v < edges_us[i+1]``; values under the first edge
    (negative latencies from a simulated clock) go to ``below``, values at or over the
    last edge to ``above``, so nothing is lost.
    """
    edges = _check_edges(edges_us)
    v_ns = np.asarray(values_ns, dtype=np.int64)
    edges_ns = np.round(np.asarray(edges) * 1e3).astype(np.int64)
    idx = np.searchsorted(edges_ns, v_ns, side="right")  # 0 = below, len = above
    counts = np.bincount(idx, minlength=len(edges) + 1)
    return {
        "edges_us": [float(e) for e in edges],
        "counts": [int(c) for c in counts[1:-1]],
        "below": int(counts[0]),
        "above": int(counts[-1]),
        "n": int(v_ns.size),
    }


def _check_edges(edges_us: Sequence[float]) -> tuple[float, ...]:
    edges = tuple(float(e) for e in edges_us)
    if len(edges) < 2 or any(b <= a for a, b in pairwise(edges)):
        raise ValueError(f"histogram edges must be >= 2 increasing values, got {edges_us!r}")
    return edges
