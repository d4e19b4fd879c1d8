"""Mao et al.'s trust-region update: accept or reject a step by its decrease ratio."""

from __future__ import annotations

from dataclasses import dataclass

from planner.settings import TrustRegion


@dataclass(frozen=True)
class Decision:
    accepted: bool
    radius: float


def update_radius(ratio: float, radius: float, rule: TrustRegion,
                  step: float | None = None) -> Decision:
    """Schedule the radius from ``ratio`` = actual / predicted decrease of the merit.

    Below ``reject_below`` the model was wrong: reject and shrink. Below
    ``shrink_below``: accept but shrink. Above ``grow_above``: accept and grow.
    Otherwise accept and keep the radius. A shrink divides the smaller of the radius
    and the ``step`` actually taken (same norm), so a step well inside the region that
    failed does not cost several rejections to catch up with (Nocedal & Wright, 4.1).
    """
    base = radius if step is None else min(radius, step)
    if not ratio >= rule.reject_below:  # also rejects a NaN ratio
        return Decision(False, max(base / rule.shrink, rule.minimum))
    if ratio < rule.shrink_below:
        return Decision(True, max(base / rule.shrink, rule.minimum))
    if ratio >= rule.grow_above:
        return Decision(True, min(radius * rule.grow, rule.maximum))
    return Decision(True, radius)
