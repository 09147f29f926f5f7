"""The linear slider model ``ÿ = a·y + b·w + d``, driven directly by the written value.

``w`` is the DAC's output voltage [V] (after clamping and quantisation), so ``b`` is in
m/s² per volt and lumps amplifier, motor, mechanism and compensator together; ``a``
[1/s²] is a position stiffness (negative: a spring towards ``y = 0``), ``d`` [m/s²] a
constant acceleration (gravity, bias). The paper's linearised inverted-Whitworth model
(eq. 31) is ``a = −0.0281396, b = 0.253427, d = 0``. No crank: ``q`` is not measured.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the paper's eq. 31 (inverted Whitworth, task space, linearised)
PAPER_EQ31_A = -0.0281396
PAPER_EQ31_B = 0.253427


@dataclass(frozen=True, slots=True)
class LinearSlider:
    a_per_s2: float
    b_m_s2_per_volt: float
    d_m_s2: float = 0.0

    name = "linear"

    def acceleration(self, y_m: float, volts: float) -> float:
        return self.a_per_s2 * y_m + self.b_m_s2_per_volt * volts + self.d_m_s2

    def describe(self) -> str:
        return (f"linear ÿ = {self.a_per_s2:g}·y + {self.b_m_s2_per_volt:g}·volts "
                f"+ {self.d_m_s2:g}")
