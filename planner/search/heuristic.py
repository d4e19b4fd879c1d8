"""Cost-to-go estimates for the search: an obstacle-aware 2-D distance to the goal, and
the turning the car still has to do.

The 2-D part is Dijkstra's algorithm from the goal over an 8-connected grid on which a
disc inside the car (at the rear axle) fits; it sees walls and rows of parked cars that
the Reeds-Shepp distance ignores. The turning part is the minimum turning radius times
the heading still to turn: the rear axle turns at most 1/R rad per metre.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from park_env.kinematics import wrap_angle
from park_env.scenario import Scenario
from planner.search.field import DistanceField


def axle_disc_radius(scenario: Scenario) -> float:
    """Radius (m) of the largest disc about the rear axle inside the body (0 for a point)."""
    if scenario.collision_model == "point":
        return 0.0
    v = scenario.vehicle
    return min(v.width / 2, v.rear_overhang, v.wheelbase + v.front_overhang)


def _neighbour_pairs(shape: tuple[int, int], di: int, dj: int) -> tuple[tuple, tuple]:
    """Index slices (a, b) such that cell a[k] and cell b[k] are neighbours (di, dj) apart."""
    nx, ny = shape
    i0, i1, j0, j1 = max(0, -di), nx - max(0, di), max(0, -dj), ny - max(0, dj)
    return (slice(i0, i1), slice(j0, j1)), (slice(i0 + di, i1 + di), slice(j0 + dj, j1 + dj))


class GoalDistance:
    """Obstacle-aware cost-to-go (m) of a pose, precomputed once per scene.

    Args:
        scenario: the scene; field: its distance field.
        goal: the goal pose (m, m, rad).
        resolution: the 2-D grid's cell side (m).
    """

    def __init__(self, scenario: Scenario, field: DistanceField, goal: np.ndarray,
                 resolution: float = 0.5) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.turn_radius = scenario.vehicle.min_turning_radius
        step = max(1, round(resolution / field.resolution))
        self.resolution = field.resolution * step
        self.origin = np.asarray(field.origin)
        # optimistic: a cell is open if the disc may fit anywhere near its centre
        coarse = field.distance[::step, ::step] + self.resolution
        open_ = coarse >= axle_disc_radius(scenario)
        gi, gj = self._cell(self.goal[:2])
        nx, ny = open_.shape
        if 0 <= gi < nx and 0 <= gj < ny:
            open_[gi, gj] = True
        self.shape = open_.shape
        index = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, weights = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a, b = _neighbour_pairs(open_.shape, di, dj)
            both = open_[a] & open_[b]
            ia, ib = index[a][both], index[b][both]
            rows += [ia, ib]
            cols += [ib, ia]
            weights += [np.full(2 * len(ia), math.hypot(di, dj) * self.resolution)]
        graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(nx * ny, nx * ny)).tocsr()
        if 0 <= gi < nx and 0 <= gj < ny:
            self.distance = dijkstra(graph, indices=int(index[gi, gj])).reshape(nx, ny)
        else:
            self.distance = np.full((nx, ny), np.inf)

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        i, j = np.floor((np.asarray(xy) - self.origin) / self.resolution).astype(int)
        return int(i), int(j)

    def planar(self, xy: np.ndarray) -> np.ndarray:
        """Grid distance (m) from points (n, 2) to the goal, less a cell diagonal of slack;
        inf where the grid says the goal cannot be reached, the straight-line distance
        off the grid."""
        ij = np.floor((xy - self.origin) / self.resolution).astype(int)
        nx, ny = self.shape
        on = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        out = np.hypot(xy[:, 0] - self.goal[0], xy[:, 1] - self.goal[1])
        out[on] = np.maximum(self.distance[ij[on, 0], ij[on, 1]] - self.resolution * math.sqrt(2),
                             0.0)
        return out

    def __call__(self, poses: np.ndarray) -> np.ndarray:
        """Cost-to-go estimate (m) of poses (n, 3)."""
        turning = self.turn_radius * np.abs(wrap_angle(poses[:, 2] - self.goal[2]))
        return np.maximum(self.planar(poses[:, :2]), turning)
