"""The pilot study's run report (paper §V-B): ``RUN/report.md`` with its figures and trial logs.

`write_report` turns the records of a finished study (one row per trial, `proact.study.table`)
and its episode logs into a self-contained run directory::

    RUN/report.md              Table I overall and by configuration, relative changes, tests,
                               effect sizes (bootstrap 95 % CI), the power analysis (a powered
                               study), calibration against the paper's two baseline rows, failures by
                               attributed body, start shifts, failed trials, settings, package
                               versions, seed, links
    RUN/effects.csv            effect sizes, PROACT vs each baseline, with bootstrap CIs (proact.study.effects)
    RUN/figures/boxplots.png   per-trial metrics (whiskers 5th–95th percentile)
    RUN/figures/trajectories.png   object-centre paths per controller
    RUN/figures/snapshots.png  the three controllers at matching times (the paper's snapshot figure)
    RUN/trials/                the trial logs that were not inside RUN already (copied)

It degrades rather than fails where a study is incomplete: controllers without trials, a single
user (no SD, no tests), no successful trial at all, and missing logs (the figures that need them
are skipped or drawn from the logs there are; the report says which).

**Calibration.** The simulated persons are calibrated on Compliance-only and MPC, PROACT held
out (`proact.study.calibration`); the report compares this run's Compliance-only and MPC rows with
the paper's: success against its target, per metric the relative deviation
:math:`100\\,(\\mu_{sim} - \\mu_{paper})/\\mu_{paper}` against the 20 % target.

**Failures by attributed body** (`failure_attribution_table`). Per controller and starting
configuration the failed trials by what ended them: a collision by the body that touched the wall
first (`proact.sim.collisions`: base, arm, the object's robot end, its person end, the person),
grasp loss, timeout; and how many collisions the robot caused (base, arm or robot end first).
Records without the attribution (older logs) count their collisions as unattributed.

**Start shifts** (`start_shift_table`). Where the layout's start pose leaves the robot's footprint
or the person's body closer than 5 cm to a wall (or the object touching one), the episode starts
the team further along the route (`proact.sim.placement.start_placement`; the records' column
``start_shift_m``). The report lists every shifted trial, grouped by configuration and shift.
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

from proact.io_atomic import atomic_path, write_text
from proact.sim.collisions import BODIES
from proact.study.calibration import CALIBRATION_CONTROLLERS, calibration_display
from proact.study.first_motion import first_motion_section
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
    "PAPER_TABLE_I",
    "failure_attribution_table",
    "package_versions",
    "paper_table",
    "start_shift_table",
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
}
COPIED_LOGS_DIR = "trials"
DEFAULT_TITLE = "PROACT closed-loop pilot study"
#: Column headers of the attributed bodies in `failure_attribution_table`.
BODY_HEADERS = {
    "base": "Base",
    "arm": "Arm",
    "object_robot_end": "Object, robot end",
    "object_person_end": "Object, person end",
    "person": "Person",
}
UNATTRIBUTED_HEADER = "Unattributed"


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
        raise ValueError(
            f"records: column 'trial' must identify a trial to match log_paths; {dup!r} appears twice"
        )
    paths = {str(k): v for k, v in log_paths.items()}
    unknown = sorted(set(paths) - set(trials))
    if unknown:
        raise ValueError(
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
                raise ValueError(
                    f"log_paths: trials {targets[dest]!r} and {trial!r} both have a log named {p.name!r}"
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


def _failure_counts(group: pd.DataFrame) -> dict[str, Any]:
    outcome = (
        group["outcome"].astype(str)
        if "outcome" in group.columns
        else pd.Series(np.where(group["success"], "goal", "failed"), index=group.index)
    )
    coll = outcome == "collision"
    body = (
        group["collision_body"]
        if "collision_body" in group.columns
        else pd.Series(None, index=group.index, dtype=object)
    )
    caused = (
        group["robot_caused"]
        if "robot_caused" in group.columns
        else pd.Series(None, index=group.index, dtype=object)
    )
    row: dict[str, Any] = {"Trials": len(group), "Failed": int((~group["success"]).sum())}
    for b, header in BODY_HEADERS.items():
        row[header] = int((coll & (body == b)).sum())
    row[UNATTRIBUTED_HEADER] = int((coll & ~body.isin(BODIES)).sum())
    row["Grasp loss"] = int((outcome == "grasp_loss").sum())
    row["Timeout"] = int((outcome == "timeout").sum())
    row["Robot-caused"] = int((coll & caused.eq(True)).sum())
    return row


def failure_attribution_table(
    records: pd.DataFrame, *, controllers: Sequence[str] = CONTROLLERS
) -> pd.DataFrame:
    """Failed trials by what ended them, per controller and starting configuration, and a last
    row over all trials: trials, failed, collisions by the first attributed body (`BODY_HEADERS`;
    an ``Unattributed`` column only where records lack the attribution), grasp losses, timeouts
    and the robot-caused collisions (the base, the arm or the object's robot end first)."""
    df = validate_records(records, controllers)
    rows = []
    for ctrl in [c for c in controllers if c in set(df["controller"])]:
        for cfg in sorted(set(df.loc[df["controller"] == ctrl, "configuration"])):
            group = df[(df["controller"] == ctrl) & (df["configuration"] == cfg)]
            rows.append({"Controller": ctrl, "Configuration": cfg, **_failure_counts(group)})
    rows.append({"Controller": "All", "Configuration": "all", **_failure_counts(df)})
    table = pd.DataFrame(rows)
    if not table[UNATTRIBUTED_HEADER].any():
        table = table.drop(columns=UNATTRIBUTED_HEADER)
    return table


def _attribution_section(df: pd.DataFrame, controllers: Sequence[str]) -> list[str]:
    table = failure_attribution_table(df, controllers=controllers)
    total = table.iloc[-1]
    n_coll = int(
        sum(total[h] for h in [*BODY_HEADERS.values(), UNATTRIBUTED_HEADER] if h in table.columns)
    )
    n_robot = int(total["Robot-caused"])
    n_person = int(total[BODY_HEADERS["object_person_end"]] + total[BODY_HEADERS["person"]])
    parts = [
        "## Failures by attributed body",
        "",
        "Failed trials by what ended them; a collision counts under the body that touched a wall first "
        "(base, arm, the object's half on the robot's or the person's side of its centre, the person's body "
        "circle; `proact.sim.collisions`). Robot-caused: the base, the arm or the object's robot end.",
        "",
        markdown_table(table, n_label_columns=2),
        "",
    ]
    if n_coll == 0:
        parts += ["No trial ended in a collision: **0 robot-attributed collisions**.", ""]
    else:
        parts += [
            f"**{n_robot} of {n_coll} collision(s) robot-attributed** (base, arm or the object's robot end), "
            f"{n_person} at the person's side (the person or the object's person end)"
            + (
                f", {n_coll - n_robot - n_person} unattributed (records without the attribution)"
                if n_coll - n_robot - n_person
                else ""
            )
            + ".",
            "",
        ]
    return parts


#: At most this many trial ids are listed per row of the start-shift table.
SHIFT_LIST_MAX = 12


def start_shift_table(records: pd.DataFrame) -> pd.DataFrame | None:
    """The trials that started shifted along the route, grouped by configuration and shift: one row
    each with ``Configuration``, ``Users``, ``Which`` (the trial ids, or "all" where every trial of
    the configuration started so), ``Shift (m)`` and ``Trials`` (how many of the configuration's). Empty where no trial started shifted; None where the records have no ``start_shift_m``."""
    if "start_shift_m" not in records.columns:
        return None
    shift = pd.to_numeric(records["start_shift_m"], errors="coerce")
    if shift.isna().all():
        return None
    df = records.assign(_shift=shift.round(3))
    rows = []
    for cfg in sorted(set(df["configuration"].astype(str))):
        in_cfg = df[df["configuration"].astype(str) == cfg]
        for value in sorted(v for v in set(in_cfg["_shift"].dropna()) if v > 0):
            group = in_cfg[in_cfg["_shift"] == value]
            ids = sorted(group["trial"].astype(str))
            which = (
                "all"
                if len(group) == len(in_cfg)
                else ", ".join(f"`{t}`" for t in ids[:SHIFT_LIST_MAX])
                + (f" and {len(ids) - SHIFT_LIST_MAX} more" if len(ids) > SHIFT_LIST_MAX else "")
            )
            rows.append(
                {
                    "Configuration": cfg,
                    "Users": ", ".join(sorted(set(group["user"].astype(str)))),
                    "Which": which,
                    "Shift (m)": f"{value:.2f}",
                    "Trials": f"{len(group)}/{len(in_cfg)}",
                }
            )
    return pd.DataFrame(rows, columns=["Configuration", "Users", "Which", "Shift (m)", "Trials"])


def _start_shift_section(df: pd.DataFrame) -> list[str]:
    parts = [
        "## Start shifts",
        "",
        "Where the layout's start pose leaves the robot's footprint or the person's body closer than 5 cm to a "
        "wall (or outside the room), the episode starts the team further along the route "
        "(`proact.sim.placement`; the records' `start_shift_m`; `proact workspace check` gives the reason).",
        "",
    ]
    table = start_shift_table(df)
    if table is None:
        return parts + ["Not recorded: the records have no `start_shift_m`.", ""]
    if table.empty:
        return parts + ["None: every trial started at the layout's start pose.", ""]
    n = sum(int(t.split("/")[0]) for t in table["Trials"])
    return parts + [
        f"{n} of {len(df)} trials started shifted:",
        "",
        markdown_table(table, n_label_columns=3),
        "",
    ]


def _tests_section(df: pd.DataFrame, controllers: Sequence[str]) -> list[str]:
    from proact.study.stats import significance_markdown, study_tests

    parts = [
        "## Significance tests",
        "",
        "Friedman over the three controllers and pairwise Wilcoxon signed-rank tests (Holm-corrected) on the "
        "participant-level means of successful trials (`proact.study.stats`, `docs/metrics.md`).",
        "",
    ]
    scopes: list[tuple[str, str | None]] = [("All trials", None)]
    scopes += [(f"Starting configuration `{c}`", c) for c in sorted(set(df["configuration"]))]
    for label, cfg in scopes:
        tests = study_tests(df, configuration=cfg, controllers=controllers)
        parts += [f"### {label}", ""]
        if not np.isfinite(tests["p_value"].to_numpy(float)).any():
            notes = sorted({n for n in tests["note"] if n})
            parts += ["No test could be computed: " + "; ".join(notes) + ".", ""]
            continue
        parts += [significance_markdown(tests), ""]
    return parts


EFFECTS_CSV = "effects.csv"


def _effects_section(df: pd.DataFrame, controllers: Sequence[str], run_dir: Path) -> list[str]:
    """'Effect sizes (bootstrap 95 % CI)': PROACT vs each baseline, all trials and per configuration;
    the numbers also go to ``RUN/effects.csv`` (`proact.study.effects.EFFECT_COLUMNS`)."""
    from proact.study.effects import (
        DEFAULT_B,
        DEFAULT_SEED,
        effect_sizes_markdown,
        study_effect_sizes,
    )

    parts = [
        "## Effect sizes (bootstrap 95 % CI)",
        "",
        "PROACT against each baseline, per metric (`proact.study.effects`): the percent change of the across-user "
        "means (Table I's relative change) and the median over users of the paired difference of participant "
        "means (PROACT − baseline, the metric's unit; the Wilcoxon tests' median difference), each with a 95 % "
        f"percentile interval from a paired bootstrap over users (B = {DEFAULT_B}, seed {DEFAULT_SEED}; one "
        "resample of the users for every metric). N (paired): users with a success under both controllers. "
        f"The numbers: [{EFFECTS_CSV}]({EFFECTS_CSV}).",
        "",
    ]
    everything = study_effect_sizes(df, controllers=controllers)
    with atomic_path(run_dir / EFFECTS_CSV) as tmp:
        everything.to_csv(tmp, index=False)
    scopes: list[tuple[str, str]] = [("All trials", "all")]
    scopes += [(f"Starting configuration `{c}`", c) for c in sorted(set(df["configuration"]))]
    for label, scope in scopes:
        eff = everything[everything["scope"] == scope]
        parts += [f"### {label}", ""]
        if eff.empty:
            parts += ["Not available: PROACT and at least one baseline need trials.", ""]
            continue
        parts += [effect_sizes_markdown(eff), ""]
        if not np.isfinite(eff[["pct_low", "median_low"]].to_numpy(float)).any():
            parts += [
                "No intervals: fewer than two users with a success under both controllers.",
                "",
            ]
    return parts


def _power_section(settings: Mapping[str, Any], users: Sequence[str]) -> list[str]:
    """'Power analysis' of a powered study (``settings["config"]["power"]``): N and its assumptions."""
    config = settings.get("config") if isinstance(settings.get("config"), Mapping) else {}
    if not config.get("power"):
        return []
    from proact.study.power import default_power_analysis, estimate_minutes, power_markdown

    analysis = default_power_analysis()
    n_trials = int(settings.get("n_trials") or 0)
    parts = [
        "## Power analysis",
        "",
        "The powered variant (`proact study --power`, `proact.study.power`, docs/study.md): the number of simulated "
        "users chosen so that the paper's headline effects would be detected by this report's Wilcoxon tests.",
        "",
        power_markdown(analysis, n_used=len(users)),
    ]
    if n_trials:
        workers = int(config.get("workers") or os.cpu_count() or 1)
        line = (
            f"This study: {len(users)} user(s), {n_trials} trials, {config.get('trials_per_condition')} "
            f"repetition(s) per controller x configuration; estimated {estimate_minutes(n_trials, workers):.0f} min "
            f"on {workers} worker(s) at ~9 trials/min per 2 workers"
        )
        last = settings.get("last_run") if isinstance(settings.get("last_run"), Mapping) else {}
        if last.get("trials_per_minute"):
            line += (
                f"; the last run: {last.get('ran')} trial(s) at {float(last['trials_per_minute']):.1f} trials/min "
                f"({last.get('workers')} worker(s), {last.get('executor')})"
            )
        parts += [line + ".", ""]
    if n_trials and analysis.n is not None and len(users) < analysis.n:
        parts += [
            f"**Fewer users than the analysis asks for** ({len(users)} < {analysis.n}): the headline tests are "
            "under-powered.",
            "",
        ]
    parts += [
        "The analysis takes the paper's effects and SDs; whether this simulation's effects are as large is what "
        "the effect sizes above measure.",
        "",
    ]
    return parts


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
            f"No trials of {', '.join(absent)}: {'its' if len(absent) == 1 else 'their'} rows, comparisons "
            "and tests are missing."
        )
    if len(users) == 1:
        notes.append(
            f"A single user ({users[0]}): no SD across participants, and no test can reject (a signed-rank "
            "test of one user gives p = 1; Friedman needs two)."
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
    figs.plot_boxplots(df, run_dir / FIGURES["boxplots"], controllers=controllers)
    figure_lines += [
        f"- Box plots per metric: [{FIGURES['boxplots']}]({FIGURES['boxplots']})",
        "",
        f"  ![box plots]({FIGURES['boxplots']})",
        "",
    ]
    if available:
        views = figs.load_views(available)
        figs.plot_trajectories(
            df, views, run_dir / FIGURES["trajectories"], controllers=controllers
        )
        figure_lines += [
            f"- Trajectories per controller: [{FIGURES['trajectories']}]({FIGURES['trajectories']})",
            "",
            f"  ![trajectories]({FIGURES['trajectories']})",
            "",
        ]
        choice = figs.choose_snapshot_trials(df, list(available), controllers=controllers)
        assert choice is not None  # some trial is logged
        chosen = {c: views[t] for c, t in choice.trials.items()}
        outcome_of = figs.trial_outcomes(df)
        success_of = dict(zip(df["trial"].astype(str), df["success"]))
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
        for key in ("trajectories", "snapshots"):
            stale = run_dir / FIGURES[key]
            if stale.exists():  # an earlier report's figure would no longer match the records
                stale.unlink()
        figure_lines += ["- Trajectories and snapshots: **skipped**, no trial log available.", ""]

    title = str(settings.get("title") or DEFAULT_TITLE)
    configs = sorted(set(df["configuration"]))
    parts = [
        f"# {title}",
        "",
        f"{len(df)} trials: {len(users)} user(s) ({', '.join(users)}), controllers {', '.join(present)}, "
        f"starting configurations {', '.join(configs)}; {n_ok} reached the goal, {len(df) - n_ok} failed. "
        f"Seed: {seed if seed is not None else 'not given'}.",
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
    parts += _tests_section(df, controllers)
    parts += _effects_section(df, controllers, run_dir)
    parts += _power_section(settings, users)
    parts += [
        "## Calibration: both baselines against the paper",
        "",
        "The simulated persons are calibrated on Compliance-only and MPC trials of their own users (PROACT held "
        "out; `proact.study.calibration`, docs/study.md). Targets: success >= 35/36 (Compliance-only) and "
        ">= 34/36 (MPC), every continuous mean within 20 % of the paper's. Deviation = 100 (simulation − paper) "
        "/ paper of the across-user means. In a study run these rows say how far this run's users are from the "
        "paper; the calibration record of the shipped cohort is docs/study.md's.",
        "",
    ]
    if set(CALIBRATION_CONTROLLERS) & set(present):
        parts += [markdown_table(calibration_display(df), n_label_columns=2), ""]
    else:
        parts += ["Not available: no Compliance-only or MPC trials.", ""]
    parts += _attribution_section(df, controllers)
    parts += first_motion_section(df)
    parts += _start_shift_section(df)
    parts += ["## Failed trials", ""]
    if n_ok == len(df):
        parts += ["None: every trial reached the goal.", ""]
    else:
        parts += [markdown_table(_failed_table(df, available, run_dir), n_label_columns=5), ""]
    parts += ["## Figures", ""] + figure_lines
    parts += ["## Trial logs", ""]
    folder = _logs_folder(available, run_dir)
    if folder is not None:
        parts += [
            f"{len(available)} episode logs (Parquet, `proact.sim.trial_log.read_trial_log`; "
            f"`proact sim show FILE` draws one) in [{_rel(folder, run_dir)}/]({_rel(folder, run_dir)}/).",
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
