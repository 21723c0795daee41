"""Rectangular rooms for the tests, as a plain function: test modules import it (module-level
helpers included), and conftest's `rect_room` fixture hands it out."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from proact.workspace import Pose2D, Workspace


def rect_room(
    width: float,
    height: float,
    start: Pose2D,
    goal: Pose2D,
    *,
    name: str = "room",
    obstacles: Sequence[ArrayLike] = (),
    **kwargs: Any,
) -> Workspace:
    """The layout `name` with the boundary ``[0, width] x [0, height]`` (m), built by
    `Workspace.from_geometry` (``kwargs``: ``walls``, ``reference_path``, ``clearance``, ...)."""
    from proact.workspace import Workspace

    boundary = [[0, 0], [width, 0], [width, height], [0, height]]
    return Workspace.from_geometry(name, boundary, start, goal, obstacles=obstacles, **kwargs)
