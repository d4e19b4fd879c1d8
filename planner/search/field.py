"""The scene as a distance field, and a fast whole-car collision test built on it.

The field stores, on a square grid, each cell's distance (m) to the nearest cell that
touches an obstacle or lies outside the bounds. The car's body is covered by a row of
discs; a pose whose discs all clear the field is certainly free, and only the poses the
field cannot decide are checked exactly with shapely (:class:`CollisionChecker`). The
answer is always the exact one; the field only makes most answers cheap.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.ndimage import distance_transform_edt

from park_env.geometry import CollisionChecker
from park_env.kinematics import body_to_world
from park_env.scenario import Scenario

#: Metres around the obstacles, the start and the goal searched when a scene has no bounds.
UNBOUNDED_PAD_M = 10.0


def search_region(scenario: Scenario) -> tuple[float, float, float, float]:
    """The box (xmin, ymin, xmax, ymax) in m that the search may use: the bounds, or a box
    :data:`UNBOUNDED_PAD_M` around the obstacles, the start and the goal."""
    if scenario.bounds is not None:
        return tuple(float(b) for b in scenario.bounds)
    points = [np.asarray(scenario.start[:2]), np.asarray(scenario.goal[:2])]
    points += [np.asarray(p, dtype=float) for p in scenario.obstacles]
    stacked = np.vstack(points)
    lo, hi = stacked.min(0) - UNBOUNDED_PAD_M, stacked.max(0) + UNBOUNDED_PAD_M
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


@dataclass(frozen=True)
class DistanceField:
    """Distances on a grid: ``distance[i, j]`` is for the cell centred at
    ``origin + (i + 0.5, j + 0.5) * resolution``.

    Attributes:
        origin: (x, y) of the grid's lower-left corner (m).
        resolution: cell side (m).
        distance: (nx, ny) distance (m) from each cell centre to the nearest blocked cell
            centre; 0 in blocked cells (those touching an obstacle or outside the region).
    """

    origin: tuple[float, float]
    resolution: float
    distance: np.ndarray

    @classmethod
    def of(cls, scenario: Scenario, resolution: float = 0.1) -> DistanceField:
        xmin, ymin, xmax, ymax = search_region(scenario)
        pad = 2 * resolution
        origin = (xmin - pad, ymin - pad)
        nx = math.ceil((xmax - xmin + 2 * pad) / resolution)
        ny = math.ceil((ymax - ymin + 2 * pad) / resolution)
        xs = origin[0] + (np.arange(nx) + 0.5) * resolution
        ys = origin[1] + (np.arange(ny) + 0.5) * resolution
        # A cell is blocked if any point of it may be an obstacle's: its centre lies within
        # half a diagonal of an obstacle or of the outside of the region. Each obstacle is
        # tested only on the cells of its bounding box (most of the grid is far from all).
        reach = resolution * math.sqrt(0.5)
        inside_x = (xs > xmin + reach) & (xs < xmax - reach)
        inside_y = (ys > ymin + reach) & (ys < ymax - reach)
        blocked = ~(inside_x[:, None] & inside_y[None, :])
        for polygon in scenario.obstacles:
            grown = shapely.Polygon(polygon).buffer(reach)
            x0, y0, x1, y1 = grown.bounds
            i0, i1 = np.searchsorted(xs, x0), np.searchsorted(xs, x1, side="right")
            j0, j1 = np.searchsorted(ys, y0), np.searchsorted(ys, y1, side="right")
            if i0 < i1 and j0 < j1:
                shapely.prepare(grown)
                gx, gy = np.meshgrid(xs[i0:i1], ys[j0:j1], indexing="ij")
                blocked[i0:i1, j0:j1] |= shapely.intersects_xy(grown, gx, gy)
        distance = distance_transform_edt(~blocked) * resolution
        return cls(origin, float(resolution), distance)

    def distance_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (m) on the distance from each point (..., 2) to anything
        blocked: the cell's distance less / plus one cell diagonal (quantisation of the
        point, and a blocked cell centre lies within half a diagonal of what blocks it).
        Off the grid: (-inf, +inf)."""
        ij = np.floor((points - np.asarray(self.origin)) / self.resolution).astype(int)
        nx, ny = self.distance.shape
        on = (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
        cell = np.full(points.shape[:-1], np.nan)
        cell[on] = self.distance[ij[..., 0][on], ij[..., 1][on]]
        slack = self.resolution * math.sqrt(2.0)
        return (np.where(on, cell - slack, -np.inf), np.where(on, cell + slack, np.inf))


@dataclass(frozen=True)
class BodyDiscs:
    """Discs on the car's axis (body frame, m): their union with radius ``cover``
    covers the body, and each disc of its radius in ``inside`` lies within the body.
    Free if every covering disc clears the obstacles; colliding if any inner disc
    touches one. The point model: one disc of radius 0 at the rear axle."""

    centres: np.ndarray  # (n, 2)
    cover: float
    inside: np.ndarray  # (n,)

    @classmethod
    def of(cls, scenario: Scenario, overhang_m: float = 0.05) -> BodyDiscs:
        """Discs sticking out sideways by at most ``overhang_m`` beyond the body."""
        if scenario.collision_model == "point":
            return cls(np.zeros((1, 2)), 0.0, np.zeros(1))
        v = scenario.vehicle
        half_width = v.width / 2
        radius = half_width + overhang_m
        half_span = math.sqrt(radius**2 - half_width**2)  # each disc covers 2 * this
        count = max(1, math.ceil(v.length / (2 * half_span)))
        half_span = v.length / (2 * count)
        xs = -v.rear_overhang + half_span * (2 * np.arange(count) + 1)
        front = v.wheelbase + v.front_overhang
        inside = np.minimum(half_width, np.minimum(xs + v.rear_overhang, front - xs))
        return cls(np.column_stack([xs, np.zeros(count)]), math.hypot(half_span, half_width),
                   inside)


class FastCollisionChecker:
    """Exact whole-car collision tests of many poses, most decided by a distance field.

    The field is built on first use (1-55 ms on the built-in scenes): it pays off over the
    thousands of small queries of a search, not for a few hundred poses at once, which
    ``exact`` answers faster.
    """

    def __init__(self, scenario: Scenario, checker: CollisionChecker | None = None,
                 resolution: float = 0.1, disc_overhang_m: float = 0.05) -> None:
        self.exact = checker or CollisionChecker(scenario)
        self.scenario = scenario
        self.resolution = resolution
        self.discs = BodyDiscs.of(scenario, disc_overhang_m)
        self.exact_checks = 0  # poses the field could not decide (a statistic only)

    @functools.cached_property
    def field(self) -> DistanceField:
        """The scene's distance field at ``resolution`` (m)."""
        return DistanceField.of(self.scenario, self.resolution)

    def disc_bounds(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (m) on the distance from each body disc's centre to
        anything blocked, per pose (..., 3): arrays (..., discs)."""
        return self.field.distance_bounds(body_to_world(poses, self.discs.centres))

    def room(self, poses: np.ndarray, low: np.ndarray | None = None) -> np.ndarray:
        """A lower bound (m) on each pose's (..., 3) clearance from the field alone (it may
        be negative near obstacles, where it says nothing); ``low``: the poses' lower
        :meth:`disc_bounds`, if known."""
        if low is None:
            low, _ = self.disc_bounds(poses)
        return np.min(low, axis=-1) - self.discs.cover

    def collides(self, poses: np.ndarray,
                 bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Boolean per pose (..., 3): the body touches an obstacle or leaves the bounds;
        ``bounds``: the poses' :meth:`disc_bounds`, if known."""
        poses = np.asarray(poses, dtype=float)
        flat = poses.reshape(-1, 3)
        if bounds is None:
            low, high = self.disc_bounds(flat)
        else:
            low, high = (b.reshape(len(flat), -1) for b in bounds)
        clear, hit = self._decided(low, high)
        unsure = ~clear & ~hit
        if np.any(unsure):
            self.exact_checks += int(unsure.sum())
            hit[unsure] = self.exact.collides(flat[unsure])
        return hit.reshape(poses.shape[:-1])

    def paths_collide(self, paths: np.ndarray,
                      bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Boolean per path (..., n, 3): any of its poses collides (exact, as
        :meth:`collides`); the exact test runs only on the undecided poses of paths on
        which the field finds no certain hit. ``bounds``: the poses' :meth:`disc_bounds`."""
        paths = np.asarray(paths, dtype=float)
        flat = paths.reshape(-1, paths.shape[-2], 3)
        if bounds is None:
            low, high = self.disc_bounds(flat)
        else:
            low, high = (b.reshape(flat.shape[:2] + (-1,)) for b in bounds)
        clear, hit = self._decided(low, high)
        out = hit.any(axis=1)
        path, pose = np.nonzero(~clear & ~out[:, None])
        if len(path):
            self.exact_checks += len(path)
            out[path[self.exact.collides(flat[path, pose])]] = True
        return out.reshape(paths.shape[:-2])

    def first_collision(self, poses: np.ndarray, chunk: int = 40) -> int | None:
        """Index of the first colliding pose of a sequence (n, 3), or None (exact): the
        field decides most poses at once, and the undecided ones before its first certain
        hit are tested exactly ``chunk`` at a time, in order, until one collides."""
        poses = np.asarray(poses, dtype=float)
        clear, hit = self._decided(*self.disc_bounds(poses))
        certain = np.flatnonzero(hit)
        end = int(certain[0]) if len(certain) else len(poses)
        unsure = np.flatnonzero(~clear[:end])
        for start in range(0, len(unsure), chunk):
            part = unsure[start:start + chunk]
            self.exact_checks += len(part)
            found = np.flatnonzero(self.exact.collides(poses[part]))
            if len(found):
                return int(part[found[0]])
        return end if len(certain) else None

    def _decided(self, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the field decides of poses with disc bounds ``low``, ``high`` (..., discs):
        certainly clear (every covering disc clears) and certainly hitting (an inner disc
        touches), each (...); the rest need the exact test."""
        clear = np.all(low >= self.discs.cover, axis=-1)
        return clear, np.any(high < self.discs.inside, axis=-1) & ~clear
