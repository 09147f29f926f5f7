"""Strict reading of a mechanism's ``geometry:`` and ``links:`` sections.

Every geometry is validated here, at load, with the key that is wrong and why (a
Whitworth needs ``r1 < r2`` and a coupler that reaches the slider line, ...): the daemon
validates the whole config before it opens anything.
"""

from __future__ import annotations

from drivers.config_fields import Section
from drivers.mechanisms.base import CrankMechanism
from drivers.mechanisms.inverted_whitworth import InvertedWhitworth
from drivers.mechanisms.links import FULL, POINT_MASS, read_link
from drivers.mechanisms.rack_pinion import RackPinion
from drivers.mechanisms.whitworth import ChainGeometry, ChainLinks, Whitworth

#: crank-driven mechanisms (``linear`` is the other, crank-less, model)
CRANK_MECHANISMS = ("whitworth", "inverted_whitworth", "rack_pinion")


def mechanism_from_config(kind: str, geometry: Section, links: Section) -> CrankMechanism:
    """Build the ``kind`` mechanism from its sections; raises ConfigError."""
    if kind == "rack_pinion":
        return _rack_pinion(geometry, links)
    offset_key = "y_offset_m" if kind == "inverted_whitworth" else "x_offset_m"
    geo = ChainGeometry(
        r1_m=geometry.float("r1_m", gt=0.0),
        r2_m=geometry.float("r2_m", gt=0.0),
        r4_m=geometry.float("r4_m", gt=0.0),
        r5_m=geometry.float("r5_m", gt=0.0),
        h_m=geometry.float("h_m", 0.0),
        offset_m=geometry.float(offset_key, 0.0),
    )
    geometry.done()
    for key, expected, found in geo.problems(offset_key):
        raise geometry.error(key, expected, found)
    chain_links = ChainLinks(
        crank=read_link(links, "crank", FULL, required=("inertia_kg_m2",)),
        block=read_link(links, "block", ("mass_kg", "inertia_kg_m2")),
        slotted_link=read_link(links, "slotted_link"),
        coupler=read_link(links, "coupler"),
        slider=read_link(links, "slider", POINT_MASS, required=("mass_kg",)),
        gravity_m_s2=links.float("gravity_m_s2", 9.81, ge=0.0),
    )
    links.done()
    if not chain_links.constant_inertia_kg_m2(geo.r2_m) > 0.0:
        raise links.error(
            "crank.inertia_kg_m2", "must be > 0 (with the block massless too, the reduced "
            "inertia M(q) vanishes at the dead points)", chain_links.crank.inertia_kg_m2)
    if kind == "inverted_whitworth":
        return InvertedWhitworth(geo, chain_links)
    return Whitworth(geo, chain_links)


def _rack_pinion(geometry: Section, links: Section) -> RackPinion:
    radius = geometry.float("radius_m", gt=0.0)
    offset = geometry.float("x_offset_m", 0.0)
    geometry.done()
    pinion = read_link(links, "crank", ("inertia_kg_m2",), required=("inertia_kg_m2",))
    slider = read_link(links, "slider", POINT_MASS, required=("mass_kg",))
    links.done()
    if not pinion.inertia_kg_m2 + slider.mass_kg * radius * radius > 0.0:
        raise links.error("slider.mass_kg", "with the pinion's inertia, must give M > 0",
                          slider.mass_kg)
    return RackPinion(radius, pinion.inertia_kg_m2, slider.mass_kg, offset)
