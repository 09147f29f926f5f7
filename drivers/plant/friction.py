"""Friction on the slider and on the crank, smooth enough to integrate.

Each is viscous plus a smoothed Coulomb term,

    F_slider = b_s·v + F_c·tanh(v / v_s),        v = ẋ = ρx·q̇
    τ_crank  = b_c·q̇ + T_c·tanh(q̇ / ω_s)

and the slider's force reaches the crank through the Jacobian (virtual work,
``τ·q̇ = F·ẋ``): the torque friction takes from the crank is

    τ_f = τ_crank + ρx·F_slider.

``tanh`` replaces ``sign``: below the smoothing speed the friction behaves like a
viscous term of slope ``F_c/v_s`` (there is no true stiction; a stopped slider under a
force smaller than ``F_c`` creeps at about ``v_s·F/F_c``). That slope makes the ODE
stiff: with RK4 the rate ``(b + F_c/v_s)/M_eff`` times the substep must stay below the
stability limit (2.79 on the real axis), which :func:`max_damping_rate` lets the
driver check at load. The defaults (1 mm/s, 0.01 rad/s) creep at most one encoder
count (21 µm) per 21 ms, and allow Coulomb forces of a few newtons on a 1 kg slider at
the default 0.5 ms substep.

Config (every key optional; all friction off by default)::

    friction:
      slider_viscous_n_s_per_m: 0.0     # b_s
      slider_coulomb_n: 0.0             # F_c
      slider_smoothing_m_s: 0.001       # v_s
      crank_viscous_nm_s_per_rad: 0.0   # b_c
      crank_coulomb_nm: 0.0             # T_c
      crank_smoothing_rad_s: 0.01       # ω_s
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.config_fields import Section


@dataclass(frozen=True, slots=True)
class Friction:
    slider_viscous_n_s_per_m: float = 0.0
    slider_coulomb_n: float = 0.0
    slider_smoothing_m_s: float = 1e-3
    crank_viscous_nm_s_per_rad: float = 0.0
    crank_coulomb_nm: float = 0.0
    crank_smoothing_rad_s: float = 1e-2

    @classmethod
    def from_config(cls, sec: Section) -> Friction:
        out = cls(
            slider_viscous_n_s_per_m=sec.float("slider_viscous_n_s_per_m", 0.0, ge=0.0),
            slider_coulomb_n=sec.float("slider_coulomb_n", 0.0, ge=0.0),
            slider_smoothing_m_s=sec.float("slider_smoothing_m_s", 1e-3, gt=0.0),
            crank_viscous_nm_s_per_rad=sec.float("crank_viscous_nm_s_per_rad", 0.0, ge=0.0),
            crank_coulomb_nm=sec.float("crank_coulomb_nm", 0.0, ge=0.0),
            crank_smoothing_rad_s=sec.float("crank_smoothing_rad_s", 1e-2, gt=0.0),
        )
        sec.done()
        return out

    @property
    def is_zero(self) -> bool:
        return (self.slider_viscous_n_s_per_m == 0.0 and self.slider_coulomb_n == 0.0
                and self.crank_viscous_nm_s_per_rad == 0.0 and self.crank_coulomb_nm == 0.0)

    def torque_nm(self, dq_rad_s: float, rho_x_m_per_rad: float) -> float:
        """The torque friction takes from the crank (the reference form; the
        integrator inlines the same expression)."""
        v = rho_x_m_per_rad * dq_rad_s
        slider = (self.slider_viscous_n_s_per_m * v
                  + self.slider_coulomb_n * math.tanh(v / self.slider_smoothing_m_s))
        crank = (self.crank_viscous_nm_s_per_rad * dq_rad_s
                 + self.crank_coulomb_nm * math.tanh(dq_rad_s / self.crank_smoothing_rad_s))
        return crank + rho_x_m_per_rad * slider

    def damping_nm_s_per_rad(self, rho_x_m_per_rad: float) -> float:
        """The steepest slope ∂τ_f/∂q̇ (at q̇ = 0, where tanh is steepest)."""
        crank = self.crank_viscous_nm_s_per_rad + self.crank_coulomb_nm / self.crank_smoothing_rad_s
        slider = self.slider_viscous_n_s_per_m + self.slider_coulomb_n / self.slider_smoothing_m_s
        return crank + rho_x_m_per_rad * rho_x_m_per_rad * slider

    def describe(self) -> str:
        if self.is_zero:
            return "no friction"
        return (f"friction slider {self.slider_viscous_n_s_per_m:g} N·s/m + "
                f"{self.slider_coulomb_n:g} N, crank {self.crank_viscous_nm_s_per_rad:g} "
                f"N·m·s/rad + {self.crank_coulomb_nm:g} N·m")


def max_damping_rate(friction: Friction, terms, samples: int = 720) -> float:
    """max over the crank circle of ``damping(ρx(q)) / M(q)`` [1/s], from a mechanism's
    ``terms`` (the stiffness RK4's substep must resolve)."""
    if friction.is_zero:
        return 0.0
    worst = 0.0
    for i in range(samples):
        inertia, _, _, rho = terms(2.0 * math.pi * i / samples - math.pi)
        worst = max(worst, friction.damping_nm_s_per_rad(rho) / inertia)
    return worst
