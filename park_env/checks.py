"""Checks of the numbers in settings dataclasses (``__post_init__``), with one wording.

Each raises ``ValueError`` naming the first field that fails: ``owner.name`` (or
``prefix + name``), what it must be and the value given. :func:`unknown_names` words the
refusal of a name (a keyword, a scene) that is not among the valid ones.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable
from typing import Any

import numpy as np


def is_real(value: Any) -> bool:
    """A real number: a Python or numpy int or float, not a bool (which Python counts as
    an int, and numpy turns into 0 / 1 without a word)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def unknown_names(given: Iterable[str], valid: Iterable[str], what: str) -> str | None:
    """One line naming the names of ``given`` that are not in ``valid``, or ``None``.

    Each unknown name gets its closest valid one (``difflib``), if any is close, e.g.
    ``unknown scene 'bays' (did you mean 'bay'?); valid scenes: paper_reverse, bay``;
    ``what`` is the singular noun ("scene", "env config key").
    """
    valid = [str(v) for v in valid]
    unknown = [name for name in given if name not in valid]
    if not unknown:
        return None
    parts = []
    for name in unknown:
        close = difflib.get_close_matches(str(name), valid, n=1)
        parts.append(repr(name) + (f" (did you mean {close[0]!r}?)" if close else ""))
    plural = "s" if len(unknown) > 1 else ""
    return f"unknown {what}{plural} {', '.join(parts)}; valid {what}s: {', '.join(valid)}"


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


def _int_at_least(value: Any, minimum: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= minimum


def check_count(owner: Any, names: Iterable[str], minimum: int = 1,
                maximum: int | None = None) -> None:
    """Every field in ``names`` of ``owner`` is an int >= ``minimum`` (and <= ``maximum``)."""
    for name in names:
        value = getattr(owner, name)
        if not _int_at_least(value, minimum):
            bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
            raise ValueError(f"{name} must be an int {bound}, got {value!r}")
        if maximum is not None and value > maximum:
            raise ValueError(f"{name} must be an int in [{minimum}, {maximum}], got {value!r}")


def check_optional_count(owner: Any, names: Iterable[str], minimum: int = 1) -> None:
    """Every field in ``names`` of ``owner`` is ``None`` (a default chosen later) or an int
    >= ``minimum``."""
    for name in names:
        value = getattr(owner, name)
        if value is not None and not _int_at_least(value, minimum):
            raise ValueError(f"{name} must be None or an int >= {minimum}, got {value!r}")
