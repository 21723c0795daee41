"""`proact workspace list|show|plan`: inspect layouts, draw them, and plan reference paths.

`show` draws one or more layouts (a built-in name or a YAML/JSON file) with walls, obstacles, the
X-shaped start and goal marks and the reference path (the layout's own, or planned when it has
none). ``proact workspace show --all --out docs/figures/workspaces.png`` makes the docs figure.
`show` and `check` run the team checks (`proact.workspace.team_check`: the robot's footprint, the
object and the person's body at start and goal in both configurations, the corridor width and a
sweep along the route); `check` exits with 1 where a layout cannot work (an error).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from proact.errors import InputError
from proact.workspace.layout import Workspace
from proact.workspace.layout_files import (
    builtin_workspace,
    list_builtin_workspaces,
    load_workspace,
)


def resolve(name_or_file: str) -> Workspace:
    """A built-in layout by name, else a layout file."""
    if name_or_file in list_builtin_workspaces():
        return builtin_workspace(name_or_file)
    if (
        Path(name_or_file).suffix.lower() in (".yaml", ".yml", ".json")
        or Path(name_or_file).exists()
    ):
        return load_workspace(name_or_file)
    raise InputError(
        f"{name_or_file!r} is neither a built-in workspace {list_builtin_workspaces()} nor a file"
    )


def _path_and_kind(ws: Workspace) -> tuple[np.ndarray, str]:
    from proact.workspace.planner import plan_reference_path

    if ws.reference_path is not None:
        return ws.reference_path, "reference path"
    return plan_reference_path(ws), "planned path"


def draw_workspace(
    ax: Any, ws: Workspace, path: np.ndarray | None = None, label: str = "path"
) -> None:
    """Draw `ws` on a matplotlib axis: obstacles filled, walls as lines, X marks at start and
    goal."""
    from matplotlib.patches import Polygon as PolygonPatch

    for obs in ws.obstacles:
        ax.add_patch(PolygonPatch(obs, closed=True, facecolor="0.75", edgecolor="none", zorder=1))
    for seg in ws.walls:
        ax.plot(seg[:, 0], seg[:, 1], color="k", lw=1.5, solid_capstyle="butt", zorder=2)
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.8, zorder=3, label=label)
    for key, color in (("start", "tab:green"), ("goal", "tab:red")):
        pose = getattr(ws, key)
        ax.plot(
            pose.x, pose.y, marker="x", markersize=11, mew=2.5, color=color, zorder=4, label=key
        )
        ax.annotate(
            "",
            xy=(pose.x + 0.45 * math.cos(pose.yaw), pose.y + 0.45 * math.sin(pose.yaw)),
            xytext=(pose.x, pose.y),
            arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5},
            zorder=4,
        )
    xmin, ymin, xmax, ymax = ws.extent
    pad = 0.2
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def figure(workspaces: list[Workspace], out: Path) -> None:
    """Draw the layouts side by side into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from proact import io_atomic
    from proact.geometry.polyline import arc_length

    n = len(workspaces)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.4 * rows), squeeze=False)
    from proact.workspace.planner import plan_reference_path

    for ax, ws in zip(axes.flat, workspaces, strict=False):  # the grid may have spare axes
        path, kind = _path_and_kind(ws)
        draw_workspace(ax, ws, path, label=kind)
        title = f"{ws.name}: {kind} {arc_length(path):.1f} m"
        if (
            ws.reference_path is not None
        ):  # show what the planner would give next to the layout's own
            planned = plan_reference_path(ws)
            ax.plot(
                planned[:, 0],
                planned[:, 1],
                color="tab:orange",
                lw=1.2,
                ls="--",
                zorder=3,
                label="planned path",
            )
            title += f", planned {arc_length(planned):.1f} m"
        ax.set_title(title, fontsize=9)
        ax.legend(loc="best", fontsize=7, framealpha=0.8)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    with io_atomic.atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _summary(ws: Workspace) -> dict[str, Any]:
    from proact.geometry.polyline import arc_length
    from proact.workspace.planner import path_clearance

    t0 = time.perf_counter()
    path, kind = _path_and_kind(ws)
    seconds = time.perf_counter() - t0
    return {
        "name": ws.name,
        "source": ws.source,
        "bounds": list(ws.extent),
        "walls": int(ws.walls.shape[0]),
        "obstacles": len(ws.obstacles),
        "clearance": ws.clearance,
        "path": kind,
        "path_length_m": round(arc_length(path), 3),
        "path_clearance_m": round(path_clearance(path, ws.walls), 3),
        "path_seconds": round(seconds, 3),
        "description": ws.description,
    }


def _team_check(ws: Workspace, args: argparse.Namespace) -> Any:
    from proact.workspace.team_check import check_team_fit, default_person_shapes

    persons = None
    if getattr(args, "cohort", None):
        from proact.sim.cohort import load_cohort

        persons = default_person_shapes(load_cohort(args.cohort))
    configurations = tuple(getattr(args, "configuration", None) or ("robot_ahead", "robot_behind"))
    return check_team_fit(
        ws,
        configurations=configurations,
        object_preset=getattr(args, "object", "container"),
        persons=persons,
    )


def _check_lines(check: Any) -> list[str]:
    persons = ", ".join(f"arm reach {r:g} m / body radius {b:g} m" for r, b in check.persons)
    out = [f"  team check ({check.object}, margin {check.margin:g} m; persons: {persons}):"]
    out += [f"    {line}" for line in check.summary_lines()]
    out += [f"    error: {f.message}" for f in check.errors]
    out += [f"    warning: {f.message}" for f in check.warnings]
    if not check.findings:
        out.append("    the team fits at start and goal and along the route")
    return out


def _cmd_list(args: argparse.Namespace) -> int:
    rows = [_summary(builtin_workspace(name)) for name in list_builtin_workspaces()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        xmin, ymin, xmax, ymax = r["bounds"]
        print(
            f"{r['name']:<16} {xmax - xmin:.1f} x {ymax - ymin:.1f} m  {r['obstacles']} obstacles  "
            f"{r['path']} {r['path_length_m']:.2f} m (clearance {r['path_clearance_m']:.2f} m)"
        )
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    names = list_builtin_workspaces() if args.all else args.layouts
    if not names:
        print("proact workspace show: give NAME|FILE or --all", file=sys.stderr)
        return 2
    workspaces = [resolve(n) for n in names]
    rows = [_summary(ws) for ws in workspaces]
    checks = [_team_check(ws, args) for ws in workspaces]
    if args.json:
        print(
            json.dumps(
                [{**r, "team_check": c.to_dict()} for r, c in zip(rows, checks, strict=True)],
                indent=2,
            )
        )
    else:
        for r, c in zip(rows, checks, strict=True):
            print(f"{r['name']} ({r['source']}): {r['description']}")
            print(
                f"  bounds {r['bounds']}, {r['walls']} wall segments, {r['obstacles']} obstacles, "
                f"clearance {r['clearance']} m; {r['path']} {r['path_length_m']} m, "
                f"min distance to walls {r['path_clearance_m']} m"
            )
            print("\n".join(_check_lines(c)))
    if args.out:
        figure(workspaces, Path(args.out))
        if not args.json:
            print(f"wrote {args.out}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    names = list_builtin_workspaces() if args.all else args.layouts
    if not names:
        print("proact workspace check: give NAME|FILE or --all", file=sys.stderr)
        return 2
    checks = [_team_check(resolve(n), args) for n in names]
    if args.json:
        print(json.dumps([c.to_dict() for c in checks], indent=2))
    else:
        for c in checks:
            verdict = "cannot work" if c.errors else "marginal" if c.warnings else "fits"
            print(f"{c.layout} ({c.source}): {verdict}")
            print("\n".join(_check_lines(c)))
    return 1 if any(c.errors for c in checks) else 0


def _add_check_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--object",
        default="container",
        help="carried object preset (default: container, the study's)",
    )
    p.add_argument(
        "--configuration",
        action="append",
        choices=("robot_ahead", "robot_behind"),
        help="starting configuration to check (repeatable; default both)",
    )
    p.add_argument(
        "--cohort",
        metavar="FILE",
        help="place this cohort's extreme persons (default: the study cohort's)",
    )


def _cmd_plan(args: argparse.Namespace) -> int:
    from proact.workspace.layout_files import save_workspace
    from proact.workspace.planner import plan_reference_path

    ws = resolve(args.layout)
    path = plan_reference_path(ws, clearance=args.clearance, spacing=args.spacing)
    save_workspace(ws.with_reference_path(path), args.out)
    print(f"wrote {args.out}: planned path {len(path)} points")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    ws = subparsers.add_parser(
        "workspace",
        help="list, draw and plan workspace layouts",
        description=(
            "Workspace layouts (walls, start/goal, reference path). Schema: docs/workspaces.md."
        ),
    )
    sub = ws.add_subparsers(dest="workspace_command", metavar="ACTION", required=True)

    p = sub.add_parser("list", help="the built-in layouts")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("show", help="describe and draw layouts")
    p.add_argument(
        "layouts", nargs="*", metavar="NAME|FILE", help="built-in name or YAML/JSON file"
    )
    p.add_argument("--all", action="store_true", help="all built-in layouts")
    p.add_argument("--out", metavar="PNG", help="write a figure")
    p.add_argument("--json", action="store_true", help="print JSON")
    _add_check_options(p)
    p.set_defaults(func=_cmd_show)

    p = sub.add_parser(
        "check",
        help="does the robot-person team fit? (start, goal, route; exit 1: cannot work)",
        description="Team checks (docs/workspaces.md, 'Team checks'): the robot's footprint, the "
        "object and the person's body at start and goal in both configurations, the corridor "
        "width and a sweep along the route. Exit status 1 where a layout cannot work.",
    )
    p.add_argument(
        "layouts", nargs="*", metavar="NAME|FILE", help="built-in name or YAML/JSON file"
    )
    p.add_argument("--all", action="store_true", help="all built-in layouts")
    p.add_argument("--json", action="store_true", help="print JSON")
    _add_check_options(p)
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("plan", help="plan a reference path and write the layout with it")
    p.add_argument("layout", metavar="NAME|FILE")
    p.add_argument("--out", required=True, metavar="FILE", help="output layout (.yaml or .json)")
    p.add_argument(
        "--clearance", type=float, default=None, help="path clearance in m (default: the layout's)"
    )
    p.add_argument("--spacing", type=float, default=0.1, help="point spacing in m (default 0.1)")
    p.set_defaults(func=_cmd_plan)
