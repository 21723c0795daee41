"""Tests for proact.control.obstacles: the QP's wall half-planes, checked against shapely."""

from __future__ import annotations

import time

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from proact.control.obstacles import (
    DEFAULT_NEAR_DISTANCE,
    DIRECTION_EPS,
    PREFILTER_MARGIN,
    ObstacleHalfPlanes,
    WallObstacles,
    footprint_world,
    obstacle_halfplanes,
)
from proact.geometry.segments import ConvexPolygon, PolygonSegmentProximity

FOOTPRINT = np.array([[0.5, 0.35], [-0.5, 0.35], [-0.5, -0.35], [0.5, -0.35]])


def rotation(yaw: float) -> np.ndarray:
    return np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])


def shapely_wall(seg: np.ndarray):
    return Point(seg[0]) if np.array_equal(seg[0], seg[1]) else LineString(seg)


def random_walls(rng: np.random.Generator, n: int) -> np.ndarray:
    centres = rng.uniform(-3.0, 3.0, size=(n, 2))
    angles = rng.uniform(0, np.pi, n)
    half = (
        0.5 * rng.uniform(0.0, 2.0, n)[:, None] * np.stack((np.cos(angles), np.sin(angles)), axis=1)
    )
    return np.stack((centres - half, centres + half), axis=1)


def test_halfplanes_container_checks_shapes():
    hp = ObstacleHalfPlanes(np.zeros((3, 2)), np.zeros(3))
    assert len(hp) == 3 and len(ObstacleHalfPlanes.empty()) == 0
    with pytest.raises(ValueError, match="normals_base"):
        ObstacleHalfPlanes(np.zeros((3, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="normals_base"):
        ObstacleHalfPlanes(np.zeros((3, 3)), np.zeros(3))


def test_footprint_world_places_the_outline():
    out = footprint_world(FOOTPRINT, (2.0, 1.0, np.pi / 2))
    np.testing.assert_allclose(out[0], [2.0 - 0.35, 1.0 + 0.5], atol=1e-12)


def test_wall_ahead_gives_the_expected_row_in_the_base_frame():
    walls = np.array([[[1.0, -2.0], [1.0, 2.0]]])  # a wall along world y at x = 1
    hp = obstacle_halfplanes(walls, FOOTPRINT, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(hp.clearances, [0.5])
    np.testing.assert_allclose(
        hp.normals_base, [[-1.0, 0.0]], atol=1e-15
    )  # from the wall toward the base
    # turned by 90°: the wall is now to the base's right (-y of the base), 0.65 m from the long side
    hp = obstacle_halfplanes(walls, FOOTPRINT, (0.0, 0.0, np.pi / 2))
    np.testing.assert_allclose(hp.clearances, [0.65])
    np.testing.assert_allclose(hp.normals_base, [[0.0, 1.0]], atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_halfplanes_match_shapely(seed):
    rng = np.random.default_rng(seed)
    walls = random_walls(rng, 40)
    walls[:3, 1] = walls[:3, 0]  # point obstacles
    pose = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi)])
    obstacles = WallObstacles(walls, FOOTPRINT, near_distance=1.2)
    hp = obstacles.halfplanes(pose)
    base = Polygon(footprint_world(FOOTPRINT, pose))
    true = np.array([base.distance(shapely_wall(w)) for w in walls])
    near = true <= 1.2
    assert len(hp) == near.sum()
    np.testing.assert_allclose(hp.clearances, true[near], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(hp.normals_base, axis=1), 1.0, atol=1e-12)
    # n is the direction in which translating the base opens the clearance at unit rate
    R = rotation(pose[2])
    for n_base, h, wall in zip(hp.normals_base, hp.clearances, walls[near], strict=True):
        if h < 1e-3:
            continue
        step = 1e-6
        moved = Polygon(footprint_world(FOOTPRINT, pose) + step * (R @ n_base))
        assert (moved.distance(shapely_wall(wall)) - h) / step == pytest.approx(1.0, abs=1e-4)


def test_overlapping_wall_gets_zero_clearance_and_an_escape_normal():
    walls = np.array([[[0.4, 0.0], [2.0, 0.0]]])  # pokes 0.1 m into the front of the base
    hp = obstacle_halfplanes(walls, FOOTPRINT, (0.0, 0.0, 0.0))
    np.testing.assert_array_equal(hp.clearances, [0.0])
    np.testing.assert_allclose(hp.normals_base, [[-1.0, 0.0]], atol=1e-15)
    # the same wall seen from a turned base: the normal turns with the base
    yaw = 0.7
    walls_rot = walls @ rotation(yaw).T
    hp = obstacle_halfplanes(walls_rot, FOOTPRINT, (0.0, 0.0, yaw))
    np.testing.assert_allclose(hp.normals_base, [[-1.0, 0.0]], atol=1e-12)


def test_far_walls_and_no_walls_give_no_rows():
    far = np.array([[[10.0, -1.0], [10.0, 1.0]]])
    assert len(obstacle_halfplanes(far, FOOTPRINT, (0.0, 0.0, 0.0))) == 0
    assert len(obstacle_halfplanes(np.zeros((0, 2, 2)), FOOTPRINT, (0.0, 0.0, 0.0))) == 0
    assert DEFAULT_NEAR_DISTANCE == pytest.approx(0.8 / 0.5)  # v_max / κ with the paper's values


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"walls_world": np.zeros((2, 3, 2))}, "walls_world"),
        ({"walls_world": np.full((1, 2, 2), np.nan)}, "walls_world"),
        (
            {"footprint_base": np.array([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], dtype=float)},
            "footprint_base",
        ),
        ({"near_distance": -1.0}, "near_distance"),
    ],
)
def test_wall_obstacles_reject_bad_configuration(kwargs, message):
    args = {"walls_world": np.zeros((0, 2, 2)), "footprint_base": FOOTPRINT, **kwargs}
    with pytest.raises(ValueError, match=message):
        WallObstacles(**args)


@pytest.mark.parametrize("pose", [(0.0, 0.0), (0.0, np.nan, 0.0)])
def test_halfplanes_reject_bad_pose(pose):
    with pytest.raises(ValueError, match="base_pose"):
        WallObstacles(np.zeros((0, 2, 2)), FOOTPRINT).halfplanes(np.array(pose))


def test_halfplanes_are_fast_for_thirty_walls():
    rng = np.random.default_rng(1)
    obstacles = WallObstacles(random_walls(rng, 30) * 1.5, FOOTPRINT)
    poses = np.column_stack((np.zeros(500), np.zeros(500), np.linspace(0, 1, 500)))
    for pose in poses[:50]:
        obstacles.halfplanes(pose)
    times = []
    for pose in poses:
        t0 = time.perf_counter()
        obstacles.halfplanes(pose)
        times.append(time.perf_counter() - t0)
    # loose guard for a shared 2-core machine; the measured numbers are in docs/qp.md
    assert np.median(times) < 400e-6


# --------------------------------------------------------------------------- prefilter and points


def reference_halfplanes(
    walls: np.ndarray, pose: np.ndarray, near_distance: float
) -> ObstacleHalfPlanes:
    """The half-planes from every wall, without the prefilter: separation, near test, normals,
    escapes."""
    separation, clearance, _ = PolygonSegmentProximity(FOOTPRINT, walls).separation(pose)
    near = clearance <= near_distance
    separation, clearance = separation[near], clearance[near]
    touching = clearance <= DIRECTION_EPS
    normals = np.divide(
        separation, clearance[:, None], out=np.zeros_like(separation), where=~touching[:, None]
    )
    if touching.any():
        R = rotation(pose[2])  # row form of R^T (p - t)
        hit = walls[near][touching]
        start, end = (hit[:, 0] - pose[:2]) @ R, (hit[:, 1] - pose[:2]) @ R
        normals[touching] = ConvexPolygon(FOOTPRINT).escape_directions(start, end)
    return ObstacleHalfPlanes(normals, clearance)


@pytest.mark.parametrize("seed", range(3))
def test_prefilter_drops_no_near_wall_along_a_walk(seed):
    """A random walk far beyond the prefilter margin, with walls crossing and touching the
    footprint: the cached candidate set gives exactly the half-planes of all walls."""
    rng = np.random.default_rng(30 + seed)
    walls = random_walls(rng, 60) * 2.0
    walls[:3] = [
        [[-3.0, 0.2], [3.0, 0.2]],
        [[0.5, -3.0], [0.5, 3.0]],
        [[-1.0, -1.0], [-1.0, -1.0]],
    ]  # crossing, touching, a point
    near_distance = [DEFAULT_NEAR_DISTANCE, 0.4, 3.0][seed]
    obstacles = WallObstacles(walls, FOOTPRINT, near_distance)
    pose = np.zeros(3)
    refreshes, seen_touching = 0, 0
    for step in range(300):
        if step:
            pose = pose + np.append(rng.normal(0.0, 0.04, 2), rng.normal(0.0, 0.1))
        before = obstacles._candidates_at
        hp = obstacles.halfplanes(pose)
        refreshes += obstacles._candidates_at is not before
        expected = reference_halfplanes(walls, pose, near_distance)
        np.testing.assert_array_equal(hp.clearances, expected.clearances)
        np.testing.assert_array_equal(hp.normals_base, expected.normals_base)
        seen_touching += bool(np.any(hp.clearances <= DIRECTION_EPS))
    assert refreshes > 5 and seen_touching > 0  # the walk left the margin many times and met walls
    assert obstacles._candidate_rows.size < walls.shape[0]  # and the prefilter did drop walls


def test_prefilter_margin_is_positive_and_far_walls_are_not_computed():
    assert PREFILTER_MARGIN > 0.0
    far = np.array([[[50.0, -1.0], [50.0, 1.0]], [[1.0, -1.0], [1.0, 1.0]]])
    obstacles = WallObstacles(far, FOOTPRINT)
    hp = obstacles.halfplanes((0.0, 0.0, 0.3))
    assert len(hp) == 1 and obstacles._candidate_rows.tolist() == [1]
    assert len(WallObstacles(far[:1], FOOTPRINT).halfplanes((0.0, 0.0, 0.0), with_points=True)) == 0


@pytest.mark.parametrize("seed", range(4))
def test_rotation_aware_rows_cover_every_pair_that_can_become_closest(seed):
    """With points (the rotation-aware rows): each near wall that does not touch the footprint gets
    a row for every footprint vertex and for each wall end's closest footprint point within the
    near distance, so its closest pair is among them; a wall entering the footprint keeps one row
    at clearance 0. Every row's point lies on the footprint at its clearance from a near wall (a
    vertex row) or from a near wall's end (a wall-end row)."""
    rng = np.random.default_rng(50 + seed)
    walls = random_walls(rng, 40)
    walls[0] = [[0.3, -0.1], [2.0, 0.4]]  # enters the footprint
    pose = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi)])
    walls[0] = walls[0] @ rotation(pose[2]).T + pose[:2]  # keep it entering at this pose
    obstacles = WallObstacles(walls, FOOTPRINT, near_distance=1.5)
    hp = obstacles.halfplanes(pose, with_points=True)
    plain = obstacles.halfplanes(pose)
    assert hp.points_base is not None and plain.points_base is None
    footprint = Polygon(FOOTPRINT)
    base = Polygon(footprint_world(FOOTPRINT, pose))
    R = rotation(pose[2])
    near_walls = walls[[base.distance(shapely_wall(w)) <= 1.5 for w in walls]]
    assert len(plain) == len(near_walls) and len(hp) > len(plain) and np.any(hp.clearances == 0.0)
    walls_base = [shapely_wall((w - pose[:2]) @ R) for w in near_walls]
    rows = list(
        zip(hp.points_base.tolist(), hp.clearances.tolist(), hp.normals_base.tolist(), strict=True)
    )
    for p, h, n in rows:
        assert footprint.buffer(1e-9).covers(Point(p))
        # a vertex row: at h from a wall; a wall-end row: at h from that wall's end
        assert (
            min(
                min(
                    abs(wb.distance(Point(p)) - h),
                    *(abs(Point(e).distance(Point(p)) - h) for e in wb.coords),
                )
                for wb in walls_base
            )
            < 1e-9
        )
        assert abs(np.hypot(*n) - 1.0) < 1e-9
    for wb in walls_base:
        d = footprint.distance(wb)
        assert any(abs(h - d) < 1e-9 for _, h, _ in rows)  # the closest pair is there
        if d == 0.0:
            continue
        for v in FOOTPRINT:
            dv = wb.distance(Point(v))
            if dv <= 1.5:
                assert any(np.allclose(p, v) and abs(h - dv) < 1e-9 for p, h, _ in rows)


def reference_rotation_aware_rows(walls: np.ndarray, pose: np.ndarray, near: float, margin: float):
    """The rotation-aware rows (normals, clearances, points) one wall and one pair at a time, in
    plain Python, from `PolygonSegmentProximity`'s candidates over all the walls."""
    x, y, yaw = pose
    footprint = ConvexPolygon(FOOTPRINT)
    proximity = PolygonSegmentProximity(footprint, walls)
    _, distance, overlap, on_polygon, _ = proximity._solve(x, y, yaw, True)
    g_vertex, g_end, p_end, _ = proximity._solve_pairs(x, y, yaw)
    vertices = footprint.vertices.tolist()
    near_walls = [i for i in range(len(walls)) if not (0.0 if overlap[i] else distance[i]) > near]
    touching = [i for i in near_walls if (0.0 if overlap[i] else distance[i]) <= DIRECTION_EPS]
    if touching:  # the escape directions of all touching walls at once, as the 500 Hz path
        R = rotation(yaw)
        escape = dict(
            zip(
                touching,
                footprint.escape_directions(
                    (walls[touching, 0] - pose[:2]) @ R, (walls[touching, 1] - pose[:2]) @ R
                ),
                strict=True,
            )
        )
    rows = []
    for i in near_walls:
        if i in touching:
            rows.append(
                (tuple(escape[i]), 0.0 if overlap[i] else float(distance[i]), tuple(on_polygon[i]))
            )
            continue
        for g, p in zip(
            g_vertex[i].tolist() + g_end[i].tolist(),
            vertices + [(c.real, c.imag) for c in p_end[i].tolist()],
            strict=True,
        ):
            d = abs(g)
            if DIRECTION_EPS < d <= near:
                rows.append(((g.real / d, g.imag / d), d, p))
    normals = np.array([r[0] for r in rows]).reshape(-1, 2)
    clearances = np.maximum(np.array([r[1] for r in rows]) - margin, 0.0)
    return normals, clearances, np.array([r[2] for r in rows]).reshape(-1, 2)


@pytest.mark.parametrize("seed", range(4))
def test_rotation_aware_rows_equal_one_pair_at_a_time(seed):
    """The 500 Hz path's rotation-aware rows (prefiltered walls, the near walls and their pairs
    selected from whole arrays, points and escape directions only for the touching ones) are the
    rows computed one wall and one pair at a time, bit for bit, with walls touching and entering
    the footprint, and with and without the safety margin."""
    rng = np.random.default_rng(70 + seed)
    touching = 0
    for _ in range(40):
        walls = random_walls(rng, 30) * rng.uniform(0.3, 1.0)  # some close, some entering
        pose = np.array([*rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi)])
        margin = float(rng.choice([0.0, 0.03]))
        obstacles = WallObstacles(walls, FOOTPRINT, near_distance=1.5, margin=margin)
        for _ in range(3):  # a short walk: the prefilter's candidates kept, then looked up again
            hp = obstacles.halfplanes(pose, with_points=True)
            normals, clearances, points = reference_rotation_aware_rows(walls, pose, 1.5, margin)
            np.testing.assert_array_equal(hp.normals_base, normals)
            np.testing.assert_array_equal(hp.clearances, clearances)
            np.testing.assert_array_equal(hp.points_base, points)
            touching += int(np.sum(clearances == 0.0)) if margin == 0.0 else 0
            pose = pose + np.array([*rng.normal(0.0, 0.15, 2), rng.normal(0.0, 0.3)])
    assert touching > 20


@pytest.mark.parametrize("seed", range(3))
def test_a_turning_footprint_never_closes_on_a_wall_faster_than_kappa(seed):
    """The safety property the rows exist for, checked on the true geometry: for random commands
    that meet every rotation-aware row, the footprint's distance to the wall after a short step is
    at least (1 - κ dt) of before, up to second order. The case a single row at the closest point
    misses: an edge almost parallel to a wall, turning about its closest corner."""
    from proact.control.qp_terms import obstacle_omega_coefficients

    rng = np.random.default_rng(90 + seed)
    kappa, dt = 0.5, 1e-3
    checked = 0
    for _ in range(200):
        yaw = rng.uniform(-np.pi, np.pi)
        pose = np.array([0.0, 0.0, yaw])
        gap = rng.uniform(0.002, 0.3)
        slope = np.tan(rng.normal(0.0, 0.03))  # within a few degrees of parallel to the +y edge
        wall_base = np.array(
            [
                [-2.0, 0.35 + gap - 2.0 * abs(slope)],
                [2.0, 0.35 + gap + 2.0 * slope - 2.0 * abs(slope) + 2.0 * abs(slope)],
            ]
        )
        wall = wall_base @ rotation(yaw).T
        obstacles = WallObstacles(wall[None], FOOTPRINT, near_distance=1.5)
        hp = obstacles.halfplanes(pose, with_points=True)
        A = np.column_stack(
            (hp.normals_base, obstacle_omega_coefficients(hp.normals_base, hp.points_base))
        )
        before = Polygon(footprint_world(FOOTPRINT, pose)).distance(shapely_wall(wall))
        if before <= 1e-4:
            continue
        for _ in range(20):
            u = rng.normal(0.0, 0.3, 3)
            if np.any(A @ u < -kappa * hp.clearances):
                continue
            c, s = np.cos(yaw), np.sin(yaw)
            step = pose + dt * np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
            after = Polygon(footprint_world(FOOTPRINT, step)).distance(shapely_wall(wall))
            assert after >= before * (1.0 - kappa * dt) - 1e-6
            checked += 1
    assert checked > 300


def test_the_safety_margin_comes_off_every_clearance_and_never_below_zero():
    from proact.control.params import QPParams

    walls = np.array(
        [[[-2.0, 0.37], [2.0, 0.37]], [[-2.0, -1.0], [2.0, -1.0]]]
    )  # 2 cm and 65 cm from the footprint
    plain = WallObstacles(walls, FOOTPRINT).halfplanes((0.0, 0.0, 0.0), with_points=True)
    kept = WallObstacles(walls, FOOTPRINT, margin=0.03).halfplanes(
        (0.0, 0.0, 0.0), with_points=True
    )
    np.testing.assert_allclose(kept.clearances, np.maximum(plain.clearances - 0.03, 0.0))
    assert (
        kept.clearances.min() == 0.0 and kept.clearances.max() > 0.5
    )  # the near wall: no approach at all
    with pytest.raises(ValueError, match="margin"):
        WallObstacles(walls, FOOTPRINT, margin=-0.01)
    assert QPParams().obstacle_margin == 0.03 and QPParams.paper().obstacle_margin == 0.0
    assert (
        QPParams.paper().is_paper_walls
        and not QPParams(obstacle_parts=False, obstacle_rotation_aware=False).is_paper_walls
    )
    with pytest.raises(ValueError, match="obstacle_margin"):
        QPParams(obstacle_margin=float("nan"))


def test_non_finite_candidates_give_a_nan_row_and_the_tick_stops():
    """Finite walls whose candidates overflow (a wall 1e-160 m long: 1/|d|² is inf) give one NaN
    row, not rows from NaN comparisons: the QP reports it and the tick commands zero."""
    from proact.control.low_level import LowLevelController

    tiny = np.array([[[0.7, 0.0], [0.7, 1e-160]]])
    with np.errstate(over="ignore", invalid="ignore"):
        for with_points in (False, True):
            hp = WallObstacles(tiny, FOOTPRINT).halfplanes((0.0, 0.0, 0.0), with_points=with_points)
            assert len(hp) == 1 and np.isnan(hp.clearances[0]) and np.all(np.isnan(hp.normals_base))
            assert (hp.points_base is not None) == with_points
        ctrl = LowLevelController(walls=tiny)
        cmd = ctrl.tick(ctrl.robot.q_arm_nominal, np.zeros(3), np.zeros(6), np.zeros(6))
    assert (cmd.ok, cmd.status) == (False, "non_finite_input") and not np.any(cmd.u)


def test_a_wall_crossing_the_footprint_far_from_its_vertices_overlaps():
    """The far-wall skip (every candidate longer than the footprint's diameter: no overlap) keeps
    a long wall straight through the footprint's middle, whose end points are far away."""
    wall = np.array([[[-20.0, 0.0], [20.0, 0.0]]])
    for with_points in (False, True):
        hp = WallObstacles(wall, FOOTPRINT, near_distance=0.1).halfplanes(
            (0.0, 0.0, 0.0), with_points=with_points
        )
        assert len(hp) == 1 and hp.clearances[0] == 0.0
