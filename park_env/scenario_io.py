"""Reading and writing scenario files: our JSON format and TPCAP competition CSV files.

* ``.json``: the object of :meth:`Scenario.to_dict` / :meth:`Scenario.from_dict`.
  :func:`save_scenario` writes it (indent 2) so that loading it back gives an equal
  :class:`Scenario` (floats are written with ``repr`` precision).
* ``.csv``: a TPCAP case (the automated-parking trajectory planning competition), see
  :func:`read_tpcap`.

Every problem with a file is reported as a :class:`ScenarioError` whose ``field`` names
what is wrong (``"file"`` for unreadable files, bad JSON or a bad CSV layout).
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from park_env.scenario import Scenario, ScenarioError
from park_env.vehicle import TPCAP_CAR

#: TPCAP files whose start or goal lies further than this from the origin (m) are
#: re-centred by default; some cases sit around 1e9 m, where float64 has only ~1e-7 m
#: resolution and solvers lose accuracy.
FAR_COORDINATE = 1.0e4
#: Margin (m) around the start and goal that the TPCAP organisers' viewer shows; used as
#: the scenario bounds.
TPCAP_MARGIN = 8.0

#: Largest scenario file read (bytes): far above any real lot, far below what would
#: exhaust memory while parsing.
MAX_FILE_BYTES = 20 * 1024 * 1024

PathLike = str | os.PathLike[str]


def load_scenario(path: PathLike, validate: bool = True) -> Scenario:
    """Load a scenario from a ``.json`` scenario file or a ``.csv`` TPCAP case.

    Args:
        path: the file; the suffix (case-insensitive) selects the format.
        validate: also refuse a start or goal that is in collision or outside the bounds
            (:meth:`Scenario.validate`).

    Raises:
        ScenarioError: the file cannot be read (field ``"file"``), is not valid JSON
            (``"file"``), misses a key, holds a non-finite number or a degenerate
            polygon (the field concerned), or, with ``validate``, has an infeasible
            start or goal (``"start"`` / ``"goal"``).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        scenario = _read_json(path)
    elif suffix == ".csv":
        scenario = read_tpcap(path)
    else:
        raise ScenarioError("file", f"{path}: unknown suffix {path.suffix!r} (use .json or .csv)")
    return scenario.validate() if validate else scenario


def save_scenario(scenario: Scenario, path: PathLike) -> None:
    """Write ``scenario`` as a JSON scenario file (indent 2); :func:`load_scenario` of the
    result equals ``scenario``.

    Raises:
        ScenarioError: the suffix is not ``.json`` (field ``"file"``), or ``extras`` holds
            something JSON cannot store exactly, such as NaN or a custom object
            (``"extras"``).
        OSError: the file cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise ScenarioError("file", f"{path}: save_scenario writes JSON; use a .json suffix")
    try:
        text = json.dumps(scenario.to_dict(), indent=2, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise ScenarioError("extras", f"cannot be written as JSON ({error})") from None
    path.write_text(text + "\n", encoding="utf-8")


def _read_text(path: Path) -> str:
    """The file's text; refuses what is not a regular file (a FIFO or a device would block
    or never end) and files over :data:`MAX_FILE_BYTES`."""
    try:
        if not path.is_file():
            what = "does not exist" if not path.exists() else "is not a regular file"
            raise ScenarioError("file", f"{path}: {what}")
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError("file", f"{path}: {size} bytes, more than the limit of "
                                f"{MAX_FILE_BYTES}")
        return path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError("file", f"{path}: cannot read ({error})") from None


def _read_json(path: Path) -> Scenario:
    text = _read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ScenarioError(
            "file", f"{path}: invalid JSON at line {error.lineno}, column {error.colno} "
            f"({error.msg})"
        ) from None
    except (ValueError, RecursionError) as error:  # e.g. an integer of 5000 digits, or
        # arrays nested 100,000 deep
        raise ScenarioError("file", f"{path}: JSON that cannot be read "
                            f"({type(error).__name__}: {str(error)[:80]})") from None
    return Scenario.from_dict(data)


# ---------------------------------------------------------------------------- TPCAP
def _csv_numbers(path: Path) -> list[float]:
    """All numbers of a CSV file, row after row (trailing empty cells ignored)."""
    numbers: list[float] = []
    for row_number, row in enumerate(csv.reader(_read_text(path).splitlines()), start=1):
        cells = [cell.strip() for cell in row]
        while cells and not cells[-1]:
            cells.pop()
        for column, cell in enumerate(cells, start=1):
            try:
                numbers.append(float(cell))
            except ValueError:
                raise ScenarioError(
                    "file", f"{path}: row {row_number}, column {column}: {cell!r} is not a number"
                ) from None
    return numbers


def _count(value: float, field_name: str, what: str) -> int:
    if not (math.isfinite(value) and value >= 0 and float(value).is_integer()):
        raise ScenarioError(field_name, f"{what} must be a whole number >= 0, got {value!r}")
    return int(value)


def read_tpcap(
    path: PathLike, name: str | None = None, *, recentre: bool | None = None
) -> Scenario:
    """Read a TPCAP case file into a :class:`Scenario` (not validated; see
    :func:`load_scenario`).

    The file is one CSV row: ``x0, y0, theta0, xf, yf, thetaf, m, n_1 ... n_m``, then the
    vertices of the m obstacles as ``x, y`` pairs, obstacle after obstacle. Poses are the
    rear-axle centre (m, m, rad); polygons may be clockwise or counter-clockwise and
    concave. The vehicle is :data:`TPCAP_CAR` with the ``"footprint"`` model.

    Re-centring: when ``recentre`` is True, or when it is None (the default) and the start
    or goal lies further than :data:`FAR_COORDINATE` from the file's origin, the midpoint
    of start and goal rounded to whole metres is subtracted from every coordinate and
    stored in ``Scenario.origin``, so that ``local + origin`` recovers the file frame. An
    integer origin near the data makes the subtraction exact in floating point.

    Bounds: the box of start and goal expanded by 8 m on every side, as in the
    organisers' viewer (obstacles may reach beyond it).

    Args:
        path: the CSV file.
        name: the scenario name; defaults to the file stem.
        recentre: force (True) or forbid (False) re-centring; None decides by distance.

    Raises:
        ScenarioError: unreadable file or non-numeric cell (``"file"``), non-finite pose
            (``"start"`` / ``"goal"``), bad counts or too few/many vertex numbers
            (``"obstacles"``), non-finite or degenerate polygon (``"obstacles[i]..."``).
    """
    path = Path(path)
    v = _csv_numbers(path)
    if len(v) < 7:
        raise ScenarioError(
            "file", f"{path}: a TPCAP case needs at least 7 numbers (x0, y0, theta0, xf, yf, "
            f"thetaf, m), got {len(v)}"
        )
    start, goal = tuple(v[0:3]), tuple(v[3:6])
    for label, pose in (("start", start), ("goal", goal)):
        if not all(math.isfinite(c) for c in pose):
            raise ScenarioError(label, f"must be finite, got {list(pose)}")
    m = _count(v[6], "obstacles", "the obstacle count m")
    if len(v) < 7 + m:
        raise ScenarioError("obstacles", f"{m} obstacles need {m} vertex counts, got {len(v) - 7}")
    counts = [_count(n, f"obstacles[{i}]", "the vertex count") for i, n in enumerate(v[7:7 + m])]
    coordinates = v[7 + m:]
    if len(coordinates) != 2 * sum(counts):
        raise ScenarioError(
            "obstacles", f"vertex counts {counts} need {2 * sum(counts)} coordinates, "
            f"got {len(coordinates)}"
        )

    if recentre is None:
        recentre = max(abs(c) for c in (*start[:2], *goal[:2])) > FAR_COORDINATE
    if recentre:
        ox = float(round((start[0] + goal[0]) / 2))
        oy = float(round((start[1] + goal[1]) / 2))
    else:
        ox = oy = 0.0

    obstacles: list[tuple[tuple[float, float], ...]] = []
    offset = 0
    for n in counts:
        pairs = coordinates[offset:offset + 2 * n]
        offset += 2 * n
        obstacles.append(tuple((pairs[2 * j] - ox, pairs[2 * j + 1] - oy) for j in range(n)))
    local_start = (start[0] - ox, start[1] - oy, start[2])
    local_goal = (goal[0] - ox, goal[1] - oy, goal[2])
    bounds = (
        min(local_start[0], local_goal[0]) - TPCAP_MARGIN,
        min(local_start[1], local_goal[1]) - TPCAP_MARGIN,
        max(local_start[0], local_goal[0]) + TPCAP_MARGIN,
        max(local_start[1], local_goal[1]) + TPCAP_MARGIN,
    )
    return Scenario(
        start=local_start,
        goal=local_goal,
        vehicle=TPCAP_CAR,
        obstacles=tuple(obstacles),
        bounds=bounds,
        collision_model="footprint",
        name=path.stem if name is None else name,
        origin=(ox, oy),
        extras={"source": "tpcap"},
    )
