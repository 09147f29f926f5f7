"""Rigid-link inertial parameters and their strict config reading.

Each moving link of a crank mechanism is a planar rigid body: a mass, the position of
its centre of mass along the link (measured from the link's *first* joint, in the
direction of the link), and a moment of inertia **about its centre of mass**. A link's
contribution to the reduced inertia (DESIGN.md §5) is

    m·|∂p/∂q|² + J·(∂φ/∂q)²

where ``p`` is the centre of mass and ``φ`` the link's angle. The motor's rotor (through
its gearing) belongs to the crank's inertia.

Config (default 0 for every key but ``crank.inertia_kg_m2`` and ``slider.mass_kg``,
which are required; the mechanism says which links and keys it has)::

    links:
      gravity_m_s2: 9.81
      crank:        {mass_kg: 0.5, com_m: 0.0, inertia_kg_m2: 0.02}
      slider:       {mass_kg: 1.0}
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.config_fields import Section


@dataclass(frozen=True, slots=True)
class Link:
    """One rigid link: mass [kg], centre of mass along the link [m], inertia about it."""

    mass_kg: float = 0.0
    com_m: float = 0.0
    inertia_kg_m2: float = 0.0

    @property
    def inertia_about_joint_kg_m2(self) -> float:
        """Inertia about the link's first joint (parallel-axis theorem)."""
        return self.inertia_kg_m2 + self.mass_kg * self.com_m * self.com_m


#: which of mass_kg / com_m / inertia_kg_m2 a link kind accepts
FULL = ("mass_kg", "com_m", "inertia_kg_m2")
POINT_MASS = ("mass_kg",)


def read_link(links: Section, name: str, keys: tuple[str, ...] = FULL,
              required: tuple[str, ...] = ()) -> Link:
    """Read ``links.<name>`` strictly: only ``keys`` are known, ``required`` must be given."""
    sec = links.section(name)
    values: dict[str, float] = {}
    for key in keys:
        if key == "com_m":
            # the centre of mass may sit behind the first joint (a counterweight)
            values[key] = sec.float(key, 0.0)
        elif key in required:
            values[key] = sec.float(key, ge=0.0)
        else:
            values[key] = sec.float(key, 0.0, ge=0.0)
    sec.done()
    return Link(**values)
