"""Scenario files: JSON round trips, TPCAP import and refusal of bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from park_env.scenario import Scenario, ScenarioError
from park_env.scenario_io import load_scenario, read_tpcap, save_scenario
from park_env.scenes import SCENES
from park_env.vehicle import PAPER_CAR, TPCAP_CAR


def box(xmin: float, ymin: float, xmax: float, ymax: float) -> list[list[float]]:
    return [[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]]


def good_dict() -> dict:
    """A valid scenario: PAPER_CAR footprint, a wall at x in [2, 3], bounds 20 m x 10 m."""
    return {
        "name": "wall",
        "vehicle": PAPER_CAR.to_dict(),
        "start": [-5.0, 0.0, 0.0],
        "goal": [5.0, 0.0, math.pi],
        "obstacles": [box(2.0, -1.0, 3.0, 1.0)],
        "bounds": [-10.0, -5.0, 10.0, 5.0],
        "collision_model": "footprint",
    }


def write_json(tmp_path: Path, data: dict, name: str = "case.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")  # json writes NaN as a bare NaN
    return path


def refused_field(path: Path, **kwargs) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, **kwargs)
    return info.value.field


# ---------------------------------------------------------------------------- JSON
def test_json_round_trip_is_lossless(tmp_path: Path) -> None:
    scenario = Scenario(
        start=(0.1 + 0.2, 1 / 3, math.pi),
        goal=(1e-17, -2.0000000000000004, -math.pi / 7),
        vehicle=TPCAP_CAR,
        obstacles=(((5.0, 5.0), (6.0, 5.0), (5.5, 6.0 + 1e-12)),),
        bounds=None,
        collision_model="point",
        name="tricky floats",
        origin=(1.0e9, -3.25),
        extras={"note": "kept", "nested": {"a": [1, 2.5, None]}, "flag": True},
    )
    path = tmp_path / "tricky.json"
    save_scenario(scenario, path)
    text = path.read_text(encoding="utf-8")
    assert text.startswith('{\n  "')  # indent 2
    loaded = load_scenario(path)
    assert loaded == scenario
    assert loaded.extras["nested"] == {"a": [1, 2.5, None]}
    assert loaded.origin == (1.0e9, -3.25)


@pytest.mark.parametrize("name", list(SCENES))
def test_scene_defaults_round_trip(tmp_path: Path, name: str) -> None:
    scenario = SCENES[name].make(None)
    path = tmp_path / f"{name}.json"
    save_scenario(scenario, path)
    assert load_scenario(path) == scenario


def test_unknown_keys_are_kept_in_extras(tmp_path: Path) -> None:
    data = good_dict() | {"author": "test", "tags": ["a", "b"]}
    loaded = load_scenario(write_json(tmp_path, data))
    assert loaded.extras == {"author": "test", "tags": ["a", "b"]}
    again = tmp_path / "again.json"
    save_scenario(loaded, again)
    assert json.loads(again.read_text())["author"] == "test"


def test_save_refuses_unwritable_extras_and_wrong_suffix(tmp_path: Path) -> None:
    scenario = Scenario.from_dict(good_dict())
    with pytest.raises(ScenarioError) as info:
        save_scenario(scenario.with_(extras={"bad": float("nan")}), tmp_path / "nan.json")
    assert info.value.field == "extras"
    with pytest.raises(ScenarioError) as info:
        save_scenario(scenario, tmp_path / "case.csv")
    assert info.value.field == "file"


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("key", ["vehicle", "start", "goal"])
def test_missing_key_is_refused(tmp_path: Path, key: str) -> None:
    data = good_dict()
    del data[key]
    assert refused_field(write_json(tmp_path, data)) == key


def test_missing_vehicle_field_is_refused(tmp_path: Path) -> None:
    data = good_dict()
    del data["vehicle"]["wheelbase"]
    assert refused_field(write_json(tmp_path, data)) == "vehicle"


@pytest.mark.parametrize(
    ("path", "field"),
    [
        (("start", 0), "start"),
        (("goal", 2), "goal"),
        (("bounds", 3), "bounds"),
        (("obstacles", 0, 1, 1), "obstacles[0][1]"),
        (("vehicle", "width"), "vehicle"),
        (("vehicle", "max_steer_rate"), "vehicle"),
    ],
)
def test_nan_is_refused(tmp_path: Path, path: tuple, field: str) -> None:
    data = good_dict()
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = float("nan")
    assert refused_field(write_json(tmp_path, data)) == field


@pytest.mark.parametrize(
    "polygon",
    [
        [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]],  # collinear: zero area
        [[0.0, 0.0], [1.0, 0.0]],  # two vertices
        [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 0.0]],  # repeated vertices
        [[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]],  # bow tie (self-intersecting)
    ],
)
def test_degenerate_polygon_is_refused(tmp_path: Path, polygon: list) -> None:
    data = good_dict()
    data["obstacles"] = [box(-9.0, 3.0, -8.0, 4.0), polygon]
    assert refused_field(write_json(tmp_path, data)) == "obstacles[1]"


def test_obstacles_not_a_list_is_refused(tmp_path: Path) -> None:
    data = good_dict() | {"obstacles": 5}
    assert refused_field(write_json(tmp_path, data)) == "obstacles"


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"start": [1.0, 0.0, 0.0]}, "start"),  # bumper inside the wall
        ({"start": [2.5, 0.0, 0.0]}, "start"),  # axle inside the wall
        ({"goal": [2.5, 0.5, 1.0]}, "goal"),
        ({"start": [-12.0, 0.0, 0.0]}, "start"),  # outside the bounds
        ({"start": [-9.5, 4.9, 0.0]}, "start"),  # axle inside, body outside the bounds
        ({"goal": [0.0, 50.0, 0.0]}, "goal"),
    ],
)
def test_infeasible_start_or_goal_is_refused(tmp_path: Path, changes: dict, field: str) -> None:
    path = write_json(tmp_path, good_dict() | changes)
    assert refused_field(path) == field
    assert isinstance(load_scenario(path, validate=False), Scenario)


def test_point_model_only_checks_the_axle(tmp_path: Path) -> None:
    data = good_dict() | {"collision_model": "point", "start": [1.5, 0.0, 0.0]}
    assert load_scenario(write_json(tmp_path, data)).start == (1.5, 0.0, 0.0)


def test_bad_files_are_refused(tmp_path: Path) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text('{"start": [0, 0, 0], ', encoding="utf-8")
    assert refused_field(broken) == "file"
    assert refused_field(tmp_path / "missing.json") == "file"
    other = tmp_path / "case.yaml"
    other.write_text("start: [0, 0, 0]\n", encoding="utf-8")
    assert refused_field(other) == "file"
    not_object = write_json(tmp_path, [1, 2, 3], "list.json")  # type: ignore[arg-type]
    assert refused_field(not_object) == "scenario"


# ---------------------------------------------------------------------------- TPCAP
#: A U-shaped (concave) kerb around the goal bay, local coordinates, counter-clockwise.
U_SHAPE = [(-3.0, -1.0), (3.0, -1.0), (3.0, 5.0), (1.5, 5.0), (1.5, 0.0),
           (-1.5, 0.0), (-1.5, 5.0), (-3.0, 5.0)]
BLOCK = [(5.0, 6.0), (7.0, 6.0), (7.0, 9.0), (5.0, 9.0)]
LOCAL_START = (-6.0, 8.0, 0.1)
LOCAL_GOAL = (0.0, 1.0, math.pi / 2)


def tpcap_row(base: tuple[float, float]) -> list[float]:
    """The TPCAP row of the test case shifted by ``base``: U shape clockwise, block CCW."""
    bx, by = base
    polygons = [U_SHAPE[::-1], BLOCK]
    row = [LOCAL_START[0] + bx, LOCAL_START[1] + by, LOCAL_START[2],
           LOCAL_GOAL[0] + bx, LOCAL_GOAL[1] + by, LOCAL_GOAL[2], float(len(polygons))]
    row += [float(len(p)) for p in polygons]
    for polygon in polygons:
        for x, y in polygon:
            row += [x + bx, y + by]
    return row


def write_csv(path: Path, row: list) -> Path:
    path.write_text(",".join(repr(v) if isinstance(v, float) else str(v) for v in row) + "\n")
    return path


def test_tpcap_far_away_case_is_recentred(tmp_path: Path) -> None:
    base = (1_000_000_123.4, -2_000_000_456.7)
    row = tpcap_row(base)
    path = write_csv(tmp_path / "Case7.csv", row)
    scenario = load_scenario(path)  # validates
    assert scenario.name == "Case7"
    assert scenario.vehicle == TPCAP_CAR
    assert scenario.collision_model == "footprint"
    ox, oy = scenario.origin
    assert ox == round((row[0] + row[3]) / 2) and oy == round((row[1] + row[4]) / 2)
    # Local coordinates are small, and local + origin is the file frame exactly.
    assert max(abs(v) for v in scenario.start[:2] + scenario.goal[:2]) < 100
    assert (scenario.start[0] + ox, scenario.start[1] + oy, scenario.start[2]) == tuple(row[0:3])
    assert (scenario.goal[0] + ox, scenario.goal[1] + oy, scenario.goal[2]) == tuple(row[3:6])
    file_vertices = row[7 + 2:]
    local = [c for polygon in scenario.obstacles for vertex in polygon for c in vertex]
    recovered = [c + (ox if i % 2 == 0 else oy) for i, c in enumerate(local)]
    assert recovered == file_vertices
    # The polygons keep their vertex order (the U shape stays clockwise and concave).
    assert [len(p) for p in scenario.obstacles] == [8, 4]
    np.testing.assert_allclose(
        np.array(scenario.obstacles[0]) + scenario.origin,
        np.array(U_SHAPE[::-1]) + np.array(base), rtol=0, atol=1e-6,
    )
    # Bounds: start and goal box plus 8 m.
    xmin, ymin, xmax, ymax = scenario.bounds
    assert xmin + ox == pytest.approx(min(row[0], row[3]) - 8.0, abs=1e-6)
    assert ymax + oy == pytest.approx(max(row[1], row[4]) + 8.0, abs=1e-6)
    assert (xmax - xmin, ymax - ymin) == pytest.approx((6.0 + 16.0, 7.0 + 16.0))


def test_tpcap_near_case_is_not_recentred(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "near.csv", tpcap_row((10.0, -20.0)))
    scenario = read_tpcap(path, name="custom")
    assert scenario.name == "custom"
    assert scenario.origin == (0.0, 0.0)
    assert scenario.start == (4.0, -12.0, 0.1)
    assert scenario.bounds == (-4.0, -27.0, 18.0, -4.0)
    forced = read_tpcap(path, recentre=True)
    assert forced.origin == (7.0, -16.0)  # midpoint (7, -15.5) rounded to whole metres
    assert forced.start == (-3.0, 4.0, 0.1)
    never = read_tpcap(write_csv(tmp_path / "far.csv", tpcap_row((1e9, 1e9))), recentre=False)
    assert never.origin == (0.0, 0.0)


def test_tpcap_concave_notch_is_free_space(tmp_path: Path) -> None:
    from park_env.geometry import CollisionChecker

    scenario = load_scenario(write_csv(tmp_path / "case.csv", tpcap_row((0.0, 0.0))))
    checker = CollisionChecker(scenario)
    assert not checker.collides(np.array([scenario.goal]))[0]  # inside the notch
    assert checker.collides(np.array([[0.0, -0.5, math.pi / 2]]))[0]  # in the U's base


def test_tpcap_trailing_comma_and_whitespace(tmp_path: Path) -> None:
    row = tpcap_row((0.0, 0.0))
    path = tmp_path / "spaced.csv"
    path.write_text(", ".join(repr(v) for v in row) + ",\n\n", encoding="utf-8")
    assert read_tpcap(path).start == LOCAL_START


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda row: row[:-1], "obstacles"),  # one coordinate short
        (lambda row: row + [1.0, 2.0], "obstacles"),  # extra coordinates
        (lambda row: row[:6], "file"),  # no obstacle count
        (lambda row: row[:6] + [2.5], "obstacles"),  # fractional count
        (lambda row: row[:7] + [-4.0] + row[8:], "obstacles[0]"),  # negative vertex count
        (lambda row: [float("nan")] + row[1:], "start"),
        (lambda row: row[:5] + [float("inf")] + row[6:], "goal"),
        (lambda row: row[:-1] + [float("nan")], "obstacles[1][3]"),
        (lambda row: row[:3] + ["x"] + row[4:], "file"),
    ],
)
def test_tpcap_bad_rows_are_refused(tmp_path: Path, edit, field: str) -> None:
    path = write_csv(tmp_path / "bad.csv", edit(tpcap_row((0.0, 0.0))))
    assert refused_field(path) == field


def test_tpcap_degenerate_polygon_and_collision_are_refused(tmp_path: Path) -> None:
    flat = [0.0, 8.0, 0.0, 0.0, 1.0, 1.5, 1.0, 3.0, 10.0, 10.0, 11.0, 11.0, 12.0, 12.0]
    assert refused_field(write_csv(tmp_path / "flat.csv", flat)) == "obstacles[0]"
    blocked = [0.0, 0.0, 0.0, 0.0, 10.0, 1.5, 1.0, 4.0] + [
        c for v in box(1.0, -1.0, 2.0, 1.0) for c in v
    ]
    path = write_csv(tmp_path / "blocked.csv", blocked)
    assert refused_field(path) == "start"
    assert read_tpcap(path).start == (0.0, 0.0, 0.0)  # read_tpcap alone does not validate
