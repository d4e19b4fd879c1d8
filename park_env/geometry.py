"""Collision and clearance queries of poses or whole trajectories against a scenario.

Vectorised with shapely 2: one call checks every pose of a trajectory. Under the
``"footprint"`` model the car body (a rectangle, see :mod:`park_env.vehicle`) must not
touch any obstacle and must lie inside the bounds; under ``"point"`` only the rear-axle
centre is checked.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import shapely

from park_env.kinematics import footprint_corners, wrap_angle

if TYPE_CHECKING:  # annotation only: park_env.scenario imports this module
    from park_env.scenario import Scenario


class CollisionChecker:
    """Answers collision and clearance queries for one scenario (geometry built once)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        polygons = [shapely.Polygon(p) for p in scenario.obstacles]
        self.obstacles = shapely.union_all(polygons) if polygons else shapely.Polygon()
        shapely.prepare(self.obstacles)
        if scenario.bounds is not None:
            self.region = shapely.box(*scenario.bounds)
            self.boundary = self.region.exterior
            shapely.prepare(self.region)
        else:
            self.region = None
            self.boundary = None

    def shapes(self, poses: np.ndarray) -> np.ndarray:
        """The geometry checked for each pose (N, 3): footprint polygons or points."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        if self.scenario.collision_model == "point":
            return shapely.points(poses[:, :2])
        return shapely.polygons(footprint_corners(self.scenario.vehicle, poses))

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Boolean per pose: touches an obstacle or leaves the bounds."""
        return self._collides(self.shapes(poses))

    def _collides(self, shapes: np.ndarray) -> np.ndarray:
        hit = shapely.intersects(self.obstacles, shapes)
        if self.region is not None:
            hit |= ~shapely.covers(self.region, shapes)
        return hit

    def clearance(self, poses: np.ndarray) -> np.ndarray:
        """Distance (m) per pose from the checked geometry to the nearest obstacle or bound.

        Zero when the pose is in collision; ``inf`` when the scenario has nothing to hit.
        """
        shapes = self.shapes(poses)
        distance = np.full(len(shapes), np.inf)
        if not self.obstacles.is_empty:
            distance = shapely.distance(self.obstacles, shapes)
        if self.boundary is not None:
            distance = np.minimum(distance, shapely.distance(self.boundary, shapes))
        distance[self._collides(shapes)] = 0.0
        return distance

    def path_collides(self, poses: np.ndarray, clearance: np.ndarray | None = None,
                      max_halvings: int = 12) -> np.ndarray:
        """Boolean per pose (N, 3) of a path: the pose touches, or the motion from it to the
        next one does (interpolated linearly in x, y and heading).

        Samples alone can miss a touch between them where the body closes on an obstacle
        fast. Clearance falls by at most the distance a point of the body moves, and over
        a step no point moves farther than ``|dxy| + |dheading| * reach`` (reach: the
        body's farthest point from the pose), so a step whose two clearances sum to more
        than that is clear all along. Any other step is halved, its midpoint checked, and
        so on until every part is proven clear or a touch is found; a part still unproven
        after ``max_halvings`` halvings (some microns long) counts as touching.
        ``clearance``: the poses' :meth:`clearance`, when already computed.
        """
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        clear = self.clearance(poses) if clearance is None else np.asarray(clearance)
        hit = clear <= 0.0
        if len(poses) < 2:
            return hit
        reach = self.reach()
        owner = np.flatnonzero(~hit[:-1] & ~hit[1:])
        a, b = poses[owner], poses[owner + 1]
        ca, cb = clear[owner], clear[owner + 1]
        for _ in range(max_halvings + 1):
            step = b - a
            step[:, 2] = wrap_angle(step[:, 2])  # the short way round
            moved = np.hypot(step[:, 0], step[:, 1]) + np.abs(step[:, 2]) * reach
            open_ = ca + cb <= moved
            owner, a, b, ca, cb, step = (x[open_] for x in (owner, a, b, ca, cb, step))
            if not len(owner):
                return hit
            mid = a + 0.5 * step
            cm = self.clearance(mid)
            touched = cm <= 0.0
            hit[owner[touched]] = True
            keep = ~touched & ~hit[owner]  # a step of a pose already hit needs no more
            owner, a, b, ca, cb, mid, cm = (x[keep] for x in (owner, a, b, ca, cb, mid, cm))
            owner = np.concatenate([owner, owner])
            a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
            ca, cb = np.concatenate([ca, cm]), np.concatenate([cm, cb])
        hit[owner] = True  # unproven after max_halvings: counted as touching
        return hit

    def reach(self) -> float:
        """The farthest point of the checked geometry from the pose's reference point
        (m): 0 for the point model."""
        if self.scenario.collision_model == "point":
            return 0.0
        corners = footprint_corners(self.scenario.vehicle, np.zeros((1, 3)))
        return float(np.max(np.hypot(corners[..., 0], corners[..., 1])))



def convex_parts(polygon: np.ndarray | list) -> list[np.ndarray]:
    """Split a simple polygon into convex pieces, each as CCW vertices (n, 2).

    Convex polygons come back whole; others are triangulated (constrained Delaunay),
    which is exact: the union of the pieces is the polygon. Repeated vertices are dropped
    (a zero-length edge has no normal).
    """
    shape = shapely.remove_repeated_points(shapely.Polygon(polygon), 1e-9)
    shape = shapely.geometry.polygon.orient(shape, sign=1.0)
    if shape.convex_hull.area - shape.area <= 1e-9 * max(shape.area, 1.0):
        return [np.asarray(shape.exterior.coords)[:-1]]
    pieces = shapely.constrained_delaunay_triangles(shape)
    return [
        np.asarray(shapely.geometry.polygon.orient(t, sign=1.0).exterior.coords)[:-1]
        for t in shapely.get_parts(pieces)
    ]
