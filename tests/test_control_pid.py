"""The paper's PID (eq. 32) on its linearised plant (eq. 31), against a continuous
reference simulation by python-control; the derivative filter's stability; anti-windup."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.linalg import expm

from daemon.control.controller import build_controller, parse_controller
from daemon.control.model import SliderModel
from drivers.config_fields import Section

# paper §VI
KP, KI, KD, N = 15.344, 1.097, 48.006, 1391.169
A_LIN, G_LIN = 0.0281396, 0.253427  # eq. 31: ÿ = −A·y + G·w


def pid(limit: float = 1e9, **gains):
    raw = {"type": "pid", "kp": KP, "ki": KI, "kd": KD, "n": N,
           "output_limit": limit, **gains}
    cfg = parse_controller(Section(raw, "exp.yaml", "controller"))
    return build_controller(cfg, SliderModel(1.0, False))


def reference(t):
    # eq. 30's sine about the linearisation point (eq. 31 is in deviations), from rest
    return 0.03 * np.sin(np.pi * t / 2)


def discrete_run(dt: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([[0.0, 1.0], [-A_LIN, 0.0]])
    b = np.array([0.0, G_LIN])
    # exact ZOH: expm of the augmented matrix [[A, B], [0, 0]]
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = a, b
    phi = expm(aug * dt)
    ad, bd = phi[:2, :2], phi[:2, 2]
    ctrl = pid()
    ctrl.reset()
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    y = np.empty(n)
    state = np.zeros(2)
    for k in range(n):
        y[k] = state[0]
        w = ctrl.update(float(reference(t[k]) - state[0]), 0.0, 0.0, dt)
        state = ad @ state + bd * w
    return t, y


def continuous_run(duration: float) -> tuple[np.ndarray, np.ndarray]:
    s = control.tf("s")
    plant = G_LIN / (s**2 + A_LIN)
    controller = KP + KI / s + KD * N * s / (s + N)
    loop = control.feedback(controller * plant, 1)
    t = np.arange(0.0, duration, 5e-5)
    response = control.forced_response(loop, T=t, U=reference(t))
    return t, np.asarray(response.outputs)


def test_pid_matches_the_continuous_closed_loop_with_first_order_error():
    duration = 8.0
    t_c, y_c = continuous_run(duration)
    errors = []
    for dt in (1e-3, 5e-4):
        t_d, y_d = discrete_run(dt, duration)
        y_ref = np.interp(t_d, t_c, y_c)
        errors.append(np.max(np.abs(y_d - y_ref)))
    amplitude = np.max(np.abs(y_c))
    assert amplitude > 0.025  # it tracks the 0.03 m sine
    assert errors[0] < 0.005 * amplitude
    assert 1.7 < errors[0] / errors[1] < 2.3


@pytest.mark.parametrize("dt", [1e-3, 2.16e-3])  # N·dt = 1.39 (1 kHz) and 3.0 (skipped ticks)
def test_filtered_derivative_of_a_ramp_rises_monotonically_to_kd_times_slope(dt):
    """Continuous: D = Kd·a·(1 − e^{−N·t}). Forward Euler would alternate (N·dt > 1) or
    diverge (N·dt > 2); backward Euler's pole 1/(1 + N·dt) is in (0, 1)."""
    ctrl = pid(kp=0.0, ki=0.0)
    slope = 0.01
    d = [0.0]
    ctrl.update(0.0, 0.0, 0.0, dt)
    for k in range(1, 200):
        ctrl.update(slope * k * dt, 0.0, 0.0, dt)
        d.append(ctrl.d_term)
    d = np.array(d)
    assert np.all(np.diff(d) >= -1e-12)  # (rounding once converged)
    assert d[-1] == pytest.approx(KD * slope, rel=1e-9)


def test_first_tick_has_no_derivative_kick_and_terms_add_up():
    ctrl = pid()
    u = ctrl.update(0.1, 0.0, 0.0, 1e-3)
    assert ctrl.d_term == 0.0
    assert ctrl.p_term == pytest.approx(KP * 0.1) and ctrl.i_term == pytest.approx(KI * 1e-4)
    u = ctrl.update(0.12, 0.0, 0.0, 1e-3)
    assert u == sum(ctrl.components) and not ctrl.saturated
    assert ctrl.s == 0.0 and ctrl.b_used != ctrl.b_used  # NaN: the PID has no b


def test_clamping_anti_windup_holds_the_integrator_and_recovers_at_once():
    dt = 1e-3
    ctrl = pid(limit=1.0, kp=0.5, ki=1.0, kd=0.0)
    naive_i = 0.0
    for _ in range(2000):  # 2 s at e = 1: p + i passes the limit at t = 0.5 s
        u = ctrl.update(1.0, 0.0, 0.0, dt)
        naive_i += dt
    assert u == 1.0 and ctrl.saturated
    assert ctrl.i_term == pytest.approx(0.5, abs=1e-12)  # held where u met the limit
    assert naive_i == pytest.approx(2.0)  # (a plain integrator would be here)
    u = ctrl.update(-0.2, 0.0, 0.0, dt)  # the error reverses: out of saturation at once
    assert u == pytest.approx(-0.1 + 0.5 - 0.2 * dt, abs=1e-12) and not ctrl.saturated
    for _ in range(1000):
        u = ctrl.update(-0.2, 0.0, 0.0, dt)
    assert u == pytest.approx(-0.1 + 0.5 - 0.2 * 1.001, abs=1e-9)  # integrates back


def test_reset_restarts_bit_for_bit():
    ctrl = pid()
    seq = [0.01 * np.sin(0.3 * k) for k in range(500)]
    first = [ctrl.update(float(e), 0.0, 0.0, 1e-3) for e in seq]
    ctrl.reset()
    second = [ctrl.update(float(e), 0.0, 0.0, 1e-3) for e in seq]
    assert first == second
