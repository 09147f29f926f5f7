"""The driver contract: what the control loop may ask of any hardware.

Lifecycle (after ros2_control's hardware interface):

    closed ──open()──► open ──read()/write()──► ... ──close()──► closed

- ``open()`` acquires the device and writes the safe output once; reading is allowed
  from then on, and writing too (the loop decides when it commands anything).
- ``read(t_ns)`` and ``write(volts, t_ns)`` are the hot path: they take the loop's time
  (integer ns since the run's start on the loop's clock) and raise nothing expected;
  a hardware failure raises :class:`~drivers.errors.DriverError`, which the loop turns
  into a fault.
- ``close()`` writes the safe output first, then releases the device; it is idempotent,
  and a driver is a context manager.

A driver knows nothing of controllers, logs or configs beyond its own section: its
``from_config(section)`` reads that section (a :class:`~drivers.config_fields.Section`)
strictly and returns the driver, unopened.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Self

from drivers.config_fields import Section


class Measurement:
    """One sample of the rig's sensors (a plain slots class: built every tick, so it
    skips the dataclass machinery's cost)."""

    __slots__ = ("t_ns", "x_m", "counts", "q_rad")

    def __init__(self, t_ns: int, x_m: float, counts: int, q_rad: float = math.nan) -> None:
        self.t_ns = t_ns        # when it was taken, on the loop's clock
        self.x_m = x_m          # slider position from the strip encoder [m]
        self.counts = counts    # raw encoder counts behind x_m
        self.q_rad = q_rad      # crank angle when the rig measures it, else NaN

    def __repr__(self) -> str:
        return (f"Measurement(t_ns={self.t_ns}, x_m={self.x_m!r}, counts={self.counts}, "
                f"q_rad={self.q_rad!r})")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Measurement):
            return NotImplemented
        return (self.t_ns, self.counts, self.x_m, self.q_rad) == (
            other.t_ns, other.counts, other.x_m, other.q_rad)


class Driver(ABC):
    """Base class of every driver. Subclasses implement the ``_``-prefixed methods."""

    #: registry name (``driver.type`` in the config)
    type_name: str = ""

    def __init__(self) -> None:
        self._is_open = False

    # -- construction ------------------------------------------------------------
    @classmethod
    @abstractmethod
    def from_config(cls, section: Section) -> Self:
        """Validate this driver's config section (all keys, strictly) and build it."""

    # -- lifecycle ---------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._is_open

    def open(self) -> None:
        if self._is_open:
            return
        self._open()
        self._is_open = True
        self.write_safe()

    def close(self) -> None:
        """Safe output, then release. Safe to call twice, and after a failed open."""
        if not self._is_open:
            return
        try:
            self.write_safe()
        finally:
            self._is_open = False
            self._close()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- hot path ------------------------------------------------------------------
    @abstractmethod
    def read(self, t_ns: int) -> Measurement:
        """Sample the sensors at loop time ``t_ns``."""

    @abstractmethod
    def write(self, volts: float, t_ns: int) -> None:
        """Command the motor amplifier input [V]; the driver clamps to its own range."""

    def safe_volts(self) -> float:
        """The output that makes the rig safe (no torque)."""
        return 0.0

    def write_safe(self) -> None:
        """Write the safe output now. Must work in any state the driver can be in."""
        self._write_safe()

    def rho_x(self) -> Callable[[float], float] | None:
        """The mechanism's true Jacobian ``q ↦ dx/dq`` [m/rad], when this driver knows
        its geometry and measures ``q``; ``None`` otherwise. The ``jacobian``
        compensator needs it (a config-time error when missing)."""
        return None

    # -- description -------------------------------------------------------------
    @abstractmethod
    def describe(self) -> str:
        """One line for the log: driver, device or model, key parameters."""

    # -- for subclasses --------------------------------------------------------------
    @abstractmethod
    def _open(self) -> None: ...

    @abstractmethod
    def _close(self) -> None: ...

    @abstractmethod
    def _write_safe(self) -> None: ...
