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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from park_env.kinematics import wrap_angle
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
    return (
        float(x - HIGHWAY_CENTRE_OFFSET * math.cos(heading)),
        float(y - HIGHWAY_CENTRE_OFFSET * math.sin(heading)),
        float(heading),
    )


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
