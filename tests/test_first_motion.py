"""First motion against Compliance-only: the paired lead and the report section."""

from __future__ import annotations

import pandas as pd
import pytest

from proact.study.first_motion import first_motion_lead, first_motion_section, first_motion_table


def _records(proact_t: list[float]) -> pd.DataFrame:
    rows = []
    for i, t_p in enumerate(proact_t):
        user, cfg = f"u{i // 2:02d}", ("robot_ahead", "robot_behind")[i % 2]
        for ctrl, t in (("Compliance-only", 0.8), ("MPC", 0.05), ("PROACT", t_p)):
            rows.append(
                {
                    "user": user,
                    "configuration": cfg,
                    "repetition": 1,
                    "controller": ctrl,
                    "t_first_motion": t,
                }
            )
    return pd.DataFrame(rows)


def test_lead_pairs_trials_of_the_same_user_configuration_and_repetition() -> None:
    lead = first_motion_lead(_records([0.0, 0.7, 0.9, 0.5]), "PROACT")
    assert list(lead.round(6)) == pytest.approx([-0.8, -0.1, 0.1, -0.3])
    assert lead.index.names == ["user", "configuration", "repetition"]


def test_table_counts_starts_more_than_the_limit_early() -> None:
    table = first_motion_table(_records([0.0, 0.7, 0.9, 0.5]))
    row = table[(table["Controller"] == "PROACT") & (table["Configuration"] == "all")].iloc[0]
    assert row["> 0.2 s early"] == "2/4" and row["lead (s), median"] == "-0.20"
    assert (
        table[(table["Controller"] == "MPC") & (table["Configuration"] == "all")].iloc[0][
            "> 0.2 s early"
        ]
        == "4/4"
    )


def test_section_says_whether_the_target_is_met() -> None:
    assert any(
        "target met" in line for line in first_motion_section(_records([0.7, 0.8, 0.9, 0.65]))
    )
    assert any(
        "target missed" in line for line in first_motion_section(_records([0.0, 0.8, 0.9, 0.65]))
    )
    assert any(
        "Not recorded" in line for line in first_motion_section(pd.DataFrame({"controller": []}))
    )
