"""The study's records: one row per trial log (`study_records`), where each trial failed in
words (`failure_line`) and the records as JSON.

**Failures are attributed** (`proact.sim.collisions`): a record names the first collision's body
(base, arm, the object's robot or person end, the person), wall, time and contact point and
whether the robot caused it (``robot_caused``); ``failure`` says it in words, `failure_line`
adds the trial (``"u01 robot_ahead MPC: collision of the base with wall 7 (…) at 12.3 s"``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from proact.errors import DataFileError
from proact.io_atomic import atomic_path
from proact.sim.collisions import collision_attribution, describe_collision

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "failure_detail",
    "failure_line",
    "failure_lines",
    "final_object_xy",
    "records_json",
    "study_records",
    "write_records",
]


def failure_detail(meta: Mapping[str, Any], final_xy: tuple[float, float] | None = None) -> str:
    """Where a trial failed, in words: its first collision (attributed, `describe_collision`) or
    grasp loss, else a timeout; "" for a success. With the object centre's last position
    `final_xy` (m, world), a timeout also says where the team stood (`_where_it_stood`): a team
    wedged at a corner and one stalled beside the goal read the same otherwise."""
    for e in meta.get("events", []):
        if e.get("kind") == "collision":
            return describe_collision(collision_attribution(e))
        if e.get("kind") == "grasp_loss":
            return f"grasp loss ({e.get('detail', '')}) at {float(e['t']):.1f} s"
    if meta.get("termination") == "timeout":
        where = _where_it_stood(meta, final_xy) if final_xy is not None else ""
        return f"timeout at {float(meta.get('duration_s') or 0.0):.1f} s{where}"
    return ""


def _where_it_stood(meta: Mapping[str, Any], xy: tuple[float, float]) -> str:
    """``" (object 0.36 m from the goal, 8.6 of 8.9 m along the route)"``, from the log's route
    (``reference_route``) and goal (``workspace.goal``); "" where the log lacks them or `xy` is not
    finite."""
    from proact.geometry.polyline import Polyline

    route = meta.get("reference_route")
    goal = (meta.get("workspace") or {}).get("goal") or {}
    x, y = float(xy[0]), float(xy[1])
    if not (route and "x" in goal and "y" in goal and math.isfinite(x + y)):
        return ""
    path = Polyline(np.asarray(route, dtype=float))
    _, _, s = path.closest_points(np.array([[x, y]]))
    d_goal = math.hypot(x - float(goal["x"]), y - float(goal["y"]))
    along = f"{float(s[0]):.1f} of {path.length:.1f} m along the route"
    return f" (object {d_goal:.2f} m from the goal, {along})"


def _collision_outcome(outcome: str, robot_caused: bool | None) -> str:
    """The progress bar's name of an outcome: a collision by the side that caused it."""
    if outcome != "collision" or robot_caused is None:
        return outcome
    return "robot_collision" if robot_caused else "person_collision"


def final_object_xy(log: Any) -> tuple[float, float] | None:
    """The object centre's last logged position (m), None for an empty log."""
    x, y = log.column("x"), log.column("y")
    return (float(x[-1]), float(y[-1])) if len(x) else None


def failure_line(row: Mapping[str, Any]) -> str:
    """``"<user> <configuration> <controller>: <failure>"`` of a record (or a `run_trial`
    result)."""
    detail = row.get("failure") or str(row.get("outcome", "failed"))
    return f"{row.get('user')} {row.get('configuration')} {row.get('controller')}: {detail}"


def failure_lines(records: pd.DataFrame) -> list[str]:
    """`failure_line` of every failed trial of `records`, in user, controller, configuration
    order."""
    failed = records[~records["success"].astype(bool)]
    keys = [
        c for c in ("user", "controller", "configuration", "order", "trial") if c in failed.columns
    ]
    return [failure_line(r) for r in failed.sort_values(keys).to_dict(orient="records")]


def study_records(paths: Iterable[str | Path]) -> pd.DataFrame:
    """The records of study logs: `proact.study.metrics.trial_record` (user, controller,
    configuration, trial, success, outcome, the metrics, the first collision's attribution:
    ``collision_body``, ``collision_wall``, ``collision_wall_name``, ``collision_t``,
    ``collision_x``/``_y``, ``robot_caused``, ``n_collisions``) plus the plan (user_index,
    repetition, order, seed), the trial's duration, where it failed in words (``failure``) and
    timings and the controller's event counts."""
    import pandas as pd

    from proact.sim.trial_log import read_trial_log
    from proact.study.metrics import metrics_from_log, trial_record

    rows = []
    for p in paths:
        lg = read_trial_log(p)
        row = trial_record(lg, metrics_from_log(lg))
        meta = lg.meta
        study = meta.get("study", {})
        info = meta.get("controller_info", {})
        timing = meta.get("timing", {})
        counts = info.get("event_counts", {})
        row.update(
            {
                "user_index": study.get("user_index"),
                "repetition": study.get("repetition"),
                "order": study.get("order"),
                "seed": meta.get("seed"),
                "duration_s": meta.get("duration_s"),
                "start_shift_m": meta.get("start_shift_m"),
                "failure": failure_detail(meta, final_object_xy(lg)),
                "wall_s": timing.get("wall_s"),
                "real_time_factor": timing.get("real_time_factor"),
                "source_mean_ms": 1e3
                * float(info.get("timing", {}).get("source_mean_s", math.nan)),
                "stale_predictions": counts.get("stale_prediction", 0),
                "non_finite_predictions": counts.get("non_finite_prediction", 0),
                "source_errors": counts.get("source_error", 0),
                "safety_stops": counts.get("safety_stop", 0),
                "path": str(p),
            }
        )
        rows.append(row)
    if not rows:
        raise DataFileError("study_records: no trial logs")
    return pd.DataFrame(rows)


def write_records(out: Path, records: pd.DataFrame) -> None:
    with atomic_path(out / "records.parquet") as tmp:
        records.to_parquet(tmp, index=False)
    with atomic_path(out / "records.csv") as tmp:
        records.to_csv(tmp, index=False)


def records_json(records: pd.DataFrame) -> list[dict[str, Any]]:
    """Records as JSON-ready dicts (NaN → None)."""
    out = []
    for row in records.to_dict(orient="records"):
        out.append(
            {
                k: (
                    None
                    if isinstance(v, float) and not math.isfinite(v)
                    else (v.item() if isinstance(v, np.generic) else v)
                )
                for k, v in row.items()
            }
        )
    return out
