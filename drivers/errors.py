"""The one error hierarchy of sliderctl.

Every message names the thing, the operation, the value and the limit. The daemon
maps each class to an exit code (DESIGN.md §8): ConfigError → 2, DriverError → 4.
"""

from __future__ import annotations


class SliderctlError(Exception):
    """Base of every error sliderctl raises on purpose."""


class ConfigError(SliderctlError):
    """An experiment file is invalid. Nothing has been opened or driven.

    Formats as ``file: key.path: expected ..., got ...``.
    """

    def __init__(self, file: str, key_path: str, expected: str, found: object = None) -> None:
        self.file = file
        self.key_path = key_path
        self.expected = expected
        self.found = found
        where = f"{file}: {key_path}" if key_path else file
        text = f"{where}: {expected}"
        if found is not None:
            text += f", got {_show(found)}"
        super().__init__(text)


class DriverError(SliderctlError):
    """The hardware (or its simulation) failed: open, read, write or close."""


def _show(value: object) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return repr(value)
