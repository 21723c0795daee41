r"""Calibration of the simulated persons on both baselines, PROACT held out (docs/study.md,
"Calibration").

The persons are an instrument: their free ranges are narrowed on calibration users (a random
stream of their own, ``CALIBRATION_SEED``) against the paper's **Compliance-only and MPC** rows of
Table I — success and all six continuous metrics — and the paper's per-configuration statement
(robot-behind trials 7.0 % faster across controllers). PROACT is never run while calibrating
(`check_calibration_controllers` refuses it). Then the cohort is frozen: its SHA-256, the code
version and the check are written next to it (`freeze_cohort`, ``<cohort>.calibration.json``), and
a test holds the shipped cohort to its record, so a changed cohort cannot pass as calibrated.

Targets (`calibration_check`): success at least ``SUCCESS_TARGETS`` (35/36 Compliance-only,
34/36 MPC, scaled to the number of trials), every continuous mean within ``METRIC_TOLERANCE``
(20 %) of the paper's.
"""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from proact.config_files import read_mapping_file
from proact.errors import ConfigError, DataFileError, InputError
from proact.io_atomic import write_json
from proact.study.metrics import METRIC_NAMES
from proact.study.table import CONTROLLERS, METRIC_COLUMNS, PAPER_TABLE_I, summarize

__all__ = [
    "CALIBRATION_CONTROLLERS",
    "CALIBRATION_SEED",
    "METRIC_TOLERANCE",
    "PAPER_BEHIND_TIME_CHANGE",
    "SUCCESS_TARGETS",
    "calibration_check",
    "calibration_display",
    "calibration_record",
    "check_calibration_controllers",
    "check_frozen",
    "code_version",
    "configuration_check",
    "file_sha256",
    "freeze_cohort",
    "record_path_for",
]

#: The controllers the persons are calibrated on; PROACT is held out.
CALIBRATION_CONTROLLERS = ("Compliance-only", "MPC")
#: The calibration users' stream (`proact study --seed`); the study's users come from seed 0.
CALIBRATION_SEED = 1000
#: Success targets as (successes, trials) of the paper's 36 per controller.
SUCCESS_TARGETS: dict[str, tuple[int, int]] = {"Compliance-only": (35, 36), "MPC": (34, 36)}
#: Every continuous mean within this relative deviation of the paper's.
METRIC_TOLERANCE = 0.20
#: Paper §V-B: "trials beginning with the robot behind the user have 7.0 % ... lower completion
#: time ... than those beginning with the robot ahead" (across controllers).
PAPER_BEHIND_TIME_CHANGE = -0.070


def check_calibration_controllers(controllers: Sequence[str]) -> None:
    """ValueError unless `controllers` are calibration controllers only (PROACT never is)."""
    bad = [c for c in controllers if c not in CALIBRATION_CONTROLLERS]
    if bad:
        raise InputError(
            f"calibration runs only {', '.join(CALIBRATION_CONTROLLERS)}; got {', '.join(bad)} "
            "(PROACT is held out of the calibration: its row is the out-of-sample result)"
        )


def calibration_check(records: pd.DataFrame) -> pd.DataFrame:
    """One row per calibration controller and quantity: ``controller``, ``quantity`` (success or a
    metric header), ``paper``, ``simulation``, ``deviation`` (relative, NaN for success), ``target``
    (text) and ``met`` (bool). Controllers without trials in `records` are left out."""
    present = [c for c in CALIBRATION_CONTROLLERS if c in set(records["controller"])]
    if not present:
        raise InputError(
            f"calibration_check: no trials of {', '.join(CALIBRATION_CONTROLLERS)} in the records"
        )
    s = summarize(records, controllers=CONTROLLERS).set_index("controller")
    rows: list[dict[str, Any]] = []
    for ctrl in present:
        k_target, n_paper = SUCCESS_TARGETS[ctrl]
        n_success, n_trials = int(s.loc[ctrl, "n_success"]), int(s.loc[ctrl, "n_trials"])
        needed = math.ceil(k_target / n_paper * n_trials - 1e-9)
        k_paper, n_paper_trials = PAPER_TABLE_I[ctrl]["success"]
        rows.append(
            {
                "controller": ctrl,
                "quantity": "Success",
                "paper": f"{k_paper}/{n_paper_trials}",
                "simulation": f"{n_success}/{n_trials}",
                "deviation": float("nan"),
                "target": f">= {needed}/{n_trials} ({k_target}/{n_paper})",
                "met": n_success >= needed,
            }
        )
        for name in METRIC_NAMES:
            p_mean, _ = PAPER_TABLE_I[ctrl][name]
            mean = float(s.loc[ctrl, f"{name}_mean"])
            dev = (mean - p_mean) / p_mean if np.isfinite(mean) else float("nan")
            col = METRIC_COLUMNS[name]
            rows.append(
                {
                    "controller": ctrl,
                    "quantity": col.header,
                    "paper": f"{p_mean:.{col.decimals}f}",
                    "simulation": "n/a" if not np.isfinite(mean) else f"{mean:.{col.decimals}f}",
                    "deviation": dev,
                    "target": f"within {METRIC_TOLERANCE:.0%}",
                    "met": bool(np.isfinite(dev) and abs(dev) <= METRIC_TOLERANCE),
                }
            )
    return pd.DataFrame(rows)


def calibration_display(records: pd.DataFrame) -> pd.DataFrame:
    """`calibration_check` as text columns for a report: Controller, Quantity, Paper, Simulation,
    Deviation (%), Target, Met (yes/no)."""
    check = calibration_check(records)
    return pd.DataFrame(
        {
            "Controller": check["controller"],
            "Quantity": check["quantity"],
            "Paper": check["paper"],
            "Simulation": check["simulation"],
            "Deviation": [
                ("–" if not np.isfinite(d) else f"{100.0 * d:+.1f} %") for d in check["deviation"]
            ],
            "Target": check["target"],
            "Met": ["yes" if m else "**no**" for m in check["met"]],
        }
    )


def configuration_check(records: pd.DataFrame) -> dict[str, Any]:
    """Completion time of robot-behind vs robot-ahead trials per calibration controller and their
    mean (relative change of the configuration means across participant means), with the paper's
    −7.0 % across controllers. NaN where a configuration has no success."""
    s = summarize(records, split_by_configuration=True, controllers=CONTROLLERS)
    out: dict[str, Any] = {"paper": PAPER_BEHIND_TIME_CHANGE, "per_controller": {}}
    changes = []
    for ctrl in CALIBRATION_CONTROLLERS:
        rows = s[s["controller"] == ctrl].set_index("configuration")
        if not {"robot_ahead", "robot_behind"} <= set(rows.index):
            continue
        ahead, behind = (
            float(rows.loc["robot_ahead", "time_s_mean"]),
            float(rows.loc["robot_behind", "time_s_mean"]),
        )
        change = (
            (behind - ahead) / ahead if np.isfinite(ahead) and np.isfinite(behind) else float("nan")
        )
        out["per_controller"][ctrl] = change
        changes.append(change)
    out["mean"] = float(np.mean(changes)) if changes else float("nan")
    return out


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def code_version() -> str:
    """proact's version and, in a git checkout, the commit (``+dirty`` with uncommitted changes)."""
    from proact import __version__

    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__
    return f"{__version__}+{commit[:12]}{'+dirty' if dirty else ''}"


def calibration_record(
    records: pd.DataFrame,
    cohort_path: str | Path,
    *,
    seed: int,
    command: str,
    settings: Mapping[str, Any] | None = None,
    version: str | None = None,
) -> dict[str, Any]:
    """What freezing a cohort records: the cohort's hash, the code version (`version`, as the
    trials were run; default: now), the calibration command, seed and settings, the check against
    both baseline rows and the configuration check."""
    check = calibration_check(records)
    return _json_safe(
        {
            "cohort": Path(cohort_path).name,
            "cohort_sha256": file_sha256(cohort_path),
            "code_version": version if version is not None else code_version(),
            "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "command": command,
            "seed": int(seed),
            "controllers": sorted(set(records["controller"])),
            "n_trials": len(records),
            "all_targets_met": bool(check["met"].all()),
            "check": json.loads(check.to_json(orient="records")),
            "configuration_check": configuration_check(records),
            "settings": dict(settings or {}),
        }
    )


def _json_safe(obj: Any) -> Any:
    """`obj` with NaN/inf floats as None (strict JSON), numpy scalars as Python numbers."""
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def record_path_for(cohort_path: str | Path) -> Path:
    """``<cohort>.calibration.json`` beside the cohort file."""
    p = Path(cohort_path)
    return p.with_name(p.stem + ".calibration.json")


def freeze_cohort(record: Mapping[str, Any], cohort_path: str | Path) -> Path:
    """Write `record` (`calibration_record`) beside the cohort, atomically; returns its path."""
    path = record_path_for(cohort_path)
    if record.get("cohort_sha256") != file_sha256(cohort_path):
        raise ConfigError(
            f"{cohort_path}: the cohort changed after the calibration run; rerun the calibration"
        )
    write_json(path, _json_safe(json.loads(json.dumps(_json_safe(record), default=str))))
    return path


def check_frozen(cohort_path: str | Path) -> Mapping[str, Any]:
    """The calibration record of `cohort_path`; ValueError if there is none or the cohort's bytes
    are not the ones that were calibrated."""
    path = record_path_for(cohort_path)
    if not path.exists():
        raise DataFileError(
            f"{cohort_path}: no calibration record ({path.name}); run `proact study --calibrate`"
        )
    record = read_mapping_file(path, "calibration record")
    if not isinstance(record, Mapping):
        raise DataFileError(f"{path}: expected a JSON object, got {type(record).__name__}")
    if record.get("cohort_sha256") != file_sha256(cohort_path):
        raise ConfigError(
            f"{cohort_path}: changed since its calibration ({path.name} has sha256 "
            f"{str(record.get('cohort_sha256'))[:12]}…); rerun the calibration"
        )
    return record
