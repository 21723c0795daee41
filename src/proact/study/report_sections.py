"""The analysis sections of the study's run report (`proact.study.report.write_report`):
significance tests, effect sizes, the power analysis, failures by attributed body and start
shifts. Each ``*_section`` returns the section's Markdown lines.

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

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from proact.io_atomic import atomic_path
from proact.sim.collisions import BODIES
from proact.study.table import CONTROLLERS, markdown_table, validate_records

__all__ = [
    "BODY_HEADERS",
    "EFFECTS_CSV",
    "attribution_section",
    "effects_section",
    "failure_attribution_table",
    "power_section",
    "start_shift_section",
    "start_shift_table",
    "tests_section",
]

#: Column headers of the attributed bodies in `failure_attribution_table`.
BODY_HEADERS = {
    "base": "Base",
    "arm": "Arm",
    "object_robot_end": "Object, robot end",
    "object_person_end": "Object, person end",
    "person": "Person",
}
UNATTRIBUTED_HEADER = "Unattributed"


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


def attribution_section(df: pd.DataFrame, controllers: Sequence[str]) -> list[str]:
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
        "Failed trials by what ended them; a collision counts under the body that touched a wall "
        "first (base, arm, the object's half on the robot's or the person's side of its centre, "
        "the person's body circle; `proact.sim.collisions`). Robot-caused: the base, the arm or "
        "the object's robot end.",
        "",
        markdown_table(table, n_label_columns=2),
        "",
    ]
    if n_coll == 0:
        parts += ["No trial ended in a collision: **0 robot-attributed collisions**.", ""]
    else:
        parts += [
            f"**{n_robot} of {n_coll} collision(s) robot-attributed** (base, arm or the object's "
            f"robot end), {n_person} at the person's side (the person or the object's person end)"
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
    the configuration started so), ``Shift (m)`` and ``Trials`` (how many of the configuration's).
    Empty where no trial started shifted; None where the records have no ``start_shift_m``."""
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


def start_shift_section(df: pd.DataFrame) -> list[str]:
    parts = [
        "## Start shifts",
        "",
        "Where the layout's start pose leaves the robot's footprint or the person's body closer "
        "than 5 cm to a wall (or outside the room), the episode starts the team further along the "
        "route (`proact.sim.placement`; the records' `start_shift_m`; `proact workspace check` "
        "gives the reason).",
        "",
    ]
    table = start_shift_table(df)
    if table is None:
        return [*parts, "Not recorded: the records have no `start_shift_m`.", ""]
    if table.empty:
        return [*parts, "None: every trial started at the layout's start pose.", ""]
    n = sum(int(t.split("/")[0]) for t in table["Trials"])
    return [
        *parts,
        f"{n} of {len(df)} trials started shifted:",
        "",
        markdown_table(table, n_label_columns=3),
        "",
    ]


def tests_section(df: pd.DataFrame, controllers: Sequence[str]) -> list[str]:
    from proact.study.stats import significance_markdown, study_tests

    parts = [
        "## Significance tests",
        "",
        "Friedman over the three controllers and pairwise Wilcoxon signed-rank tests "
        "(Holm-corrected) on the participant-level means of successful trials "
        "(`proact.study.stats`, `docs/metrics.md`).",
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


def effects_section(df: pd.DataFrame, controllers: Sequence[str], run_dir: Path) -> list[str]:
    """'Effect sizes (bootstrap 95 % CI)': PROACT vs each baseline, all trials and per
    configuration; the numbers also go to ``RUN/effects.csv``
    (`proact.study.effects.EFFECT_COLUMNS`)."""
    from proact.study.effects import (
        DEFAULT_B,
        DEFAULT_SEED,
        effect_sizes_markdown,
        study_effect_sizes,
    )

    parts = [
        "## Effect sizes (bootstrap 95 % CI)",
        "",
        "PROACT against each baseline, per metric (`proact.study.effects`): the percent change of "
        "the across-user means (Table I's relative change) and the median over users of the "
        "paired difference of participant means (PROACT − baseline, the metric's unit; the "
        "Wilcoxon tests' median difference), each with a 95 % percentile interval from a paired "
        f"bootstrap over users (B = {DEFAULT_B}, seed {DEFAULT_SEED}; one resample of the users "
        "for every metric). N (paired): users with a success under both controllers. The numbers: "
        f"[{EFFECTS_CSV}]({EFFECTS_CSV}).",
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


def power_section(settings: Mapping[str, Any], users: Sequence[str]) -> list[str]:
    """'Power analysis' of a powered study (``settings["config"]["power"]``): N and its
    assumptions."""
    config_value = settings.get("config")
    config = config_value if isinstance(config_value, Mapping) else {}
    if not config.get("power"):
        return []
    from proact.study.power import default_power_analysis, estimate_minutes, power_markdown

    analysis = default_power_analysis()
    n_trials = int(settings.get("n_trials") or 0)
    parts = [
        "## Power analysis",
        "",
        "The powered variant (`proact study --power`, `proact.study.power`, docs/study.md): the "
        "number of simulated users chosen so that the paper's headline effects would be detected "
        "by this report's Wilcoxon tests.",
        "",
        power_markdown(analysis, n_used=len(users)),
    ]
    if n_trials:
        workers = int(config.get("workers") or os.cpu_count() or 1)
        line = (
            f"This study: {len(users)} user(s), {n_trials} trials, "
            f"{config.get('trials_per_condition')} repetition(s) per controller x configuration; "
            f"estimated {estimate_minutes(n_trials, workers):.0f} min on {workers} worker(s) at ~9 "
            "trials/min per 2 workers"
        )
        last_value = settings.get("last_run")
        last = last_value if isinstance(last_value, Mapping) else {}
        if last.get("trials_per_minute"):
            line += (
                f"; the last run: {last.get('ran')} trial(s) at "
                f"{float(last['trials_per_minute']):.1f} trials/min ({last.get('workers')} "
                f"worker(s), {last.get('executor')})"
            )
        parts += [line + ".", ""]
    if n_trials and analysis.n is not None and len(users) < analysis.n:
        parts += [
            f"**Fewer users than the analysis asks for** ({len(users)} < {analysis.n}): the "
            "headline tests are under-powered.",
            "",
        ]
    parts += [
        "The analysis takes the paper's effects and SDs; whether this simulation's effects are as "
        "large is what the effect sizes above measure.",
        "",
    ]
    return parts
