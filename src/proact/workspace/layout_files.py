"""Layout files: reading and writing workspaces (YAML or JSON) and the built-in layouts.

File schema: ``docs/workspaces.md``. Every validation error is a `ConfigError` that names the file
and the field, e.g. ``layout.yaml: obstacles[1].rectangle.xmax: expected a number, got 'abc'``.
`builtin_workspace` gives the layouts shipped in ``proact/workspace/builtin``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from proact import io_atomic
from proact.config_files import read_mapping_file
from proact.errors import ConfigError, InputError
from proact.geometry.polyline import fillet
from proact.workspace.layout import (
    DEFAULT_CLEARANCE,
    DEFAULT_PATH_SPACING,
    MIN_SEGMENT_LENGTH,
    Pose2D,
    Workspace,
    _check_polygon,
    _rectangle_vertices,
    _Where,
)

__all__ = [
    "builtin_workspace",
    "list_builtin_workspaces",
    "load_workspace",
    "parse_workspace",
    "save_workspace",
]

_TOP_KEYS = (
    "name",
    "description",
    "clearance",
    "boundary",
    "obstacles",
    "walls",
    "start",
    "goal",
    "reference_path",
)
_SHAPE_KEYS = ("rectangle", "polygon")
_RECT_KEYS = ("xmin", "ymin", "xmax", "ymax")
_POSE_KEYS = ("x", "y", "yaw", "yaw_deg")
_PATH_KEYS = ("waypoints", "corner_radius", "spacing")


def _number(where: _Where, fieldname: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise where.error(fieldname, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise where.error(fieldname, f"must be finite, got {value!r}")
    return float(value)


def _mapping(
    where: _Where, fieldname: str, value: Any, allowed: tuple[str, ...], required: tuple[str, ...]
) -> Mapping:
    if not isinstance(value, Mapping):
        raise where.error(
            fieldname, f"expected a mapping with keys {list(allowed)}, got {type(value).__name__}"
        )
    unknown = [k for k in value if k not in allowed]
    if unknown:
        raise where.error(fieldname, f"unknown key(s) {unknown}; allowed keys are {list(allowed)}")
    missing = [k for k in required if k not in value]
    if missing:
        raise where.error(fieldname, f"missing required key(s) {missing}")
    return value


def _points(where: _Where, fieldname: str, value: Any, min_points: int) -> NDArray[np.float64]:
    if not isinstance(value, (list, tuple)):
        raise where.error(
            fieldname, f"expected a list of [x, y] points, got {type(value).__name__}"
        )
    out = []
    for i, item in enumerate(value):
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise where.error(f"{fieldname}[{i}]", f"expected a point [x, y], got {item!r}")
        out.append([_number(where, f"{fieldname}[{i}][{j}]", v) for j, v in enumerate(item)])
    if len(out) < min_points:
        raise where.error(fieldname, f"needs at least {min_points} points, got {len(out)}")
    return np.array(out, dtype=float).reshape(-1, 2)


def _shape(where: _Where, fieldname: str, value: Any) -> NDArray[np.float64]:
    item = _mapping(where, fieldname, value, _SHAPE_KEYS, ())
    if len(item) != 1:
        raise where.error(
            fieldname, f"expected exactly one of {list(_SHAPE_KEYS)}, got {list(item)}"
        )
    if "rectangle" in item:
        sub = f"{fieldname}.rectangle"
        rect = _mapping(where, sub, item["rectangle"], _RECT_KEYS, _RECT_KEYS)
        xmin, ymin, xmax, ymax = (_number(where, f"{sub}.{k}", rect[k]) for k in _RECT_KEYS)
        if not xmax > xmin:
            raise where.error(f"{sub}.xmax", f"must be greater than xmin ({xmin:g}), got {xmax:g}")
        if not ymax > ymin:
            raise where.error(f"{sub}.ymax", f"must be greater than ymin ({ymin:g}), got {ymax:g}")
        return _rectangle_vertices(xmin, ymin, xmax, ymax)
    sub = f"{fieldname}.polygon"
    vertices = _points(where, sub, item["polygon"], min_points=3)
    _check_polygon(where, sub, vertices)
    return vertices


def _pose(where: _Where, fieldname: str, value: Any) -> Pose2D:
    item = _mapping(where, fieldname, value, _POSE_KEYS, ("x", "y"))
    if ("yaw" in item) == ("yaw_deg" in item):
        raise where.error(fieldname, "give exactly one of 'yaw' (rad) and 'yaw_deg' (degrees)")
    if "yaw" in item:
        yaw = _number(where, f"{fieldname}.yaw", item["yaw"])
    else:
        yaw = math.radians(_number(where, f"{fieldname}.yaw_deg", item["yaw_deg"]))
    return Pose2D(
        _number(where, f"{fieldname}.x", item["x"]),
        _number(where, f"{fieldname}.y", item["y"]),
        yaw,
    )


def _reference_path(where: _Where, value: Any) -> NDArray[np.float64]:
    if isinstance(value, Mapping):
        item = _mapping(where, "reference_path", value, _PATH_KEYS, ("waypoints",))
        waypoints = _points(where, "reference_path.waypoints", item["waypoints"], min_points=2)
        radius = _number(where, "reference_path.corner_radius", item.get("corner_radius", 0.0))
        spacing = _number(
            where, "reference_path.spacing", item.get("spacing", DEFAULT_PATH_SPACING)
        )
        if radius < 0:
            raise where.error("reference_path.corner_radius", f"must be >= 0 m, got {radius:g}")
        if spacing <= 0:
            raise where.error("reference_path.spacing", f"must be > 0 m, got {spacing:g}")
        try:
            return fillet(waypoints, radius, spacing)
        except ValueError as exc:
            raise where.error("reference_path.waypoints", str(exc)) from None
    return _points(where, "reference_path", value, min_points=2)


def parse_workspace(data: Any, source: str = "") -> Workspace:
    """Validate a file's parsed content (a mapping, schema in ``docs/workspaces.md``) into a
    `Workspace`."""
    where = _Where(source or "<workspace>")
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{where.source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        raise ConfigError(
            f"{where.source}: unknown key(s) {unknown}; allowed keys are {list(_TOP_KEYS)}"
        )
    missing = [k for k in ("name", "boundary", "start", "goal") if k not in data]
    if missing:
        raise ConfigError(f"{where.source}: missing required key(s) {missing}")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise where.error("name", f"expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise where.error("description", f"expected a string, got {description!r}")
    clearance = _number(where, "clearance", data.get("clearance", DEFAULT_CLEARANCE))
    if clearance < 0:
        raise where.error("clearance", f"must be >= 0 m, got {clearance:g}")
    boundary = _shape(where, "boundary", data["boundary"])
    obstacles_raw = data.get("obstacles", []) or []
    if not isinstance(obstacles_raw, list):
        raise where.error("obstacles", f"expected a list, got {type(obstacles_raw).__name__}")
    obstacles = [_shape(where, f"obstacles[{i}]", item) for i, item in enumerate(obstacles_raw)]
    walls_raw = data.get("walls", []) or []
    if not isinstance(walls_raw, list):
        raise where.error(
            "walls",
            f"expected a list of segments [[x0, y0], [x1, y1]], got {type(walls_raw).__name__}",
        )
    walls = []
    for i, seg in enumerate(walls_raw):
        pts = _points(where, f"walls[{i}]", seg, min_points=2)
        if pts.shape[0] != 2:
            raise where.error(f"walls[{i}]", f"a segment has exactly 2 points, got {pts.shape[0]}")
        if np.linalg.norm(pts[1] - pts[0]) < MIN_SEGMENT_LENGTH:
            raise where.error(f"walls[{i}]", f"zero-length segment {pts.tolist()}")
        walls.append(pts)
    start = _pose(where, "start", data["start"])
    goal = _pose(where, "goal", data["goal"])
    path = (
        None
        if data.get("reference_path") is None
        else _reference_path(where, data["reference_path"])
    )
    return Workspace.from_geometry(
        name=name,
        boundary=boundary,
        start=start,
        goal=goal,
        obstacles=obstacles,
        walls=np.array(walls).reshape(-1, 2, 2),
        reference_path=path,
        description=description,
        source=source,
        clearance=clearance,
    )


def load_workspace(path: str | Path) -> Workspace:
    """Load and validate a workspace file (``.yaml``/``.yml`` or ``.json``)."""
    return parse_workspace(read_mapping_file(path, "workspace file"), source=str(path))


def save_workspace(ws: Workspace, path: str | Path) -> None:
    """Write `ws` atomically as YAML, or JSON when `path` ends in ``.json``."""
    p = Path(path)
    data = ws.to_dict()
    if p.suffix.lower() == ".json":
        text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    else:
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    io_atomic.write_text(p, text)


def _builtin_dir() -> Any:
    return resources.files("proact.workspace").joinpath("builtin")


def list_builtin_workspaces() -> list[str]:
    """Names of the layouts shipped in ``proact/workspace/builtin``."""
    return sorted(
        f.name[: -len(".yaml")] for f in _builtin_dir().iterdir() if f.name.endswith(".yaml")
    )


def builtin_workspace(name: str) -> Workspace:
    """A shipped layout by name (see `list_builtin_workspaces`); its source is ``builtin:NAME``."""
    names = list_builtin_workspaces()
    if name not in names:
        raise InputError(f"unknown built-in workspace {name!r}; available: {names}")
    text = _builtin_dir().joinpath(f"{name}.yaml").read_text(encoding="utf-8")
    return parse_workspace(yaml.safe_load(text), source=f"builtin:{name}")
