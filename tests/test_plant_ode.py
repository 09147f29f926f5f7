"""The fixed-step RK4 at the default substep against scipy's adaptive DOP853 at tight
tolerance on the same ODE, and the integrator's bit-for-bit determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_mechanism_bodies import inverted, whitworth

from drivers.loopback import DEFAULT_SUBSTEP_S
from drivers.plant import CrankPlant, Friction

FRICTION = {
    "whitworth": Friction(slider_viscous_n_s_per_m=2.0, slider_coulomb_n=1.0,
                          crank_viscous_nm_s_per_rad=0.01, crank_coulomb_nm=0.05),
    "inverted": Friction(slider_viscous_n_s_per_m=0.1, slider_coulomb_n=0.04,
                         crank_coulomb_nm=1e-3),
}
MAKE = {"whitworth": whitworth, "inverted": inverted}


HOLD_S = 0.01


def _torque(mech, q: float, dq: float, t: float) -> float:
    """A computed-torque PD law (gravity and inertia from the model) that sweeps the
    crank ±0.4 rad about mid-stroke at 1 Hz — the kind of motion an experiment makes.
    The test evaluates it on the reference state and feeds the same held torque to
    both integrators."""
    q_mid = sum(mech.rising_arc()) / 2
    q_ref = q_mid + 0.4 * math.sin(2 * math.pi * t)
    return mech.potential_slope(q) + mech.inertia(q) * (400.0 * (q_ref - q) - 40.0 * dq)


@pytest.mark.parametrize("name", sorted(MAKE))
@pytest.mark.parametrize("with_friction", [False, True])
def test_rk4_at_default_substep_matches_solve_ivp(name: str, with_friction: bool) -> None:
    mech = MAKE[name]()
    friction = FRICTION[name] if with_friction else Friction()
    plant = CrankPlant(mech, friction, DEFAULT_SUBSTEP_S)
    q0 = sum(mech.rising_arc()) / 2
    plant.set_state(q0, 0.0)
    state = np.array([q0, 0.0])
    per_hold = round(HOLD_S / DEFAULT_SUBSTEP_S)
    # ~1e-10 without friction. With it, each velocity reversal crosses the steep part
    # of tanh (slope F_c/v_s, here λ·h ≈ 0.5) in a few substeps: ~2e-6 m for the
    # Whitworth's 1 N on 1 kg, a tenth of an encoder count (docs/mechanisms.md)
    tol = 1e-5 if with_friction else 1e-8
    swept = []
    for k in range(round(2.0 / HOLD_S)):
        torque = _torque(mech, state[0], state[1], k * HOLD_S)
        sol = solve_ivp(lambda _t, y, tau=torque: (y[1], plant.acceleration(y[0], y[1], tau)),
                        (0.0, HOLD_S), state, method="DOP853", rtol=1e-12, atol=1e-13)
        assert sol.success
        state = sol.y[:, -1]
        plant.advance(per_hold, torque)
        assert plant.q_rad == pytest.approx(state[0], abs=tol)
        assert mech.position(plant.q_rad) == pytest.approx(mech.position(state[0]), abs=tol)
        assert plant.dq_rad_s == pytest.approx(state[1], abs=100 * tol)
        swept.append(plant.q_rad)
    assert max(swept) - min(swept) > 0.6          # it swept the arc


def test_same_inputs_give_the_same_bits() -> None:
    """No adaptive step, no clock: two plants fed alike agree exactly, and splitting a
    span into calls changes nothing."""
    mech = whitworth()
    a = CrankPlant(mech, FRICTION["whitworth"], DEFAULT_SUBSTEP_S)
    b = CrankPlant(whitworth(), FRICTION["whitworth"], DEFAULT_SUBSTEP_S)
    for plant in (a, b):
        plant.set_state(-1.4, 0.3)
    for k in range(500):
        torque = 0.8 * math.sin(k * 0.01)
        a.advance(4, torque)
        for _ in range(4):
            b.advance(1, torque)
    assert a.state == b.state
