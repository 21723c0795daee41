"""Where a trial's time goes along the route, and how long the robot's base stood at a wall.

The study's continuous metrics are trial means; they do not say where a slow trial lost its time.
This module splits the reference route into its straights and turns (`route_sections`: a turn is
where the route's heading changes faster than ``TURN_RATE``), times the object's progress
through each (`section_times`: the first passage of the object centre's running-maximum
projection on the route), and measures how long the robot's base footprint stood within
``AT_WALL_DISTANCE`` of a wall (`base_at_wall_s`). The latter is what stops a compliant robot: the
whole-body QP scales the whole target twist by one α (paper eq. qp-twist_track), so once a wall
row blocks one component of the motion the person asks for, the robot stops yielding in every
direction (docs/study.md, "Where the time goes").

The report's section (`route_time_section`) gives both per starting configuration and controller,
over the trials that reached the goal.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from proact.geometry.polyline import Polyline
from proact.sim.wall_proximity import WallProximity
from proact.study.table import markdown_table

__all__ = [
    "AT_WALL_DISTANCE",
    "TURN_RATE",
    "RouteSection",
    "base_at_wall_s",
    "footprint_wall_distance",
    "route_sections",
    "route_time_means",
    "route_time_section",
    "route_time_table",
    "section_times",
]

#: rad/m: a route point belongs to a turn where its heading changes faster than this (the
#: evaluation layout's turns are arcs of 0.6 m radius, 1.7 rad/m; its straights are 0)
TURN_RATE = 0.5
#: m: the base footprint counts as at a wall within this distance (the QP's margin is 3 cm)
AT_WALL_DISTANCE = 0.05
#: m: sections shorter than this merge into their neighbour (a kink in the polyline is no turn)
MIN_SECTION = 0.1


@dataclass(frozen=True)
class RouteSection:
    """One straight or turn of the route: arc length from ``s0`` to ``s1`` (m)."""

    name: str
    kind: str  # "straight" or "turn"
    s0: float
    s1: float


def route_sections(
    route_xy: NDArray[np.float64], turn_rate: float = TURN_RATE
) -> list[RouteSection]:
    """The route's straights and turns, in order, named "straight 1", "turn 1", ... ."""
    pts = np.asarray(route_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"route_xy: expected (N >= 2, 2) points, got shape {pts.shape}")
    seg = np.diff(pts, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    keep = length > 1e-12
    seg, length = seg[keep], length[keep]
    if len(length) == 0:
        raise ValueError("route_xy: all points coincide")
    s = np.concatenate(([0.0], np.cumsum(length)))
    heading = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    # heading change per metre at each interior vertex, spread over the two segments it joins
    rate = np.zeros(len(seg))
    if len(seg) > 1:
        vertex = np.abs(np.diff(heading)) / (0.5 * (length[:-1] + length[1:]))
        rate[:-1] = np.maximum(rate[:-1], vertex)
        rate[1:] = np.maximum(rate[1:], vertex)
    turning = rate > turn_rate
    # runs of equal kind -> (kind, s0, s1)
    runs: list[list[Any]] = []
    for i, is_turn in enumerate(turning):
        kind = "turn" if is_turn else "straight"
        if runs and runs[-1][0] == kind:
            runs[-1][2] = s[i + 1]
        else:
            runs.append([kind, s[i], s[i + 1]])
    # a run shorter than MIN_SECTION joins the previous one (or the next, at the start)
    merged: list[list[Any]] = []
    for run in runs:
        if merged and (run[2] - run[1] < MIN_SECTION or merged[-1][0] == run[0]):
            merged[-1][2] = run[2]
        else:
            merged.append(run)
    if len(merged) > 1 and merged[0][2] - merged[0][1] < MIN_SECTION:
        merged[1][1] = merged[0][1]
        merged.pop(0)
    counts = {"straight": 0, "turn": 0}
    out = []
    for kind, s0, s1 in merged:
        counts[kind] += 1
        out.append(RouteSection(f"{kind} {counts[kind]}", kind, float(s0), float(s1)))
    return out


def section_times(
    t: NDArray[np.float64],
    object_xy: NDArray[np.float64],
    route_xy: NDArray[np.float64],
    sections: Sequence[RouteSection] | None = None,
) -> dict[str, float]:
    """Seconds the object spent in each section (name -> s): from the first time its progress
    (the running maximum of the centre's projection on the route) reaches the section's start to
    the first time it reaches the next section's start, or to the end of the log for the last
    section reached. A section never reached gets NaN; time before ``t = 0`` (the settle) is not
    counted."""
    t = np.asarray(t, dtype=float)
    xy = np.asarray(object_xy, dtype=float)
    if xy.shape != (len(t), 2):
        raise ValueError(f"object_xy: expected ({len(t)}, 2), got {xy.shape}")
    sections = list(sections) if sections is not None else route_sections(route_xy)
    start = int(np.searchsorted(t, 0.0))
    t, xy = t[start:], xy[start:]
    if len(t) == 0:
        return {sec.name: float("nan") for sec in sections}
    _, _, s = Polyline(np.asarray(route_xy, dtype=float)).closest_points(xy)
    progress = np.maximum.accumulate(s)

    def passage(s_mark: float) -> float:
        i = int(np.searchsorted(progress, s_mark, side="left"))
        return float(t[i]) if i < len(t) else float("nan")

    enter = [float(t[0])] + [passage(sec.s0) for sec in sections[1:]]
    out = {}
    for i, sec in enumerate(sections):
        if not np.isfinite(enter[i]):  # never reached
            out[sec.name] = float("nan")
            continue
        # left when the next section is entered; still in it at the end of the log otherwise
        leave = enter[i + 1] if i + 1 < len(enter) and np.isfinite(enter[i + 1]) else float(t[-1])
        out[sec.name] = leave - enter[i]
    return out


def _point_segment_distance(px, py, ax, ay, bx, by):
    """Distance of points ``(px, py)`` to segments ``(ax, ay)``-``(bx, by)`` (arrays, broadcast)."""
    dx, dy = bx - ax, by - ay
    u = ((px - ax) * dx + (py - ay) * dy) / np.maximum(dx * dx + dy * dy, 1e-18)
    np.clip(u, 0.0, 1.0, out=u)
    return np.hypot(px - ax - u * dx, py - ay - u * dy)


def footprint_wall_distance(
    base_pose: NDArray[np.float64],
    footprint_base: NDArray[np.float64],
    walls: NDArray[np.float64],
    exact_within: float = AT_WALL_DISTANCE,
) -> NDArray[np.float64]:
    """Distance (m) from the base footprint (convex polygon, base frame, (C, 2)) at each pose
    ``(x, y, yaw)`` of (N, 3) to the nearest wall segment of (W, 2, 2); inf without walls. The
    polygon's and the segments' boundaries are compared both ways (corners to walls, wall ends to
    edges); a wall crossing the footprint (a collision, which ends a trial) reads as the smaller
    of those distances, not 0. Poses whose centre is farther from every wall than the
    footprint's reach plus `exact_within` get the centre's distance less that reach (a lower
    bound above `exact_within`, computed without the polygon): every distance up to
    `exact_within` is exact."""
    pose = np.asarray(base_pose, dtype=float).reshape(-1, 3)
    foot = np.asarray(footprint_base, dtype=float).reshape(-1, 2)
    w = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    if len(w) == 0:
        return np.full(len(pose), np.inf)
    ax, ay, bx, by = w[:, 0, 0], w[:, 0, 1], w[:, 1, 0], w[:, 1, 1]
    reach = float(np.hypot(foot[:, 0], foot[:, 1]).max())
    out = WallProximity(w).distances(pose[:, :2]) - reach
    near = np.flatnonzero(out <= exact_within)
    if len(near) == 0:
        return out
    p = pose[near]
    c, s = np.cos(p[:, 2:3]), np.sin(p[:, 2:3])
    cx = p[:, :1] + c * foot[:, 0] - s * foot[:, 1]  # (n, C) corners in the world
    cy = p[:, 1:2] + s * foot[:, 0] + c * foot[:, 1]
    # corners to walls: (n, C, W)
    d1 = _point_segment_distance(cx[..., None], cy[..., None], ax, ay, bx, by).min(axis=(1, 2))
    # wall ends to the footprint's edges: (n, 2W, C)
    ex, ey = w[:, :, 0].reshape(-1), w[:, :, 1].reshape(-1)
    nx, ny = np.roll(cx, -1, axis=1), np.roll(cy, -1, axis=1)
    d2 = _point_segment_distance(
        ex[None, :, None],
        ey[None, :, None],
        cx[:, None, :],
        cy[:, None, :],
        nx[:, None, :],
        ny[:, None, :],
    ).min(axis=(1, 2))
    out[near] = np.minimum(d1, d2)
    return out


def base_at_wall_s(
    t: NDArray[np.float64],
    base_pose: NDArray[np.float64],
    footprint_base: NDArray[np.float64],
    walls: NDArray[np.float64],
    within: float = AT_WALL_DISTANCE,
) -> float:
    """Seconds (from ``t = 0``) with the base footprint within `within` m of a wall: each logged
    sample counts for the interval to the next one."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0
    dt = np.diff(t)
    distance = footprint_wall_distance(base_pose, footprint_base, walls, exact_within=within)
    near = distance[:-1] <= within
    return float(dt[near & (t[:-1] >= 0.0)].sum())


def _trial_row(view: Any) -> dict[str, float] | None:
    """Section times and the base's time at a wall of one episode view (`ShowData`); None for a
    log without a route or robot."""
    if view.reference is None or view.robot_base is None or view.robot_footprint is None:
        return None
    row = section_times(view.t, view.pose7[:, :2], view.reference)
    walls = np.asarray(
        view.workspace.walls if view.workspace is not None else np.zeros((0, 2, 2)), dtype=float
    )
    row["base at a wall"] = base_at_wall_s(view.t, view.robot_base, view.robot_footprint, walls)
    return row


def route_time_means(
    records: pd.DataFrame, views: Mapping[str, Any], controllers: Sequence[str]
) -> pd.DataFrame:
    """Per configuration and controller (columns ``configuration``, ``controller``, ``trials``):
    mean seconds per route section (one column per section, in route order) and with the base at
    a wall (``base at a wall``), over the successful trials with a log (`views`: trial id ->
    `ShowData`). Rows in configuration order, then `controllers`' order."""
    rows = []
    ok = records[records["success"].astype(bool)]
    for cfg in sorted(set(ok["configuration"])):
        for ctrl in controllers:
            group = ok[(ok["configuration"] == cfg) & (ok["controller"] == ctrl)]
            per_trial = [
                r
                for r in (_trial_row(views[str(t)]) for t in group["trial"] if str(t) in views)
                if r is not None
            ]
            if per_trial:
                means = pd.DataFrame(per_trial).mean(axis=0, skipna=True)
                rows.append(
                    {"configuration": cfg, "controller": ctrl, "trials": len(per_trial), **means}
                )
    return pd.DataFrame(rows)


def route_time_table(means: pd.DataFrame) -> pd.DataFrame:
    """`route_time_means` formatted for the report (seconds to 0.1 s)."""
    if means.empty:
        return means
    table = means.rename(
        columns={"configuration": "Configuration", "controller": "Algorithm", "trials": "Trials"}
    )
    for col in means.columns[3:]:
        table[f"{col} (s)"] = [f"{v:.1f}" for v in means[col]]
        del table[col]
    return table


def route_time_section(means: pd.DataFrame | None, figure: str | None = None) -> list[str]:
    """The report's "Where the time goes" section (markdown lines) from `route_time_means` (None:
    no trial log), with a link to its figure (`figure`, relative to the report) if drawn."""
    parts = [
        "## Where the time goes",
        "",
        "Mean seconds per section of the route (its straights and turns, in order; "
        "`proact.study.route_time`: the object's progress along the reference path) and with the "
        f"robot's base footprint within {AT_WALL_DISTANCE * 100:g} cm of a wall, over the trials "
        "that reached the goal. At a wall the QP's one twist scale α stops the robot yielding in "
        "every direction, not only toward the wall (docs/study.md).",
        "",
    ]
    if means is None:
        return [*parts, "Not available: no trial log.", ""]
    if means.empty:
        return [*parts, "Not available: no successful trial with a robot log.", ""]
    parts += [markdown_table(route_time_table(means), n_label_columns=2), ""]
    if figure is not None:
        parts += [f"![where the time goes]({figure})", ""]
    return parts
