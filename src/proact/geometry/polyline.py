r"""2-D polylines and line segments, vectorised with numpy.

A polyline is an ``(N, 2)`` float array of points (metres) joined by straight segments; its arc
length at point ``k`` is :math:`s_k = \sum_{j<k} \lVert p_{j+1} - p_j \rVert`. Wall segments are
``(W, 2, 2)`` arrays ``[[x0, y0], [x1, y1]]``. Everything here runs in the 20 Hz loops (the model's
local reference path :math:`\mathcal{P}^{xy}_t`) and over whole datasets, so functions take batches
of query points and avoid Python loops over points.

Closest point on a segment :math:`a b` to :math:`p`: :math:`t^* = \mathrm{clip}\big(
\frac{(p-a)\cdot(b-a)}{\lVert b-a\rVert^2}, 0, 1\big)`, :math:`c = a + t^*(b-a)`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Polyline",
    "arc_length",
    "closest_point",
    "closest_points",
    "closest_points_on_segments",
    "cumulative_arc_length",
    "curvature",
    "fillet",
    "heading_at",
    "local_segment",
    "local_segments",
    "point_at",
    "polyline_segments",
    "remove_duplicates",
    "resample",
    "segments_min_distance",
]

# Points closer than this (m) are the same point: consecutive duplicates are dropped before
# arc-length interpolation, which needs strictly increasing arc lengths.
DUPLICATE_TOL = 1e-9
# Largest (query points x segments) block held in memory at once by the batched closest-point
# search.
_BLOCK_ELEMENTS = 2_000_000


def _as_points(points: ArrayLike, name: str = "points", min_points: int = 1) -> NDArray[np.float64]:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name}: expected an (N, 2) array of points, got shape {arr.shape}")
    if arr.shape[0] < min_points:
        raise ValueError(f"{name}: expected at least {min_points} points, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains non-finite values")
    return arr


def _as_segments(segments: ArrayLike, name: str = "segments") -> NDArray[np.float64]:
    arr = np.asarray(segments, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2, 2))
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise ValueError(f"{name}: expected a (W, 2, 2) array of segments, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains non-finite values")
    return arr


def remove_duplicates(points: ArrayLike, tol: float = DUPLICATE_TOL) -> NDArray[np.float64]:
    """Drop points closer than `tol` (m) to their predecessor; the first point is always kept."""
    pts = _as_points(points)
    if pts.shape[0] < 2:
        return pts.copy()
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate(([True], step > tol))
    return pts[keep]


def polyline_segments(points: ArrayLike) -> NDArray[np.float64]:
    """The ``(N-1, 2, 2)`` segments joining consecutive points."""
    pts = _as_points(points)
    return np.stack((pts[:-1], pts[1:]), axis=1)


def cumulative_arc_length(points: ArrayLike) -> NDArray[np.float64]:
    """Arc length :math:`s_k` (m) at every point, ``s[0] = 0``; shape ``(N,)``."""
    pts = _as_points(points)
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    return np.concatenate(([0.0], np.cumsum(step)))


def arc_length(points: ArrayLike) -> float:
    """Total length (m) of the polyline."""
    pts = _as_points(points)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


class Polyline:
    """A validated polyline with its arc lengths and segments cached, for repeated queries.

    The module functions (`point_at`, `closest_points`, `local_segment`, ...) accept either an
    ``(N, 2)`` array or a `Polyline`; a loop that queries one path many times (the 20 Hz predictor,
    dataset windowing) builds the `Polyline` once. Consecutive repeated points are dropped.

    Attributes:
        points: ``(N, 2)`` points (read-only), N >= 1.
        s: ``(N,)`` arc length at each point (m), ``s[0] = 0``.
        length: total length (m).
    """

    __slots__ = ("_a", "_ab", "_heading", "_inv_len2", "_seg_len", "length", "points", "s")

    def __init__(self, points: ArrayLike) -> None:
        pts = remove_duplicates(_as_points(points, "polyline"))
        pts.setflags(write=False)
        self.points = pts
        ab = pts[1:] - pts[:-1]
        seg_len = np.sqrt(ab[:, 0] ** 2 + ab[:, 1] ** 2)
        self._a = pts[:-1]
        self._ab = ab
        self._seg_len = seg_len
        self._inv_len2 = 1.0 / np.maximum(seg_len**2, DUPLICATE_TOL**2)
        self._heading = np.arctan2(ab[:, 1], ab[:, 0])
        self.s = np.concatenate(([0.0], np.cumsum(seg_len)))
        self.length = float(self.s[-1])

    @classmethod
    def of(cls, polyline: ArrayLike | Polyline) -> Polyline:
        return polyline if isinstance(polyline, Polyline) else cls(polyline)

    def __len__(self) -> int:
        return self.points.shape[0]

    def point_at(self, s: ArrayLike) -> NDArray[np.float64]:
        """Point(s) at arc length `s` (m), clamped to ``[0, L]``; shape ``s.shape + (2,)``."""
        s_arr = np.asarray(s, dtype=float)
        if self.points.shape[0] == 1:
            return np.broadcast_to(self.points[0], (*s_arr.shape, 2)).copy()
        out = np.empty((*s_arr.shape, 2))
        out[..., 0] = np.interp(s_arr, self.s, self.points[:, 0])
        out[..., 1] = np.interp(s_arr, self.s, self.points[:, 1])
        return out

    def heading_at(self, s: ArrayLike) -> NDArray[np.float64] | float:
        """Heading (rad, ``atan2(dy, dx)``) of the segment containing arc length `s`.

        At a vertex the following segment's heading is returned (the last segment's at ``s >= L``).
        """
        if self.points.shape[0] < 2:
            raise ValueError(
                "polyline: a single point (or all points coincide): the heading is undefined"
            )
        s_arr = np.asarray(s, dtype=float)
        # (integer indices: minimum and maximum are np.clip's values without its Python wrapper)
        idx = np.minimum(
            np.maximum(np.searchsorted(self.s, s_arr, side="right") - 1, 0),
            self._heading.shape[0] - 1,
        )
        out = self._heading[idx]
        return float(out) if out.ndim == 0 else out

    def closest_points(
        self, points: ArrayLike, s_range: tuple[float, float] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """See the module function `closest_points`."""
        q = _as_points(points, "points", min_points=0)
        k = q.shape[0]
        if self.points.shape[0] == 1:
            return np.repeat(self.points, k, axis=0), np.zeros(k, dtype=np.int64), np.zeros(k)
        n_seg = self._ab.shape[0]
        first, last = 0, n_seg - 1
        if s_range is not None:
            s_lo, s_hi = float(s_range[0]), float(s_range[1])
            if not s_lo <= s_hi:
                raise ValueError(f"s_range: expected s_min <= s_max, got {s_range!r}")
            s_lo, s_hi = max(s_lo, 0.0), min(s_hi, self.length)
            # (integer indices: Python's min and max, np.clip's values without its overhead)
            first = min(max(int(np.searchsorted(self.s, s_lo, side="right")) - 1, 0), last)
            last = min(max(int(np.searchsorted(self.s, s_hi, side="left")) - 1, first), last)
        a = self._a[first : last + 1]
        ab = self._ab[first : last + 1]
        inv = self._inv_len2[first : last + 1]
        out_s = np.empty(k)
        block = max(1, _BLOCK_ELEMENTS // ab.shape[0])
        for i0 in range(0, k, block):
            qb = q[i0 : i0 + block]
            apx = qb[:, 0:1] - a[:, 0]
            apy = qb[:, 1:2] - a[:, 1]
            t = np.clip((apx * ab[:, 0] + apy * ab[:, 1]) * inv, 0.0, 1.0)
            dx = apx - t * ab[:, 0]
            dy = apy - t * ab[:, 1]
            j = np.argmin(dx * dx + dy * dy, axis=1)
            seg = j + first
            out_s[i0 : i0 + block] = self.s[seg] + t[np.arange(j.shape[0]), j] * self._seg_len[seg]
        if s_range is not None:
            out_s = np.clip(out_s, s_lo, s_hi)
        out_idx = np.minimum(
            np.maximum(np.searchsorted(self.s, out_s, side="right") - 1, 0), n_seg - 1
        )
        return self.point_at(out_s), out_idx, out_s

    def local_segments(
        self,
        points: ArrayLike,
        n_points: int,
        spacing: float,
        behind: float = 0.0,
        s_range: tuple[float, float] | None = None,
    ) -> NDArray[np.float64]:
        """See the module function `local_segments`."""
        if int(n_points) != n_points or n_points < 1:
            raise ValueError(f"n_points: must be a positive integer, got {n_points!r}")
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(
                f"spacing: must be a positive finite number of metres, got {spacing!r}"
            )
        if not (np.isfinite(behind) and behind >= 0):
            raise ValueError(
                f"behind: must be a non-negative finite number of metres, got {behind!r}"
            )
        _, _, s0 = self.closest_points(points, s_range=s_range)
        s = (s0 - behind)[:, None] + spacing * np.arange(int(n_points))[None, :]
        return self.point_at(s)


def point_at(polyline: ArrayLike | Polyline, s: ArrayLike) -> NDArray[np.float64]:
    """Point(s) at arc length `s` (m); `s` is clamped to ``[0, L]``. Shape ``(2,)`` or ``s.shape +
    (2,)``."""
    return Polyline.of(polyline).point_at(s)


def heading_at(polyline: ArrayLike | Polyline, s: ArrayLike) -> NDArray[np.float64] | float:
    """Heading (rad, ``atan2(dy, dx)``) of the segment that contains arc length `s`.

    At a vertex the following segment's heading is returned (the last segment's at ``s >= L``).
    """
    return Polyline.of(polyline).heading_at(s)


def resample(points: ArrayLike, spacing: float) -> NDArray[np.float64]:
    """Points at fixed arc-length `spacing` (m): ``s = 0, h, 2h, ...`` and the end point.

    The first point is kept; the last input point is always the last output point, so the final
    step is in ``(0, h]`` (a trailing step shorter than 1e-6 m is merged into the end point).
    """
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing: must be a positive finite number of metres, got {spacing!r}")
    pts = remove_duplicates(_as_points(points))
    if pts.shape[0] == 1:
        return pts.copy()
    cum = cumulative_arc_length(pts)
    total = cum[-1]
    s = np.arange(0.0, total, spacing)
    if total - s[-1] < 1e-6:
        s = s[:-1]
    s = np.append(s, total)
    return np.stack((np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])), axis=-1)


def curvature(points: ArrayLike) -> NDArray[np.float64]:
    r"""Discrete signed curvature (1/m) at every point, positive for left (counter-clockwise) turns.

    Interior points use the Menger curvature of the triangle :math:`(p_{k-1}, p_k, p_{k+1})`:
    :math:`\kappa_k = 2\,(a \times b) / (\lVert a\rVert \lVert b\rVert \lVert a+b\rVert)` with
    :math:`a = p_k - p_{k-1}`, :math:`b = p_{k+1} - p_k` (exact on a circle through the three
    points). Each end point takes its neighbour's value; fewer than 3 points give zeros. Degenerate
    triangles (repeated points) give 0.
    """
    pts = _as_points(points)
    n = pts.shape[0]
    if n < 3:
        return np.zeros(n)
    a = pts[1:-1] - pts[:-2]
    b = pts[2:] - pts[1:-1]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    denom = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) * np.linalg.norm(a + b, axis=1)
    kappa = np.divide(2.0 * cross, denom, out=np.zeros_like(cross), where=denom > 1e-15)
    return np.concatenate(([kappa[0]], kappa, [kappa[-1]]))


def closest_points_on_segments(
    points: ArrayLike, segments: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closest point on every segment to every query point.

    Args:
        points: ``(K, 2)`` query points (m).
        segments: ``(W, 2, 2)`` segments (m); zero-length segments act as points.

    Returns:
        ``closest (K, W, 2)``, ``distance (K, W)`` (m) and the segment parameter ``t (K, W)`` in [0,
        1].
    """
    p = _as_points(points)
    seg = _as_segments(segments)
    a = seg[None, :, 0, :]
    ab = (seg[:, 1, :] - seg[:, 0, :])[None]
    len2 = np.einsum("...i,...i->...", ab, ab)
    ap = p[:, None, :] - a
    t = np.divide(
        np.einsum("...i,...i->...", ap, ab),
        len2,
        out=np.zeros((p.shape[0], seg.shape[0])),
        where=len2 > 0,
    )
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    dist = np.linalg.norm(p[:, None, :] - closest, axis=-1)
    return closest, dist, t


def closest_points(
    polyline: ArrayLike | Polyline,
    points: ArrayLike,
    s_range: tuple[float, float] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Closest point on the polyline to each query point.

    Args:
        polyline: ``(N, 2)`` (N >= 1) or a `Polyline`.
        points: ``(K, 2)`` query points.
        s_range: optional arc-length window ``(s_min, s_max)`` (m); only segments overlapping it are
            searched and the result is clamped into it. A tracker passes a window around its last
            progress so it cannot jump to a neighbouring lane of a winding path.

    Returns:
        ``closest (K, 2)``, ``segment_index (K,)`` (into the polyline's segments, after dropping
        repeated points) and ``s (K,)``, the arc length (m) at the closest point. Ties go to the
        lowest arc length.
    """
    return Polyline.of(polyline).closest_points(points, s_range=s_range)


def closest_point(
    polyline: ArrayLike | Polyline, p: ArrayLike, s_range: tuple[float, float] | None = None
) -> tuple[NDArray[np.float64], int, float]:
    """Closest point on the polyline to `p` (2,): ``(point (2,), segment_index, s)``; see
    `closest_points`."""
    q = np.asarray(p, dtype=float).reshape(1, -1)
    closest, idx, s = Polyline.of(polyline).closest_points(q, s_range=s_range)
    return closest[0], int(idx[0]), float(s[0])


def local_segments(
    polyline: ArrayLike | Polyline,
    points: ArrayLike,
    n_points: int,
    spacing: float,
    behind: float = 0.0,
    s_range: tuple[float, float] | None = None,
) -> NDArray[np.float64]:
    """Batched `local_segment`: ``(K, n_points, 2)`` for ``(K, 2)`` query points."""
    return Polyline.of(polyline).local_segments(
        points, n_points, spacing, behind=behind, s_range=s_range
    )


def local_segment(
    polyline: ArrayLike | Polyline,
    p: ArrayLike,
    n_points: int,
    spacing: float,
    behind: float = 0.0,
    s_range: tuple[float, float] | None = None,
) -> NDArray[np.float64]:
    """The local path near `p`: the paper's local reference path :math:`\\mathcal{P}^{xy}_t`.

    Points at arc lengths ``s* - behind + k * spacing``, ``k = 0..n_points-1``, where ``s*`` is the
    arc length of the closest point to `p`. Arc lengths past the end repeat the last point (and
    before the start repeat the first), so the shape is always ``(n_points, 2)`` and index
    ``behind / spacing`` is always the closest point.
    """
    q = np.asarray(p, dtype=float).reshape(1, -1)
    return Polyline.of(polyline).local_segments(
        q, n_points, spacing, behind=behind, s_range=s_range
    )[0]


def fillet(waypoints: ArrayLike, radius: float, spacing: float = 0.1) -> NDArray[np.float64]:
    r"""Round every interior corner of a waypoint polygon with a tangent circular arc, then
    resample.

    At a corner with turning angle :math:`\theta` the arc of radius :math:`r` starts and ends at
    distance :math:`r \tan(\theta/2)` from the corner. Where the segments are too short for that,
    the radius at that corner shrinks so that the arc uses at most half of an interior segment (all
    of the first and last segments). The result is sampled at `spacing` (m) along the arcs and
    lines.
    """
    wp = remove_duplicates(_as_points(waypoints, "waypoints", min_points=2))
    if not (np.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius: must be a non-negative finite number of metres, got {radius!r}")
    if wp.shape[0] < 2:
        raise ValueError("waypoints: all points coincide")
    seg_len = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    out: list[NDArray[np.float64]] = [wp[:1]]
    n = wp.shape[0]
    for k in range(1, n - 1):
        a, c, b = wp[k - 1], wp[k], wp[k + 1]
        u_in = (c - a) / seg_len[k - 1]
        u_out = (b - c) / seg_len[k]
        cos_turn = float(np.clip(u_in @ u_out, -1.0, 1.0))
        theta = np.arccos(cos_turn)
        if theta < 1e-9 or radius == 0:
            out.append(c[None])
            continue
        if np.pi - theta < 1e-9:
            raise ValueError(f"waypoints: the path reverses direction at waypoint {k} {c.tolist()}")
        room_in = seg_len[k - 1] * (1.0 if k == 1 else 0.5)
        room_out = seg_len[k] * (1.0 if k == n - 2 else 0.5)
        tangent = min(radius * np.tan(theta / 2), room_in, room_out)
        r = tangent / np.tan(theta / 2)
        p_in = c - tangent * u_in
        left = u_in[0] * u_out[1] - u_in[1] * u_out[0] > 0
        normal = np.array([-u_in[1], u_in[0]]) if left else np.array([u_in[1], -u_in[0]])
        centre = p_in + r * normal
        phi0 = np.arctan2(p_in[1] - centre[1], p_in[0] - centre[0])
        sweep = theta if left else -theta
        m = max(2, int(np.ceil(abs(sweep) * r / (0.25 * spacing))) + 1)
        phi = phi0 + np.linspace(0.0, sweep, m)
        out.append(centre + r * np.stack((np.cos(phi), np.sin(phi)), axis=-1))
    out.append(wp[-1:])
    return resample(np.vstack(out), spacing)


def segments_min_distance(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Minimum distance (m) between every segment of `a` ``(n, 2, 2)`` and of `b` ``(m, 2, 2)``:
    ``(n, m)``.

    Zero where segments cross; otherwise the minimum of the four end-point-to-segment distances.
    """
    sa, sb = _as_segments(a, "a"), _as_segments(b, "b")
    if sa.shape[0] == 0 or sb.shape[0] == 0:
        return np.zeros((sa.shape[0], sb.shape[0]))
    _, d_a0, _ = closest_points_on_segments(sa[:, 0], sb)
    _, d_a1, _ = closest_points_on_segments(sa[:, 1], sb)
    _, d_b0, _ = closest_points_on_segments(sb[:, 0], sa)
    _, d_b1, _ = closest_points_on_segments(sb[:, 1], sa)
    dist = np.minimum(np.minimum(d_a0, d_a1), np.minimum(d_b0, d_b1).T)

    def orient(p: NDArray, q: NDArray, r: NDArray) -> NDArray:
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
            r[..., 0] - p[..., 0]
        )

    a0, a1 = sa[:, None, 0], sa[:, None, 1]
    b0, b1 = sb[None, :, 0], sb[None, :, 1]
    o1, o2 = orient(a0, a1, b0), orient(a0, a1, b1)
    o3, o4 = orient(b0, b1, a0), orient(b0, b1, a1)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    dist[crossing] = 0.0
    return dist
