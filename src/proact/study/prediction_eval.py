r"""The prediction benchmark's evaluation of one horizon (paper §V-A): the three twist sources
at every window of the test trials, scored against the twists the dyad produced
(`evaluate_horizon`; the definitions are `proact.study.prediction`'s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from proact.errors import InputError
from proact.rates import SOURCE_RATE_HZ

__all__ = ["SOURCES", "evaluate_horizon", "rollout_xy"]

SOURCES = ("learned", "constant_twist", "mpc")
#: Qualitative window: moving at least this fast (m/s) at the current step.
QUALITATIVE_MIN_SPEED = 0.2


# --------------------------------------------------------------------------- metrics


@dataclass
class _ErrorSums:
    """Running sums of |prediction − truth| over windows, per step and component."""

    horizon: int
    abs_sum: np.ndarray = field(init=False)  # (K, 6)
    n: int = 0

    def __post_init__(self) -> None:
        self.abs_sum = np.zeros((self.horizon, 6))

    def add(self, pred: np.ndarray, truth: np.ndarray) -> None:
        self.abs_sum += np.abs(pred - truth).sum(axis=0)
        self.n += pred.shape[0]

    def summary(self) -> dict[str, Any]:
        if self.n == 0:
            raise InputError("no test windows were evaluated")
        per_step = self.abs_sum / self.n  # (K, 6)
        comp = per_step.mean(axis=0)
        return {
            "mae_translation": float(comp[:3].mean()),
            "mae_rotation": float(comp[3:].mean()),
            "mae_per_component": comp.tolist(),
            "mae_first_step_translation": float(per_step[0, :3].mean()),
            "mae_first_step_rotation": float(per_step[0, 3:].mean()),
            "mae_per_step_translation": per_step[:, :3].mean(axis=1).tolist(),
            "mae_per_step_rotation": per_step[:, 3:].mean(axis=1).tolist(),
        }


def _qualitative_score(future: np.ndarray) -> np.ndarray:
    """Changes in speed and curvature within each window's ground-truth future (B,): range of
    the planar speed (m/s) plus range of the yaw rate (rad/s), unit-weighted."""
    speed = np.hypot(future[..., 0], future[..., 1])
    return np.ptp(speed, axis=1) + np.ptp(future[..., 5], axis=1)


def rollout_xy(T_start: np.ndarray, twists: np.ndarray, dt: float) -> np.ndarray:
    """Planar positions (K+1, 2) of :math:`T_{k+1} = T_k \\exp(\\Delta t\\, \\hat\\xi_k)` from
    ``T_start``."""
    from proact.geometry.lie import se3_exp

    steps = se3_exp(np.asarray(twists, dtype=float) * dt)
    T = np.asarray(T_start, dtype=float)
    out = [T[:2, 3].copy()]
    for S in steps:
        T = T @ S
        out.append(T[:2, 3].copy())
    return np.array(out)


# --------------------------------------------------------------------------- one horizon


class _FirstSteps:
    """A twist source read at a shorter horizon: the first `horizon` of its predicted steps."""

    def __init__(self, source: Any, horizon: int) -> None:
        self._source = source
        self.history = source.history
        self.horizon = int(horizon)

    def reset(self) -> None:
        self._source.reset()

    def predict_many(self, observations: Sequence[Any]) -> np.ndarray:
        return np.asarray(self._source.predict_many(observations))[:, : self.horizon]


def evaluate_horizon(
    test_trials: Sequence[Any],
    reference_paths: dict[str, np.ndarray],
    goals: dict[str, Any],
    horizon: int,
    learned: Any,
    eval_stride: int = 1,
    mpc_params: Any = None,
    progress: bool = True,
    qualitative: bool = False,
) -> dict[str, Any]:
    """Score the three sources at every window of ``test_trials`` (already at 20 Hz).

    ``learned`` is a `proact.planning.sources.Learned` (its history T sets the windows). A model
    that predicts more than ``horizon`` steps is scored on its first ``horizon`` steps (a 1 s
    model read 0.25 s ahead is a predictor of that horizon too; the result's
    ``learned_horizon`` says which it was).
    Returns the per-source summaries, the window count, MPC solver statistics and, with
    ``qualitative``, the window with the largest changes in speed and yaw rate of its
    ground-truth future (moving at the current step), with everything needed to draw it.
    """
    from tqdm.auto import tqdm

    from proact.planning.mpc import MPC
    from proact.planning.mpc_problem import MPCParams
    from proact.planning.sources import ConstantTwist, trial_inputs

    K, T = int(horizon), int(learned.history)
    learned_horizon = int(learned.horizon)
    if learned_horizon < K:
        raise ValueError(
            f"learned model predicts K = {learned_horizon} steps, fewer than the benchmark "
            f"horizon {K}"
        )
    if learned_horizon > K:
        learned = _FirstSteps(learned, K)
    base = mpc_params or MPCParams()
    mpc = MPC(MPCParams(**{**base.to_dict(), "horizon": K}))
    sources = {"learned": learned, "constant_twist": ConstantTwist(K), "mpc": mpc}
    sums = {name: _ErrorSums(K) for name in SOURCES}
    mpc_times, mpc_fallbacks, n_windows = [], 0, 0
    best: dict[str, Any] | None = None
    for trial in tqdm(
        test_trials, desc=f"evaluate K={K}", unit="trial", disable=not progress, leave=False
    ):
        layout = str(trial.meta["layout"])
        steps = np.arange(T, trial.n_samples - K, eval_stride)
        if steps.size == 0:
            continue
        pairs = list(trial_inputs(trial, steps, T, reference_paths[layout], goals.get(layout), K))
        obs = [o for o, _ in pairs]
        truth = np.stack([f for _, f in pairs])
        preds = {}
        for name, src in sources.items():
            src.reset()
            if name == "mpc":
                mpc_out = np.zeros((len(obs), K, 6))
                for i, o in enumerate(obs):
                    mpc_out[i] = src.predict(o)
                    mpc_times.append(src.last_info.total_time_s)
                    mpc_fallbacks += int(src.last_info.fallback)
                preds[name] = mpc_out
            else:
                preds[name] = src.predict_many(obs)
            sums[name].add(preds[name], truth)
        n_windows += len(obs)
        if qualitative:
            score = _qualitative_score(truth)
            moving = (
                np.hypot(*np.stack([o.twist_obj_body[:2] for o in obs]).T) >= QUALITATIVE_MIN_SPEED
            )
            score = np.where(moving, score, -np.inf)
            i = int(np.argmax(score))
            if np.isfinite(score[i]) and (best is None or score[i] > best["score"]):
                best = _qualitative_window(
                    trial,
                    steps[i],
                    obs[i],
                    truth[i],
                    {n: p[i] for n, p in preds.items()},
                    float(score[i]),
                )
    times = np.array(mpc_times) * 1e3
    out: dict[str, Any] = {
        "horizon": K,
        "horizon_s": K / SOURCE_RATE_HZ,
        "history": T,
        "learned_horizon": learned_horizon,
        "n_windows": n_windows,
        "n_trials": len(test_trials),
        "sources": {name: sums[name].summary() for name in SOURCES},
        "mpc_solver": {
            "fallbacks": mpc_fallbacks,
            "update_ms_p50": float(np.percentile(times, 50)) if times.size else None,
            "update_ms_p99": float(np.percentile(times, 99)) if times.size else None,
            "update_ms_max": float(times.max()) if times.size else None,
        },
    }
    if qualitative:
        out["qualitative"] = best
    return out


def _qualitative_window(
    trial: Any,
    t_index: int,
    obs: Any,
    truth: np.ndarray,
    preds: dict[str, np.ndarray],
    score: float,
) -> dict[str, Any]:
    """Everything the qualitative figure draws, as JSON-ready lists (world frame, SI)."""
    from proact.geometry.lie import pose7_to_matrix

    K = truth.shape[0]
    dt = obs.dt
    T_now = obs.T_world_obj
    future_T = pose7_to_matrix(trial.pose7[t_index : t_index + K + 1])
    return {
        "trial_id": trial.trial_id,
        "layout": str(trial.meta["layout"]),
        "t_index": int(t_index),
        "t": float(obs.t),
        "score": score,
        "dt": dt,
        "history_xy": obs.T_world_obj_hist[:, :2, 3].tolist(),
        "future_xy": future_T[:, :2, 3].tolist(),
        "rollout_xy": {name: rollout_xy(T_now, p, dt).tolist() for name, p in preds.items()},
        "history_twists": obs.twists_hist.tolist(),
        "future_twists": truth.tolist(),
        "predicted_twists": {name: np.asarray(p).tolist() for name, p in preds.items()},
    }
