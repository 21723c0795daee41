"""Layout checks: does the human-robot team fit at the start, at the goal and along the route?

For each starting configuration (``robot_ahead``: the robot holds the front end, the person walks
behind; ``robot_behind``: the reverse) the team is placed as the simulator places it
(`proact.sim.placement`, the geometry of `proact.sim.episode.Episode`): the object, the robot's
base footprint (0.99 m x 0.65 m, 0.5-1.5 m beyond its cup) and the person's body circle. Checked,
with the margin ``MARGIN`` (= ``START_CLEARANCE``, 0.05 m):

- **start**: at the layout's start pose the robot's footprint and the person's body keep the margin
  from every wall, inside the room, and the object touches no wall. Where not, the simulator moves
  the start forward along the route (5 cm steps, at most 3 m): a *warning* that names the body,
  the wall and the shift every trial will start with; none within 3 m: an *error*.
- **goal**: at the goal pose every body keeps the margin (*warning* where not). A body that would
  overlap a wall or stand outside the room there is an *error*, unless the team clears the walls
  ``GOAL_TOLERANCE`` (0.15 m) before the goal along the route, where the goal already counts
  (then a *warning*).
- **route**: the corridor width across the route (distance to the nearest wall to the left plus to
  the right, perpendicular to the route, at every 5 cm) against the team's width (the widest of
  the footprint, the object and the person's body) plus twice the margin: narrower than the team
  is an *error*, narrower than team plus margins a *warning*; the narrowest place is always
  reported (arc length, position, width). And a sweep, every 0.1 m from the start placement to
  the goal tolerance: each body of the team on the route (the object centre on it with its axis
  along the route's chord, the base centre and the person's centre at their along-route offsets of
  the straight placement, the base turned with the route: the holonomic base and the arm let the
  team bend like this in turns); a body closer than the margin somewhere is a *warning* naming the
  place (the real team deviates from this model: the person cuts corners, the base lags; hence
  never an error). A body the start or goal check already names is not named again within
  ``END_STRETCH`` (2 m) of that end.

The person's body depends on the person (`arm_reach`, `body_radius`): the checks take the persons
to place (`PersonParams` or ``(arm_reach, body_radius)``), by default the extremes of the study
cohort (``arm_reach`` at both ends of its range, ``body_radius`` at the top). `proact study` checks
its own trial persons before the first trial (`proact.study.runner.run_study`).

Limits: plan view only (no heights: the arm above walls, the object's overhang); the route is the
one the person intends (the layout's reference path or the planner's), the object on it; obstacles
are walls like the others; the robot's arm is inside the footprint at the nominal posture.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.errors import InputError
from proact.workspace.layout import Pose2D, Workspace
from proact.workspace.team_report import (
    BODY_WORDS,
    Finding,
    TeamCheck,
    format_range,
)

__all__ = [
    "MARGIN",
    "check_team_fit",
    "default_person_shapes",
]

CONFIGURATIONS = ("robot_ahead", "robot_behind")
SWEEP_STEP = 0.1  # m along the route
# m: the stretch next to the start and the goal whose findings the start and goal checks give
END_STRETCH = 2.0


MARGIN = 0.05  # m; equal to proact.sim.placement.START_CLEARANCE (a test holds them equal)


def default_person_shapes(cohort: Any = None) -> list[tuple[float, float]]:
    """``(arm_reach, body_radius)`` of a cohort's extreme persons (default the study cohort,
    `proact.sim.cohort.study_cohort`): the arm reach at both ends of its range, the body radius at
    the top of its, each widened by the trial variation (`Cohort.variation_range`); a parameter
    without a population distribution keeps the `PersonParams` default."""
    from proact.sim.cohort import study_cohort
    from proact.sim.person_params import PersonParams

    cohort = study_cohort() if cohort is None else cohort
    default = PersonParams()
    ends = {}
    for name in ("arm_reach", "body_radius"):
        d = cohort.distributions.get(name)
        lo, hi = (d.low, d.high) if d is not None else (getattr(default, name),) * 2
        ends[name] = (cohort.variation_range(name, lo)[0], cohort.variation_range(name, hi)[1])
    radius = ends["body_radius"][1]
    return sorted({(ends["arm_reach"][0], radius), (ends["arm_reach"][1], radius)})


def _shapes(persons: Iterable[Any] | None) -> list[tuple[float, float]]:
    if persons is None:
        return default_person_shapes()
    out = set()
    for p in persons:
        if hasattr(p, "arm_reach"):
            out.add((float(p.arm_reach), float(p.body_radius)))
        else:
            r, b = p
            out.add((float(r), float(b)))
    if not out:
        raise InputError("persons: at least one person to place")
    return sorted(out)


def _pose_text(p: Pose2D) -> str:
    return f"(x {p.x:.2f}, y {p.y:.2f}, yaw {math.degrees(p.yaw):.0f} deg)"


def _describe(c: Any, names: list[str], margin: float) -> str:
    """ "the robot's footprint stands 0.30 m outside the room past the east outer wall"."""
    body = BODY_WORDS[c.body]
    wall = f"the {names[c.wall]}" if c.wall is not None else "the walls"
    if c.outside:
        return f"{body} stands {-c.distance:.2f} m outside the room (nearest wall: {wall})"
    if c.distance < 0:
        return f"{body} overlaps {wall} by {-c.distance:.2f} m"
    return f"{body} is {c.distance:.2f} m from {wall} (margin {margin:g} m)"


def _worst(clears: list[dict[str, Any]]) -> dict[str, Any]:
    """Per body the clearance with the smallest distance over the persons."""
    out: dict[str, Any] = {}
    for clear in clears:
        for body, c in clear.items():
            if body not in out or c.distance < out[body].distance:
                out[body] = c
    return out


def _widths(
    route: Any, walls: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Corridor widths (m) across the route at its grid points: the distance to the nearest wall
    along the left normal plus along the right normal (inf where a side is open)."""
    P, T = route.xy, route.tangent
    N = np.stack((-T[:, 1], T[:, 0]), axis=-1)
    if walls.shape[0] == 0:
        return route.s, np.full(len(P), math.inf)
    A, D = walls[:, 0, :], walls[:, 1, :] - walls[:, 0, :]
    AP = A[None, :, :] - P[:, None, :]  # (M, K, 2)
    det = -N[:, None, 0] * D[None, :, 1] + D[None, :, 0] * N[:, None, 1]
    ok = np.abs(det) > 1e-12
    safe = np.where(ok, det, 1.0)
    t = (-AP[..., 0] * D[None, :, 1] + D[None, :, 0] * AP[..., 1]) / safe
    u = (N[:, None, 0] * AP[..., 1] - N[:, None, 1] * AP[..., 0]) / safe
    hit = ok & (u >= -1e-12) & (u <= 1 + 1e-12)
    left = np.where(hit & (t > 0), t, np.inf).min(axis=1)
    right = np.where(hit & (t < 0), -t, np.inf).min(axis=1)
    return route.s, left + right


def check_team_fit(
    ws: Workspace,
    *,
    configurations: Sequence[str] = CONFIGURATIONS,
    object_preset: str = "container",
    persons: Iterable[Any] | None = None,
    route: Any = None,
    margin: float | None = None,
    robot: Any = None,
) -> TeamCheck:
    """Check that the team fits `ws` (see the module docstring).

    Args:
        ws: the layout.
        configurations: which starting configurations to check.
        object_preset: the carried object (`proact.sim.objects`), default the study's container.
        persons: `PersonParams` or ``(arm_reach, body_radius)`` to place; default
            `default_person_shapes`.
        route: ``(M, 2)`` route the person intends; default the layout's reference path or the
            planner's (as `proact.sim.episode.Episode`).
        margin: the clearance asked of the bodies (m); default ``START_CLEARANCE``.
        robot: the robot model (default the packaged one).
    """
    from proact.sim.collisions import wall_names
    from proact.sim.dyad import GOAL_TOLERANCE, intent_route
    from proact.sim.objects import object_preset as _preset
    from proact.sim.person_params import behaviour_by_name
    from proact.sim.placement import PlacementWalls, TeamGeometry
    from proact.sim.route import Route
    from proact.sim.scene import free_floor
    from proact.workspace.planner import NoRouteError

    margin = MARGIN if margin is None else float(margin)
    if not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"margin: must be a distance >= 0 m, got {margin!r}")
    bad = [c for c in configurations if c not in CONFIGURATIONS]
    if bad:
        raise InputError(f"configurations: unknown {bad}; valid: {list(CONFIGURATIONS)}")
    shapes = _shapes(persons)
    src = ws.source or f"workspace {ws.name!r}"
    check = TeamCheck(ws.name, src, object_preset, margin, shapes)
    walls_xy = np.asarray(ws.walls, dtype=float).reshape(-1, 2, 2)
    walls = PlacementWalls(walls_xy, free_floor(ws))
    names = wall_names(ws)
    obj = _preset(object_preset)
    if route is None:
        try:
            route = intent_route(ws, behaviour_by_name("normal"))
        except NoRouteError as exc:
            check.findings.append(
                Finding(
                    "error", "route", None, f"{src}: reference_path: no route for the team: {exc}"
                )
            )
            return check
    probe = TeamGeometry.of(
        configurations[0] if configurations else "robot_ahead",
        obj,
        robot,
        arm_reach=shapes[0][0],
        body_radius=shapes[0][1],
    )
    rt = Route(np.asarray(route, dtype=float), 0.5 * probe.obj.grip_separation)
    teams = {
        cfg: [TeamGeometry.of(cfg, obj, robot, arm_reach=r, body_radius=b) for r, b in shapes]
        for cfg in configurations
    }
    scene = _Scene(ws, src, margin, walls, walls_xy, names, rt, teams, check)
    _check_start(scene)
    s_short = max(rt.length - GOAL_TOLERANCE, 0.0)
    _check_goal(scene, s_short, GOAL_TOLERANCE)
    _check_route_width(scene)
    _check_sweep(scene, s_short)
    return check


@dataclass
class _Scene:
    """What the checks of one `check_team_fit` call share: the layout, its walls (`walls` a
    `proact.sim.placement.PlacementWalls`, `walls_xy` the (N, 2, 2) segments, `names` their
    names), the route (`proact.sim.route.Route`), the teams per configuration and the result
    being filled."""

    ws: Workspace
    src: str
    margin: float
    walls: Any
    walls_xy: NDArray[np.float64]
    names: list[str]
    rt: Any
    teams: dict[str, list[Any]]
    check: TeamCheck


def _check_start(sc: _Scene) -> None:
    """At the layout's start pose: the clearances, the start shifts, and their findings."""
    from proact.sim.placement import START_SHIFT_MAX, start_placement, team_clearances

    ws, src, margin, walls, names, check = sc.ws, sc.src, sc.margin, sc.walls, sc.names, sc.check
    for cfg, team_list in sc.teams.items():
        clears: list[dict[str, Any]] = []
        shifts: list[float | None] = []
        for team in team_list:
            T, base = team.placement(ws.start.x, ws.start.y, ws.start.yaw)
            clears.append(team_clearances(team, walls, T, base))
            found = start_placement(team, walls, ws.start, sc.rt, margin)
            shifts.append(None if found is None else found[0])
        worst = _worst(clears)
        check.start[cfg] = {
            "clearance": {b: c.to_dict() for b, c in worst.items()},
            "shift_m": shifts,
        }
        blocking = [
            c
            for b, c in worst.items()
            if (c.distance <= 0.0 if b == "object" else c.distance < margin)
        ]
        detail = "; ".join(_describe(c, names, margin) for c in blocking)
        where = f"{src}: start {_pose_text(ws.start)}: {cfg}"
        known = [s for s in shifts if s is not None]
        if len(known) < len(shifts):
            check.findings.append(
                Finding(
                    "error",
                    "start",
                    cfg,
                    (
                        f"{where}: the team cannot start: {detail}, and no placement within "
                        f"{START_SHIFT_MAX:g} m along the route keeps the robot's footprint and "
                        f"the person's body {margin:g} m from every wall inside the room (move "
                        "the start away from the walls)"
                    ),
                )
            )
        elif any(s > 0 for s in known):
            check.findings.append(
                Finding(
                    "warning",
                    "start",
                    cfg,
                    (
                        f"{where}: {detail}; the trial starts {format_range(known)} m along the "
                        "route instead (start_shift_m)"
                    ),
                )
            )


def _check_goal(sc: _Scene, s_short: float, tolerance: float) -> None:
    """At the goal pose, and `tolerance` (m) before it along the route (arc length `s_short`):
    the clearances and their findings."""
    from proact.sim.placement import team_clearances

    ws, src, margin, walls, names, check = sc.ws, sc.src, sc.margin, sc.walls, sc.names, sc.check
    xs, ys, _, _, psis, _ = sc.rt.lookup(s_short)
    for cfg, team_list in sc.teams.items():
        clears, short = [], []
        for team in team_list:
            T, base = team.placement(ws.goal.x, ws.goal.y, ws.goal.yaw)
            clears.append(team_clearances(team, walls, T, base))
            T2, base2 = team.placement(xs, ys, psis)
            short.append(team_clearances(team, walls, T2, base2))
        worst, worst_short = _worst(clears), _worst(short)
        check.goal[cfg] = {
            "clearance": {b: c.to_dict() for b, c in worst.items()},
            "clearance_before_goal": {b: c.to_dict() for b, c in worst_short.items()},
        }
        where = f"{src}: goal {_pose_text(ws.goal)}: {cfg}"
        blocked = [c for c in worst.values() if c.distance < 0]
        tight = [c for c in worst.values() if 0 <= c.distance < margin]
        if blocked:
            still = [c for c in worst_short.values() if c.distance < 0]
            text = "; ".join(_describe(c, names, margin) for c in blocked)
            if still:
                still_text = "; ".join(_describe(c, names, margin) for c in still)
                check.findings.append(
                    Finding(
                        "error",
                        "goal",
                        cfg,
                        (
                            f"{where}: the team cannot reach the goal: {text}; {tolerance:g} m "
                            f"before it (the goal tolerance) still {still_text} (move the goal "
                            "away from the walls)"
                        ),
                    )
                )
            else:
                check.findings.append(
                    Finding(
                        "warning",
                        "goal",
                        cfg,
                        (
                            f"{where}: {text}; the team can reach the goal only within its "
                            f"{tolerance:g} m tolerance"
                        ),
                    )
                )
        if tight:
            check.findings.append(
                Finding(
                    "warning",
                    "goal",
                    cfg,
                    (f"{where}: marginal: {'; '.join(_describe(c, names, margin) for c in tight)}"),
                )
            )


def _check_route_width(sc: _Scene) -> None:
    """The corridor's narrowest place across the route against the team's width."""
    rt, margin, check = sc.rt, sc.margin, sc.check
    s_grid, widths = _widths(rt, sc.walls_xy)
    k = int(np.argmin(widths))
    team_width = max(max(t.lateral_extent().values()) for tl in sc.teams.values() for t in tl)
    needed = team_width + 2.0 * margin
    check.route = {
        "length_m": round(rt.length, 3),
        "team_width_m": round(team_width, 3),
        "needed_m": round(needed, 3),
        "narrowest": {
            "s_m": round(float(s_grid[k]), 3),
            "xy": [round(float(v), 3) for v in rt.xy[k]],
            "width_m": round(float(widths[k]), 3) if np.isfinite(widths[k]) else None,
        },
        "sweep": {},
    }
    where = (
        f"{sc.src}: route at s = {s_grid[k]:.2f} m of {rt.length:.2f} m "
        f"({rt.xy[k][0]:.2f}, {rt.xy[k][1]:.2f})"
    )
    if widths[k] < team_width:
        check.findings.append(
            Finding(
                "error",
                "route",
                None,
                (
                    f"{where}: the corridor is {widths[k]:.2f} m wide across the route, narrower "
                    f"than the team ({team_width:.2f} m)"
                ),
            )
        )
    elif widths[k] < needed:
        check.findings.append(
            Finding(
                "warning",
                "route",
                None,
                (
                    f"{where}: the corridor is {widths[k]:.2f} m wide across the route; the team "
                    f"needs {team_width:.2f} m + 2 x {margin:g} m margin = {needed:.2f} m"
                ),
            )
        )


def _check_sweep(sc: _Scene, s_short: float) -> None:
    """Each body of the team on the route, every `SWEEP_STEP` from the start placement to arc
    length `s_short`: the minima and their findings (after `_check_start` and `_check_goal`,
    whose findings it does not repeat near the ends)."""
    rt, margin, names, check = sc.rt, sc.margin, sc.names, sc.check
    for cfg, team_list in sc.teams.items():
        known = [s for s in check.start[cfg]["shift_m"] if s is not None]
        s0 = max(known) if known else 0.0
        s_values = np.arange(s0, max(s_short, s0) + 1e-9, SWEEP_STEP)
        minima: dict[str, tuple[Any, float]] = {}
        for team in team_list:
            for s in s_values:
                for body, c in _on_route(team, rt, sc.walls, float(s)).items():
                    if body not in minima or c.distance < minima[body][0].distance:
                        minima[body] = (c, float(s))
        check.route["sweep"][cfg] = {
            b: {**c.to_dict(), "s_m": round(s, 3), "xy": [round(v, 3) for v in rt.point_at(s)]}
            for b, (c, s) in minima.items()
        }
        # a body the start or goal check already names, at the start or goal end of the route:
        # not again
        named = {
            (f.where, b)
            for f in check.findings
            if f.configuration == cfg
            for b in BODY_WORDS
            if BODY_WORDS[b] in f.message
        }
        ends = {"start": (s0, s0 + END_STRETCH), "goal": (rt.length - END_STRETCH, rt.length)}
        tight = [
            (c, s)
            for c, s in minima.values()
            if c.distance < margin
            and not any((w, c.body) in named and lo <= s <= hi for w, (lo, hi) in ends.items())
        ]
        if tight:
            parts = [
                f"{_describe(c, names, margin)} when the object centre is at s = {s:.2f} m "
                f"({rt.point_at(s)[0]:.2f}, {rt.point_at(s)[1]:.2f})"
                for c, s in tight
            ]
            check.findings.append(
                Finding(
                    "warning",
                    "route",
                    cfg,
                    (
                        f"{sc.src}: route: {cfg}: with each of the team on the route, "
                        f"{'; '.join(parts)}"
                    ),
                )
            )


def _on_route(team: Any, rt: Any, walls: Any, s: float) -> dict[str, Any]:
    """The clearances of the team with each body on the route: the object centre at arc length
    `s` (axis along the route's chord), the base centre and the person's body centre at their
    along-route offsets from it in the straight placement (the base turned with the route there)."""
    from proact.sim.placement import team_clearances

    T0, base0 = team.placement(0.0, 0.0, 0.0)
    px, py = team.person_centre(T0)
    x, y, _, _, psi, _ = rt.lookup(s)
    T, _ = team.placement(x, y, psi)
    sb = s + float(base0[0])
    bx, by = rt.point_at(sb)
    _, _, tx, ty, psi_b, _ = rt.lookup(min(max(sb, 0.0), rt.length))
    n = math.hypot(tx, ty) or 1.0
    base = np.array(
        [bx - float(base0[1]) * ty / n, by + float(base0[1]) * tx / n, psi_b + float(base0[2])]
    )
    clear = team_clearances(team, walls, T, base)
    sp = s + px
    qx, qy = rt.point_at(sp)
    _, _, ux, uy, _, _ = rt.lookup(min(max(sp, 0.0), rt.length))
    m = math.hypot(ux, uy) or 1.0
    clear["person"] = walls.circle("person", (qx - py * uy / m, qy + py * ux / m), team.body_radius)
    return clear
