r"""The base footprint's wall rows: `WallObstacles` and its `ObstacleHalfPlanes` (the paper's
rows on the base's translation, and the rotation-aware ones; `proact.control.obstacles`)."""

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
from proact.geometry.polyline import _as_segments, closest_points_on_segments
from proact.geometry.segments import ConvexPolygon, PolygonSegmentProximity, transform_points_2d

__all__ = ["ObstacleHalfPlanes", "WallObstacles", "footprint_world", "obstacle_halfplanes"]


@dataclass(frozen=True)
class ObstacleHalfPlanes:
    r"""The QP's obstacle rows :math:`n_i \cdot [v_x, v_y]^\top \ge -\kappa h_i`.

    Attributes:
        normals_base: ``(k, 2)`` unit vectors :math:`n_i` from the wall toward the base, base frame.
        clearances: ``(k,)`` clearances :math:`h_i` >= 0, m.
        points_base: ``(k, 2)`` closest points :math:`p_{c,i}` of the footprint to each wall, base
            frame, m; None unless asked for (only the rotation-aware constraint needs them).

    Only shapes are checked here (the 500 Hz path builds one per tick); `WholeBodyQP.solve`
    reports non-finite values as a status instead of raising.
    """

    normals_base: NDArray[np.float64]
    clearances: NDArray[np.float64]
    points_base: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = np.asarray(self.normals_base, dtype=float)
        h = np.asarray(self.clearances, dtype=float)
        if n.ndim != 2 or n.shape[1] != 2 or h.shape != (n.shape[0],):
            raise ValueError(
                "ObstacleHalfPlanes: expected normals_base (k, 2) and clearances (k,), got "
                f"{n.shape} and {h.shape}"
            )
        object.__setattr__(self, "normals_base", n)
        object.__setattr__(self, "clearances", h)
        if self.points_base is not None:
            p = np.asarray(self.points_base, dtype=float)
            if p.shape != n.shape:
                raise ValueError(
                    f"ObstacleHalfPlanes: expected points_base {n.shape}, got {p.shape}"
                )
            object.__setattr__(self, "points_base", p)

    @classmethod
    def empty(cls, with_points: bool = False) -> ObstacleHalfPlanes:
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)) if with_points else None)

    @classmethod
    def _trusted(
        cls,
        normals_base: NDArray[np.float64],
        clearances: NDArray[np.float64],
        points_base: NDArray[np.float64] | None,
    ) -> ObstacleHalfPlanes:
        """Construction without the checks, for float arrays of the right shapes (the 500 Hz
        path)."""
        hp = object.__new__(cls)
        object.__setattr__(hp, "normals_base", normals_base)
        object.__setattr__(hp, "clearances", clearances)
        object.__setattr__(hp, "points_base", points_base)
        return hp

    def __len__(self) -> int:
        return int(self.clearances.shape[0])


# the 500 Hz path's rows when no wall is near (read-only, shared: `ObstacleHalfPlanes.empty` gives
# fresh ones)
_NO_FOOTPRINT_ROWS = {False: ObstacleHalfPlanes.empty(False), True: ObstacleHalfPlanes.empty(True)}
for _rows in _NO_FOOTPRINT_ROWS.values():
    for _a in (_rows.normals_base, _rows.clearances, _rows.points_base):
        if _a is not None:
            _a.setflags(write=False)


def footprint_world(footprint_base: ArrayLike, base_pose: ArrayLike) -> NDArray[np.float64]:
    """The footprint polygon ``(M, 2)`` in the world for the base at `base_pose` = (x, y, yaw) (m,
    m, rad)."""
    return transform_points_2d(footprint_base, _pose(base_pose))


def _pose(base_pose: ArrayLike) -> NDArray[np.float64]:
    pose = np.asarray(base_pose, dtype=float)
    if pose.shape != (3,):
        raise ValueError(f"base_pose: expected (x, y, yaw) with shape (3,), got shape {pose.shape}")
    if not (math.isfinite(pose[0]) and math.isfinite(pose[1]) and math.isfinite(pose[2])):
        raise ValueError(f"base_pose: non-finite value in {pose.tolist()}")
    return pose


class WallObstacles:
    """Fixed world walls and a base footprint, precomputed once; `halfplanes(base_pose)` every tick.

    Args:
        walls_world: ``(N, 2, 2)`` wall segments in the world, m (N may be 0).
        footprint_base: ``(M, 2)`` convex base outline in the base frame, m (either winding).
        near_distance: walls farther than this from the footprint (m) get no constraint.

    Keeps the last candidate set (see `proact.control.obstacles`), so an instance is not
    thread-safe.
    """

    def __init__(
        self,
        walls_world: ArrayLike,
        footprint_base: ArrayLike,
        near_distance: float = DEFAULT_NEAR_DISTANCE,
        margin: float = 0.0,
    ) -> None:
        if not (
            isinstance(near_distance, (int, float))
            and math.isfinite(near_distance)
            and near_distance > 0
        ):
            raise ValueError(
                f"near_distance: expected a positive finite distance in m, got {near_distance!r}"
            )
        if not (
            isinstance(margin, (int, float))
            and math.isfinite(margin)
            and 0.0 <= margin < near_distance
        ):
            raise ValueError(
                f"margin: expected a distance in m in [0, near_distance), got {margin!r}"
            )
        self.near_distance = float(near_distance)
        self.margin = float(margin)
        self.walls_world: NDArray[np.float64] = np.array(
            _as_segments(walls_world, "walls_world"), dtype=float
        )
        self.walls_world.setflags(write=False)
        self.footprint = ConvexPolygon(footprint_base, "footprint_base")
        self._proximity = PolygonSegmentProximity(self.footprint, self.walls_world)
        # every footprint point lies within this radius of the base origin
        self._radius = float(
            np.max(np.hypot(self.footprint.vertices[:, 0], self.footprint.vertices[:, 1]))
        )
        self._vertex_points: list[tuple[float, float]] = [
            tuple(v) for v in self.footprint.vertices.tolist()
        ]
        # A wall that touches or enters the footprint at q has every vertex within the footprint's
        # diameter of q, so a vertex-to-wall candidate at most that long: a wall whose candidates
        # are all longer (with slack for their rounding) neither overlaps nor is near
        v = self.footprint.vertices
        diameter = float(np.max(np.hypot(*(v[:, None, :] - v[None, :, :]).transpose(2, 0, 1))))
        self._cannot_overlap = max(self.near_distance, diameter + _PREFILTER_SLACK)
        self._candidates_at: tuple[float, float] | None = None
        self._candidate_rows: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._candidate_walls: NDArray[np.float64] = self.walls_world
        self._candidates: PolygonSegmentProximity | None = None

    def halfplanes(self, base_pose: ArrayLike, with_points: bool = False) -> ObstacleHalfPlanes:
        """The half-planes of the walls near the footprint at `base_pose` = (x, y, yaw) in the world
        (m, m, rad).

        With `with_points` they also carry the footprint's closest points
        (`ObstacleHalfPlanes.points_base`).
        """
        pose = _pose(base_pose)
        return self._halfplanes(float(pose[0]), float(pose[1]), float(pose[2]), with_points)

    def _update_candidates(self, x: float, y: float) -> None:
        """The walls that can come within `near_distance` while the base stays within
        `PREFILTER_MARGIN` of (x, y)."""
        self._candidates_at = (x, y)
        if self.walls_world.shape[0] == 0:
            self._candidate_rows, self._candidates = np.zeros(0, dtype=np.intp), None
            self._candidate_walls = self.walls_world
            return
        _, centre_distance, _ = closest_points_on_segments(np.array([[x, y]]), self.walls_world)
        bound = self.near_distance + self._radius + PREFILTER_MARGIN + _PREFILTER_SLACK
        rows = np.flatnonzero(centre_distance[0] <= bound)
        self._candidate_rows = rows
        self._candidate_walls = self.walls_world[rows]
        if rows.size == 0:
            self._candidates = None
        elif rows.size == self.walls_world.shape[0]:
            self._candidates = self._proximity
        else:
            self._candidates = self._proximity._subset(rows)

    def _halfplanes(
        self, x: float, y: float, yaw: float, with_points: bool = False
    ) -> ObstacleHalfPlanes:
        """`halfplanes` for a pose already known to be three finite floats (the 500 Hz path)."""
        at = self._candidates_at
        if at is None or (x - at[0]) ** 2 + (y - at[1]) ** 2 > PREFILTER_MARGIN**2:
            self._update_candidates(x, y)
        proximity = self._candidates
        if proximity is None:
            return _NO_FOOTPRINT_ROWS[with_points]
        candidates = proximity._candidates(x, y, yaw)
        abs_rows = candidates[5].tolist()
        side_rows = candidates[1].imag.tolist()
        # walls and pose are finite, so the candidates are unless something overflowed: then a NaN
        # row, which the QP reports (a zero command), instead of NaN rules in the selection below
        if not math.isfinite(sum(map(sum, abs_rows)) + sum(map(sum, side_rows))):
            return ObstacleHalfPlanes._trusted(
                np.full((1, 2), np.nan),
                np.full(1, np.nan),
                np.full((1, 2), np.nan) if with_points else None,
            )
        # a few candidate walls of 3M candidates each: the selection is plain Python, which at
        # this size is cheaper than numpy's per-call cost (the numbers are the candidates' own:
        # comparisons, Python's abs as before, real divisions and complex sums, so bit for bit
        # what the whole-array selection gave)
        m = proximity._m
        near_distance = self.near_distance
        g_all = candidates[4]
        near: list[int] = []  # candidate rows of the walls with rows, in order
        clearances: list[float] = []  # per wall: h = 0 if overlapping, else the least |g|
        cannot_overlap = self._cannot_overlap
        # (index loops: cheaper than zip here, and the lists are the candidates' rows)
        for r, a in enumerate(abs_rows):
            h = min(a)
            if (
                h > cannot_overlap
            ):  # (a segment that touches the footprint has a vertex pair this close)
                continue
            if _overlaps(side_rows[r], m):
                h = 0.0
            if h <= near_distance:
                near.append(r)
                clearances.append(h)
        if not near:
            return _NO_FOOTPRINT_ROWS[with_points]
        if with_points:
            return self._rotation_aware(
                proximity, candidates, abs_rows, side_rows, near, clearances, x, y, yaw
            )
        normals: list[tuple[float, float]] = []
        touching: list[int] = []
        for k, r in enumerate(near):
            h = clearances[k]
            if h <= DIRECTION_EPS:  # the closest points coincide: no direction from them
                touching.append(k)
                normals.append((0.0, 0.0))
            else:
                a = abs_rows[r]
                g = g_all[r, a.index(h)].item()  # the first closest candidate (numpy's argmin)
                normals.append((g.real / h, g.imag / h))
        normals_base = np.array(normals)
        if touching:
            normals_base[touching] = self._escape_directions([near[k] for k in touching], x, y, yaw)
        return ObstacleHalfPlanes._trusted(normals_base, self._reduced(clearances), None)

    def _escape_directions(
        self, rows: list[int] | NDArray[np.intp], x: float, y: float, yaw: float
    ) -> NDArray[np.float64]:
        """The footprint's minimum-translation directions (base frame) out of candidate walls
        `rows`."""
        walls = self._candidate_walls[rows]
        c, s = math.cos(yaw), math.sin(yaw)
        to_base = np.array([[c, -s], [s, c]])  # row form of R^T (p - t)
        position = np.array([x, y])
        start, end = (walls[:, 0] - position) @ to_base, (walls[:, 1] - position) @ to_base
        return self.footprint.escape_directions(start, end)

    def _rotation_aware(
        self,
        proximity: PolygonSegmentProximity,
        candidates: tuple[NDArray, ...],
        abs_rows: list[list[float]],
        side_rows: list[list[float]],
        near: list[int],
        clearances: list[float],
        x: float,
        y: float,
        yaw: float,
    ) -> ObstacleHalfPlanes:
        """Rotation-aware rows for every pair that can become a near wall's closest pair.

        One row at the closest point does not bound a turn: with an edge nearly parallel to a wall
        both its corners are (almost) closest, and turning about one swings the other in. So each
        near wall (candidate rows `near`, clearances `clearances`) gets a row for every footprint
        vertex (against its closest point on the wall) and for each wall end's closest footprint
        point (the best of its edge candidates), each within the near distance: the wall's
        distance is the least of these pairs', so bounding every pair's approach bounds the
        distance's. The rows go wall by wall, pair by pair (vertices, then the wall's ends); |g| is
        Python's abs and the normal g/|g| a real division. A touching or overlapping wall keeps a
        single escape row (the minimum-translation direction, its clearance, the footprint's first
        point inside the wall, `PolygonSegmentProximity._on_polygon`) in its first pair's place.
        """
        ends, _, t, direction, g_all, abs_all = candidates
        m = proximity._m
        near_distance, margin, eps = self.near_distance, self.margin, DIRECTION_EPS
        vertices = self._vertex_points
        # per row: normal (2), clearance less the margin, never below 0 (as `_reduced`; with no
        # margin d - 0.0 is d), point (2)
        normals: list[float] = []
        h_rows: list[float] = []
        points: list[float] = []
        touching: list[int] = []  # into `near`
        escape_at: list[int] = []  # their rows
        g_rows = g_all.tolist()
        end_rows = ends[:, : 2 * m : m].tolist()  # each wall's start and end, polygon frame
        for k, r in enumerate(near):  # (index loops: cheaper than zip on these short lists)
            h = clearances[k]
            if h <= eps:
                touching.append(k)
                escape_at.append(len(h_rows))
                h_row = h - margin
                normals += (0.0, 0.0)
                h_rows.append(h_row if h_row > 0.0 else 0.0)
                points += (0.0, 0.0)
                continue
            a, g = abs_rows[r], g_rows[r]
            for j, vertex in enumerate(vertices):  # each vertex against its closest wall point
                gj = g[2 * m + j]
                d = abs(gj)
                if eps < d <= near_distance:
                    h_row = d - margin
                    normals += (gj.real / d, gj.imag / d)
                    h_rows.append(h_row if h_row > 0.0 else 0.0)
                    points += vertex
            a_start, a_end = a[:m], a[m : 2 * m]
            g_start = g[
                a_start.index(min(a_start))
            ]  # each wall end's first closest edge (numpy's argmin)
            g_end = g[m + a_end.index(min(a_end))]
            wall_ends = end_rows[r]
            for gj, wall_end in ((g_start, wall_ends[0]), (g_end, wall_ends[1])):
                d = abs(gj)
                if eps < d <= near_distance:
                    h_row = d - margin
                    point = wall_end + gj
                    normals += (gj.real / d, gj.imag / d)
                    h_rows.append(h_row if h_row > 0.0 else 0.0)
                    points += (point.real, point.imag)
        k = len(h_rows)  # one array, three contiguous parts
        rows = np.fromiter(normals + h_rows + points, float, 5 * k)
        normals_base, h_base, points_base = (
            rows[: 2 * k].reshape(k, 2),
            rows[2 * k : 3 * k],
            rows[3 * k :].reshape(k, 2),
        )
        if touching:
            walls = np.array([near[k] for k in touching], dtype=np.intp)
            flat = abs_all.argmin(axis=1) + proximity._flat_offsets
            overlap = np.zeros(flat.shape[0], dtype=bool)  # (only touching walls can overlap)
            overlap[[r for r in walls.tolist() if _overlaps(side_rows[r], m)]] = True
            normals_base[escape_at] = self._escape_directions(walls, x, y, yaw)
            points_base[escape_at] = proximity._on_polygon(
                (ends, t, flat, direction), g_all.take(flat), overlap, walls
            )
        return ObstacleHalfPlanes._trusted(normals_base, h_base, points_base)

    def _reduced(self, clearances: list[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """Clearances less the safety margin, never below 0 (zero stays feasible)."""
        h = np.array(clearances)
        if self.margin > 0.0:
            np.maximum(h - self.margin, 0.0, out=h)
        return h


def _overlaps(side: list[float], m: int) -> bool:
    """Whether a segment touches or enters the polygon, from its candidates' sides (Im z,
    `PolygonSegmentProximity._candidates`; finite): no separating axis, neither an edge with both
    of the segment's end points strictly outside it nor the segment's line with all vertices
    strictly on one side (`PolygonSegmentProximity._solve`'s test, one segment)."""
    for j in range(m):  # (an index loop: cheaper than slices and zip at the tick's rate)
        if side[j] < 0.0 and side[m + j] < 0.0:
            return False
    first = side[2 * m]
    for j in range(2 * m, 3 * m):
        if not side[j] * first > 0.0:
            return True
    return False


def obstacle_halfplanes(
    walls_world: ArrayLike,
    footprint_base: ArrayLike,
    base_pose: ArrayLike,
    near_distance: float = DEFAULT_NEAR_DISTANCE,
    with_points: bool = False,
) -> ObstacleHalfPlanes:
    """One-off `WallObstacles(walls_world, footprint_base, near_distance).halfplanes(base_pose,
    with_points)`."""
    return WallObstacles(walls_world, footprint_base, near_distance).halfplanes(
        base_pose, with_points
    )
