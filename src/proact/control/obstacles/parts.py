r"""The robot parts' wall rows: `CapsuleObstacles` and its `CapsuleHalfPlanes` (the arm's links
and the grasped half of the carried object as capsules; `proact.control.obstacles`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.control.obstacles.common import (
    _PREFILTER_SLACK,
    DEFAULT_NEAR_DISTANCE,
    DIRECTION_EPS,
    PREFILTER_MARGIN,
)
from proact.geometry.polyline import _as_segments

__all__ = ["CapsuleHalfPlanes", "CapsuleObstacles"]


@dataclass(frozen=True)
class CapsuleHalfPlanes:
    r"""The QP's rows for robot parts beyond the footprint: :math:`a_k \cdot u \ge -\kappa h_k`.

    Attributes:
        rates: ``(k, 9)`` :math:`a_k = n_k^\top J_{P_k}`: how fast (m/s per unit u) the command
            moves the part's closest point :math:`P_k` away from wall k's, along the normal.
        clearances: ``(k,)`` :math:`h_k` >= 0, m: the capsule's distance to the wall less its
            radius.
        capsule: ``(k,)`` which capsule each row is for (index into the capsules).
        wall: ``(k,)`` which wall (index into the walls).

    Only shapes are checked (the 500 Hz path builds one per tick); `WholeBodyQP.solve` reports
    non-finite values as a status.
    """

    rates: NDArray[np.float64]
    clearances: NDArray[np.float64]
    capsule: NDArray[np.intp]
    wall: NDArray[np.intp]

    def __post_init__(self) -> None:
        a = np.asarray(self.rates, dtype=float)
        h = np.asarray(self.clearances, dtype=float)
        k = h.shape[0] if h.ndim == 1 else -1
        capsule = np.asarray(self.capsule, dtype=np.intp).reshape(-1)
        wall = np.asarray(self.wall, dtype=np.intp).reshape(-1)
        if a.shape != (k, 9) or capsule.shape != (k,) or wall.shape != (k,):
            raise ValueError(
                f"CapsuleHalfPlanes: expected rates (k, 9), clearances, capsule and wall (k,), got "
                f"{a.shape}, {h.shape}, {capsule.shape} and {wall.shape}"
            )
        object.__setattr__(self, "rates", a)
        object.__setattr__(self, "clearances", h)
        object.__setattr__(self, "capsule", capsule)
        object.__setattr__(self, "wall", wall)

    @classmethod
    def empty(cls) -> CapsuleHalfPlanes:
        return _EMPTY_CAPSULE_ROWS

    @classmethod
    def _trusted(
        cls,
        rates: NDArray[np.float64],
        clearances: NDArray[np.float64],
        capsule: NDArray[np.intp],
        wall: NDArray[np.intp],
    ) -> CapsuleHalfPlanes:
        """Construction without the checks, for arrays of the right shapes and types (the 500 Hz
        path)."""
        hp = object.__new__(cls)
        object.__setattr__(hp, "rates", rates)
        object.__setattr__(hp, "clearances", clearances)
        object.__setattr__(hp, "capsule", capsule)
        object.__setattr__(hp, "wall", wall)
        return hp

    def __len__(self) -> int:
        return int(self.clearances.shape[0])


_EMPTY_CAPSULE_ROWS = CapsuleHalfPlanes(
    np.zeros((0, 9)), np.zeros(0), np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
)
for _array in (
    _EMPTY_CAPSULE_ROWS.rates,
    _EMPTY_CAPSULE_ROWS.clearances,
    _EMPTY_CAPSULE_ROWS.capsule,
    _EMPTY_CAPSULE_ROWS.wall,
):
    _array.setflags(write=False)


#: How a candidate pair is computed per tick (`_CapsulePairs.feature`): its closest pair is a
#: capsule end point and the wall's line (the point projects inside the wall), or a capsule end
#: point and the wall's start or end point (all three linear in the end points, checked every tick),
#: or anything else (a wall end against the inside of the axis, a crossing), computed in full.
_LINE, _WALL_START, _WALL_END, _GENERAL = 0, 1, 2, 3
_MIN = np.minimum.reduce


class _Linear:
    """The linear map of the pairs' end points to Y = [g (2p), σd (2p), k (2p)]
    (`CapsuleObstacles._linearize`), the axis parameters of their capsule points, and views of Y and
    of the KKT products for the tick."""

    def __init__(
        self, A: NDArray[np.float64], b: NDArray[np.float64], param: NDArray[np.float64]
    ) -> None:
        p = param.shape[0]
        self.A, self.b, self.param = A, b, param
        values = np.empty(7 * p)  # Y, then g·σd per pair
        self.Y = values[: 6 * p]
        self.g_xy, self.sd_xy = values[: 2 * p], values[2 * p : 4 * p]
        self.g = self.g_xy.view(np.complex128)
        self.k = values[4 * p : 6 * p].reshape(p, 2)
        self.g_sd = values[6 * p :]
        self.checks = values[4 * p :]
        self.product = np.empty(2 * p)
        self.product_x, self.product_y = self.product[0::2], self.product[1::2]


class _CapsulePairs:
    """The candidate capsule-wall pairs of one lookup (`CapsuleObstacles._lookup`), in order of
    (capsule, wall), and how each is computed (`CapsuleObstacles._halfplanes`)."""

    def __init__(
        self,
        at: NDArray[np.float64],
        radius: NDArray[np.float64],
        capsule: NDArray[np.intp],
        wall: NDArray[np.intp],
        items: list[tuple],
        near_distance: float,
    ) -> None:
        self.at = at  # the end points (2m, 3) where the pairs were looked up
        self.moved = np.empty_like(at)
        self.readonly = not radius.flags.writeable
        self.radius = radius if self.readonly else radius.copy()
        # the radii's bytes, for `holds`' quick check (only finite radii: a NaN is equal to nothing)
        self._radius_bytes = radius.tobytes() if bool(np.isfinite(radius).all()) else None
        self.items = (
            items  # per pair: capsule, wall, w0, dw, conj(dw)/|dw|², w1 (plain Python numbers)
        )
        p = len(items)
        self.capsule, self.wall = capsule, wall
        for a in (capsule, wall):
            a.setflags(write=False)
        self.radius_pair = radius[capsule]
        self.threshold = near_distance + self.radius_pair
        self.feature = [_GENERAL] * p
        self.end = (
            [0] * p
        )  # a linear pair's capsule end point (0 start, 1 end); a general one's last kind (2, 3)
        self.general = list(range(p))
        self.linear: _Linear | None = None
        # the weights ((1 - t) n, t n) of the rows' rates on (J_start; J_end) of their capsule, and
        # where a linear pair's n goes (`_linearize`)
        self.weights = np.zeros((p, 2 * radius.shape[0]), dtype=complex)
        self.weights_xy = self.weights.view(np.float64)
        self.at_start = np.arange(p) * 2 * radius.shape[0] + 2 * capsule
        self.slot = self.at_start

    def holds(self, radius: NDArray[np.float64]) -> bool:
        """True if these pairs were looked up for capsules with these radii."""
        if radius is self.radius and self.readonly:
            return True
        if radius.shape != self.radius.shape:
            return False
        # the same bytes of finite float64 radii are equal radii (cheaper than array_equal); other
        # bytes may still be equal values (0.0 and -0.0)
        if radius.dtype == np.float64 and radius.tobytes() == self._radius_bytes:
            return True
        return bool(np.array_equal(radius, self.radius))


def _closest_candidate(
    a: complex,
    b: complex,
    d: complex,
    dual_d: complex,
    w0: complex,
    dw: complex,
    dual_w: complex,
    w1: complex,
) -> tuple[int, float, complex, float, bool]:
    """The closest of the four end-point-to-segment candidates of axis a→b (d = b - a, dual_d =
    conj(d)/|d|², 0 for a point) and wall w0→w1 (dw, dual_w likewise): ``(kind, distance, g, axis
    parameter, crossing)``, kind 0/1 the axis's start/end against the wall, 2/3 the wall's start/end
    against the axis (the first on a tie), g from the wall's point to the axis's, and whether the
    two cross (each one's ends on opposite sides of the other: then the distance is 0 at axis
    parameter o_s / (o_s - o_e))."""
    r = a - w0
    z0 = r * dual_w
    t = z0.real
    g = r if t <= 0.0 else (r - dw if t >= 1.0 else r - t * dw)
    best, kind, param = abs(g), 0, 0.0
    r = b - w0
    z1 = r * dual_w
    t = z1.real
    g1 = r if t <= 0.0 else (r - dw if t >= 1.0 else r - t * dw)
    dist = abs(g1)
    if dist < best:
        best, g, kind, param = dist, g1, 1, 1.0
    r = w0 - a
    z2 = r * dual_d
    s = z2.real
    s = 0.0 if s <= 0.0 else (1.0 if s >= 1.0 else s)
    g1 = s * d - r
    dist = abs(g1)
    if dist < best:
        best, g, kind, param = dist, g1, 2, s
    r = w1 - a
    z3 = r * dual_d
    s = z3.real
    s = 0.0 if s <= 0.0 else (1.0 if s >= 1.0 else s)
    g1 = s * d - r
    dist = abs(g1)
    if dist < best:
        best, g, kind, param = dist, g1, 3, s
    o_s, o_e = z0.imag, z1.imag
    if o_s * o_e < 0.0 and z2.imag * z3.imag < 0.0:
        return kind, 0.0, g, o_s / (o_s - o_e), True
    return kind, best, g, param, False


class CapsuleObstacles:
    """Fixed world walls against moving robot capsules; `halfplanes(...)` every tick
    (`proact.control.obstacles`).

    Args:
        walls_world: ``(N, 2, 2)`` wall segments in the world, m (N may be 0); finite.
        near_distance: walls farther than this from a capsule (m, after its radius) get no row.

    Per tick only candidate capsule-wall pairs are computed. At a lookup a pair is dropped if a
    lower bound of its distance, the wall's distance to the axis's midpoint less half the axis's
    length, exceeds `near_distance` + the radius + `PREFILTER_MARGIN`; the pairs are looked up again
    as soon as the end points' displacements since then, squared and added, exceed
    `PREFILTER_MARGIN`². In between every end point, so every point of an axis (the same convex
    combination of its ends), has moved less than `PREFILTER_MARGIN`, and a dropped pair is still
    beyond `near_distance`: it would give no row. Keeps that state (and, per pair, which kind of
    closest pair it had, `_halfplanes`): not thread-safe.
    """

    def __init__(
        self, walls_world: ArrayLike, near_distance: float = DEFAULT_NEAR_DISTANCE
    ) -> None:
        if not (
            isinstance(near_distance, (int, float))
            and math.isfinite(near_distance)
            and near_distance > 0
        ):
            raise ValueError(
                f"near_distance: expected a positive finite distance in m, got {near_distance!r}"
            )
        self.near_distance = float(near_distance)
        walls = np.array(_as_segments(walls_world, "walls_world"), dtype=float)
        if not np.all(np.isfinite(walls)):
            raise ValueError("walls_world: non-finite wall coordinates")
        self.walls_world = walls
        self.walls_world.setflags(write=False)
        w0 = walls[:, 0, 0] + 1j * walls[:, 0, 1]  # (N,) wall starts, complex x + iy
        dw = (walls[:, 1, 0] - walls[:, 0, 0]) + 1j * (walls[:, 1, 1] - walls[:, 0, 1])
        len2 = (dw * dw.conj()).real
        inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
        self._w0, self._dw = w0, dw
        self._dual = (
            dw.conj() * inv_len2
        )  # conj(dw) / |dw|²: (p - w0)·dual = along the wall + i its side
        length = np.sqrt(len2)
        # unit normal of each wall (left of its direction); a zero-length wall has none
        self._normal = np.divide(1j * dw, length, out=np.zeros_like(dw), where=length > 0)
        self._walls = list(
            zip(w0.tolist(), dw.tolist(), self._dual.tolist(), (w0 + dw).tolist(), strict=True)
        )
        self._normals: list[complex] = self._normal.tolist()
        self._pairs: _CapsulePairs | None = None

    def halfplanes(self, kinematics, radius: ArrayLike, base_xy: ArrayLike) -> CapsuleHalfPlanes:
        """The rows for capsules at `kinematics` (`proact.robot.capsules.CapsuleKinematics`) with
        radii `radius` (m,), the base centre at `base_xy` (world, m) giving the robot's side of a
        wall."""
        r = np.asarray(radius, dtype=float).reshape(-1)
        m = r.shape[0]
        start, end = (
            np.asarray(kinematics.start_world, dtype=float),
            np.asarray(kinematics.end_world, dtype=float),
        )
        J_start, J_end = (
            np.asarray(kinematics.J_start, dtype=float),
            np.asarray(kinematics.J_end, dtype=float),
        )
        if (
            start.shape != (m, 3)
            or end.shape != (m, 3)
            or J_start.shape != (m, 2, 9)
            or J_end.shape != (m, 2, 9)
        ):
            raise ValueError(f"CapsuleObstacles.halfplanes: kinematics do not match {m} radii")
        bx, by = (float(v) for v in np.asarray(base_xy, dtype=float).reshape(2))
        position = np.empty((2 * m, 3))
        position[0::2], position[1::2] = start, end
        return self._halfplanes(position, np.concatenate((J_start, J_end), axis=1), r, bx, by)

    def _lookup(self, position: NDArray[np.float64], radius: NDArray[np.float64]) -> _CapsulePairs:
        """The candidate pairs for end points `position` (2m, 3), finite (class docstring). Pairs
        that were candidates before keep how they were computed."""
        points = position[:, 0] + 1j * position[:, 1]
        a, b = points[0::2], points[1::2]
        rel = (0.5 * (a + b))[
            :, None
        ] - self._w0  # (m, N) from each wall's start to each axis's midpoint
        t = np.clip((rel * self._dual).real, 0.0, 1.0)
        lower = np.abs(rel - t * self._dw) - (0.5 * np.abs(b - a) + radius)[:, None]
        capsule, wall = np.nonzero(
            lower <= self.near_distance + PREFILTER_MARGIN + _PREFILTER_SLACK
        )
        walls = self._walls
        items = [(c, w) + walls[w] for c, w in zip(capsule.tolist(), wall.tolist(), strict=True)]
        pairs = _CapsulePairs(position.copy(), radius, capsule, wall, items, self.near_distance)
        before = self._pairs
        if before is not None and before.holds(radius):
            known = {
                (item[0], item[1]): (f, e)
                for item, f, e in zip(before.items, before.feature, before.end, strict=True)
            }
            for j, item in enumerate(items):
                pairs.feature[j], pairs.end[j] = known.get((item[0], item[1]), (_GENERAL, 0))
            pairs.general = [j for j, f in enumerate(pairs.feature) if f == _GENERAL]
        self._pairs = pairs
        return pairs

    def _linearize(self, pairs: _CapsulePairs, m: int) -> _Linear:
        r"""The linear map of the end points ``position.ravel()`` (6m: x, y, z of each) to, per pair
        j, Y = [g_j (2) ..., σ_j d_j (2) ..., k_j (2) ...] (6p), for the pairs whose closest pair is
        linear in them (`_LINE`, `_WALL_START`, `_WALL_END`); the general pairs get zeros (g, d) and
        ones (k). Kept as ``pairs.linear`` and returned.

        g is from the wall's point to the capsule end point e: for `_LINE` its offset along the
        wall's unit normal n, n nᵀ (p_e - w0); else p_e - w0 or p_e - w1. It is the closest pair iff
        its KKT conditions hold (`_halfplanes`): on the capsule, g·σd >= 0 with d = b - a, σ = 1 at
        the start and -1 at the end; on the wall, k >= 0: for `_LINE` the projection inside the
        wall, dw·(p_e - w0) >= 0 and |dw|² - dw·(p_e - w0) >= 0; at w0 -dw·g >= 0; at w1 dw·g >= 0.
        """
        p = len(pairs.items)
        ncol = 6 * m
        # the entries as flat indices and values, written at once: the numbers of writing them
        # block by block (±1 and ±0 from the identity's signs, sign * 0.0; products and sums of
        # plain floats), and a line pair's g offset -n nᵀ w0 from numpy's 2x2 matrix product (it
        # may fuse multiply-adds, so not plain Python), all line pairs in one stacked product
        at_A: list[int] = []
        in_A: list[float] = []
        at_b: list[int] = []
        in_b: list[float] = []
        line_nn: list[list[list[float]]] = []
        line_w0: list[tuple[float, float]] = []
        line_at: list[int] = []
        param = [0.0] * p
        for j, (item, feature, end) in enumerate(
            zip(pairs.items, pairs.feature, pairs.end, strict=True)
        ):
            if feature == _GENERAL:
                continue
            c, w, w0, dw, _, w1 = item
            e = 3 * (2 * c + end)  # the end point's x column
            sign = 1.0 if end == 0 else -1.0
            neg = -sign
            param[j] = float(end)
            # σd: -σ I on the capsule's start (x, y), σ I on its end (-sign * eye(2), sign * eye(2))
            r0 = (2 * p + 2 * j) * ncol + 6 * c
            r1 = r0 + ncol
            at_A += (r0, r0 + 1, r1, r1 + 1, r0 + 3, r0 + 4, r1 + 3, r1 + 4)
            in_A += (
                neg * 1.0,
                neg * 0.0,
                neg * 0.0,
                neg * 1.0,
                sign * 1.0,
                sign * 0.0,
                sign * 0.0,
                sign * 1.0,
            )
            g0 = 2 * j * ncol + e
            g1 = g0 + ncol
            k0 = (4 * p + 2 * j) * ncol + e
            dwx, dwy = dw.real, dw.imag
            if feature == _LINE:
                n = self._normals[w]
                nn = [[n.real * n.real, n.real * n.imag], [n.imag * n.real, n.imag * n.imag]]
                line_nn.append(nn)
                line_w0.append((w0.real, w0.imag))
                line_at += (2 * j, 2 * j + 1)
                along = dwx * w0.real + dwy * w0.imag
                at_A += (g0, g0 + 1, g1, g1 + 1, k0, k0 + 1, k0 + ncol, k0 + ncol + 1)
                in_A += (nn[0][0], nn[0][1], nn[1][0], nn[1][1], dwx, dwy, -dwx, -dwy)
                at_b += (4 * p + 2 * j, 4 * p + 2 * j + 1)
                in_b += (-along, dwx * dwx + dwy * dwy + along)
            else:
                corner = w0 if feature == _WALL_START else w1
                side = -1.0 if feature == _WALL_START else 1.0
                at_A += (g0, g1 + 1, k0, k0 + 1)
                in_A += (1.0, 1.0, side * dwx, side * dwy)
                at_b += (2 * j, 2 * j + 1, 4 * p + 2 * j)
                in_b += (
                    -corner.real,
                    -corner.imag,
                    -side * (dwx * corner.real + dwy * corner.imag),
                )
        A = np.zeros((6 * p, ncol))
        b = np.zeros(6 * p)
        b[4 * p :] = 1.0  # the general pairs' k (and the wall-end pairs' second one)
        if at_A:
            A.put(at_A, in_A)
            b.put(at_b, in_b)
        if line_at:
            b.put(line_at, (-np.array(line_nn) @ np.array(line_w0)[:, :, None]).ravel())
        pairs.linear = linear = _Linear(A, b, np.array(param))
        pairs.weights[:] = 0.0
        pairs.slot = pairs.at_start + np.array(
            [e if f != _GENERAL else 0 for f, e in zip(pairs.feature, pairs.end, strict=True)],
            dtype=np.intp,
        )
        return linear

    @staticmethod
    def _in_full(
        pairs: _CapsulePairs,
        position: NDArray[np.float64],
        full: list[int],
        g: NDArray[np.complex128],
        param: NDArray[np.float64],
    ) -> list[int]:
        """Pairs `full` with all four candidates (`_closest_candidate`): their g and axis parameter
        written into `g` and `param`, how each is computed next updated (linearized again where
        that changed). Returns the crossing pairs (their distance is 0)."""
        items, features, ends = pairs.items, pairs.feature, pairs.end
        changed = False
        crossing = []
        for j in full:
            c, _w, w0, dw, dual_w, w1 = items[j]
            (ax, ay, _), (ex, ey, _) = position[2 * c : 2 * c + 2].tolist()
            a, e = complex(ax, ay), complex(ex, ey)
            d = e - a
            len2 = d.real * d.real + d.imag * d.imag
            # (a zero-length axis, a vertical one or a sphere, has dual 0: the projection is its
            # point)
            dual_d = d.conjugate() / len2 if len2 > 1e-300 else 0j
            if features[j] == _GENERAL and ends[j] >= 2:
                # a wall end point against the inside of the axis last time: still so if the
                # projection stays inside and the wall's parameter cannot improve (KKT)
                r = (w0 if ends[j] == 2 else w1) - a
                pj = (r * dual_d).real
                gj = pj * d - r
                along = gj.real * dw.real + gj.imag * dw.imag
                if 0.0 < pj < 1.0 and (along <= 0.0 if ends[j] == 2 else along >= 0.0):
                    g[j], param[j] = gj, pj
                    continue
            kind, _, gj, pj, crossed = _closest_candidate(a, e, d, dual_d, w0, dw, dual_w, w1)
            g[j], param[j] = gj, pj
            if crossed:
                crossing.append(j)
                feature, end = _GENERAL, 0
            elif kind < 2:  # the capsule's end point and the wall's line or one of its end points
                t = (((a if kind == 0 else e) - w0) * dual_w).real
                feature, end = (
                    (_WALL_START if t <= 0.0 else (_WALL_END if t >= 1.0 else _LINE)),
                    kind,
                )
            elif (
                0.0 < pj < 1.0
            ):  # a wall end point and the inside of the axis (general; `end` the kind)
                feature, end = _GENERAL, kind
            else:  # a wall end point and one of the axis's end points
                feature, end = (_WALL_START if kind == 2 else _WALL_END), (0 if pj <= 0.0 else 1)
            if feature != features[j] or end != ends[j]:
                features[j], ends[j], changed = feature, end, True
        if changed:  # linearized again for the next tick
            pairs.general = [j for j, f in enumerate(features) if f == _GENERAL]
            pairs.linear = None
        return crossing

    def _halfplanes(
        self,
        position: NDArray[np.float64],
        J: NDArray[np.float64],
        radius: NDArray[np.float64],
        bx: float,
        by: float,
    ) -> CapsuleHalfPlanes:
        """`halfplanes` from the end points (2m, 3), capsule by capsule (start, end), and their
        planar Jacobians (m, 4, 9), rows (start x, start y, end x, end y) per capsule (the 500 Hz
        path, `RobotModel._capsule_points`). Non-finite input gives non-finite rows (reported by the
        QP), never an exception.

        The closest pair of two disjoint segments is the best of the four end-point-to-segment
        pairs (each capsule end against the wall, each wall end against the capsule's axis), and an
        axis crossing a wall is at distance 0 there (`_closest_candidate`, in plain Python). Most
        pairs' closest pair is a capsule end point and the wall's line or a wall end point, which
        stays so for many ticks: those are computed together, linear in the end points (one matrix
        product, `_linearize`), and checked. The squared distance between a point of one segment and
        a point of the other is convex in their parameters (s, t) ∈ [0, 1]², so a pair of points
        is the closest pair iff neither parameter can improve it (KKT); where a check fails, and for
        the other pairs, the four candidates are computed in full.
        """
        m = radius.shape[0]
        if m == 0 or not self._walls:
            return _EMPTY_CAPSULE_ROWS
        pairs = self._pairs
        # every end point is within PREFILTER_MARGIN of where the pairs were looked up if their
        # displacements' squares add up to at most its square (NaN compares False: non-finite
        # points are looked up, and found out, there)
        stale = True
        if pairs is not None and pairs.holds(radius) and math.isfinite(bx + by):
            moved = np.subtract(position, pairs.at, out=pairs.moved)
            stale = not np.vdot(moved, moved) <= PREFILTER_MARGIN**2
        if pairs is None or stale:
            if not (bool(np.isfinite(position).all()) and math.isfinite(bx + by)):
                return CapsuleHalfPlanes._trusted(
                    np.full((1, 9), np.nan),
                    np.full(1, np.nan),
                    np.zeros(1, dtype=np.intp),
                    np.zeros(1, dtype=np.intp),
                )
            pairs = self._lookup(position, radius)
        items = pairs.items
        p = len(items)
        if p == 0:
            return _EMPTY_CAPSULE_ROWS
        lin = pairs.linear if pairs.linear is not None else self._linearize(pairs, m)
        Y = np.dot(lin.A, position.ravel(), out=lin.Y)
        Y += lin.b
        g = lin.g  # from the wall's point to the capsule's, per pair (a view of Y)
        # the KKT conditions: [k (2p), g·σd (p)] >= 0
        np.multiply(lin.g_xy, lin.sd_xy, out=lin.product)
        np.add(lin.product_x, lin.product_y, out=lin.g_sd)
        full = pairs.general
        param = lin.param
        crossing: list[int] = []
        if not _MIN(lin.checks) >= 0.0:  # some closest pair has moved on (or not finite)
            failed = ~((_MIN(lin.k, axis=1) >= 0.0) & (lin.g_sd >= 0.0))
            full = sorted(set(full).union(failed.nonzero()[0].tolist()))
        if full:
            param = param.copy()
            crossing = self._in_full(pairs, position, full, g, param)
        dist = np.abs(g)
        if crossing:
            dist[crossing] = 0.0
        normal = g / np.maximum(dist, DIRECTION_EPS)
        if _MIN(dist) <= DIRECTION_EPS:
            # touching: the wall's normal on the base's side (a zero-length wall: from it toward the
            # base)
            base = complex(bx, by)
            for j in np.flatnonzero(dist <= DIRECTION_EPS).tolist():
                w, w0 = items[j][1], items[j][2]
                n, to_base = self._normals[w], base - w0
                if n != 0.0:
                    normal[j] = -n if (n.conjugate() * to_base).real < 0.0 else n
                else:
                    normal[j] = to_base / abs(to_base) if to_base != 0.0 else to_base
        # the rate n·J_P at the constrained axis point P = a + t (b - a): J_P is affine in it, so
        # n·J_P = ((1 - t) n, t n) · (J_a; J_b)
        weights = (
            pairs.weights
        )  # (p, 2m) complex: pair j's at its capsule's start and end, zero elsewhere
        weights.put(pairs.slot, normal)  # a linear pair's is n at its end point
        for j in full:
            c, t, n = items[j][0], float(param[j]), complex(normal[j])
            weights[j, 2 * c], weights[j, 2 * c + 1] = n - t * n, t * n
        rates = np.dot(pairs.weights_xy, J.reshape(4 * m, 9))
        h = dist - pairs.radius_pair
        np.maximum(h, 0.0, out=h)
        rows = (dist <= pairs.threshold).nonzero()[0]  # (crossing pairs are at distance 0)
        if rows.shape[0] == p:
            return CapsuleHalfPlanes._trusted(rates, h, pairs.capsule, pairs.wall)
        return CapsuleHalfPlanes._trusted(
            rates.take(rows, axis=0), h.take(rows), pairs.capsule.take(rows), pairs.wall.take(rows)
        )
