"""Tests for proact.geometry.segments against shapely (an independent geometry engine)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from proact.geometry.polyline import segments_min_distance
from proact.geometry.segments import (
    ConvexPolygon,
    PolygonSegmentProximity,
    convex_polygon_segment_closest_points,
    polygon_segments_distance,
    segment_segment_closest_points,
    transform_points_2d,
)

RECT = np.array([[0.5, 0.35], [-0.5, 0.35], [-0.5, -0.35], [0.5, -0.35]])  # counter-clockwise


def shapely_segment(seg: np.ndarray):
    return Point(seg[0]) if np.array_equal(seg[0], seg[1]) else LineString(seg)


def random_segments(rng: np.random.Generator, n: int, scale: float = 2.0) -> np.ndarray:
    """Random segments with the hard cases mixed in: points, axis-parallel, collinear with each
    other."""
    segs = rng.uniform(-scale, scale, size=(n, 2, 2))
    k = n // 6
    segs[:k, 1] = segs[:k, 0]  # zero length
    segs[k : 2 * k, 1, 1] = segs[k : 2 * k, 0, 1]  # horizontal
    segs[2 * k : 3 * k, 1, 0] = segs[2 * k : 3 * k, 0, 0]  # vertical
    return segs


def random_convex_polygon(rng: np.random.Generator) -> np.ndarray:
    hull = Polygon(rng.uniform(-0.8, 0.8, size=(12, 2))).convex_hull
    ring = np.asarray(hull.exterior.coords)[:-1]
    return ring if rng.uniform() < 0.5 else ring[::-1]  # either winding


def assert_on(geom, points: np.ndarray, tol: float = 1e-9) -> None:
    for p in points:
        assert geom.buffer(tol).covers(Point(p)), f"{p} is not on {geom}"


# --------------------------------------------------------------------------- transforms


def test_transform_points_2d_rotates_then_translates():
    p = np.array([[1.0, 0.0], [0.0, 2.0]])
    out = transform_points_2d(p, (1.0, -1.0, np.pi / 2))
    np.testing.assert_allclose(out, [[1.0, 0.0], [-1.0, -1.0]], atol=1e-12)


# --------------------------------------------------------------------------- segment-segment


def test_segment_segment_matches_shapely_and_polyline(seed=3):
    rng = np.random.default_rng(seed)
    a, b = random_segments(rng, 36), random_segments(rng, 30)
    b[:4] = a[6:10] + np.array(
        [0.3, 0.0]
    )  # horizontal pairs on a common line: collinear overlap or gap
    on_a, on_b, dist = segment_segment_closest_points(a, b)
    expected = np.array([[shapely_segment(x).distance(shapely_segment(y)) for y in b] for x in a])
    np.testing.assert_allclose(dist, expected, atol=1e-12)
    np.testing.assert_allclose(dist, segments_min_distance(a, b), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(on_a - on_b, axis=-1), dist, atol=1e-12)
    for i in range(0, 36, 5):
        assert_on(shapely_segment(a[i]), on_a[i])
        for j in range(0, 30, 5):
            assert_on(shapely_segment(b[j]), on_b[i, j][None])


def test_segment_segment_crossing_gives_the_crossing_point():
    a = np.array([[[-1.0, 0.0], [1.0, 0.0]]])
    b = np.array([[[0.25, -1.0], [0.25, 3.0]]])
    on_a, on_b, dist = segment_segment_closest_points(a, b)
    assert dist[0, 0] == 0.0
    np.testing.assert_allclose(on_a[0, 0], [0.25, 0.0], atol=1e-15)
    np.testing.assert_allclose(on_b[0, 0], [0.25, 0.0], atol=1e-15)


def test_segment_segment_empty_inputs():
    on_a, on_b, dist = segment_segment_closest_points(np.zeros((0, 2, 2)), np.ones((3, 2, 2)))
    assert on_a.shape == (0, 3, 2) and on_b.shape == (0, 3, 2) and dist.shape == (0, 3)


# --------------------------------------------------------------------------- ConvexPolygon


def test_convex_polygon_stores_counter_clockwise_with_outward_normals():
    poly = ConvexPolygon(RECT[::-1])
    area2 = np.sum(
        poly.vertices[:, 0] * np.roll(poly.vertices[:, 1], -1)
        - np.roll(poly.vertices[:, 0], -1) * poly.vertices[:, 1]
    )
    assert area2 > 0
    np.testing.assert_allclose(poly.centroid, [0.0, 0.0], atol=1e-15)
    mid = poly.vertices + 0.5 * poly.edges
    # a point just outside each edge midpoint along the normal is outside the rectangle
    outside = mid + 1e-6 * poly.normals
    assert not any(Polygon(RECT).covers(Point(p)) for p in outside)
    np.testing.assert_allclose(np.linalg.norm(poly.normals, axis=1), 1.0)


def test_convex_polygon_centroid_of_triangle():
    tri = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    np.testing.assert_allclose(ConvexPolygon(tri).centroid, [1.0, 1.0])


@pytest.mark.parametrize(
    "vertices, message",
    [
        ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "not convex"),
        ([[0, 0], [1, 0], [2, 0]], "zero area"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "coincide"),
        ([[0, 0], [1, 0]], "M >= 3"),
        ([[0, 0], [1, np.nan], [0, 1]], "non-finite"),
    ],
)
def test_convex_polygon_rejects_bad_vertices(vertices, message):
    with pytest.raises(ValueError, match=message):
        ConvexPolygon(np.array(vertices, dtype=float), name="footprint")


def test_convex_polygon_allows_collinear_vertices():
    poly = ConvexPolygon([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]])
    assert poly.vertices.shape == (5, 2)


# --------------------------------------------------------------------------- polygon-segment


@pytest.mark.parametrize("seed", range(6))
def test_polygon_segment_closest_points_match_shapely(seed):
    rng = np.random.default_rng(seed)
    polygon = random_convex_polygon(rng)
    segs = random_segments(rng, 60)
    segs[-3] = [[-0.05, 0.0], [0.05, 0.01]]  # fully inside
    segs[-2] = [[-5.0, 0.0], [5.0, 0.02]]  # crossing, both ends far outside
    pose = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi))
    world = transform_points_2d(polygon, pose)
    segs[-3:] = transform_points_2d(segs[-3:], pose)  # keep the special cases special at this pose
    proximity = PolygonSegmentProximity(polygon, segs)
    on_poly, on_seg, dist, overlap = proximity.query(pose)
    shp = Polygon(world)
    expected = np.array([shp.distance(shapely_segment(s)) for s in segs])
    np.testing.assert_allclose(dist, expected, atol=1e-12)
    np.testing.assert_array_equal(overlap, [shp.intersects(shapely_segment(s)) for s in segs])
    assert overlap[-3] and overlap[-2]
    np.testing.assert_allclose(np.linalg.norm(on_poly - on_seg, axis=1), dist, atol=1e-12)
    on_poly_w, on_seg_w = transform_points_2d(on_poly, pose), transform_points_2d(on_seg, pose)
    assert_on(shp, on_poly_w)
    for s, p in zip(segs, on_seg_w, strict=True):
        assert_on(shapely_segment(s), p[None])
    # `separation` is `query` without the points
    sep, dist2, overlap2 = proximity.separation(pose)
    np.testing.assert_array_equal(overlap2, overlap)
    np.testing.assert_allclose(dist2, dist)
    np.testing.assert_allclose(sep[~overlap], (on_poly - on_seg)[~overlap], atol=1e-12)
    assert np.all(sep[overlap] == 0.0)


def test_polygon_segment_functions_in_one_frame():
    segs = np.array(
        [[[1.0, -1.0], [1.0, 1.0]], [[0.0, 0.0], [0.1, 0.1]], [[-2.0, 2.0], [-1.0, 2.0]]]
    )
    on_poly, on_seg, dist = convex_polygon_segment_closest_points(RECT, segs)
    np.testing.assert_allclose(dist, [0.5, 0.0, np.hypot(0.5, 1.65)])
    np.testing.assert_allclose(on_poly[0, 0], 0.5)
    np.testing.assert_allclose(on_seg[0], [1.0, on_poly[0, 1]])
    np.testing.assert_allclose(on_poly[2], [-0.5, 0.35])
    np.testing.assert_allclose(on_seg[2], [-1.0, 2.0])
    np.testing.assert_allclose(polygon_segments_distance(RECT, segs), dist)


def test_polygon_segment_no_segments():
    on_poly, on_seg, dist, overlap = PolygonSegmentProximity(RECT, np.zeros((0, 2, 2))).query(
        (1.0, 2.0, 3.0)
    )
    assert (
        on_poly.shape == (0, 2)
        and on_seg.shape == (0, 2)
        and dist.shape == (0,)
        and overlap.shape == (0,)
    )


def test_polygon_segment_touching_counts_as_overlap():
    segs = np.array(
        [[[0.5, -1.0], [0.5, 1.0]], [[0.5, 0.35], [1.0, 1.0]]]
    )  # along an edge; at a corner
    _, _, dist, overlap = PolygonSegmentProximity(RECT, segs).query()
    np.testing.assert_array_equal(overlap, [True, True])
    np.testing.assert_array_equal(dist, [0.0, 0.0])


def test_escape_direction_separates_by_the_least_translation():
    poly = ConvexPolygon(RECT)
    # a wall poking 0.1 m into the right edge, perpendicular to it
    d = poly.escape_directions(np.array([[0.4, 0.0]]), np.array([[2.0, 0.0]]))
    np.testing.assert_allclose(d, [[-1.0, 0.0]], atol=1e-15)
    # a wall lying across the top part: escape downward
    d = poly.escape_directions(np.array([[-2.0, 0.3]]), np.array([[2.0, 0.3]]))
    np.testing.assert_allclose(d, [[0.0, -1.0]], atol=1e-15)


def test_escape_direction_random_moves_clear_the_segment():
    rng = np.random.default_rng(7)
    poly = ConvexPolygon(RECT)
    shp = Polygon(RECT)
    segs = random_segments(rng, 200, scale=0.8)
    hit = np.array([shp.intersects(shapely_segment(s)) for s in segs])
    segs = segs[hit]
    directions = poly.escape_directions(segs[:, 0], segs[:, 1])
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    for s, u in zip(segs, directions, strict=True):
        # the needed move along u: how far the segment reaches past the polygon's trailing side
        depth = max(np.dot(s[0], u), np.dot(s[1], u)) - min(RECT @ u)
        moved = Polygon(RECT + (depth + 1e-7) * u)
        assert moved.distance(shapely_segment(s)) > 0.0
        # no polygon edge normal or segment normal would need a shorter move
        for axis in np.vstack((poly.normals, -poly.normals)):
            need = max(np.dot(s[0], axis), np.dot(s[1], axis)) - min(RECT @ axis)
            assert depth <= need + 1e-12


def test_polygon_segment_query_is_fast():
    rng = np.random.default_rng(0)
    proximity = PolygonSegmentProximity(RECT, random_segments(rng, 30, scale=4.0) + 5.0)
    for _ in range(50):
        proximity.separation((0.1, 0.2, 0.3))
    times = []
    for k in range(500):
        t0 = time.perf_counter()
        proximity.separation((0.1, 0.2, 0.3 + 1e-3 * k))
        times.append(time.perf_counter() - t0)
    # loose guard for a shared 2-core machine; the measured numbers are in docs/qp.md
    assert np.median(times) < 300e-6


# --------------------------------------------------------------------------- the controller's fast
# paths


@pytest.mark.parametrize("seed", range(4))
def test_subset_answers_exactly_as_the_full_query(seed):
    rng = np.random.default_rng(40 + seed)
    polygon = random_convex_polygon(rng)
    segs = random_segments(rng, 30)
    proximity = PolygonSegmentProximity(polygon, segs)
    rows = np.sort(rng.choice(30, size=int(rng.integers(1, 30)), replace=False))
    subset = proximity._subset(rows)
    np.testing.assert_array_equal(subset.segments, segs[rows])
    for _ in range(5):
        pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi))
        for full, part in zip(proximity.query(pose), subset.query(pose), strict=True):
            np.testing.assert_array_equal(full[rows], part)
        for full, part in zip(proximity.separation(pose), subset.separation(pose), strict=True):
            np.testing.assert_array_equal(full[rows], part)


@pytest.mark.parametrize("seed", range(4))
def test_escape_directions_equal_the_whole_array_reference(seed):
    """The plain-Python bookkeeping picks the very axis the numpy reference picks, ties included."""
    rng = np.random.default_rng(60 + seed)
    poly = ConvexPolygon(random_convex_polygon(rng) if seed else RECT)
    segs = random_segments(rng, 120, scale=1.0)
    # exact ties: axis-aligned walls through the middle of a rectangle's sides
    segs[:4] = [
        [[0.4, 0.0], [2.0, 0.0]],
        [[-2.0, 0.0], [2.0, 0.0]],
        [[0.0, -2.0], [0.0, 2.0]],
        [[0.3, 0.3], [0.3, 0.3]],
    ]
    s, e = segs[:, 0], segs[:, 1]
    np.testing.assert_array_equal(poly.escape_directions(s, e), poly._escape_directions_numpy(s, e))
    for k in range(0, 120, 17):  # one row at a time, as the controller asks
        np.testing.assert_array_equal(
            poly.escape_directions(s[k : k + 1], e[k : k + 1]),
            poly._escape_directions_numpy(s[k : k + 1], e[k : k + 1]),
        )
    bad = s[:3].copy()
    bad[1, 0] = np.nan  # non-finite input: the reference's NaN rules
    np.testing.assert_array_equal(
        poly.escape_directions(bad, e[:3]), poly._escape_directions_numpy(bad, e[:3])
    )
