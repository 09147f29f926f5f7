"""Hardware abstraction for sliderctl: the driver contract, the drivers, and the
mechanism models they simulate.

Drivers are looked up by the config's ``driver.type`` in :data:`BACKENDS` and imported
only when chosen, so a missing vendor library (python-can, the Sensoray SDK) only
matters to the experiment that asks for that driver (python-can's ``BACKENDS`` model).
"""

from __future__ import annotations

import importlib

from drivers.base import Driver, Measurement
from drivers.config_fields import Section
from drivers.errors import ConfigError, DriverError, SliderctlError

#: driver.type → (module, class)
BACKENDS: dict[str, tuple[str, str]] = {
    "loopback": ("drivers.loopback", "LoopbackDriver"),
}


def register_backend(type_name: str, module: str, class_name: str) -> None:
    """Add a driver defined outside this package (e.g. the daemon's log-replay driver),
    keeping the lazy import."""
    BACKENDS[type_name] = (module, class_name)


def driver_class(type_name: str, file: str = "<config>") -> type[Driver]:
    """Import and return the class registered for ``type_name``."""
    try:
        module_name, class_name = BACKENDS[type_name]
    except KeyError:
        raise ConfigError(
            file, "driver.type", "must be one of " + ", ".join(sorted(BACKENDS)), type_name
        ) from None
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise DriverError(
            f"driver {type_name!r}: cannot import {module_name}: {exc}"
        ) from exc
    return getattr(module, class_name)


def driver_from_config(section: Section) -> Driver:
    """Build (not open) the driver a ``driver:`` section asks for."""
    type_name = section.str("type")
    return driver_class(type_name, section.file).from_config(section)


__all__ = [
    "BACKENDS",
    "ConfigError",
    "Driver",
    "DriverError",
    "Measurement",
    "Section",
    "SliderctlError",
    "driver_class",
    "driver_from_config",
    "register_backend",
]
