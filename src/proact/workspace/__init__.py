"""Workspace layouts: walls as 2-D segments, start/goal poses, reference paths, and a global
planner.

`load_workspace`/`save_workspace` read and write layout files (schema: ``docs/workspaces.md``);
`builtin_workspace` gives the shipped layouts (`list_builtin_workspaces`): the paper's
``evaluation`` workspace and the human-dyad ``train_*`` layouts. `plan_reference_path` makes a
reference path for layouts that have none.
"""

from __future__ import annotations

from proact.workspace.layout import DEFAULT_CLEARANCE, DEFAULT_PATH_SPACING, Pose2D, Workspace
from proact.workspace.layout_files import (
    builtin_workspace,
    list_builtin_workspaces,
    load_workspace,
    parse_workspace,
    save_workspace,
)
from proact.workspace.planner import (
    NoRouteError,
    free_region,
    path_clearance,
    plan_reference_path,
    shortest_route,
)

__all__ = [
    "DEFAULT_CLEARANCE",
    "DEFAULT_PATH_SPACING",
    "NoRouteError",
    "Pose2D",
    "Workspace",
    "builtin_workspace",
    "free_region",
    "list_builtin_workspaces",
    "load_workspace",
    "parse_workspace",
    "path_clearance",
    "plan_reference_path",
    "save_workspace",
    "shortest_route",
]
