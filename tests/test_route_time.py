"""Where the time goes: route sections, section times, the base's time at a wall."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from shapely.geometry import LineString, Polygon

from proact.study.route_time import (
    AT_WALL_DISTANCE,
    base_at_wall_s,
    footprint_wall_distance,
    route_sections,
    route_time_section,
    section_times,
)

FOOT = np.array([[0.495, -0.325], [0.495, 0.325], [-0.495, 0.325], [-0.495, -0.325]])


def l_route(radius: float = 0.6, step: float = 0.02) -> np.ndarray:
    """2 m east, a quarter circle of `radius` to the north, 2 m north."""
    a = np.stack((np.arange(0.0, 2.0, step), np.zeros(100)), axis=1)
    phi = np.linspace(-math.pi / 2, 0.0, 48)
    arc = np.stack((2.0 + radius * np.cos(phi), radius + radius * np.sin(phi)), axis=1)
    b = np.stack((np.full(100, 2.0 + radius), radius + np.arange(step, 2.0 + step, step)), axis=1)
    return np.concatenate((a, arc, b))


def test_an_l_shaped_route_is_a_straight_a_turn_and_a_straight() -> None:
    secs = route_sections(l_route())
    assert [s.name for s in secs] == ["straight 1", "turn 1", "straight 2"]
    assert [s.kind for s in secs] == ["straight", "turn", "straight"]
    arc = 0.5 * math.pi * 0.6
    assert secs[1].s0 == pytest.approx(2.0, abs=0.05)
    assert secs[1].s1 - secs[1].s0 == pytest.approx(arc, abs=0.08)
    assert secs[0].s0 == 0.0 and secs[-1].s1 == pytest.approx(4.0 + arc, abs=0.03)


def test_a_straight_route_has_no_turn_and_bad_routes_are_named() -> None:
    straight = np.stack((np.linspace(0, 3, 31), np.zeros(31)), axis=1)
    assert [s.name for s in route_sections(straight)] == ["straight 1"]
    with pytest.raises(ValueError, match="route_xy"):
        route_sections(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="coincide"):
        route_sections(np.zeros((5, 2)))


def _walk(route: np.ndarray, speeds: list[tuple[float, float]], dt: float = 0.01):
    """Object positions along `route` for piecewise-constant speeds ``(until_s, speed)``."""
    seg = np.diff(route, axis=0)
    s_pts = np.concatenate(([0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))))
    t, s, ts, xs = 0.0, 0.0, [], []
    for until, v in speeds:
        while s < until and s < s_pts[-1]:
            ts.append(t)
            xs.append([np.interp(s, s_pts, route[:, 0]), np.interp(s, s_pts, route[:, 1])])
            t += dt
            s += v * dt
    return np.array(ts), np.array(xs)


def test_section_times_follow_the_progress() -> None:
    route = l_route()
    secs = route_sections(route)
    turn = secs[1]
    # 0.5 m/s on the straights, 0.1 m/s in the turn
    t, xy = _walk(route, [(turn.s0, 0.5), (turn.s1, 0.1), (1e9, 0.5)])
    times = section_times(t, xy, route, secs)
    assert times["straight 1"] == pytest.approx(turn.s0 / 0.5, abs=0.05)
    assert times["turn 1"] == pytest.approx((turn.s1 - turn.s0) / 0.1, abs=0.1)
    assert times["straight 2"] == pytest.approx((secs[2].s1 - turn.s1) / 0.5, abs=0.1)
    assert sum(times.values()) == pytest.approx(t[-1], abs=1e-9)


def test_backing_off_counts_in_the_section_reached_and_unreached_sections_are_nan() -> None:
    route = l_route()
    secs = route_sections(route)
    # walk 1.5 m, back off 0.5 m, walk on to 1.8 m and stop: only straight 1 is reached
    _, xy1 = _walk(route, [(1.5, 0.5)])
    back = xy1[::-1][: len(xy1) // 3]
    _, xy2 = _walk(route, [(1.8, 0.5)])
    xy = np.concatenate((xy1, back, xy2[len(xy2) - 60 :]))
    t = np.arange(len(xy)) * 0.01
    times = section_times(t, xy, route, secs)
    assert times["straight 1"] == pytest.approx(t[-1])
    assert math.isnan(times["turn 1"]) and math.isnan(times["straight 2"])
    # the settle before t = 0 is not counted
    times = section_times(t - 1.0, xy, route, secs)
    assert times["straight 1"] == pytest.approx(t[-1] - 1.0)


def test_footprint_wall_distance_matches_shapely() -> None:
    rng = np.random.default_rng(7)
    walls = np.array(
        [[[0.0, 0.0], [4.5, 0.0]], [[4.5, 0.0], [4.5, 5.4]], [[0.0, 1.75], [2.7, 1.75]]]
    )
    poses = np.column_stack(
        (rng.uniform(0.6, 3.9, 300), rng.uniform(0.4, 1.3, 300), rng.uniform(-np.pi, np.pi, 300))
    )
    got = footprint_wall_distance(poses, FOOT, walls)
    for pose, d in zip(poses, got, strict=True):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        poly = Polygon([(pose[0] + c * x - s * y, pose[1] + s * x + c * y) for x, y in FOOT])
        ref = min(poly.exterior.distance(LineString(w)) for w in walls)
        if any(poly.intersects(LineString(w)) for w in walls):
            continue
        if d <= AT_WALL_DISTANCE:  # near a wall: exact
            assert d == pytest.approx(ref, abs=1e-9)
        else:  # far: exact, or a lower bound that is still beyond the threshold
            assert AT_WALL_DISTANCE < d <= ref + 1e-9
    near = footprint_wall_distance(poses, FOOT, walls) <= AT_WALL_DISTANCE
    assert 0 < near.sum() < len(poses)  # both kinds of pose were drawn
    assert np.all(np.isinf(footprint_wall_distance(poses[:3], FOOT, np.zeros((0, 2, 2)))))


def test_base_at_wall_time_of_a_base_driving_to_a_wall() -> None:
    # the base (0.99 m long, heading east) drives at 0.1 m/s toward the wall x = 3 and stops
    # 1 cm short of it; its front is within 5 cm of the wall from x_front = 2.95 on
    walls = np.array([[[3.0, -2.0], [3.0, 2.0]]])
    t = np.arange(0.0, 10.0, 0.01)
    x_front = np.minimum(2.0 + 0.1 * t, 2.99)
    pose = np.column_stack((x_front - 0.495, np.zeros_like(t), np.zeros_like(t)))
    expected = t[-1] - (2.95 - 2.0) / 0.1
    assert base_at_wall_s(t, pose, FOOT, walls) == pytest.approx(expected, abs=0.02)
    assert base_at_wall_s(t, pose, FOOT, walls, within=0.0) == 0.0
    # a wider band than the default is counted exactly too (not from the far poses' bound)
    expected = t[-1] - (2.7 - 2.0) / 0.1
    assert base_at_wall_s(t, pose, FOOT, walls, within=0.3) == pytest.approx(expected, abs=0.02)
    assert AT_WALL_DISTANCE == 0.05


def test_the_report_section_without_logs_or_successes_says_so() -> None:
    text = "\n".join(route_time_section(None))
    assert "## Where the time goes" in text and "Not available: no trial log." in text
    text = "\n".join(route_time_section(pd.DataFrame()))
    assert "Not available: no successful trial with a robot log." in text
