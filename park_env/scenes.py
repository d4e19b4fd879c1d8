"""Built-in parking scenes and their seeded random generators.

Every scene is a :class:`SceneSpec` in :data:`SCENES`. ``spec.make(None)`` returns the
scene's fixed default instance; ``spec.make(rng)`` draws a random instance from a
``numpy.random.Generator``. :func:`make_scene` does the same from a name and an integer
seed. Every instance returned has passed :meth:`Scenario.validate`; a random draw that
does not is re-drawn, up to :data:`MAX_TRIES` times, after which a :class:`ScenarioError`
is raised.

Scenes (all lengths in m, angles in rad unless marked deg; poses are the rear-axle
centre):

* ``paper_reverse`` — the paper's reverse parking into a 2 m x 2 m gap, point model.
* ``paper_parallel`` — the paper's parallel parking into a 5 m gap, point model.
* ``bay`` — perpendicular bay between parked cars, reversed in, TPCAP car, footprint.
* ``parallel`` — parallel gap at a kerb between two parked cars, TPCAP car, footprint.
* ``highway_lot`` / ``highway_lot_parked`` — replicas of highway-env's ``parking-v0`` and
  ``parking-parked-v0`` lots; a draw from ``np.random.default_rng(seed)`` consumes the
  generator exactly as highway-env's ``reset(seed=seed)`` does, so it reproduces that
  episode's ego heading, goal spot and parked cars. The walls are obstacles and the
  bounds are their inner faces (x in [-34.5, 34.5], y in [-20.5, 20.5]). As in
  highway-env, the spot nearest the ego's (0, 0) spawn by highway-env's lane distance
  (x = -2, upper or lower row by heading) never holds the goal or a parked car.
* ``lot`` — a TPCAP-like lot (see :class:`LotLayout`): one or two rows of perpendicular
  bays (2.5-3.0 m x 5.0-5.5 m) facing a 6-8 m aisle, 60-90 % of the bays holding a
  parked car, square pillars on the back lines between groups of bays, end lanes; the
  goal bay is free (reversed in or nose in) and the start lies in the aisle or an end
  lane 8-30 m from the goal at any heading. TPCAP car, footprint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from park_env.geometry import CollisionChecker
from park_env.kinematics import along_heading, body_to_world_at, wrap_angle
from park_env.scenario import Pose, Scenario, ScenarioError
from park_env.vehicle import HIGHWAY_CAR, PAPER_CAR, TPCAP_CAR

Polygon = tuple[tuple[float, float], ...]

#: Largest number of random draws a generator makes before it gives up.
MAX_TRIES = 100


@dataclass(frozen=True)
class SceneSpec:
    """A named scene and its generator.

    Attributes:
        name: the key in :data:`SCENES`, also the ``name`` of every scenario it makes.
        description: one line saying what the scene is.
        make: ``make(None)`` gives the fixed default instance, ``make(rng)`` a random one
            drawn from the ``numpy.random.Generator``; both are validated.
    """

    name: str
    description: str
    make: Callable[[np.random.Generator | None], Scenario]


def _box(xmin: float, ymin: float, xmax: float, ymax: float) -> Polygon:
    """An axis-aligned rectangle as CCW vertices (m)."""
    return ((xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax))


def _heading(value: float) -> float:
    """A heading wrapped to [-pi, pi) as a plain float (rad)."""
    return float(wrap_angle(value))


def _draw(
    build: Callable[[np.random.Generator], Scenario], rng: np.random.Generator, name: str
) -> Scenario:
    """Draw from ``build`` until the scenario validates, at most :data:`MAX_TRIES` times."""
    last: ScenarioError | None = None
    for _ in range(MAX_TRIES):
        try:
            return build(rng).validate()
        except ScenarioError as error:
            last = error
    assert last is not None
    raise ScenarioError(
        last.field, f"scene {name!r}: no valid draw in {MAX_TRIES} tries (last: {last.reason})"
    )


def _generator(
    name: str,
    default: Callable[[], Scenario],
    random: Callable[[np.random.Generator], Scenario],
) -> Callable[[np.random.Generator | None], Scenario]:
    """Combine a default-instance builder and a random builder into a ``make`` callable."""

    def make(rng: np.random.Generator | None = None) -> Scenario:
        if rng is None:
            return default().validate()
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                f"scene {name!r}: expected a numpy.random.Generator or None, "
                f"got {type(rng).__name__}"
            )
        return _draw(random, rng, name)

    make.__name__ = f"make_{name}"
    make.__doc__ = f"The {name!r} scene: default instance for ``None``, else a random draw."
    return make


# ---------------------------------------------------------------------------- paper scenes
def _paper_gap(name: str, start: Pose, goal: Pose, half_gap: float, half_width: float,
               height: float) -> Scenario:
    """A paper scene: PAPER_CAR, point model, bounds (-w, 0, w, height) and a 2 m deep
    gap at x in [-half_gap, half_gap] between the blocks [-w, -half_gap] x [0, 2] and
    [half_gap, w] x [0, 2] (``w = half_width``, m)."""
    return Scenario(
        start=start,
        goal=goal,
        vehicle=PAPER_CAR,
        obstacles=(_box(-half_width, 0.0, -half_gap, 2.0), _box(half_gap, 0.0, half_width, 2.0)),
        bounds=(-half_width, 0.0, half_width, height),
        collision_model="point",
        name=name,
    )


def _paper_reverse(start: Pose) -> Scenario:
    """The paper's reverse parking: a 2 m wide, 2 m deep gap (b = 1 m) at x in [-1, 1].

    PAPER_CAR, point model, bounds (-8, 0, 8, 5); blocks [-8, -1] x [0, 2] and
    [1, 8] x [0, 2]; goal (0, 1, pi/2), reversed in with the nose out.
    """
    return _paper_gap("paper_reverse", start, (0.0, 1.0, math.pi / 2), 1.0, 8.0, 5.0)


def _paper_reverse_random(rng: np.random.Generator) -> Scenario:
    """Start x ~ U[-4, 4], y ~ U[3, 4.5]; heading ~ U[-60, 60] or U[150, 210] deg (p = 1/2)."""
    x = rng.uniform(-4.0, 4.0)
    y = rng.uniform(3.0, 4.5)
    low, high = (-60.0, 60.0) if rng.uniform() < 0.5 else (150.0, 210.0)
    heading = math.radians(rng.uniform(low, high))
    return _paper_reverse((float(x), float(y), _heading(heading)))


def _paper_parallel(start: Pose) -> Scenario:
    """The paper's parallel parking: a 5 m long, 2 m deep gap at x in [-2.5, 2.5].

    PAPER_CAR, point model, bounds (-10, 0, 10, 6); blocks [-10, -2.5] x [0, 2] and
    [2.5, 10] x [0, 2]; goal (-1, 1, 0).
    """
    return _paper_gap("paper_parallel", start, (-1.0, 1.0, 0.0), 2.5, 10.0, 6.0)


def _paper_parallel_random(rng: np.random.Generator) -> Scenario:
    """Start x ~ U[0, 5], y ~ U[3, 4.5], heading ~ U[-15, 15] deg."""
    x = rng.uniform(0.0, 5.0)
    y = rng.uniform(3.0, 4.5)
    heading = math.radians(rng.uniform(-15.0, 15.0))
    return _paper_parallel((float(x), float(y), _heading(heading)))


# ---------------------------------------------------------------------------- realistic
#: Parked cars in the realistic scenes: 1.9 m wide, 4.7 m long rectangles.
PARKED_WIDTH, PARKED_LENGTH = 1.9, 4.7
BAY_WIDTH, BAY_DEPTH = 2.8, 5.5
BAY_BOUNDS = (-15.0, 0.0, 15.0, 12.5)
PARALLEL_BOUNDS = (-15.0, 0.0, 15.0, 7.0)


def _bay(width: float, occupied: tuple[int, ...], goal_x: float, start: Pose) -> Scenario:
    """A perpendicular bay at x in [-width/2, width/2], y in [0, 5.5], reversed in.

    The back wall is the bound y = 0; the aisle is y in [5.5, 12.5]; bounds
    (-15, 0, 15, 12.5). Bay k (k != 0) is centred at x = k * width; each occupied one holds
    a 1.9 m x 4.7 m parked car spanning y in [0.4, 5.1]. The goal puts the TPCAP car's
    body in the same place, nose out: rear axle at (goal_x, 0.4 + rear_overhang, pi/2).
    """
    half = PARKED_WIDTH / 2
    obstacles = tuple(
        _box(k * width - half, 0.4, k * width + half, 0.4 + PARKED_LENGTH) for k in occupied
    )
    return Scenario(
        start=start,
        goal=(goal_x, 0.4 + TPCAP_CAR.rear_overhang, math.pi / 2),
        vehicle=TPCAP_CAR,
        obstacles=obstacles,
        bounds=BAY_BOUNDS,
        collision_model="footprint",
        name="bay",
        extras={"bay_width": width},
    )


def _bay_default() -> Scenario:
    """Bay width 2.8 m, parked cars in both neighbouring bays, start (-4, 9, 0)."""
    return _bay(BAY_WIDTH, (-1, 1), 0.0, (-4.0, 9.0, 0.0))


def _bay_random(rng: np.random.Generator) -> Scenario:
    """Bay width ~ U[2.6, 3.0]; neighbours always parked, further bays with p = 0.5.

    Further bays are those at x = +-k * width (k >= 2) whose parked car fits inside the
    bounds. Goal x jitter ~ U[-0.05, 0.05]; start x ~ U[-7, 7], y ~ U[8, 10], heading 0 or
    pi (p = 1/2) plus U[-15, 15] deg.
    """
    width = float(rng.uniform(2.6, 3.0))
    k_max = int((BAY_BOUNDS[2] - PARKED_WIDTH / 2) // width)
    occupied = [-1, 1]
    for k in range(2, k_max + 1):
        for side in (-1, 1):
            if rng.uniform() < 0.5:
                occupied.append(side * k)
    goal_x = float(rng.uniform(-0.05, 0.05))
    x = float(rng.uniform(-7.0, 7.0))
    y = float(rng.uniform(8.0, 10.0))
    base = 0.0 if rng.uniform() < 0.5 else math.pi
    heading = _heading(base + math.radians(rng.uniform(-15.0, 15.0)))
    return _bay(width, tuple(sorted(occupied)), goal_x, (x, y, heading))


def _parallel(gap: float, start: Pose) -> Scenario:
    """A parallel gap of length ``gap`` centred at x = 0 against the kerb y = 0.

    Bounds (-15, 0, 15, 7). Parked cars (4.7 m x 1.9 m) span x in [-gap/2 - 4.7, -gap/2]
    and [gap/2, gap/2 + 4.7], y in [0.3, 2.2]. The goal centres the TPCAP car in the gap,
    heading 0, body from y = 0.3: rear axle at (-length/2 + rear_overhang,
    0.3 + width/2, 0).
    """
    car = TPCAP_CAR
    half = gap / 2
    return Scenario(
        start=start,
        goal=(-car.length / 2 + car.rear_overhang, 0.3 + car.width / 2, 0.0),
        vehicle=car,
        obstacles=(
            _box(-half - PARKED_LENGTH, 0.3, -half, 0.3 + PARKED_WIDTH),
            _box(half, 0.3, half + PARKED_LENGTH, 0.3 + PARKED_WIDTH),
        ),
        bounds=PARALLEL_BOUNDS,
        collision_model="footprint",
        name="parallel",
        extras={"gap": gap},
    )


def _parallel_default() -> Scenario:
    """Gap 1.5 car lengths; start (gap/2 + 1, 4, 0)."""
    gap = 1.5 * TPCAP_CAR.length
    return _parallel(gap, (gap / 2 + 1.0, 4.0, 0.0))


def _parallel_random(rng: np.random.Generator) -> Scenario:
    """Gap ~ U[1.35, 1.6] car lengths; start x ~ U[gap/2 - 1, gap/2 + 3], y ~ U[3.5, 4.8],
    heading ~ U[-10, 10] deg."""
    gap = float(rng.uniform(1.35, 1.6)) * TPCAP_CAR.length
    x = float(rng.uniform(gap / 2 - 1.0, gap / 2 + 3.0))
    y = float(rng.uniform(3.5, 4.8))
    heading = math.radians(rng.uniform(-10.0, 10.0))
    return _parallel(gap, (x, y, _heading(heading)))


# ---------------------------------------------------------------------------- highway-env
#: highway-env's car is referenced at its centre; ours at the rear axle, 2.5 m behind.
HIGHWAY_CENTRE_OFFSET = HIGHWAY_CAR.centre_offset
#: Spot centres and nose-in headings in highway-env's lane order: the upper row
#: (y = +14, heading +pi/2) for x = -26 ... 26 step 4, then the lower row (y = -14,
#: heading -pi/2). Each spot (lane) is 4 m wide and 8 m deep (|y| in [10, 18]).
HIGHWAY_SPOTS: tuple[tuple[float, float, float], ...] = tuple(
    (4.0 * k - 26.0, sign * 14.0, sign * math.pi / 2) for sign in (1.0, -1.0) for k in range(14)
)
#: Inner faces of highway-env's walls (1 m thick, centred at x = +-35 and y = +-21).
HIGHWAY_BOUNDS = (-34.5, -20.5, 34.5, 20.5)
HIGHWAY_WALLS: tuple[Polygon, ...] = (
    _box(-35.0, -21.5, 35.0, -20.5),
    _box(-35.0, 20.5, 35.0, 21.5),
    _box(-35.5, -21.0, -34.5, 21.0),
    _box(34.5, -21.0, 35.5, 21.0),
)
HIGHWAY_PARKED_COUNT = 10


def highway_pose_to_rear(x: float, y: float, heading: float) -> Pose:
    """Convert highway-env's centre-referenced pose to our rear-axle pose (m, m, rad)."""
    rear_x, rear_y = along_heading(x, y, heading, -HIGHWAY_CENTRE_OFFSET)
    return float(rear_x), float(rear_y), float(heading)


def _highway_spot_to_rear(spot: tuple[float, float, float]) -> Pose:
    """Rear-axle pose of a car at a spot centre, exact (the lanes are vertical)."""
    x, y, heading = spot
    return (x, y - math.copysign(HIGHWAY_CENTRE_OFFSET, heading), heading)


def _highway_ego_spot(heading: float) -> int:
    """Index of the spot highway-env assigns the ego as its lane (then never a goal).

    highway-env removes the ego's closest lane from the empty spots, using the distance
    ``|lateral| + longitudinal overshoot + |wrap(heading - lane heading)|`` from (0, 0);
    the same formula in the same lane order (first minimum wins) picks the same spot.
    """
    best, best_distance = 0, math.inf
    for i, (x, y, lane_heading) in enumerate(HIGHWAY_SPOTS):
        start_y = math.copysign(10.0, y)  # lanes run from |y| = 10 to |y| = 18
        direction = math.copysign(1.0, y)
        longitudinal = (0.0 - start_y) * direction
        lateral = abs(0.0 - x)
        distance = lateral + max(longitudinal - 8.0, 0.0) + max(-longitudinal, 0.0)
        distance += abs(float(wrap_angle(heading - lane_heading)))
        if distance < best_distance:
            best, best_distance = i, distance
    return best


def _highway_lot(
    rng: np.random.Generator, parked: int, name: str, heading: float | None = None
) -> Scenario:
    """The lot, drawing from ``rng`` in highway-env's order.

    Draws: ego heading 2 pi U[0, 1); goal spot uniformly among the empty spots (all but
    the ego's lane); then ``parked`` parked cars (5 m x 2 m, at spot centres, along the
    spot) one at a time among the remaining empty spots. ``heading`` overrides the ego
    heading after the draws (used by the default instances).
    """
    drawn = 2.0 * np.pi * rng.uniform()
    empty = list(range(len(HIGHWAY_SPOTS)))
    empty.remove(_highway_ego_spot(float(drawn)))
    goal_spot = empty[rng.choice(np.arange(len(empty)))]
    empty.remove(goal_spot)
    cars: list[Polygon] = []
    for _ in range(parked):
        spot = empty[rng.choice(np.arange(len(empty)))]
        empty.remove(spot)
        x, y, _ = HIGHWAY_SPOTS[spot]
        half_w, half_l = HIGHWAY_CAR.width / 2, HIGHWAY_CAR.length / 2
        cars.append(_box(x - half_w, y - half_l, x + half_w, y + half_l))
    ego_heading = _heading(float(drawn) if heading is None else heading)
    return Scenario(
        start=highway_pose_to_rear(0.0, 0.0, ego_heading),
        goal=_highway_spot_to_rear(HIGHWAY_SPOTS[goal_spot]),
        vehicle=HIGHWAY_CAR,
        obstacles=(*HIGHWAY_WALLS, *cars),
        bounds=HIGHWAY_BOUNDS,
        collision_model="footprint",
        name=name,
    )


def _highway(
    parked: int, name: str
) -> tuple[Callable[[], Scenario], Callable[[np.random.Generator], Scenario]]:
    """Default and random builders of a highway lot.

    The default instance is highway-env's ``reset(seed=0)`` layout (goal spot and parked
    cars) with the ego heading set to 0; random draws are highway-env's episodes exactly.
    """

    def default() -> Scenario:
        return _highway_lot(np.random.default_rng(0), parked, name, heading=0.0)

    def random(rng: np.random.Generator) -> Scenario:
        return _highway_lot(rng, parked, name)

    return default, random


# ---------------------------------------------------------------------------- lot
#: Bay width (m, across the bay) and depth (m, back line to aisle) of a random lot.
LOT_BAY_WIDTH_RANGE = (2.5, 3.0)
LOT_BAY_DEPTH_RANGE = (5.0, 5.5)
#: Aisle width (m) between the row(s) of bays, and the end lanes' width (m, along x).
LOT_AISLE_WIDTH_RANGE = (6.0, 8.0)
LOT_END_LANE_RANGE = (6.0, 8.0)
#: Pillar side (m): square pillars stand on a row's back line between groups of bays.
LOT_PILLAR_SIZE_RANGE = (0.5, 0.8)
#: Clear space (m) left on each side of a pillar inside its strip between bays.
LOT_PILLAR_CLEARANCE = 0.15
#: Fraction of a lot's bays (the goal bay counts as one of them) holding a parked car.
LOT_OCCUPANCY_RANGE = (0.6, 0.9)
#: Largest yaw (rad) of a parked car away from its bay's axis.
LOT_PARKED_MAX_YAW = math.radians(3.0)
#: Least gap (m) between a parked car and its bay's lines.
LOT_PARKED_MARGIN = 0.1
#: Rear-axle distance (m) between the start and the goal.
LOT_START_DISTANCE_RANGE = (8.0, 30.0)
#: Least clearance (m) of the start's body from the obstacles and bounds: a car in a
#: lane, not one wedged against a pillar or a wall.
LOT_START_CLEARANCE = 0.3
#: Start poses tried per batch, and batches tried, before a lot is re-drawn.
LOT_START_BATCH, LOT_START_BATCHES = 64, 20


@dataclass(frozen=True)
class LotLayout:
    """The geometry of a ``lot``: rows of perpendicular bays along x facing one aisle.

    Row 0 has its back line on the bound y = 0 and its bays in y in [0, bay_depth]; the
    aisle is y in [bay_depth, bay_depth + aisle_width]; row 1 (when ``rows == 2``) mirrors
    row 0 across the aisle with its back line on the top bound. Along x a row is
    ``groups`` groups of ``bays_per_group`` bays, with a pillar strip (a pillar plus
    :data:`LOT_PILLAR_CLEARANCE` either side) before, between and after the groups; the
    row spans x in [0, row_length]. End lanes ``end_lane`` wide run the full height on
    both sides, so the bounds are (-end_lane, 0, row_length + end_lane, height).
    All lengths in m.
    """

    bay_width: float
    bay_depth: float
    aisle_width: float
    rows: int
    groups: int
    bays_per_group: int
    pillar_size: float
    end_lane: float

    @property
    def bays_per_row(self) -> int:
        """Bays in one row."""
        return self.groups * self.bays_per_group

    @property
    def strip_width(self) -> float:
        """Width (m, along x) of a pillar strip."""
        return self.pillar_size + 2.0 * LOT_PILLAR_CLEARANCE

    @property
    def row_length(self) -> float:
        """Length (m, along x) of a row: its bays and pillar strips."""
        return self.bays_per_row * self.bay_width + (self.groups + 1) * self.strip_width

    @property
    def height(self) -> float:
        """Extent (m, along y) of the lot: the rows and the aisle."""
        return self.rows * self.bay_depth + self.aisle_width

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the lot (m)."""
        return (-self.end_lane, 0.0, self.row_length + self.end_lane, self.height)

    @property
    def aisle(self) -> tuple[float, float]:
        """``(ymin, ymax)`` of the aisle (m)."""
        return (self.bay_depth, self.bay_depth + self.aisle_width)

    def bay_centre(self, row: int, index: int) -> tuple[float, float]:
        """Centre (m, m) of bay ``index`` (0 at the lowest x) of ``row``."""
        group = index // self.bays_per_group
        x = (group + 1) * self.strip_width + (index + 0.5) * self.bay_width
        y = self.bay_depth / 2 if row == 0 else self.height - self.bay_depth / 2
        return (x, y)

    def entry_heading(self, row: int) -> float:
        """Heading (rad) pointing out of a bay of ``row`` into the aisle."""
        return math.pi / 2 if row == 0 else -math.pi / 2

    def pillars(self) -> tuple[Polygon, ...]:
        """The pillars: one per strip per row, squares standing on the row's back line."""
        side, out = self.pillar_size, []
        for row in range(self.rows):
            y0 = 0.0 if row == 0 else self.height - side
            for strip in range(self.groups + 1):
                x0 = strip * (self.strip_width + self.bays_per_group * self.bay_width)
                x0 += LOT_PILLAR_CLEARANCE
                out.append(_box(x0, y0, x0 + side, y0 + side))
        return tuple(out)


def _rectangle(centre: tuple[float, float], heading: float, length: float,
               width: float) -> Polygon:
    """A ``length`` x ``width`` rectangle (m) centred at ``centre`` (m), its length along
    ``heading`` (rad), as CCW vertices."""
    half_l, half_w = length / 2, width / 2
    corners = [(-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w)]
    return tuple((float(x), float(y))
                 for x, y in body_to_world_at(centre[0], centre[1], heading, corners))


def _parked_in_bay(layout: LotLayout, row: int, index: int, yaw: float,
                   offset: tuple[float, float]) -> Polygon:
    """A parked car (1.9 m x 4.7 m) in a bay, along the bay's axis turned by ``yaw`` (rad),
    its centre moved by ``offset`` (m across, m along the bay's axis) from the bay's."""
    x, y = layout.bay_centre(row, index)
    return _rectangle((x + offset[0], y + offset[1]), math.pi / 2 + yaw,
                      PARKED_LENGTH, PARKED_WIDTH)


def _parked_slack(layout: LotLayout, yaw: float) -> tuple[float, float]:
    """Largest centre offsets (m across, m along the bay) that keep a parked car turned by
    ``yaw`` (rad) :data:`LOT_PARKED_MARGIN` inside its bay's lines."""
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    across = PARKED_WIDTH * c + PARKED_LENGTH * s
    along = PARKED_LENGTH * c + PARKED_WIDTH * s
    return (max(0.0, (layout.bay_width - across) / 2 - LOT_PARKED_MARGIN),
            max(0.0, (layout.bay_depth - along) / 2 - LOT_PARKED_MARGIN))


def _lot_goal(layout: LotLayout, row: int, index: int, reversed_in: bool) -> Pose:
    """Rear-axle pose that centres the TPCAP car's body in a bay, reversed in (nose to
    the aisle) or nose in."""
    heading = layout.entry_heading(row) + (0.0 if reversed_in else math.pi)
    x, y = layout.bay_centre(row, index)
    rear_x, rear_y = along_heading(x, y, heading, -TPCAP_CAR.centre_offset)
    return float(rear_x), float(rear_y), _heading(heading)


def _lot(layout: LotLayout, parked: Mapping[tuple[int, int], Polygon], goal_bay: int,
         reversed_in: bool, start: Pose) -> Scenario:
    """A ``lot`` scenario: TPCAP car, footprint model, the layout's bounds and pillars,
    the parked cars keyed by ``(row, index)``, the goal in bay ``goal_bay`` (row-major:
    ``row * bays_per_row + index``)."""
    row, index = divmod(goal_bay, layout.bays_per_row)
    if (row, index) in parked:
        raise ScenarioError("goal", f"lot: goal bay {goal_bay} holds a parked car")
    bays = layout.rows * layout.bays_per_row
    pillars = layout.pillars()
    return Scenario(
        start=start,
        goal=_lot_goal(layout, row, index, reversed_in),
        vehicle=TPCAP_CAR,
        obstacles=(*pillars, *(parked[key] for key in sorted(parked))),
        bounds=layout.bounds,
        collision_model="footprint",
        name="lot",
        extras={
            "rows": layout.rows,
            "bays_per_row": layout.bays_per_row,
            "bays_per_group": layout.bays_per_group,
            "bay_width": layout.bay_width,
            "bay_depth": layout.bay_depth,
            "aisle_width": layout.aisle_width,
            "end_lane": layout.end_lane,
            "pillar_size": layout.pillar_size,
            "pillars": len(pillars),
            "parked": len(parked),
            "occupancy": len(parked) / bays,
            "goal_bay": goal_bay,
            "reversed_in": reversed_in,
        },
    )


#: The default lot: two rows of two groups of four 2.7 m x 5.3 m bays, a 7 m aisle,
#: 0.6 m pillars, 6 m end lanes.
LOT_DEFAULT_LAYOUT = LotLayout(bay_width=2.7, bay_depth=5.3, aisle_width=7.0, rows=2,
                               groups=2, bays_per_group=4, pillar_size=0.6, end_lane=6.0)


def _lot_default() -> Scenario:
    """The default lot: goal bay 5 (row 0), reversed in; 12 of 16 bays taken (all but
    row 0's bays 2 and 5 and row 1's bays 1 and 6), cars centred and straight; start in
    the aisle 10 m to the goal's left, heading 0."""
    layout = LOT_DEFAULT_LAYOUT
    free = {(0, 2), (0, 5), (1, 1), (1, 6)}
    parked = {
        (row, index): _parked_in_bay(layout, row, index, 0.0, (0.0, 0.0))
        for row in range(layout.rows) for index in range(layout.bays_per_row)
        if (row, index) not in free
    }
    goal_x, _ = layout.bay_centre(0, 5)
    start = (goal_x - 10.0, sum(layout.aisle) / 2, 0.0)
    return _lot(layout, parked, 5, True, start)


def _lot_start(scenario: Scenario, layout: LotLayout, rng: np.random.Generator) -> Pose:
    """A start pose: rear axle uniform over the aisle and the end lanes, heading
    ~ U[-pi, pi), the whole car at least :data:`LOT_START_CLEARANCE` from every obstacle
    and bound, 8-30 m from the goal (the first such pose of the batches).

    Raises:
        ScenarioError: no such pose among :data:`LOT_START_BATCHES` batches of
            :data:`LOT_START_BATCH`.
    """
    checker = CollisionChecker(scenario)
    xmin, ymin, xmax, ymax = layout.bounds
    aisle_low, aisle_high = layout.aisle
    near, far = LOT_START_DISTANCE_RANGE
    for _ in range(LOT_START_BATCHES):
        x = rng.uniform(xmin, xmax, LOT_START_BATCH)
        y = rng.uniform(ymin, ymax, LOT_START_BATCH)
        heading = rng.uniform(-math.pi, math.pi, LOT_START_BATCH)
        in_lane = (x <= 0.0) | (x >= layout.row_length)
        in_aisle = (y >= aisle_low) & (y <= aisle_high)
        distance = np.hypot(x - scenario.goal[0], y - scenario.goal[1])
        keep = (in_lane | in_aisle) & (distance >= near) & (distance <= far)
        poses = np.column_stack([x, y, heading])[keep]
        if len(poses):
            clear = np.flatnonzero(checker.clearance(poses) >= LOT_START_CLEARANCE)
            if len(clear):
                px, py, ph = poses[clear[0]]
                return (float(px), float(py), _heading(float(ph)))
    raise ScenarioError("start", f"lot: no clear start {near:g}-{far:g} m from the goal")


def _lot_random(rng: np.random.Generator) -> Scenario:
    """A random lot.

    Draws, in order: bay width ~ U[2.5, 3.0], depth ~ U[5.0, 5.5], aisle ~ U[6, 8],
    end lanes ~ U[6, 8], pillar side ~ U[0.5, 0.8] (m); rows 1 or 2, 2 or 3 groups of 3
    or 4 bays (each p = 1/2); the goal bay uniformly, reversed in or nose in (p = 1/2);
    occupancy ~ U[0.6, 0.9] of all bays, rounded and clipped so that the parked count
    over the bays stays in [0.6, 0.9] with the goal bay free; the parked bays uniformly
    among the others; per parked car a yaw ~ U[-3, 3] deg and offsets uniform within the
    slack that keeps it 0.1 m inside its bay; then the start (see :func:`_lot_start`).
    """
    layout = LotLayout(
        bay_width=float(rng.uniform(*LOT_BAY_WIDTH_RANGE)),
        bay_depth=float(rng.uniform(*LOT_BAY_DEPTH_RANGE)),
        aisle_width=float(rng.uniform(*LOT_AISLE_WIDTH_RANGE)),
        end_lane=float(rng.uniform(*LOT_END_LANE_RANGE)),
        pillar_size=float(rng.uniform(*LOT_PILLAR_SIZE_RANGE)),
        rows=int(rng.integers(1, 3)),
        groups=int(rng.integers(2, 4)),
        bays_per_group=int(rng.integers(3, 5)),
    )
    bays = layout.rows * layout.bays_per_row
    goal_bay = int(rng.integers(bays))
    reversed_in = bool(rng.uniform() < 0.5)
    low, high = LOT_OCCUPANCY_RANGE
    count = round(float(rng.uniform(low, high)) * bays)
    count = min(max(count, math.ceil(low * bays)), math.floor(high * bays), bays - 1)
    others = np.array([b for b in range(bays) if b != goal_bay])
    taken = sorted(int(b) for b in rng.choice(others, size=count, replace=False))
    parked: dict[tuple[int, int], Polygon] = {}
    for bay in taken:
        row, index = divmod(bay, layout.bays_per_row)
        yaw = float(rng.uniform(-LOT_PARKED_MAX_YAW, LOT_PARKED_MAX_YAW))
        across, along = _parked_slack(layout, yaw)
        offset = (float(rng.uniform(-across, across)), float(rng.uniform(-along, along)))
        parked[(row, index)] = _parked_in_bay(layout, row, index, yaw, offset)
    row, index = divmod(goal_bay, layout.bays_per_row)
    placeholder = _lot_goal(layout, row, index, reversed_in)
    scene = _lot(layout, parked, goal_bay, reversed_in, placeholder)
    return scene.with_(start=_lot_start(scene, layout, rng))


# ---------------------------------------------------------------------------- registry
def _specs() -> dict[str, SceneSpec]:
    hw_default, hw_random = _highway(0, "highway_lot")
    hwp_default, hwp_random = _highway(HIGHWAY_PARKED_COUNT, "highway_lot_parked")
    table: list[tuple[str, str, Callable[[], Scenario], Callable[..., Scenario]]] = [
        (
            "paper_reverse",
            "The paper's reverse parking into a 2 m x 2 m gap (PAPER_CAR, point model).",
            lambda: _paper_reverse((-3.0, 4.0, 0.0)),
            _paper_reverse_random,
        ),
        (
            "paper_parallel",
            "The paper's parallel parking into a 5 m gap (PAPER_CAR, point model).",
            lambda: _paper_parallel((3.0, 3.5, 0.0)),
            _paper_parallel_random,
        ),
        (
            "bay",
            "Perpendicular bay between parked cars, reversed in (TPCAP_CAR, footprint).",
            _bay_default,
            _bay_random,
        ),
        (
            "parallel",
            "Parallel gap at a kerb between two parked cars (TPCAP_CAR, footprint).",
            _parallel_default,
            _parallel_random,
        ),
        (
            "highway_lot",
            "Replica of highway-env's parking-v0 lot with walls (HIGHWAY_CAR, footprint).",
            hw_default,
            hw_random,
        ),
        (
            "highway_lot_parked",
            "highway-env's parking-parked-v0: the lot with 10 parked cars (HIGHWAY_CAR).",
            hwp_default,
            hwp_random,
        ),
        (
            "lot",
            "TPCAP-like lot: rows of bays, most taken, pillars, a far start at any "
            "heading (TPCAP_CAR, footprint).",
            _lot_default,
            _lot_random,
        ),
    ]
    return {
        name: SceneSpec(name, description, _generator(name, default, random))
        for name, description, default, random in table
    }


#: All built-in scenes by name (read-only).
SCENES: Mapping[str, SceneSpec] = MappingProxyType(_specs())


def make_scene(name: str, seed: int | None = None) -> Scenario:
    """The scene ``name``: its default instance when ``seed`` is None, else the draw
    from ``np.random.default_rng(seed)``.

    Raises:
        ValueError: ``name`` is not in :data:`SCENES` (the message lists the names).
    """
    try:
        spec = SCENES[name]
    except KeyError:
        raise ValueError(
            f"unknown scene {name!r}; choose one of: {', '.join(SCENES)}"
        ) from None
    return spec.make(None if seed is None else np.random.default_rng(seed))
