"""Pole placement and sliding mode in closed loop with an ideal plant: the double
integrator ẍ = b·u + d discretised exactly under a held u (ZOH), against the analytic
solutions of the continuous closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from daemon.control.b_error import BLOCK
from daemon.control.controller import build_controller, parse_controller
from daemon.control.model import G_M_S2, SliderModel
from drivers.config_fields import Section


def controller(raw: dict, model: SliderModel):
    return build_controller(parse_controller(Section(raw, "exp.yaml", "controller")), model)


def zoh_step(x: float, v: float, a: float, dt: float) -> tuple[float, float]:
    """Exact double-integrator step under the constant acceleration a."""
    return x + dt * v + 0.5 * dt * dt * a, v + dt * a


def run_loop(ctrl, model, ref, x0, v0, dt, duration, accel_extra=0.0):
    """Perfect state measurement; returns t, e, ė, u, s arrays."""
    n = int(round(duration / dt))
    out = np.empty((n, 5))
    x, v = x0, v0
    ctrl.reset()
    for k in range(n):
        t = k * dt
        r, dr, ddr = ref(t)
        e, de = r - x, dr - v
        u = ctrl.update(e, de, ddr, dt)
        out[k] = (t, e, de, u, ctrl.s)
        x, v = zoh_step(x, v, model.b * u + model.d + accel_extra, dt)
    return out.T


def paper_ref(t):  # eq. 26
    w = math.pi
    return -0.2 - 0.2 * math.sin(w * t), -0.2 * w * math.cos(w * t), 0.2 * w * w * math.sin(w * t)


# -- pole placement ------------------------------------------------------------------
@pytest.mark.parametrize("model, gains", [
    (SliderModel(1.0, False), {"wn2": 15.0, "zeta": 1.0}),            # paper §V.B
    (SliderModel(4.5e-4, True), {"k1": 40.0, "k2": 5.0}),            # paper §VI, gravity
])
def test_pole_placement_error_follows_the_second_order_ode(model, gains):
    ctrl = controller({"type": "pole_placement", **gains}, model)
    k1, k2 = ctrl.k1, ctrl.k2
    x0, v0 = -0.15, 0.05
    e0 = paper_ref(0.0)[0] - x0
    de0 = paper_ref(0.0)[1] - v0
    a_cl = np.array([[0.0, 1.0], [-k1, -k2]])  # eq. 14

    def max_err(dt):
        t, e, de, _, _ = run_loop(ctrl, model, paper_ref, x0, v0, dt, 3.0)
        exact = np.array([expm(a_cl * s) @ [e0, de0] for s in t[::50]])
        return np.max(np.abs(e[::50] - exact[:, 0]))

    err_1 = max_err(1e-3)
    err_2 = max_err(5e-4)
    assert err_1 < 1e-2 * abs(e0)  # close to the continuous closed loop ...
    assert 1.8 < err_1 / err_2 < 2.2  # ... with a first-order (ZOH) discretisation error


def test_pole_placement_compensates_gravity_exactly_at_rest():
    model = SliderModel(4.5e-4, True)
    ctrl = controller({"type": "pole_placement", "k1": 40.0, "k2": 13.0}, model)
    u = ctrl.update(0.0, 0.0, 0.0, 1e-3)
    assert u == pytest.approx(4.5e-4 * G_M_S2)  # v = m·g: b·u + d = 0
    assert ctrl.s == 0.0 and ctrl.b_used == model.b


# -- sliding mode -------------------------------------------------------------------
def reaching(t, s):
    """First time s changes sign (or hits 0)."""
    flips = np.nonzero(np.sign(s[1:]) != np.sign(s[0]))[0]
    return t[flips[0] + 1]


def hold_ref(t):  # hold −0.2 m against gravity
    return -0.2, 0.0, 0.0


@pytest.mark.parametrize("model, lam, gain, e0, compensate, ref", [
    (SliderModel(1.0, False), 10.0, 1.0, 0.05, False, paper_ref),  # §V.B: C = [10, 1], K = 1
    # §VI: F = 0.0044, K = 0.0045, a held position: with K − |F| only 2 % of K, the
    # reaching time is sensitive to r⃛ acting inside a held tick, which a hold avoids
    (SliderModel(4.5e-4, True), 5.0, 0.0045, 0.01, False, hold_ref),
    (SliderModel(4.5e-4, True), 5.0, 0.0045, -0.01, False, hold_ref),
    (SliderModel(4.5e-4, True), 5.0, 0.0045, 0.01, True, hold_ref),
])
def test_sliding_mode_reaches_the_surface_then_slides_with_pole_minus_lambda(
    model, lam, gain, e0, compensate, ref
):
    ctrl = controller({"type": "sliding_mode", "pole": lam, "gain": gain,
                       "compensate_gravity": compensate}, model)
    dt = 1e-4
    ref0 = ref(0.0)
    t, e, de, u, s = run_loop(ctrl, model, ref, ref0[0] - e0, ref0[1], dt, 1.5)
    b, f = model.b, model.d / model.b  # F = B⁺·D·d (eq. 15)
    s0 = (lam * e0) / b
    assert s[0] == pytest.approx(s0)
    # ṡ = −K·sign(s) − F (continuous): a straight line to 0
    f_left = 0.0 if compensate else f
    slope = -gain * math.copysign(1.0, s0) - f_left
    t_r = -s0 / slope
    assert t_r <= abs(s0) / (gain - abs(f_left)) + 1e-12  # the Lyapunov bound (eq. 21)
    assert reaching(t, s) == pytest.approx(t_r, abs=2 * dt)
    # on the surface: |λe + ė| ≤ b·(K + |F|)·dt (one tick of chattering), and e decays
    # with the sliding pole: e(t) ≈ e(t_r)·exp(−λ(t − t_r))
    k_r = int(np.searchsorted(t, t_r)) + 2
    chatter = b * (gain + abs(f_left)) * dt
    assert np.max(np.abs(lam * e[k_r:] + de[k_r:])) <= 1.01 * chatter
    predicted = e[k_r] * np.exp(-lam * (t[k_r:] - t[k_r]))
    assert np.max(np.abs(e[k_r:] - predicted)) <= chatter / lam


def test_sliding_mode_sign_pushes_toward_the_surface():
    model = SliderModel(1.0, False)
    ctrl = controller({"type": "sliding_mode", "pole": 10.0, "gain": 2.0}, model)
    # with ė = r̈ = 0 the equivalent control is 0; the switching term's sign is s's
    assert ctrl.update(0.01, 0.0, 0.0, 1e-3) == 2.0 and ctrl.s == pytest.approx(0.1)
    assert ctrl.update(-0.01, 0.0, 0.0, 1e-3) == -2.0
    assert ctrl.update(0.0, 0.0, 0.0, 1e-3) == 0.0  # sign(0) = 0


def test_boundary_layer_settles_at_the_quasi_static_offset():
    """Inside the layer ṡ = −(K/φ)·s − F, so s → −F·φ/K (≠ 0 with gravity uncompensated)."""
    model = SliderModel(4.5e-4, True)
    gain, phi = 0.0045, 2e-5
    ctrl = controller({"type": "sliding_mode", "pole": 5.0, "gain": gain,
                       "boundary_layer": phi}, model)
    _, _, _, _, s = run_loop(ctrl, model, lambda t: (0.0, 0.0, 0.0), -0.002, 0.0, 1e-3, 6.0)
    f = model.d / model.b
    assert s[-1] == pytest.approx(-f * phi / gain, rel=1e-3)
    assert np.all(np.abs(np.diff(np.sign(s[-1000:]))) == 0)  # no chattering inside


# -- b error (paper §V.B.1) ----------------------------------------------------------
def test_b_error_stream_is_the_seeded_normal_sequence_and_restarts_on_reset():
    model = SliderModel(1.0, False)
    ctrl = controller({"type": "pole_placement", "k1": 15.0, "k2": 8.0,
                       "b_error": {"relative_std": 0.5, "seed": 7}}, model)
    n = BLOCK + 1000  # crosses a refill
    zeta = np.random.Generator(np.random.PCG64(7)).standard_normal(n)
    expected = model.b * np.maximum(1.0 + 0.5 * zeta, 0.1)
    for _ in range(2):  # the second pass after reset() repeats the first exactly
        ctrl.reset()
        got = []
        for _k in range(n):
            u = ctrl.update(0.01, 0.02, 0.3, 1e-3)
            got.append(ctrl.b_used)
            assert type(u) is float and type(ctrl.b_used) is float
            assert u * ctrl.b_used == pytest.approx(0.3 + 15.0 * 0.01 + 8.0 * 0.02)
        np.testing.assert_array_equal(got, expected)
    assert (1.0 + 0.5 * zeta < 0.1).any()  # the floor was exercised


def test_sliding_mode_uses_b_bar_in_surface_and_law():
    model = SliderModel(2.0, False)
    ctrl = controller({"type": "sliding_mode", "pole": 4.0, "gain": 0.5,
                       "b_error": {"relative_std": 0.3, "seed": 3}}, model)
    zeta = np.random.Generator(np.random.PCG64(3)).standard_normal(5)
    for z in zeta:
        u = ctrl.update(0.02, -0.01, 0.7, 1e-3)
        b_bar = 0.5 * max(1 + 0.3 * z, 0.1)
        assert ctrl.b_used == b_bar
        assert ctrl.s == pytest.approx((4.0 * 0.02 - 0.01) / b_bar)
        assert u == pytest.approx((4.0 * -0.01 + 0.7) / b_bar + 0.5)
