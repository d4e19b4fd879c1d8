"""First guesses: the paper's straight lines, and the Reeds-Shepp warm start.

A guess is node states X (N, 3), controls U (N, 2) = [speed, curvature], section
durations sigma (S,) in s, and the driving direction of each section. Without a
warm start the directions are chosen from a short ordered list of patterns.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import rsplan

from park_env.kinematics import wrap_angle
from planner.discretisation import Layout


@dataclass(frozen=True)
class Guess:
    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    directions: tuple[int, ...]
    goal: np.ndarray  # the goal pose with its heading unwrapped to match the guess


def unwrapped_goal(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The goal with heading shifted by 2*pi*k to lie nearest the start heading."""
    g = np.array(goal, dtype=float)
    g[2] = start[2] + wrap_angle(g[2] - start[2])
    return g


def linear_guess(
    layout: Layout, start: np.ndarray, goal: np.ndarray, directions: tuple[int, ...],
    max_speed: float,
) -> Guess:
    """The paper's initialisation: states on the straight line, controls zero."""
    goal = unwrapped_goal(start, goal)
    S, K = layout.sections, layout.nodes_per_section
    frac = np.concatenate([np.linspace(i / S, (i + 1) / S, K) for i in range(S)])
    X = start + frac[:, None] * (goal - start)
    distance = float(np.linalg.norm(goal[:2] - start[:2]))
    sigma = np.full(S, max(2.0 * distance / (S * max_speed), 1.0))
    return Guess(X, np.zeros((layout.nodes, 2)), sigma, tuple(directions), goal)


def direction_candidates(start: np.ndarray, goal: np.ndarray, sections: int) -> list[tuple[int, ...]]:
    """Direction patterns to try without a warm start, most plausible first.

    The first section drives towards the goal as seen from the start; the last arrives
    forward if the start lies behind the goal pose, in reverse if in front of it.
    Patterns with fewer gear changes come first among equals.
    """
    c, s = math.cos(start[2]), math.sin(start[2])
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    first = 1 if c * dx + s * dy >= 0 else -1
    cg, sg = math.cos(goal[2]), math.sin(goal[2])
    last = -1 if cg * -dx + sg * -dy > 0 else 1

    def score(p: tuple[int, ...]) -> float:
        cusps = sum(a != b for a, b in itertools.pairwise(p))
        return (p[0] != first) + (p[-1] != last) + 0.1 * cusps

    patterns = list(itertools.product((1, -1), repeat=sections))
    return sorted(patterns, key=score)


def reeds_shepp_path(start: np.ndarray, goal: np.ndarray, turn_radius: float, step: float = 0.02):
    """The exact shortest Reeds-Shepp path (rsplan with length_tolerance=0)."""
    return rsplan.path(tuple(map(float, start)), tuple(map(float, goal)), turn_radius, 0.0,
                       step, length_tolerance=0.0)


def reeds_shepp_length(start: np.ndarray, goal: np.ndarray, turn_radius: float) -> float:
    """Length (m) of the shortest Reeds-Shepp path: the obstacle-free lower bound."""
    return float(reeds_shepp_path(start, goal, turn_radius).total_length)


def _dense_rs(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed arc length s (m), poses (n, 3) with unwrapped heading, and direction."""
    pts = path.waypoints()
    P = np.array([[w.x, w.y, w.yaw] for w in pts])
    direction = np.array([w.driving_direction for w in pts], dtype=float)
    P[:, 2] = np.unwrap(P[:, 2])
    ds = np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    return s, P, direction


def reeds_shepp_candidates(start: np.ndarray, goal: np.ndarray, turn_radius: float,
                           step: float = 0.05) -> list:
    """Every Reeds-Shepp word joining start and goal, shortest first (rsplan)."""
    from rsplan.planner import _solve_path  # rsplan's public path() returns only one word

    paths = _solve_path(tuple(map(float, start)), tuple(map(float, goal)), turn_radius, step)
    return sorted(paths, key=lambda p: p.total_length)


def _gear_groups(path) -> list[list[float]]:
    """Consecutive segments of one gear merged: [[direction, length (m)], ...]."""
    groups: list[list[float]] = []
    for seg in path.segments:
        length = abs(float(seg.length))  # rsplan signs the length of reverse segments
        if length <= 1e-9:
            continue
        if groups and groups[-1][0] == seg.direction:
            groups[-1][1] += length
        else:
            groups.append([float(seg.direction), length])
    return groups or [[1.0, 0.0]]


def reeds_shepp_guess(
    layout: Layout, start: np.ndarray, goal: np.ndarray, turn_radius: float, max_speed: float,
    collides: Callable[[np.ndarray], np.ndarray] | None = None, max_words: int = 24,
) -> Guess | None:
    """Warm start on a Reeds-Shepp path; ``None`` if no word fits the sections.

    Without ``collides`` the shortest word is used. With it (a function of poses (n, 3)
    returning a boolean per pose), the shortest word that is collision-free is used, or
    failing that the one with the fewest colliding samples: the obstacle-blind optimum
    often drives through a parked car, and a clear detour converges much faster.
    """
    best, best_hits = None, math.inf
    for path in reeds_shepp_candidates(start, goal, turn_radius)[:max_words]:
        if len(_gear_groups(path)) > layout.sections:
            continue
        if collides is None:
            best = path
            break
        poses = np.array([[w.x, w.y, w.yaw] for w in path.waypoints()])
        hits = int(np.count_nonzero(collides(poses)))
        if hits < best_hits:
            best, best_hits = path, hits
        if hits == 0:
            break
    if best is None:
        return None
    return _guess_from_path(layout, best, start, goal, turn_radius, max_speed)


def _guess_from_path(
    layout: Layout, path, start: np.ndarray, goal: np.ndarray, turn_radius: float,
    max_speed: float,
) -> Guess:
    """Nodes on a Reeds-Shepp path.

    Consecutive segments of one gear form a group; each group gets at least one
    section (long groups get the spare ones), which fixes each section's direction.
    Nodes are spread so that a trapezoidal speed profile (zero at the joins, cruising
    at 0.8 * max_speed) carries the car from node to node; curvature follows the path.
    """
    groups = _gear_groups(path)

    S, K = layout.sections, layout.nodes_per_section
    count = [1] * len(groups)
    for _ in range(S - len(groups)):
        count[int(np.argmax([g[1] / c for g, c in zip(groups, count, strict=True)]))] += 1
    s_dense, P, _ = _dense_rs(path)
    total = s_dense[-1]
    scale = path.total_length / total if total > 0 else 1.0  # waypoint chords vs arcs
    X, U, sigma, directions = [], [], [], []
    s0 = 0.0
    for (d, length), n in zip(groups, count, strict=True):
        for part in range(n):
            a = s0 + length * part / n
            b = s0 + length * (part + 1) / n
            # trapezoidal speed: zero at both ends, constant cruise between; nodes sit
            # where the first-order-hold speed profile carries the car
            seg_len = b - a
            cruise = 0.8 * max_speed
            dur = max(seg_len * (K - 1) / (cruise * (K - 2)), 0.05)
            v = np.full(K, cruise)
            v[0] = v[-1] = 0.0
            travelled = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
            frac = travelled / travelled[-1]
            s_nodes = (a + frac * seg_len) / scale
            x = np.stack([np.interp(s_nodes, s_dense, P[:, i]) for i in range(3)], axis=1)
            v = d * v * (seg_len / dur) / (cruise * (K - 2) / (K - 1)) if seg_len > 1e-9 else 0 * v
            kappa = (np.gradient(x[:, 2], s_nodes * scale) * d if seg_len > 1e-6 else np.zeros(K))
            X.append(x)
            U.append(np.stack([v, np.clip(kappa, -1 / turn_radius, 1 / turn_radius)], axis=1))
            sigma.append(dur)
            directions.append(int(d))
        s0 += length
    X = np.concatenate(X)
    turns = np.round((X[-1, 2] - goal[2]) / (2 * np.pi))
    goal_unwrapped = np.array([goal[0], goal[1], goal[2] + 2 * np.pi * turns])
    X[0], X[-1] = start, goal_unwrapped
    return Guess(X, np.concatenate(U), np.array(sigma), tuple(directions), goal_unwrapped)
