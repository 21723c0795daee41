"""Calibration on both baselines, PROACT held out (proact.study.calibration)."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from proact.sim.cohort import study_cohort
from proact.study.calibration import (
    METRIC_TOLERANCE,
    calibration_check,
    calibration_display,
    calibration_record,
    check_calibration_controllers,
    check_frozen,
    configuration_check,
    file_sha256,
    freeze_cohort,
    record_path_for,
)
from proact.study.metrics import METRIC_NAMES
from proact.study.table import PAPER_TABLE_I

BUILTIN_COHORT = "src/proact/sim/cohorts/study.yaml"


def _records(scale: dict[str, float], n_fail: dict[str, int] | None = None) -> pd.DataFrame:
    """Two users x 2 configurations x 9 trials per controller: 36 trials, metrics = paper x
    scale."""
    rows = []
    n_fail = n_fail or {}
    for ctrl in ("Compliance-only", "MPC"):
        k = 0
        for user in ("a", "b"):
            for config, t_factor in (("robot_ahead", 1.04), ("robot_behind", 0.96)):
                for r in range(9):
                    ok = k >= n_fail.get(ctrl, 0)
                    k += 1
                    row = {
                        "user": user,
                        "controller": ctrl,
                        "configuration": config,
                        "trial": f"{user}{config}{r}{ctrl}",
                        "success": ok,
                    }
                    for m in METRIC_NAMES:
                        v = PAPER_TABLE_I[ctrl][m][0] * scale.get(m, 1.0)
                        row[m] = v * t_factor if m == "time_s" else v
                    rows.append(row)
    return pd.DataFrame(rows)


def test_targets_are_success_and_twenty_percent_per_metric() -> None:
    check = calibration_check(
        _records({"avg_force": 1.19, "interaction_work": 1.21}, n_fail={"MPC": 3})
    ).set_index(["controller", "quantity"])
    assert bool(check.at[("Compliance-only", "Success"), "met"])  # 36/36
    assert (
        check.at[("MPC", "Success"), "simulation"] == "33/36"
        and not check.at[("MPC", "Success"), "met"]
    )
    assert check.at[("MPC", "Success"), "target"].startswith(">= 34/36")
    assert check.at[("Compliance-only", "Avg. Force (N) ↓"), "deviation"] == pytest.approx(0.19)
    assert bool(check.at[("Compliance-only", "Avg. Force (N) ↓"), "met"])
    assert check.at[("MPC", "Int. Work (J) ↓"), "deviation"] == pytest.approx(0.21)
    assert not check.at[("MPC", "Int. Work (J) ↓"), "met"]
    assert METRIC_TOLERANCE == 0.20
    shown = calibration_display(_records({})).set_index(["Controller", "Quantity"])
    assert (
        shown.at[("MPC", "Time (s) ↓"), "Deviation"] == "+0.0 %"
        and shown.at[("MPC", "Success"), "Met"] == "yes"
    )


def test_success_target_scales_with_the_number_of_trials() -> None:
    small = _records({})
    small = small[small["user"] == "a"]  # 18 trials per controller: 35/36 -> at least 18 of 18
    check = calibration_check(
        small.assign(success=[i % 18 != 0 for i in range(len(small))])
    ).set_index(["controller", "quantity"])
    assert check.at[("Compliance-only", "Success"), "target"].startswith(">= 18/18")
    assert not check.at[("Compliance-only", "Success"), "met"]
    assert (
        check.at[("MPC", "Success"), "target"].startswith(">= 17/18")
        and check.at[("MPC", "Success"), "met"]
    )


def test_configuration_check_is_the_behind_vs_ahead_time_change() -> None:
    out = configuration_check(_records({}))
    assert out["paper"] == pytest.approx(-0.07)
    assert out["per_controller"]["MPC"] == pytest.approx(0.96 / 1.04 - 1.0)
    assert out["mean"] == pytest.approx(0.96 / 1.04 - 1.0)


def test_proact_is_never_a_calibration_controller() -> None:
    check_calibration_controllers(("Compliance-only", "MPC"))
    with pytest.raises(ValueError, match="PROACT is held out"):
        check_calibration_controllers(("Compliance-only", "PROACT"))
    with pytest.raises(ValueError, match="no trials"):
        calibration_check(_records({}).assign(controller="PROACT"))


def test_a_frozen_cohort_is_held_to_its_hash(tmp_path) -> None:
    cohort = tmp_path / "mine.yaml"
    cohort.write_text(
        "name: mine\npopulation:\n  preferred_speed: {dist: uniform, min: 0.6, max: 0.7}\n"
    )
    record = calibration_record(_records({}), cohort, seed=1000, command="proact study --calibrate")
    assert record["all_targets_met"] and record["cohort_sha256"] == file_sha256(cohort)
    path = freeze_cohort(record, cohort)
    assert path == record_path_for(cohort) == tmp_path / "mine.calibration.json"
    assert check_frozen(cohort)["seed"] == 1000
    assert json.loads(path.read_text())["check"][0]["quantity"] == "Success"
    cohort.write_text(cohort.read_text() + "# edited\n")
    with pytest.raises(ValueError, match="changed since its calibration"):
        check_frozen(cohort)
    with pytest.raises(ValueError, match="changed after the calibration run"):
        freeze_cohort(record, cohort)
    with pytest.raises(ValueError, match="no calibration record"):
        check_frozen(tmp_path / "other.yaml")


def test_the_shipped_study_cohort_is_the_calibrated_one() -> None:
    """The default cohort of `proact study` carries the record of its calibration: editing the
    cohort without recalibrating fails here."""
    record = check_frozen(BUILTIN_COHORT)
    assert set(record["controllers"]) <= {"Compliance-only", "MPC"}  # PROACT was held out
    assert record["seed"] != 0  # calibration users are not the study's users
    assert study_cohort().name == "study"
    assert not math.isnan(record["configuration_check"]["paper"])


def test_the_record_is_strict_json_when_a_configuration_has_no_success(tmp_path) -> None:
    cohort = tmp_path / "c.yaml"
    cohort.write_text("name: c\npopulation: {}\n")
    records = _records({})
    records.loc[records["configuration"] == "robot_ahead", "success"] = False
    record = calibration_record(records, cohort, seed=7, command="x")
    assert record["configuration_check"]["mean"] is None
    path = freeze_cohort(record, cohort)
    assert json.loads(path.read_text())["check"][1]["deviation"] is not None
