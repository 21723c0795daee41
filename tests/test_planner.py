from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.spatial.distance import directed_hausdorff
from shapely.geometry import LineString

from proact.geometry.polyline import arc_length, heading_at, resample
from proact.workspace import (
    NoRouteError,
    Pose2D,
    builtin_workspace,
    free_region,
    list_builtin_workspaces,
    path_clearance,
    plan_reference_path,
    shortest_route,
)
from proact.workspace.planner import PLAN_MARGIN, QUAD_SEGS


def _hausdorff(a, b):
    return max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0])


@pytest.mark.parametrize("name", list_builtin_workspaces())
def test_planned_path_keeps_clearance_and_poses(name):
    ws = builtin_workspace(name)
    t0 = time.perf_counter()
    path = plan_reference_path(ws)
    seconds = time.perf_counter() - t0
    assert seconds < 1.0
    c = ws.clearance
    assert path_clearance(path, ws.walls) >= c  # exact segment-to-segment distance
    dense = resample(path, 0.01)
    assert ws.wall_distance(dense).min() >= c - 1e-9
    for obs in ws.obstacle_polygons():
        assert not obs.intersects(LineString(path))
    np.testing.assert_allclose(path[0], ws.start.position)
    np.testing.assert_allclose(path[-1], ws.goal.position)
    step = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert np.all(step <= 0.1 + 1e-9) and np.all(step[:-1] > 0.099)
    # The path leaves along the start yaw and arrives along the goal yaw.
    assert heading_at(path, 0.0) == pytest.approx(ws.start.yaw, abs=math.radians(1))
    end_heading = heading_at(path, arc_length(path))
    assert math.remainder(end_heading - ws.goal.yaw, 2 * math.pi) == pytest.approx(
        0.0, abs=math.radians(1)
    )


def test_requested_clearance_is_kept():
    ws = builtin_workspace("evaluation")
    path = plan_reference_path(ws, clearance=0.7)
    assert path_clearance(path, ws.walls) >= 0.7
    # 0.7 m, nearly the middle lane's half-width (0.75 m), still gives the same route.
    assert _hausdorff(path, plan_reference_path(ws)) < 0.3


def test_blocked_room_raises_naming_layout_and_clearance(rect_room):
    # A wall from the south to the north boundary cuts the room in two.
    ws = rect_room(6, 3, Pose2D(1, 1.5), Pose2D(5, 1.5), walls=[[[3, 0], [3, 3]]], name="cut")
    with pytest.raises(
        NoRouteError,
        match=r"workspace 'cut'.*no route from start \(1, 1\.5\) to goal \(5, 1\.5\) "
        r"with clearance 0\.5 m",
    ):
        plan_reference_path(ws)


def test_narrow_passage_depends_on_clearance(rect_room):
    # A 0.8 m gap between two obstacles: passable at 0.3 m clearance, not at 0.5 m.
    obstacles = [
        [[2.8, 0], [3.2, 0], [3.2, 1.1], [2.8, 1.1]],
        [[2.8, 1.9], [3.2, 1.9], [3.2, 3], [2.8, 3]],
    ]
    ws = rect_room(
        6, 3, Pose2D(1, 1.5), Pose2D(5, 1.5), obstacles=obstacles, clearance=0.3, name="gap"
    )
    with pytest.raises(NoRouteError, match=r"clearance 0\.5 m"):
        plan_reference_path(ws, clearance=0.5)
    path = plan_reference_path(ws)
    assert path_clearance(path, ws.walls) >= 0.3
    at_gap = path[np.argmin(np.abs(path[:, 0] - 3.0))]
    assert at_gap[1] == pytest.approx(1.5, abs=0.05)  # centred in the gap by symmetry


def test_start_closer_than_planner_clearance(rect_room):
    ws = rect_room(6, 3, Pose2D(0.6, 1.5), Pose2D(5, 1.5), clearance=0.5, name="tight")
    with pytest.raises(
        NoRouteError,
        match=r"start \(0\.6, 1\.5\) is 0\.600 m from the nearest wall, "
        r"less than the planner clearance 0\.8 m",
    ):
        plan_reference_path(ws, clearance=0.8)
    with pytest.raises(ValueError, match="clearance"):
        plan_reference_path(ws, clearance=-1.0)
    with pytest.raises(ValueError, match="preferred_clearance"):
        plan_reference_path(ws, preferred_clearance=0.1)


def test_shortest_route_around_a_square_matches_geometry(rect_room):
    # Square obstacle, slightly below the start-goal line: the route passes over it, tangent to
    # circles of radius rho around its two top corners and along its top side at height rho.
    a, delta, half = 0.6, 0.1, 3.0
    square = [
        [5 - a, 3 - a - delta],
        [5 + a, 3 - a - delta],
        [5 + a, 3 + a - delta],
        [5 - a, 3 + a - delta],
    ]
    ws = rect_room(
        10, 6, Pose2D(5 - half, 3.0), Pose2D(5 + half, 3.0), obstacles=[square], clearance=0.5
    )
    route = shortest_route(ws, lead_in=0.0)
    corner = np.array([-a, a - delta])  # relative to the square centre (5, 3)
    start = np.array([-half, 0.0])

    def analytic(rho: float) -> float:
        d = np.linalg.norm(start - corner)
        beta = math.atan2(*(start - corner)[::-1])  # angle from the corner to the start
        touch = beta - math.acos(rho / d)  # tangent point on the upper side
        arc = (touch % (2 * math.pi)) - math.pi / 2
        return 2 * (math.sqrt(d**2 - rho**2) + rho * arc) + 2 * a

    # Edges at the start and goal keep the clearance, the rest the clearance + PLAN_MARGIN; the
    # polygonised caps reach out to (clearance + PLAN_MARGIN) / cos(pi / (4 QUAD_SEGS)).
    outer = (0.5 + PLAN_MARGIN) / math.cos(math.pi / (4 * QUAD_SEGS))
    assert analytic(0.5) <= arc_length(route) <= analytic(outer)
    assert arc_length(route) == pytest.approx(analytic(0.5 + PLAN_MARGIN), rel=1e-3)
    assert path_clearance(route, ws.walls) >= 0.5
    assert np.all(route[:, 1] >= 3.0 - 1e-9)
    assert np.max(route[:, 1]) == pytest.approx(3 + a - delta + outer, abs=1e-9)


def test_free_region_of_empty_room(rect_room):
    ws = rect_room(4, 3, Pose2D(1, 1), Pose2D(3, 2))
    inflate = 0.5 / math.cos(math.pi / (4 * QUAD_SEGS))
    assert free_region(ws, 0.5).area == pytest.approx(
        (4 - 2 * inflate) * (3 - 2 * inflate), rel=1e-9
    )


def test_open_room_straight_route_when_yaw_points_at_goal(rect_room):
    yaw = math.atan2(1.0, 4.0)
    ws = rect_room(8, 4, Pose2D(1, 1.5, yaw), Pose2D(5, 2.5, yaw))
    path = plan_reference_path(ws)
    assert arc_length(path) == pytest.approx(math.hypot(4, 1), abs=1e-9)
    normal = np.array([-math.sin(yaw), math.cos(yaw)])
    assert np.abs((path - [1, 1.5]) @ normal).max() < 1e-9


def test_evaluation_planner_finds_the_hand_designed_route():
    ws = builtin_workspace("evaluation")
    hand = ws.reference_path
    planned = plan_reference_path(ws)
    assert _hausdorff(hand, planned) < 0.5
    assert 0.8 * arc_length(hand) <= arc_length(planned) <= arc_length(hand)
    # Same passages: east of wall A (x > 2.7) across y = 1.85 and west of wall B (x < 1.8) across
    # y = 3.55.
    for y_wall, ok in ((1.85, lambda x: x > 2.7), (3.55, lambda x: x < 1.8)):
        k = np.flatnonzero(np.diff(np.sign(planned[:, 1] - y_wall)))
        assert len(k) == 1 and ok(planned[k[0], 0])


def test_training_obstacle_is_passed_on_the_north_side():
    ws = builtin_workspace("train_obstacle")
    path = plan_reference_path(ws)
    over = path[(path[:, 0] > 3.9) & (path[:, 0] < 5.1)]
    assert len(over) > 0 and np.all(over[:, 1] > 2.9 + ws.clearance)
