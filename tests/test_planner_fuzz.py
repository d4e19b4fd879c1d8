"""Fuzzing the planner: seeded random scenes of every family plus degenerate ones.

Properties, for every scene: the call returns a plan (no exception), within twice its
time budget, and a converged plan is clean on the dense whole-car check and ends at
the goal. A fast subset runs by default; ``pytest -m slow`` covers 1,000 scenes.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from park_env.scenario import Scenario, ScenarioError
from park_env.scenes import SCENES, make_scene
from park_env.vehicle import PRESETS
from planner import Planner, PlannerSettings
from planner.result import STATUSES

BUDGET_S = 20.0


def degenerate(rng: np.random.Generator) -> Scenario:
    """A scene of an awkward kind: start at the goal, a goal a hair away, a goal straight
    behind, a tiny workspace, random boxes around the path, or an extreme car."""
    kind = int(rng.integers(6))
    vehicle = list(PRESETS.values())[int(rng.integers(len(PRESETS)))]
    start = (0.0, 0.0, float(rng.uniform(-math.pi, math.pi)))
    if kind == 0:
        goal = start
    elif kind == 1:
        goal = (float(rng.uniform(-1e-3, 1e-3)), 0.0, start[2])
    elif kind == 2:
        goal = (-float(rng.uniform(0.1, 3.0)), 0.0, 0.0)
    else:
        goal = (float(rng.uniform(-15, 15)), float(rng.uniform(-15, 15)),
                float(rng.uniform(-math.pi, math.pi)))
    obstacles: list = []
    bounds = None
    if kind == 3:
        bounds = (-vehicle.length, -vehicle.length, vehicle.length, vehicle.length)
        goal = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)), goal[2])
    if kind == 4:
        for _ in range(int(rng.integers(1, 8))):
            x, y = rng.uniform(-15, 15, 2)
            w, h = rng.uniform(0.2, 3.0, 2)
            obstacles.append(((x, y), (x + w, y), (x + w, y + h), (x, y + h)))
    if kind == 5:
        import dataclasses

        vehicle = dataclasses.replace(vehicle, max_steer=float(rng.uniform(1.2, 1.5707)),
                                      max_speed=float(rng.uniform(0.1, 20.0)))
    return Scenario(start=start, goal=goal, vehicle=vehicle, obstacles=tuple(obstacles),
                    bounds=bounds, collision_model=("footprint", "point")[int(rng.integers(2))])


def fuzz_scene(seed: int) -> Scenario | None:
    """The seed's scene: a built-in family's draw, or a degenerate one; None when the
    draw is not a valid scenario (refused at construction, as it should be)."""
    rng = np.random.default_rng(seed)
    names = list(SCENES)
    pick = int(rng.integers(len(names) + 2))
    try:
        if pick < len(names):
            return make_scene(names[pick], int(rng.integers(10**6)))
        return degenerate(rng)
    except ScenarioError:
        return None


def check(seed: int) -> str:
    scenario = fuzz_scene(seed)
    if scenario is None:
        return "refused"
    settings = PlannerSettings(init=("rs", "linear")[seed % 2], time_budget_s=BUDGET_S)
    t0 = time.perf_counter()
    plan = Planner(settings).plan(scenario)
    elapsed = time.perf_counter() - t0
    assert plan.status in STATUSES
    assert elapsed <= 2 * BUDGET_S, f"seed {seed}: {elapsed:.1f} s"
    if plan.converged:
        assert plan.collision_free, f"seed {seed}: converged but the dense check collides"
        assert plan.goal_error_m <= 0.01, f"seed {seed}: ends {plan.goal_error_m} m away"
    return plan.status


@pytest.mark.parametrize("seed", range(24))
def test_fuzz_fast_subset(seed: int) -> None:
    check(seed)


@pytest.mark.slow
def test_fuzz_1000_scenes() -> None:
    statuses = [check(seed) for seed in range(1000)]
    counts = {s: statuses.count(s) for s in set(statuses)}
    print(counts)
    assert sum(counts.values()) == 1000
