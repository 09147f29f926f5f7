"""The stop ramp of the ``hold`` stop policy: from the moving reference to rest, C².

At stop time ``t0`` the reference is ``(r0, ṙ0, r̈0)``. The ramp is the minimum-jerk
path to rest (``ṙ = r̈ = 0``) over ``T`` seconds with the *final position left free*:
minimising ``∫ r⃛² dt`` gives a polynomial with ``r⁽⁶⁾ = 0`` (a quintic) and the free
end adds the transversality condition ``r⁽⁵⁾(T) = 0``, so the quintic term vanishes and
the ramp is the quartic

    r(t0 + τT) = r0 + ṙ0·T·τ + ½r̈0·T²·τ² + c3·T³τ³ + c4·T⁴τ⁴
    c3 = −(2r̈0/(3T) + ṙ0/T²),   c4 = (ṙ0 + r̈0·T/2)/(2T³)

which stops at ``target = r0 + ṙ0·T/2 + r̈0·T²/12`` (for ``r̈0 = 0``: half the distance
at the initial speed, like a constant deceleration, but with zero jerk kicks at the ends
since r̈ starts at r̈0 and ends at 0). Its acceleration is

    r̈ = r̈0·(1 − τ)(1 − 3τ) − 6·(ṙ0/T)·τ(1 − τ)

(for ``r̈0 = 0`` its peak is ``1.5·|ṙ0|/T``). ``T`` is the shortest duration, not below
``min_duration_s``, whose peak |r̈| stays within ``max_decel_m_s2`` (or within |r̈0| when
the reference already accelerates harder than that: the ramp never makes it worse);
found by bisection on the closed-form peak. After ``t0 + T`` the reference is
``target`` at rest.

The loop builds one when the stop begins (not per tick) and samples it like a
trajectory; safety may check :attr:`HoldRamp.target_m` against the stroke.
"""

from __future__ import annotations

_BISECTIONS = 60


def _peak_accel(a0: float, v0: float, duration_s: float) -> float:
    """max over τ∈[0,1] of |a0·(1−τ)(1−3τ) − 6·(v0/T)·τ(1−τ)| (a quadratic in τ)."""
    w = v0 / duration_s
    # a(τ) = a0 + (−4a0 − 6w)τ + (3a0 + 6w)τ²: ends a(0) = a0, a(1) = 0, vertex inside
    peak = abs(a0)
    quad = 3.0 * a0 + 6.0 * w
    lin = -4.0 * a0 - 6.0 * w
    if quad != 0.0:
        tau = -lin / (2.0 * quad)
        if 0.0 < tau < 1.0:
            peak = max(peak, abs(a0 + lin * tau + quad * tau * tau))
    return peak


def _ramp_duration(a0: float, v0: float, max_decel_m_s2: float, min_duration_s: float) -> float:
    limit = max(max_decel_m_s2, abs(a0))
    if _peak_accel(a0, v0, min_duration_s) <= limit:
        return min_duration_s
    lo, hi = min_duration_s, min_duration_s
    while _peak_accel(a0, v0, hi) > limit:  # the peak falls towards |a0| as T grows
        lo, hi = hi, hi * 2.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _peak_accel(a0, v0, mid) > limit:
            lo = mid
        else:
            hi = mid
    return hi


class HoldRamp:
    """Quartic minimum-jerk stop from ``(r_m, dr_m_s, ddr_m_s2)`` at ``t0_s`` (see module
    doc); same ``sample``/``in_blend``/``period_s`` surface as a trajectory."""

    def __init__(
        self,
        r_m: float,
        dr_m_s: float,
        ddr_m_s2: float,
        t0_s: float,
        max_decel_m_s2: float,
        min_duration_s: float = 0.05,
    ) -> None:
        if not max_decel_m_s2 > 0.0:
            raise ValueError(f"HoldRamp: max_decel_m_s2 must be > 0, got {max_decel_m_s2!r}")
        if not min_duration_s > 0.0:
            raise ValueError(f"HoldRamp: min_duration_s must be > 0, got {min_duration_s!r}")
        duration = _ramp_duration(ddr_m_s2, dr_m_s, max_decel_m_s2, min_duration_s)
        self.t0_s = t0_s
        self.duration_s = duration
        self.t_end_s = t0_s + duration
        self.blend_s = 0.0
        self.period_s: float | None = None
        self._r0 = r_m
        self._v0 = dr_m_s
        self._a0 = ddr_m_s2
        self._c3 = -(2.0 * ddr_m_s2 / (3.0 * duration) + dr_m_s / duration**2)
        self._c4 = (dr_m_s + 0.5 * ddr_m_s2 * duration) / (2.0 * duration**3)
        self.target_m = r_m + 0.5 * dr_m_s * duration + ddr_m_s2 * duration**2 / 12.0

    def in_blend(self, t_s: float) -> bool:
        return False

    def done(self, t_s: float) -> bool:
        """True once the ramp has reached rest at :attr:`target_m`."""
        return t_s >= self.t_end_s

    def sample(self, t_s: float) -> tuple[float, float, float]:
        if t_s >= self.t_end_s:
            return self.target_m, 0.0, 0.0
        t = t_s - self.t0_s
        if t <= 0.0:
            return self._r0, self._v0, self._a0
        a0, c3, c4 = self._a0, self._c3, self._c4
        r = self._r0 + t * (self._v0 + t * (0.5 * a0 + t * (c3 + t * c4)))
        dr = self._v0 + t * (a0 + t * (3.0 * c3 + t * 4.0 * c4))
        ddr = a0 + t * (6.0 * c3 + t * 12.0 * c4)
        return r, dr, ddr
