"""The shared-memory rings, both ends in this process: wrap-around, full-ring drops,
contiguous indices across batches, against a plain Python queue as the model."""

from __future__ import annotations

import os
import random
from collections import deque

import numpy as np
import pytest

from daemon.log.record import EVENT_SIZE, TICK_DTYPE, TICK_SIZE, TICK_STRUCT
from daemon.log.ring import (
    EVENT_R,
    EVENT_W,
    STATE,
    TICK_R,
    TICK_W,
    TICKS_DROPPED,
    LoggerState,
    RingReader,
    RingWriter,
    SharedRing,
)


def _tick(k: int) -> tuple:
    """A record whose every field is derived from k, so any mix-up shows."""
    return (k * 1e-3, k, *(k + i / 16 for i in range(12)), -k, k * 0.5, k + 1, k + 2, k * 3)


@pytest.fixture
def ring():
    r = SharedRing.create(8, 4)
    yield r
    r.close()


def test_wrap_around_keeps_order_and_values(ring):
    writer, reader = RingWriter(ring), RingReader(ring)
    got = []
    k = 0
    for batch in (3, 5, 8, 1, 7, 8, 2, 6, 4, 8):  # crosses the end of the ring many times
        for _ in range(batch):
            assert writer.push_tick(_tick(k))
            k += 1
        got.append(reader.drain_ticks(100))
    ticks = np.concatenate(got)
    assert ticks.dtype == TICK_DTYPE
    assert np.array_equal(ticks["k"], np.arange(k))
    expected = b"".join(TICK_STRUCT.pack(*_tick(i)) for i in range(k))
    assert ticks.tobytes() == expected  # every field, bit for bit


def test_full_ring_refuses_until_drained(ring):
    writer, reader = RingWriter(ring), RingReader(ring)
    accepted = [writer.push_tick(_tick(k)) for k in range(12)]
    assert accepted == [True] * 8 + [False] * 4
    for _ in range(4):
        writer.count_tick_drop()
    assert writer.ticks_dropped == 4 and ring.word(TICKS_DROPPED) == 4
    assert writer.tick_space() == 0
    first = reader.drain_ticks(3)
    assert list(first["k"]) == [0, 1, 2]
    assert writer.tick_space() == 3
    assert [writer.push_tick(_tick(k)) for k in (100, 101, 102, 103)] == [True] * 3 + [False]
    assert list(reader.drain_ticks(100)["k"]) == [3, 4, 5, 6, 7, 100, 101, 102]


def test_random_pushes_and_drains_match_a_queue_model():
    """Seeded random interleaving: what comes out is exactly what the model kept, and
    the refused pushes are exactly those made while the model was full."""
    rng = random.Random(5)
    ring = SharedRing.create(16, 4)
    try:
        writer, reader = RingWriter(ring), RingReader(ring)
        model: deque[int] = deque()
        out: list[int] = []
        refused = 0
        k = 0
        for _ in range(3000):
            if rng.random() < 0.75:
                ok = writer.push_tick(_tick(k))
                assert ok == (len(model) < 16)
                if ok:
                    model.append(k)
                else:
                    refused += 1
                k += 1
            else:
                n = rng.randint(1, 4)
                batch = reader.drain_ticks(n)
                want = [model.popleft() for _ in range(min(n, len(model)))]
                assert list(batch["k"]) == want
                out.extend(want)
        assert refused > 0 and len(out) > 1000
        assert ring.word(TICK_W) - ring.word(TICK_R) == len(model)
    finally:
        ring.close()


def test_indices_contiguous_across_batch_boundaries():
    ring = SharedRing.create(64, 4)
    try:
        writer, reader = RingWriter(ring), RingReader(ring)
        batches = []
        k = 0
        for size in [1, 7, 64, 13, 50, 64, 2] * 20:
            for _ in range(size):
                assert writer.push_tick(_tick(k))
                k += 1
            while True:
                batch = reader.drain_ticks(9)  # batches never align with the pushes
                if len(batch) == 0:
                    break
                batches.append(batch)
        ks = np.concatenate(batches)["k"]
        assert np.array_equal(ks, np.arange(k))
        assert {len(b) for b in batches} >= {9, 1}
    finally:
        ring.close()


def test_event_ring_wraps_drops_and_cuts_long_text(ring):
    writer, reader = RingWriter(ring), RingReader(ring)
    assert all(writer.push_event(i, i, 20, f"c{i}", f"text {i}") for i in range(4))
    assert not writer.push_event(9, 9, 40, "late", "no room")
    assert writer.events_dropped == 1
    assert [e[3] for e in reader.drain_events()] == ["c0", "c1", "c2", "c3"]
    long_text = "é" * 300  # 600 bytes of UTF-8
    assert writer.push_event(5_000_000_000, 5000, 30, "long", long_text)
    assert writer.push_event(6, 6, 10, "x" * 40, "")
    (t_ns, k, level, code, text), second = reader.drain_events()
    assert (t_ns, k, level, code) == (5_000_000_000, 5000, 30, "long")
    assert text.endswith("…") and len(text.encode()) <= 200 and set(text[:-1]) == {"é"}
    assert second[3] == "x" * 32
    assert ring.word(EVENT_W) == ring.word(EVENT_R) == 6


def test_attach_sees_the_same_memory_and_checks_the_magic(ring):
    other = SharedRing.attach(os.dup(ring.fd))
    try:
        RingWriter(ring).push_tick(_tick(42))
        assert list(RingReader(other).drain_ticks(10)["k"]) == [42]
        assert ring.word(TICK_R) == 1  # the reader's index is visible to the writer side
        RingReader(other).set_state(LoggerState.RUNNING)
        assert ring.state() == LoggerState.RUNNING and ring.word(STATE) == 1
        RingReader(other).fail("disk full: No space left on device")
        assert ring.state() == LoggerState.FAILED
        assert ring.failure_reason() == "disk full: No space left on device"
    finally:
        other.close()
    fd = os.memfd_create("not-a-ring")
    os.ftruncate(fd, 8192)
    with pytest.raises(ValueError, match="not a sliderctl log ring"):
        SharedRing.attach(fd)


def test_layout_keeps_the_two_sides_on_separate_cache_lines(ring):
    def line(word: int) -> int:
        return word * 8 // 64

    assert line(TICK_W) == line(EVENT_W) == line(TICKS_DROPPED)
    assert line(TICK_R) != line(TICK_W) and line(STATE) not in (line(TICK_W), line(TICK_R))
    assert ring.tick_base % 4096 == 0 and ring.event_base % 4096 == 0
    assert ring.event_base >= ring.tick_base + ring.tick_capacity * TICK_SIZE
    assert ring.size >= ring.event_base + ring.event_capacity * EVENT_SIZE


def test_capacity_below_two_is_refused():
    with pytest.raises(ValueError, match="capacities"):
        SharedRing.create(1, 4)


def test_close_is_idempotent():
    """close() releases the mapping and the fd; a second close() is a no-op."""
    r = SharedRing.create(4, 4)
    fd = r.fd
    r.close()
    assert r._mm.closed
    with pytest.raises(OSError):
        os.fstat(fd)  # the fd is gone
    r.close()
