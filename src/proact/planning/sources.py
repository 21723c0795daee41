r"""Nominal twist sources: one interface for everything that proposes the object's next motion.

At every 20 Hz update a source receives what the robot really has -- the object's pose history
from motion capture, the body twists between consecutive poses, the layout's global reference
path and the goal -- and returns :math:`K` future body twists of the object,

.. math::
    \hat{\xi}^o_{t+1:t+K} \in \mathbb{R}^{K \times 6}, \quad
    \hat{\xi}^o_{t+k} = (v_x, v_y, v_z, \omega_x, \omega_y, \omega_z) \ \text{(m/s, rad/s)},

row :math:`k-1` the body twist (object frame) that carries the pose at step :math:`t+k-1` to
the pose at step :math:`t+k`. The closed loop sends the first row to the controller (paper §IV);
the prediction benchmark compares all :math:`K` rows with what the dyad did.

Sources (paper §V):

- :class:`Zero`: no nominal motion, the *Compliance-only* controller (alias :data:`CompliantOnly`),
- :class:`ConstantTwist`: :math:`\hat{\xi}^o_{t+1:t+K} = \xi^o_t`, the most recent twist,
- :class:`proact.planning.mpc.MPC`: goal-directed receding-horizon planning,
- :class:`Learned`: the transformer of §IV-A through :class:`proact.learning.predictor.Predictor`.

:class:`SourceInput` is built from the online mocap buffer (:meth:`SourceInput.from_poses`) or
from a recorded trial at a window's current step (:func:`trial_inputs`), with the same twist
definition as training (:func:`proact.data.preprocess.object_twists`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.errors import InputError
from proact.geometry.lie import matrix_to_pose7, pose7_to_matrix
from proact.rates import SOURCE_RATE_HZ
from proact.workspace import Pose2D

if TYPE_CHECKING:
    from proact.data.trial import Trial
    from proact.learning.predictor import Predictor

__all__ = [
    "CompliantOnly",
    "ConstantTwist",
    "Learned",
    "SourceInput",
    "TwistSource",
    "Zero",
    "trial_inputs",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SourceInput:
    """What a twist source sees at one 20 Hz update (``world`` frame, SI units).

    Attributes:
        T_world_obj_hist: ``(T+1, 4, 4)`` object poses at ``rate_hz``, oldest first; the last is
            the current pose :math:`T_t`.
        twists_hist: ``(T, 6)`` body twists :math:`\\xi_{t-T+1..t}`, ``twists_hist[j]`` =
            :math:`\\log_6(T_j^{-1} T_{j+1}) / \\Delta t` for consecutive rows ``j, j+1`` of
            ``T_world_obj_hist`` (m/s, rad/s); the last is the current twist :math:`\\xi_t`.
        reference_path: ``(M, 2)`` the layout's global reference path (m), M >= 2.
        goal: the object's goal pose, or None: the end of the reference path.
        t: time of the current pose (s); sources that warm-start use it to count elapsed steps.
        rate_hz: sampling rate of the history (Hz).

    Arrays are not copied (views into a trial's arrays are fine); sources never modify them.
    """

    T_world_obj_hist: Array
    twists_hist: Array
    reference_path: Array
    goal: Pose2D | None = None
    t: float = 0.0
    rate_hz: float = SOURCE_RATE_HZ

    def __post_init__(self) -> None:
        T = np.asarray(self.T_world_obj_hist, dtype=np.float64)
        xi = np.asarray(self.twists_hist, dtype=np.float64)
        path = np.asarray(self.reference_path, dtype=np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or T.shape[0] < 2:
            raise ValueError(
                "SourceInput.T_world_obj_hist: expected shape (T+1, 4, 4) with T >= 1, "
                f"got {T.shape}"
            )
        if xi.shape != (T.shape[0] - 1, 6):
            raise ValueError(
                f"SourceInput.twists_hist: expected shape ({T.shape[0] - 1}, 6) to match "
                f"{T.shape[0]} poses, got {xi.shape}"
            )
        if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 2:
            raise ValueError(
                f"SourceInput.reference_path: expected shape (M, 2) with M >= 2, got {path.shape}"
            )
        for name, a in (
            ("T_world_obj_hist", T[-1]),
            ("twists_hist", xi[-1]),
            ("reference_path", path),
        ):
            # The current pose and twist are what every source reads; full checks belong upstream.
            if not np.all(np.isfinite(a)):
                raise ValueError(f"SourceInput.{name}: contains non-finite values")
        if self.goal is not None and not isinstance(self.goal, Pose2D):
            raise ValueError(
                f"SourceInput.goal: expected a Pose2D or None, got {type(self.goal).__name__}"
            )
        if not (np.isfinite(self.t)):
            raise ValueError(f"SourceInput.t: must be finite, got {self.t!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"SourceInput.rate_hz: must be positive, got {self.rate_hz!r}")
        object.__setattr__(self, "T_world_obj_hist", T)
        object.__setattr__(self, "twists_hist", xi)
        object.__setattr__(self, "reference_path", path)

    @property
    def history(self) -> int:
        """T, the number of history twists."""
        return int(self.twists_hist.shape[0])

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def T_world_obj(self) -> Array:
        """The current pose (4, 4)."""
        return self.T_world_obj_hist[-1]

    @property
    def twist_obj_body(self) -> Array:
        """The current body twist ξ_t (6,)."""
        return self.twists_hist[-1]

    def goal_xy(self) -> Array:
        """The goal position (2,): ``goal`` or the last reference-path point."""
        return self.goal.position if self.goal is not None else self.reference_path[-1].copy()

    @classmethod
    def from_poses(
        cls,
        T_world_obj: ArrayLike,
        reference_path: ArrayLike,
        goal: Pose2D | None = None,
        t: float = 0.0,
        rate_hz: float = SOURCE_RATE_HZ,
        *,
        validate: bool = True,
    ) -> SourceInput:
        """From the online buffer: the last T+1 poses ``(T+1, 4, 4)`` at ``rate_hz``; the twists
        come from consecutive poses exactly as in training (`object_twists`). ``validate=False``:
        the poses are checked transforms (`object_twists`' ``validate``), e.g. the controller's
        history of `proact.geometry.lie.pose7_to_matrix` results."""
        from proact.data.preprocess import object_twists

        T = np.asarray(T_world_obj, dtype=np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or T.shape[0] < 2:
            raise ValueError(f"T_world_obj: expected shape (T+1, 4, 4) with T >= 1, got {T.shape}")
        return cls(
            T,
            object_twists(T, 1.0 / rate_hz, validate=validate),
            np.asarray(reference_path, dtype=np.float64),
            goal,
            t,
            rate_hz,
        )

    @classmethod
    def from_pose7(
        cls,
        pose7: ArrayLike,
        reference_path: ArrayLike,
        goal: Pose2D | None = None,
        t: float = 0.0,
        rate_hz: float = SOURCE_RATE_HZ,
    ) -> SourceInput:
        """As :meth:`from_poses` from ``[x, y, z, qx, qy, qz, qw]`` rows ``(T+1, 7)``."""
        return cls.from_poses(pose7_to_matrix(pose7), reference_path, goal, t, rate_hz)


def trial_inputs(
    trial: Trial,
    steps: ArrayLike,
    history: int,
    reference_path: ArrayLike,
    goal: Pose2D | None = None,
    horizon: int = 0,
) -> Iterator[tuple[SourceInput, Array]]:
    """Inputs at current steps ``steps`` of a trial already at the source rate, with the ground
    truth.

    For each step t (``history <= t <= N - 1 - horizon``) yields ``(SourceInput, future)``: the
    input holds poses :math:`T_{t-T..t}` and twists :math:`\\xi_{t-T+1..t}` (views into arrays
    computed once per trial), ``future (horizon, 6)`` the twists :math:`\\xi_{t+1..t+K}` --
    exactly the windows of :func:`proact.data.preprocess.build_windows` at ``t_index = t``.
    The trial must be regularly sampled (pass it through `proact.data.preprocess.downsample`).
    """
    from proact.data.preprocess import object_twists

    steps_arr = np.asarray(steps, dtype=np.int64).reshape(-1)
    n = trial.n_samples
    if history < 1 or horizon < 0:
        raise ValueError(f"history must be >= 1 and horizon >= 0, got {history}, {horizon}")
    if steps_arr.size and (steps_arr.min() < history or steps_arr.max() > n - 1 - horizon):
        raise ValueError(
            f"trial {trial.trial_id!r}: steps must lie in [{history}, {n - 1 - horizon}] "
            f"for T = {history}, K = {horizon} and {n} samples"
        )
    rate = float(trial.meta.get("rate_hz", SOURCE_RATE_HZ))
    T_all = pose7_to_matrix(trial.pose7)
    xi = object_twists(T_all, 1.0 / rate)  # xi[j] = ξ_{j+1}
    path = np.asarray(reference_path, dtype=np.float64)
    for t in steps_arr.tolist():
        obs = SourceInput(
            T_all[t - history : t + 1], xi[t - history : t], path, goal, float(trial.t[t]), rate
        )
        yield obs, xi[t : t + horizon]


class TwistSource(ABC):
    """A nominal twist source: ``predict(SourceInput) -> (K, 6)`` body twists (m/s, rad/s).

    ``horizon`` is K. ``reset()`` forgets any state carried between updates (warm starts), at
    the start of a trial or episode. ``predict_many`` runs consecutive updates in order;
    sources without state between updates may batch them.
    """

    name: str = "source"
    horizon: int

    def reset(self) -> None:  # noqa: B027 (a default no-op, not abstract: stateless sources keep it)
        """Forget state carried between updates (none by default)."""

    @abstractmethod
    def predict(self, obs: SourceInput) -> Array:
        """The next K body twists ``(K, 6)`` float64 at the current step of ``obs``."""

    def predict_many(self, observations: Sequence[SourceInput]) -> Array:
        """``(B, K, 6)`` for updates given in time order (one call to `predict` each, by
        default)."""
        out = np.zeros((len(observations), self.horizon, 6))
        for i, obs in enumerate(observations):
            out[i] = self.predict(obs)
        return out


def _check_horizon(horizon: int) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise InputError(f"horizon: must be a positive integer number of steps, got {horizon!r}")
    return int(horizon)


class Zero(TwistSource):
    """No nominal motion: :math:`\\hat{\\xi} = 0`. The robot only follows the person's wrench
    through the admittance layer -- the paper's *Compliance-only* controller."""

    name = "compliance_only"

    def __init__(self, horizon: int = 20) -> None:
        self.horizon = _check_horizon(horizon)

    def predict(self, obs: SourceInput) -> Array:
        return np.zeros((self.horizon, 6))


#: The paper's name for the controller that uses the zero source.
CompliantOnly = Zero


class ConstantTwist(TwistSource):
    """Constant Twist (§V-A): :math:`\\hat{\\xi}^o_{t+1:t+K} = \\xi^o_t`, the most recent body twist
    propagated K times (the constant-velocity baseline of short-term motion prediction)."""

    name = "constant_twist"

    def __init__(self, horizon: int = 20) -> None:
        self.horizon = _check_horizon(horizon)

    def predict(self, obs: SourceInput) -> Array:
        return np.repeat(obs.twists_hist[-1:].astype(np.float64), self.horizon, axis=0)

    def predict_many(self, observations: Sequence[SourceInput]) -> Array:
        last = (
            np.stack([obs.twists_hist[-1] for obs in observations])
            if observations
            else np.zeros((0, 6))
        )
        return np.repeat(last[:, None, :], self.horizon, axis=1)


class Perturbed(TwistSource):
    """Another source's prediction plus seeded Gaussian noise of standard deviation `std` (m/s,
    rad/s) on every component: a sensitivity probe (how much do outcomes move when predictions
    differ in their last digits, as they do between CPUs), never a controller of its own.
    `reset` restarts the noise stream, so a trial's noise depends only on `seed`. Every other
    attribute is the inner source's (e.g. the learned model's ``history``, which the controller
    reads to size its buffer: without it the wrapped model got 1 history step and refused)."""

    def __init__(self, inner: TwistSource, std: float, seed: int = 0) -> None:
        if not (isinstance(std, (int, float)) and math.isfinite(std) and std >= 0):
            raise InputError(f"Perturbed: std must be a non-negative number, got {std!r}")
        self.inner = inner
        self.std = float(std)
        self.seed = int(seed)
        self.horizon = inner.horizon
        self.name = f"{inner.name}+noise({self.std:g})"
        self._rng = np.random.default_rng(self.seed)

    def __getattr__(self, name: str):
        if name == "inner":  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()
        self._rng = np.random.default_rng(self.seed)

    def predict(self, obs: SourceInput) -> Array:
        out = self.inner.predict(obs)
        return out + self.std * self._rng.standard_normal(out.shape)


class Learned(TwistSource):
    """The learned model of §IV-A (:class:`~proact.learning.predictor.Predictor`).

    Tokens come from :func:`proact.data.preprocess.model_inputs_batch`, the function that builds
    the training windows, with the local-path settings stored in the checkpoint: the last T
    poses of the input in the current object frame and the local reference path in its planar
    frame. The input must hold at least the model's T history steps.
    """

    name = "learned"

    def __init__(self, predictor: Predictor, batch_size: int = 512) -> None:
        self.predictor = predictor
        self.horizon = int(predictor.horizon)
        self.history = int(predictor.history)
        self.batch_size = int(batch_size)
        self._window = predictor.window_config()

    @classmethod
    def from_checkpoint(
        cls, directory: str | Path, backend: str = "auto", num_threads: int = 1
    ) -> Learned:
        from proact.learning.predictor import Predictor

        return cls(Predictor.from_checkpoint(directory, backend=backend, num_threads=num_threads))

    def _tokens(self, observations: Sequence[SourceInput]) -> tuple[np.ndarray, np.ndarray]:
        from proact.data.preprocess import model_inputs_batch

        T = self.history
        w = self._window
        for obs in observations:
            if obs.history < T:
                raise InputError(
                    f"Learned: the model needs {T} history steps, the input has {obs.history}"
                )
            if abs(obs.rate_hz - w.rate_hz) > 1e-9:
                raise InputError(
                    f"Learned: the model runs at {w.rate_hz:g} Hz, the input is at "
                    f"{obs.rate_hz:g} Hz"
                )
        path = observations[0].reference_path
        if any(
            obs.reference_path is not path and not np.array_equal(obs.reference_path, path)
            for obs in observations
        ):
            raise ValueError(
                "Learned.predict_many: all inputs of one batch must share the reference path"
            )
        pose7 = matrix_to_pose7(np.stack([obs.T_world_obj_hist[-T:] for obs in observations]))
        xi = np.stack([obs.twists_hist[-T:] for obs in observations])
        return model_inputs_batch(pose7, xi, path, w.path_points, w.path_spacing, w.path_behind)

    def predict(self, obs: SourceInput) -> Array:
        state, path = self._tokens([obs])
        return self.predictor.predict(state[0], path[0])

    def predict_many(self, observations: Sequence[SourceInput]) -> Array:
        out = np.zeros((len(observations), self.horizon, 6))
        for i in range(0, len(observations), self.batch_size):
            chunk = observations[i : i + self.batch_size]
            state, path = self._tokens(chunk)
            out[i : i + len(chunk)] = self.predictor.predict_batch(state, path)
        return out
