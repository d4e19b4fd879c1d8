"""Hybrid A*: a collision-free route for the whole car through any polygon scene.

The search of Autoware's, Apollo's and the TPCAP winners' parking planners (Dolgov et
al., 2010). Nodes are continuous poses, deduplicated by the grid cell (x, y, heading)
they fall in. Each expansion drives short arcs at a few steering levels, forward and in
reverse, checked for the whole car (:class:`FastCollisionChecker`); costs are length,
gear changes and steering. The cost-to-go is :class:`GoalDistance`. Every few
expansions, and at every one near the goal, the shortest Reeds-Shepp path to the goal is
tried (the analytic expansion): when it is clear the search is done. Most shots end in
a tight goal's neighbours, so each is first held against how far every kind of last
segment (gear and turn) can reach back from the goal clear, found once per query.

The search is deterministic (ties are broken by insertion order) and bounded by a count
of expansions, never by wall time. A search that empties its open list has visited every
cell the car can reach at its resolution: at the finest resolution tried, that is the
"no path" the planner reports as ``infeasible``.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from park_env.kinematics import arc_step, wrap_angle
from park_env.scenario import Scenario
from planner.search.field import FastCollisionChecker, search_region
from planner.search.heuristic import GoalDistance
from planner.warm_start import CUSP_COST_M, Route, gear_groups, reeds_shepp_path, starts_in

SearchStatus = Literal["found", "exhausted", "expansion_limit", "start_blocked", "other_gear"]


@dataclass(frozen=True)
class SearchSettings:
    """The lattice and costs of one Hybrid A* search."""

    xy_resolution_m: float = 0.5  #: side of the cells poses are deduplicated in (m)
    heading_bins: int = 72  #: heading cells over a full turn
    step_m: float = 0.8  #: arc length of one motion primitive (m)
    sample_spacing_m: float = 0.2  #: collision samples along a primitive at most this far apart (m)
    steer_levels: int = 5
    """Curvatures per gear, evenly from full lock left to full right (odd, so that
    straight is one)."""
    reverse_factor: float = 1.0  #: cost per metre driven in reverse, per metre forward
    gear_switch_cost_m: float = CUSP_COST_M  #: cost of a gear change (m of driving)
    steer_cost_m: float = 0.1  #: cost per metre driven at full lock (m), less towards straight
    steer_change_cost_m: float = 0.2
    """Cost of swinging the steering from straight to full lock between two primitives
    (m)."""
    proximity_m: float = 0.5
    """A primitive ending with less than this much room (m, from the distance field) costs
    up to ``proximity_cost_m`` more: routes keep clear of obstacles where they can, which
    gives SCvx room to move its nodes."""
    proximity_cost_m: float = 1.0  #: the extra cost of a primitive ending with no room at all (m)
    analytic_every: int = 10  #: try the Reeds-Shepp shot every this many expansions ...
    analytic_near_m: float = 8.0
    """... and at every expansion this close to the goal (m) with nothing between the two
    in 2-D."""
    heuristic_weight: float = 1.0
    """The cost-to-go counts this many times (above 1: fewer expansions, a route up to
    that factor longer; SCvx shortens it after)."""
    max_expansions: int = 5_000  #: the search stops, without a result, after this many expansions
    field_resolution_m: float = 0.1  #: grid side of the distance field (m)
    heuristic_resolution_m: float = 0.5  #: grid side of the 2-D cost-to-go (m)

    def finer(self) -> SearchSettings:
        """The same search on a lattice twice as fine in position and heading."""
        return replace(self, xy_resolution_m=self.xy_resolution_m / 2,
                       heading_bins=2 * self.heading_bins, step_m=self.step_m / 2,
                       steer_levels=2 * self.steer_levels - 1)


@dataclass(frozen=True)
class SearchResult:
    """What a search returns: a route when ``status`` is ``"found"``.

    Attributes:
        status: ``"found"``; ``"exhausted"`` (every reachable cell visited, no route);
            ``"expansion_limit"``; ``"start_blocked"`` (the start pose collides);
            ``"other_gear"`` (the search from the goal found a route only in the gear
            that ``first_direction`` excludes).
        reason: in words.
        route: the route, start to goal, or None.
        expansions: nodes expanded.
    """

    status: SearchStatus
    reason: str
    route: Route | None
    expansions: int


@dataclass(frozen=True)
class _Node:
    pose: np.ndarray  # (3,) wrapped heading
    g: float
    parent: int  # index into the node list, -1 for the start
    motion: np.ndarray  # (n, 3) samples driven from the parent, empty for the start
    direction: int  # +1 / -1, 0 for the start
    curvature: float


class HybridAStar:
    """A Hybrid A* search of one scene, for any number of queries on one lattice.

    Args:
        scenario: the scene (its start and goal are the default query).
        settings: the lattice and costs.
        checker: a fast collision checker of the scene to share, else one is built.
    """

    def __init__(self, scenario: Scenario, settings: SearchSettings | None = None,
                 checker: FastCollisionChecker | None = None) -> None:
        self.scenario = scenario
        self.settings = s = settings or SearchSettings()
        self.checker = checker or FastCollisionChecker(scenario, resolution=s.field_resolution_m)
        self.region = search_region(scenario)
        self.turn_radius = scenario.vehicle.min_turning_radius
        self.kmax = 1.0 / self.turn_radius
        curvatures = np.linspace(self.kmax, -self.kmax, s.steer_levels)
        self.directions = np.repeat([1, -1], s.steer_levels)
        self.curvatures = np.tile(curvatures, 2)
        samples = max(1, math.ceil(s.step_m / s.sample_spacing_m))
        ds = s.step_m * np.arange(1, samples + 1) / samples
        count = len(self.directions)
        # each primitive's samples in the frame of the pose it starts from
        self.local = arc_step(np.zeros((count, samples, 3)), self.directions[:, None] * ds,
                              self.curvatures[:, None], 1.0)
        gear = np.where(self.directions < 0, s.reverse_factor, 1.0)
        self.motion_cost = s.step_m * (gear + s.steer_cost_m * np.abs(self.curvatures) / self.kmax)

    # ------------------------------------------------------------------ public
    def search(self, start: np.ndarray | None = None, goal: np.ndarray | None = None,
               first_direction: int | None = None) -> SearchResult:
        """A route from ``start`` to ``goal`` (default: the scenario's), beginning in gear
        ``first_direction`` (+1 / -1; ``None``: either)."""
        s = self.settings
        start = np.asarray(self.scenario.start if start is None else start, dtype=float)
        goal = np.asarray(self.scenario.goal if goal is None else goal, dtype=float)
        if self.checker.collides(start[None])[0]:
            return SearchResult("start_blocked", "the start pose collides", None, 0)
        heuristic = GoalDistance(self.scenario, self.checker.field, goal,
                                 s.heuristic_resolution_m)
        root = start.copy()  # its heading as given: the route continues from it
        nodes = [_Node(root, 0.0, -1, np.zeros((0, 3)), 0, 0.0)]
        best_g = {self._cell(root): 0.0}
        closed: set[tuple[int, int, int]] = set()
        approach = self.approach_room(goal)
        h0 = float(heuristic(root[None])[0])
        open_list = [(h0, 0, 0)]
        tie = 1
        expansions = 0
        while open_list:
            _, _, index = heapq.heappop(open_list)
            node = nodes[index]
            cell = self._cell(node.pose)
            if cell in closed:
                continue
            closed.add(cell)
            expansions += 1
            if expansions > s.max_expansions:
                return SearchResult("expansion_limit", f"no route within {s.max_expansions} "
                                    "expansions", None, expansions - 1)
            if expansions % s.analytic_every == 1 or self._in_sight(node.pose, goal, heuristic):
                tail = self._shot(node.pose, goal, approach)
                if tail is not None and (index > 0 or starts_in(tail, first_direction)):
                    return SearchResult("found", f"found after {expansions} expansions",
                                        self._route(nodes, index, tail), expansions)
            for child in self._children(node, index, heuristic):
                g, h, motion, direction, curvature = child
                if index == 0 and first_direction not in (None, direction):
                    continue
                key = self._cell(motion[-1])
                if key in closed or g >= best_g.get(key, math.inf) - 1e-9:
                    continue
                best_g[key] = g
                nodes.append(_Node(motion[-1], g, index, motion, direction, curvature))
                heapq.heappush(open_list, (g + s.heuristic_weight * h, tie, len(nodes) - 1))
                tie += 1
        return SearchResult("exhausted", f"every cell reachable at {s.xy_resolution_m} m / "
                            f"{360 / s.heading_bins:.1f} deg visited ({expansions} expansions) "
                            "without reaching the goal", None, expansions)

    # ------------------------------------------------------------------ internals
    def _cell(self, pose: np.ndarray) -> tuple[int, int, int]:
        s = self.settings
        heading = (float(pose[2]) + math.pi) % (2 * math.pi)
        return (math.floor((pose[0] - self.region[0]) / s.xy_resolution_m),
                math.floor((pose[1] - self.region[1]) / s.xy_resolution_m),
                int(heading / (2 * math.pi) * s.heading_bins) % s.heading_bins)

    def _children(self, node: _Node, index: int, heuristic: GoalDistance):
        """(g, h, motion samples, direction, curvature) of each clear primitive."""
        s = self.settings
        x, y, th = node.pose
        c, sn = math.cos(th), math.sin(th)
        L = self.local
        world = np.empty_like(L)
        world[..., 0] = x + c * L[..., 0] - sn * L[..., 1]
        world[..., 1] = y + sn * L[..., 0] + c * L[..., 1]
        world[..., 2] = wrap_angle(th + L[..., 2])
        ends = world[:, -1]
        xmin, ymin, xmax, ymax = self.region
        inside = ((ends[:, 0] >= xmin) & (ends[:, 0] <= xmax) & (ends[:, 1] >= ymin)
                  & (ends[:, 1] <= ymax))
        clear = inside.copy()
        low, high = self.checker.disc_bounds(world)  # (primitives, samples, discs)
        if np.any(inside):
            clear[inside] = ~self.checker.paths_collide(world[inside],
                                                        (low[inside], high[inside]))
        if not np.any(clear):
            return []
        g = node.g + self.motion_cost
        if node.direction != 0:
            g = g + s.gear_switch_cost_m * (self.directions != node.direction)
            g = g + s.steer_change_cost_m * np.abs(self.curvatures - node.curvature) / self.kmax
        if s.proximity_cost_m > 0:
            room = np.clip(self.checker.room(ends, low[:, -1]), 0.0, s.proximity_m)
            g = g + s.proximity_cost_m * (1.0 - room / s.proximity_m)
        h = np.full(len(g), np.inf)
        h[clear] = heuristic(ends[clear])
        return [(float(g[p]), float(h[p]), world[p], int(self.directions[p]),
                 float(self.curvatures[p])) for p in np.flatnonzero(clear & np.isfinite(h))]

    def _in_sight(self, pose: np.ndarray, goal: np.ndarray, heuristic: GoalDistance) -> bool:
        """Near the target with nothing in between in 2-D: the grid distance is about the
        straight-line one. Only then is a Reeds-Shepp shot likely to be clear."""
        planar = float(heuristic.planar(pose[None, :2])[0])
        straight = math.hypot(pose[0] - goal[0], pose[1] - goal[1])
        return planar <= self.settings.analytic_near_m and planar <= 1.2 * straight + 0.5

    def approach_room(self, goal: np.ndarray) -> dict[tuple[int, str], float]:
        """For each kind of last Reeds-Shepp segment, (direction, turn), the arc length
        (m) back from the goal at which that segment first collides (inf: never within a
        full turn or the search region's diagonal). Sampled every 0.05 m: a last segment
        at least this long contains that colliding pose, so its shot is not sampled."""
        xmin, ymin, xmax, ymax = self.region
        reach = max(2 * math.pi * self.turn_radius, math.hypot(xmax - xmin, ymax - ymin))
        back = np.arange(1, math.ceil(reach / 0.05) + 1) * 0.05
        room = {}
        for direction in (1, -1):
            for turn, sign in (("left", 1.0), ("right", -1.0), ("straight", 0.0)):
                poses = arc_step(np.broadcast_to(goal, (len(back), 3)), -direction * back,
                                 sign * self.kmax, 1.0)
                hit = self.checker.first_collision(poses)
                room[direction, turn] = math.inf if hit is None else float(back[hit])
        return room

    def _shot(self, pose: np.ndarray, goal: np.ndarray,
              approach: dict[tuple[int, str], float]) -> Route | None:
        """The shortest Reeds-Shepp route from ``pose`` to the goal, if it is clear: its
        last segment held against ``approach`` (:meth:`approach_room`), then checked
        every 0.5 m (most shots collide), then every 0.1 m."""
        path = reeds_shepp_path(pose, goal, self.turn_radius, 0.5)
        last = next((seg for seg in reversed(path.segments) if abs(seg.length) > 1e-9), None)
        if last is not None and abs(last.length) >= approach[int(last.direction), last.type]:
            return None
        if self.checker.paths_collide(Route.from_rs(path, step=0.5).poses[1:]):
            return None
        route = Route.from_rs(path, step=0.1)
        if self.checker.paths_collide(route.poses[1:]):
            return None
        return route

    def _route(self, nodes: list[_Node], index: int, tail: Route) -> Route:
        """The searched primitives from the start to ``nodes[index]``, then ``tail``."""
        chain = []
        while index > 0:
            chain.append(nodes[index])
            index = nodes[index].parent
        chain.reverse()
        if not chain:
            return tail
        poses = [nodes[0].pose[None]]
        s_parts = [np.zeros(1)]
        travelled = 0.0
        for node in chain:
            samples = len(node.motion)
            poses.append(node.motion)
            s_parts.append(travelled + self.settings.step_m * np.arange(1, samples + 1) / samples)
            travelled += self.settings.step_m
        P = np.vstack(poses)
        P[:, 2] = np.unwrap(P[:, 2])
        head = Route(np.concatenate(s_parts), P,
                     gear_groups((node.direction, self.settings.step_m) for node in chain))
        return head.then(tail)


def search_route(scenario: Scenario, settings: SearchSettings | None = None,
                 levels: int = 2, checker: FastCollisionChecker | None = None,
                 first_direction: int | None = None) -> SearchResult:
    """Search on up to ``levels`` lattices, each twice as fine as the last, until one
    finds a route. The result is the first route found; else ``"exhausted"`` when both
    directions of the last lattice were, and the other direction's verdict when not.

    Each lattice is searched from the end with less room first: the car drives out of a
    tight gap more easily than it shoots into one, and the path out, driven backwards,
    is a path in. Only when both directions are exhausted does the next lattice start: a
    finer lattice can pass a gap the coarse one proved closed, but where the coarse search
    ran out of expansions, the finer one, with shorter steps, covers less ground still.

    With ``first_direction`` the route begins in that gear: the search from the start
    leaves it only in that gear, and a route found from the goal counts only if it
    leaves the start in it (status ``"other_gear"`` otherwise, which proves nothing).
    ``"exhausted"`` then proves that no route begins in that gear."""
    settings = settings or SearchSettings()
    checker = checker or FastCollisionChecker(scenario, resolution=settings.field_resolution_m)
    start, goal = np.asarray(scenario.start, float), np.asarray(scenario.goal, float)
    room = checker.exact.clearance(np.vstack([start, goal]))
    outward = bool(room[1] < room[0])  # the goal is tighter: search from it first
    total = 0
    for _ in range(levels):
        search = HybridAStar(scenario, settings, checker)
        verdicts = []
        for backwards in (outward, not outward):
            if backwards:
                result = search.search(start=goal, goal=start)
                if result.route is not None:
                    result = replace(result, route=_retrace(result.route, start, goal))
                    if not starts_in(result.route, first_direction):
                        result = SearchResult("other_gear", "the route found from the goal "
                                              "leaves the start in the other gear", None,
                                              result.expansions)
            else:
                result = search.search(first_direction=first_direction)
            total += result.expansions
            if result.status == "found":
                return replace(result, expansions=total)
            verdicts.append(result)
        unproven = [r for r in verdicts if r.status != "exhausted"]
        if unproven:
            return replace(unproven[0], expansions=total)
        settings = settings.finer()
    return replace(verdicts[-1], expansions=total)


def _retrace(route: Route, start: np.ndarray, goal: np.ndarray) -> Route:
    """A goal-to-start route driven the other way, its headings continuous from the
    start's heading."""
    forward = route.reversed()
    poses = forward.poses.copy()
    poses[:, 2] += start[2] - poses[0, 2]
    return replace(forward, poses=poses)
