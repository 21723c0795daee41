"""Figures of the prediction benchmark (paper §V-A, Figs. "model-perf-test" and
"model-qualitative").

- :func:`plot_mae_vs_horizon`: test-set MAE against the prediction horizon K, one panel for the
  translational and one for the rotational twist components, one line per source;
- :func:`plot_qualitative`: one test window -- top-down object path (history, ground-truth future
  and the three sources' rollouts integrated from their predicted twists) and the six twist
  components over time, with a vertical line between history and future.

Both draw from the benchmark's JSON summary (``prediction.json``), so a figure can be redrawn
without rerunning anything. matplotlib's object API (no pyplot state), files written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from proact.rates import SOURCE_RATE_HZ

__all__ = ["SOURCE_STYLE", "plot_mae_vs_horizon", "plot_qualitative"]

# source -> (label, colour, line style)
SOURCE_STYLE = {
    "learned": ("Learned (PROACT)", "tab:blue", "-"),
    "constant_twist": ("Constant Twist", "tab:orange", "--"),
    "mpc": ("MPC", "tab:red", "-."),
}
TRUTH_STYLE = ("ground truth", "black", "-")
COMPONENTS = ("v_x (m/s)", "v_y (m/s)", "v_z (m/s)", "ω_x (rad/s)", "ω_y (rad/s)", "ω_z (rad/s)")


def _save(fig: Any, path: str | Path) -> Path:
    from proact.io_atomic import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=150, bbox_inches="tight")
    return path


def plot_mae_vs_horizon(summary: dict[str, Any], path: str | Path) -> Path:
    """MAE vs horizon K: (a) translational components (m/s), (b) rotational components (rad/s)."""
    from matplotlib.figure import Figure

    horizons = [int(k) for k in summary["horizons"]]
    results = summary["results"]
    fig = Figure(figsize=(10, 3.8), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, comp, unit, title in (
        (axes[0], "translation", "m/s", "(a) translational twist components"),
        (axes[1], "rotation", "rad/s", "(b) rotational twist components"),
    ):
        for name, (label, colour, style) in SOURCE_STYLE.items():
            y = [results[str(k)]["sources"][name][f"mae_{comp}"] for k in horizons]
            ax.plot(horizons, y, style, color=colour, marker="o", label=label)
        ax.set_xlabel("prediction horizon K (steps at 20 Hz)")
        ax.set_ylabel(f"test MAE ({unit})")
        ax.set_title(title)
        ax.set_xticks(horizons)
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        secondary = ax.secondary_xaxis(
            "top", functions=(lambda k: k / SOURCE_RATE_HZ, lambda s: s * SOURCE_RATE_HZ)
        )
        secondary.set_xlabel("horizon (s)")
    axes[0].legend()
    ds = summary.get("dataset", {})
    fig.suptitle(f"Test-set prediction error ({ds.get('n_test_trials', '?')} test trials)")
    return _save(fig, path)


def plot_qualitative(
    window: dict[str, Any] | None,
    path: str | Path,
    workspace: Any = None,
    reference_path: np.ndarray | None = None,
) -> Path:
    """One test window: top-down paths and the six twist components over time.

    ``window`` is the benchmark's ``qualitative`` entry; ``workspace`` (walls) and
    ``reference_path`` (M, 2) add context to the top-down panel.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(14, 6.5), layout="constrained")
    if not window or not window.get("trial_id"):
        ax = fig.subplots()
        ax.text(0.5, 0.5, "no test window with motion to show", ha="center", va="center")
        ax.set_axis_off()
        return _save(fig, path)
    grid = fig.add_gridspec(3, 3, width_ratios=(1.4, 1, 1))
    top = fig.add_subplot(grid[:, 0])
    hist = np.asarray(window["history_xy"])
    fut = np.asarray(window["future_xy"])
    pts = [hist, fut] + [np.asarray(v) for v in window["rollout_xy"].values()]
    lo = np.min([p.min(axis=0) for p in pts], axis=0)
    hi = np.max([p.max(axis=0) for p in pts], axis=0)
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0 + 0.4, 1.0)  # a square view
    lo, hi = centre - half, centre + half
    if workspace is not None:
        for seg in np.asarray(workspace.walls):
            top.plot(seg[:, 0], seg[:, 1], color="0.3", lw=2)
    if reference_path is not None:
        ref = np.asarray(reference_path)
        top.plot(ref[:, 0], ref[:, 1], ":", color="0.6", lw=1.2, label="reference path")
    top.plot(hist[:, 0], hist[:, 1], color="0.45", lw=2.5, label="history")
    top.plot(
        fut[:, 0], fut[:, 1], color=TRUTH_STYLE[1], lw=3, label="future (ground truth)", zorder=2
    )
    for name, xy in window["rollout_xy"].items():
        label, colour, style = SOURCE_STYLE[name]
        xy = np.asarray(xy)
        top.plot(xy[:, 0], xy[:, 1], style, color=colour, lw=1.6, label=label, zorder=3)
    top.plot(*hist[-1], "o", color="black", ms=6)
    top.set_xlim(lo[0], hi[0])
    top.set_ylim(lo[1], hi[1])
    top.set_aspect("equal", adjustable="box")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title(f"{window['trial_id']}, t = {window['t']:.2f} s (top-down)")
    top.legend(loc="best", fontsize=8)
    top.grid(alpha=0.3)

    dt = float(window["dt"])
    h = np.asarray(window["history_twists"])
    f = np.asarray(window["future_twists"])
    t_hist = (np.arange(h.shape[0]) - h.shape[0] + 1) * dt
    t_fut = np.arange(1, f.shape[0] + 1) * dt
    for j in range(6):
        ax = fig.add_subplot(grid[j % 3, 1 + j // 3])
        ax.plot(
            np.concatenate([t_hist, t_fut]),
            np.concatenate([h[:, j], f[:, j]]),
            color=TRUTH_STYLE[1],
            lw=1.5,
            label=TRUTH_STYLE[0],
        )
        for name, pred in window["predicted_twists"].items():
            label, colour, style = SOURCE_STYLE[name]
            ax.plot(t_fut, np.asarray(pred)[:, j], style, color=colour, lw=1.5, label=label)
        ax.axvline(0.0, color="0.5", lw=1)
        ax.set_title(COMPONENTS[j], fontsize=10)
        ax.grid(alpha=0.3)
        if j % 3 == 2:
            ax.set_xlabel("time from the current step (s)")
        if j == 0:
            ax.legend(fontsize=7, loc="best")
    return _save(fig, path)
