r"""Obstacle half-planes for the whole-body QP (paper §IV-B, eq. qp-obstacles).

Walls are world-frame segments ``(N, 2, 2)`` (m); the base footprint is a convex polygon
``(M, 2)`` in the base frame. For every wall :math:`i` within `near_distance` of the footprint at
the base pose :math:`(x, y, \psi)`:

- :math:`h_i` = the clearance, the distance from the footprint to the segment (0 if they overlap);
- :math:`n_i` = the unit vector from the closest point on the segment to the closest point on the
  footprint, i.e. pointing from the wall toward the base, **in the base frame** (the QP's base
  velocity is in the base frame, so the world normal is turned by :math:`R(\psi)^\top`);

and the QP keeps :math:`n_i \cdot [v_x, v_y]^\top \ge -\kappa h_i`: the base may approach a wall at
most at :math:`\kappa h_i`. Under a pure translation every footprint point moves with
:math:`[v_x, v_y]`, so :math:`\dot h_i \ge -\kappa h_i` and the clearance decays at most
exponentially, never reaching zero (per 2 ms tick it keeps at least a factor 1 - κΔt). The paper's
constraint does not involve :math:`\omega_z`: a turning base can swing a corner into a wall (the
scripted demo does, while turning next to a wall; see ``docs/qp.md``). With
``with_points=True`` the half-planes also carry :math:`p_{c,i}`, the closest point of the footprint
(base frame), for the rotation-aware variant :math:`n_i \cdot (v + \omega_z \hat z \times p_{c,i})
\ge -\kappa h_i` (`QPParams.obstacle_rotation_aware`).

Where the clearance is below `DIRECTION_EPS` (touching or overlapping) the closest points give no
direction; :math:`n_i` is then the polygon's minimum-translation direction away from the segment
(`ConvexPolygon.escape_directions`), and with :math:`h_i = 0` the constraint forbids any motion
deeper into the wall; :math:`p_{c,i}` is then the first point of the segment inside the footprint.

**Robot parts beyond the footprint** (`CapsuleObstacles`, `QPParams.obstacle_parts`): the arm's
links and the grasped half of the carried object are capsules (segment + radius,
`proact.robot.model.Capsules`). For capsule :math:`j` and every wall :math:`i` within
`near_distance`: :math:`P_{ij}` the capsule axis's closest point to the wall (world xy, the
planar closest pair of the projected axis and the wall segment), :math:`C_{ij}` the wall's,
:math:`h_{ij} = \max(\lVert P_{ij} - C_{ij}\rVert - r_j, 0)`, :math:`n_{ij}` the unit vector from
:math:`C_{ij}` toward :math:`P_{ij}` (world frame), and the row
:math:`n_{ij} \cdot J_{P_{ij}} u \ge -\kappa h_{ij}` with :math:`J_P` (2x9) the planar world
velocity of the material point :math:`P` per unit :math:`u`, interpolated along the axis from the end
points' Jacobians (the lever, hence :math:`J_P`, is affine in the point). `CapsuleHalfPlanes`
holds the rows as :math:`a_{ij} = n_{ij}^\top J_{P_{ij}}` (9,). Where the axis touches or crosses
the wall (distance below `DIRECTION_EPS`) the closest points give no direction; :math:`n` is then
the wall's normal on the side of the base centre (the robot's side: the base is kept out of the
wall by its own rows), and with :math:`h = 0` the row forbids motion deeper.

Per tick only the walls that can be near are computed: a wall farther than `near_distance` +
`PREFILTER_MARGIN` + the footprint's radius from the base origin cannot come within
`near_distance` of the footprint while the base stays within `PREFILTER_MARGIN` of where that
was checked, at any yaw (every footprint point is within the radius of the origin), so the
candidate set is refreshed only when the base has moved that far.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.geometry.polyline import _as_segments, closest_points_on_segments
from proact.geometry.segments import ConvexPolygon, PolygonSegmentProximity, transform_points_2d

__all__ = [
    "DEFAULT_NEAR_DISTANCE",
    "DIRECTION_EPS",
    "PREFILTER_MARGIN",
    "CapsuleHalfPlanes",
    "CapsuleObstacles",
    "ObstacleHalfPlanes",
    "WallObstacles",
    "footprint_world",
    "obstacle_halfplanes",
]

#: Walls within this clearance (m) of the footprint get a constraint: v_max/κ = 0.8/0.5 with the
#: paper's values, beyond which the constraint cannot bind (`QPParams.obstacle_near_distance`).
DEFAULT_NEAR_DISTANCE = 1.6
#: Below this clearance (m) the normal comes from the minimum-translation direction.
DIRECTION_EPS = 1e-9
#: How far (m) the base may move before the candidate walls are looked up again (0.3 s at 0.8 m/s).
PREFILTER_MARGIN = 0.25
# Slack (m) on the prefilter's bound, far above the rounding of point-to-segment distances.
_PREFILTER_SLACK = 1e-6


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
                f"ObstacleHalfPlanes: expected normals_base (k, 2) and clearances (k,), got {n.shape} and {h.shape}"
            )
        object.__setattr__(self, "normals_base", n)
        object.__setattr__(self, "clearances", h)
        if self.points_base is not None:
            p = np.asarray(self.points_base, dtype=float)
            if p.shape != n.shape:
                raise ValueError(f"ObstacleHalfPlanes: expected points_base {n.shape}, got {p.shape}")
            object.__setattr__(self, "points_base", p)

    @classmethod
    def empty(cls, with_points: bool = False) -> ObstacleHalfPlanes:
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)) if with_points else None)

    @classmethod
    def _trusted(cls, normals_base: NDArray[np.float64], clearances: NDArray[np.float64],
                 points_base: NDArray[np.float64] | None) -> ObstacleHalfPlanes:
        """Construction without the checks, for float arrays of the right shapes (the 500 Hz path)."""
        hp = object.__new__(cls)
        object.__setattr__(hp, "normals_base", normals_base)
        object.__setattr__(hp, "clearances", clearances)
        object.__setattr__(hp, "points_base", points_base)
        return hp

    def __len__(self) -> int:
        return int(self.clearances.shape[0])


def footprint_world(footprint_base: ArrayLike, base_pose: ArrayLike) -> NDArray[np.float64]:
    """The footprint polygon ``(M, 2)`` in the world for the base at `base_pose` = (x, y, yaw) (m, m, rad)."""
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

    Keeps the last candidate set (see the module docstring), so an instance is not thread-safe.
    """

    def __init__(self, walls_world: ArrayLike, footprint_base: ArrayLike,
                 near_distance: float = DEFAULT_NEAR_DISTANCE, margin: float = 0.0) -> None:
        if not (isinstance(near_distance, (int, float)) and math.isfinite(near_distance) and near_distance > 0):
            raise ValueError(f"near_distance: expected a positive finite distance in m, got {near_distance!r}")
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and 0.0 <= margin < near_distance):
            raise ValueError(f"margin: expected a distance in m in [0, near_distance), got {margin!r}")
        self.near_distance = float(near_distance)
        self.margin = float(margin)
        self.walls_world: NDArray[np.float64] = np.array(_as_segments(walls_world, "walls_world"), dtype=float)
        self.walls_world.setflags(write=False)
        self.footprint = ConvexPolygon(footprint_base, "footprint_base")
        self._proximity = PolygonSegmentProximity(self.footprint, self.walls_world)
        # every footprint point lies within this radius of the base origin
        self._radius = float(np.max(np.hypot(self.footprint.vertices[:, 0], self.footprint.vertices[:, 1])))
        self._candidates_at: tuple[float, float] | None = None
        self._candidate_rows: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._candidate_walls: NDArray[np.float64] = self.walls_world
        self._candidates: PolygonSegmentProximity | None = None

    def halfplanes(self, base_pose: ArrayLike, with_points: bool = False) -> ObstacleHalfPlanes:
        """The half-planes of the walls near the footprint at `base_pose` = (x, y, yaw) in the world (m, m, rad).

        With `with_points` they also carry the footprint's closest points (`ObstacleHalfPlanes.points_base`).
        """
        pose = _pose(base_pose)
        return self._halfplanes(float(pose[0]), float(pose[1]), float(pose[2]), with_points)

    def _update_candidates(self, x: float, y: float) -> None:
        """The walls that can come within `near_distance` while the base stays within `PREFILTER_MARGIN` of (x, y)."""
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

    def _halfplanes(self, x: float, y: float, yaw: float, with_points: bool = False) -> ObstacleHalfPlanes:
        """`halfplanes` for a pose already known to be three finite floats (the 500 Hz path)."""
        at = self._candidates_at
        if at is None or (x - at[0]) ** 2 + (y - at[1]) ** 2 > PREFILTER_MARGIN**2:
            self._update_candidates(x, y)
        proximity = self._candidates
        if proximity is None:
            return ObstacleHalfPlanes.empty(with_points)
        solved = proximity._solve(x, y, yaw, with_points)
        g, distance, overlap = solved[0], solved[1], solved[2]
        # a few candidate walls: plain Python is cheaper than numpy calls for the bookkeeping
        near_distance = self.near_distance
        near: list[int] = []
        clearances: list[float] = []
        normals: list[tuple[float, float]] = []
        touching: list[int] = []
        for i, (d, o, gi) in enumerate(zip(distance.tolist(), overlap.tolist(), g.tolist())):
            h = 0.0 if o else d
            if h > near_distance:
                continue
            if h <= DIRECTION_EPS:  # the closest points coincide: no direction from them
                touching.append(len(near))
                normals.append((0.0, 0.0))
            else:
                normals.append((gi.real / h, gi.imag / h))
            near.append(i)
            clearances.append(h)
        if not near:
            return ObstacleHalfPlanes.empty(with_points)
        normals_base = np.array(normals)
        if touching:
            walls = self._candidate_walls[[near[k] for k in touching]]
            c, s = math.cos(yaw), math.sin(yaw)
            to_base = np.array([[c, -s], [s, c]])  # row form of R^T (p - t)
            position = np.array([x, y])
            start, end = (walls[:, 0] - position) @ to_base, (walls[:, 1] - position) @ to_base
            normals_base[touching] = self.footprint.escape_directions(start, end)
        if not with_points:
            return ObstacleHalfPlanes._trusted(normals_base, self._reduced(clearances), None)
        return self._all_pairs(proximity, x, y, yaw, near, normals_base, clearances, solved[3][near])

    def _reduced(self, clearances: list[float]) -> NDArray[np.float64]:
        """Clearances less the safety margin, never below 0 (zero stays feasible)."""
        h = np.array(clearances)
        if self.margin > 0.0:
            np.maximum(h - self.margin, 0.0, out=h)
        return h

    def _all_pairs(self, proximity: PolygonSegmentProximity, x: float, y: float, yaw: float, near: list[int],
                   normals_base: NDArray[np.float64], clearances: list[float],
                   points_base: NDArray[np.float64]) -> ObstacleHalfPlanes:
        """Rotation-aware rows for every pair that can become a wall's closest pair.

        One row at the closest point does not bound a turn: with an edge nearly parallel to a wall
        both its corners are (almost) closest, and turning about one swings the other in. So each
        near wall gets a row for every footprint vertex and for each wall end's closest footprint
        point within the near distance (the wall's distance is the least of these pairs',
        `PolygonSegmentProximity._solve_pairs`); a touching or overlapping wall keeps its single
        escape row.
        """
        g_vertex, g_end, p_end, overlap = proximity._solve_pairs(x, y, yaw)
        near_distance = self.near_distance
        vertices = self.footprint.vertices.tolist()
        normals: list[tuple[float, float]] = []
        hs: list[float] = []
        points: list[tuple[float, float]] = []
        for k, i in enumerate(near):
            if clearances[k] <= DIRECTION_EPS or overlap[i]:
                normals.append((float(normals_base[k, 0]), float(normals_base[k, 1])))
                hs.append(clearances[k])
                points.append((float(points_base[k, 0]), float(points_base[k, 1])))
                continue
            for g, p in zip(g_vertex[i].tolist() + g_end[i].tolist(), vertices + [(c.real, c.imag) for c in p_end[i].tolist()]):
                d = abs(g)
                if DIRECTION_EPS < d <= near_distance:
                    normals.append((g.real / d, g.imag / d))
                    hs.append(d)
                    points.append((float(p[0]), float(p[1])))
        return ObstacleHalfPlanes._trusted(np.array(normals).reshape(-1, 2), self._reduced(hs),
                                           np.array(points).reshape(-1, 2))


def obstacle_halfplanes(walls_world: ArrayLike, footprint_base: ArrayLike, base_pose: ArrayLike,
                        near_distance: float = DEFAULT_NEAR_DISTANCE, with_points: bool = False) -> ObstacleHalfPlanes:
    """One-off `WallObstacles(walls_world, footprint_base, near_distance).halfplanes(base_pose, with_points)`."""
    return WallObstacles(walls_world, footprint_base, near_distance).halfplanes(base_pose, with_points)


@dataclass(frozen=True)
class CapsuleHalfPlanes:
    r"""The QP's rows for robot parts beyond the footprint: :math:`a_k \cdot u \ge -\kappa h_k`.

    Attributes:
        rates: ``(k, 9)`` :math:`a_k = n_k^\top J_{P_k}`: how fast (m/s per unit u) the command
            moves the part's closest point :math:`P_k` away from wall k's, along the normal.
        clearances: ``(k,)`` :math:`h_k` >= 0, m: the capsule's distance to the wall less its radius.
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
    def _trusted(cls, rates: NDArray[np.float64], clearances: NDArray[np.float64], capsule: NDArray[np.intp],
                 wall: NDArray[np.intp]) -> CapsuleHalfPlanes:
        """Construction without the checks, for arrays of the right shapes and types (the 500 Hz path)."""
        hp = object.__new__(cls)
        object.__setattr__(hp, "rates", rates)
        object.__setattr__(hp, "clearances", clearances)
        object.__setattr__(hp, "capsule", capsule)
        object.__setattr__(hp, "wall", wall)
        return hp

    def __len__(self) -> int:
        return int(self.clearances.shape[0])


_EMPTY_CAPSULE_ROWS = CapsuleHalfPlanes(np.zeros((0, 9)), np.zeros(0), np.zeros(0, dtype=np.intp),
                                        np.zeros(0, dtype=np.intp))
for _a in (_EMPTY_CAPSULE_ROWS.rates, _EMPTY_CAPSULE_ROWS.clearances, _EMPTY_CAPSULE_ROWS.capsule,
           _EMPTY_CAPSULE_ROWS.wall):
    _a.setflags(write=False)


class CapsuleObstacles:
    """Fixed world walls against moving robot capsules; `halfplanes(...)` every tick (module docstring).

    Args:
        walls_world: ``(N, 2, 2)`` wall segments in the world, m (N may be 0); finite.
        near_distance: walls farther than this from a capsule (m, after its radius) get no row.

    Per tick only candidate walls are computed: those within `near_distance` + R + 2
    `PREFILTER_MARGIN` of the base centre where they were looked up, R the capsules' reach (the
    farthest capsule point from the base centre, plus its radius) then. They are looked up again
    when the base has moved `PREFILTER_MARGIN` or the reach has grown by it, so every wall within
    `near_distance` of a capsule is a candidate. Keeps that state: not thread-safe.
    """

    def __init__(self, walls_world: ArrayLike, near_distance: float = DEFAULT_NEAR_DISTANCE) -> None:
        if not (isinstance(near_distance, (int, float)) and math.isfinite(near_distance) and near_distance > 0):
            raise ValueError(f"near_distance: expected a positive finite distance in m, got {near_distance!r}")
        self.near_distance = float(near_distance)
        walls = np.array(_as_segments(walls_world, "walls_world"), dtype=float)
        if not np.all(np.isfinite(walls)):
            raise ValueError("walls_world: non-finite wall coordinates")
        self.walls_world = walls
        self.walls_world.setflags(write=False)
        self._w0_all = walls[:, 0, 0] + 1j * walls[:, 0, 1]  # (N,) wall starts, complex x + iy
        self._dw_all = (walls[:, 1, 0] - walls[:, 0, 0]) + 1j * (walls[:, 1, 1] - walls[:, 0, 1])
        len2 = (self._dw_all * self._dw_all.conj()).real
        self._inv_len2_all = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
        length = np.sqrt(len2)
        # unit normal of each wall (left of its direction); a zero-length wall has none
        self._normal_all = np.divide(1j * self._dw_all, length, out=np.zeros_like(self._dw_all), where=length > 0)
        self._at: tuple[float, float, float] | None = None  # (x, y, reach) of the last lookup
        self._walls: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._params: dict[int, NDArray[np.float64]] = {}

    def halfplanes(self, kinematics, radius: ArrayLike, base_xy: ArrayLike) -> CapsuleHalfPlanes:
        """The rows for capsules at `kinematics` (`proact.robot.model.CapsuleKinematics`) with radii
        `radius` (m,), the base centre at `base_xy` (world, m) giving the robot's side of a wall."""
        r = np.asarray(radius, dtype=float).reshape(-1)
        m = r.shape[0]
        start, end = np.asarray(kinematics.start_world, dtype=float), np.asarray(kinematics.end_world, dtype=float)
        J_start, J_end = np.asarray(kinematics.J_start, dtype=float), np.asarray(kinematics.J_end, dtype=float)
        if start.shape != (m, 3) or end.shape != (m, 3) or J_start.shape != (m, 2, 9) or J_end.shape != (m, 2, 9):
            raise ValueError(f"CapsuleObstacles.halfplanes: kinematics do not match {m} radii")
        bx, by = (float(v) for v in np.asarray(base_xy, dtype=float).reshape(2))
        return self._halfplanes(np.concatenate((start, end)), np.concatenate((J_start, J_end)), r, bx, by)

    def _candidates(self, bx: float, by: float, reach: float) -> None:
        """Look up the walls that can come within `near_distance` of a capsule (class docstring)."""
        self._at = (bx, by, reach)
        base = complex(bx, by)
        w0, dw = self._w0_all, self._dw_all
        t = np.clip(((base - w0) * dw.conj()).real * self._inv_len2_all, 0.0, 1.0)
        bound = self.near_distance + reach + 2.0 * PREFILTER_MARGIN + _PREFILTER_SLACK
        walls = np.flatnonzero(np.abs(base - (w0 + t * dw)) <= bound)
        self._walls = walls
        self._w0, self._dw = w0[walls], dw[walls]
        self._inv_len2, self._normal = self._inv_len2_all[walls], self._normal_all[walls]
        self._ends = np.concatenate((self._w0, self._w0 + self._dw))  # (2n,): starts, then ends
        self._dw_scaled = self._dw.conj() * self._inv_len2  # conj(dw) / |dw|²
        self._params = {}

    def _halfplanes(self, position: NDArray[np.float64], J: NDArray[np.float64], radius: NDArray[np.float64],
                    bx: float, by: float) -> CapsuleHalfPlanes:
        """`halfplanes` from the stacked end points (2m, 3) (starts, then ends) and their planar
        Jacobians (2m, 2, 9) (the 500 Hz path, `RobotModel._capsule_points`). Non-finite input gives
        non-finite rows (reported by the QP), never an exception.

        All capsule-wall pairs at once, in complex numbers x + iy: the closest pair of two disjoint
        segments is the best of the four end-point-to-segment pairs (each capsule end against the
        wall, each wall end against the capsule's axis), and an axis crossing a wall is at distance
        0 there (each segment's ends on opposite sides of the other, from the same products).
        ~45 numpy calls for any number of pairs: numpy's fixed cost per call is most of the time.
        """
        m = radius.shape[0]
        if m == 0 or self.walls_world.shape[0] == 0:
            return _EMPTY_CAPSULE_ROWS
        P = position[:, 0] + 1j * position[:, 1]  # (2m,)
        base = complex(bx, by)
        near_plus_radius = self.near_distance + radius[:, None]
        reach = float(np.abs(P - base).max() + near_plus_radius.max()) - self.near_distance  # NaN stays NaN
        if not (math.isfinite(reach) and math.isfinite(bx + by)):
            return CapsuleHalfPlanes._trusted(np.full((1, 9), np.nan), np.full(1, np.nan),
                                              np.zeros(1, dtype=np.intp), np.zeros(1, dtype=np.intp))
        at = self._at
        if at is None or (bx - at[0]) ** 2 + (by - at[1]) ** 2 > PREFILTER_MARGIN**2 or reach > at[2] + PREFILTER_MARGIN:
            self._candidates(bx, by, reach)
        n = self._walls.shape[0]
        if n == 0:
            return _EMPTY_CAPSULE_ROWS
        w0, dw = self._w0, self._dw
        s = P[:m]
        d = P[m:] - s  # axis directions
        len2 = (d * d.conj()).real
        # capsule ends (2m) against the walls (n): from the wall's closest point to the end
        rel = P[:, None] - w0
        z = rel * self._dw_scaled  # ((p - w0)·dw + i (dw × (p - w0))) / |dw|²: along the wall, and its side
        t = np.minimum(np.maximum(z.real, 0.0), 1.0)
        g_ends = rel - t * dw
        # wall ends (2n) against the axes (m): from the end to the axis's closest point, and where
        # (a zero-length axis, a vertical one or a sphere, has u = 0 exactly: 0 · (1/tiny) = 0)
        rel_w = self._ends - s[:, None]  # (m, 2n)
        z_w = rel_w * (d.conj() / np.maximum(len2, 1e-300))[:, None]  # along the axis, and the side of it
        u = np.minimum(np.maximum(z_w.real, 0.0), 1.0)
        g_walls = u * d[:, None] - rel_w
        # candidates (4, m, n): axis start, axis end, wall start, wall end
        g = np.concatenate((g_ends.reshape(2, m, n), g_walls.reshape(m, 2, n).transpose(1, 0, 2)))
        dist = np.abs(g)
        best = dist.argmin(axis=0)
        closest = dist.min(axis=0)
        ci, wi = np.nonzero(closest <= near_plus_radius)
        if ci.size == 0:
            return _EMPTY_CAPSULE_ROWS
        params = self._params.get(m)
        if params is None:  # the axis parameter of the candidates: 0 and 1 for the axis ends
            params = self._params[m] = np.zeros((4, m, n))
            params[1] = 1.0
        params[2:] = u.reshape(m, 2, n).transpose(1, 0, 2)
        k = best[ci, wi]
        gk = g[k, ci, wi]
        param = params[k, ci, wi]
        dk = closest[ci, wi]
        # crossing: the wall's ends on opposite sides of the axis and the axis's ends on opposite
        # sides of the wall (the sides are the imaginary parts above, each scaled by a positive
        # factor); then the distance is 0 at the crossing, at axis parameter o_s / (o_s - o_e)
        side_w, side = z_w.imag, z.imag
        crossing = ((side_w[:, :n] * side_w[:, n:] < 0.0) & (side[:m] * side[m:] < 0.0))[ci, wi]
        if crossing.any():
            o_s, o_e = z.imag[ci[crossing], wi[crossing]], z.imag[ci[crossing] + m, wi[crossing]]
            dk[crossing] = 0.0
            param[crossing] = o_s / (o_s - o_e)
        h = np.maximum(dk - radius[ci], 0.0)
        normal = gk / np.maximum(dk, DIRECTION_EPS)
        if dk.min() <= DIRECTION_EPS:
            # touching: the wall's normal on the base's side (a zero-length wall: from it toward the base)
            touching = dk <= DIRECTION_EPS
            nw = self._normal[wi[touching]]
            to_base = base - w0[wi[touching]]
            flipped = np.where((nw.conj() * to_base).real < 0.0, -nw, nw)
            toward = to_base / np.where(to_base != 0.0, np.abs(to_base), 1.0)
            normal[touching] = np.where(nw != 0.0, flipped, toward)
        # the rate n·J_P at the constrained axis point (J is affine in it)
        Js = J[ci]
        Jp = Js + param[:, None, None] * (J[ci + m] - Js)
        rates = (normal.view(np.float64).reshape(-1, 1, 2) @ Jp)[:, 0]  # (n_x, n_y) · J_P
        return CapsuleHalfPlanes._trusted(rates, h, ci, self._walls[wi])
