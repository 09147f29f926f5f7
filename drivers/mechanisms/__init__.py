"""Mechanism models the loopback driver simulates (DESIGN.md §5).

- :class:`Whitworth` — horizontal slider, extended coordinates ``[q, r3, θ4, θ5, x]``
- :class:`InvertedWhitworth` — vertical slider with gravity (this project's geometry)
- :class:`RackPinion` — constant ``ρx``: the ideal double integrator
- :class:`LinearSlider` — ``ÿ = a·y + b·volts + d``, no crank (paper eq. 31)

The crank mechanisms share :class:`CrankMechanism`; docs/mechanisms.md derives each.
"""

from drivers.mechanisms.base import CrankMechanism, DeadPoint, Terms
from drivers.mechanisms.config import CRANK_MECHANISMS, mechanism_from_config
from drivers.mechanisms.inverted_whitworth import InvertedWhitworth
from drivers.mechanisms.linear import PAPER_EQ31_A, PAPER_EQ31_B, LinearSlider
from drivers.mechanisms.links import Link
from drivers.mechanisms.rack_pinion import RackPinion
from drivers.mechanisms.whitworth import ChainGeometry, ChainLinks, Whitworth

#: every ``driver.mechanism`` name
MECHANISMS = (*CRANK_MECHANISMS, "linear")

__all__ = [
    "CRANK_MECHANISMS",
    "MECHANISMS",
    "PAPER_EQ31_A",
    "PAPER_EQ31_B",
    "ChainGeometry",
    "ChainLinks",
    "CrankMechanism",
    "DeadPoint",
    "InvertedWhitworth",
    "LinearSlider",
    "Link",
    "RackPinion",
    "Terms",
    "Whitworth",
    "mechanism_from_config",
]
