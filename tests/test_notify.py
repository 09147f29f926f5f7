"""sd_notify against a real unix datagram socket opened by the test."""

from __future__ import annotations

import os
import socket
import threading
import uuid
from pathlib import Path

import pytest

from daemon.loop.notify import SdNotify, socket_address, watchdog_interval_ns

S = 1_000_000_000


@pytest.fixture
def listener(tmp_path: Path):
    """A bound datagram socket standing in for systemd: (NOTIFY_SOCKET value, socket)."""
    path = tmp_path / "notify"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.setblocking(False)
    yield str(path), sock
    sock.close()


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recv(4096))
        except BlockingIOError:
            return out


def test_without_notify_socket_everything_is_a_no_op() -> None:
    n = SdNotify.from_env({})
    assert not n.enabled and n.watchdog_interval_ns is None
    n.ready()
    n.status("x")
    n.watchdog()
    n.stopping()
    for t in range(0, 10 * S, S // 1000):
        n.maybe_watchdog(t)
    assert n.sent == 0 and n.errors == 0


def test_messages_arrive_as_sd_notify_datagrams(listener) -> None:
    name, sock = listener
    n = SdNotify.from_env({"NOTIFY_SOCKET": name})
    assert n.enabled
    n.ready()
    n.status("running whitworth_pp\nsecond line")
    n.stopping()
    assert _drain(sock) == [b"READY=1", b"STATUS=running whitworth_pp second line",
                            b"STOPPING=1"]
    assert n.sent == 3 and n.errors == 0


def test_abstract_namespace_socket() -> None:
    name = f"@sliderctl-test-{uuid.uuid4().hex}"
    assert socket_address(name) == b"\0" + name[1:].encode()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(socket_address(name))
    try:
        SdNotify.from_env({"NOTIFY_SOCKET": name}).ready()
        assert sock.recv(64) == b"READY=1"
    finally:
        sock.close()


def test_watchdog_cadence_is_at_least_twice_per_interval(listener) -> None:
    """Drive the per-tick hook over 20 s of loop time at 1 kHz with jitter, and see on
    the socket when each ping really arrived."""
    name, sock = listener
    interval_ns = 1 * S
    env = {"NOTIFY_SOCKET": name, "WATCHDOG_USEC": str(interval_ns // 1000),
           "WATCHDOG_PID": str(os.getpid())}
    n = SdNotify.from_env(env)
    assert n.watchdog_interval_ns == interval_ns
    ping_times = []
    t = 5 * S
    while t < 25 * S:
        n.maybe_watchdog(t)
        if _drain(sock) == [b"WATCHDOG=1"]:
            ping_times.append(t)
        t += 1_000_000 + (t // 7) % 300_000  # 1 ms ticks with some jitter
    assert ping_times[0] == 5 * S  # the first tick pings at once
    gaps = [b - a for a, b in zip(ping_times, ping_times[1:], strict=False)]
    assert max(gaps) <= interval_ns // 2  # ≥ 2 pings in any window of one interval
    assert min(gaps) >= interval_ns // 4  # and not every tick: cheap
    assert n.errors == 0


def test_a_stalled_loop_stops_pinging(listener) -> None:
    """No thread pings for the loop: if maybe_watchdog is not called, nothing is sent."""
    name, sock = listener
    threads_before = threading.active_count()
    n = SdNotify.from_env({"NOTIFY_SOCKET": name, "WATCHDOG_USEC": "100000"})
    assert threading.active_count() == threads_before
    n.maybe_watchdog(0)
    n.maybe_watchdog(10_000_000)  # within a quarter interval: no ping
    assert _drain(sock) == [b"WATCHDOG=1"]
    stalled_until = threading.Event()
    stalled_until.wait(0.3)  # three watchdog intervals of real time without a tick
    assert _drain(sock) == []
    n.maybe_watchdog(300_000_000)  # the loop resumes: pinging resumes
    assert _drain(sock) == [b"WATCHDOG=1"]


def test_watchdog_for_another_pid_is_not_ours() -> None:
    env = {"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid() + 1)}
    assert watchdog_interval_ns(env, os.getpid()) is None
    assert watchdog_interval_ns({"WATCHDOG_USEC": "2000000"}, os.getpid()) == 2 * S
    assert watchdog_interval_ns({"WATCHDOG_USEC": "0"}, 1) is None
    assert watchdog_interval_ns({"WATCHDOG_USEC": "soon"}, 1) is None


def test_watchdog_for_another_pid_never_pings(listener) -> None:
    name, sock = listener
    n = SdNotify.from_env({"NOTIFY_SOCKET": name, "WATCHDOG_USEC": "1000",
                           "WATCHDOG_PID": "1"})
    for t in range(0, S, 1_000_000):
        n.maybe_watchdog(t)
    assert _drain(sock) == []


def test_no_listener_is_counted_not_raised(tmp_path: Path) -> None:
    n = SdNotify.from_env({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    n.ready()
    n.watchdog()
    assert n.errors == 2 and n.sent == 0
    assert "FileNotFoundError" in (n.last_error or "")


def test_a_full_queue_never_blocks_the_loop(listener) -> None:
    """The listener never reads: sends fail with EAGAIN once the queue is full."""
    name, sock = listener
    n = SdNotify.from_env({"NOTIFY_SOCKET": name})
    for _ in range(5000):
        n.status("x" * 100)
    assert n.errors > 0 and n.sent > 0
    assert n.sent + n.errors == 5000
    assert "BlockingIOError" in (n.last_error or "")


def test_close_is_idempotent_and_silences(listener) -> None:
    name, sock = listener
    n = SdNotify.from_env({"NOTIFY_SOCKET": name, "WATCHDOG_USEC": "1000"})
    n.close()
    n.close()
    n.ready()
    n.maybe_watchdog(10 * S)
    assert _drain(sock) == [] and n.errors == 0
