r"""A 6-axis force-torque sensor at the end effector, like the UR10e's built-in one.

**What it measures.** The wrench the object exerts on the robot's cup, ``(f, tau)`` in ``ee``
coordinates at the ``ee`` origin (N, N·m) — `proact.sim.grasp.SuctionGrasp.wrench_ee`. Sign: a
person pushing the object towards the robot gives a force along the push, so the admittance layer
(`proact.control.admittance`), which integrates this wrench into an ee velocity, moves the robot
the way the person pushes. Like UR's ``get_tcp_force`` after payload compensation, the reading
contains neither the tool's weight nor its inertia (the cup's mass is part of the robot's model).

**Errors.** Each reading (500 Hz, averaged over the control period's physics steps) is

.. math:: \hat w_t = w_t + b_t + n_t - o, \qquad
          b_{t+\Delta t} = b_t + \sigma_d\sqrt{\Delta t}\,\eta_t,

with white noise :math:`n_t \sim \mathcal N(0, \sigma_n^2)` per axis, a bias :math:`b` that starts
uniform within the sensor's accuracy and drifts as a random walk, and the zeroing offset :math:`o`:
`FTSensor.zero` sets :math:`o` to the mean of the last ``zero_samples`` raw readings, as the
paper zeroes the sensor before each trial.

Parameters (``FTSensorParams``): UR10e datasheet figures as recalled (not re-verified in the
searchable sources): force range 100 N, precision 5.0 N, accuracy 5.5 N; torque range 10 N·m,
precision 0.2 N·m, accuracy 0.5 N·m. The initial bias is drawn within the accuracy; the noise
(0.4 N, 0.02 N·m per axis) and drift (0.05 N/√s, 0.002 N·m/√s: ~0.4 N and 0.015 N·m after a
60 s trial) are assumptions of the order reported for the e-Series sensor at rest; the datasheet
precision is the larger spread over poses and temperature, which zeroing before each trial removes.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.errors import InputError

__all__ = ["FTSensor", "FTSensorParams"]

NOISE_CHUNK = 4096


@dataclass(frozen=True)
class FTSensorParams:
    """Noise, bias and drift of the simulated F/T sensor (per axis; N for forces, N·m for
    torques)."""

    noise_force: float = 0.4
    noise_torque: float = 0.02
    bias_force: float = 5.5  # initial bias drawn uniformly within +-this (the accuracy)
    bias_torque: float = 0.5
    drift_force: float = 0.05  # N/sqrt(s), random-walk intensity
    drift_torque: float = 0.002  # N m/sqrt(s)
    zero_samples: int = 25  # readings averaged by `zero` (50 ms at 500 Hz)

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "zero_samples":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise InputError(
                        f"FTSensorParams.zero_samples: expected an integer >= 1, got {value!r}"
                    )
            elif (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0)
            ):
                raise InputError(
                    f"FTSensorParams.{name}: expected a finite number >= 0, got {value!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class FTSensor:
    """The sensor: `read` once per control period (``dt`` s), `zero` before a trial."""

    def __init__(self, params: FTSensorParams, rng: np.random.Generator, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: expected a positive sampling period in s, got {dt!r}")
        self.params = params
        self.rng = rng
        self.dt = float(dt)
        p = params
        scale = np.array([p.bias_force] * 3 + [p.bias_torque] * 3)
        self.initial_bias = rng.uniform(-1.0, 1.0, 6) * scale
        self._noise = np.array([p.noise_force] * 3 + [p.noise_torque] * 3)
        self._drift = np.array([p.drift_force] * 3 + [p.drift_torque] * 3) * math.sqrt(self.dt)
        self.offset = np.zeros(6)
        self._recent: deque[list[float]] = deque(maxlen=p.zero_samples)
        self._z: list[list[float]] = []
        self._zi = 0
        self._bias = self.initial_bias.tolist()
        self._offset = [0.0] * 6
        self._noise_l = self._noise.tolist()
        self._drift_l = self._drift.tolist()

    def read(self, wrench_true: NDArray[np.float64] | Sequence[float]) -> NDArray[np.float64]:
        """The measured wrench (6,) for the true wrench ``(f, tau)`` at the ``ee`` origin."""
        if self._zi >= len(self._z):  # standard normals drawn in blocks (per-call draws cost more)
            self._z = self.rng.standard_normal((NOISE_CHUNK, 12)).tolist()
            self._zi = 0
        z = self._z[self._zi]
        self._zi += 1
        w = wrench_true.tolist() if isinstance(wrench_true, np.ndarray) else wrench_true
        b, n, dr, o = self._bias, self._noise_l, self._drift_l, self._offset
        raw = []
        for i in range(6):
            b[i] += dr[i] * z[6 + i]
            raw.append(float(w[i]) + b[i] + n[i] * z[i])
        self._recent.append(raw)
        return np.array([raw[i] - o[i] for i in range(6)])

    def zero(self) -> None:
        """Zero the sensor: the offset becomes the mean of the last ``zero_samples`` raw
        readings."""
        if not self._recent:
            raise ValueError("FTSensor.zero: no reading yet (call read() first)")
        self.offset = np.mean(np.asarray(self._recent), axis=0)
        self._offset = self.offset.tolist()
