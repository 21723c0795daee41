"""The pilot study's run report (paper §V-B): ``RUN/report.md`` with its figures and trial logs.

`write_report` turns the records of a finished study (one row per trial, `proact.study.table`)
and its episode logs into a self-contained run directory::

    RUN/report.md              Table I overall and by configuration, relative changes, tests,
                               effect sizes (bootstrap 95 % CI), the power analysis (a powered
                               study), calibration against the paper's two baseline rows, failures
                               by attributed body, where the time goes along the route
                               (proact.study.route_time), start shifts, failed trials, settings,
                               package versions, seed, links
    RUN/effects.csv            effect sizes, PROACT vs each baseline, with bootstrap CIs
                               (proact.study.effects)
    RUN/figures/boxplots.png   per-trial metrics (whiskers 5th–95th percentile)
    RUN/figures/trajectories.png   object-centre paths per controller
    RUN/figures/snapshots.png  the three controllers at matching times (the paper's snapshot figure)
    RUN/figures/route_time.png seconds per route section and with the base at a wall
    RUN/trials/                the trial logs that were not inside RUN already (copied)

It degrades rather than fails where a study is incomplete: controllers without trials, a single
user (no SD, no tests), no successful trial at all, and missing logs (the figures that need them
are skipped or drawn from the logs there are; the report says which).

**Calibration.** The simulated persons are calibrated on Compliance-only and MPC, PROACT held
out (`proact.study.calibration`); the report compares this run's Compliance-only and MPC rows with
the paper's: success against its target, per metric the relative deviation
:math:`100\\,(\\mu_{sim} - \\mu_{paper})/\\mu_{paper}` against the 20 % target.

The analysis sections (tests, effect sizes, the power analysis, failures by attributed body, start
shifts) are `proact.study.report_sections`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import shutil
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from proact.errors import InputError
from proact.io_atomic import atomic_path, write_text
from proact.study.calibration import CALIBRATION_CONTROLLERS, calibration_display
from proact.study.first_motion import first_motion_section
from proact.study.report_sections import (
    attribution_section,
    effects_section,
    power_section,
    start_shift_section,
    tests_section,
)
from proact.study.route_time import route_time_means, route_time_section
from proact.study.table import (
    CONTROLLERS,
    METRIC_COLUMNS,
    PAPER_TABLE_I,
    SUCCESS_HEADER,
    markdown_table,
    study_report_markdown,
    validate_records,
)

__all__ = [
    "package_versions",
    "paper_table",
    "write_report",
]


# what the versions section lists: label -> distribution name
_VERSIONED = {
    "numpy": "numpy",
    "scipy": "scipy",
    "pandas": "pandas",
    "mujoco": "mujoco",
    "torch": "torch",
    "pinocchio": "pin",
    "qpsolvers": "qpsolvers",
    "daqp": "daqp",
    "casadi": "casadi",
    "matplotlib": "matplotlib",
    "pyarrow": "pyarrow",
}
FIGURES = {
    "boxplots": "figures/boxplots.png",
    "trajectories": "figures/trajectories.png",
    "snapshots": "figures/snapshots.png",
    "route_time": "figures/route_time.png",
}
COPIED_LOGS_DIR = "trials"
DEFAULT_TITLE = "PROACT closed-loop pilot study"


# --------------------------------------------------------------------------------- pieces


def package_versions() -> dict[str, str]:
    """Versions of proact, Python and the packages the study's results depend on ("not
    installed" where a distribution is missing). Read from the installed metadata, nothing is
    imported (torch alone takes seconds)."""
    from proact import __version__

    out = {"proact": __version__, "python": platform.python_version()}
    for label, dist in _VERSIONED.items():
        try:
            out[label] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[label] = "not installed"
    return out


def _fmt(value: float, decimals: int) -> str:
    return "n/a" if not np.isfinite(value) else f"{value:.{decimals}f}"


def paper_table() -> pd.DataFrame:
    """The paper's Table I as strings, in `proact.study.table.study_table`'s columns."""
    rows = []
    for ctrl, row in PAPER_TABLE_I.items():
        out = {"Algorithm": ctrl, SUCCESS_HEADER: f"{row['success'][0]}/{row['success'][1]}"}
        for name, col in METRIC_COLUMNS.items():
            mean, sd = row[name]
            out[col.header] = f"{mean:.{col.decimals}f} ({sd:.{col.decimals}f})"
        rows.append(out)
    return pd.DataFrame(rows)


def _json_default(obj: Any) -> Any:
    """JSON for the settings block: paths, numpy values, dataclasses, sets; else the repr."""
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj, key=str)
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    return repr(obj)


def _settings_json(settings: Mapping[str, Any]) -> str:
    return json.dumps(
        dict(settings), indent=2, default=_json_default, allow_nan=True, ensure_ascii=False
    )


def _rel(path: Path, run_dir: Path) -> str:
    return Path(os.path.relpath(path.resolve(), run_dir.resolve())).as_posix()


def _inside(path: Path, folder: Path) -> bool:
    return path.resolve().is_relative_to(folder.resolve())


def _collect_logs(
    run_dir: Path,
    records: pd.DataFrame,
    log_paths: Mapping[Any, str | os.PathLike[str] | None] | None,
) -> tuple[dict[str, Path], list[str]]:
    """Trial id -> log path inside ``run_dir`` (logs from outside are copied to RUN/trials/), and
    the trials without a log file."""
    trials = [str(t) for t in records["trial"]]
    if log_paths is None:
        return {}, trials
    if not isinstance(log_paths, Mapping):
        raise ValueError(
            f"log_paths: expected a mapping trial id -> path, got {type(log_paths).__name__}"
        )
    if len(set(trials)) != len(trials):
        dup = pd.Series(trials)[pd.Series(trials).duplicated()].iloc[0]
        raise InputError(
            f"records: column 'trial' must identify a trial to match log_paths; {dup!r} appears "
            "twice"
        )
    paths = {str(k): v for k, v in log_paths.items()}
    unknown = sorted(set(paths) - set(trials))
    if unknown:
        raise InputError(
            f"log_paths: trial id(s) {unknown[:5]} are not in the records' 'trial' column"
        )
    available: dict[str, Path] = {}
    targets: dict[Path, str] = {}
    for trial in trials:
        p = paths.get(trial)
        if p is None or not Path(p).is_file():
            continue
        p = Path(p)
        if not _inside(p, run_dir):  # the run directory holds every trial log
            dest = run_dir / COPIED_LOGS_DIR / p.name
            if dest in targets:
                raise InputError(
                    f"log_paths: trials {targets[dest]!r} and {trial!r} both have a log named "
                    f"{p.name!r}"
                )
            targets[dest] = trial
            with atomic_path(dest) as tmp:
                shutil.copyfile(p, tmp)
            p = dest
        available[trial] = p
    missing = [t for t in trials if t not in available]
    return available, missing


def _logs_folder(available: Mapping[str, Path], run_dir: Path) -> Path | None:
    if not available:
        return None
    return Path(os.path.commonpath([str(p.resolve().parent) for p in available.values()]))


def _failed_table(df: pd.DataFrame, available: Mapping[str, Path], run_dir: Path) -> pd.DataFrame:
    failed = df[~df["success"]].sort_values(["controller", "configuration", "user", "trial"])
    table = pd.DataFrame(
        {
            "User": failed["user"].astype(str),
            "Controller": failed["controller"],
            "Configuration": failed["configuration"],
            "Trial": [
                f"[{t}]({_rel(available[str(t)], run_dir)})" if str(t) in available else str(t)
                for t in failed["trial"]
            ],
            "Outcome": failed["outcome"].astype(str) if "outcome" in failed.columns else "n/a",
            "Time (s)": [_fmt(float(v), 1) for v in failed["time_s"]],
        }
    )
    if (
        "failure" in failed.columns
    ):  # the runner's words, e.g. "collision of the base with wall 7 (...) at 9.4 s"
        table["Detail"] = [str(v) if isinstance(v, str) and v else "–" for v in failed["failure"]]
    return table


# --------------------------------------------------------------------------------- the report


def write_report(
    run_dir: str | os.PathLike[str],
    records: pd.DataFrame,
    *,
    settings: Mapping[str, Any],
    log_paths: Mapping[Any, str | os.PathLike[str] | None] | None = None,
    seed: int | None = None,
    controllers: Sequence[str] = CONTROLLERS,
    snapshot_times: Sequence[float] | None = None,
) -> Path:
    """Write the study's run report and figures into `run_dir`; returns ``RUN/report.md``.

    Args:
        run_dir: the run directory (created if needed).
        records: one row per trial (`proact.study.table.RECORD_COLUMNS`, and ``outcome`` as
            `proact.study.metrics.records_from_logs` gives it); ``trial`` must be unique when
            ``log_paths`` is given.
        settings: the study's settings, shown as JSON (``title`` there sets the report's title).
        log_paths: trial id (the records' ``trial``) -> episode log (Parquet). Logs outside
            `run_dir` are copied to ``RUN/trials/``; ids without a file count as missing logs.
            None: no logs, the trajectory and snapshot figures are skipped.
        seed: the study's seed (else ``settings["seed"]`` if there is one).
        controllers: the controllers in the tables' order.
        snapshot_times: the snapshot figure's log times (s); default
            `proact.study.study_figures.snapshot_times` of the chosen trials.
    """
    from proact.study import study_figures as figs

    run_dir = Path(run_dir)
    if not isinstance(settings, Mapping):
        raise ValueError(f"settings: expected a mapping, got {type(settings).__name__}")
    df = validate_records(records, controllers)
    if seed is None and settings.get("seed") is not None:
        seed = settings["seed"]
    run_dir.mkdir(parents=True, exist_ok=True)
    available, missing_logs = _collect_logs(run_dir, df, log_paths)

    present = [c for c in controllers if c in set(df["controller"])]
    absent = [c for c in controllers if c not in present]
    n_ok = int(df["success"].sum())
    users = sorted(df["user"].astype(str).unique())
    notes: list[str] = []
    if absent:
        notes.append(
            f"No trials of {', '.join(absent)}: {'its' if len(absent) == 1 else 'their'} rows, "
            "comparisons and tests are missing."
        )
    if len(users) == 1:
        notes.append(
            f"A single user ({users[0]}): no SD across participants, and no test can reject (a "
            "signed-rank test of one user gives p = 1; Friedman needs two)."
        )
    if n_ok == 0:
        notes.append(
            f"All {len(df)} trials failed: there are no continuous metrics, only success rates."
        )
    if missing_logs:
        notes.append(
            f"{len(missing_logs)} of {len(df)} trials have no log file"
            + ("" if log_paths is not None else " (no logs were given)")
            + "."
        )

    figure_lines: list[str] = []
    views = None
    route_means = None
    figs.plot_boxplots(df, run_dir / FIGURES["boxplots"], controllers=controllers)
    figure_lines += [
        f"- Box plots per metric: [{FIGURES['boxplots']}]({FIGURES['boxplots']})",
        "",
        f"  ![box plots]({FIGURES['boxplots']})",
        "",
    ]
    if available:
        views = figs.load_views(available)
        route_means = route_time_means(df, views, controllers)
        route_figure = run_dir / FIGURES["route_time"]
        if not route_means.empty:
            figs.plot_route_time(route_means, route_figure)
        elif route_figure.exists():  # an earlier report's figure would no longer match
            route_figure.unlink()
        figs.plot_trajectories(
            df, views, run_dir / FIGURES["trajectories"], controllers=controllers
        )
        figure_lines += [
            "- Trajectories per controller: "
            f"[{FIGURES['trajectories']}]({FIGURES['trajectories']})",
            "",
            f"  ![trajectories]({FIGURES['trajectories']})",
            "",
        ]
        choice = figs.choose_snapshot_trials(df, list(available), controllers=controllers)
        assert choice is not None  # some trial is logged
        chosen = {c: views[t] for c, t in choice.trials.items()}
        outcome_of = figs.trial_outcomes(df)
        success_of = dict(zip(df["trial"].astype(str), df["success"], strict=True))
        times = (
            list(snapshot_times)
            if snapshot_times is not None
            else figs.snapshot_times(
                [float(v.t[-1]) for v in chosen.values()],
                succeeded=[bool(success_of[t]) for t in choice.trials.values()],
            )
        )
        figs.plot_snapshots(
            chosen,
            times,
            run_dir / FIGURES["snapshots"],
            outcomes={c: outcome_of[t] for c, t in choice.trials.items()},
            title=f"User {choice.user}, {choice.configuration}: the controllers at matching times",
        )
        desc = ", ".join(f"{c} `{t}`" for c, t in choice.trials.items())
        figure_lines += [
            f"- Snapshots at matching times t = {', '.join(f'{t:g}' for t in times)} s, user "
            f"{choice.user}, `{choice.configuration}` ({desc}): "
            f"[{FIGURES['snapshots']}]({FIGURES['snapshots']})"
            + (
                f"; no logged trial of {', '.join(choice.missing)} for this user and configuration"
                if choice.missing
                else ""
            ),
            "",
            f"  ![snapshots]({FIGURES['snapshots']})",
            "",
        ]
    else:
        for key in ("trajectories", "snapshots", "route_time"):
            stale = run_dir / FIGURES[key]
            if stale.exists():  # an earlier report's figure would no longer match the records
                stale.unlink()
        figure_lines += ["- Trajectories and snapshots: **skipped**, no trial log available.", ""]

    title = str(settings.get("title") or DEFAULT_TITLE)
    configs = sorted(set(df["configuration"]))
    parts = [
        f"# {title}",
        "",
        f"{len(df)} trials: {len(users)} user(s) ({', '.join(users)}), controllers "
        f"{', '.join(present)}, starting configurations {', '.join(configs)}; {n_ok} reached the "
        f"goal, {len(df) - n_ok} failed. Seed: {seed if seed is not None else 'not given'}.",
        "",
    ]
    if notes:
        parts += ["**Notes.**", ""] + [f"- {n}" for n in notes] + [""]
    parts += ["## Table I", "", study_report_markdown(df, controllers=controllers)]
    if "PROACT" not in present:
        parts += ["No relative changes: PROACT has no trials.", ""]
    elif not ({"Compliance-only", "MPC"} & set(present)):
        parts += ["No relative changes: neither Compliance-only nor MPC has trials.", ""]
    parts += [
        "The paper's Table I (real robot, 6 users, 108 trials), for comparison:",
        "",
        markdown_table(paper_table()),
        "",
    ]
    parts += tests_section(df, controllers)
    parts += effects_section(df, controllers, run_dir)
    parts += power_section(settings, users)
    parts += [
        "## Calibration: both baselines against the paper",
        "",
        "The simulated persons are calibrated on Compliance-only and MPC trials of their own "
        "users (PROACT held out; `proact.study.calibration`, docs/study.md). Targets: success >= "
        "35/36 (Compliance-only) and >= 34/36 (MPC), every continuous mean within 20 % of the "
        "paper's. Deviation = 100 (simulation − paper) / paper of the across-user means. In a "
        "study run these rows say how far this run's users are from the paper; the calibration "
        "record of the shipped cohort is docs/study.md's.",
        "",
    ]
    if set(CALIBRATION_CONTROLLERS) & set(present):
        parts += [markdown_table(calibration_display(df), n_label_columns=2), ""]
    else:
        parts += ["Not available: no Compliance-only or MPC trials.", ""]
    parts += attribution_section(df, controllers)
    drawn = route_means is not None and not route_means.empty
    parts += route_time_section(route_means, FIGURES["route_time"] if drawn else None)
    parts += first_motion_section(df)
    parts += start_shift_section(df)
    parts += ["## Failed trials", ""]
    if n_ok == len(df):
        parts += ["None: every trial reached the goal.", ""]
    else:
        parts += [markdown_table(_failed_table(df, available, run_dir), n_label_columns=5), ""]
    parts += ["## Figures", "", *figure_lines]
    parts += ["## Trial logs", ""]
    folder = _logs_folder(available, run_dir)
    if folder is not None:
        parts += [
            f"{len(available)} episode logs (Parquet, `proact.sim.trial_log.read_trial_log`; "
            "`proact sim show FILE` draws one) in "
            f"[{_rel(folder, run_dir)}/]({_rel(folder, run_dir)}/).",
            "",
        ]
    if missing_logs:
        parts += [f"Trials without a log: {', '.join(f'`{t}`' for t in missing_logs)}.", ""]
    parts += ["## Settings", "", "```json", _settings_json(settings), "```", ""]
    versions = package_versions()
    parts += [
        "## Versions",
        "",
        markdown_table(
            pd.DataFrame({"Package": list(versions), "Version": list(versions.values())})
        ),
        "",
        f"Platform: {platform.platform()}.",
        "",
    ]
    parts += ["## Seed", "", f"`{seed}`" if seed is not None else "Not given.", ""]
    report = run_dir / "report.md"
    write_text(report, "\n".join(parts))
    return report
