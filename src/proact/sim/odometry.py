"""Wheel odometry of the simulated base: the measured base velocity (per-trial scale errors and
white noise) integrated into a pose at the control rate (`proact.sim.episode`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from proact.errors import InputError

__all__ = ["NOISE_CHUNK", "Odometry", "OdometryParams"]

NOISE_CHUNK = 4096  # odometry noise drawn in blocks


@dataclass(frozen=True)
class OdometryParams:
    """Wheel odometry errors: per-trial scale errors of the measured base velocity (relative, per
    axis of ``(v_x, v_y)`` and of ``omega_z``) and white velocity noise (m/s, rad/s).

    Defaults: 1 % scale error (Neobotix's localisation for the MPO-700 assumes odometry errors of
    0.01 m/m and 0.01 rad/rad, ``neo_mpo_700-2`` ``navigation.yaml``), 5 mm/s and 5 mrad/s noise
    (assumption)."""

    scale_std: float = 0.01
    yaw_scale_std: float = 0.01
    velocity_noise: float = 0.005
    yaw_rate_noise: float = 0.005

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0)
            ):
                raise InputError(
                    f"OdometryParams.{name}: expected a finite number >= 0, got {value!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Odometry:
    """The odometry of one trial: `rng` draws the scale errors now and the noise as it goes.

    `start` sets the pose; `update` integrates one period of the true base body velocity;
    ``pose`` ``[x, y, yaw]`` and ``twist`` ``(v_x, v_y, omega_z)`` (measured) are the latest.
    """

    def __init__(self, params: OdometryParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._scale = [
            *(1.0 + params.scale_std * rng.standard_normal(2)).tolist(),
            1.0 + params.yaw_scale_std * float(rng.standard_normal()),
        ]
        self._noise: list[list[float]] = []
        self._i = 0
        self.pose = [0.0, 0.0, 0.0]
        self.twist = (0.0, 0.0, 0.0)

    def start(self, x: float, y: float, yaw: float) -> None:
        """Start at the pose ``(x, y, yaw)`` at rest."""
        self.pose = [x, y, yaw]
        self.twist = (0.0, 0.0, 0.0)

    def update(self, vx: float, vy: float, wz: float, dt: float) -> None:
        """Integrate the measured base body velocity (scale errors + noise) over `dt` (s), from
        the true one ``(vx, vy, wz)``."""
        p = self.params
        if self._i >= len(self._noise):
            self._noise = self._rng.standard_normal((NOISE_CHUNK, 3)).tolist()
            self._i = 0
        z = self._noise[self._i]
        self._i += 1
        sx, sy, sw = self._scale
        mvx = vx * sx + p.velocity_noise * z[0]
        mvy = vy * sy + p.velocity_noise * z[1]
        mwz = wz * sw + p.yaw_rate_noise * z[2]
        x, y, yaw = self.pose
        yaw_mid = yaw + 0.5 * mwz * dt
        c, s = math.cos(yaw_mid), math.sin(yaw_mid)
        self.pose = [
            x + (c * mvx - s * mvy) * dt,
            y + (s * mvx + c * mvy) * dt,
            yaw + mwz * dt,
        ]
        self.twist = (mvx, mvy, mwz)
