"""Robot parts as capsules (`Capsules`: segments fixed in a joint's frame, with a radius) and
their end points and planar Jacobians at one configuration (`CapsuleKinematics`), as
`proact.robot.model.RobotModel.capsule_kinematics` gives them (see that module's docstring).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["CapsuleKinematics", "Capsules"]

Array = NDArray[np.float64]


def _readonly(a: Array) -> Array:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Capsules:
    """Robot parts as capsules: segment ``start → end`` fixed in a joint's frame, grown by
    ``radius``.

    Attributes:
        names: ``(m,)`` what each capsule is (for messages and logs).
        joints: ``(m,)`` the joint (model joint name) each capsule is fixed to.
        start, end: ``(m, 3)`` the segment's end points in that joint's frame, m (equal: a sphere).
        radius: ``(m,)`` m, >= 0.

    Stored as read-only float arrays; `Capsules.join` concatenates sets.
    """

    names: tuple[str, ...]
    joints: tuple[str, ...]
    start: Array
    end: Array
    radius: Array

    def __post_init__(self) -> None:
        names, joints = tuple(str(n) for n in self.names), tuple(str(j) for j in self.joints)
        start = (
            np.array(self.start, dtype=float).reshape(-1, 3)
            if np.size(self.start)
            else np.zeros((0, 3))
        )
        end = (
            np.array(self.end, dtype=float).reshape(-1, 3)
            if np.size(self.end)
            else np.zeros((0, 3))
        )
        radius = np.array(self.radius, dtype=float).reshape(-1)
        m = len(names)
        if len(joints) != m or start.shape != (m, 3) or end.shape != (m, 3) or radius.shape != (m,):
            raise ValueError(
                f"Capsules: expected {m} joints, start and end (m, 3) and radius (m,), got "
                f"{len(joints)}, {np.shape(self.start)}, {np.shape(self.end)} and "
                f"{np.shape(self.radius)}"
            )
        if not (
            np.all(np.isfinite(start)) and np.all(np.isfinite(end)) and np.all(np.isfinite(radius))
        ):
            raise ValueError(f"Capsules {names}: non-finite start, end or radius")
        if np.any(radius < 0.0):
            raise ValueError(f"Capsules {names}: negative radius {radius.tolist()}")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "start", _readonly(start))
        object.__setattr__(self, "end", _readonly(end))
        object.__setattr__(self, "radius", _readonly(radius))

    def __len__(self) -> int:
        return len(self.names)

    @classmethod
    def empty(cls) -> Capsules:
        return cls((), (), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    @classmethod
    def join(cls, *sets: Capsules) -> Capsules:
        """All capsules of `sets`, in order."""
        if not sets:
            return cls.empty()
        return cls(
            tuple(n for c in sets for n in c.names),
            tuple(j for c in sets for j in c.joints),
            np.concatenate([c.start for c in sets]),
            np.concatenate([c.end for c in sets]),
            np.concatenate([c.radius for c in sets]),
        )


class CapsuleKinematics(NamedTuple):
    r"""End points and planar Jacobians of `Capsules` at one configuration
    (`RobotModel.capsule_kinematics`).

    Attributes:
        start_world, end_world: ``(m, 3)`` the segments' end points in the world, m.
        J_start, J_end: ``(m, 2, 9)`` their planar world velocities (m/s) per unit of
            :math:`u = (\dot q_{1..6}, v_x, v_y, \omega_z)`: :math:`\dot p^{xy} = J u`.
    """

    start_world: Array
    end_world: Array
    J_start: Array
    J_end: Array
