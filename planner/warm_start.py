"""First guesses: the paper's straight lines, and the Reeds-Shepp warm start.

A guess is node states X (N, 3), controls U (N, 2) = [speed, curvature], section
durations sigma (S,) in s, and the driving direction of each section. Without a
warm start the directions are chosen from a short ordered list of patterns.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import rsplan
import rsplan.curves
import rsplan.helpers

from park_env.kinematics import arc_end, arc_step, wrap_angle
from planner.discretisation import Layout


@dataclass(frozen=True)
class Guess:
    """A first reference for SCvx: node states X (N, n_x) and controls U (N, n_u) laid
    out by ``layout``, section durations sigma (S,) s, each section's gear (+1 forward,
    -1 reverse) and the goal pose with its heading unwrapped to match the guess."""

    X: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    directions: tuple[int, ...]
    goal: np.ndarray
    layout: Layout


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
    S = layout.sections
    frac = np.concatenate([np.linspace(i / S, (i + 1) / S, K)
                           for i, K in enumerate(layout.section_nodes)])
    X = start + frac[:, None] * (goal - start)
    distance = float(np.linalg.norm(goal[:2] - start[:2]))
    sigma = np.full(S, max(2.0 * distance / (S * max_speed), 1.0))
    return Guess(X, np.zeros((layout.nodes, 2)), sigma, tuple(directions), goal, layout)


def direction_candidates(
    start: np.ndarray, goal: np.ndarray, sections: int
) -> list[tuple[int, ...]]:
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


def reeds_shepp_candidates(start: np.ndarray, goal: np.ndarray, turn_radius: float,
                           step: float = 0.05) -> list:
    """Every Reeds-Shepp word joining start and goal, shortest first (rsplan)."""
    # rsplan's path() returns only the shortest; its curves module has every family
    start, goal = tuple(map(float, start)), tuple(map(float, goal))
    x, y, phi = rsplan.helpers.change_base(start, goal)
    paths = [path for family in (rsplan.curves.csc, rsplan.curves.ccc, rsplan.curves.cccc,
                                 rsplan.curves.ccsc, rsplan.curves.cscc, rsplan.curves.ccscc)
             for path in family(start, goal, step, x, y, phi, turn_radius)]
    return sorted(paths, key=lambda p: p.total_length)


def gear_groups(moves: Iterable[tuple[int, float]]) -> tuple[tuple[int, float], ...]:
    """``(direction, length m)`` moves, in order, with consecutive moves in one gear
    merged (their lengths summed in order): a :class:`Route`'s ``groups``."""
    groups: list[tuple[int, float]] = []
    for direction, length in moves:
        if groups and groups[-1][0] == direction:
            groups[-1] = (direction, groups[-1][1] + length)
        else:
            groups.append((direction, length))
    return tuple(groups)


#: Curvature sign of an rsplan segment type (times 1 / turn radius).
_CURVATURE = {"left": 1.0, "right": -1.0, "straight": 0.0}

#: Metres a gear change is worth when ranking detours (as Hybrid A*'s switch cost): each
#: one adds a section to the problem and a stop to the manoeuvre.
CUSP_COST_M = 2.0


@dataclass(frozen=True)
class Route:
    """A path to warm-start on: dense poses, their arc length, and gear groups.

    Attributes:
        s: arc length (m) at each sample, increasing from 0.
        poses: (n, 3) samples with continuous (unwrapped) heading.
        groups: ((direction, length m), ...) of consecutive motion in one gear.
    """

    s: np.ndarray
    poses: np.ndarray
    groups: tuple[tuple[int, float], ...]

    @property
    def length(self) -> float:
        return float(self.s[-1])

    @property
    def cost(self) -> float:
        """Length plus CUSP_COST_M per gear change: detours are ranked by this."""
        return self.length + CUSP_COST_M * (len(self.groups) - 1)

    @classmethod
    def from_rs(cls, path, step: float = 0.1) -> Route:
        """Sample an rsplan path analytically, every ``step`` m or less (one vectorised
        arc per sample, each from its segment's start pose).

        In rsplan a segment of type left/right/straight has curvature +1/R, -1/R or 0
        whatever its gear, and moves ``direction * |length|`` along the path. A segment
        of length L gets ``max(1, ceil(L / step))`` samples after its start, evenly spaced
        and the last exactly at L (``np.linspace``'s numbers).
        """
        start = np.asarray(path.start_pose, dtype=float)
        segments = [(int(seg.direction), _CURVATURE[seg.type] / seg.turn_radius,
                     abs(float(seg.length)))
                    for seg in path.segments if abs(float(seg.length)) > 1e-9]
        if not segments:
            return cls(np.zeros(1), start[None], ((1, 0.0),))
        direction, kappa, length = (np.array(v) for v in zip(*segments, strict=True))
        count = np.array([max(1, math.ceil(L / step)) for L in length])
        last = np.cumsum(count) - 1  # each segment's last sample
        of = np.repeat(np.arange(len(segments)), count)  # the segment of every sample
        ds = (np.arange(count.sum()) - (last - count + 1)[of] + 1) * (length / count)[of]
        ds[last] = length
        # each segment starts where the one before it ends
        origin = np.empty((len(segments), 3))
        x, y, heading = start
        for i, (d, k, L) in enumerate(segments):
            origin[i] = x, y, heading
            x, y, heading = arc_end(x, y, heading, d * L, k)
        poses = arc_step(origin[of], direction[of] * ds, kappa[of], 1.0)
        travelled = np.concatenate([[0.0], np.cumsum(length)[:-1]])
        return cls(np.concatenate([np.zeros(1), travelled[of] + ds]),
                   np.vstack([start[None], poses]),
                   gear_groups((d, L) for d, _, L in segments))

    def reversed(self) -> Route:
        """The same path driven from its end back to its start: poses in reverse order,
        every gear swapped (what was driven forward is now reversed over)."""
        return Route(self.length - self.s[::-1], self.poses[::-1].copy(),
                     tuple((-d, length) for d, length in reversed(self.groups)))

    def then(self, other: Route) -> Route:
        """This route followed by ``other`` (which starts where this one ends)."""
        P2 = other.poses[1:].copy()
        P2[:, 2] += self.poses[-1, 2] - other.poses[0, 2]  # continue the unwrapped heading
        return Route(np.concatenate([self.s, self.length + other.s[1:]]),
                     np.vstack([self.poses, P2]), gear_groups(self.groups + other.groups))


def starts_in(route: Route, direction: int | None) -> bool:
    """Whether ``route`` begins in gear ``direction`` (+1 / -1; ``None``: any)."""
    return direction is None or route.groups[0][0] == direction


def _words(start, goal, turn_radius, max_groups: int, max_words: int,
           first_direction: int | None = None) -> Iterator[Route]:
    """The ``max_words`` shortest Reeds-Shepp words, shortest first, sampled as they are
    asked for, without those that have more than ``max_groups`` gear groups or begin in
    another gear than ``first_direction``."""
    routes = (Route.from_rs(p) for p in reeds_shepp_candidates(start, goal, turn_radius)
              [:max_words])
    return (r for r in routes if len(r.groups) <= max_groups and starts_in(r, first_direction))


def _is_clear(collides: Callable[[np.ndarray], np.ndarray], poses: np.ndarray) -> bool:
    """No pose collides. Every 8th pose is checked first: most candidate routes hit an
    obstacle, and a hit among those is a hit of the route."""
    return not (np.any(collides(poses[::8])) or np.any(collides(poses)))


def _first_clear_word(start, goal, turn_radius, collides, max_groups: int,
                      max_words: int, first_direction: int | None = None) -> Route | None:
    """The shortest collision-free word of :func:`_words`, or None."""
    return next((r for r in _words(start, goal, turn_radius, max_groups, max_words,
                                   first_direction)
                 if _is_clear(collides, r.poses)), None)


def clear_reeds_shepp_route(start: np.ndarray, goal: np.ndarray, turn_radius: float,
                            collides: Callable[[np.ndarray], np.ndarray], max_groups: int,
                            max_words: int = 24, first_direction: int | None = None
                            ) -> Route | None:
    """The shortest collision-free Reeds-Shepp word with at most ``max_groups`` gear
    groups (beginning in gear ``first_direction``, if given) among the ``max_words``
    shortest, or None: the direct route, when there is one."""
    return _first_clear_word(start, goal, turn_radius, collides, max_groups, max_words,
                             first_direction)


def _best_word(start, goal, turn_radius, collides, max_groups: int, max_words: int,
               first_direction: int | None = None):
    """(route, colliding samples) of the shortest collision-free word, else the least
    colliding one; ``(None, inf)`` when no word has at most ``max_groups`` gear groups
    (and begins in gear ``first_direction``)."""
    routes: list[Route] = []
    for route in _words(start, goal, turn_radius, max_groups, max_words, first_direction):
        if collides is None or _is_clear(collides, route.poses):
            return route, 0
        routes.append(route)
    if not routes:
        return None, math.inf
    hits = [int(np.count_nonzero(collides(r.poses))) for r in routes]
    best = int(np.argmin(hits))
    return routes[best], hits[best]


def _start_side(start: np.ndarray, goal: np.ndarray) -> float:
    """+1 if the start lies to the left of the goal's heading line, else -1."""
    cg, sg = math.cos(goal[2]), math.sin(goal[2])
    return 1.0 if (-sg * (start[0] - goal[0]) + cg * (start[1] - goal[1])) >= 0 else -1.0


def _via_poses(start: np.ndarray, goal: np.ndarray, scales: tuple[float, ...]) -> list[np.ndarray]:
    """Intermediate poses for two-word detours, at each length scale (m).

    Poses on the goal's heading line (ahead of and behind it) and beside it towards
    the start (a driver lines up next to the slot), then on the start's heading line
    (a driver pulls forward or backs up first).
    """
    vias = []
    cg, sg = math.cos(goal[2]), math.sin(goal[2])
    side = _start_side(start, goal)
    cs, ss = math.cos(start[2]), math.sin(start[2])
    for scale in scales:
        for along in (0.25, -0.25, 0.5, -0.5, 1.0, 1.5):
            for lateral in (0.0, 0.5, 1.0):
                a, b = along * scale, side * lateral * scale
                vias.append(np.array([goal[0] + a * cg - b * sg, goal[1] + a * sg + b * cg,
                                      goal[2]]))
        for along in (0.5, -0.5, 1.0, -1.0, 2.0, -2.0):
            vias.append(np.array([start[0] + along * scale * cs, start[1] + along * scale * ss,
                                  start[2]]))
    return vias


def _angled_vias(start: np.ndarray, goal: np.ndarray, car_length: float) -> list[np.ndarray]:
    """Poses near the goal turned towards the start's side (a car half-way into a tight
    kerb-side gap, nose out): the turning point of a back-forth-back manoeuvre."""
    cg, sg = math.cos(goal[2]), math.sin(goal[2])
    side = _start_side(start, goal)
    vias = []
    for turn in (0.15, 0.3, 0.45):
        for along in (0.0, -0.1, 0.1):
            for lateral in (0.0, 0.1, 0.2):
                a, b = along * car_length, side * lateral * car_length
                vias.append(np.array([goal[0] + a * cg - b * sg, goal[1] + a * sg + b * cg,
                                      goal[2] + side * turn]))
    return vias


def reeds_shepp_guesses(
    layout: Layout, start: np.ndarray, goal: np.ndarray, turn_radius: float, max_speed: float,
    collides: Callable[[np.ndarray], np.ndarray] | None = None, max_words: int = 24,
    max_sections: int | None = None, car_length: float | None = None, alternatives: int = 2,
    first_direction: int | None = None,
) -> Iterator[Guess]:
    """Warm starts on Reeds-Shepp routes, best first; none if no route fits
    ``max_sections``.

    The first: without ``collides`` the shortest word. With it (a function of poses
    (n, 3) returning a boolean per pose), the shortest collision-free word; if every word
    collides, two words through an intermediate pose on the start's or the goal's heading
    line (a driver pulls forward or backs up before turning in), and failing that the
    least colliding word. The obstacle-blind optimum often drives through a parked car;
    a clear detour converges much faster. A route with more gear groups than
    ``layout.sections`` gets more sections, up to ``max_sections``.

    Then (computed only when asked for, i.e. when planning from the first one failed) up
    to ``alternatives`` collision-free routes with other gear patterns, cheapest first. A
    tight kerb-side gap, for one, may need a back-forth-back the shortest word lacks.

    With ``first_direction`` (+1 / -1) every route begins in that gear."""
    max_sections = max(max_sections or layout.sections, layout.sections)
    scales = (2 * turn_radius,) if car_length is None else (car_length, 2 * turn_radius)

    def detours(vias: list[np.ndarray]) -> Iterator[Route]:
        for via in vias:
            if collides(via[None])[0]:
                continue
            second = _first_clear_word(via, goal, turn_radius, collides, max_sections, 6)
            if second is None:
                continue
            first = _first_clear_word(start, via, turn_radius, collides, max_sections, 6,
                                      first_direction)
            if first is None:
                continue
            joined = first.then(second)
            if len(joined.groups) <= max_sections:
                yield joined

    def guess(route: Route) -> Guess:
        sections = max(layout.sections, len(route.groups))
        return route_guess(Layout.uniform(sections, layout.section_nodes[0]), route, start,
                           goal, turn_radius, max_speed)

    route, hits = _best_word(start, goal, turn_radius, collides, max_sections, max_words,
                             first_direction)
    clear: list[Route] | None = None  # the detours through _via_poses, once searched
    if collides is not None and hits > 0:
        clear = sorted(detours(_via_poses(start, goal, scales)), key=lambda r: r.cost)
        if clear:
            route = clear[0]
    if route is None:
        return
    first = guess(route)
    yield first
    if collides is None or alternatives <= 0:
        return
    if clear is None:
        clear = list(detours(_via_poses(start, goal, scales)))
    if car_length is not None:
        clear += detours(_angled_vias(start, goal, car_length))
    clear += [w for w in _words(start, goal, turn_radius, max_sections, max_words,
                                first_direction) if _is_clear(collides, w.poses)]
    tried = {first.directions}
    for other in sorted(clear, key=lambda r: r.cost):
        candidate = guess(other)
        if candidate.directions in tried:
            continue
        tried.add(candidate.directions)
        yield candidate
        alternatives -= 1
        if alternatives == 0:
            return


def route_guess(
    layout: Layout, route: Route, start: np.ndarray, goal: np.ndarray, turn_radius: float,
    max_speed: float,
) -> Guess:
    """Nodes on a route.

    Each gear group gets at least one section (long groups get the spare ones), which
    fixes each section's direction. Nodes are spread so that a trapezoidal speed
    profile (zero at the joins, cruising at 0.8 * max_speed) carries the car from node
    to node; curvature follows the route.
    """
    groups = route.groups
    S = layout.sections
    count = [1] * len(groups)
    for _ in range(S - len(groups)):
        count[int(np.argmax([g[1] / c for g, c in zip(groups, count, strict=True)]))] += 1
    s_dense, P = route.s, route.poses
    X, U, sigma, directions = [], [], [], []
    s0 = 0.0
    section_nodes = iter(layout.section_nodes)
    for (d, length), n in zip(groups, count, strict=True):
        for part in range(n):
            K = next(section_nodes)
            a = s0 + length * part / n
            seg_len = length / n
            # trapezoidal speed: zero at both ends, constant cruise between; nodes sit
            # where the first-order-hold speed profile carries the car
            cruise = 0.8 * max_speed
            dur = max(seg_len * (K - 1) / (cruise * (K - 2)), 0.05)
            v = np.full(K, cruise)
            v[0] = v[-1] = 0.0
            travelled = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]))])
            s_nodes = a + travelled / travelled[-1] * seg_len
            x = np.stack([np.interp(s_nodes, s_dense, P[:, i]) for i in range(3)], axis=1)
            if seg_len > 1e-6:
                v = d * v * (seg_len / dur) / (cruise * (K - 2) / (K - 1))
                kappa = np.gradient(x[:, 2], s_nodes) * d
            else:
                v, kappa = np.zeros(K), np.zeros(K)
            X.append(x)
            U.append(np.stack([v, np.clip(kappa, -1 / turn_radius, 1 / turn_radius)], axis=1))
            sigma.append(dur)
            directions.append(int(d))
        s0 += length
    X = np.concatenate(X)
    turns = np.round((X[-1, 2] - goal[2]) / (2 * np.pi))
    goal_unwrapped = np.array([goal[0], goal[1], goal[2] + 2 * np.pi * turns])
    X[0], X[-1] = start, goal_unwrapped
    return Guess(X, np.concatenate(U), np.array(sigma), tuple(directions), goal_unwrapped,
                 layout)
