"""What a real robot offers a controller: `RobotObservation` and the `RobotInterface` protocol.

A controller written against `RobotInterface` needs nothing else, so the same code drives the
simulated MMO-700 (`proact.sim.interface.SimRobotInterface`) and the real one (the ROS 2 bridge in
`proact.ros2`):

- `read()` → `RobotObservation`: time, arm joint positions and velocities (encoders), base pose
  and body velocity from the base's odometry, the EE wrench from the F/T sensor (zeroed at the
  trial start), and the latest motion-capture poses of the object and the robot base (120 Hz);
- `send(u)`: the velocity command ``u = [q̇_1..q̇_6, v_x, v_y, ω_z]`` (rad/s; m/s, m/s, rad/s in
  the base frame), at 500 Hz.

Frames and orders follow ``docs/conventions.md``: ``wrench_ee`` is ``(f, tau)`` in ``ee``
coordinates at the ``ee`` origin (the wrench the object exerts on the robot), poses are
``[x, y, z, qx, qy, qz, qw]`` in the world.

This module lives in the robot layer (numpy only) so that the controllers (`proact.control`),
the simulator and the robot bridge all import it from below.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["RobotInterface", "RobotObservation"]

Array = NDArray[np.float64]


@dataclass(slots=True)
class RobotObservation:
    """One reading of everything the robot offers (SI units). Treat it as read-only (it is not
    frozen: a frozen dataclass costs 5x more to build, and one is built every 2 ms).

    Attributes:
        t: time since the trial start (s).
        q_arm: UR10e joint positions (6,) rad, base to wrist 3.
        qdot_arm: joint velocities (6,) rad/s.
        base_pose_odom: base pose ``(x, y, yaw)`` in the world from odometry (m, m, rad); it starts
            at the true pose and drifts with wheel slip.
        base_twist: base body velocity ``(v_x, v_y, omega_z)`` from odometry (m/s base frame,
            rad/s).
        wrench_ee: F/T reading ``(f, tau)`` (6,) in ``ee`` coordinates (N, N m).
        mocap: ``{"object": pose7, "robot_base": pose7, "t_mocap": t}``: the latest capture and its
            time (s); ``robot_base`` is the ``base`` frame (on the floor under the base centre).
    """

    t: float
    q_arm: Array
    qdot_arm: Array
    base_pose_odom: Array
    base_twist: Array
    wrench_ee: Array
    mocap: Mapping[str, Array | float] = field(default_factory=dict)


@runtime_checkable
class RobotInterface(Protocol):
    """The robot as a controller sees it."""

    def read(self) -> RobotObservation:
        """The latest observation."""
        ...

    def send(self, u: ArrayLike) -> None:
        """Command ``u`` (9,) for the next control period (2 ms)."""
        ...
