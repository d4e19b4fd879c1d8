"""Mao et al.'s trust-region update: accept or reject a step by its decrease ratio."""

from __future__ import annotations

from dataclasses import dataclass

from planner.settings import TrustRegion


@dataclass(frozen=True)
class Decision:
    accepted: bool
    radius: float


def update_radius(ratio: float, radius: float, rule: TrustRegion) -> Decision:
    """Schedule the radius from ``ratio`` = actual / predicted decrease of the merit.

    Below ``reject_below`` the model was wrong: reject and shrink. Below
    ``shrink_below``: accept but shrink. Above ``grow_above``: accept and grow.
    Otherwise accept and keep the radius.
    """
    if not ratio >= rule.reject_below:  # also rejects a NaN ratio
        return Decision(False, max(radius / rule.shrink, rule.minimum))
    if ratio < rule.shrink_below:
        return Decision(True, max(radius / rule.shrink, rule.minimum))
    if ratio >= rule.grow_above:
        return Decision(True, min(radius * rule.grow, rule.maximum))
    return Decision(True, radius)
