from __future__ import annotations

import math
import time

import numpy as np
import pytest

from proact.geometry.polyline import (
    Polyline,
    arc_length,
    closest_point,
    closest_points,
    closest_points_on_segments,
    cumulative_arc_length,
    curvature,
    fillet,
    heading_at,
    local_segment,
    local_segments,
    point_at,
    resample,
    segments_min_distance,
)

L_PATH = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])  # 3 m east, then 4 m north


def _dist_to_polyline(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    segs = np.stack((poly[:-1], poly[1:]), axis=1)
    _, d, _ = closest_points_on_segments(pts, segs)
    return d.min(axis=1)


def test_arc_length():
    assert arc_length(L_PATH) == pytest.approx(7.0)
    np.testing.assert_allclose(cumulative_arc_length(L_PATH), [0.0, 3.0, 7.0])
    assert arc_length(np.array([[1.0, 2.0]])) == 0.0


@pytest.mark.parametrize("spacing", [0.1, 0.3, 0.7, 2.5])
def test_resample_spacing(spacing):
    out = resample(L_PATH, spacing)
    np.testing.assert_allclose(out[0], L_PATH[0])
    np.testing.assert_allclose(out[-1], L_PATH[-1])
    s = cumulative_arc_length(out)
    # Arc-length spacing, not chord: the original arc lengths of the samples are multiples of h.
    _, _, s_orig = closest_points(L_PATH, out)
    expected = np.append(np.arange(len(out) - 1) * spacing, 7.0)
    np.testing.assert_allclose(s_orig, expected, atol=1e-9)
    last_step = s_orig[-1] - s_orig[-2]
    assert 0 < last_step <= spacing + 1e-12
    # Every sample lies on the polyline.
    assert _dist_to_polyline(L_PATH, out).max() < 1e-12
    assert s[-1] <= 7.0 + 1e-12


def test_resample_exact_multiple_and_duplicates():
    line = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    out = resample(line, 0.25)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])
    with pytest.raises(ValueError, match="spacing"):
        resample(line, 0.0)
    with pytest.raises(ValueError, match="points"):
        resample(np.zeros((3, 3)), 0.1)
    with pytest.raises(ValueError, match="non-finite"):
        resample(np.array([[0.0, 0.0], [np.nan, 1.0]]), 0.1)


def test_point_at_and_heading_at():
    np.testing.assert_allclose(point_at(L_PATH, 1.5), [1.5, 0.0])
    np.testing.assert_allclose(point_at(L_PATH, 5.0), [3.0, 2.0])
    np.testing.assert_allclose(point_at(L_PATH, -1.0), [0.0, 0.0])
    np.testing.assert_allclose(point_at(L_PATH, 99.0), [3.0, 4.0])
    np.testing.assert_allclose(point_at(L_PATH, np.array([[0.0, 7.0]])), [[[0.0, 0.0], [3.0, 4.0]]])
    assert heading_at(L_PATH, 1.0) == pytest.approx(0.0)
    assert heading_at(L_PATH, 3.0) == pytest.approx(math.pi / 2)  # at the vertex: the next segment
    assert heading_at(L_PATH, 10.0) == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(heading_at(L_PATH, np.array([0.5, 6.0])), [0.0, math.pi / 2])


def test_closest_point_cases():
    p, k, s = closest_point(L_PATH, [1.2, -0.5])
    np.testing.assert_allclose(p, [1.2, 0.0])
    assert (k, s) == (0, pytest.approx(1.2))
    p, k, s = closest_point(L_PATH, [3.5, 2.5])
    np.testing.assert_allclose(p, [3.0, 2.5])
    assert (k, s) == (1, pytest.approx(5.5))
    p, _, s = closest_point(L_PATH, [-2.0, -1.0])  # before the start: the first point
    np.testing.assert_allclose(p, [0.0, 0.0])
    assert s == 0.0
    p, _, s = closest_point(L_PATH, [3.1, 9.0])  # past the end: the last point
    np.testing.assert_allclose(p, [3.0, 4.0])
    assert s == pytest.approx(7.0)


def test_closest_points_batch_matches_single_and_brute_force():
    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal(size=(30, 2)), axis=0)
    queries = rng.normal(size=(200, 2)) * 4
    pts, idx, s = closest_points(path, queries)
    dense = resample(path, 0.002)
    brute = np.linalg.norm(queries[:, None] - dense[None], axis=-1).min(axis=1)
    got = np.linalg.norm(queries - pts, axis=1)
    assert np.all(got <= brute + 1e-9)
    assert np.all(got >= brute - 0.002)
    np.testing.assert_allclose(point_at(path, s), pts, atol=1e-9)
    for q, p_b, i_b, s_b in zip(queries[:5], pts[:5], idx[:5], s[:5], strict=True):
        p1, i1, s1 = closest_point(path, q)
        np.testing.assert_allclose(p1, p_b)
        assert (i1, s1) == (i_b, pytest.approx(s_b))


def test_closest_point_s_range_keeps_the_lane():
    u_path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [0.0, 1.0]])  # a U: lanes 1 m apart
    q = [1.0, 0.2]  # nearest to the first lane
    _, _, s_global = closest_point(u_path, q)
    assert s_global == pytest.approx(1.0)
    p, k, s = closest_point(u_path, q, s_range=(5.0, 9.0))  # a tracker already on the second lane
    np.testing.assert_allclose(p, [1.0, 1.0])
    assert k == 2 and s == pytest.approx(8.0)
    with pytest.raises(ValueError, match="s_range"):
        closest_point(u_path, q, s_range=(3.0, 1.0))


def test_local_segment_shape_spacing_and_behind():
    path = resample(L_PATH, 0.1)
    seg = local_segment(path, [1.0, 0.3], n_points=20, spacing=0.1)
    assert seg.shape == (20, 2)
    np.testing.assert_allclose(seg[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(seg, axis=0), axis=1), 0.1, atol=1e-12)
    behind = local_segment(path, [1.0, 0.3], n_points=20, spacing=0.1, behind=0.5)
    np.testing.assert_allclose(behind[0], [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        behind[5], [1.0, 0.0], atol=1e-12
    )  # index behind/spacing = closest point
    # Across the corner the points follow the path, not a straight line.
    around = local_segment(path, [2.8, 0.0], n_points=6, spacing=0.1)
    np.testing.assert_allclose(around[-1], [3.0, 0.3], atol=1e-12)


def test_local_segment_pads_at_both_ends():
    path = resample(L_PATH, 0.1)
    seg = local_segment(path, [3.0, 3.8], n_points=10, spacing=0.1)
    assert seg.shape == (10, 2)
    np.testing.assert_allclose(seg[:3], [[3.0, 3.8], [3.0, 3.9], [3.0, 4.0]], atol=1e-12)
    np.testing.assert_allclose(seg[3:], np.tile([3.0, 4.0], (7, 1)))
    start = local_segment(path, [0.1, 0.0], n_points=5, spacing=0.1, behind=0.3)
    np.testing.assert_allclose(start[:3], np.zeros((3, 2)), atol=1e-12)
    np.testing.assert_allclose(start[3], [0.1, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="n_points"):
        local_segment(path, [0.0, 0.0], n_points=0, spacing=0.1)
    with pytest.raises(ValueError, match="behind"):
        local_segment(path, [0.0, 0.0], n_points=3, spacing=0.1, behind=-1.0)


def test_local_segments_batch_matches_single():
    path = resample(L_PATH, 0.1)
    q = np.array([[0.5, 0.1], [2.9, 1.0], [3.2, 3.9]])
    batch = local_segments(path, q, n_points=12, spacing=0.2, behind=0.4)
    assert batch.shape == (3, 12, 2)
    for i in range(3):
        np.testing.assert_allclose(batch[i], local_segment(path, q[i], 12, 0.2, behind=0.4))


def test_polyline_object_matches_functions():
    path = resample(L_PATH, 0.1)
    poly = Polyline(np.vstack((path[:3], path[2:])))  # a repeated point is dropped
    assert len(poly) == len(path) and poly.length == pytest.approx(7.0)
    np.testing.assert_allclose(poly.s, cumulative_arc_length(path))
    q = np.array([[1.0, 0.3], [3.3, 2.2]])
    for got, want in zip(poly.closest_points(q), closest_points(path, q), strict=True):
        np.testing.assert_allclose(got, want)
    np.testing.assert_allclose(
        local_segments(poly, q, 8, 0.2, behind=0.2), local_segments(path, q, 8, 0.2, behind=0.2)
    )
    assert Polyline.of(poly) is poly
    with pytest.raises(ValueError):
        poly.points[0, 0] = 1.0  # read-only
    single = Polyline([[1.0, 2.0]])
    np.testing.assert_allclose(single.point_at([0.0, 5.0]), [[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_allclose(
        local_segment(single, [0.0, 0.0], 3, 0.1), np.tile([1.0, 2.0], (3, 1))
    )
    with pytest.raises(ValueError, match="heading is undefined"):
        single.heading_at(0.0)


def test_local_segment_is_fast():
    path = Polyline(
        resample(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0], [0.0, 6.0]]), 0.1)
    )
    t0 = time.perf_counter()
    for k in range(500):
        local_segment(path, [2.0 + 0.001 * k, 0.2], n_points=30, spacing=0.1, behind=0.5)
    per_call = (time.perf_counter() - t0) / 500
    assert per_call < 2e-3  # a 20 Hz loop spends a tiny fraction of its 50 ms here


@pytest.mark.parametrize("radius", [0.5, 2.0])
def test_curvature_of_circle(radius):
    phi = np.linspace(0, 1.5 * np.pi, 200)
    ccw = radius * np.stack((np.cos(phi), np.sin(phi)), axis=1)
    np.testing.assert_allclose(curvature(ccw), 1.0 / radius, rtol=1e-9)
    np.testing.assert_allclose(curvature(ccw[::-1]), -1.0 / radius, rtol=1e-9)
    np.testing.assert_allclose(
        curvature(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])), 0.0
    )
    assert curvature(np.array([[0.0, 0.0], [1.0, 0.0]])).tolist() == [0.0, 0.0]


def test_fillet_rounds_corners_with_the_radius():
    wp = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]])
    r = 0.8
    path = fillet(wp, r, spacing=0.05)
    assert arc_length(path) == pytest.approx(9.0 - 2 * (2 - math.pi / 2) * r, rel=2e-3)
    kappa = curvature(path)
    # Mid-arc of the first corner (centre (2.2, 0.8)) has curvature 1/r; the straight parts none.
    mid = np.argmin(
        np.linalg.norm(path - (np.array([2.2, 0.8]) + r * np.array([1, -1]) / math.sqrt(2)), axis=1)
    )
    assert kappa[mid] == pytest.approx(1 / r, rel=0.02)
    assert abs(kappa[np.argmin(np.linalg.norm(path - [1.0, 0.0], axis=1))]) < 1e-6
    # The path stays on the inside of the polygon corner at distance r (1 - 1/sqrt 2) * ... from it.
    corner_gap = np.linalg.norm(path - [3.0, 0.0], axis=1).min()
    assert corner_gap == pytest.approx(r * (math.sqrt(2) - 1), rel=0.01)


def test_fillet_shrinks_radius_on_short_segments():
    wp = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.6], [2.0, 0.6]])
    path = fillet(wp, 2.0, spacing=0.02)
    # Both corners share the 0.6 m segment, so each arc uses 0.3 m of it: radius 0.3 m.
    assert np.abs(curvature(path)).max() == pytest.approx(1 / 0.3, rel=0.05)
    np.testing.assert_allclose(path[[0, -1]], wp[[0, -1]])
    with pytest.raises(ValueError, match="reverses"):
        fillet(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]), 0.2)


def test_segments_min_distance_against_dense_sampling():
    rng = np.random.default_rng(1)
    a = rng.uniform(-2, 2, size=(25, 2, 2))
    b = rng.uniform(-2, 2, size=(25, 2, 2))
    got = segments_min_distance(a, b)
    t = np.linspace(0, 1, 400)
    for i in range(25):
        pa = a[i, 0] + t[:, None] * (a[i, 1] - a[i, 0])
        _, d, _ = closest_points_on_segments(pa, b)
        dense = d.min(axis=0)
        assert np.all(got[i] <= dense + 1e-9)
        assert np.all(got[i] >= dense - 0.02)
    crossing = segments_min_distance(np.array([[[0, 0], [1, 1]]]), np.array([[[0, 1], [1, 0]]]))
    assert crossing[0, 0] == 0.0
    parallel = segments_min_distance(
        np.array([[[0, 0], [1, 0]]]), np.array([[[0.5, 0.3], [2, 0.3]]])
    )
    assert parallel[0, 0] == pytest.approx(0.3)


def test_closest_points_on_segments_zero_length_segment():
    closest, dist, _t = closest_points_on_segments(
        np.array([[1.0, 1.0]]), np.array([[[0.0, 0.0], [0.0, 0.0]]])
    )
    np.testing.assert_allclose(closest[0, 0], [0.0, 0.0])
    assert dist[0, 0] == pytest.approx(math.sqrt(2))
