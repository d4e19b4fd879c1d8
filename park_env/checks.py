"""Checks of the numbers in settings dataclasses (``__post_init__``), with one wording.

Each raises ``ValueError`` naming the first field that fails: ``owner.name`` (or
``prefix + name``), what it must be and the value given.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from typing import Any

import numpy as np


def is_real(value: Any) -> bool:
    """A real number: a Python or numpy int or float, not a bool (which Python counts as
    an int, and numpy turns into 0 / 1 without a word)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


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


def check_in_range(owner: Any, names: Iterable[str], low: float, high: float,
                   unit: str = "", prefix: str = "") -> None:
    """Every field in ``names`` of ``owner`` is a finite number in ``[low, high]``.

    ``unit`` (e.g. ``" s"``) is appended to the bounds in the message.
    """
    for name in names:
        value = getattr(owner, name)
        if not (_number(value) and low <= value <= high):
            raise ValueError(
                f"{prefix}{name} must be a finite number in [{low:g}, {high:g}]{unit}, "
                f"got {value!r}"
            )


def check_count(owner: Any, names: Iterable[str], minimum: int = 1,
                maximum: int | None = None) -> None:
    """Every field in ``names`` of ``owner`` is an int >= ``minimum`` (and <= ``maximum``)."""
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
            bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
            raise ValueError(f"{name} must be an int {bound}, got {value!r}")
        if maximum is not None and value > maximum:
            raise ValueError(f"{name} must be an int in [{minimum}, {maximum}], got {value!r}")
