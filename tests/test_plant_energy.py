"""The integrated crank plant against energy: conservation without torque or friction,
the work–energy theorem under a constant torque, dissipation with friction."""

from __future__ import annotations

import math

import pytest
from test_mechanism_bodies import QS, inverted, whitworth

from drivers.loopback import DEFAULT_SUBSTEP_S
from drivers.plant import CrankPlant, Friction

CASES = {
    # (mechanism, q0, dq0): full turns through both dead points, and a swing in the
    # gravity well that never turns over
    "whitworth_turning": (whitworth, -1.5, 6.0),
    "whitworth_swinging": (whitworth, -1.0, 0.5),
    "inverted_turning": (inverted, 0.3, 25.0),
    "inverted_swinging": (inverted, 0.3, 2.0),
}


def _run(plant: CrankPlant, seconds: float, torque: float = 0.0, every: int = 20):
    """(energy, q) every ``every`` substeps."""
    out = [(plant.energy_j(), plant.q_rad)]
    for _ in range(round(seconds / plant.substep_s) // every):
        plant.advance(every, torque)
        out.append((plant.energy_j(), plant.q_rad))
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_energy_is_conserved_without_torque_or_friction(case: str) -> None:
    make, q0, dq0 = CASES[case]
    mech = make()
    plant = CrankPlant(mech, Friction(), DEFAULT_SUBSTEP_S)
    plant.set_state(q0, dq0)
    trace = _run(plant, 10.0)
    energies = [e for e, _ in trace]
    # the energy being exchanged sets the scale (V's zero level is arbitrary)
    kinetic_max = max(e - mech.potential(q) for e, q in trace)
    drift = max(abs(e - energies[0]) for e in energies) / kinetic_max
    assert drift <= 1e-6, drift
    turns = abs(trace[-1][1] - q0) / (2 * math.pi)
    assert (turns > 2) == case.endswith("turning")      # the case does what it says


@pytest.mark.parametrize("make", [whitworth, inverted])
def test_constant_torque_does_work_tau_times_delta_q(make) -> None:
    """From rest at mid-stroke, a torque 5 % above the largest gravity torque turns
    the crank over; E(t) − E(0) = τ·(q(t) − q0) over a turn and a quarter (the
    inverted rig, light as it is, reaches 80 rad/s: RK4 at 0.5 ms holds 4e-8)."""
    mech = make()
    plant = CrankPlant(mech, Friction(), DEFAULT_SUBSTEP_S)
    q0 = sum(mech.rising_arc()) / 2
    plant.set_state(q0, 0.0)
    torque = 1.05 * max(abs(mech.potential_slope(q)) for q in QS)
    e0 = plant.energy_j()
    while plant.q_rad - q0 < 1.25 * 2 * math.pi:     # past both dead points
        plant.advance(20, torque)
        work = torque * (plant.q_rad - q0)
        assert plant.energy_j() - e0 == pytest.approx(work, rel=1e-6, abs=1e-12)
        assert plant.q_rad > q0 - math.pi          # never falls back over a turn


@pytest.mark.parametrize("make", [whitworth, inverted])
def test_friction_only_removes_energy(make) -> None:
    mech = make()
    friction = Friction(slider_viscous_n_s_per_m=0.5, slider_coulomb_n=0.05,
                        crank_viscous_nm_s_per_rad=1e-3, crank_coulomb_nm=1e-3)
    plant = CrankPlant(mech, friction, DEFAULT_SUBSTEP_S)
    plant.set_state(0.3, 8.0)
    previous = plant.energy_j()
    for _ in range(400):
        plant.advance(5, 0.0)
        now = plant.energy_j()
        assert now <= previous + 1e-12
        previous = now
    assert previous < plant.energy_j() + 1.0        # finite
    # and the rate matches the friction power −τ_f·q̇ (to first order in the step)
    q, dq = plant.state
    lost = friction.torque_nm(dq, mech.rho_x(q)) * dq
    e_before = plant.energy_j()
    plant.advance(1, 0.0)
    rate = (plant.energy_j() - e_before) / plant.substep_s
    assert rate == pytest.approx(-lost, rel=0.05, abs=1e-9)
