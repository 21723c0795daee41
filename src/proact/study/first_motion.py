"""Who starts the object: each controller's first object motion against Compliance-only's.

A Compliance-only robot never moves on its own, so its trial's first motion (``t_first_motion``
of `proact.study.metrics`: the first 50 ms window faster than the motion threshold) is the
person's start. A controller with its own twist source may start earlier; a proactive robot that
starts the object before the person means to (issue 11: a model that never saw a team at rest
predicted motion from rest) is not helping. The target: PROACT's first motion no earlier than
``EARLY_LIMIT_S`` (0.2 s) before Compliance-only's, for the same user, configuration and
repetition (the same person's parameters and seed stream).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from proact.study.table import markdown_table

__all__ = ["EARLY_LIMIT_S", "first_motion_lead", "first_motion_section", "first_motion_table"]

#: PROACT's first motion may come at most this much before Compliance-only's (s).
EARLY_LIMIT_S = 0.2
_KEYS = ["user", "configuration", "repetition"]


def first_motion_lead(
    records: pd.DataFrame, controller: str, reference: str = "Compliance-only"
) -> pd.Series:
    """``t_first_motion(controller) - t_first_motion(reference)`` (s) per user, configuration and
    repetition (negative: the controller moved the object first); trials without both are left
    out."""
    keys = [k for k in _KEYS if k in records.columns]
    if keys[:2] != _KEYS[:2] or "t_first_motion" not in records.columns:
        return pd.Series(dtype=float, name="lead_s")
    df = records[records["controller"].isin([controller, reference])]
    wide = df.pivot_table(
        index=keys, columns="controller", values="t_first_motion", aggfunc="first"
    )
    if controller not in wide or reference not in wide:
        return pd.Series(dtype=float, name="lead_s")
    return (wide[controller] - wide[reference]).dropna().rename("lead_s")


def first_motion_table(
    records: pd.DataFrame, controllers: Sequence[str] = ("MPC", "PROACT")
) -> pd.DataFrame:
    """Per controller and configuration: Compliance-only's median first motion, the lead's median,
    10th and 90th percentiles, and how many pairs start more than `EARLY_LIMIT_S` earlier."""
    rows = []
    for name in controllers:
        lead = first_motion_lead(records, name)
        if lead.empty:
            continue
        ref = records[records["controller"] == "Compliance-only"].set_index(lead.index.names)[
            "t_first_motion"
        ]
        for cfg in [*sorted(set(lead.index.get_level_values("configuration"))), "all"]:
            part = lead if cfg == "all" else lead.xs(cfg, level="configuration", drop_level=False)
            ref_part = ref.loc[part.index]
            early = int((part < -EARLY_LIMIT_S).sum())
            rows.append(
                {
                    "Controller": name,
                    "Configuration": cfg,
                    "Compliance-only first motion (s), median": f"{float(np.median(ref_part)):.2f}",
                    "lead (s), median": f"{float(np.median(part)):+.2f}",
                    "p10 / p90": f"{float(np.percentile(part, 10)):+.2f} / "
                    f"{float(np.percentile(part, 90)):+.2f}",
                    f"> {EARLY_LIMIT_S:g} s early": f"{early}/{len(part)}",
                }
            )
    return pd.DataFrame(rows)


def first_motion_section(records: pd.DataFrame) -> list[str]:
    """The report's "First motion" section (markdown lines)."""
    parts = [
        "## First motion",
        "",
        "Each controller's first object motion minus Compliance-only's for the same user, "
        "configuration and repetition (negative: the robot moved the object before the person "
        "did; `proact.study.first_motion`). Target (issue 11): PROACT no more than "
        f"{EARLY_LIMIT_S:g} s early.",
        "",
    ]
    if "t_first_motion" not in records.columns:
        return [*parts, "Not recorded: the records have no `t_first_motion`.", ""]
    table = first_motion_table(records)
    if table.empty:
        return [*parts, "No controller was run next to Compliance-only.", ""]
    parts += [markdown_table(table, n_label_columns=2), ""]
    proact = first_motion_lead(records, "PROACT")
    if not proact.empty:
        early = int((proact < -EARLY_LIMIT_S).sum())
        parts += [
            f"PROACT: {early} of {len(proact)} trials start more than {EARLY_LIMIT_S:g} s before "
            f"Compliance-only ({'target met' if early == 0 else 'target missed'}).",
            "",
        ]
    return parts
