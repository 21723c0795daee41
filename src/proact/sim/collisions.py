r"""Who hit which wall: the attribution of an episode's collisions.

A study failure "collision" says little about the controllers: a robot that drives its base into a
wall and a simulated person who walks into one fail the same trial for different reasons. Every
collision event of an episode (`proact.sim.episode.Episode`) therefore names

- the **body** that touched the wall, one of `BODIES`:

  - ``base``: a robot geom the arm joints do not move (platform, cabinet, the UR10e's base);
  - ``arm``: a geom of a body below the first arm joint (links, wrist, gripper and cup);
  - ``object_robot_end``: the carried box, contact point on the robot's side of its centre (the
    object frame's x: end A is +x, held by the robot in ``robot_ahead``, end B in ``robot_behind``);
  - ``object_person_end``: the box, contact point on the person's side;
  - ``person``: the simulated person's body circle (plan-view geometry, not a MuJoCo body);

- the **wall**: the index of the segment in ``workspace.walls`` (the MuJoCo wall boxes are built
  in that order, ``wall_<i>``), a name (`wall_names`: which outer wall or obstacle face it is) and
  its endpoints;
- **when** (``t``, s) and **where**: the contact point ``xy`` (world, m): MuJoCo's contact position
  for the robot and the object, the closest point of the segment to the body centre for the person.

The first three bodies are `ROBOT_BODIES`: a collision of one of them is *robot-caused* (the
robot's own motion put its body, or the end of the object it holds, into the wall), the others
happened at the person's side. Events at the same tick are ordered by `BODIES`, so a tick where
the robot and the person touch at once counts as robot-caused.

This module also reads the attribution back from logged events (`collision_attribution`),
including logs written before it existed: their details ``"object-wall"``, ``"robot-wall
(<geom>)"`` and ``"person-wall"`` give the body ``object``, ``robot`` or ``person``
(`LEGACY_BODIES`) and no wall.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "BODIES",
    "BODY_LABELS",
    "LEGACY_BODIES",
    "RECORD_COLUMNS",
    "ROBOT_BODIES",
    "collision_attribution",
    "collision_events",
    "collision_record",
    "describe_collision",
    "first_collision",
    "is_robot_caused",
    "wall_names",
]

#: The attributed bodies, in the order events of one tick are logged.
BODIES = ("base", "arm", "object_robot_end", "object_person_end", "person")
#: Bodies whose collision is the robot's doing.
ROBOT_BODIES = ("base", "arm", "object_robot_end")
#: Bodies of logs from before the attribution (known side, unknown part; ``object``: either end).
LEGACY_BODIES = ("robot", "object")
#: How the bodies read in sentences.
BODY_LABELS = {
    "base": "the base",
    "arm": "the arm",
    "object_robot_end": "the object's robot end",
    "object_person_end": "the object's person end",
    "person": "the person",
    "robot": "the robot",
    "object": "the object",
}
#: The record columns of `collision_record`, in order.
RECORD_COLUMNS = (
    "collision_body",
    "collision_wall",
    "collision_wall_name",
    "collision_t",
    "collision_x",
    "collision_y",
    "robot_caused",
    "n_collisions",
)
_COMPASS = (
    "east",
    "north-east",
    "north",
    "north-west",
    "west",
    "south-west",
    "south",
    "south-east",
)
_LEGACY_PREFIX = {"robot-wall": "robot", "object-wall": "object", "person-wall": "person"}


def _edges(vertices: ArrayLike) -> np.ndarray:
    v = np.asarray(vertices, dtype=float).reshape(-1, 2)
    return np.stack([v, np.roll(v, -1, axis=0)], axis=1)


def _side(edge: np.ndarray, ccw: bool) -> str:
    """Compass direction of the polygon's outward normal at `edge` (8 sectors)."""
    (x0, y0), (x1, y1) = edge
    dx, dy = x1 - x0, y1 - y0
    nx, ny = (dy, -dx) if ccw else (-dy, dx)
    k = round(math.atan2(ny, nx) / (math.pi / 4)) % 8
    return _COMPASS[k]


def _signed_area(vertices: np.ndarray) -> float:
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def wall_names(workspace: Any) -> list[str]:
    """A name per segment of ``workspace.walls``: ``"east outer wall"`` for an edge of the room
    outline (its side: the outline's outward normal), ``"obstacle 1, north face"`` for an
    obstacle edge (the obstacle's outward normal), ``"free-standing wall"`` for the rest.
    Layouts have no wall names of their own; these follow from the geometry."""
    walls = np.asarray(workspace.walls, dtype=float).reshape(-1, 2, 2)
    if workspace.boundary is not None:
        outline = np.asarray(workspace.boundary, dtype=float)
    else:
        xmin, ymin, xmax, ymax = workspace.bounds
        outline = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    polygons = [("outer", outline)] + [
        (f"obstacle {k}", np.asarray(o, dtype=float)) for k, o in enumerate(workspace.obstacles)
    ]
    names = []
    for seg in walls:
        name = "free-standing wall"
        for label, poly in polygons:
            ccw = _signed_area(poly) > 0
            hit = next(
                (
                    e
                    for e in _edges(poly)
                    if np.allclose(e, seg, atol=1e-9) or np.allclose(e[::-1], seg, atol=1e-9)
                ),
                None,
            )
            if hit is not None:
                side = _side(hit, ccw)
                name = f"{side} outer wall" if label == "outer" else f"{label}, {side} face"
                break
        names.append(name)
    return names


def is_robot_caused(body: str | None) -> bool | None:
    """True for `ROBOT_BODIES` (and a legacy ``robot``), False for the person's side, None where
    the log cannot tell (no collision, a legacy ``object``)."""
    if body is None or body == "object":
        return None
    return body in ROBOT_BODIES or body == "robot"


def collision_attribution(event: Mapping[str, Any]) -> dict[str, Any]:
    """``{t, body, wall, wall_name, wall_segment, xy, robot_caused}`` of a logged collision event
    (a dict of `proact.events.Event.to_dict`); old events without the fields get their body from the
    detail prefix (`LEGACY_BODIES`) and None for the rest. ValueError for other kinds."""
    if event.get("kind") != "collision":
        raise ValueError(
            f"collision_attribution: expected a collision event, got kind {event.get('kind')!r}"
        )
    body = event.get("body")
    if body is None:
        detail = str(event.get("detail", ""))
        body = next((b for p, b in _LEGACY_PREFIX.items() if detail.startswith(p)), None)
    wall = event.get("wall")
    xy = event.get("xy")
    return {
        "t": float(event["t"]),
        "body": body,
        "wall": None if wall is None else int(wall),
        "wall_name": event.get("wall_name"),
        "wall_segment": event.get("wall_segment"),
        "xy": None if xy is None else (float(xy[0]), float(xy[1])),
        "robot_caused": is_robot_caused(body),
    }


def collision_events(events: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The attributions of all collision events in `events` (logged order)."""
    return [collision_attribution(e) for e in events if e.get("kind") == "collision"]


def first_collision(events: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """The attribution of the first collision event, or None."""
    return next((collision_attribution(e) for e in events if e.get("kind") == "collision"), None)


def describe_collision(attribution: Mapping[str, Any]) -> str:
    """``"collision of the base with wall 7 (north outer wall) at 12.3 s"``; the wall is left out
    where the log does not name it."""
    body = attribution.get("body")
    who = BODY_LABELS.get(str(body), str(body)) if body is not None else "an unattributed body"
    wall = attribution.get("wall")
    where = "a wall" if wall is None else f"wall {int(wall)}"
    if wall is not None and attribution.get("wall_name"):
        where += f" ({attribution['wall_name']})"
    return f"collision of {who} with {where} at {float(attribution['t']):.1f} s"


def collision_record(events: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The study record's collision columns (`RECORD_COLUMNS`) of a trial's logged events: the
    first collision's ``collision_body``, ``collision_wall`` (segment index),
    ``collision_wall_name``, ``collision_t`` (s), ``collision_x``/``collision_y`` (contact point,
    m), ``robot_caused`` and the number of collision onsets ``n_collisions``. Without a collision:
    None/NaN, ``robot_caused`` False, 0; ``robot_caused`` is None where an old log cannot tell
    (`is_robot_caused`)."""
    hits = collision_events(events)
    if not hits:
        return {
            "collision_body": None,
            "collision_wall": None,
            "collision_wall_name": None,
            "collision_t": math.nan,
            "collision_x": math.nan,
            "collision_y": math.nan,
            "robot_caused": False,
            "n_collisions": 0,
        }
    first = hits[0]
    xy = first["xy"] or (math.nan, math.nan)
    return {
        "collision_body": first["body"],
        "collision_wall": first["wall"],
        "collision_wall_name": first["wall_name"],
        "collision_t": first["t"],
        "collision_x": xy[0],
        "collision_y": xy[1],
        "robot_caused": first["robot_caused"],
        "n_collisions": len(hits),
    }
