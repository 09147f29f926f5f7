"""A test driver: an exact double-integrator plant that records every write and can be
told to misbehave at a given tick. Registered as ``driver: {type: fake}`` by conftest.

Plant: ẍ = gain·volts + accel_m_s2, integrated exactly under the zero-order hold of the
written volts (so an ideal chain sees exactly the design model when gain = b·N·m/V/ρ̂x).
"""

from __future__ import annotations

import math
import os
import signal
import time

from drivers.base import Driver, Measurement
from drivers.config_fields import Section
from drivers.errors import DriverError

_TESTS = os.path.dirname(os.path.abspath(__file__))

#: ``python -c CLI_WITH_FAKE_DRIVER run ...``: the CLI in a subprocess, with this
#: module's driver registered as ``driver: {type: fake}``
CLI_WITH_FAKE_DRIVER = (
    f"import sys; sys.path[:0] = [{os.path.dirname(_TESTS)!r}, {_TESTS!r}];"
    "from drivers import register_backend;"
    "register_backend('fake', 'fakes', 'FakeDriver');"
    "from daemon.cli import main; sys.exit(main(sys.argv[1:]))"
)


class FakeDriver(Driver):
    type_name = "fake"

    def __init__(self, *, x0_m: float, gain: float, accel_m_s2: float, counts_per_m: float,
                 fault: str, fault_tick: int, slow_ms: float) -> None:
        super().__init__()
        self.x0_m, self.gain, self.accel = x0_m, gain, accel_m_s2
        self.counts_per_m = counts_per_m
        self.fault, self.fault_tick, self.slow_ms = fault, fault_tick, slow_ms
        self.writes: list[tuple[int, float]] = []   # (t_ns, volts) of every write
        self.safe_writes = 0
        self.events: list[str] = []                 # "open", "write", "safe", "close"
        self._reset()

    @classmethod
    def from_config(cls, section: Section) -> FakeDriver:
        section.str("type")
        drv = cls(
            x0_m=section.float("x0_m", 0.0),
            gain=section.float("gain", 1.0),
            accel_m_s2=section.float("accel_m_s2", 0.0),
            counts_per_m=section.float("counts_per_m", 0.0, ge=0.0),
            fault=section.choice("fault", ("none", "read_error", "write_error", "nan",
                                           "jump", "slow", "exception", "sigterm"), "none"),
            fault_tick=section.int("fault_tick", -1),
            slow_ms=section.float("slow_ms", 0.0, ge=0.0),
        )
        section.done()
        return drv

    def _reset(self) -> None:
        self.x, self.v, self.volts, self.t_ns = self.x0_m, 0.0, 0.0, 0
        self.reads = 0

    def _open(self) -> None:
        self._reset()
        self.events.append("open")

    def _close(self) -> None:
        self.events.append("close")

    def _write_safe(self) -> None:
        self.volts = 0.0
        self.safe_writes += 1
        self.events.append("safe")

    def read(self, t_ns: int) -> Measurement:
        dt = (t_ns - self.t_ns) * 1e-9
        if dt > 0:
            a = self.gain * self.volts + self.accel
            self.x += self.v * dt + 0.5 * a * dt * dt
            self.v += a * dt
            self.t_ns = t_ns
        tick = self.reads - 1  # read 0 is the arming read
        self.reads += 1
        if tick == self.fault_tick:
            if self.fault == "read_error":
                raise DriverError("fake: encoder read failed (injected)")
            if self.fault == "nan":
                return Measurement(t_ns, math.nan, 0)
            if self.fault == "jump":
                return Measurement(t_ns, self.x + 0.05, 0)
            if self.fault == "exception":
                raise RuntimeError("fake: unexpected bug (injected)")
            if self.fault == "sigterm":  # as if systemd stopped the unit right now
                os.kill(os.getpid(), signal.SIGTERM)
        if self.fault == "slow" and tick >= self.fault_tick >= 0:
            time.sleep(self.slow_ms * 1e-3)
        if self.counts_per_m:
            counts = math.floor(self.x * self.counts_per_m)
            return Measurement(t_ns, counts / self.counts_per_m, counts)
        return Measurement(t_ns, self.x, 0)

    def write(self, volts: float, t_ns: int) -> None:
        if self.fault == "write_error" and self.reads - 2 == self.fault_tick:
            raise DriverError("fake: DAC write failed (injected)")
        self.volts = volts
        self.writes.append((t_ns, volts))
        self.events.append("write")

    def describe(self) -> str:
        return f"fake double integrator (gain {self.gain:g}, accel {self.accel:g})"
