"""Tuning (paper §V): the paper's numbers, and property tests on random models: the
closed-loop error poles of the built controllers equal the requested ones, C·B = 1,
the sliding dynamics have the pole −λ."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from daemon.control.controller import (
    PolePlacementConfig,
    SlidingModeConfig,
    build_controller,
)
from daemon.control.model import G_M_S2, SliderModel
from daemon.control.tuning import TuningError, format_tuning, tune, tuning_to_dict
from drivers.errors import ConfigError

A = np.array([[0.0, 1.0], [0.0, 0.0]])


def test_paper_simulation_numbers():
    """§V.B: m = 1 kg, ωn² = 15, ξ = 1, λ = 10 → k1 = 15, k2 = 7.746 (the paper rounds
    to 8), C = [10, 1]; no disturbance."""
    t = tune(1.0, wn2=15.0, zeta=1.0, pole=10.0)
    assert t.k1 == pytest.approx(15.0)
    assert round(t.k2, 3) == 7.746
    assert t.C == pytest.approx((10.0, 1.0))
    assert t.F == 0.0
    # the paper's K = 1 is a 1 m/s² margin on the slider of 1 kg
    assert tune(1.0, wn2=15.0, zeta=1.0, pole=10.0, margin_m_s2=1.0).K == pytest.approx(1.0)


def test_paper_rig_numbers():
    """§VI: m = 4.5e-4 kg, ωn² = 40, ξ = 1, λ = 5, |d| = g → k1 = 40, k2 ≈ 12.65 (the
    paper: ≈ 13), C = [0.00225, 0.00045] (printed 0.0023, 0.0005), F = 0.0044, K = 0.0045."""
    t = tune(4.5e-4, wn2=40.0, zeta=1.0, pole=5.0, disturbance_m_s2=G_M_S2)
    assert t.k1 == pytest.approx(40.0)
    assert round(t.k2, 2) == 12.65
    assert t.C == pytest.approx((0.00225, 0.00045))
    assert round(t.F, 4) == 0.0044
    assert round(t.K, 4) == 0.0045 and t.K > t.F
    assert t.b == pytest.approx(2222.22, abs=0.01)  # eq. 33


def test_wn_and_wn2_forms_agree():
    a = tune(2.0, wn2=49.0, zeta=0.7, pole=3.0)
    b = tune(2.0, wn=7.0, zeta=0.7, pole=3.0)
    assert (a.k1, a.k2) == pytest.approx((b.k1, b.k2))


@pytest.mark.parametrize("seed", range(40))
def test_random_models_get_the_requested_poles(seed):
    rng = np.random.default_rng(seed)
    mass = 10 ** rng.uniform(-4, 1)
    wn = 10 ** rng.uniform(-0.5, 2)
    zeta = rng.uniform(0.1, 3.0)
    lam = 10 ** rng.uniform(-1, 2)
    t = tune(mass, wn=wn, zeta=zeta, pole=lam, disturbance_m_s2=rng.uniform(0, 10))
    requested = np.sort_complex(np.roots([1.0, 2 * zeta * wn, wn * wn]))

    # pole placement: the controller the loop builds, in closed loop with ẍ = b·u + d.
    # With r̈ = 0: ë = −(b·u + d), linear in (e, ė); read its matrix off the controller.
    model = SliderModel(mass, True)
    pp = build_controller(PolePlacementConfig(k1=t.k1, k2=t.k2), model)

    def ddot_e(e, de):
        return -(model.b * pp.update(e, de, 0.0, 1e-3) + model.d)

    row = [ddot_e(1.0, 0.0) - ddot_e(0.0, 0.0), ddot_e(0.0, 1.0) - ddot_e(0.0, 0.0)]
    assert ddot_e(0.0, 0.0) == pytest.approx(0.0, abs=1e-9)  # gravity compensated
    closed = np.sort_complex(np.linalg.eigvals(np.array([[0.0, 1.0], row])))
    assert closed == pytest.approx(requested, rel=1e-6, abs=1e-9)
    assert np.sort_complex(np.array(t.error_poles)) == pytest.approx(requested, rel=1e-6)

    # sliding surface: C·B = 1 and the sliding dynamics (I − B·C)·A have {0, −λ}
    b_col = np.array([[0.0], [model.b]])
    c_row = np.array([t.C])
    assert (c_row @ b_col).item() == pytest.approx(1.0)
    sliding = np.sort(np.linalg.eigvals((np.eye(2) - b_col @ c_row) @ A).real)
    assert sliding == pytest.approx([-lam, 0.0], abs=1e-9 * max(1.0, lam))
    # the SMC the loop builds evaluates s = C·E with that C
    smc = build_controller(SlidingModeConfig(pole=lam, gain=t.K), model)
    smc.update(0.3, -0.2, 0.0, 1e-3)
    assert smc.s == pytest.approx(t.C[0] * 0.3 + t.C[1] * -0.2)
    assert t.K == pytest.approx(t.F + t.margin_m_s2 * mass)


@pytest.mark.parametrize("kwargs, message", [
    ({"mass_kg": 0.0}, "tune: mass_kg: must be a finite number > 0, got 0.0"),
    ({"mass_kg": math.inf}, "tune: mass_kg: must be a finite number > 0, got inf"),
    ({"wn": 3.0}, "tune: wn2: give exactly one of wn2 and wn, got 'both'"),
    ({"wn2": None}, "tune: wn2: give exactly one of wn2 and wn, got 'neither'"),
    ({"zeta": 0.0}, "tune: zeta: must be a finite number > 0, got 0.0"),
    ({"pole": -5.0}, "tune: pole: must be > 0: it is the magnitude λ of the sliding pole −λ "
                     "(a pole the paper writes as 'λ = -5' is pole 5), got -5.0"),
    ({"disturbance_m_s2": -9.81},
     "tune: disturbance_m_s2: must be a number >= 0 (the bound |d|), got -9.81"),
    ({"margin_m_s2": -1.0}, "tune: margin_m_s2: must be a finite number >= 0, got -1.0"),
])
def test_bad_inputs_are_explained_before_computing(kwargs, message):
    args = {"mass_kg": 1.0, "wn2": 15.0, "zeta": 1.0, "pole": 10.0, **kwargs}
    with pytest.raises(TuningError) as info:
        tune(**args)
    assert str(info.value) == message
    assert isinstance(info.value, ConfigError) and isinstance(info.value, ValueError)


def test_report_and_json():
    t = tune(4.5e-4, wn2=40.0, zeta=1.0, pole=5.0, disturbance_m_s2=G_M_S2)
    text = format_tuning(t)
    for fragment in ("k1 = 40", "k2 = 12.6491", "C = [0.00225, 0.00045]", "F = |d|/b = 0.0044145 N",
                     "K = (|d| + margin)/b = 0.0045045 N",
                     "controller: {type: sliding_mode, pole: 5, gain: 0.0045045}"):
        assert fragment in text, fragment
    data = json.loads(json.dumps(tuning_to_dict(t)))
    assert data["k1"] == pytest.approx(40.0) and data["C"] == pytest.approx([0.00225, 0.00045])
    assert np.array(data["error_poles"]) == pytest.approx(np.array([[-math.sqrt(40), 0.0]] * 2))
    assert data["F"] == pytest.approx(0.0044145) and data["K"] == pytest.approx(0.0045045)
