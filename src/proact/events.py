"""One event type for every log: episodes, dyads and controllers record `Event`.

An event is a time ``t`` (s), a ``kind`` (e.g. ``goal``, ``collision``, ``grasp_loss``,
``timeout``, ``command_saturated``, ``motion_start``, ``goal_reached``) and a human-readable
``detail``. A collision in an episode also says what touched which wall
(`proact.sim.collisions`): ``body``, ``wall`` (index into ``workspace.walls``), ``wall_name``,
``wall_segment`` (its endpoints, m), ``xy`` (the contact point, world, m) and, for a robot geom,
``geom`` (its MuJoCo name).

The serialised forms are fixed by the files that store them (byte for byte: the dataset's
content fingerprint hashes the demonstrations' metadata):

- `Event.to_dict`: ``{t, kind, detail}`` (``t`` rounded to 6 decimals) plus the collision fields
  that are set: trial logs and study records;
- `Event.to_dict` with ``t_digits=None``: the same with ``t`` as is (controller summaries);
- `Event.to_dyad_dict`: ``{kind, t, detail}`` in that order, ``t`` rounded to 4 decimals: the
  dyads' demonstration metadata (`proact.sim.dyad`).

A base module: it imports no proact layer, so every layer may use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Event"]


@dataclass(frozen=True)
class Event:
    """A logged event: time ``t`` (s), ``kind``, ``detail`` and, for a collision, its attribution
    (see the module docstring; unset fields are None and not serialised)."""

    t: float
    kind: str
    detail: str = ""
    body: str | None = None
    wall: int | None = None
    wall_name: str | None = None
    wall_segment: tuple[tuple[float, float], tuple[float, float]] | None = None
    xy: tuple[float, float] | None = None
    geom: str | None = None

    def to_dict(self, t_digits: int | None = 6) -> dict[str, Any]:
        """``{t, kind, detail}`` plus the collision fields that are set; ``t`` rounded to
        `t_digits` decimals (None: unrounded)."""
        t = self.t if t_digits is None else round(self.t, t_digits)
        out: dict[str, Any] = {"t": t, "kind": self.kind, "detail": self.detail}
        if self.body is not None:
            out["body"] = self.body
        if self.wall is not None:
            out["wall"] = self.wall
            out["wall_name"] = self.wall_name
            out["wall_segment"] = (
                [list(p) for p in self.wall_segment] if self.wall_segment is not None else None
            )
        if self.xy is not None:
            out["xy"] = [round(self.xy[0], 4), round(self.xy[1], 4)]
        if self.geom is not None:
            out["geom"] = self.geom
        return out

    def to_dyad_dict(self) -> dict[str, Any]:
        """The dyads' form ``{kind, t, detail}`` (in that order, ``t`` to 4 decimals), stored in
        the demonstrations' metadata."""
        return {"kind": self.kind, "t": round(self.t, 4), "detail": self.detail}
