"""The study report names every trial that started shifted along the route (records'
start_shift_m)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from proact.study.report import write_report
from proact.study.report_sections import start_shift_table
from proact.study.table import CONTROLLERS


def _records(shifts: dict[str, float] | None) -> pd.DataFrame:
    rows = []
    rng = np.random.default_rng(0)
    for user in ("u01", "u02"):
        for ctrl in CONTROLLERS:
            for cfg in ("robot_ahead", "robot_behind"):
                trial = f"{user}_{cfg}_r1_{ctrl}"
                rows.append(
                    {
                        "user": user,
                        "controller": ctrl,
                        "configuration": cfg,
                        "trial": trial,
                        "success": True,
                        "time_s": 18 + rng.random(),
                        "avg_speed": 0.5,
                        "avg_accel": 0.2,
                        "avg_force": 10.0,
                        "avg_torque": 1.0,
                        "interaction_work": 5.0,
                        **(
                            {}
                            if shifts is None
                            else {"start_shift_m": shifts.get(trial, shifts.get(cfg, 0.0))}
                        ),
                    }
                )
    return pd.DataFrame(rows)


def test_the_table_groups_shifted_trials_by_configuration_and_shift() -> None:
    records = _records({"robot_behind": 0.1, "u02_robot_ahead_r1_MPC": 0.25})
    table = start_shift_table(records)
    assert table.to_dict(orient="records") == [
        {
            "Configuration": "robot_ahead",
            "Users": "u02",
            "Which": "`u02_robot_ahead_r1_MPC`",
            "Shift (m)": "0.25",
            "Trials": "1/6",
        },
        {
            "Configuration": "robot_behind",
            "Users": "u01, u02",
            "Which": "all",
            "Shift (m)": "0.10",
            "Trials": "6/6",
        },
    ]
    assert start_shift_table(_records({})).empty
    assert start_shift_table(_records(None)) is None


def test_the_report_states_every_start_shift(tmp_path) -> None:
    records = _records({"robot_behind": 0.1, "u02_robot_ahead_r1_MPC": 0.25})
    text = write_report(tmp_path / "run", records, settings={"title": "t"}, seed=1).read_text()
    assert "## Start shifts" in text and "7 of 12 trials started shifted:" in text
    assert (
        "| Configuration | Users | Which | Shift (m) | Trials |\n|:---|:---|:---|---:|---:|" in text
    )
    assert "| robot_behind | u01, u02 | all | 0.10 | 6/6 |" in text
    assert "| robot_ahead | u02 | `u02_robot_ahead_r1_MPC` | 0.25 | 1/6 |" in text
    assert text.index("## Start shifts") < text.index("## Failed trials")
    text = write_report(
        tmp_path / "run2", _records({}), settings={"title": "t"}, seed=1
    ).read_text()
    assert "None: every trial started at the layout's start pose." in text
    text = write_report(
        tmp_path / "run3", _records(None), settings={"title": "t"}, seed=1
    ).read_text()
    assert "Not recorded: the records have no `start_shift_m`." in text
