"""The one scenario type that the environments, the planner and the benchmarks share.

A scenario is a start and a goal pose of the rear-axle centre (m, m, rad), obstacles as
polygons (convex or not), optional axis-aligned workspace bounds, the vehicle, and the
collision model: ``"footprint"`` (the whole car must stay clear, the default) or
``"point"`` (only the rear-axle centre, as in the paper).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import shapely

from park_env.checks import is_real
from park_env.geometry import CollisionChecker
from park_env.vehicle import Vehicle

Pose = tuple[float, float, float]
CollisionModel = Literal["footprint", "point"]
COLLISION_MODELS = ("footprint", "point")


#: Largest coordinate magnitude (m) of a pose, vertex or bound: room for files in a global
#: frame (some TPCAP cases sit near 1e9 m; planning re-centres them, where float64 keeps
#: sub-micrometre resolution), while refusing numbers no map holds, such as 1e300.
MAX_COORDINATE_M = 1.0e10
#: Largest heading magnitude (rad) of a start or goal pose (about 160 turns).
MAX_HEADING_RAD = 1.0e3
#: Most obstacles, and most vertices over all obstacles, a scenario may have.
MAX_OBSTACLES = 2_000
MAX_VERTICES = 100_000


class ScenarioError(ValueError):
    """A scenario is malformed or infeasible; the message names the field and the reason."""

    def __init__(self, field_name: str, reason: str) -> None:
        super().__init__(f"{field_name}: {reason}")
        self.field = field_name
        self.reason = reason


def _finite_vector(value: Any, length: int, field_name: str) -> tuple[float, ...]:
    if not isinstance(value, Sequence | np.ndarray) or isinstance(value, str):
        raise ScenarioError(field_name, f"expected a list of {length} numbers, got {value!r}")
    if len(value) != length:
        raise ScenarioError(field_name, f"expected {length} numbers, got {len(value)}")
    bad = next((v for v in value if not is_real(v)), None)
    if bad is not None:
        raise ScenarioError(field_name, f"not a number: {bad!r}")
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError, OverflowError) as error:
        raise ScenarioError(field_name, f"not a representable number ({error})") from None
    if not all(math.isfinite(v) for v in values):
        raise ScenarioError(field_name, f"must be finite, got {list(values)}")
    return values


def _within(values: tuple[float, ...], limit: float, field_name: str, what: str) -> None:
    if any(abs(v) > limit for v in values):
        raise ScenarioError(field_name, f"{what} beyond the limit of {limit:g}: "
                            f"{list(values)}")


def _pose(value: Any, field_name: str) -> tuple[float, ...]:
    pose = _finite_vector(value, 3, field_name)
    _within(pose[:2], MAX_COORDINATE_M, field_name, "coordinates (m)")
    _within(pose[2:], MAX_HEADING_RAD, field_name, "heading (rad)")
    return pose


def _polygon(value: Any, field_name: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, Sequence | np.ndarray) or isinstance(value, str):
        raise ScenarioError(field_name, "expected a list of [x, y] vertices")
    vertices = tuple(
        _finite_vector(v, 2, f"{field_name}[{i}]") for i, v in enumerate(value)
    )
    for i, v in enumerate(vertices):
        _within(v, MAX_COORDINATE_M, f"{field_name}[{i}]", "coordinates (m)")
    if len(vertices) >= 2 and vertices[0] == vertices[-1]:
        vertices = vertices[:-1]  # a closed ring repeats its first vertex
    if len(set(vertices)) < 3:
        raise ScenarioError(field_name, "degenerate polygon: fewer than 3 distinct vertices")
    shape = shapely.Polygon(vertices)
    if shape.area < 1e-9:
        raise ScenarioError(field_name, "degenerate polygon: zero area")
    if not shape.is_valid:
        reason = shapely.is_valid_reason(shape)
        raise ScenarioError(field_name, f"invalid polygon ({reason})")
    return vertices  # type: ignore[return-value]


@dataclass(frozen=True)
class Scenario:
    """A parking problem.

    Attributes:
        start: start pose ``(x, y, heading)`` of the rear-axle centre (m, m, rad).
        goal: goal pose, same convention.
        vehicle: the car's geometry and limits.
        obstacles: polygons, each a tuple of ``(x, y)`` vertices (m), either orientation.
        bounds: ``(xmin, ymin, xmax, ymax)`` workspace box (m), or ``None`` for unbounded.
        collision_model: ``"footprint"`` (whole car) or ``"point"`` (rear-axle centre).
        name: a short identifier, used for file names.
        origin: where this scenario's origin lies in the frame it was read from (m);
            TPCAP files far from the origin are re-centred, and ``origin`` recovers
            the file's coordinates as ``local + origin``.
        extras: free-form additional keys, kept on JSON round trips.
    """

    start: Pose
    goal: Pose
    vehicle: Vehicle
    obstacles: tuple[tuple[tuple[float, float], ...], ...] = ()
    bounds: tuple[float, float, float, float] | None = None
    collision_model: CollisionModel = "footprint"
    name: str = "scenario"
    origin: tuple[float, float] = (0.0, 0.0)
    extras: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # frozen: normalise the inputs once here
        set_(self, "start", _pose(self.start, "start"))
        set_(self, "goal", _pose(self.goal, "goal"))
        if not isinstance(self.obstacles, Sequence) or isinstance(self.obstacles, str):
            raise ScenarioError("obstacles", "expected a list of polygons")
        if len(self.obstacles) > MAX_OBSTACLES:
            raise ScenarioError("obstacles", f"{len(self.obstacles)} polygons, more than the "
                                f"limit of {MAX_OBSTACLES}")
        vertices = sum(len(p) if isinstance(p, Sequence | np.ndarray) else 0
                       for p in self.obstacles)
        if vertices > MAX_VERTICES:
            raise ScenarioError("obstacles", f"{vertices} vertices, more than the limit of "
                                f"{MAX_VERTICES}")
        set_(self, "obstacles", tuple(
            _polygon(p, f"obstacles[{i}]") for i, p in enumerate(self.obstacles)
        ))
        if self.bounds is not None:
            bounds = _finite_vector(self.bounds, 4, "bounds")
            _within(bounds, MAX_COORDINATE_M, "bounds", "coordinates (m)")
            if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
                raise ScenarioError(
                    "bounds", f"need xmin < xmax and ymin < ymax, got {list(bounds)}"
                )
            set_(self, "bounds", bounds)
        if self.collision_model not in COLLISION_MODELS:
            raise ScenarioError(
                "collision_model",
                f"must be one of {COLLISION_MODELS}, got {self.collision_model!r}",
            )
        if not isinstance(self.vehicle, Vehicle):
            raise ScenarioError("vehicle", f"expected a Vehicle, got {type(self.vehicle).__name__}")
        set_(self, "origin", _finite_vector(self.origin, 2, "origin"))
        if not (isinstance(self.name, str) and 0 < len(self.name) <= 200
                and self.name not in (".", "..")
                and not any(c in self.name for c in "/\\\0") and self.name.isprintable()):
            raise ScenarioError("name", "must be 1-200 printable characters without '/', "
                                f"'\\' or a NUL (it names files), got {self.name!r}")

    # ------------------------------------------------------------------ checks
    def validate(self) -> Scenario:
        """Refuse a start or goal outside the bounds or in collision; return ``self``."""
        checker = CollisionChecker(self)
        for label, pose in (("start", self.start), ("goal", self.goal)):
            if self.bounds is not None:
                xmin, ymin, xmax, ymax = self.bounds
                if not (xmin <= pose[0] <= xmax and ymin <= pose[1] <= ymax):
                    raise ScenarioError(
                        label, f"pose {list(pose)} lies outside the bounds {list(self.bounds)}"
                    )
            if checker.collides(np.array([pose]))[0]:
                raise ScenarioError(
                    label, f"pose {list(pose)} is in collision ({self.collision_model} model)"
                )
        return self

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (dataclasses.replace)."""
        return replace(self, **changes)

    # ------------------------------------------------------------------ JSON shape
    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the scenario file format (see README)."""
        data: dict[str, Any] = dict(self.extras)
        data.update({
            "name": self.name,
            "vehicle": self.vehicle.to_dict(),
            "start": list(self.start),
            "goal": list(self.goal),
            "obstacles": [[list(v) for v in poly] for poly in self.obstacles],
            "bounds": list(self.bounds) if self.bounds is not None else None,
            "collision_model": self.collision_model,
        })
        if self.origin != (0.0, 0.0):
            data["origin"] = list(self.origin)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Parse the scenario file format; unknown keys are kept in ``extras``."""
        if not isinstance(data, Mapping):
            raise ScenarioError("scenario", f"expected a JSON object, got {type(data).__name__}")
        for key in ("vehicle", "start", "goal"):
            if key not in data:
                raise ScenarioError(key, "missing required key")
        try:
            vehicle = Vehicle.from_dict(data["vehicle"])
        except (TypeError, ValueError) as error:
            raise ScenarioError("vehicle", str(error)) from None
        obstacles = data.get("obstacles") or ()
        if not isinstance(obstacles, Sequence) or isinstance(obstacles, str):
            raise ScenarioError("obstacles", f"expected a list of polygons, got {obstacles!r}")
        known = {
            "name", "vehicle", "start", "goal", "obstacles", "bounds", "collision_model", "origin"
        }
        return cls(
            start=data["start"],
            goal=data["goal"],
            vehicle=vehicle,
            obstacles=tuple(obstacles),
            bounds=data.get("bounds"),
            collision_model=data.get("collision_model", "footprint"),
            name=str(data.get("name", "scenario")),
            origin=data.get("origin", (0.0, 0.0)),
            extras={k: v for k, v in data.items() if k not in known},
        )
