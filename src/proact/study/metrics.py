r"""The pilot study's objective metrics (paper §V-B "Metrics"), per trial, from logged signals.

Pure functions of arrays; `metrics_from_log` reads them out of a `proact.sim.trial_log.TrialLog`.
Definitions (``docs/metrics.md`` has the derivations and the choices the paper leaves open):

- **Success**: the object reached the goal without collision or grasp loss (``outcome ==
  "goal"``; a log whose episode ran on after a logged collision counts as a collision).
- **Windows**: samples are binned into non-overlapping windows of ``window_s`` (50 ms) anchored
  at the first sample, bin :math:`k = \lfloor (t - t_0)/\Delta \rfloor`. Per window the object's
  translational velocity *in the world*, :math:`v_w = R_{world,obj}\,v_{obj}` (the body-frame
  linear velocity rotated by the pose), and the sample time are averaged:
  :math:`\bar v_k`, :math:`\bar t_k`. The world frame matters: a derivative of the body-frame
  vector would miss the centripetal acceleration of a turning object.
- **First motion** :math:`t_m`: the first sample time of the first window whose mean speed
  :math:`\lVert\bar v_k\rVert` exceeds ``motion_threshold`` (0.02 m/s).
- **End** :math:`t_e`: the goal time for a success, the last sample otherwise (failed trials are
  measured up to their end and left out of the study table).
- **Time** :math:`t_e - t_m` (s).
- **Average speed**: mean of :math:`\lVert\bar v_k\rVert` over the windows :math:`k \ge k_m`
  (m/s).
- **Average acceleration**: mean over consecutive windows :math:`k > k_m` of
  :math:`\lVert\bar v_k - \bar v_{k-1}\rVert / (\bar t_k - \bar t_{k-1})` (m/s²); with a regular
  log the denominator is exactly :math:`\Delta`, and :math:`\bar v` of a linear velocity is its
  value at :math:`\bar t`, so a constant acceleration is recovered exactly.
- **Average force / torque**: sample means of :math:`\lVert f\rVert`, :math:`\lVert\tau\rVert` of
  the measured ``ee`` wrench over :math:`t_m \le t \le t_e` (N, N·m).
- **Interaction work** :math:`\int_{t_m}^{t_e} \lvert w^{ee}_t \cdot \xi^{ee}_t\rvert\,dt`:
  the ``ee`` wrench and the ``ee`` body twist (both in ``ee`` coordinates, so the dot product is
  the power), trapezoid rule on the log's sample times (J).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from proact.errors import DataFileError, InputError
from proact.sim.collisions import collision_record

if TYPE_CHECKING:
    import pandas as pd

    from proact.sim.trial_log import TrialLog

__all__ = [
    "DEFAULT_MOTION_THRESHOLD",
    "DEFAULT_WINDOW_S",
    "FAILURE_OUTCOMES",
    "METRIC_NAMES",
    "OUTCOMES",
    "SUCCESS_OUTCOME",
    "TrialMetrics",
    "compute_metrics",
    "log_outcome",
    "metrics_from_log",
    "records_from_logs",
    "trial_record",
    "window_means",
]

#: The paper's averaging window for speed and acceleration (§V-B): 50 ms.
DEFAULT_WINDOW_S = 0.05
#: Window-mean speed (m/s) above which the object counts as moving. Well above the window-mean
#: noise of 120 Hz mocap (~0.2 mm per pose: ~0.006 m/s over 50 ms) and below the episode's goal
#: speed (0.05 m/s), so a trial's start is resolved to one 50 ms window.
DEFAULT_MOTION_THRESHOLD = 0.02

SUCCESS_OUTCOME = "goal"
FAILURE_OUTCOMES = ("collision", "grasp_loss", "timeout")
OUTCOMES = (SUCCESS_OUTCOME, *FAILURE_OUTCOMES)

#: The continuous metrics in Table I's order (the `TrialMetrics` field names).
METRIC_NAMES = ("time_s", "avg_speed", "avg_accel", "avg_force", "avg_torque", "interaction_work")

# A sample this close (relative to the window) to a window edge belongs to the later window:
# t = k·Δ computed in floating point lands on either side of the edge.
_EDGE_TOL = 1e-9


@dataclass(frozen=True)
class TrialMetrics:
    """One trial's metrics (SI units). ``t_first_motion`` and ``t_end`` (s, log time) bound the
    measured interval; a trial in which the object never moved has NaN continuous metrics."""

    success: bool
    outcome: str
    time_s: float
    avg_speed: float
    avg_accel: float
    avg_force: float
    avg_torque: float
    interaction_work: float
    t_first_motion: float
    t_end: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _array(name: str, x: ArrayLike, shape: tuple[int | None, ...]) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s for i, s in enumerate(shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(
            f"{name}: non-finite value at index {tuple(np.argwhere(~np.isfinite(a))[0])}"
        )
    return a


def window_means(
    t: ArrayLike, values: ArrayLike, window_s: float = DEFAULT_WINDOW_S
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    r"""Means over non-overlapping windows of ``window_s`` anchored at ``t[0]``.

    Args:
        t: (N,) strictly increasing sample times (s).
        values: (N, k) samples.
        window_s: window length :math:`\Delta` (s); sample i is in window
            :math:`\lfloor (t_i - t_0)/\Delta \rfloor`. Windows without samples are skipped.

    Returns:
        ``(t_start, t_mean, mean)``: per non-empty window the first sample time (W,), the mean
        sample time (W,) and the mean of ``values`` (W, k).
    """
    if not window_s > 0 or not math.isfinite(window_s):
        raise InputError(f"window_s: must be a positive number of seconds, got {window_s!r}")
    t = _array("t", t, (None,))
    values = _array("values", values, (t.shape[0], None))
    if t.size == 0:
        raise ValueError("t: no samples")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(
            f"t: sample times must be strictly increasing, t[{i}]={t[i]!r}, t[{i + 1}]={t[i + 1]!r}"
        )
    bins = np.floor((t - t[0]) / window_s + _EDGE_TOL).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(bins) != 0])  # t is sorted, so bins are too
    counts = np.diff(np.r_[starts, t.size])
    t_mean = np.add.reduceat(t, starts) / counts
    mean = np.add.reduceat(values, starts, axis=0) / counts[:, None]
    return t[starts], t_mean, mean


def compute_metrics(
    t: ArrayLike,
    pose7: ArrayLike,
    twist_obj_body: ArrayLike,
    wrench_ee: ArrayLike,
    twist_ee_body: ArrayLike,
    outcome: str,
    *,
    t_goal: float | None = None,
    window_s: float = DEFAULT_WINDOW_S,
    motion_threshold: float = DEFAULT_MOTION_THRESHOLD,
) -> TrialMetrics:
    r"""The paper's metrics of one trial (definitions in the module docstring).

    Args:
        t: (N,) sample times (s), strictly increasing, N >= 2.
        pose7: (N, 7) object pose in the world ``[x, y, z, qx, qy, qz, qw]``.
        twist_obj_body: (N, 6) object body twist (m/s, rad/s), ``obj`` coordinates.
        wrench_ee: (N, 6) measured wrench at the ``ee`` (N, N·m), ``ee`` coordinates.
        twist_ee_body: (N, 6) ``ee`` body twist (m/s, rad/s), ``ee`` coordinates.
        outcome: one of `OUTCOMES`; success iff ``"goal"``.
        t_goal: the time the goal was reached (s); samples after it are ignored. Default (and
            for failed trials, where it must be None): the last sample.
        window_s: the averaging window (s), 50 ms in the paper.
        motion_threshold: window-mean speed (m/s) that marks the first motion.
    """
    if outcome not in OUTCOMES:
        raise InputError(f"outcome: must be one of {', '.join(OUTCOMES)}, got {outcome!r}")
    if not isinstance(window_s, (int, float)) or not window_s > 0 or not math.isfinite(window_s):
        raise InputError(f"window_s: must be a positive number of seconds, got {window_s!r}")
    if (
        not isinstance(motion_threshold, (int, float))
        or not motion_threshold >= 0
        or not math.isfinite(motion_threshold)
    ):
        raise InputError(
            f"motion_threshold: must be a non-negative speed in m/s, got {motion_threshold!r}"
        )
    t = _array("t", t, (None,))
    n = t.shape[0]
    if n < 2:
        raise ValueError(f"t: a trial needs at least 2 samples, got {n}")
    pose7 = _array("pose7", pose7, (n, 7))
    twist_obj_body = _array("twist_obj_body", twist_obj_body, (n, 6))
    wrench_ee = _array("wrench_ee", wrench_ee, (n, 6))
    twist_ee_body = _array("twist_ee_body", twist_ee_body, (n, 6))
    success = outcome == SUCCESS_OUTCOME
    if t_goal is not None:
        if not success:
            raise ValueError(f"t_goal: given ({t_goal!r}) for a failed trial (outcome {outcome!r})")
        if not (t[0] <= t_goal <= t[-1] + _EDGE_TOL * window_s):
            raise ValueError(
                f"t_goal: {t_goal!r} s is outside the log's time span [{t[0]!r}, {t[-1]!r}] s"
            )
        keep = t <= t_goal + _EDGE_TOL * window_s
        t, pose7, twist_obj_body, wrench_ee, twist_ee_body = (
            a[keep] for a in (t, pose7, twist_obj_body, wrench_ee, twist_ee_body)
        )
    t_end = float(t_goal) if t_goal is not None else float(t[-1])

    norms = np.linalg.norm(pose7[:, 3:], axis=1)
    if np.any(norms < 1e-9):
        raise ValueError(
            f"pose7: quaternion of (near) zero norm at row {int(np.argmax(norms < 1e-9))}"
        )
    v_world = Rotation.from_quat(pose7[:, 3:]).apply(twist_obj_body[:, :3])  # normalises q
    t_start, t_mean, v_mean = window_means(t, v_world, window_s)
    speed = np.linalg.norm(v_mean, axis=1)
    moving = np.flatnonzero(speed > motion_threshold)
    if moving.size == 0:
        if success:
            raise ValueError(
                f"a successful trial whose object never moved faster than "
                f"motion_threshold={motion_threshold} m/s (max window speed {speed.max():.4g} m/s)"
            )
        nan = float("nan")
        return TrialMetrics(False, outcome, nan, nan, nan, nan, nan, nan, nan, t_end)
    k_m = int(moving[0])
    t_m = float(t_start[k_m])

    accel = np.linalg.norm(np.diff(v_mean[k_m:], axis=0), axis=1) / np.diff(t_mean[k_m:])
    inside = t >= t_m
    t_in = t[inside]
    force = np.linalg.norm(wrench_ee[inside, :3], axis=1)
    torque = np.linalg.norm(wrench_ee[inside, 3:], axis=1)
    power = np.abs(np.einsum("ij,ij->i", wrench_ee[inside], twist_ee_body[inside]))
    work = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t_in)))
    return TrialMetrics(
        success=success,
        outcome=outcome,
        time_s=t_end - t_m,
        avg_speed=float(np.mean(speed[k_m:])),
        avg_accel=float(np.mean(accel)) if accel.size else float("nan"),
        avg_force=float(np.mean(force)),
        avg_torque=float(np.mean(torque)),
        interaction_work=work,
        t_first_motion=t_m,
        t_end=t_end,
    )


def log_outcome(meta: Mapping[str, Any], where: str = "episode log") -> tuple[str, float | None]:
    """``(outcome, t_goal)`` of an episode log's metadata.

    The outcome is the termination, except that a trial that reached the goal after a logged
    ``collision`` or ``grasp_loss`` event (an episode run with ``terminate_on_collision=False``)
    is that failure: success means the goal *without* collision or grasp loss. ``t_goal`` is the
    goal event's time for a success, else None.
    """
    outcome = meta.get("termination") or meta.get("outcome")
    if outcome not in OUTCOMES:
        raise DataFileError(
            f"{where}: metadata 'termination' must be one of {', '.join(OUTCOMES)} "
            f"(a finished episode), got {outcome!r}"
        )
    events = meta.get("events", [])
    if not isinstance(events, list) or not all(
        isinstance(e, Mapping) and "kind" in e and "t" in e for e in events
    ):
        raise DataFileError(
            f"{where}: metadata 'events' must be a list of {{t, kind, detail}} objects"
        )
    if outcome != SUCCESS_OUTCOME:
        return str(outcome), None
    failure = next((e for e in events if e["kind"] in ("collision", "grasp_loss")), None)
    if failure is not None:
        return str(failure["kind"]), None
    goal = next((e for e in events if e["kind"] == SUCCESS_OUTCOME), None)
    t_goal = meta.get("completion_time_s", goal["t"] if goal is not None else None)
    if t_goal is None:
        raise DataFileError(
            f"{where}: terminated at the goal but has no 'completion_time_s' nor a goal event"
        )
    return SUCCESS_OUTCOME, float(t_goal)


def metrics_from_log(
    log: TrialLog,
    *,
    window_s: float = DEFAULT_WINDOW_S,
    motion_threshold: float = DEFAULT_MOTION_THRESHOLD,
    true_wrench: bool = False,
) -> TrialMetrics:
    """`compute_metrics` of an episode log: the measured (zeroed F/T) ``wrench_ee``, or with
    ``true_wrench`` the true grasp wrench (to separate sensor noise from interaction)."""
    where = f"episode log {log.trial_id!r}"
    outcome, t_goal = log_outcome(log.meta, where)
    try:
        return compute_metrics(
            log.t,
            log.pose7,
            log.group("twist_obj_body"),
            log.group("wrench_ee_true" if true_wrench else "wrench_ee"),
            log.group("twist_ee_body"),
            outcome,
            t_goal=t_goal,
            window_s=window_s,
            motion_threshold=motion_threshold,
        )
    except ValueError as exc:
        raise DataFileError(f"{where}: {exc}") from None


def trial_record(log: TrialLog, metrics: TrialMetrics) -> dict[str, Any]:
    """One row of the study's records (`proact.study.table`): user, controller, configuration,
    trial, the metrics and who hit which wall first (`proact.sim.collisions.collision_record`:
    ``collision_body``, ``collision_wall``, ``collision_t``, ``robot_caused``, …)."""
    m = log.meta
    person = m.get("person", {})
    user = person.get("person_id") if isinstance(person, Mapping) else None
    for key, value in (
        ("person.person_id", user),
        ("controller", m.get("controller")),
        ("configuration", m.get("configuration")),
    ):
        if not isinstance(value, str) or not value:
            raise DataFileError(
                f"episode log {log.trial_id!r}: metadata {key!r} must be a non-empty string, got "
                f"{value!r}"
            )
    return {
        "user": user,
        "controller": m["controller"],
        "configuration": m["configuration"],
        "trial": log.trial_id,
        **metrics.to_dict(),
        **collision_record(m.get("events", [])),
    }


def records_from_logs(logs: Iterable[TrialLog | str | Path], **metric_options: Any) -> pd.DataFrame:
    """The records DataFrame of episode logs (objects or Parquet paths), one row per trial;
    ``metric_options`` go to `metrics_from_log`."""
    import pandas as pd

    from proact.sim.trial_log import read_trial_log

    rows = []
    for item in logs:
        log = item if not isinstance(item, (str, Path)) else read_trial_log(item)
        rows.append(trial_record(log, metrics_from_log(log, **metric_options)))
    if not rows:
        raise InputError("records_from_logs: no logs given")
    return pd.DataFrame(rows)
