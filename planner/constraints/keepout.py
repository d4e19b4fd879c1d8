"""Keep-out zones of polygonal obstacles as compound state-triggered constraints.

A convex piece with outward edge functions ``e_j(p) = n_j . p - d_j`` contains ``p`` iff
every ``e_j(p) < 0``. Keeping ``p`` out is the conjunction, over edges j, of the compound
STCs (AND trigger, Szmuk et al. 2019)

    [ max_{i != j} e_i(p) < 0 ]  =>  e_j(p) >= 0,      h_j = -min(max_{i != j} e_i, 0) * (-e_j)

(if ``p`` is inside every other edge's half-plane it must be outside edge j). The paper's
reverse-parking trigger ``[x < -b or x > b] => y >= 2`` is exactly this for its two
blocks (see :mod:`planner.constraints.triggers`).

Linearised at a reference, a trigger that is inactive there has a zero gradient, so a
node could jump into an obstacle in one step. The convexification used here looks
ahead: at each node it imposes the constraint of the edge whose trigger would fire
first, i.e. the best separating line of the reference, as a linear row. For the whole
car (``"footprint"``) the same holds for every body corner against a line that
separates the car rectangle from the piece (separating-axis theorem: edge normals of
both polygons and vertex-to-corner directions are the candidates), which keeps the
entire convex body clear, not only its corners. Non-convex obstacles are split into
convex pieces first. The true violation (penetration depth, m) feeds the merit.
"""

from __future__ import annotations

import numpy as np

from park_env.geometry import convex_parts
from park_env.scenario import Scenario
from planner.constraints.rows import Rows, corner_rows, pair_of, world_points

_FAR = 1e3  # offset of a padding row that can never bind (m)
#: Pieces whose bounding circle stays this far (m) from the car's at a node get no
#: exact separation test there: they are far, and rows of theirs could not bind.
_NEAR_M = 2.0


def _planar_norm(v: np.ndarray) -> np.ndarray:
    """Lengths of 2-vectors along the last axis: ``np.linalg.norm(v, axis=-1)``'s numbers
    (the sum of two squares, rooted), without its reduction over a short axis."""
    x, y = v[..., 0], v[..., 1]
    return np.sqrt(x * x + y * y)


def body_points(scenario: Scenario) -> np.ndarray:
    """Body-frame points kept clear: the four corners, or the rear-axle centre alone."""
    if scenario.collision_model == "point":
        return np.zeros((1, 2))
    return scenario.vehicle.body_corners()


def _pad(pieces: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (P, m, 2), outward edge normals (P, m, 2) and supports (P, m), padded:
    a piece with fewer than m vertices repeats its last vertex and the normal of its
    closing edge (harmless duplicates)."""
    sizes = np.array([len(p) for p in pieces])
    m = int(sizes.max())
    slot = np.arange(m)
    last = np.minimum(slot[None, :], sizes[:, None] - 1)  # (P, m) vertex of each slot
    V = np.concatenate(pieces)[(np.cumsum(sizes) - sizes)[:, None] + last]
    following = np.where(slot[None, :] < sizes[:, None] - 1, slot[None, :] + 1, 0)
    edge = np.take_along_axis(V, following[..., None], axis=1) - V
    normals = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)  # outward for CCW vertices
    normals /= _planar_norm(normals)[..., None]
    supports = np.einsum("pmx,pmx->pm", normals, V)
    return V, normals, supports


def wall_pieces(bounds: tuple[float, float, float, float] | None, thickness: float = 100.0):
    """The outside of the workspace box as four thick convex walls (CCW vertices)."""
    if bounds is None:
        return []
    x0, y0, x1, y1 = bounds
    t = thickness

    def box(a, b, c, d):
        return np.array([[a, b], [c, b], [c, d], [a, d]], dtype=float)

    return [box(x0 - t, y0 - t, x0, y1 + t), box(x1, y0 - t, x1 + t, y1 + t),
            box(x0 - t, y0 - t, x1 + t, y0), box(x0 - t, y1, x1 + t, y1 + t)]


class KeepOutZones:
    """Row provider for all obstacles of a scenario (see the module docstring).

    The workspace bounds join as four thick walls, so one budget of ``slots`` rows per
    body point and node covers whatever is nearest, obstacle or wall.
    """

    def __init__(self, scenario: Scenario, margin: float, slots: int,
                 include_bounds: bool = True) -> None:
        self.body = body_points(scenario)
        self.margin = margin
        self._recent: list[tuple] = []  # (X, X2, separation) of the latest two queries
        pieces = [piece for poly in scenario.obstacles for piece in convex_parts(poly)]
        if include_bounds:
            pieces += wall_pieces(scenario.bounds)
        self.pieces = len(pieces)
        self.slots = min(slots, self.pieces)
        self.rows_per_node = self.slots * len(self.body)
        if pieces:
            self.V, self.normals, self.supports = _pad(pieces)
            self.centres = np.array([p.mean(axis=0) for p in pieces])
            self.radii = np.array([np.linalg.norm(p - c, axis=1).max()
                                   for p, c in zip(pieces, self.centres, strict=True)])

    def separation(
        self, X: np.ndarray, X2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best separating line per pose (or pose pair) and piece (see ``_separation``).

        The last two answers are kept: the SCvx loop asks for the violation of a
        candidate path and then for the rows around the path it keeps, the candidate if
        accepted, else the one before.
        """
        for old_X, old_X2, result in self._recent:
            if (np.array_equal(old_X, X) and (X2 is None) == (old_X2 is None)
                    and (X2 is None or np.array_equal(old_X2, X2))):
                return result
        result = self._separation(X, X2)
        self._recent = [(X.copy(), None if X2 is None else X2.copy(), result),
                        *self._recent[:1]]
        return result

    def _separation(
        self, X: np.ndarray, X2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best separating line per pose (or pose pair) and piece.

        With ``X2`` the line must separate the piece from the car at both poses ``X[q]``
        and ``X2[q]`` (the two ends of an interval): the convex hull of the two bodies,
        which contains the car moving between them up to the arcs' sagitta, lies on
        the car's side. Returns the separation (Q, P) in m (negative: penetration
        depth), the unit normal (Q, P, 2) pointing from the piece to the car, and the
        line offset (Q, P) such that the piece lies in ``n . q <= offset``.
        """
        poses = [X] if X2 is None else [X, X2]
        pts = np.concatenate([world_points(x, self.body) for x in poses], axis=1)  # (Q, C', 2)
        N, C = pts.shape[:2]
        P, m = self.V.shape[:2]
        # only the pieces whose bounding circle comes within _NEAR_M of the car's get the
        # exact test; the others are far: no row of theirs can bind
        car_c = pts.mean(axis=1)
        car_r = _planar_norm(pts - car_c[:, None]).max(axis=1)
        gap = (_planar_norm(car_c[:, None] - self.centres[None])
               - car_r[:, None] - self.radii[None])  # (Q, P), a lower bound on the distance
        K = int(min(P, max(self.slots, np.count_nonzero(gap < _NEAR_M, axis=1).max())))
        near = (np.argsort(gap, axis=1, kind="stable")[:, :K] if K < P
                else np.broadcast_to(np.arange(P), (N, P)))
        V, normals = self.V[near], self.normals[near]  # (Q, K, m, 2)
        # (a) the pieces' own edge normals
        cand = [normals]
        # (b) the car's edge normals, pointing from the piece to the car
        if len(self.body) > 1:
            for x in poses:
                c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
                towards_car = np.empty((N, 4, 2))  # minus the outward normals of its sides
                towards_car[:, 0, 0], towards_car[:, 0, 1] = -c, -s
                towards_car[:, 1, 0], towards_car[:, 1, 1] = s, -c
                towards_car[:, 2, 0], towards_car[:, 2, 1] = c, s
                towards_car[:, 3, 0], towards_car[:, 3, 1] = -s, c
                cand.append(np.broadcast_to(towards_car[:, None], (N, K, 4, 2)))
        # (c) vertex-to-point directions (closest features that are two vertices)
        d = pts[:, None, None, :, :] - V[:, :, :, None, :]  # (N, K, m, C, 2)
        d = d.reshape(N, K, m * C, 2)
        d = d / np.maximum(_planar_norm(d), 1e-12)[..., None]
        cand.append(d)
        axes = np.concatenate(cand, axis=2)  # (N, K, A, 2)
        A = axes.shape[2]
        # projections as batched matrix products (several times faster than einsum here),
        # laid out so that min and max reduce over a leading axis of whole rows: over the
        # short last axis (the car's points, the piece's vertices) they took 2.5x as long
        car_low = (pts @ axes.reshape(N, K * A, 2).transpose(0, 2, 1)).min(axis=1)
        car_low = car_low.reshape(N, K, A)
        piece_high = (V.reshape(N * K, m, 2) @ axes.reshape(N * K, A, 2).transpose(0, 2, 1)
                      ).max(axis=1).reshape(N, K, A)
        sep = car_low - piece_high  # (N, K, A)
        best = np.argmax(sep, axis=2)
        take = best[..., None]
        sep_near = np.take_along_axis(sep, take, axis=2)[..., 0]
        offset_near = np.take_along_axis(piece_high, take, axis=2)[..., 0]
        normal_near = np.take_along_axis(axes, take[..., None], axis=2)[:, :, 0, :]
        if K == P:
            return sep_near, normal_near, offset_near
        sep_all = np.full((N, P), 10 * _FAR)
        normal_all = np.zeros((N, P, 2))
        normal_all[..., 0] = 1.0
        offset_all = np.full((N, P), -_FAR)
        rows = np.arange(N)[:, None]
        sep_all[rows, near], normal_all[rows, near], offset_all[rows, near] = (
            sep_near, normal_near, offset_near)
        return sep_all, normal_all, offset_all

    def _lines(self, X: np.ndarray, X2: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Normals (Q, slots, 2) and offsets (Q, slots) of the most critical pieces."""
        sep, normal, offset = self.separation(X, X2)
        nearest = np.argsort(sep, axis=1)[:, : self.slots]  # most critical pieces first
        n = np.take_along_axis(normal, nearest[..., None], axis=1)
        d = np.take_along_axis(offset, nearest, axis=1) + self.margin
        far = np.take_along_axis(sep, nearest, axis=1) > _FAR / 10
        return n, np.where(far, -_FAR, d)  # pieces far away: a row that cannot bind

    def rows(self, X: np.ndarray) -> Rows:
        """Rows per pose: every body point beyond its pose's separating lines."""
        N = X.shape[0]
        if self.rows_per_node == 0:
            return Rows(G=np.zeros((N, 0, 3)), e=np.zeros((N, 0)))
        n, d = self._lines(X, None)
        return corner_rows(X, self.body, n, d)

    def pair_rows(self, Xa: np.ndarray, Xb: np.ndarray) -> Rows:
        """Rows per interval (Q, 2 * rows_per_node, 6) over ``[X_a, X_b]``: the body at
        both ends beyond one shared separating line per critical piece."""
        if self.rows_per_node == 0:
            return Rows(G=np.zeros((Xa.shape[0], 0, 6)), e=np.zeros((Xa.shape[0], 0)))
        n, d = self._lines(Xa, Xb)
        return pair_of(corner_rows(Xa, self.body, n, d), corner_rows(Xb, self.body, n, d))

    def violation(self, X: np.ndarray, X2: np.ndarray | None = None) -> np.ndarray:
        """Largest shortfall (m) of the separation below the margin, per pose or pair."""
        if self.pieces == 0:
            return np.zeros(X.shape[0])
        sep, _, _ = self.separation(X, X2)
        return np.maximum(self.margin - sep.min(axis=1), 0.0)
