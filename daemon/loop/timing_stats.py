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

:class:`StreamingTiming` does the same for an unbounded run in fixed memory: one
``record`` per tick (a few integer operations, no allocation beyond ints), exact counts
on bins fine enough that the 1–2–5 histogram is exact and a percentile is within one bin
width (10 ns below 100 µs, 1 µs below 10 ms, 100 µs below 1 s) of the exact one.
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


# (upper bound ns, bin width ns) of the fine bins of StreamingTiming, in order
_TIERS: tuple[tuple[int, int], ...] = (
    (100_000, 10),
    (10_000_000, 1_000),
    (1_000_000_000, 100_000),
)


def _fine_bins() -> tuple[np.ndarray, np.ndarray]:
    """(lower edge, width) of every fine bin, in ns."""
    lowers, widths = [], []
    lo = 0
    for hi, width in _TIERS:
        edges = np.arange(lo, hi, width, dtype=np.int64)
        lowers.append(edges)
        widths.append(np.full(edges.size, width, dtype=np.int64))
        lo = hi
    return np.concatenate(lowers), np.concatenate(widths)


_BIN_LOWER_NS, _BIN_WIDTH_NS = _fine_bins()
_OVERFLOW_NS = _TIERS[-1][0]


class StreamingTiming:
    """Fixed-memory timing statistics for runs of any length (≈30 000 bins).

    ``record(ns)`` per tick; :meth:`percentiles_us` and :meth:`histogram` give the same
    shapes as the module functions. ``max`` is exact; a percentile is the upper edge of
    the bin holding the nearest-rank value, capped at the max (so never below the exact
    value, and at most one bin width above it). Values >= 1 s share one overflow bin.
    Negative values are counted in ``negative`` and binned as 0.
    """

    __slots__ = ("_counts", "_overflow", "n", "max_ns", "sum_ns", "negative")

    def __init__(self) -> None:
        self._counts = [0] * _BIN_LOWER_NS.size
        self._overflow = 0
        self.n = 0
        self.max_ns = 0
        self.sum_ns = 0
        self.negative = 0

    def record(self, value_ns: int) -> None:
        """Count one value. Hot path: integer arithmetic and one list store."""
        self.n += 1
        self.sum_ns += value_ns
        if value_ns < 0:
            self.negative += 1
            value_ns = 0
        if value_ns > self.max_ns:
            self.max_ns = value_ns
        # the tier offsets below are the bin counts of the tiers before (see _TIERS)
        if value_ns < 100_000:
            self._counts[value_ns // 10] += 1
        elif value_ns < 10_000_000:
            self._counts[10_000 + (value_ns - 100_000) // 1_000] += 1
        elif value_ns < 1_000_000_000:
            self._counts[19_900 + (value_ns - 10_000_000) // 100_000] += 1
        else:
            self._overflow += 1

    def _weights(self) -> np.ndarray:
        return np.asarray(self._counts + [self._overflow], dtype=np.int64)

    def percentiles_us(self) -> dict[str, float]:
        if self.n == 0:
            return {key: math.nan for key in PERCENTILE_KEYS}
        cum = np.cumsum(self._weights())
        upper_ns = np.append(_BIN_LOWER_NS + _BIN_WIDTH_NS, self.max_ns)
        out = {}
        for key, rank in zip(PERCENTILE_KEYS, _ranks(self.n), strict=False):
            i = int(np.searchsorted(cum, rank, side="left"))  # bin holding that rank
            out[key] = float(min(int(upper_ns[i]), self.max_ns)) / 1e3
        out["max"] = self.max_ns / 1e3
        return out

    def histogram(self, edges_us: Sequence[float] = DEFAULT_EDGES_US) -> dict:
        """As :func:`histogram`. Exact when every edge is a multiple of the bin width of
        its tier and at most 1 s (true of the 1–2–5 defaults); negatives count as 0."""
        edges = _check_edges(edges_us)
        edges_ns = np.round(np.asarray(edges) * 1e3).astype(np.int64)
        starts_ns = np.append(_BIN_LOWER_NS, _OVERFLOW_NS)
        idx = np.searchsorted(edges_ns, starts_ns, side="right")
        counts = np.bincount(idx, weights=self._weights(), minlength=len(edges) + 1)
        counts = counts.astype(np.int64)
        return {
            "edges_us": [float(e) for e in edges],
            "counts": [int(c) for c in counts[1:-1]],
            "below": int(counts[0]),
            "above": int(counts[-1]),
            "n": int(self.n),
        }
