"""Figures of the closed-loop pilot study (paper §V-B): box plots, trajectory overlays, snapshots.

- :func:`plot_boxplots`: per-trial distributions of Table I's metrics, one panel per metric, the
  controllers side by side with one box per starting configuration; boxes span the quartiles, the
  centre line is the median and the whiskers the 5th–95th percentiles (the caption of the paper's
  box-plot figure); successful trials only, as Table I. A last panel shows the success rates.
- :func:`plot_trajectories`: one panel per controller, the object-centre paths of all its logged
  trials over the workspace walls and the reference path, coloured by configuration; a failure is
  marked where it happened (the first collision / grasp-loss event, else the log's end); a
  collision's marker is labelled with the body that hit the wall (records' ``collision_body``).
- :func:`plot_snapshots`: the paper's qualitative figure ("comparing Compliance-only, MPC, and
  PROACT across matching timestamps during trials"): rows are controllers, columns log times;
  each cell a top-down view of the walls, the object, the robot base footprint with the line to
  the cup, and the person at that time. :func:`choose_snapshot_trials` picks one user and starting
  configuration where every controller has a logged trial, :func:`snapshot_times` the columns.

The trial views are `proact.sim.show.ShowData` (`load_views`), drawn with that module's helpers
(walls, start/goal and reference path; object rectangles; base footprints). matplotlib's object
API on the Agg canvas, no pyplot state; files written atomically.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from proact.errors import DataFileError
from proact.io_atomic import atomic_path
from proact.sim.show import (
    EVENT_STYLE,
    ShowData,
    draw_layout,
    footprint_corners,
    load_show_data,
    pose7_yaw,
    rectangle_corners,
)
from proact.study.metrics import METRIC_NAMES, SUCCESS_OUTCOME
from proact.study.table import CONTROLLERS, METRIC_COLUMNS

__all__ = [
    "BOX_WHISKERS_PERCENTILES",
    "CONFIGURATION_LABELS",
    "SnapshotChoice",
    "choose_snapshot_trials",
    "configuration_colours",
    "failure_point",
    "load_views",
    "plot_boxplots",
    "plot_snapshots",
    "plot_trajectories",
    "sample_at",
    "snapshot_times",
    "trial_outcomes",
]

#: Whiskers at the 5th and 95th percentiles, as the paper's box-plot caption.
BOX_WHISKERS_PERCENTILES = (5.0, 95.0)
CONFIGURATION_LABELS = {"robot_ahead": "robot ahead", "robot_behind": "robot behind"}
_CONFIG_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")
# markers of a failed trial's end by outcome (collision and grasp loss as `proact.sim.show`)
FAILURE_STYLE = {
    "collision": EVENT_STYLE["collision"],
    "grasp_loss": EVENT_STYLE["grasp_loss"],
    "timeout": ("s", "0.35"),
}
_OTHER_FAILURE = ("o", "0.2")
#: Labels of a collision marker: the body that hit the wall (`proact.sim.collisions.BODIES`).
BODY_SHORT = {
    "base": "base",
    "arm": "arm",
    "object_robot_end": "obj: robot end",
    "object_person_end": "obj: person end",
    "person": "person",
}
_SNAPSHOT_STEP_S = 0.5  # the last snapshot time is rounded down to this
DPI = 110


def _save(fig: Any, path: str | Path) -> Path:
    """PNG on the Agg canvas, atomically. No ``bbox_inches="tight"``: it draws the figure twice,
    and the layouts here already fit."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = Path(path)
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def plot_route_time(means: pd.DataFrame, path: str | Path) -> Path:
    """Where the time goes (`proact.study.route_time.route_time_means`): one stacked bar per
    configuration and controller, seconds per route section (straights light, turns dark), and
    beside it the seconds with the robot's base at a wall."""
    from matplotlib.figure import Figure

    sections = [c for c in means.columns[3:] if c != "base at a wall"]
    labels = [f"{r.configuration}, {r.controller}" for r in means.itertuples(index=False)]
    n = len(means)
    fig = Figure(figsize=(10.0, 1.2 + 0.45 * n))
    ax, ax_wall = fig.subplots(1, 2, gridspec_kw={"width_ratios": [4, 1]}, sharey=True)
    y = np.arange(n)[::-1]
    left = np.zeros(n)
    for name in sections:
        width = np.nan_to_num(means[name].to_numpy(dtype=float))
        turn = name.startswith("turn")
        ax.barh(y, width, left=left, height=0.6, color="0.35" if turn else "0.8", edgecolor="white")
        for yi, x0, w in zip(y, left, width, strict=True):
            if w >= 1.2:
                ax.text(
                    x0 + w / 2,
                    yi,
                    name.replace("straight ", "s").replace("turn ", "t"),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if turn else "0.2",
                )
        left += width
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("time per route section (s; s = straight, t = turn)")
    ax.grid(axis="x", alpha=0.3)
    wall = np.nan_to_num(means["base at a wall"].to_numpy(dtype=float))
    ax_wall.barh(y, wall, height=0.6, color="tab:red", alpha=0.7)
    ax_wall.set_xlabel("robot's base at a wall (s)")
    ax_wall.grid(axis="x", alpha=0.3)
    fig.suptitle("Where the time goes (successful trials, means)", fontsize=10)
    fig.subplots_adjust(left=0.24, right=0.98, bottom=0.75 / (1.2 + 0.45 * n), top=0.88)
    return _save(fig, path)


def configuration_colours(configurations: Sequence[str]) -> dict[str, str]:
    """A colour per starting configuration: robot_ahead blue, robot_behind orange, others after."""
    known = [c for c in CONFIGURATION_LABELS if c in configurations]
    order = known + sorted(set(configurations) - set(known))
    return {c: _CONFIG_COLOURS[i % len(_CONFIG_COLOURS)] for i, c in enumerate(order)}


def _configurations(records: pd.DataFrame) -> list[str]:
    return list(configuration_colours(sorted(set(records["configuration"]))))


def _controllers_present(records: pd.DataFrame, controllers: Sequence[str]) -> list[str]:
    present = set(records["controller"])
    return [c for c in controllers if c in present]


def _label(configuration: str) -> str:
    return CONFIGURATION_LABELS.get(configuration, configuration)


# --------------------------------------------------------------------------------- box plots


def plot_boxplots(
    records: pd.DataFrame, path: str | Path, *, controllers: Sequence[str] = CONTROLLERS
) -> Path:
    """Box plots of the per-trial metrics of successful trials (see the module docstring).

    ``records``: the study's records (`proact.study.table.validate_records` checks them);
    panels with no successful trial say so.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from proact.study.table import validate_records

    df = validate_records(records, controllers)
    ctrls = _controllers_present(df, controllers)
    configs = _configurations(df)
    colours = configuration_colours(configs)
    ok = df[df["success"]]
    width = 0.8 / len(configs)
    offsets = {c: (i - (len(configs) - 1) / 2) * width for i, c in enumerate(configs)}
    fig = Figure(figsize=(16, 7.5))
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.06, top=0.9, wspace=0.3, hspace=0.3)
    axes = fig.subplots(2, 4).ravel()
    for ax, name in zip(axes, METRIC_NAMES, strict=False):
        col = METRIC_COLUMNS[name]
        drawn = False
        for i, ctrl in enumerate(ctrls):
            for cfg in configs:
                values = ok.loc[
                    (ok["controller"] == ctrl) & (ok["configuration"] == cfg), name
                ].to_numpy(float)
                values = values[np.isfinite(values)]
                if values.size == 0:
                    continue
                ax.boxplot(
                    values,
                    positions=[i + offsets[cfg]],
                    widths=width * 0.85,
                    whis=BOX_WHISKERS_PERCENTILES,
                    patch_artist=True,
                    manage_ticks=False,
                    boxprops={"facecolor": colours[cfg], "alpha": 0.55, "edgecolor": "0.2"},
                    medianprops={"color": "black", "lw": 1.5},
                    flierprops={
                        "marker": "o",
                        "ms": 3,
                        "mfc": colours[cfg],
                        "mec": "none",
                        "alpha": 0.8,
                    },
                )
                drawn = True
        ax.set_xticks(range(len(ctrls)), ctrls)
        ax.set_xlim(-0.6, len(ctrls) - 0.4)
        ax.set_title(col.header, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        if not drawn:
            ax.text(
                0.5,
                0.5,
                "no successful trials",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
    ax = axes[len(METRIC_NAMES)]
    for i, ctrl in enumerate(ctrls):
        for cfg in configs:
            trials = df[(df["controller"] == ctrl) & (df["configuration"] == cfg)]
            if trials.empty:
                continue
            k, n = int(trials["success"].sum()), len(trials)
            ax.bar(
                i + offsets[cfg],
                k / n,
                width=width * 0.85,
                color=colours[cfg],
                alpha=0.55,
                edgecolor="0.2",
            )
            ax.text(
                i + offsets[cfg], k / n + 0.02, f"{k}/{n}", ha="center", va="bottom", fontsize=7
            )
    ax.set_xticks(range(len(ctrls)), ctrls)
    ax.set_xlim(-0.6, len(ctrls) - 0.4)
    ax.set_ylim(0.0, 1.15)
    ax.set_title("Success rate ↑", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    legend_ax = axes[len(METRIC_NAMES) + 1]
    legend_ax.set_axis_off()
    legend_ax.legend(
        handles=[
            Patch(facecolor=colours[c], alpha=0.55, edgecolor="0.2", label=_label(c))
            for c in configs
        ],
        loc="center",
        title="starting configuration",
        frameon=False,
    )
    legend_ax.text(
        0.5,
        0.12,
        "boxes: quartiles, line: median,\nwhiskers: 5th–95th percentile;\nsuccessful trials only",
        transform=legend_ax.transAxes,
        ha="center",
        va="center",
        fontsize=8,
        color="0.3",
    )
    fig.suptitle(
        f"Per-trial metrics ({len(ok)} successful of {len(df)} trials, {df['user'].nunique()} "
        "users)"
    )
    return _save(fig, path)


# --------------------------------------------------------------------------------- trial views


def load_views(log_paths: Mapping[str, str | Path]) -> dict[str, ShowData]:
    """The episode logs of `log_paths` (trial id -> Parquet path) read for drawing."""
    views = {}
    for trial, p in log_paths.items():
        data = load_show_data(p)
        if data.kind != "episode":
            raise DataFileError(f"{p}: trial {trial!r} is not an episode log (no robot state)")
        views[str(trial)] = data
    return views


def sample_at(data: ShowData, t: float) -> int:
    """Index of the last logged sample at or before log time `t` (s); the last sample after the
    end, the first before the start."""
    return int(np.clip(np.searchsorted(data.t, t + 1e-9, side="right") - 1, 0, len(data.t) - 1))


def failure_point(data: ShowData) -> tuple[float, float]:
    """Object centre (m) where a failed trial failed: at its first collision or grasp-loss event,
    else (a timeout) at the end of the log."""
    event = next((e for e in data.events if e.get("kind") in ("collision", "grasp_loss")), None)
    k = sample_at(data, float(event["t"])) if event is not None else len(data.t) - 1
    return float(data.pose7[k, 0]), float(data.pose7[k, 1])


def trial_outcomes(records: pd.DataFrame) -> dict[str, str]:
    """trial id -> outcome ("goal" for a success; the records' ``outcome`` else "failed")."""
    has = "outcome" in records.columns
    out = {}
    for row in records.itertuples(index=False):
        outcome = (
            SUCCESS_OUTCOME
            if row.success
            else (str(row.outcome) if has and isinstance(row.outcome, str) else "failed")
        )
        out[str(row.trial)] = outcome
    return out


def plot_trajectories(
    records: pd.DataFrame,
    views: Mapping[str, ShowData],
    path: str | Path,
    *,
    controllers: Sequence[str] = CONTROLLERS,
) -> Path:
    """Object-centre paths of all logged trials, one panel per controller with trials (see the
    module docstring). ``views``: trial id -> `ShowData` (`load_views`); trials without a view are
    counted in the panel's title."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from proact.study.table import validate_records

    df = validate_records(records, controllers)
    ctrls = _controllers_present(df, controllers)
    colours = configuration_colours(_configurations(df))
    outcomes = trial_outcomes(df)
    width = 5.0 * len(ctrls) + 0.4
    fig = Figure(figsize=(width, 5.8))
    fig.subplots_adjust(left=0.6 / width, right=1 - 0.1 / width, bottom=0.16, top=0.88, wspace=0.15)
    axes = np.atleast_1d(fig.subplots(1, len(ctrls)))
    failures_seen: set[str] = set()
    for ax, ctrl in zip(axes, ctrls, strict=True):
        trials = df[df["controller"] == ctrl].sort_values(["configuration", "user", "trial"])
        logged = [str(t) for t in trials["trial"] if str(t) in views]
        if logged:
            draw_layout(ax, views[logged[0]])
        else:
            ax.text(
                0.5,
                0.5,
                "no trial logs",
                transform=ax.transAxes,
                ha="center",
                va="center",
                color="0.4",
            )
        for row in trials.itertuples(index=False):
            data = views.get(str(row.trial))
            if data is None:
                continue
            ax.plot(
                data.pose7[:, 0],
                data.pose7[:, 1],
                color=colours[row.configuration],
                lw=0.9,
                alpha=0.6,
                zorder=3,
            )
            if not row.success:
                outcome = outcomes[str(row.trial)]
                marker, colour = FAILURE_STYLE.get(outcome, _OTHER_FAILURE)
                point = failure_point(data)
                ax.plot(
                    *point, marker=marker, ms=10, color=colour, mec="black", ls="none", zorder=6
                )
                body = getattr(row, "collision_body", None)
                if outcome == "collision" and isinstance(body, str):
                    ax.annotate(
                        BODY_SHORT.get(body, body),
                        point,
                        xytext=(6, 6),
                        textcoords="offset points",
                        fontsize=7,
                        zorder=7,
                    )
                failures_seen.add(outcome)
        n_ok = int(trials["success"].sum())
        missing = len(trials) - len(logged)
        ax.set_title(
            f"{ctrl}: {n_ok}/{len(trials)} at the goal"
            + (f" ({missing} without log)" if missing else ""),
            fontsize=10,
        )
    handles = [Line2D([], [], color="0.4", ls="--", lw=1.0, label="reference path")]
    handles += [Line2D([], [], color=c, lw=1.5, label=_label(cfg)) for cfg, c in colours.items()]
    for outcome in sorted(failures_seen):
        marker, colour = FAILURE_STYLE.get(outcome, _OTHER_FAILURE)
        handles.append(
            Line2D(
                [],
                [],
                marker=marker,
                ms=9,
                color=colour,
                mec="black",
                ls="none",
                label=f"failure: {outcome}",
            )
        )
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9, frameon=False)
    fig.suptitle(f"Object-centre paths ({sum(str(t) in views for t in df['trial'])} logged trials)")
    return _save(fig, path)


# --------------------------------------------------------------------------------- snapshots


@dataclass(frozen=True)
class SnapshotChoice:
    """The trials of the snapshot figure: one user and starting configuration, one trial per
    controller (``trials``: controller -> trial id, in the controllers' order); ``missing``:
    controllers without a logged trial for that user and configuration."""

    user: str
    configuration: str
    trials: dict[str, str]
    missing: tuple[str, ...]


def choose_snapshot_trials(
    records: pd.DataFrame, logged: Sequence[str], *, controllers: Sequence[str] = CONTROLLERS
) -> SnapshotChoice | None:
    """Pick the user and configuration for the snapshot figure, and a trial per controller.

    The (user, configuration) with the most controllers that have a *successful* logged trial,
    then the most with any logged trial (ties: the first in sorted order). Per controller its
    successful trial of median completion time (the lower median), else its first logged trial.
    None if no trial is logged.
    """
    from proact.study.table import validate_records

    df = validate_records(records, controllers)
    logged_set = {str(t) for t in logged}
    df = df[df["trial"].astype(str).isin(logged_set)]
    if df.empty:
        return None
    best: tuple[tuple[int, int], str, str] | None = None
    for (user, cfg), group in df.groupby(["user", "configuration"], sort=True):
        score = (group.loc[group["success"], "controller"].nunique(), group["controller"].nunique())
        if best is None or score > best[0]:
            best = (score, str(user), str(cfg))
    assert best is not None
    _, user, cfg = best
    group = df[(df["user"] == user) & (df["configuration"] == cfg)]
    trials: dict[str, str] = {}
    for ctrl in controllers:
        rows = group[group["controller"] == ctrl]
        if rows.empty:
            continue
        ok = rows[rows["success"]].sort_values(["time_s", "trial"], kind="stable")
        trials[ctrl] = (
            str(ok["trial"].iloc[(len(ok) - 1) // 2])
            if len(ok)
            else str(rows.sort_values("trial")["trial"].iloc[0])
        )
    missing = tuple(c for c in controllers if c not in trials)
    return SnapshotChoice(user=user, configuration=cfg, trials=trials, missing=missing)


def snapshot_times(
    durations: Sequence[float], n: int = 5, succeeded: Sequence[bool] | None = None
) -> list[float]:
    """`n` evenly spaced log times from 0 to T (s): T is the shortest duration of the trials that
    succeeded (all trials if none did, then the longest), rounded down to 0.5 s, so the last
    column shows the fastest team at the goal and the others still on the way. With T = 14 s:
    0, 3.5, 7, 10.5, 14 s."""
    d = np.asarray(durations, dtype=float)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError(
            "durations: expected a non-empty sequence of finite durations >= 0 s, got "
            f"{list(durations)!r}"
        )
    if n < 1:
        raise ValueError(f"n: need at least one snapshot, got {n!r}")
    ok = np.asarray(succeeded, dtype=bool) if succeeded is not None else np.ones(d.size, dtype=bool)
    if ok.shape != d.shape:
        raise ValueError(f"succeeded: expected {d.size} flags, got {ok.size}")
    t_end = float(d[ok].min()) if ok.any() else float(d.max())
    if t_end >= _SNAPSHOT_STEP_S:
        t_end = math.floor(t_end / _SNAPSHOT_STEP_S + 1e-9) * _SNAPSHOT_STEP_S
    return [round(float(t), 3) for t in np.linspace(0.0, t_end, n)] if n > 1 else [0.0]


def _draw_state(ax: Any, data: ShowData, k: int) -> None:
    """The object (rectangle and its path so far), the robot base footprint with the line to the
    cup, and the person at sample k."""
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as MplPolygon

    pose = data.pose7
    ax.plot(pose[: k + 1, 0], pose[: k + 1, 1], color="tab:blue", lw=1.2, alpha=0.8, zorder=3)
    if data.object_size is not None:
        ax.add_patch(
            MplPolygon(
                rectangle_corners(
                    pose[k, 0], pose[k, 1], float(pose7_yaw(pose[k : k + 1])[0]), data.object_size
                ),
                closed=True,
                facecolor=(0.2, 0.45, 0.8, 0.55),
                edgecolor="tab:blue",
                lw=1.0,
                zorder=4,
            )
        )
    else:
        ax.plot(pose[k, 0], pose[k, 1], "s", color="tab:blue", zorder=4)
    if data.robot_base is not None:
        base = data.robot_base[k]
        if data.robot_footprint is not None:
            ax.add_patch(
                MplPolygon(
                    footprint_corners(base, data.robot_footprint),
                    closed=True,
                    facecolor=(1.0, 0.6, 0.1, 0.45),
                    edgecolor="tab:orange",
                    lw=1.0,
                    zorder=4,
                )
            )
        else:
            ax.plot(base[0], base[1], "o", color="tab:orange", zorder=4)
        if data.ee_xy is not None:
            ax.plot(
                [base[0], data.ee_xy[k, 0]],
                [base[1], data.ee_xy[k, 1]],
                color="tab:orange",
                lw=2.0,
                zorder=4,
            )
    for _, xy, radius in data.persons:
        ax.add_patch(
            Circle(
                xy[k],
                radius,
                facecolor=(0.6, 0.4, 0.2, 0.45),
                edgecolor="tab:brown",
                lw=1.0,
                zorder=4,
            )
        )


def plot_snapshots(
    views: Mapping[str, ShowData],
    times: Sequence[float],
    path: str | Path,
    *,
    outcomes: Mapping[str, str] | None = None,
    title: str = "",
) -> Path:
    """The snapshot strip: one row per entry of `views` (row label -> the trial's `ShowData`, in
    the order given, e.g. controller -> view), one column per log time in `times` (s). A trial
    that ended before a column's time is shown at its last sample, marked "ended"; ``outcomes``
    (row label -> outcome) adds the outcome to the row label."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if not views:
        raise ValueError("plot_snapshots: no trials to show")
    times = [float(t) for t in times]
    if not times or not all(np.isfinite(times)):
        raise ValueError(
            f"times: expected a non-empty sequence of finite log times (s), got {times!r}"
        )
    rows = list(views.items())
    # a fixed grid without ticks (a layout engine measuring 15 axes' tick labels costs seconds)
    cell, left, bottom, top = 3.0, 1.1, 0.5, 0.6 if title else 0.35
    width, height = cell * len(times) + left + 0.15, cell * len(rows) + bottom + top
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=left / width,
        right=1 - 0.15 / width,
        bottom=bottom / height,
        top=1 - top / height,
        wspace=0.04,
        hspace=0.04,
    )
    axes = np.asarray(fig.subplots(len(rows), len(times), squeeze=False))
    for i, (label, data) in enumerate(rows):
        t_end = float(data.t[-1])
        for j, t in enumerate(times):
            ax = axes[i, j]
            draw_layout(ax, data)
            k = sample_at(data, t)
            _draw_state(ax, data, k)
            if t > t_end + 1e-9:
                ax.text(
                    0.03,
                    0.03,
                    f"ended at {t_end:.1f} s",
                    transform=ax.transAxes,
                    fontsize=8,
                    color="0.25",
                    bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
                    zorder=7,
                )
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_xlabel("")
            ax.set_ylabel("")
            if i == 0:
                ax.set_title(f"t = {t:g} s", fontsize=11)
            if j == 0:
                outcome = (outcomes or {}).get(label)
                ax.set_ylabel(
                    f"{label}\n{data.trial_id}" + (f"\n({outcome})" if outcome else ""), fontsize=9
                )
    handles = [
        Patch(facecolor=(0.2, 0.45, 0.8, 0.55), edgecolor="tab:blue", label="object"),
        Patch(facecolor=(1.0, 0.6, 0.1, 0.45), edgecolor="tab:orange", label="robot base and arm"),
        Patch(facecolor=(0.6, 0.4, 0.2, 0.45), edgecolor="tab:brown", label="person"),
        Line2D([], [], color="0.4", ls="--", lw=1.0, label="reference path"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9, frameon=False)
    if title:
        fig.suptitle(title)
    return _save(fig, path)
