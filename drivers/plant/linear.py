"""The simulated linear slider ``ÿ = a·y + b·w + d`` (:mod:`drivers.mechanisms.linear`),
integrated with the same fixed-step RK4 as the crank plant; ``w`` [V] is held over a
call of :meth:`LinearPlant.advance`."""

from __future__ import annotations

import math

from drivers.mechanisms.linear import LinearSlider


class LinearPlant:
    mechanism = None  # no crank mechanism: ρx is not defined

    def __init__(self, model: LinearSlider, substep_s: float) -> None:
        if not substep_s > 0.0:
            raise ValueError(f"substep_s must be > 0, got {substep_s!r}")
        self.model = model
        self.substep_s = substep_s
        self.y_m = 0.0
        self.dy_m_s = 0.0

    @staticmethod
    def max_substep_s(model: LinearSlider) -> float:
        """Keep ``√|a|·h ≤ 0.5`` (RK4's phase and amplitude errors stay below 1e-4 per
        step for the oscillatory or exponential modes)."""
        return math.inf if model.a_per_s2 == 0.0 else 0.5 / math.sqrt(abs(model.a_per_s2))

    def set_state(self, y_m: float, dy_m_s: float) -> None:
        self.y_m = float(y_m)
        self.dy_m_s = float(dy_m_s)

    @property
    def state(self) -> tuple[float, float]:
        return self.y_m, self.dy_m_s

    @property
    def x_m(self) -> float:
        return self.y_m

    @property
    def dx_m_s(self) -> float:
        return self.dy_m_s

    def advance(self, steps: int, volts: float) -> None:
        a = self.model.a_per_s2
        force = self.model.b_m_s2_per_volt * volts + self.model.d_m_s2
        h = self.substep_s
        half, sixth = 0.5 * h, h / 6.0
        y, v = self.y_m, self.dy_m_s
        for _ in range(steps):
            a1 = a * y + force
            v2 = v + half * a1
            a2 = a * (y + half * v) + force
            v3 = v + half * a2
            a3 = a * (y + half * v2) + force
            v4 = v + h * a3
            a4 = a * (y + h * v3) + force
            y += sixth * (v + 2.0 * (v2 + v3) + v4)
            v += sixth * (a1 + 2.0 * (a2 + a3) + a4)
        self.y_m, self.dy_m_s = y, v
