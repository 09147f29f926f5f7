"""Actuator map: crank torque [N·m] → amplifier command [V], and back.

    volts = clip(τ / newton_metres_per_volt, ±max_volts)

``newton_metres_per_volt`` lumps the amplifier's transconductance, the motor's torque
constant and the gearing (> 0; reverse polarity belongs in the wiring or the driver).
``max_volts`` ≤ 10 (the Sensoray 626 DAC range); DAC quantisation is the driver's.
``saturated`` says whether the last :meth:`Actuator.volts` clipped. A NaN torque gives
NaN volts — not a saturation: the loop's safety check faults on it
(``non_finite_command``) and writes the safe output instead. :meth:`Actuator.torque` is the
inverse map of a written voltage, used to feed the applied force back to the observer.

Config::

    actuator: {newton_metres_per_volt: 0.05, max_volts: 10}
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.config_fields import Section

#: the DAC's full scale [V]
DAC_MAX_VOLTS = 10.0


@dataclass(frozen=True, slots=True)
class ActuatorConfig:
    newton_metres_per_volt: float
    max_volts: float


def parse_actuator(sec: Section) -> ActuatorConfig:
    max_volts = sec.float("max_volts", gt=0.0)
    if max_volts > DAC_MAX_VOLTS:
        raise sec.error("max_volts", f"must be <= {DAC_MAX_VOLTS:g} (the DAC's range)", max_volts)
    cfg = ActuatorConfig(
        newton_metres_per_volt=sec.float("newton_metres_per_volt", gt=0.0),
        max_volts=max_volts,
    )
    sec.done()
    return cfg


class Actuator:
    def __init__(self, newton_metres_per_volt: float, max_volts: float) -> None:
        self.newton_metres_per_volt = newton_metres_per_volt
        self.max_volts = max_volts
        self._volts_per_nm = 1.0 / newton_metres_per_volt
        self.saturated = False

    def volts(self, tau_nm: float) -> float:
        v = tau_nm * self._volts_per_nm
        limit = self.max_volts
        if v > limit:
            self.saturated = True
            return limit
        if v < -limit:
            self.saturated = True
            return -limit
        # NaN passes through (not saturation): the safety check faults on it
        self.saturated = False
        return v

    def torque(self, volts: float) -> float:
        return volts * self.newton_metres_per_volt


def build_actuator(cfg: ActuatorConfig) -> Actuator:
    return Actuator(cfg.newton_metres_per_volt, cfg.max_volts)
