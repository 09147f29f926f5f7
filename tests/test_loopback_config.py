"""``driver:`` validation for the loopback: every bad value is a ConfigError naming the
file, the key path, what was expected and what was found — before anything runs."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from drivers import driver_from_config
from drivers.config_fields import Section
from drivers.errors import ConfigError

RIG = Path(__file__).resolve().parent.parent / "config" / "rig"
DELETE = object()


def _raw(name: str) -> dict:
    return yaml.safe_load((RIG / f"{name}_sim.yaml").read_text())["driver"]


LINEAR = {"type": "loopback", "mechanism": "linear", "linear": {"a": -0.0281396, "b": 0.253427}}
RACK = {"type": "loopback", "mechanism": "rack_pinion", "geometry": {"radius_m": 0.02},
        "links": {"crank": {"inertia_kg_m2": 1e-4}, "slider": {"mass_kg": 1.0}},
        "motor": {"amplifier_gain_a_per_v": 1.0, "torque_constant_nm_per_a": 0.1}}


def _build(raw: dict, changes: dict):
    raw = copy.deepcopy(raw)
    for path, value in changes.items():
        *parents, leaf = path.split(".")
        node = raw
        for key in parents:
            node = node.setdefault(key, {})
        if value is DELETE:
            node.pop(leaf, None)
        else:
            node[leaf] = value
    return driver_from_config(Section(raw, "rig.yaml", "driver"))


BAD = [
    # (base, changes, key path in the message, words the message must carry)
    ("whitworth", {"geometry.r1_m": 0.25}, "driver.geometry.r2_m", "must be > r1_m = 0.25"),
    ("whitworth", {"geometry.r5_m": 0.32}, "driver.geometry.r5_m", "reaches the slider line"),
    ("whitworth", {"geometry.h_m": 0.31}, "driver.geometry.r5_m", "r4_m + |h_m| = 0.61"),
    ("whitworth", {"geometry.r4_m": -0.3}, "driver.geometry.r4_m", "must be > 0"),
    ("whitworth", {"geometry.r1_m": DELETE}, "driver.geometry.r1_m", "is required"),
    ("whitworth", {"geometry.r1_m": "0.1"}, "driver.geometry.r1_m", "must be a number"),
    ("whitworth", {"geometry.y_offset_m": 0.0}, "driver.geometry.y_offset_m", "unknown key"),
    ("inverted_whitworth", {"geometry.x_offset_m": 0.0}, "driver.geometry.x_offset_m",
     "known here: h_m, r1_m, r2_m, r4_m, r5_m, y_offset_m"),
    ("whitworth", {"geometry": DELETE}, "driver.geometry", "is required"),
    ("whitworth", {"mechanism": "whitwoth"}, "driver.mechanism", "must be one of whitworth"),
    ("whitworth", {"substep": 0.001}, "driver.substep", "unknown key"),
    ("whitworth", {"substep_s": 1.5e-10}, "driver.substep_s", "whole number of nanoseconds"),
    ("whitworth", {"substep_s": 0.02}, "driver.substep_s", "must be <= 0.01"),
    ("whitworth", {"links.crank.inertia_kg_m2": DELETE}, "driver.links.crank.inertia_kg_m2",
     "is required"),
    ("whitworth", {"links.crank.inertia_kg_m2": 0.0, "links.crank.mass_kg": 0.0,
                   "links.block.mass_kg": 0.0},
     "driver.links.crank.inertia_kg_m2", "M(q) vanishes at the dead points"),
    ("whitworth", {"links.slider.mass_kg": -1.0}, "driver.links.slider.mass_kg", ">= 0"),
    ("whitworth", {"links.slider.com_m": 0.1}, "driver.links.slider.com_m", "unknown key"),
    ("whitworth", {"links.block.com_m": 0.1}, "driver.links.block.com_m", "unknown key"),
    ("whitworth", {"links.gravity_m_s2": -9.81}, "driver.links.gravity_m_s2", ">= 0"),
    ("whitworth", {"friction.slider_coulomb_n": -1.0}, "driver.friction.slider_coulomb_n",
     ">= 0"),
    ("whitworth", {"friction.slider_smoothing_m_s": 0.0},
     "driver.friction.slider_smoothing_m_s", "> 0"),
    ("whitworth", {"friction.slider_coulomb_n": 50.0, "substep_s": 0.001},
     "driver.substep_s", "would make RK4 unstable"),
    ("whitworth", {"motor.torque_constant_nm_per_a": DELETE},
     "driver.motor.torque_constant_nm_per_a", "is required"),
    ("whitworth", {"motor.amplifier_gain_a_per_v": 0.0},
     "driver.motor.amplifier_gain_a_per_v", "> 0"),
    ("whitworth", {"motor.volts_per_nm": 1.0}, "driver.motor.volts_per_nm", "unknown key"),
    ("whitworth", {"dac.max_count": 0}, "driver.dac.max_count", ">= 1"),
    ("whitworth", {"dac.quantise": "yes"}, "driver.dac.quantise", "true or false"),
    ("whitworth", {"encoder.counts_per_m": 0.0}, "driver.encoder.counts_per_m", "> 0"),
    ("whitworth", {"encoder.crank_counts_per_rev": 0}, "driver.encoder.crank_counts_per_rev",
     ">= 1"),
    ("whitworth", {"encoder.noise_std_counts": -0.5}, "driver.encoder.noise_std_counts",
     ">= 0"),
    ("whitworth", {"initial.q_rad": -1.4}, "driver.initial.x_m", "not both"),
    ("whitworth", {"initial.x_m": 0.2}, "driver.initial.x_m", "inside the stroke"),
    ("whitworth", {"initial.x_m": DELETE}, "driver.initial.q_rad", "is required"),
    ("whitworth", {"initial.dx_m_s": 0.0}, "driver.initial.dx_m_s", "unknown key"),
    ("whitworth", {"linear": {"a": 0.0, "b": 1.0}}, "driver.linear", "only for mechanism linear"),
    ("linear", {"geometry": {"r1_m": 0.1}}, "driver.geometry", "only for a crank mechanism"),
    ("linear", {"motor": {}}, "driver.motor", "only for a crank mechanism"),
    ("linear", {"linear.b": DELETE}, "driver.linear.b", "is required"),
    ("linear", {"linear": DELETE}, "driver.linear", "is required"),
    ("linear", {"linear.a": -1e7}, "driver.substep_s", "must be <="),
    ("linear", {"encoder.crank_counts_per_rev": 4096}, "driver.encoder.crank_counts_per_rev",
     "only for a crank mechanism"),
    ("linear", {"initial.q_rad": 0.0}, "driver.initial.q_rad", "unknown key"),
    ("rack_pinion", {"geometry.radius_m": 0.0}, "driver.geometry.radius_m", "> 0"),
    ("rack_pinion", {"geometry.r1_m": 0.1}, "driver.geometry.r1_m", "unknown key"),
    ("rack_pinion", {"links.coupler": {"mass_kg": 1.0}}, "driver.links.coupler", "unknown key"),
    ("rack_pinion", {"links.crank.mass_kg": 1.0}, "driver.links.crank.mass_kg", "unknown key"),
]
BASES = {"whitworth": lambda: _raw("whitworth"),
         "inverted_whitworth": lambda: _raw("inverted_whitworth"),
         "linear": lambda: LINEAR, "rack_pinion": lambda: RACK}


@pytest.mark.parametrize("base, changes, key_path, words", BAD,
                         ids=[f"{b}:{','.join(c)}" for b, c, _, _ in BAD])
def test_bad_driver_section_names_file_key_and_reason(base, changes, key_path, words) -> None:
    with pytest.raises(ConfigError) as info:
        _build(BASES[base](), changes)
    err = info.value
    assert err.file == "rig.yaml"
    assert err.key_path == key_path, str(err)
    assert words in str(err), str(err)
    assert str(err).startswith(f"rig.yaml: {key_path}: ")


@pytest.mark.parametrize("base", sorted(BASES))
def test_good_sections_build_and_touch_nothing(base: str) -> None:
    drv = _build(BASES[base](), {})
    assert not drv.is_open
    assert drv.type_name == "loopback"
    assert drv.describe().startswith("loopback ")


def test_found_value_is_shown() -> None:
    with pytest.raises(ConfigError, match=r"got 0\.25"):
        _build(_raw("whitworth"), {"geometry.r2_m": 0.25, "geometry.r1_m": 0.25})
