"""Derive the shipped simulated-rig parameter sets (config/rig/*.yaml) and print how
they meet their targets, as the markdown table docs/mechanisms.md quotes.

    .venv/bin/python docs/mechanisms_design.py

Targets (docs/mechanisms.md, "Shipped parameter sets"):

- Whitworth (paper §V.B): slider m6 = 1 kg; the reference r = −0.2 − 0.2·sin(πt)
  (eq. 26) centred in the stroke with ≥ 0.1 m to either dead point; ρx = 1 m/rad at
  mid-stroke, so the paper's eq. 23 map (τ = u/ρx) and virtual work (τ = ρx·u) agree
  there and the constant compensator ρ̂x = 1 is exact at mid-stroke.
- Inverted Whitworth (paper §VI): at mid-stroke ρy = ρ̂x = 0.1 m/rad and stationary
  (dρy/dq = 0, so the constant compensator is exact to second order over the
  reference y = −0.22 + 0.03·sin(πt/2), eq. 30); the small-signal gain
  ρy/(ρ̂x·M) = b = 2222.22 (eq. 33) and the gravity torque V′ = g/(b·ρ̂x), so the
  paper's d = −9.81 compensation holds the slider there.

Every solved number is rounded to 0.1 mm or 0.1 g before it is checked, so what is
printed is what the YAML ships.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import yaml
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # run from a checkout without installing

from drivers.config_fields import Section  # noqa: E402
from drivers.loopback import LoopbackDriver  # noqa: E402
from drivers.mechanisms import (  # noqa: E402
    ChainGeometry,
    ChainLinks,
    CrankMechanism,
    InvertedWhitworth,
    Link,
    Whitworth,
)

G = 9.81
B_PAPER, RHO_HAT_PAPER = 2222.22, 0.1          # eq. 33 and §VI


def mid_stroke(mech: CrankMechanism) -> tuple[float, float]:
    """(q, x) at the middle of the stroke, on the rising arc."""
    lo, hi = mech.stroke()
    x = 0.5 * (lo + hi)
    return mech.crank_angle(x), x


def rho_slope(mech: CrankMechanism, q: float, h: float = 1e-5) -> float:
    return (mech.rho_x(q + h) - mech.rho_x(q - h)) / (2 * h)


def reference_sweep(mech: CrankMechanism, centre: float, amplitude: float, n: int = 201):
    """(ρx, M, V′) over the reference's range of positions."""
    out = []
    for i in range(n):
        q = mech.crank_angle(centre + amplitude * (2 * i / (n - 1) - 1))
        inertia, _, v_slope, rho = mech.terms(q)
        out.append((rho, inertia, v_slope))
    return out


# -- Whitworth ----------------------------------------------------------------------
W_LINKS = ChainLinks(
    crank=Link(0.4, 0.0, 0.01), block=Link(0.05, 0.0, 2e-5),
    slotted_link=Link(0.3, 0.1, 3e-3), coupler=Link(0.15, 0.3, 4.5e-3),
    slider=Link(1.0), gravity_m_s2=0.0)


def design_whitworth() -> Whitworth:
    r2, r4, r5, h = 0.2, 0.3, 0.6, 0.05

    def rho_mid(r1: float) -> float:
        mech = Whitworth(ChainGeometry(r1, r2, r4, r5, h), W_LINKS)
        return mech.rho_x(mid_stroke(mech)[0])

    r1 = round(brentq(lambda r: rho_mid(r) - 1.0, 0.05, 0.19), 4)
    local = Whitworth(ChainGeometry(r1, r2, r4, r5, h), W_LINKS)
    offset = round(-0.2 - mid_stroke(local)[1], 4)
    return Whitworth(ChainGeometry(r1, r2, r4, r5, h, offset), W_LINKS)


# -- inverted Whitworth ---------------------------------------------------------------
I_R1, I_R2, I_R5 = 0.025, 0.05, 0.25


def i_links(slider_kg: float, crank_com_m: float) -> ChainLinks:
    return ChainLinks(
        crank=Link(0.03, crank_com_m, 8e-6), block=Link(0.003, 0.0, 5e-8),
        slotted_link=Link(0.008, 0.04, 6.7e-6), coupler=Link(0.01, 0.125, 5.2e-5),
        slider=Link(slider_kg), gravity_m_s2=G)


def design_inverted() -> InvertedWhitworth:
    probe = i_links(0.03, 0.0)

    def build(r4: float, h: float, links: ChainLinks = probe, offset: float = 0.0):
        return InvertedWhitworth(ChainGeometry(I_R1, I_R2, r4, I_R5, h, offset), links)

    def r4_for(h: float) -> float:           # ρy(q_mid) = ρ̂x
        return brentq(lambda r4: build(r4, h).rho_x(mid_stroke(build(r4, h))[0])
                      - RHO_HAT_PAPER, 0.02, I_R5 - abs(h) - 1e-4)

    def slope_at(h: float) -> float:         # dρy/dq at q_mid
        mech = build(r4_for(h), h)
        return rho_slope(mech, mid_stroke(mech)[0])

    h = round(brentq(slope_at, -0.17, -0.13), 4)
    r4 = round(r4_for(h), 4)
    offset = round(-0.22 - mid_stroke(build(r4, h))[1], 4)
    # M(q_mid) = ρ/(b·ρ̂x) and V′(q_mid) = g/(b·ρ̂x): linear in the slider mass and
    # the crank's centre of mass but for the crank's m·c² (tiny): fixed-point iterate
    k = B_PAPER * RHO_HAT_PAPER
    slider, com = 0.03, 0.0
    for _ in range(50):
        mech = build(r4, h, i_links(slider, com), offset)
        q, _ = mid_stroke(mech)
        inertia, _, v_slope, rho = mech.terms(q)
        slider += (rho / k - inertia) / (rho * rho)
        mech = build(r4, h, i_links(slider, com), offset)
        _, _, v_slope, _ = mech.terms(q)
        crank = mech.links.crank.mass_kg
        com += (G / k - v_slope) / (crank * G * math.cos(q))   # V′_crank = m·g·c·cos q
    return build(r4, h, i_links(round(slider, 4), round(com, 4)), offset)


# -- report ---------------------------------------------------------------------------
def report(mech: CrankMechanism, centre: float, amplitude: float, rho_hat: float,
           b: float) -> list[str]:
    lo, hi = mech.stroke()
    q, x = mid_stroke(mech)
    inertia, _, v_slope, rho = mech.terms(q)
    sweep = reference_sweep(mech, centre, amplitude)
    rhos = [r for r, _, _ in sweep]
    gains = [r / (rho_hat * m) / b for r, m, _ in sweep]
    weights = [v / (G / (b * rho_hat)) for _, _, v in sweep] if v_slope else None
    lines = [
        f"| stroke | {lo:.4f} … {hi:.4f} m ({hi - lo:.4f} m) |",
        f"| reference range | {centre - amplitude:.3f} … {centre + amplitude:.3f} m, "
        f"{centre - amplitude - lo:.4f} / {hi - centre - amplitude:.4f} m from the dead points |",
        f"| mid-stroke | x = {x:.5f} m at q = {q:.5f} rad |",
        f"| ρx at mid-stroke | {rho:.6f} m/rad (dρx/dq = {rho_slope(mech, q):.2e}) |",
        f"| ρx over the reference | {min(rhos):.4f} … {max(rhos):.4f} m/rad |",
        f"| M at mid-stroke | {inertia:.6g} kg·m² |",
        f"| gain ρx/(ρ̂x·M) / b at mid-stroke | {rho / (rho_hat * inertia) / b:.5f} |",
        f"| same over the reference | {min(gains):.4f} … {max(gains):.4f} |",
    ]
    if weights:
        lines += [f"| V′ at mid-stroke | {v_slope:.6f} N·m (target g/(b·ρ̂x) = "
                  f"{G / (b * rho_hat):.6f}, ratio {v_slope / (G / (b * rho_hat)):.5f}) |",
                  f"| V′ / target over the reference | {min(weights):.4f} … {max(weights):.4f} |"]
    return lines


def shipped(name: str) -> CrankMechanism:
    path = ROOT / "config" / "rig" / f"{name}_sim.yaml"
    raw = yaml.safe_load(path.read_text())["driver"]
    return LoopbackDriver.from_config(Section(raw, str(path), "driver")).mechanism


def main() -> int:
    ok = True
    for name, mech, centre, amp, rho_hat, b in (
        ("whitworth", design_whitworth(), -0.2, 0.2, 1.0, 1.0),
        ("inverted_whitworth", design_inverted(), -0.22, 0.03, RHO_HAT_PAPER, B_PAPER),
    ):
        print(f"\n### {name}\n\n| | |\n|---|---|")
        print(f"| geometry | {mech.geometry} |")
        print(f"| slider, crank centre of mass | {mech.links.slider.mass_kg} kg, "
              f"{mech.links.crank.com_m} m |")
        print("\n".join(report(mech, centre, amp, rho_hat, b)))
        ship = shipped(name)
        same = ship.geometry == mech.geometry and ship.links == mech.links
        ok &= same
        verdict = "matches" if same else f"DIFFERS: {ship.geometry} {ship.links}"
        print(f"\nconfig/rig/{name}_sim.yaml {verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
