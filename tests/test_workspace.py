from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from shapely.affinity import rotate, translate
from shapely.geometry import LineString, Point, Polygon

from proact.geometry.polyline import arc_length, curvature, heading_at, point_at
from proact.workspace import (
    Pose2D,
    Workspace,
    builtin_workspace,
    list_builtin_workspaces,
    load_workspace,
    parse_workspace,
    save_workspace,
    shortest_route,
)

BUILTINS = [
    "evaluation",
    "evaluation_doorway",
    "train_corner",
    "train_corner_right",
    "train_doorway",
    "train_obstacle",
    "train_open",
    "train_slalom",
    "train_tight_corner",
    "train_uturn",
    "train_zigzag",
]

GOOD = {
    "name": "small",
    "description": "a test layout",
    "clearance": 0.4,
    "boundary": {"rectangle": {"xmin": 0.0, "ymin": 0.0, "xmax": 5.0, "ymax": 3.0}},
    "obstacles": [
        {"rectangle": {"xmin": 2.0, "ymin": 0.0, "xmax": 2.5, "ymax": 1.5}},
        {"polygon": [[3.5, 2.0], [4.0, 2.0], [3.75, 2.6]]},
    ],
    "walls": [[[1.0, 2.0], [1.0, 3.0]]],
    "start": {"x": 0.6, "y": 0.6, "yaw": 0.0},
    "goal": {"x": 4.4, "y": 0.6, "yaw_deg": -90.0},
    "reference_path": [[0.6, 0.6], [1.5, 1.9], [3.0, 1.9], [4.4, 0.6]],
}


def _write(tmp_path: Path, data, name: str = "layout.yaml") -> Path:
    path = tmp_path / name
    if isinstance(data, str):
        path.write_text(data)
    elif name.endswith(".json"):
        path.write_text(json.dumps(data))
    else:
        path.write_text(yaml.safe_dump(data))
    return path


def _with(**changes):
    data = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    return data


# ----------------------------------------------------------------------------- loading and saving


def test_load_good_layout(tmp_path):
    ws = load_workspace(_write(tmp_path, GOOD))
    assert ws.name == "small" and ws.clearance == 0.4
    assert ws.bounds == (0.0, 0.0, 5.0, 3.0)
    # 4 boundary edges + 4 rectangle edges + 3 triangle edges + 1 thin wall
    assert ws.walls.shape == (12, 2, 2)
    np.testing.assert_allclose(ws.extra_walls(), [[[1.0, 2.0], [1.0, 3.0]]])
    assert ws.goal.yaw == pytest.approx(-math.pi / 2)
    np.testing.assert_allclose(ws.goal.direction, [0.0, -1.0], atol=1e-12)
    assert ws.reference_path.shape == (4, 2)
    assert not ws.walls.flags.writeable
    assert ws.source.endswith("layout.yaml")


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_round_trip(tmp_path, suffix):
    ws = load_workspace(_write(tmp_path, GOOD))
    out = tmp_path / f"saved{suffix}"
    save_workspace(ws, out)
    again = load_workspace(out)
    np.testing.assert_array_equal(again.walls, ws.walls)
    np.testing.assert_array_equal(again.boundary, ws.boundary)
    assert len(again.obstacles) == 2
    for a, b in zip(again.obstacles, ws.obstacles, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(again.reference_path, ws.reference_path)
    assert again.start == ws.start and again.goal == ws.goal
    assert (again.name, again.description, again.clearance, again.bounds) == (
        ws.name,
        ws.description,
        ws.clearance,
        ws.bounds,
    )
    assert [
        p.name for p in tmp_path.iterdir() if p.name.startswith(".")
    ] == []  # no temp files left


def test_round_trip_of_builtin_with_filleted_path(tmp_path):
    ws = builtin_workspace("evaluation")
    save_workspace(ws, tmp_path / "eval.yaml")
    again = load_workspace(tmp_path / "eval.yaml")
    np.testing.assert_array_equal(again.reference_path, ws.reference_path)
    np.testing.assert_array_equal(again.walls, ws.walls)


def test_workspace_in_code_and_with_reference_path(rect_room):
    ws = rect_room(4, 4, Pose2D(1, 1), Pose2D(3, 3, math.pi / 2), name="code", clearance=0.5)
    assert ws.walls.shape == (4, 2, 2) and ws.reference_path is None
    with_path = ws.with_reference_path([[1, 1], [3, 3]])
    np.testing.assert_array_equal(with_path.reference_path, [[1, 1], [3, 3]])
    np.testing.assert_array_equal(with_path.reference_path_or_plan(), [[1, 1], [3, 3]])
    planned = ws.reference_path_or_plan()
    np.testing.assert_allclose(planned[[0, -1]], [[1, 1], [3, 3]])
    with pytest.raises(ValueError, match="reference_path: needs at least 2 points"):
        ws.with_reference_path([[1, 1]])
    # Raw constructor: walls only; the bounds rectangle is the room.
    raw = Workspace("raw", ws.walls, Pose2D(1, 1), Pose2D(3, 1))
    assert raw.bounds == (0.0, 0.0, 4.0, 4.0)
    assert raw.to_dict()["boundary"] == {
        "polygon": [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]
    }
    assert "walls" not in raw.to_dict()
    # Walls that leave out the room edges: all_walls adds the bounds rectangle's edges.
    partition = Workspace(
        "partition", [[[2, 0], [2, 3]]], Pose2D(1, 1), Pose2D(3, 1), bounds=(0, 0, 4, 4)
    )
    assert partition.walls.shape == (1, 2, 2) and partition.all_walls.shape == (5, 2, 2)
    assert partition.wall_distance([[1.0, 3.8]])[0] == pytest.approx(0.2)
    with pytest.raises(
        ValueError, match=r"workspace 'partition': start: .* closer than the clearance 0.5 m"
    ):
        Workspace(
            "partition", [[[2, 0], [2, 3]]], Pose2D(0.3, 1), Pose2D(3, 1), bounds=(0, 0, 4, 4)
        )


def test_docs_example_loads(tmp_path):
    doc = (Path(__file__).resolve().parents[1] / "docs" / "workspaces.md").read_text()
    example = doc.split("### Example", 1)[1].split("```yaml", 1)[1].split("```", 1)[0]
    ws = load_workspace(_write(tmp_path, example, "example.yaml"))
    assert ws.name == "small_lab" and len(ws.obstacles) == 2 and ws.extra_walls().shape == (1, 2, 2)
    assert ws.reference_path is not None and arc_length(ws.reference_path) > 4.4


# ----------------------------------------------------------------------------- validation errors

BAD_CASES = [
    # (description, data, field named in the message, message fragment)
    ("missing start", _with(start=None), "", "missing required key(s) ['start']"),
    (
        "unknown top key",
        _with(colour="red"),
        "",
        "unknown key(s) ['colour']; allowed keys are ['name'",
    ),
    (
        "unknown pose key",
        _with(start={"x": 0.6, "y": 0.6, "yaw": 0, "z": 1}),
        "start",
        "allowed keys are ['x', 'y', 'yaw', 'yaw_deg']",
    ),
    (
        "unknown rectangle key",
        _with(boundary={"rectangle": {"xmin": 0, "ymin": 0, "xmax": 5, "ymax": 3, "zmax": 1}}),
        "boundary.rectangle",
        "unknown key(s) ['zmax']",
    ),
    (
        "unknown shape",
        _with(obstacles=[{"circle": {"r": 1}}]),
        "obstacles[0]",
        "unknown key(s) ['circle']",
    ),
    (
        "two shapes",
        _with(
            obstacles=[
                {
                    "rectangle": {"xmin": 2, "ymin": 0, "xmax": 2.5, "ymax": 1},
                    "polygon": [[0, 0], [1, 0], [1, 1]],
                }
            ]
        ),
        "obstacles[0]",
        "exactly one of",
    ),
    (
        "wrong type",
        _with(start={"x": "abc", "y": 0.6, "yaw": 0}),
        "start.x",
        "expected a number, got 'abc'",
    ),
    ("bool is not a number", _with(clearance=True), "clearance", "expected a number"),
    ("name type", _with(name=3), "name", "expected a non-empty string"),
    ("walls not a list", _with(walls={"a": 1}), "walls", "expected a list"),
    ("wall with 3 points", _with(walls=[[[1, 2], [1, 3], [2, 3]]]), "walls[0]", "exactly 2 points"),
    (
        "point with 3 numbers",
        _with(reference_path=[[0.6, 0.6, 0.0], [4.4, 0.6]]),
        "reference_path[0]",
        "expected a point [x, y]",
    ),
    ("non-finite", _with(goal={"x": float("nan"), "y": 0.6, "yaw": 0}), "goal.x", "must be finite"),
    (
        "infinite vertex",
        _with(obstacles=[{"polygon": [[3.5, 2.0], [float("inf"), 2.0], [3.75, 2.6]]}]),
        "obstacles[0].polygon[1][0]",
        "must be finite",
    ),
    (
        "zero-length wall",
        _with(walls=[[[1.0, 2.0], [1.0, 2.0]]]),
        "walls[0]",
        "zero-length segment",
    ),
    (
        "zero-length polygon edge",
        _with(obstacles=[{"polygon": [[3.5, 2.0], [4.0, 2.0], [4.0, 2.0], [3.75, 2.6]]}]),
        "obstacles[0].polygon",
        "zero-length edge",
    ),
    (
        "self-intersecting polygon",
        _with(obstacles=[{"polygon": [[3, 2], [4, 2.5], [4, 2], [3, 2.5]]}]),
        "obstacles[0].polygon",
        "not simple",
    ),
    (
        "polygon with 2 vertices",
        _with(obstacles=[{"polygon": [[3, 2], [4, 2.5]]}]),
        "obstacles[0].polygon",
        "at least 3 points",
    ),
    (
        "empty rectangle",
        _with(obstacles=[{"rectangle": {"xmin": 2, "ymin": 0, "xmax": 2, "ymax": 1}}]),
        "obstacles[0].rectangle.xmax",
        "must be greater than xmin",
    ),
    (
        "start inside obstacle",
        _with(start={"x": 2.2, "y": 0.5, "yaw": 0}),
        "start",
        "inside obstacles[0]",
    ),
    (
        "goal outside boundary",
        _with(goal={"x": 6.0, "y": 0.6, "yaw": 0}),
        "goal",
        "outside the boundary",
    ),
    (
        "start too close to wall",
        _with(start={"x": 0.3, "y": 0.6, "yaw": 0}),
        "start",
        "0.300 m from the nearest wall, closer than the clearance 0.4 m",
    ),
    (
        "both yaws",
        _with(start={"x": 0.6, "y": 0.6, "yaw": 0, "yaw_deg": 0}),
        "start",
        "exactly one of 'yaw'",
    ),
    (
        "path with 1 point",
        _with(reference_path=[[0.6, 0.6]]),
        "reference_path",
        "needs at least 2 points, got 1",
    ),
    (
        "path crossing a wall",
        _with(reference_path=[[0.6, 0.6], [4.4, 0.6]]),
        "reference_path",
        "crosses wall",
    ),
    (
        "path waypoints too few",
        _with(reference_path={"waypoints": [[0.6, 0.6]], "corner_radius": 0.2}),
        "reference_path.waypoints",
        "needs at least 2 points",
    ),
    (
        "path unknown key",
        _with(reference_path={"waypoints": [[0.6, 0.6], [1, 1]], "radius": 0.2}),
        "reference_path",
        "allowed keys are ['waypoints', 'corner_radius', 'spacing']",
    ),
    (
        "negative corner radius",
        _with(reference_path={"waypoints": [[0.6, 0.6], [1, 1]], "corner_radius": -1}),
        "reference_path.corner_radius",
        "must be >= 0",
    ),
    ("negative clearance", _with(clearance=-0.1), "clearance", "must be >= 0"),
    (
        "obstacle outside room",
        _with(obstacles=[{"rectangle": {"xmin": 7, "ymin": 0, "xmax": 8, "ymax": 1}}]),
        "obstacles[0]",
        "lies entirely outside the boundary",
    ),
    ("pose not a mapping", _with(goal=[4.4, 0.6]), "goal", "expected a mapping"),
]


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
@pytest.mark.parametrize("case", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_validation_errors_name_file_and_field(tmp_path, case, suffix):
    _, data, fieldname, fragment = case
    path = _write(tmp_path, data, "bad" + suffix)
    with pytest.raises(ValueError) as info:
        load_workspace(path)
    msg = str(info.value)
    prefix = f"{path}: {fieldname}: " if fieldname else f"{path}: "
    assert msg.startswith(prefix), msg
    assert fragment in msg, msg


def test_yaml_nan_literal_is_rejected(tmp_path):
    text = yaml.safe_dump(GOOD).replace("x: 0.6", "x: .nan", 1)
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=r"start\.x: must be finite"):
        load_workspace(path)


def test_unparseable_and_non_mapping_files(tmp_path):
    with pytest.raises(ValueError, match="cannot parse"):
        load_workspace(_write(tmp_path, "name: [unclosed", "a.yaml"))
    with pytest.raises(ValueError, match="expected a mapping at the top level, got list"):
        load_workspace(_write(tmp_path, "- 1\n- 2\n", "b.yaml"))
    with pytest.raises(ValueError, match="cannot parse"):
        load_workspace(_write(tmp_path, "{not json", "c.json"))
    with pytest.raises(FileNotFoundError, match=r"nope\.yaml"):
        load_workspace(tmp_path / "nope.yaml")


# ----------------------------------------------------------------------------- built-in layouts


def test_builtins_listed_and_valid():
    assert list_builtin_workspaces() == BUILTINS
    for name in BUILTINS:
        ws = builtin_workspace(name)
        assert ws.name == name and ws.source == f"builtin:{name}"
        assert ws.description
        # Round trip through the parser is the identity on the file form.
        again = parse_workspace(ws.to_dict(), source="copy")
        np.testing.assert_array_equal(again.walls, ws.walls)
    with pytest.raises(
        ValueError, match=r"unknown built-in workspace 'nope'; available: \['evaluation'"
    ):
        builtin_workspace("nope")


def test_training_layouts_route_lengths_and_hand_designed_paths():
    hand_designed = {
        "train_corner_right",
        "train_zigzag",
        "train_tight_corner",
    }  # tight arcs, like the evaluation's
    for name in (b for b in BUILTINS if b.startswith("train_")):
        ws = builtin_workspace(name)
        assert (ws.reference_path is not None) == (name in hand_designed), name
        path = ws.reference_path_or_plan()
        # The dyad demonstrations walk 4.5-10 m routes from start to goal.
        assert 4.5 <= arc_length(path) <= 10.0, name
        np.testing.assert_allclose(path[0], ws.start.position, atol=0.05)
        np.testing.assert_allclose(path[-1], ws.goal.position, atol=0.05)


def test_evaluation_layout_matches_the_paper():
    ws = builtin_workspace("evaluation")
    xmin, ymin, xmax, ymax = ws.bounds
    assert (xmax - xmin, ymax - ymin) == (pytest.approx(4.5), pytest.approx(5.4))
    path = ws.reference_path
    # Trials take 17.5-20.1 s at 0.445-0.52 m/s (Table II): ~9 m of object-centre route.
    assert 8.0 <= arc_length(path) <= 10.0
    assert np.all(
        (path[:, 0] > xmin) & (path[:, 0] < xmax) & (path[:, 1] > ymin) & (path[:, 1] < ymax)
    )
    np.testing.assert_allclose(path[0], ws.start.position)
    np.testing.assert_allclose(path[-1], ws.goal.position)
    assert heading_at(path, 0.0) == pytest.approx(ws.start.yaw, abs=1e-9)
    assert heading_at(path, arc_length(path)) == pytest.approx(ws.goal.yaw, abs=1e-9)
    # 0.1 m arc-length spacing: chords on the 0.6 m arcs are 0.1 - 0.1**3 / (24 * 0.6**2) m.
    step = np.linalg.norm(np.diff(path, axis=0), axis=1)
    np.testing.assert_allclose(step[:-1], 0.1, atol=1.3e-4)
    assert 0 < step[-1] <= 0.1 + 1e-9
    assert ws.wall_distance(path).min() >= ws.clearance


def test_evaluation_requires_successive_turns():
    path = builtin_workspace("evaluation").reference_path
    kappa = curvature(path)
    turning = np.where(np.abs(kappa) > 0.5, np.sign(kappa), 0)
    runs = [int(v) for i, v in enumerate(turning) if v != 0 and (i == 0 or turning[i - 1] != v)]
    assert runs == [1, 1, -1, -1]  # left, left (around wall A), right, right (around wall B)
    heading = np.unwrap(np.arctan2(np.diff(path[:, 1]), np.diff(path[:, 0])))
    assert np.abs(np.diff(heading)).sum() == pytest.approx(
        2 * math.pi, rel=0.02
    )  # four 90-degree turns


def test_evaluation_corridors_pass_the_team():
    ws = builtin_workspace("evaluation")
    # Corridors >= 1.4 m wide everywhere along the route: a 0.7 m clearance route exists.
    shortest_route(ws, clearance=0.7)
    # The robot-human team following the reference path: the MMO-700 base (0.99 m x 0.65 m) 1.34 m
    # behind or ahead of the object centre (half the 0.678 m container + the suction cup to the base
    # centre, `proact.sim.placement`), the person (0.5 m disc) 0.64 m on the other side. Along the
    # route, away from its ends, every body stays clear of the walls; at the ends the base stands
    # ~0.03 m past the outer walls (robot_behind start, robot_ahead goal), which the team checks
    # report (`tests/test_layout_checks.py`, docs/workspaces.md).
    path = ws.reference_path
    ext = np.vstack(
        (
            ws.start.position - 3.0 * ws.start.direction,
            path,
            ws.goal.position + 3.0 * ws.goal.direction,
        )
    )
    s0 = 3.0
    walls = [LineString(seg) for seg in ws.walls]
    base = Polygon([(-0.495, -0.325), (0.495, -0.325), (0.495, 0.325), (-0.495, 0.325)])
    length = arc_length(path)
    for robot_offset in (-1.34, 1.34):
        person_offset = -0.64 * np.sign(robot_offset)
        for s in np.linspace(0.5, length - 0.5, 120):
            c_robot = point_at(ext, s0 + s + robot_offset)
            yaw = heading_at(ext, s0 + s + robot_offset)
            fp = translate(rotate(base, yaw, origin=(0, 0), use_radians=True), *c_robot)
            c_person = point_at(ext, s0 + s + person_offset)
            gap_robot = min(fp.distance(w) for w in walls)
            gap_person = min(Point(c_person).distance(w) for w in walls) - 0.25
            assert gap_robot > 0.03, (robot_offset, s, gap_robot)
            assert gap_person > 0.05, (robot_offset, s, gap_person)


def test_reversed_layout_travels_the_same_room_the_other_way() -> None:
    from proact.workspace import builtin_workspace

    ws = builtin_workspace("evaluation")
    rev = ws.reversed()
    assert rev.name == "evaluation_reverse" and np.array_equal(rev.walls, ws.walls)
    assert (rev.start.x, rev.start.y) == (ws.goal.x, ws.goal.y) and (rev.goal.x, rev.goal.y) == (
        ws.start.x,
        ws.start.y,
    )
    # yaw is the direction of travel: turned by pi at both ends
    assert math.cos(rev.start.yaw - ws.goal.yaw) == pytest.approx(-1.0)
    assert math.cos(rev.goal.yaw - ws.start.yaw) == pytest.approx(-1.0)
    assert np.array_equal(rev.reference_path, ws.reference_path[::-1])
    assert rev.reversed().start == ws.start or math.isclose(
        math.cos(rev.reversed().start.yaw - ws.start.yaw), 1.0
    )
