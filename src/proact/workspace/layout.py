"""The workspace model: a room outline, obstacles and thin walls as 2-D line segments, the object's
start and goal poses, and (optionally) a reference path.

The paper represents "workspace boundaries and obstacles as collections of line segments"
(§IV-B, eq. qp-obstacles); `Workspace.walls` is that collection, ``(N, 2, 2)`` in metres in the
``world`` frame. Files may give obstacles as rectangles or polygons; they are converted to their
edge segments, and the polygons are kept so that "inside an obstacle" is well defined.

Layout files (reading, writing, the built-in layouts) are `proact.workspace.layout_files`.
Every validation error names the source and the field, as a `ConfigError`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Point, Polygon

from proact.errors import ConfigError, InputError
from proact.geometry.polyline import (
    closest_points_on_segments,
    polyline_segments,
    segments_min_distance,
)

__all__ = [
    "DEFAULT_CLEARANCE",
    "DEFAULT_PATH_SPACING",
    "MIN_SEGMENT_LENGTH",
    "Pose2D",
    "Workspace",
]

# Object-centre clearance (m) to every wall: the MMO-700 base is 0.75 m wide (half-width 0.375 m,
# ~0.40 m with bumpers) and drives alongside the object's path, plus 0.10 m margin.
DEFAULT_CLEARANCE = 0.5
# Reference paths are 2-D points 0.1 m apart (paper §IV-A, "Training").
DEFAULT_PATH_SPACING = 0.1
# Segments shorter than this (m) are rejected as zero-length.
MIN_SEGMENT_LENGTH = 1e-6


def _readonly(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    arr = np.array(arr, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Pose2D:
    """Planar pose of the object centre in ``world``: position (m) and yaw (rad), the direction
    of travel."""

    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(
                value, (int, float, np.floating, np.integer)
            ):
                raise InputError(f"Pose2D.{name}: expected a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise InputError(f"Pose2D.{name}: must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))

    @property
    def position(self) -> NDArray[np.float64]:
        """``[x, y]`` (m)."""
        return np.array([self.x, self.y])

    @property
    def direction(self) -> NDArray[np.float64]:
        """Unit vector of the direction of travel, ``[cos yaw, sin yaw]``."""
        return np.array([math.cos(self.yaw), math.sin(self.yaw)])

    def to_dict(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "yaw": self.yaw}


def _polygon_edges(vertices: NDArray[np.float64]) -> NDArray[np.float64]:
    """Edges ``(K, 2, 2)`` of the closed polygon with vertices ``(K, 2)``."""
    return np.stack((vertices, np.roll(vertices, -1, axis=0)), axis=1)


def _rectangle_vertices(xmin: float, ymin: float, xmax: float, ymax: float) -> NDArray[np.float64]:
    return np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]], dtype=float)


def _rows_in(
    segments: NDArray[np.float64], others: NDArray[np.float64], atol: float = 1e-12
) -> NDArray[np.bool_]:
    """For each segment ``(N, 2, 2)``, whether `others` ``(M, 2, 2)`` holds it (in either
    direction)."""
    if segments.shape[0] == 0 or others.shape[0] == 0:
        return np.zeros(segments.shape[0], dtype=bool)
    same = np.all(np.abs(segments[:, None] - others[None]) <= atol, axis=(2, 3))
    flipped = np.all(np.abs(segments[:, None] - others[None, :, ::-1]) <= atol, axis=(2, 3))
    return (same | flipped).any(axis=1)


class _Where:
    """Builds error messages that name the source and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, fieldname: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: {fieldname}: {message}")


def _check_polygon(where: _Where, fieldname: str, vertices: NDArray[np.float64]) -> None:
    """A simple polygon with at least 3 distinct vertices and non-zero area."""
    if vertices.ndim != 2 or vertices.shape[1] != 2:
        raise where.error(
            fieldname, f"expected a list of [x, y] vertices, got shape {vertices.shape}"
        )
    if vertices.shape[0] < 3:
        raise where.error(
            fieldname, f"a polygon needs at least 3 vertices, got {vertices.shape[0]}"
        )
    if not np.all(np.isfinite(vertices)):
        raise where.error(fieldname, "contains non-finite values")
    edge_len = np.linalg.norm(np.roll(vertices, -1, axis=0) - vertices, axis=1)
    bad = np.flatnonzero(edge_len < MIN_SEGMENT_LENGTH)
    if bad.size:
        k = int(bad[0])
        raise where.error(
            fieldname,
            f"zero-length edge between vertex {k} {vertices[k].tolist()} and vertex "
            f"{(k + 1) % len(vertices)} (repeat the first vertex at the end is not needed)",
        )
    poly = Polygon(vertices)
    if not poly.is_valid:
        raise where.error(fieldname, f"polygon is not simple ({shapely.is_valid_reason(poly)})")
    if poly.area < MIN_SEGMENT_LENGTH**2:
        raise where.error(fieldname, "polygon has zero area")


@dataclass(frozen=True, eq=False)
class Workspace:
    """A workspace layout (``world`` frame, metres).

    Attributes:
        name: layout name.
        walls: ``(N, 2, 2)`` line segments, boundary and obstacle edges included: what the
            whole-body QP's obstacle constraints and the simulator see. (A workspace made with the
            raw constructor may leave edges out; `all_walls` adds them.)
        start, goal: object-centre poses; yaw is the direction of travel.
        reference_path: ``(M, 2)`` reference path for the object centre, or None (plan one with
            `reference_path_or_plan`).
        bounds: ``(xmin, ymin, xmax, ymax)``; defaults to the bounding box of the boundary (or
            walls).
        description: free text.
        source: file path, ``builtin:NAME``, or "" for a workspace built in code.
        boundary: ``(K, 2)`` room outline polygon, or None: the bounds rectangle is the room.
        obstacles: closed obstacle polygons ``(K_i, 2)``; their interiors are not free space.
        clearance: minimum distance (m) from the object centre to any wall at start and goal, and
            the planner's default route clearance (`DEFAULT_CLEARANCE`).

    Construct from parts with `Workspace.from_geometry` (which assembles `walls`) or load a file
    with `load_workspace`. The constructor validates everything and raises `ConfigError` (a
    ValueError) naming the field.
    """

    name: str
    walls: NDArray[np.float64]
    start: Pose2D
    goal: Pose2D
    reference_path: NDArray[np.float64] | None = None
    bounds: tuple[float, float, float, float] | None = None
    description: str = ""
    source: str = ""
    boundary: NDArray[np.float64] | None = None
    obstacles: tuple[NDArray[np.float64], ...] = field(default_factory=tuple)
    clearance: float = DEFAULT_CLEARANCE

    def __post_init__(self) -> None:
        where = _Where(self.source or f"workspace {self.name!r}")
        if not isinstance(self.name, str) or not self.name.strip():
            raise where.error("name", f"expected a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise where.error("description", f"expected a string, got {self.description!r}")
        for key in ("start", "goal"):
            if not isinstance(getattr(self, key), Pose2D):
                raise where.error(
                    key, f"expected a Pose2D, got {type(getattr(self, key)).__name__}"
                )
        if isinstance(self.clearance, bool) or not isinstance(
            self.clearance, (int, float, np.floating)
        ):
            raise where.error("clearance", f"expected a number, got {self.clearance!r}")
        if not (math.isfinite(self.clearance) and self.clearance >= 0):
            raise where.error(
                "clearance", f"must be a finite number >= 0 m, got {self.clearance!r}"
            )
        object.__setattr__(self, "clearance", float(self.clearance))

        walls = np.asarray(self.walls, dtype=float)
        if walls.size == 0:
            walls = np.zeros((0, 2, 2))
        if walls.ndim != 3 or walls.shape[1:] != (2, 2):
            raise where.error(
                "walls", f"expected an (N, 2, 2) array of segments, got shape {walls.shape}"
            )
        if not np.all(np.isfinite(walls)):
            raise where.error("walls", "contains non-finite values")
        seg_len = np.linalg.norm(walls[:, 1] - walls[:, 0], axis=1)
        bad = np.flatnonzero(seg_len < MIN_SEGMENT_LENGTH)
        if bad.size:
            raise where.error(
                f"walls[{int(bad[0])}]", f"zero-length segment {walls[bad[0]].tolist()}"
            )
        object.__setattr__(self, "walls", _readonly(walls))

        if self.boundary is not None:
            boundary = np.asarray(self.boundary, dtype=float)
            _check_polygon(where, "boundary", boundary)
            object.__setattr__(self, "boundary", _readonly(boundary))
        obstacles = []
        for i, obs in enumerate(self.obstacles):
            arr = np.asarray(obs, dtype=float)
            _check_polygon(where, f"obstacles[{i}]", arr)
            obstacles.append(_readonly(arr))
        object.__setattr__(self, "obstacles", tuple(obstacles))

        if self.bounds is None:
            pts = self.boundary if self.boundary is not None else walls.reshape(-1, 2)
            if pts.shape[0] == 0:
                raise where.error(
                    "bounds", "no boundary and no walls: the workspace extent is unknown"
                )
            bounds = (*pts.min(axis=0), *pts.max(axis=0))
        else:
            try:
                bounds = tuple(float(v) for v in self.bounds)
            except (TypeError, ValueError):
                bounds = ()
            if len(bounds) != 4 or not all(math.isfinite(v) for v in bounds):
                raise where.error(
                    "bounds",
                    f"expected 4 finite numbers (xmin, ymin, xmax, ymax), got {self.bounds!r}",
                )
        if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
            raise where.error("bounds", f"expected xmin < xmax and ymin < ymax, got {bounds}")
        object.__setattr__(self, "bounds", tuple(float(v) for v in bounds))

        region = self.region()
        for i, obs in enumerate(self.obstacles):
            if not region.intersects(Polygon(obs)):
                raise where.error(f"obstacles[{i}]", "lies entirely outside the boundary")

        if self.reference_path is not None:
            path = np.asarray(self.reference_path, dtype=float)
            if path.ndim != 2 or path.shape[1] != 2:
                raise where.error(
                    "reference_path", f"expected a list of [x, y] points, got shape {path.shape}"
                )
            if path.shape[0] < 2:
                raise where.error("reference_path", f"needs at least 2 points, got {path.shape[0]}")
            if not np.all(np.isfinite(path)):
                raise where.error("reference_path", "contains non-finite values")
            if np.linalg.norm(np.diff(path, axis=0), axis=1).sum() < MIN_SEGMENT_LENGTH:
                raise where.error("reference_path", "has zero length (all points coincide)")
            all_walls = self.all_walls
            if all_walls.shape[0]:
                d = segments_min_distance(polyline_segments(path), all_walls)
                hit = np.argwhere(d <= 0.0)
                if hit.size:
                    k, w = (int(v) for v in hit[0])
                    raise where.error(
                        "reference_path",
                        f"segment {k} {path[k].tolist()} -> {path[k + 1].tolist()} crosses wall "
                        f"{all_walls[w].tolist()}",
                    )
            object.__setattr__(self, "reference_path", _readonly(path))

        for key in ("start", "goal"):
            self._check_pose(where, key, getattr(self, key), region)

    # ----------------------------------------------------------------------------- geometry

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """`bounds` as the constructor set it: ``(xmin, ymin, xmax, ymax)``, never None."""
        if self.bounds is None:
            raise RuntimeError(f"workspace {self.name!r}: bounds unset after construction")
        return self.bounds

    def _outline_edges(self) -> NDArray[np.float64]:
        """Edges of the room outline (boundary or bounds rectangle) and of every obstacle."""
        region = self.boundary if self.boundary is not None else _rectangle_vertices(*self.extent)
        return np.concatenate(
            [_polygon_edges(region), *(_polygon_edges(o) for o in self.obstacles)]
        )

    @functools.cached_property
    def all_walls(self) -> NDArray[np.float64]:
        """`walls` plus any boundary or obstacle edge missing from it: every segment that bounds
        free space.

        Equal to `walls` for layouts loaded from files or built with `from_geometry`.
        """
        edges = self._outline_edges()
        missing = edges[~_rows_in(edges, self.walls)]
        return _readonly(np.concatenate((self.walls, missing))) if missing.size else self.walls

    def region(self) -> Polygon:
        """The room as a shapely polygon: the boundary, or the bounds rectangle."""
        if self.boundary is not None:
            return Polygon(self.boundary)
        return Polygon(_rectangle_vertices(*self.extent))

    def obstacle_polygons(self) -> list[Polygon]:
        """The obstacles as shapely polygons."""
        return [Polygon(obs) for obs in self.obstacles]

    def wall_distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """Distance (m) from each point ``(K, 2)`` to the nearest wall segment, boundary and
        obstacle edges included."""
        segs = self.all_walls
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if segs.shape[0] == 0:
            return np.full(pts.shape[0], np.inf)
        _, dist, _ = closest_points_on_segments(pts, segs)
        return dist.min(axis=1)

    def _check_pose(self, where: _Where, key: str, pose: Pose2D, region: Polygon) -> None:
        p = Point(pose.x, pose.y)
        if not region.contains(p):
            raise where.error(key, f"position ({pose.x:g}, {pose.y:g}) is outside the boundary")
        for i, obs in enumerate(self.obstacle_polygons()):
            if obs.intersects(p):
                raise where.error(
                    key, f"position ({pose.x:g}, {pose.y:g}) is inside obstacles[{i}]"
                )
        d = float(self.wall_distance(pose.position)[0])
        if d < self.clearance:
            raise where.error(
                key,
                f"position ({pose.x:g}, {pose.y:g}) is {d:.3f} m from the nearest wall, closer "
                f"than the clearance {self.clearance:g} m",
            )

    # ----------------------------------------------------------------------------- construction

    @classmethod
    def from_geometry(
        cls,
        name: str,
        boundary: ArrayLike,
        start: Pose2D,
        goal: Pose2D,
        obstacles: Sequence[ArrayLike] = (),
        walls: ArrayLike | None = None,
        reference_path: ArrayLike | None = None,
        description: str = "",
        source: str = "",
        clearance: float = DEFAULT_CLEARANCE,
    ) -> Workspace:
        """Build a workspace from its room outline, obstacle polygons and extra thin walls.

        `walls` of the result = boundary edges, then each obstacle's edges, then the extra walls.
        """
        where = _Where(source or f"workspace {name!r}")
        boundary_arr = np.asarray(boundary, dtype=float)
        _check_polygon(where, "boundary", boundary_arr)
        obstacle_arrs = []
        for i, obs in enumerate(obstacles):
            arr = np.asarray(obs, dtype=float)
            _check_polygon(where, f"obstacles[{i}]", arr)
            obstacle_arrs.append(arr)
        extra = (
            np.zeros((0, 2, 2))
            if walls is None
            else np.asarray(walls, dtype=float).reshape(-1, 2, 2)
        )
        all_walls = np.concatenate(
            [_polygon_edges(boundary_arr), *(_polygon_edges(o) for o in obstacle_arrs), extra]
        )
        return cls(
            name=name,
            walls=all_walls,
            start=start,
            goal=goal,
            reference_path=None
            if reference_path is None
            else np.asarray(reference_path, dtype=float),
            description=description,
            source=source,
            boundary=boundary_arr,
            obstacles=tuple(obstacle_arrs),
            clearance=clearance,
        )

    def with_reference_path(self, path: ArrayLike | None) -> Workspace:
        """A copy with `path` ``(M, 2)`` as the reference path (validated), or None to drop it."""
        return dataclasses.replace(
            self, reference_path=None if path is None else np.asarray(path, dtype=float)
        )

    def reversed(self) -> Workspace:
        """The same room travelled the other way: ``<name>_reverse``, start and goal swapped with
        their yaw turned by pi (yaw is the direction of travel), the reference path reversed.

        Demonstrations use it to have every turn of a layout in both directions and both start and
        goal orientations (`proact.sim.generate`)."""
        flip = lambda p: Pose2D(p.x, p.y, math.atan2(-math.sin(p.yaw), -math.cos(p.yaw)))  # noqa: E731
        path = None if self.reference_path is None else self.reference_path[::-1].copy()
        return dataclasses.replace(
            self,
            name=f"{self.name}_reverse",
            start=flip(self.goal),
            goal=flip(self.start),
            reference_path=path,
            description=f"{self.description} (travelled in reverse)".strip(),
        )

    def reference_path_or_plan(self, **planner_kwargs: Any) -> NDArray[np.float64]:
        """The layout's reference path, or a path planned by
        `proact.workspace.planner.plan_reference_path`.

        Keyword arguments go to the planner (e.g. ``clearance``, ``spacing``); they are ignored
        when the layout has a reference path. Planning takes well under a second for the built-in
        layouts; callers in loops should keep the result (``ws.with_reference_path(...)``).
        """
        if self.reference_path is not None:
            return self.reference_path
        from proact.workspace.planner import plan_reference_path  # planner imports this module

        return plan_reference_path(self, **planner_kwargs)

    # ----------------------------------------------------------------------------- serialisation

    def extra_walls(self) -> NDArray[np.float64]:
        """The walls that are not edges of the boundary or of an obstacle (the file's ``walls``
        key)."""
        return self.walls[~_rows_in(self.walls, self._outline_edges())].copy()

    def to_dict(self) -> dict[str, Any]:
        """The file form (schema in ``docs/workspaces.md``), plain Python types."""
        boundary = self.boundary if self.boundary is not None else _rectangle_vertices(*self.extent)
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        out["clearance"] = self.clearance
        out["boundary"] = {"polygon": boundary.tolist()}
        if self.obstacles:
            out["obstacles"] = [{"polygon": obs.tolist()} for obs in self.obstacles]
        extra = self.extra_walls()
        if extra.shape[0]:
            out["walls"] = extra.tolist()
        out["start"] = self.start.to_dict()
        out["goal"] = self.goal.to_dict()
        if self.reference_path is not None:
            out["reference_path"] = self.reference_path.tolist()
        return out
