"""The range checks the settings objects' ``validate`` methods share.

Each raises ``ValueError`` naming the first of ``names`` whose value on ``settings`` is out of
its range, with the value, as scikit-learn's parameter validation does.
"""

from __future__ import annotations

import numpy as np


def _number(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) \
        and bool(np.isfinite(value))


def check_positive(settings: object, *names: str) -> None:
    """Each named setting a finite number above 0."""
    for name in names:
        value = getattr(settings, name)
        if not (_number(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, not {value!r}")


def check_at_least(settings: object, low: float, *names: str) -> None:
    """Each named setting a finite number ``>= low``."""
    for name in names:
        value = getattr(settings, name)
        if not (_number(value) and value >= low):
            raise ValueError(f"{name} must be a number >= {low:g}, not {value!r}")


def check_share(settings: object, *names: str) -> None:
    """Each named setting a share: a number in [0, 1]."""
    for name in names:
        value = getattr(settings, name)
        if not (_number(value) and 0 <= value <= 1):
            raise ValueError(f"{name} must be a share in [0, 1], not {value!r}")


def check_integers(settings: object, low: int, *names: str) -> None:
    """Each named setting an integer (not a bool) ``>= low``."""
    for name in names:
        value = getattr(settings, name)
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, not {value!r}")
