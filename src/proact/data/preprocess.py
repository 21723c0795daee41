r"""The paper's preprocessing (§IV-A "Training"): from trials to model windows.

One code path serves training (:func:`build_windows`) and the online 20 Hz predictor
(:func:`make_model_inputs`, :func:`make_model_inputs_from_poses`): both build their tokens with
the body of :func:`model_inputs_batch` (the online functions skip the checks their own checks
make redundant; the tokens are the same bits).

Definitions (rate :math:`f = 20` Hz, :math:`\Delta t = 1/f`):

- **Downsampling** (:func:`downsample`): a regularly sampled trial at rate :math:`f_0` with
  :math:`f_0/f` an integer :math:`m` (200 Hz → every 10th sample, 120 Hz → every 6th) keeps
  samples :math:`0, m, 2m, \dots`. Otherwise (irregular time stamps, or e.g. 50 Hz) it is
  resampled at :math:`t_0 + k\Delta t`: positions linearly, orientations by SLERP.
- **Twists** (:func:`object_twists`): :math:`\xi_k = \log_6(T_{k-1}^{-1} T_k)/\Delta t`, the body
  twist (linear, angular) that carries pose :math:`k-1` to pose :math:`k`, in the object frame.
  ``object_twists(T)[j]`` is :math:`\xi_{j+1}`; :math:`\xi_k` uses only poses up to :math:`k`.
- **Window** at current step :math:`t`: history poses :math:`T_{t-T+1..t}` and twists
  :math:`\xi_{t-T+1..t}` (so :math:`T+1` poses :math:`T_{t-T..t}` are needed), future twists
  :math:`\xi_{t+1..t+K}`. Valid :math:`t`: :math:`T \le t \le N-1-K` for a trial of :math:`N`
  samples, every ``stride`` steps: :math:`\lfloor (N-1-K-T)/s \rfloor + 1` windows.
- **State token** (13): :math:`T_{cur}^{-1} T_k` as ``[x, y, z, qx, qy, qz, qw]`` (quaternion sign
  continuous along the window, the current one the identity ``[0, 0, 0, 1]``) then
  :math:`\xi_k` (each twist in its own body frame: a body twist needs no re-expression).
- **Path tokens** (P x 2): the local segment of the layout's reference path
  (:func:`proact.geometry.polyline.local_segments`: ``P`` points ``spacing`` apart from
  ``behind`` metres before the closest point to the object's xy position) expressed in the
  current object's *planar* frame: origin at its xy position, x axis along its yaw
  (:func:`proact.geometry.lie.yaw_from_matrix`). The path has no height, so the planar frame is
  the 2-D restriction of the current object frame.
- **Reference path** (:func:`proact.data.reference_paths.reference_path_from_trials`, re-exported
  here): the average of the demonstrated object paths of one layout, see there.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from proact.data.reference_paths import (
    DEFAULT_PATH_SPACING,
    dataset_reference_paths,
    reference_path_from_trials,
    reference_paths_by_layout,
)
from proact.data.trial import Dataset, Trial
from proact.errors import DataFileError, InputError
from proact.geometry.lie import (
    body_twists_and_pose7,
    body_twists_from_poses,
    matrix_to_pose7,
    pose7_to_matrix,
    quat_make_continuous,
    quat_multiply,
    quat_to_rotation_matrix,
    validate_transforms,
    yaw_from_matrix,
)
from proact.geometry.polyline import Polyline, local_segments
from proact.io_atomic import atomic_path
from proact.rates import SOURCE_RATE_HZ

__all__ = [
    "DEFAULT_HISTORY",
    "DEFAULT_HORIZON",
    "DEFAULT_PATH_BEHIND",
    "DEFAULT_PATH_POINTS",
    "DEFAULT_PATH_SPACING",
    "DEFAULT_RATE_HZ",
    "STATE_DIM",
    "WindowConfig",
    "WindowSet",
    "build_windows",
    "downsample",
    "make_model_inputs",
    "make_model_inputs_from_poses",
    "model_inputs_batch",
    "object_twists",
    "reference_path_from_trials",
    "reference_paths_by_layout",
]

log = logging.getLogger(__name__)

#: Model rate (Hz): "We downsample trajectories from 200 Hz to 20 Hz" (§IV-A), the source rate.
DEFAULT_RATE_HZ = SOURCE_RATE_HZ
#: T: 60 steps = 3 s of history, the deployed model (§V, "3 s history").
DEFAULT_HISTORY = 60
#: K: 20 steps = 1 s prediction horizon, the deployed model (§V).
DEFAULT_HORIZON = 20
#: P: points of the local path. 30 points 0.1 m apart span 2.9 m: from 0.5 m behind the object
#: to 2.4 m ahead, i.e. about 3 s of travel at a carrying speed of 0.8 m/s, well beyond the 1 s
#: horizon, so an upcoming turn is visible before it has to be predicted.
DEFAULT_PATH_POINTS = 30
#: How far (m) the local path starts behind the closest point: shows the model the path's
#: direction at the object even right after a corner.
DEFAULT_PATH_BEHIND = 0.5
#: State token: position (3), quaternion x, y, z, w (4), body twist linear, angular (6).
STATE_DIM = 13

#: A trial counts as regularly sampled when every time step is within this fraction of the median.
REGULAR_JITTER = 0.05


# --------------------------------------------------------------------------- trials -> 20 Hz


def downsample(trial: Trial, rate_hz: float = DEFAULT_RATE_HZ) -> Trial:
    """``trial`` at ``rate_hz`` (definition in the module docstring); meta ``rate_hz`` updated.

    The input rate is measured from the median time step (not taken from meta). Upsampling is
    refused: a trial sampled more slowly than ``rate_hz`` (by more than 5 %) raises DataFileError.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate_hz must be positive, got {rate_hz!r}")
    t = trial.t
    if t.shape[0] < 2:
        raise DataFileError(f"trial {trial.trial_id!r}: needs at least 2 samples to downsample")
    dt = np.diff(t)
    dt_med = float(np.median(dt))
    rate_in = 1.0 / dt_med
    ratio = rate_in / rate_hz
    if ratio < 1.0 - REGULAR_JITTER:
        raise DataFileError(
            f"trial {trial.trial_id!r}: sampled at {rate_in:.3g} Hz, below the target {rate_hz:g} "
            "Hz (upsampling would invent data)"
        )
    regular = bool(np.all(np.abs(dt / dt_med - 1.0) <= REGULAR_JITTER))
    step = round(ratio)
    meta = {**trial.meta, "rate_hz": float(rate_hz), "downsampled_from_hz": round(rate_in, 3)}
    if regular and abs(ratio - step) <= REGULAR_JITTER:
        return Trial(trial.trial_id, t[::step].copy(), trial.pose7[::step].copy(), meta)
    t_new = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    pose = np.empty((t_new.shape[0], 7))
    for i in range(3):
        pose[:, i] = np.interp(t_new, t, trial.pose7[:, i])
    q = Slerp(t, Rotation.from_quat(trial.pose7[:, 3:]))(t_new).as_quat()
    pose[:, 3:] = quat_make_continuous(q)
    return Trial(trial.trial_id, t_new, pose, meta)


def object_twists(T_seq: np.ndarray, dt: float, *, validate: bool = True) -> np.ndarray:
    """Body twists (N−1, 6) of poses ``T_seq`` (N, 4, 4) ``dt`` s apart: ``[j]`` is ξ_{j+1}
    = log6(T_j⁻¹ T_{j+1}) / dt (m/s, rad/s), the twist that reaches pose j+1 (``validate``: as
    `body_twists_from_poses`)."""
    return body_twists_from_poses(T_seq, dt, validate=validate)


# --------------------------------------------------------------------------- model inputs


def model_inputs_batch(
    pose7_hist: np.ndarray,
    twists_hist: np.ndarray,
    reference_path: np.ndarray,
    path_points: int = DEFAULT_PATH_POINTS,
    path_spacing: float = DEFAULT_PATH_SPACING,
    path_behind: float = DEFAULT_PATH_BEHIND,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Model inputs of B windows: ``state (B, T, 13)`` and ``path (B, P, 2)``, float32.

    Args:
        pose7_hist: (B, T, 7) object poses ``[x, y, z, qx, qy, qz, qw]`` in the world, oldest
            first; the last is the current pose :math:`(p_c, q_c)`.
        twists_hist: (B, T, 6) body twists ξ_k at the same steps (m/s, rad/s).
        reference_path: (M, 2) the layout's reference path in the world (m).
        path_points, path_spacing, path_behind: the local path (module docstring).

    Relative pose :math:`T_c^{-1} T_k`: position :math:`R_c^\top (p_k - p_c)`, quaternion
    :math:`\bar q_c \otimes q_k`. Working on quaternions rather than 4x4 matrices saves a
    matrix-to-quaternion conversion per token (the bulk of the cost over a whole dataset).
    """
    pose = np.asarray(pose7_hist, dtype=np.float64)
    xi = np.asarray(twists_hist, dtype=np.float64)
    if pose.ndim != 3 or pose.shape[2] != 7 or pose.shape[1] < 1:
        raise ValueError(f"pose7_hist: expected shape (B, T, 7), got {pose.shape}")
    if xi.shape != (*pose.shape[:2], 6):
        raise ValueError(f"twists_hist: expected shape {(*pose.shape[:2], 6)}, got {xi.shape}")
    if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(xi))):
        raise ValueError("pose7_hist / twists_hist: contain non-finite values")
    q_norm = np.linalg.norm(pose[..., 3:], axis=-1, keepdims=True)
    if np.any(q_norm < 1e-9):
        raise ValueError("pose7_hist: quaternion of zero norm")
    return _tokens(
        pose,
        xi,
        q_norm,
        _reference_polyline(reference_path),
        path_points,
        path_spacing,
        path_behind,
    )


def _tokens(
    pose: np.ndarray,
    xi: np.ndarray,
    q_norm: np.ndarray,
    path: Polyline,
    path_points: int,
    path_spacing: float,
    path_behind: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`model_inputs_batch` after its checks: ``pose (B, T, 7)``, ``xi (B, T, 6)`` float64,
    finite, ``q_norm (B, T, 1)`` the quaternions' norms (none near zero)."""
    q = pose[..., 3:] / q_norm
    R_cur = quat_to_rotation_matrix(q[:, -1])  # (B, 3, 3)
    p_rel = np.matmul(pose[..., :3] - pose[:, -1:, :3], R_cur)  # rows (R_cᵀ (p_k − p_c))ᵀ
    q_cur_conj = q[:, -1:] * np.array([-1.0, -1.0, -1.0, 1.0])
    q_rel = quat_multiply(q_cur_conj, q)
    # Sign continuity anchored at the current step (the identity): reverse, fix, reverse, and make
    # the current one qw = +1 (the input's sign convention must not leak into the tokens).
    q_rel = quat_make_continuous(q_rel[:, ::-1])[:, ::-1]
    q_rel *= np.where(q_rel[:, -1:, 3:] < 0, -1.0, 1.0)
    state = np.concatenate([p_rel, q_rel, xi], axis=-1).astype(np.float32)

    p_xy = pose[:, -1, :2]
    seg_world = local_segments(path, p_xy, path_points, path_spacing, behind=path_behind)
    yaw = yaw_from_matrix(R_cur)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    d = seg_world - p_xy[:, None, :]
    path_local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    return state, path_local.astype(np.float32)


class _ShiftedHistoryCheck:
    """Validates pose histories (N, 4, 4) as transforms (`validate_transforms`, errors naming
    ``name``), checking only the newest pose when the others are the previous validated history
    shifted by one update: the 20 Hz loop's case. The checks are per pose, so the outcome is the
    same as checking all of them."""

    __slots__ = ("_last", "name")

    def __init__(self, name: str) -> None:
        self.name = name
        self._last: np.ndarray | None = None

    def __call__(self, T: np.ndarray) -> np.ndarray:
        last = self._last
        if last is not None and last.shape == T.shape and np.array_equal(last[1:], T[:-1]):
            validate_transforms(T[-1:], self.name)
        else:
            validate_transforms(T, self.name)
        self._last = T.copy()
        return T


_checked_history = _ShiftedHistoryCheck("T_seq")  # make_model_inputs_from_poses
_checked_hist_poses = _ShiftedHistoryCheck("T")  # make_model_inputs


#: The last reference path seen and its `Polyline` (arc lengths, segments): the 20 Hz loop passes
#: the same path at every update, and building the polyline costs about as much as the tokens.
_last_path: tuple[np.ndarray, Polyline] | None = None


def _reference_polyline(reference_path: np.ndarray | Polyline) -> Polyline:
    """`Polyline` of ``reference_path``, reused while the path's values are unchanged (compared,
    not trusted by identity: a caller may refill its array)."""
    global _last_path
    if isinstance(reference_path, Polyline):
        return reference_path
    points = np.asarray(reference_path, dtype=np.float64)
    last = _last_path
    if last is not None and last[0].shape == points.shape and np.array_equal(last[0], points):
        return last[1]
    polyline = Polyline(points)
    _last_path = (points.copy(), polyline)
    return polyline


def make_model_inputs(
    T_world_obj_hist: np.ndarray,
    twists_hist: np.ndarray,
    reference_path: np.ndarray,
    path_points: int = DEFAULT_PATH_POINTS,
    path_spacing: float = DEFAULT_PATH_SPACING,
    path_behind: float = DEFAULT_PATH_BEHIND,
) -> tuple[np.ndarray, np.ndarray]:
    """One window's inputs: ``state_tokens (T, 13)``, ``path_tokens (P, 2)`` (float32).

    ``T_world_obj_hist`` (T, 4, 4) oldest first, ``twists_hist`` (T, 6) the body twists at the
    same steps; see :func:`model_inputs_batch`.
    """
    T_hist = np.asarray(T_world_obj_hist, dtype=np.float64)
    if T_hist.ndim != 3 or T_hist.shape[1:] != (4, 4):
        raise ValueError(f"T_world_obj_hist: expected shape (T, 4, 4), got {T_hist.shape}")
    # model_inputs_batch(matrix_to_pose7(T_hist)[None], twists_hist[None], ...) with the checks
    # that cannot fail here left out (finite poses and unit quaternions by construction).
    pose = matrix_to_pose7(_checked_hist_poses(T_hist), validate=False)[None]
    xi = np.asarray(twists_hist, dtype=np.float64)[None]
    if pose.shape[1] < 1:
        raise ValueError(f"pose7_hist: expected shape (B, T, 7), got {pose.shape}")
    if xi.shape != (*pose.shape[:2], 6):
        raise ValueError(f"twists_hist: expected shape {(*pose.shape[:2], 6)}, got {xi.shape}")
    if not np.all(np.isfinite(xi)):
        raise ValueError("pose7_hist / twists_hist: contain non-finite values")
    q_norm = np.linalg.norm(pose[..., 3:], axis=-1, keepdims=True)
    state, path = _tokens(
        pose,
        xi,
        q_norm,
        _reference_polyline(reference_path),
        path_points,
        path_spacing,
        path_behind,
    )
    return state[0], path[0]


def make_model_inputs_from_poses(
    T_world_obj: np.ndarray, reference_path: np.ndarray, cfg: WindowConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Online use: inputs from the last ``T + 1`` poses (T+1, 4, 4) at ``cfg.rate_hz``.

    The twists ξ_{t−T+1..t} come from consecutive poses exactly as in training.
    """
    cfg = cfg or WindowConfig()
    T_seq = np.asarray(T_world_obj, dtype=np.float64)
    if T_seq.shape != (cfg.history + 1, 4, 4):
        raise ValueError(
            f"T_world_obj: expected the last history + 1 = {cfg.history + 1} poses (T+1, 4, "
            f"4), got {T_seq.shape}"
        )
    # What make_model_inputs(T_seq[1:], object_twists(T_seq, dt), ...) computes, without checking
    # again what body_twists_and_pose7 has checked (shape, finite, rotation blocks) or what holds
    # by construction (finite twists, unit quaternions).
    xi, pose7 = body_twists_and_pose7(_checked_history(T_seq), 1.0 / cfg.rate_hz, validate=False)
    pose = pose7[None]
    q_norm = np.linalg.norm(pose[..., 3:], axis=-1, keepdims=True)
    state, path = _tokens(
        pose,
        xi[None],
        q_norm,
        _reference_polyline(reference_path),
        cfg.path_points,
        cfg.path_spacing,
        cfg.path_behind,
    )
    return state[0], path[0]


# --------------------------------------------------------------------------- windows


@dataclass(frozen=True)
class WindowConfig:
    """Window and token layout. Defaults: the deployed model (T = 60, K = 20 at 20 Hz)."""

    history: int = DEFAULT_HISTORY
    horizon: int = DEFAULT_HORIZON
    rate_hz: float = DEFAULT_RATE_HZ
    path_points: int = DEFAULT_PATH_POINTS
    path_spacing: float = DEFAULT_PATH_SPACING
    path_behind: float = DEFAULT_PATH_BEHIND
    stride: int = 1

    def __post_init__(self) -> None:
        for name in ("history", "horizon", "path_points", "stride"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"WindowConfig.{name} must be a positive integer, got {v!r}")
        for name in ("rate_hz", "path_spacing"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"WindowConfig.{name} must be a positive number, got {v!r}")
        if not (
            isinstance(self.path_behind, (int, float))
            and np.isfinite(self.path_behind)
            and self.path_behind >= 0
        ):
            raise InputError(f"WindowConfig.path_behind must be >= 0, got {self.path_behind!r}")

    @property
    def min_samples(self) -> int:
        """Samples (at ``rate_hz``) a trial needs for one window: T + K + 1."""
        return self.history + self.horizon + 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> WindowConfig:
        return cls(**dict(d))


@dataclass
class WindowSet:
    """Windows of model inputs and targets, N windows.

    ``state (N, T, 13)``, ``path (N, P, 2)``, ``future (N, K, 6)`` (future body twists, m/s and
    rad/s) float32; ``trial_id``, ``pair`` (N,) str; ``t_index`` (N,) int64, the current step t of
    the window in its 20 Hz trial.
    """

    state: np.ndarray
    path: np.ndarray
    future: np.ndarray
    trial_id: np.ndarray
    pair: np.ndarray
    t_index: np.ndarray
    cfg: WindowConfig = field(default_factory=WindowConfig)

    def __post_init__(self) -> None:
        n = self.state.shape[0]
        for name in ("path", "future", "trial_id", "pair", "t_index"):
            if getattr(self, name).shape[0] != n:
                raise ValueError(
                    f"WindowSet.{name} has {getattr(self, name).shape[0]} rows, state has {n}"
                )

    def __len__(self) -> int:
        return int(self.state.shape[0])

    def subset(self, mask_or_index: np.ndarray) -> WindowSet:
        idx = np.asarray(mask_or_index)
        return replace(self, **{k: getattr(self, k)[idx] for k in _ARRAYS})

    def pairs(self) -> list[str]:
        return sorted(set(self.pair.tolist()))

    def split_by_pair(self, frac_train: float = 0.75, seed: int = 0) -> tuple[WindowSet, WindowSet]:
        """(train, validation), disjoint in pairs: ``round(frac_train * n_pairs)`` pairs (at least
        one and at most n_pairs − 1) drawn at random with ``seed`` go to training (§IV-A: "by
        participant pair in a 75/25 ratio"); the fraction is of pairs, not of windows."""
        if not 0.0 < frac_train < 1.0:
            raise InputError(f"frac_train must be in (0, 1), got {frac_train!r}")
        pairs = self.pairs()
        if len(pairs) < 2:
            raise InputError(
                f"cannot split by pair: the windows come from {len(pairs)} pair(s) {pairs}"
            )
        n_train = min(max(round(frac_train * len(pairs)), 1), len(pairs) - 1)
        order = np.random.default_rng(seed).permutation(len(pairs))
        train_pairs = {pairs[i] for i in order[:n_train]}
        in_train = np.isin(self.pair, sorted(train_pairs))
        return self.subset(in_train), self.subset(~in_train)

    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` (uncompressed) with the arrays and the config, atomically."""
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        with atomic_path(path) as tmp, tmp.open("wb") as fh:
            np.savez(fh, **arrays, cfg=np.array(json.dumps(self.cfg.to_dict())))

    @classmethod
    def load(cls, path: str | Path) -> WindowSet:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"{p}: window file not found")
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in (*_ARRAYS, "cfg") if k not in z.files]
            if missing:
                raise DataFileError(f"{p}: not a window file, missing {missing}")
            arrays = {k: z[k] for k in _ARRAYS}
            cfg = WindowConfig.from_dict(json.loads(str(z["cfg"])))
        return cls(**arrays, cfg=cfg)


_ARRAYS = ("state", "path", "future", "trial_id", "pair", "t_index")


def _window_indices(n: int, cfg: WindowConfig) -> np.ndarray:
    """Current steps t of the windows of an n-sample trial: T, T + stride, ..., <= n − 1 − K."""
    return np.arange(cfg.history, n - cfg.horizon, cfg.stride)


def build_windows(
    source: Dataset | Iterable[Trial],
    reference_paths: Mapping[str, np.ndarray] | None = None,
    cfg: WindowConfig | None = None,
    split: str | None = None,
) -> WindowSet:
    """All windows of the trials in ``source`` (definitions in the module docstring).

    Args:
        source: a dataset (``split`` selects "train"/"test"; None: all) or trials at any rate
            (each is downsampled to ``cfg.rate_hz``).
        reference_paths: layout -> (M, 2) path; None: :func:`reference_paths_by_layout` of the
            source (for a dataset, of all its trials).
        cfg: window layout.

    Trials too short for a window (fewer than T + K + 1 samples at 20 Hz) are skipped (logged).
    Memory: N x (T·13 + P·2 + K·6) x 4 bytes, 3.84 kB per default window (T = 60, P = 30, K = 20).
    """
    cfg = cfg or WindowConfig()
    if isinstance(source, Dataset):
        if reference_paths is None:
            everything = list(source.trials())  # read once: paths may need the other split too
            reference_paths = dataset_reference_paths(source, everything, cfg.path_spacing, True)
            trials: Iterable[Trial] = [
                tr for tr in everything if split is None or tr.meta["split"] == split
            ]
        else:
            trials = source.trials(split)
    else:
        if split is not None:
            raise InputError("split= applies to a Dataset source; filter the trials yourself")
        trials = list(source)
        if reference_paths is None:
            reference_paths = reference_paths_by_layout(trials, cfg.path_spacing)
    dt = 1.0 / cfg.rate_hz
    T, K, P = cfg.history, cfg.horizon, cfg.path_points
    # Pass 1: 20 Hz trials and window counts, so the outputs are allocated once (no concatenation
    # copy of a several-hundred-MB array).
    kept: list[tuple[Trial, np.ndarray, str]] = []
    short = []
    for trial in trials:
        layout = str(trial.meta.get("layout", "unknown"))
        if layout not in reference_paths:
            raise DataFileError(
                f"trial {trial.trial_id!r}: no reference path for layout {layout!r} (have "
                f"{sorted(reference_paths)})"
            )
        tr = downsample(trial, cfg.rate_hz)
        if tr.n_samples < cfg.min_samples:
            short.append(trial.trial_id)
            continue
        kept.append((tr, _window_indices(tr.n_samples, cfg), layout))
    if short:
        log.info(
            "build_windows: skipped %d trial(s) shorter than %d samples at %g Hz",
            len(short),
            cfg.min_samples,
            cfg.rate_hz,
        )
    n = sum(cur.shape[0] for _, cur, _ in kept)
    id_len = max([len(tr.trial_id) for tr, _, _ in kept], default=1)
    pair_len = max([len(str(tr.meta.get("pair", "unknown"))) for tr, _, _ in kept], default=1)
    out = WindowSet(
        state=np.empty((n, T, STATE_DIM), np.float32),
        path=np.empty((n, P, 2), np.float32),
        future=np.empty((n, K, 6), np.float32),
        trial_id=np.empty(n, f"<U{id_len}"),
        pair=np.empty(n, f"<U{pair_len}"),
        t_index=np.empty(n, np.int64),
        cfg=cfg,
    )
    # Pass 2: fill.
    i0 = 0
    for tr, cur, layout in kept:
        i1 = i0 + cur.shape[0]
        xi = object_twists(pose7_to_matrix(tr.pose7), dt)  # xi[j] = ξ_{j+1}
        hist = cur[:, None] + np.arange(-T + 1, 1)[None, :]  # pose indices t-T+1..t
        fut = cur[:, None] + np.arange(K)[None, :]  # xi indices of ξ_{t+1..t+K}
        out.state[i0:i1], out.path[i0:i1] = model_inputs_batch(
            tr.pose7[hist],
            xi[hist - 1],
            reference_paths[layout],
            cfg.path_points,
            cfg.path_spacing,
            cfg.path_behind,
        )
        out.future[i0:i1] = xi[fut]
        out.trial_id[i0:i1] = tr.trial_id
        out.pair[i0:i1] = str(tr.meta.get("pair", "unknown"))
        out.t_index[i0:i1] = cur
        i0 = i1
    return out
