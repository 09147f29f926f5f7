"""systemd notifications (``sd_notify``), without libsystemd (DESIGN.md §8).

Protocol (sd_notify(3)): one datagram per message on the ``AF_UNIX``/``SOCK_DGRAM``
socket named by ``$NOTIFY_SOCKET``; a name starting with ``@`` is in the abstract
namespace (the ``@`` becomes a NUL byte). Messages sent here:

- ``READY=1`` — once armed, right before the first tick (``Type=notify`` start-up done;
  systemd's watchdog starts counting from here).
- ``WATCHDOG=1`` — from the loop itself, via :meth:`SdNotify.maybe_watchdog` every tick:
  a stalled loop stops pinging and systemd acts (``WatchdogSec=``). No helper thread —
  a thread would keep pinging for a dead loop, and would be GIL jitter besides.
- ``STATUS=...`` — a human line for ``systemctl status``.
- ``STOPPING=1`` — the stop has begun: sent by the loop when it starts its hold ramp or
  writes the safe output (once; systemd stops the watchdog and starts
  ``TimeoutStopSec``).

The watchdog is ours when ``$WATCHDOG_USEC`` is set and ``$WATCHDOG_PID`` is unset or
our pid. The ping cadence is a quarter of the interval, so there are at least two pings
in every ``WATCHDOG_USEC`` even when one tick is late (systemd asks for "every half").

Without ``$NOTIFY_SOCKET`` every method does nothing. Sends are non-blocking; a failed
send is counted in :attr:`SdNotify.errors` (and the last one kept in
:attr:`SdNotify.last_error`), never raised into the loop.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping

_NEVER_NS = 1 << 62  # a next-ping time that no monotonic clock reaches

_READY = b"READY=1"
_WATCHDOG = b"WATCHDOG=1"
_STOPPING = b"STOPPING=1"


def socket_address(name: str) -> str | bytes:
    """``$NOTIFY_SOCKET`` → the address for ``socket.connect`` (``@x`` → ``b"\\0x"``)."""
    if name.startswith("@"):
        return b"\0" + name[1:].encode()
    return name


def watchdog_interval_ns(environ: Mapping[str, str], pid: int) -> int | None:
    """The watchdog interval systemd expects from process ``pid``, or None."""
    usec = environ.get("WATCHDOG_USEC", "")
    if not usec:
        return None
    wpid = environ.get("WATCHDOG_PID", "")
    if wpid:
        try:
            if int(wpid) != pid:
                return None  # the watchdog is for another process (e.g. our parent)
        except ValueError:
            return None
    try:
        value = int(usec)
    except ValueError:
        return None
    return value * 1000 if value > 0 else None


class SdNotify:
    """Talks to systemd over ``$NOTIFY_SOCKET``; a no-op when it is not set."""

    __slots__ = ("enabled", "address", "watchdog_interval_ns", "ping_every_ns", "errors",
                 "last_error", "sent", "_sock", "_next_ping_ns", "_stopping_sent")

    def __init__(self, address: str | bytes | None, watchdog_interval_ns: int | None) -> None:
        self.address = address
        self.watchdog_interval_ns = watchdog_interval_ns
        #: WATCHDOG=1 cadence: a quarter of the interval (≥ 2 pings per interval)
        self.ping_every_ns = watchdog_interval_ns // 4 if watchdog_interval_ns else None
        self.errors = 0
        self.last_error: str | None = None
        self.sent = 0
        self._sock: socket.socket | None = None
        self._stopping_sent = False
        self.enabled = address is not None
        if self.enabled:
            try:
                sock = socket.socket(socket.AF_UNIX,
                                     socket.SOCK_DGRAM | socket.SOCK_CLOEXEC | socket.SOCK_NONBLOCK)
            except OSError as exc:
                self._count_error(exc)
            else:
                self._sock = sock
        # first maybe_watchdog() pings at once; disabled → the compare never succeeds
        self._next_ping_ns = 0 if (self.enabled and self.ping_every_ns) else _NEVER_NS

    @classmethod
    def from_env(cls, environ: Mapping[str, str] = os.environ) -> SdNotify:
        """From ``$NOTIFY_SOCKET``, ``$WATCHDOG_USEC`` and ``$WATCHDOG_PID``."""
        name = environ.get("NOTIFY_SOCKET", "")
        if not name:
            return cls(None, None)
        return cls(socket_address(name), watchdog_interval_ns(environ, os.getpid()))

    # -- messages ------------------------------------------------------------------------
    def ready(self) -> None:
        self._send(_READY)

    def status(self, text: str) -> None:
        """``STATUS=text`` (one line: newlines become spaces)."""
        if self.enabled:
            self._send(b"STATUS=" + text.replace("\n", " ").encode("utf-8", "replace"))

    def stopping(self) -> None:
        """Once per run, when the stop begins (later calls do nothing)."""
        if not self._stopping_sent:
            self._stopping_sent = True
            self._send(_STOPPING)

    def watchdog(self) -> None:
        self._send(_WATCHDOG)

    def maybe_watchdog(self, now_ns: int) -> None:
        """Per tick: ``WATCHDOG=1`` when a quarter interval has passed since the last.

        ``now_ns`` is real monotonic time (even in a simulated-time run: the watchdog is
        systemd's, on the wall clock). Disabled, this is one integer compare.
        """
        if now_ns >= self._next_ping_ns:
            self._next_ping_ns = now_ns + self.ping_every_ns
            self._send(_WATCHDOG)

    def close(self) -> None:
        """Close the socket; later messages are dropped silently. Idempotent."""
        sock, self._sock = self._sock, None
        self.enabled = False
        self._next_ping_ns = _NEVER_NS
        if sock is not None:
            sock.close()

    # -- internals -----------------------------------------------------------------------
    def _send(self, message: bytes) -> None:
        sock = self._sock
        if sock is None:
            if self.enabled:
                self.errors += 1  # enabled, but the socket could not be made
            return
        try:
            sock.sendto(message, self.address)
        except OSError as exc:  # no listener, queue full (EAGAIN), permissions
            self._count_error(exc)
        else:
            self.sent += 1

    def _count_error(self, exc: OSError) -> None:
        self.errors += 1
        self.last_error = f"{type(exc).__name__}: {exc}"
