r"""Planar segment geometry: closest point pairs between segments, and between a convex polygon and
segments.

Robot-agnostic. Points are ``(..., 2)`` arrays in metres, segments ``(N, 2, 2)`` arrays
``[[x0, y0], [x1, y1]]`` (a zero-length segment acts as a point). Point-to-segment closest points
are `proact.geometry.polyline.closest_points_on_segments`.

Convex polygon :math:`P` against segment :math:`S`: the two closed convex sets are disjoint iff a
separating axis exists, and in the plane the edge normals of both suffice (separating axis
theorem). When disjoint, :math:`d(P, S) = \min_{p \in P, s \in S} \lVert p - s \rVert` is attained
at a vertex of one of them, so it is the least of the distances from each segment end point to
each polygon edge and from each polygon vertex to the segment; when they overlap it is 0.

`PolygonSegmentProximity` answers that query for a moving polygon against fixed segments in
about 20 µs (the whole-body controller asks every 2 ms). numpy's cost at this size is
per call, not per element, so it works with complex numbers :math:`x + iy`: one complex product
:math:`\bar e\, w = (e \cdot w) + i\,(e \times w)` gives the projection onto an edge and the side of
it at once, and everything that depends only on the walls and the polygon is tiled once.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.geometry.polyline import _as_segments, closest_points_on_segments

__all__ = [
    "ConvexPolygon",
    "PolygonSegmentProximity",
    "convex_polygon_segment_closest_points",
    "polygon_segments_distance",
    "segment_segment_closest_points",
    "transform_points_2d",
]

# Relative tolerance (of the longest squared edge) below which a turn between consecutive edges
# counts as straight when checking convexity: collinear vertices are allowed, reflex ones are not.
_CONVEXITY_RTOL = 1e-12


def transform_points_2d(points: ArrayLike, pose: ArrayLike) -> NDArray[np.float64]:
    r"""Points ``(..., 2)`` given in a frame at planar ``pose = (x, y, yaw)`` (m, m, rad), expressed
    in the parent frame.

    :math:`p_{parent} = R(\psi)\, p_{frame} + t`.
    """
    p = np.asarray(points, dtype=float)
    x, y, yaw = np.asarray(pose, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    # row-vector form p R^T with R = [[c, -s], [s, c]]
    return p @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _cross(a: NDArray, b: NDArray) -> NDArray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _as_complex(points: NDArray[np.float64]) -> NDArray[np.complex128]:
    return points[..., 0] + 1j * points[..., 1]


def _as_real(z: NDArray[np.complex128]) -> NDArray[np.float64]:
    """``(N,)`` complex → ``(N, 2)`` real, without copying."""
    return np.ascontiguousarray(z).view(np.float64).reshape(-1, 2)


def segment_segment_closest_points(
    a: ArrayLike, b: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closest point pair between every segment of `a` ``(n, 2, 2)`` and every segment of `b` ``(m,
    2, 2)``.

    Returns ``on_a (n, m, 2)``, ``on_b (n, m, 2)`` and ``distance (n, m)`` (m). Crossing segments
    give distance 0 with both points at the crossing; otherwise the pair is the best of the four
    end-point-to-segment candidates (the minimum of two disjoint segments is attained at an end
    point of one of them). The distances agree with
    `proact.geometry.polyline.segments_min_distance`.
    """
    sa, sb = _as_segments(a, "a"), _as_segments(b, "b")
    n, m = sa.shape[0], sb.shape[0]
    if n == 0 or m == 0:
        return np.zeros((n, m, 2)), np.zeros((n, m, 2)), np.zeros((n, m))
    c_a0, d_a0, _ = closest_points_on_segments(sa[:, 0], sb)  # (n, m, 2), points on b
    c_a1, d_a1, _ = closest_points_on_segments(sa[:, 1], sb)
    c_b0, d_b0, _ = closest_points_on_segments(sb[:, 0], sa)  # (m, n, 2), points on a
    c_b1, d_b1, _ = closest_points_on_segments(sb[:, 1], sa)
    dist = np.stack((d_a0, d_a1, d_b0.T, d_b1.T))  # (4, n, m)
    end_a = np.broadcast_to(sa[:, None, :, :], (n, m, 2, 2))
    end_b = np.broadcast_to(sb[None, :, :, :], (n, m, 2, 2))
    on_a_cand = np.stack(
        (end_a[:, :, 0], end_a[:, :, 1], c_b0.transpose(1, 0, 2), c_b1.transpose(1, 0, 2))
    )
    on_b_cand = np.stack((c_a0, c_a1, end_b[:, :, 0], end_b[:, :, 1]))
    k = np.argmin(dist, axis=0)[None, :, :]
    distance = np.take_along_axis(dist, k, axis=0)[0]
    on_a = np.take_along_axis(on_a_cand, k[..., None], axis=0)[0]
    on_b = np.take_along_axis(on_b_cand, k[..., None], axis=0)[0]

    a0, da = sa[:, None, 0], (sa[:, 1] - sa[:, 0])[:, None]
    b0, db = sb[None, :, 0], (sb[:, 1] - sb[:, 0])[None]
    o1, o2 = _cross(da, b0 - a0), _cross(da, b0 + db - a0)
    o3, o4 = _cross(db, a0 - b0), _cross(db, a0 + da - b0)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    if np.any(crossing):
        # a0 + s da is on b's line where the side of b changes sign: s = o3 / (o3 - o4)
        s = o3[crossing] / (o3[crossing] - o4[crossing])
        point = (
            np.broadcast_to(a0, (n, m, 2))[crossing]
            + s[:, None] * np.broadcast_to(da, (n, m, 2))[crossing]
        )
        on_a[crossing] = point
        on_b[crossing] = point
        distance[crossing] = 0.0
    return on_a, on_b, distance


class ConvexPolygon:
    r"""A closed convex polygon, validated, stored counter-clockwise.

    `vertices` ``(M, 2)``, M >= 3, in either winding; consecutive vertices must differ and no turn
    may be reflex. Edge :math:`j` runs from :math:`V_j` to :math:`V_{j+1}` with outward unit normal
    :math:`\nu_j`; the polygon is :math:`\{p : \nu_j \cdot p \le o_j = \nu_j \cdot V_j\ \forall
    j\}`.
    """

    def __init__(self, vertices: ArrayLike, name: str = "polygon") -> None:
        v = np.array(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ValueError(
                f"{name}: expected an (M, 2) array of M >= 3 vertices, got shape {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name}: vertices contain non-finite values: {v.tolist()}")
        edges = np.roll(v, -1, axis=0) - v
        edge_len2 = np.einsum("ij,ij->i", edges, edges)
        if np.any(edge_len2 == 0.0):
            raise ValueError(f"{name}: consecutive vertices coincide: {v.tolist()}")
        area2 = float(np.sum(_cross(v, np.roll(v, -1, axis=0))))  # twice the signed area
        scale2 = float(np.max(edge_len2))
        if abs(area2) <= _CONVEXITY_RTOL * scale2:
            raise ValueError(f"{name}: the polygon has zero area: {v.tolist()}")
        if area2 < 0:  # clockwise: reverse to counter-clockwise
            v = v[::-1].copy()
            edges = np.roll(v, -1, axis=0) - v
            area2 = -area2
        turns = _cross(edges, np.roll(edges, -1, axis=0))
        if np.any(turns < -_CONVEXITY_RTOL * scale2):
            raise ValueError(f"{name}: the polygon is not convex (or not simple): {v.tolist()}")
        nxt = np.roll(v, -1, axis=0)
        self.vertices: NDArray[np.float64] = v
        self.edges: NDArray[np.float64] = edges
        # outward normal of a counter-clockwise edge (dx, dy) is (dy, -dx)
        self.normals: NDArray[np.float64] = np.stack(
            (edges[:, 1], -edges[:, 0]), axis=1
        ) / np.linalg.norm(edges, axis=1, keepdims=True)
        self.offsets: NDArray[np.float64] = np.einsum("ij,ij->i", self.normals, v)
        self._min_along_normals = (v @ self.normals.T).min(axis=0)  # min_k ν_j·V_k
        self._negated_normals = -self.normals
        self._min_along_normals_list: list[float] = self._min_along_normals.tolist()
        self._offsets_list: list[float] = self.offsets.tolist()
        self.centroid: NDArray[np.float64] = ((v + nxt) * _cross(v, nxt)[:, None]).sum(axis=0) / (
            3.0 * area2
        )
        for arr in (
            self.vertices,
            self.edges,
            self.normals,
            self.offsets,
            self.centroid,
            self._negated_normals,
        ):
            arr.setflags(write=False)

    def first_points_inside(self, start: ArrayLike, end: ArrayLike) -> NDArray[np.float64]:
        r"""For segments ``start → end`` (``(K, 2)`` each) that overlap the polygon: the first point
        inside.

        Cyrus–Beck clipping: the least :math:`t \in [0, 1]` with
        :math:`\nu_j \cdot (s + t d) \le o_j` for every edge; a segment that misses the polygon
        gets the point where its clipped interval would begin.
        """
        s, e = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        d = e - s
        slack = (
            self.offsets - s @ self.normals.T
        )  # >= 0 where the start is inside edge j's half-plane
        rate = d @ self.normals.T
        entering = rate < 0  # moving inward across edge j's line: t >= slack / rate
        t_enter = np.divide(slack, rate, out=np.zeros_like(slack), where=entering)
        t = np.clip(t_enter.max(axis=1, initial=0.0), 0.0, 1.0)
        return s + t[:, None] * d

    def escape_directions(self, start: ArrayLike, end: ArrayLike) -> NDArray[np.float64]:
        r"""Unit directions ``(K, 2)`` in which the polygon separates fastest from segments ``start
        → end`` (``(K, 2)`` each).

        The minimum translation direction of the separating axis theorem: over the axes
        :math:`a \in \{\pm\nu_j\} \cup \{\pm m\}` (`m` the segment's unit normal), the polygon must
        move :math:`\max_S a - \min_P a` along :math:`+a` (or :math:`\max_P a - \min_S a` along
        :math:`-a`) to clear the segment; the least such move wins (the first on a tie, in the
        order +ν_0..+ν_{M-1}, -ν_0..-ν_{M-1}, +m, -m). Meant for overlapping or touching pairs,
        where the closest points coincide and give no direction; for a disjoint pair it is the axis
        of widest separation.
        """
        s, e = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        nu = self.normals
        # the projections come from numpy (its matmul may fuse multiply-adds, so the plain-Python
        # products would differ in the last bit); the bookkeeping over K rows is plain Python
        s_nu, e_nu = s @ nu.T, e @ nu.T  # (K, M)
        d = e - s
        length = np.hypot(d[:, 0], d[:, 1]).tolist()
        # the segment's unit normal (dy, -dx)/|d| (zero for a point)
        m = np.array(
            [
                (dy / ln, -dx / ln) if ln > 0 else (0.0, 0.0)
                for (dx, dy), ln in zip(d.tolist(), length, strict=True)
            ]
        )
        m = m.reshape(-1, 2)
        v_m = m @ self.vertices.T  # (K, M): the polygon along the segment normal
        s_m = np.einsum("ij,ij->i", m, s)  # both end points project to the same value
        rows = zip(s_nu.tolist(), e_nu.tolist(), v_m.tolist(), s_m.tolist(), length, strict=True)
        lows, highs = self._min_along_normals_list, self._offsets_list
        n_edges = nu.shape[0]
        out = np.empty_like(m)
        for row, (sn, en, vm, sm, ln) in enumerate(rows):
            # along an edge normal the polygon spans [min_k ν·V_k, o_j]: +ν pushes, then -ν pushes
            push = [max(a, b) - lo for a, b, lo in zip(sn, en, lows, strict=True)]
            push += [hi - min(a, b) for a, b, hi in zip(sn, en, highs, strict=True)]
            push += (
                [sm - min(vm), max(vm) - sm] if ln != 0.0 else [math.inf, math.inf]
            )  # a point has no normal
            if math.isnan(sum(push)):  # only for non-finite input: numpy's NaN rules decide
                return self._escape_directions_numpy(s, e)
            axis = push.index(min(push))
            if axis < n_edges:
                out[row] = nu[axis]
            elif axis < 2 * n_edges:
                out[row] = self._negated_normals[axis - n_edges]
            else:
                out[row] = m[row] if axis == 2 * n_edges else -m[row]
        return out

    def _escape_directions_numpy(
        self, s: NDArray[np.float64], e: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """`escape_directions` in whole-array numpy (the reference; NaN-propagating)."""
        nu = self.normals
        s_nu, e_nu = s @ nu.T, e @ nu.T  # (K, M)
        push_nu = np.concatenate(
            (
                np.maximum(s_nu, e_nu) - self._min_along_normals,
                self.offsets - np.minimum(s_nu, e_nu),
            ),
            axis=1,
        )  # (K, 2M): +ν, -ν
        d = e - s
        length = np.hypot(d[:, 0], d[:, 1])
        m = np.divide(
            np.stack((d[:, 1], -d[:, 0]), axis=1),
            length[:, None],
            out=np.zeros_like(d),
            where=length[:, None] > 0,
        )
        v_m = m @ self.vertices.T  # (K, M): the polygon along the segment normal
        s_m = np.einsum("ij,ij->i", m, s)  # both end points project to the same value
        push_m = np.stack((s_m - v_m.min(axis=1), v_m.max(axis=1) - s_m), axis=1)  # +m, -m
        push_m[length == 0] = np.inf  # a point has no normal
        best = np.argmin(np.concatenate((push_nu, push_m), axis=1), axis=1)
        k = s.shape[0]
        axes = np.concatenate(
            (
                np.broadcast_to(nu, (k, *nu.shape)),
                np.broadcast_to(-nu, (k, *nu.shape)),
                m[:, None],
                -m[:, None],
            ),
            axis=1,
        )  # (K, 2M+2), in the order of the pushes
        return axes[np.arange(k), best]


class PolygonSegmentProximity:
    r"""Closest point pairs between a convex polygon at a planar pose and fixed segments.

    `polygon` ``(M, 2)`` (or a `ConvexPolygon`) is given in its own frame; `segments`
    ``(N, 2, 2)`` in the parent frame. Everything that does not depend on the pose is precomputed
    here, so a query costs a fixed couple of dozen numpy calls for any N (see the module
    docstring). Queries allocate their outputs; an instance can be shared between threads.

    Layout: every segment has :math:`3M` candidate pairs, in columns
    ``[start vs edge 0..M-1 | end vs edge 0..M-1 | vertex 0..M-1 vs the segment]``, each written as
    "polygon point minus segment point" :math:`w - t\,\delta` with :math:`t \in [0, 1]`: for the
    first two blocks :math:`w = V_j - s` (a segment end point :math:`s` against edge :math:`j`,
    :math:`\delta = -e_j`), for the last :math:`w = V_k - a` (:math:`a` the segment's start,
    :math:`\delta` its direction). So all :math:`3M` candidates of all segments come out of the
    same handful of whole-array operations.
    """

    def __init__(self, polygon: ArrayLike | ConvexPolygon, segments: ArrayLike) -> None:
        self.polygon = polygon if isinstance(polygon, ConvexPolygon) else ConvexPolygon(polygon)
        seg = np.array(_as_segments(segments), dtype=float)
        seg.setflags(write=False)
        self.segments: NDArray[np.float64] = seg
        n, m = seg.shape[0], self.polygon.vertices.shape[0]
        start, end = _as_complex(seg[:, 0]), _as_complex(seg[:, 1])
        d = end - start
        len2 = (d * d.conj()).real
        inv_len2 = np.divide(
            1.0, len2, out=np.zeros_like(len2), where=len2 > 0
        )  # zero-length: t = 0
        v = _as_complex(self.polygon.vertices)
        e = _as_complex(self.polygon.edges)
        e_dual = e.conj() / (e * e.conj()).real  # conj(e)/|e|²: conj(e) w/|e|² = (e·w + i e×w)/|e|²

        def tile(x: NDArray) -> NDArray:
            return np.ascontiguousarray(np.broadcast_to(x, (n, m)))

        # per segment (rows), in the column layout of the class docstring; world-frame where the
        # value moves with the polygon's pose, polygon-frame where it is fixed to the polygon
        self._m = m
        self._points_world = np.concatenate(
            (tile(start[:, None]), tile(end[:, None]), tile(start[:, None])), axis=1
        )
        self._dir_world = np.concatenate((tile(-e), tile(-e), tile(d[:, None])), axis=1)
        self._dual_world = np.concatenate(
            (tile(-e_dual), tile(-e_dual), tile((d.conj() * inv_len2)[:, None])), axis=1
        )
        # segment parameter of each candidate's segment point (the last block is filled per query)
        self._t_template = np.concatenate(
            (np.zeros((n, m)), np.ones((n, m)), np.zeros((n, m))), axis=1
        )
        # per column: the polygon point, and the rotation factor of δ (1: fixed to the polygon)
        self._poly_points = np.concatenate((v, v, v))
        self._rot_template = np.ones(3 * m, dtype=complex)  # the last block is filled per query
        self._rot_template.setflags(write=False)
        self._set_rows(n)

    def _set_rows(self, n: int) -> None:
        self._n = n
        self._flat_offsets = np.arange(n) * (
            3 * self._m
        )  # row starts in the flattened (N, 3M) arrays

    def _subset(self, rows: NDArray[np.intp]) -> PolygonSegmentProximity:
        """The same query restricted to ``segments[rows]`` (rows in increasing order), without
        redoing the setup."""
        sub = object.__new__(PolygonSegmentProximity)
        sub.polygon = self.polygon
        sub.segments = self.segments[rows]
        sub.segments.setflags(write=False)
        sub._m = self._m
        for name in ("_points_world", "_dir_world", "_dual_world", "_t_template"):
            setattr(sub, name, getattr(self, name)[rows])
        sub._poly_points, sub._rot_template = self._poly_points, self._rot_template
        sub._set_rows(len(rows))
        return sub

    def _candidates(self, x: float, y: float, yaw: float) -> tuple[NDArray, ...]:
        r"""All :math:`3M` candidate pairs of every segment (class docstring) with the polygon at
        (x, y, yaw): ``ends`` (N, 3M) complex, each candidate's segment point (its start or end)
        in the polygon frame; ``z`` (N, 3M) complex, Re the candidate's projection parameter and
        Im its side (times a positive factor); ``t`` (N, 3M), the parameter clipped to [0, 1];
        ``direction`` (N, 3M) complex, δ in the polygon frame; ``g_all`` (N, 3M) complex, polygon
        point minus segment point; ``abs_all`` (N, 3M), their lengths (numpy's). Every per-tick
        number of the walls' rows comes from these operations (`_solve`, and
        `proact.control.obstacles.WallObstacles`, which selects from them in plain Python)."""
        rot_inv = complex(math.cos(yaw), -math.sin(yaw))
        ends = self._points_world - complex(x, y)
        ends *= rot_inv  # segment points in the polygon frame
        w = self._poly_points - ends
        # the segment direction turns into the polygon frame, the edges do not
        rot = self._rot_template.copy()  # (a copy: queries may run in parallel)
        rot[2 * self._m :] = rot_inv
        z = w * (self._dual_world * rot.conj())  # Re: projection parameter, Im: side (times |δ|⁻²)
        t = np.maximum(z.real, 0.0)
        np.minimum(t, 1.0, out=t)
        direction = self._dir_world * rot
        g_all = w - t * direction
        return ends, z, t, direction, g_all, np.abs(g_all)

    def _solve(
        self, x: float, y: float, yaw: float, with_points: bool, with_pairs: bool = False
    ) -> tuple[NDArray, ...]:
        """The closest candidate of every segment: ``g`` (N,) complex polygon point minus segment
        point (polygon frame; meaningless where `overlap`), ``distance`` (N,) = |g| (not yet zeroed
        where they overlap), ``overlap`` (N,) and, with `with_points`, ``on_polygon (N, 2)`` and
        ``on_segment (N, 2)``; with `with_pairs` then also `_solve_pairs`' ``g_vertex``, ``g_end``
        and ``p_end``, from the same candidates."""
        m = self._m
        ends, z, t, direction, g_all, abs_all = self._candidates(x, y, yaw)
        flat = abs_all.argmin(axis=1) + self._flat_offsets
        g = g_all.take(flat)
        distance = abs_all.take(flat)

        # separating axes: an edge with both end points strictly outside it, or all vertices
        # strictly on one side of the segment's line (Im z is the side, times a positive factor)
        side = z.imag
        separated = (np.maximum(side[:, :m], side[:, m : 2 * m]) < 0.0).any(axis=1)
        side_b = side[:, 2 * m :]
        separated |= (side_b * side_b[:, :1]).min(axis=1) > 0.0
        overlap = ~separated
        pairs = self._pairs(ends, g_all, abs_all) if with_pairs else ()
        if not with_points:
            return (g, distance, overlap, *pairs)
        t_seg = self._t_template.copy()
        t_seg[:, 2 * m :] = t[:, 2 * m :]
        d = direction[:, 2 * m]
        on_segment = _as_real(ends[:, 0] + t_seg.take(flat) * d)
        on_polygon = on_segment + _as_real(g)
        if overlap.any():
            s_xy = _as_real(ends[overlap, 0])
            point = self.polygon.first_points_inside(s_xy, s_xy + _as_real(d[overlap]))
            on_polygon[overlap] = point
            on_segment[overlap] = point
        return (g, distance, overlap, on_polygon, on_segment, *pairs)

    def _on_polygon(
        self, candidates: tuple[NDArray, ...], g: NDArray, overlap: NDArray, rows: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """`_solve`'s ``on_polygon`` for the segments `rows` only (all the overlapping ones among
        them), from `candidates` = ``(ends, t, flat, direction)``: `_candidates`' ``ends``, ``t``
        and ``direction`` and the flat index of each segment's closest candidate, the operations of
        `_solve`, so the same numbers."""
        ends, t, flat, direction = candidates
        m = self._m
        d = direction[:, 2 * m]
        inside = np.flatnonzero(overlap)
        if (
            inside.shape[0] == rows.shape[0]
        ):  # all of `rows` overlap: only the first points inside are kept
            s_xy = _as_real(ends[overlap, 0])
            return self.polygon.first_points_inside(s_xy, s_xy + _as_real(d[overlap]))
        t_seg = self._t_template.copy()
        t_seg[:, 2 * m :] = t[:, 2 * m :]
        flat_rows = flat.take(rows)
        on_polygon = _as_real(ends[rows, 0] + t_seg.take(flat_rows) * d[rows]) + _as_real(g[rows])
        if inside.shape[
            0
        ]:  # the first points inside, of all the overlapping segments at once (as `_solve`)
            s_xy = _as_real(ends[overlap, 0])
            point = self.polygon.first_points_inside(s_xy, s_xy + _as_real(d[overlap]))
            on_polygon[np.searchsorted(rows, inside)] = point
        return on_polygon

    def _pairs(
        self, ends: NDArray, g_all: NDArray, abs_all: NDArray
    ) -> tuple[NDArray, NDArray, NDArray]:
        """`_solve_pairs`' ``(g_vertex, g_end, p_end)`` from `_solve`'s candidates."""
        m = self._m
        rows = np.arange(g_all.shape[0])
        best_start = abs_all[:, :m].argmin(axis=1)
        best_end = abs_all[:, m : 2 * m].argmin(axis=1) + m
        g_end = np.stack((g_all[rows, best_start], g_all[rows, best_end]), axis=1)
        p_end = np.stack((ends[:, 0], ends[:, m]), axis=1) + g_end
        return g_all[:, 2 * m :], g_end, p_end

    def _solve_pairs(self, x: float, y: float, yaw: float) -> tuple[NDArray, ...]:
        """Every candidate pair that can be a segment's closest pair, for rows that must hold for
        any rotation: ``g_vertex`` (N, M) complex, each polygon vertex minus its closest point on
        the segment (polygon frame), ``g_end`` (N, 2) complex, each segment end's closest polygon
        point minus that end, ``p_end`` (N, 2) complex, those polygon points (polygon frame), and
        ``overlap`` (N,). The distance of a segment to the polygon is the least |g| of its row
        (when they do not overlap), so bounding every pair's approach bounds the distance's.
        (`_solve` with `with_pairs` gives them too, from the same candidates.)"""
        _, _, overlap, g_vertex, g_end, p_end = self._solve(x, y, yaw, False, True)
        return g_vertex, g_end, p_end, overlap

    def query(
        self, pose: ArrayLike = (0.0, 0.0, 0.0)
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Closest points with the polygon at `pose` = (x, y, yaw) (m, m, rad) in the segments'
        frame.

        Returns, in the **polygon's** frame, ``on_polygon (N, 2)``, ``on_segment (N, 2)``,
        ``distance (N,)`` (m) and ``overlap (N,)``: True where the segment touches or enters the
        polygon; there the distance is 0 and both points are the first point of the segment inside
        the polygon. `pose` is not validated (hot path): pass three finite numbers.
        """
        if self._n == 0:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool)
        x, y, yaw = (float(c) for c in np.asarray(pose, dtype=float).reshape(3))
        _, distance, overlap, on_polygon, on_segment = self._solve(x, y, yaw, with_points=True)
        distance[overlap] = 0.0
        return on_polygon, on_segment, distance, overlap

    def separation(
        self, pose: ArrayLike = (0.0, 0.0, 0.0)
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """`query` without the points: ``separation (N, 2)`` = on_polygon - on_segment (polygon
        frame), ``distance (N,)``, ``overlap (N,)``.

        The separation is zero where the segment overlaps the polygon. Cheaper than `query`.
        """
        if self._n == 0:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=bool)
        x, y, yaw = (float(c) for c in np.asarray(pose, dtype=float).reshape(3))
        g, distance, overlap = self._solve(x, y, yaw, with_points=False)
        g[overlap] = 0.0
        distance[overlap] = 0.0
        return _as_real(g), distance, overlap


def convex_polygon_segment_closest_points(
    polygon: ArrayLike, segments: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closest point pair between a convex `polygon` ``(M, 2)`` and each of `segments` ``(N, 2,
    2)``, one frame.

    Returns ``on_polygon (N, 2)``, ``on_segment (N, 2)``, ``distance (N,)`` (m); distance 0 where
    a segment touches or enters the polygon (both points then at the segment's first point inside).
    """
    on_polygon, on_segment, distance, _ = PolygonSegmentProximity(polygon, segments).query()
    return on_polygon, on_segment, distance


def polygon_segments_distance(polygon: ArrayLike, segments: ArrayLike) -> NDArray[np.float64]:
    """Distance (m) from a convex `polygon` ``(M, 2)`` to each of `segments` ``(N, 2, 2)``:
    ``(N,)``, 0 where they overlap."""
    return convex_polygon_segment_closest_points(polygon, segments)[2]
