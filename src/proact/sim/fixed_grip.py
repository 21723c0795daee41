"""A stand-in for the simulated person with a known wrench at its grip (`FixedGripWrench`), for
checks of the F/T sensor and the grasp (`proact.sim.episode.Episode.set_person_agent`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from proact.sim.objects import ObjectPreset
from proact.sim.person import GRAVITY

__all__ = ["FixedGripWrench"]


class FixedGripWrench:
    """A stand-in for the person that applies a known wrench at its grip: its weight share as a
    vertical force plus ``extra`` = ``(f, tau)`` (world frame, N and N m, torque about the grip).

    It has the person's interface (`update`, `reset`, ``wrench``, ``lever``) so it can replace the
    person in an episode (`Episode.set_person_agent`), e.g. to check the F/T sensor against a
    known load or to load the grasp to its limit.
    """

    def __init__(self, obj: ObjectPreset, end: str, extra: ArrayLike = (0.0,) * 6) -> None:
        self.offset = obj.grip_offset(end)
        self.weight = obj.weight_share(end) * obj.mass * GRAVITY
        self.set_extra(extra)
        self.lever = (0.0, 0.0, 0.0)
        self.wrench = (0.0, 0.0, self.weight, 0.0, 0.0, 0.0)

    def set_extra(self, extra: ArrayLike) -> None:
        e = np.asarray(extra, dtype=float)
        if e.shape != (6,) or not np.all(np.isfinite(e)):
            raise ValueError(f"extra: expected a finite wrench (6,), got {e.tolist()}")
        self.extra = e.tolist()

    def reset(self, obj: tuple[float, ...]) -> None:
        self.update(0.0, obj)

    def update(self, t: float, obj: tuple[float, ...]) -> tuple[float, ...]:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = obj[3:12]
        ox, oy, oz = self.offset
        self.lever = (
            r00 * ox + r01 * oy + r02 * oz,
            r10 * ox + r11 * oy + r12 * oz,
            r20 * ox + r21 * oy + r22 * oz,
        )
        e = self.extra
        self.wrench = (e[0], e[1], e[2] + self.weight, e[3], e[4], e[5])
        return self.wrench
