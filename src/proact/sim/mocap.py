r"""Motion capture: object and robot-base poses at 120 Hz, as the paper's OptiTrack system gives.

Sample and hold: a sample of every tracked body is taken at :math:`t_k = t_0 + k/f` (the first
control tick at or after it; the recorded sample time is that tick's time) and becomes visible
``latency_s`` later; between samples the reader sees the last visible one. Each sample carries
white noise: position :math:`\mathcal N(0, \sigma_p^2)` per axis, rotation
:math:`R_{meas} = R\,\exp([\delta]_\times)` with :math:`\delta \sim \mathcal N(0, \sigma_r^2)` per
axis (right-multiplied, as `proact.sim.dyad.add_mocap_noise`). Poses are ``[x, y, z, qx, qy, qz,
qw]`` (scalar last), each body's quaternions kept sign continuous from sample to sample.

Defaults (``MocapParams``): 120 Hz (the paper, §V); 0.2 mm and 0.05° (the order of a calibrated
OptiTrack system's rigid-body jitter: an assumption); no latency (OptiTrack's is a few ms; set it
where it matters).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.errors import InputError

#: a true pose ``[x, y, z, qx, qy, qz, qw]``: an array or plain floats
PoseLike = NDArray[np.float64] | Sequence[float]

__all__ = ["Mocap", "MocapParams", "MocapSample"]

NOISE_CHUNK = 1024  # samples of standard normals drawn at once


@dataclass(frozen=True)
class MocapParams:
    """Rate (Hz), noise (m, deg per axis) and latency (s) of the motion-capture system."""

    rate_hz: float = 120.0
    position_std: float = 2e-4
    rotation_std_deg: float = 0.05
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise InputError(f"MocapParams.{name}: expected a finite number, got {value!r}")
        if self.rate_hz <= 0:
            raise InputError(f"MocapParams.rate_hz: must be > 0 Hz, got {self.rate_hz!r}")
        for name in ("position_std", "rotation_std_deg", "latency_s"):
            if getattr(self, name) < 0:
                raise InputError(f"MocapParams.{name}: must be >= 0, got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class MocapSample:
    """One capture: ``t`` (s) and ``poses`` {body name: pose7 (7,)}."""

    t: float
    poses: Mapping[str, NDArray[np.float64]]


def _noisy_pose(
    pose7: list[float], z: list[float], pos_std: float, rot_std: float
) -> NDArray[np.float64]:
    """``pose7`` with position noise ``pos_std * z[:3]`` and the rotation right-multiplied by
    ``exp(rot_std * z[3:])``."""
    x, y, zz, qx, qy, qz, qw = pose7
    dx, dy, dz = rot_std * z[3], rot_std * z[4], rot_std * z[5]
    angle = math.sqrt(dx * dx + dy * dy + dz * dz)
    if angle > 1e-12:
        s = math.sin(0.5 * angle) / angle
        bx, by, bz, bw = dx * s, dy * s, dz * s, math.cos(0.5 * angle)
    else:
        bx, by, bz, bw = 0.5 * dx, 0.5 * dy, 0.5 * dz, 1.0
    # q * b (Hamilton product, scalar last)
    rw = qw * bw - qx * bx - qy * by - qz * bz
    rx = qw * bx + qx * bw + qy * bz - qz * by
    ry = qw * by - qx * bz + qy * bw + qz * bx
    rz = qw * bz + qx * by - qy * bx + qz * bw
    n = math.sqrt(rx * rx + ry * ry + rz * rz + rw * rw)
    px, py, pz = pos_std * z[0], pos_std * z[1], pos_std * z[2]
    return np.array([x + px, y + py, zz + pz, rx / n, ry / n, rz / n, rw / n])


class Mocap:
    """The capture system for the bodies `bodies`: `update` every control tick, `latest` to read."""

    def __init__(
        self, params: MocapParams, rng: np.random.Generator, bodies: tuple[str, ...]
    ) -> None:
        if not bodies:
            raise ValueError("Mocap: needs at least one body name")
        self.params = params
        self.rng = rng
        self.bodies = tuple(bodies)
        self.period = 1.0 / params.rate_hz
        self._rot_std = math.radians(params.rotation_std_deg)
        self._pending: deque[MocapSample] = deque()
        self._visible: MocapSample | None = None
        self._last_q: dict[str, list[float]] = {}
        self._k = 0
        self._t0 = 0.0
        self._due = self._t0 + self._k * self.period - 1e-9  # when the next sample is due
        self._z: list[list[float]] = []
        self._zi = 0

    def reset(self, t: float, poses: Callable[[], Mapping[str, PoseLike]]) -> None:
        """Start capturing at time `t` with a first sample now (visible at once: the system was
        already running before the trial)."""
        self._pending.clear()
        self._last_q.clear()
        self._t0 = float(t)
        self._k = 1
        self._due = self._t0 + self._k * self.period - 1e-9
        self._visible = self._capture(t, poses())

    def update(self, t: float, poses: Callable[[], Mapping[str, PoseLike]]) -> bool:
        """Capture if a sample is due at `t` (s); `poses` gives the true poses, called only then.
        Returns True if a sample was taken."""
        taken = False
        if t >= self._due:  # the time of the next sample (`_k`), less 1 ns
            self._pending.append(self._capture(t, poses()))
            while t >= self._t0 + self._k * self.period - 1e-9:
                self._k += 1
            self._due = self._t0 + self._k * self.period - 1e-9
            taken = True
        pending = self._pending
        if pending:
            lat = self.params.latency_s
            while pending and pending[0].t + lat <= t + 1e-9:
                self._visible = pending.popleft()
        return taken

    def latest(self) -> MocapSample:
        """The newest visible sample."""
        if self._visible is None:
            raise ValueError("Mocap.latest: no sample yet (call reset() first)")
        return self._visible

    def _capture(self, t: float, true_poses: Mapping[str, PoseLike]) -> MocapSample:
        out: dict[str, NDArray[np.float64]] = {}
        for name in self.bodies:
            if name not in true_poses:
                raise ValueError(f"Mocap: no pose given for tracked body {name!r}")
            if self._zi >= len(self._z):  # standard normals drawn in blocks
                self._z = self.rng.standard_normal((NOISE_CHUNK, 6)).tolist()
                self._zi = 0
            z = self._z[self._zi]
            self._zi += 1
            true = true_poses[name]
            values = true.tolist() if isinstance(true, np.ndarray) else [float(v) for v in true]
            pose = _noisy_pose(values, z, self.params.position_std, self._rot_std)
            prev = self._last_q.get(name)
            if (
                prev is not None
                and prev[0] * pose[3] + prev[1] * pose[4] + prev[2] * pose[5] + prev[3] * pose[6]
                < 0.0
            ):
                pose[3:] *= -1.0
            self._last_q[name] = pose[3:].tolist()
            pose.flags.writeable = False  # shared by every observation until the next capture
            out[name] = pose
        return MocapSample(t=float(t), poses=out)
