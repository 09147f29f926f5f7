"""The reduced dynamics against an independent formulation: the same chain as a
constrained multibody system.

Five free planar bodies (crank, block, slotted link, coupler, slider), each with its
centre-of-mass coordinates and angle, a constant diagonal mass matrix, and 14 joint
constraints (revolutes, the block in the slot, the slider on its line) enforced by
Lagrange multipliers at acceleration level (Nikravesh's formulation):

    [ M   Φzᵀ ] [ z̈ ]   [ F ]
    [ Φz  0   ] [ −λ] = [ γ ],     γ = −(Φz·ż)z·ż

integrated with scipy's DOP853 at tight tolerance. It shares nothing with the reduced
model but the geometry of the module docstrings: no M(q), no ρ, no chain code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_mechanism_bodies import d_dq, inverted, link_params, poses, unwrap_near, whitworth

from drivers.mechanisms import InvertedWhitworth
from drivers.plant import CrankPlant, Friction

NB = 5                      # bodies: crank, block, slotted link, coupler, slider
CRANK, BLOCK, SLOT, COUPLER, SLIDER = range(NB)


class Multibody:
    """The chain as bodies and joints, in the world frame of the mechanism's docs."""

    def __init__(self, mech, friction: Friction, torque_nm: float) -> None:
        g, lk = mech.geometry, mech.links
        self.inverted = isinstance(mech, InvertedWhitworth)
        self.o2 = np.array([g.r1_m, 0.0] if self.inverted else [0.0, g.r1_m])
        self.g, self.h = g, g.h_m
        self.c2, self.c4, self.c5 = lk.crank.com_m, lk.slotted_link.com_m, lk.coupler.com_m
        params = link_params(mech)
        self.mass = np.repeat([m for m, _ in params], 3).astype(float)
        self.mass[2::3] = [max(j, 0.0) for _, j in params]
        self.gravity = lk.gravity_m_s2
        self.friction, self.torque = friction, torque_nm
        self._kkt = np.zeros((3 * NB + 14, 3 * NB + 14))
        self._kkt[:3 * NB, :3 * NB] = np.diag(self.mass)

    # Every joint point lies on a link's axis: body i's point at distance s from its
    # centre of mass along the link, P = r_i + s·(cos φ_i, sin φ_i). Its rows of Φz are
    # [I₂ | s·(−sin φ_i, cos φ_i)] and its γ = s·φ̇_i²·(cos φ_i, sin φ_i).
    def constraints(self, z, zd):
        """(Φ, Φz, γ) for the 14 joint equations (plain floats: this runs ~10⁴ times)."""
        g = self.g
        zl, zdl = z.tolist(), zd.tolist()
        jac = np.zeros((14, 3 * NB))
        phi: list[float] = []
        gamma: list[float] = []
        row = 0

        def joint(i: int, s: float, j: int | None, s_j: float, fixed=(0.0, 0.0)) -> None:
            """point s on body i == point s_j on body j (or the fixed point)."""
            nonlocal row
            terms = [(i, s, 1.0)] + ([(j, s_j, -1.0)] if j is not None else [])
            px, py, gx, gy = -fixed[0], -fixed[1], 0.0, 0.0
            for body, dist, sign in terms:
                ang, dang = zl[3 * body + 2], zdl[3 * body + 2]
                c, sn = math.cos(ang), math.sin(ang)
                px += sign * (zl[3 * body] + dist * c)
                py += sign * (zl[3 * body + 1] + dist * sn)
                gx += sign * dist * dang * dang * c
                gy += sign * dist * dang * dang * sn
                jac[row, 3 * body] = sign
                jac[row + 1, 3 * body + 1] = sign
                jac[row, 3 * body + 2] = -sign * dist * sn
                jac[row + 1, 3 * body + 2] = sign * dist * c
            phi.extend((px, py))
            gamma.extend((gx, gy))
            row += 2

        joint(CRANK, -self.c2, None, 0.0, fixed=tuple(self.o2))       # crank on O2
        joint(CRANK, g.r2_m - self.c2, BLOCK, 0.0)                    # pin A
        joint(SLOT, -self.c4, None, 0.0)                              # slotted link on O4
        joint(SLOT, g.r4_m - self.c4, COUPLER, -self.c5)              # pin B
        joint(COUPLER, g.r5_m - self.c5, SLIDER, 0.0)                 # slider pin
        # the block turns with the slotted link, and its centre stays on the slot's line
        # through O4: n(φ4)·r3 = 0, n = (−sin φ4, cos φ4), e = (cos φ4, sin φ4)
        phi4, dphi4 = zl[3 * SLOT + 2], zdl[3 * SLOT + 2]
        ex, ey = math.cos(phi4), math.sin(phi4)
        x3, y3, dx3, dy3 = zl[3 * BLOCK], zl[3 * BLOCK + 1], zdl[3 * BLOCK], zdl[3 * BLOCK + 1]
        jac[10, 3 * BLOCK + 2], jac[10, 3 * SLOT + 2] = 1.0, -1.0
        jac[11, 3 * BLOCK], jac[11, 3 * BLOCK + 1] = -ey, ex
        jac[11, 3 * SLOT + 2] = -(ex * x3 + ey * y3)
        phi += [zl[3 * BLOCK + 2] - phi4, -ey * x3 + ex * y3]
        gamma += [0.0, 2.0 * dphi4 * (ex * dx3 + ey * dy3) + dphi4 * dphi4 * (-ey * x3 + ex * y3)]
        # the slider on its line, not turning
        across = 3 * SLIDER + (0 if self.inverted else 1)
        jac[12, across], jac[13, 3 * SLIDER + 2] = 1.0, 1.0
        phi += [zl[across] - self.h, zl[3 * SLIDER + 2]]
        gamma += [0.0, 0.0]
        return np.array(phi), jac, np.array(gamma)

    def forces(self, zd) -> np.ndarray:
        f = np.zeros(3 * NB)
        f[1::3] = -self.mass[0::3] * self.gravity          # weight, along −Y
        fr = self.friction
        dq = zd[3 * CRANK + 2]
        f[3 * CRANK + 2] = (self.torque - fr.crank_viscous_nm_s_per_rad * dq
                            - fr.crank_coulomb_nm * math.tanh(dq / fr.crank_smoothing_rad_s))
        along = 3 * SLIDER + (1 if self.inverted else 0)
        v = zd[along]
        f[along] -= (fr.slider_viscous_n_s_per_m * v
                     + fr.slider_coulomb_n * math.tanh(v / fr.slider_smoothing_m_s))
        return f

    def rhs(self, _t: float, y: np.ndarray) -> np.ndarray:
        z, zd = y[:3 * NB], y[3 * NB:]
        _, jac, gamma = self.constraints(z, zd)
        kkt = self._kkt
        kkt[:3 * NB, 3 * NB:] = jac.T
        kkt[3 * NB:, :3 * NB] = jac
        sol = np.linalg.solve(kkt, np.concatenate([self.forces(zd), gamma]))
        return np.concatenate([zd, sol[:3 * NB]])


def _initial(mech, body: Multibody, q0: float, dq0: float) -> np.ndarray:
    z = np.array(poses(mech, q0)).ravel()

    def flat(qq: float) -> np.ndarray:
        p = np.array(poses(mech, qq))
        p[:, 2] = unwrap_near(p[:, 2], z.reshape(NB, 3)[:, 2])
        return p.ravel()

    zd = d_dq(flat, q0, h=1e-4) * dq0
    phi, jac, _ = body.constraints(z, zd)
    assert np.abs(phi).max() < 1e-12           # the position solution closes every joint
    zd -= np.linalg.pinv(jac) @ (jac @ zd)     # remove the finite difference's residue
    return np.concatenate([z, zd])


FRICTION_W = Friction(slider_viscous_n_s_per_m=0.8, slider_coulomb_n=0.3,
                      slider_smoothing_m_s=0.05, crank_viscous_nm_s_per_rad=0.1,
                      crank_coulomb_nm=0.02)
FRICTION_I = Friction(slider_viscous_n_s_per_m=0.3, slider_coulomb_n=0.01,
                      slider_smoothing_m_s=0.05, crank_viscous_nm_s_per_rad=3e-3,
                      crank_coulomb_nm=2e-4)
CASES = {
    # (mechanism, q0, dq0, torque, friction): swings in the gravity well, and driven
    # turns through both dead points with every friction term on
    "whitworth_swing": (whitworth, -1.2, 3.0, 0.0, Friction()),
    "whitworth_driven": (whitworth, -1.5, 4.0, 1.0, FRICTION_W),
    "inverted_swing": (inverted, 0.3, 3.0, 0.0, FRICTION_I),
    "inverted_driven": (inverted, 0.3, 5.0, 0.2, FRICTION_I),
}
#: fine enough that the comparison checks the model, not RK4 (test_plant_ode.py checks
#: the default substep against solve_ivp on the same ODE)
SUBSTEP_S = 1e-4


@pytest.mark.parametrize("case", sorted(CASES))
def test_reduced_model_matches_constrained_multibody(case: str) -> None:
    make, q0, dq0, torque, friction = CASES[case]
    mech = make()
    body = Multibody(mech, friction, torque)
    sample_s = np.linspace(0.0, 2.0, 21)
    sol = solve_ivp(body.rhs, (0.0, 2.0), _initial(mech, body, q0, dq0), method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=sample_s)
    assert sol.success, sol.message
    plant = CrankPlant(mech, friction, SUBSTEP_S)
    plant.set_state(q0, dq0)
    slider_axis = 3 * SLIDER + (1 if body.inverted else 0)
    speed_scale = np.abs(sol.y[3 * NB + 3 * CRANK + 2]).max()
    excursion = 0.0
    for k in range(len(sample_s)):
        if k:
            plant.advance(round(0.1 / SUBSTEP_S), torque)
        y = sol.y[:, k]
        x_multibody = y[slider_axis] + mech.geometry.offset_m
        assert plant.q_rad == pytest.approx(y[3 * CRANK + 2], abs=1e-6), (k, case)
        assert plant.x_m == pytest.approx(x_multibody, abs=1e-6), (k, case)
        assert plant.dq_rad_s == pytest.approx(y[3 * NB + 3 * CRANK + 2],
                                               abs=1e-6 * speed_scale), (k, case)
        phi, _, _ = body.constraints(y[:3 * NB], y[3 * NB:])
        assert np.abs(phi).max() < 1e-8           # the reference itself stayed on the chain
        excursion = max(excursion, abs(plant.q_rad - q0))
    assert excursion > 1.0                         # and the motion was not trivial
