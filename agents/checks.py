"""Checks of the arguments of the Python API and the pytest plugin (no heavy import)."""

import math

__all__ = ["check_number", "check_whole"]


def check_number(value, name):
    """Return ``value`` if it is a finite number >= 0; else raise ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    return value


def check_whole(value, name, low=0):
    """Return ``value`` if it is a whole number >= ``low``; else raise ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}: expected a whole number >= {low}, got {value!r}")
    return value
