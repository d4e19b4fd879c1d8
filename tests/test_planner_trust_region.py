"""Mao et al.'s trust-region schedule: accept / reject by the decrease ratio."""

from __future__ import annotations

import pytest

from planner.settings import PlannerSettings, TrustRegion
from planner.trust_region import Decision, update_radius

RULE = TrustRegion(initial=0.1, minimum=1e-3, maximum=4.0, reject_below=0.0,
                   shrink_below=0.25, grow_above=0.9, shrink=2.0, grow=3.0)


@pytest.mark.parametrize(("ratio", "accepted", "radius"), [
    (-5.0, False, 0.5),      # the merit went up: reject and shrink
    (-1e-9, False, 0.5),
    (0.0, True, 0.5),        # exactly rho_0: accepted, but below rho_1 so shrink
    (0.1, True, 0.5),
    (0.2499, True, 0.5),
    (0.25, True, 1.0),       # exactly rho_1: keep
    (0.5, True, 1.0),
    (0.8999, True, 1.0),
    (0.9, True, 3.0),        # exactly rho_2: grow
    (1.0, True, 3.0),
    (7.0, True, 3.0),        # better than predicted: still grow
])
def test_update_radius_thresholds(ratio: float, accepted: bool, radius: float) -> None:
    assert update_radius(ratio, 1.0, RULE) == Decision(accepted, pytest.approx(radius))


def test_update_radius_clamps_to_minimum_and_maximum() -> None:
    # shrinking (reject or poor accept) never goes below the minimum ...
    assert update_radius(-1.0, 1.5e-3, RULE) == Decision(False, 1e-3)
    assert update_radius(0.1, 1.5e-3, RULE) == Decision(True, 1e-3)
    assert update_radius(-1.0, 1e-3, RULE).radius == 1e-3
    # ... and growing never above the maximum
    assert update_radius(0.95, 3.0, RULE) == Decision(True, 4.0)
    assert update_radius(0.95, 4.0, RULE) == Decision(True, 4.0)
    # a kept radius is not clamped into range (it was set by earlier updates)
    assert update_radius(0.5, 2.0, RULE) == Decision(True, 2.0)


def test_update_radius_uses_the_rules_factors_and_thresholds() -> None:
    rule = TrustRegion(minimum=0.01, maximum=100.0, reject_below=0.1, shrink_below=0.3,
                       grow_above=0.7, shrink=4.0, grow=1.5)
    assert update_radius(0.05, 8.0, rule) == Decision(False, 2.0)
    assert update_radius(0.2, 8.0, rule) == Decision(True, 2.0)
    assert update_radius(0.5, 8.0, rule) == Decision(True, 8.0)
    assert update_radius(0.8, 8.0, rule) == Decision(True, 12.0)


def test_repeated_rejections_collapse_to_the_minimum_and_stay() -> None:
    radius = RULE.initial
    for _ in range(30):
        decision = update_radius(-1.0, radius, RULE)
        assert not decision.accepted
        assert decision.radius <= radius
        radius = decision.radius
    assert radius == RULE.minimum


def test_repeated_good_steps_grow_to_the_maximum_and_stay() -> None:
    radius = RULE.initial
    for _ in range(30):
        radius = update_radius(1.0, radius, RULE).radius
    assert radius == RULE.maximum


def test_default_schedule_is_in_the_range_design_md_gives() -> None:
    """DESIGN.md: thresholds 0 / 0.1-0.25 / 0.7-0.9, shrink by 2, grow by 2-3.2."""
    rule = PlannerSettings().trust_region
    assert rule.reject_below == 0.0
    assert 0.1 <= rule.shrink_below <= 0.25
    assert 0.7 <= rule.grow_above <= 0.9
    assert rule.shrink == 2.0
    assert 2.0 <= rule.grow <= 3.2
    assert rule.minimum < rule.initial < rule.maximum


def test_update_radius_rejects_a_nan_ratio() -> None:
    decision = update_radius(float("nan"), 1.0, RULE)
    assert not decision.accepted
    assert decision.radius < 1.0


def test_shrink_starts_from_the_step_actually_taken() -> None:
    """A failed step well inside the region shrinks the radius below that step."""
    rule = TrustRegion()
    assert update_radius(-1.0, 1.0, rule, step=0.2).radius == pytest.approx(0.1)
    assert update_radius(0.1, 1.0, rule, step=0.2).radius == pytest.approx(0.1)
    assert update_radius(-1.0, 1.0, rule, step=3.0).radius == pytest.approx(0.5)  # radius caps
    assert update_radius(0.95, 1.0, rule, step=0.2).radius == pytest.approx(2.0)  # growth as before
