"""Checks of the numbers in settings dataclasses (``__post_init__``), with one wording.

Each raises ``ValueError`` naming the first field that fails: ``owner.name`` (or
``prefix + name``), what it must be and the value given.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) \
        and math.isfinite(value)


def check_positive(owner: Any, names: Iterable[str], prefix: str = "") -> None:
    """Every field in ``names`` of ``owner`` is a finite number > 0."""
    for name in names:
        value = getattr(owner, name)
        if not (_number(value) and value > 0):
            raise ValueError(f"{prefix}{name} must be a finite positive number, got {value!r}")


def check_non_negative(owner: Any, names: Iterable[str], prefix: str = "") -> None:
    """Every field in ``names`` of ``owner`` is a finite number >= 0."""
    for name in names:
        value = getattr(owner, name)
        if not (_number(value) and value >= 0):
            raise ValueError(f"{prefix}{name} must be a finite number >= 0, got {value!r}")


def check_count(owner: Any, names: Iterable[str], minimum: int = 1) -> None:
    """Every field in ``names`` of ``owner`` is an int >= ``minimum``."""
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
            raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
