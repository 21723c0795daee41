"""`proact study --power`: options, dry run, the report's effect-size and power sections, a tiny
run."""

from __future__ import annotations

import argparse
import json

import pandas as pd
import pytest

from proact.study.power import POWER_OUT, default_power_analysis
from proact.study.report import write_report
from proact.study.study_cli import add_study_parser, config_from_args, run
from test_effects import synthetic_records
from tiny_model import tiny_checkpoint


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="proact")
    add_study_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["study", *argv])


def test_power_sets_users_repetitions_and_out_unless_given(tmp_path) -> None:
    n = default_power_analysis().n
    cfg = config_from_args(_parse("--power"))
    assert cfg.power and (cfg.users, cfg.trials_per_condition, cfg.out) == (n, 1, POWER_OUT)
    assert cfg.n_trials == n * 6
    cfg = config_from_args(
        _parse(
            "--power",
            "--users",
            "3",
            "--trials-per-condition",
            "2",
            "--out",
            str(tmp_path),
            "--executor",
            "ray",
            "--workers",
            "8",
        )
    )
    assert (cfg.users, cfg.trials_per_condition, cfg.out, cfg.executor, cfg.workers) == (
        3,
        2,
        str(tmp_path),
        "ray",
        8,
    )
    f = tmp_path / "study.yaml"
    f.write_text("power: true\nusers: 9\n")
    cfg = config_from_args(_parse("--config", str(f)))
    assert cfg.power and cfg.users == 9 and cfg.trials_per_condition == 1
    plain = config_from_args(_parse())
    assert not plain.power and plain.users == 6 and plain.trials_per_condition == 3
    with pytest.raises(ValueError, match="--power: not with --calibrate"):
        run(_parse("--power", "--calibrate", "--dry-run"))


def test_dry_run_prints_n_trials_and_time_and_runs_nothing(tmp_path, capsys) -> None:
    out = tmp_path / "never"
    assert run(_parse("--power", "--dry-run", "--workers", "2", "--out", str(out))) == 0
    text = capsys.readouterr().out
    n = default_power_analysis().n
    assert f"Chosen N = {n}" in text and f"{n * 6} trials" in text and "min on 2 worker(s)" in text
    assert not out.exists()
    assert run(_parse("--power", "--dry-run", "--json", "--workers", "4", "--users", "10")) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_trials"] == 60 and info["estimated_minutes"] == pytest.approx(60 / 18)
    assert info["power_analysis"]["n"] == n


def test_report_has_effect_sizes_always_and_power_only_when_powered(tmp_path) -> None:
    rec = synthetic_records(n_users=5, shift=-10.0)
    rec["outcome"] = "goal"
    settings = {
        "config": {"power": True, "trials_per_condition": 2, "workers": 2},
        "n_trials": len(rec),
        "seed": 0,
        "last_run": {"ran": len(rec), "trials_per_minute": 9.5, "workers": 2, "executor": "local"},
    }
    text = write_report(tmp_path / "p", rec, settings=settings).read_text()
    assert (
        "## Effect sizes (bootstrap 95 % CI)" in text
        and "### Starting configuration `robot_behind`" in text
    )
    eff = pd.read_csv(tmp_path / "p" / "effects.csv")
    assert set(eff["scope"]) == {"all", "robot_ahead", "robot_behind"} and len(eff) == 3 * 2 * 6
    assert (eff["median_low"] < -5).all() and (
        eff["median_high"] < 0
    ).all()  # the synthetic shift is -10
    assert "## Power analysis" in text and "ρ = 0.5" in text and "this run has 5 user(s)" in text
    assert "Fewer users than the analysis asks for" in text and "9.5 trials/min" in text
    plain = write_report(tmp_path / "q", rec, settings={"config": {"power": False}}).read_text()
    assert "## Effect sizes (bootstrap 95 % CI)" in plain and "## Power analysis" not in plain


def test_a_tiny_powered_run(tmp_path, capsys) -> None:
    """2 users x (Compliance-only, PROACT) x robot_behind, 1 s trials: the code path of --power."""
    ck = tiny_checkpoint(tmp_path / "model")
    data = tmp_path / "data"
    data.mkdir()
    pd.DataFrame({"trial_id": ["pair01_t01"], "persons": ["p01;p02"]}).to_parquet(
        data / "metadata.parquet"
    )
    out = tmp_path / "study"
    assert (
        run(
            _parse(
                "--power",
                "--users",
                "2",
                "--controllers",
                "Compliance-only,PROACT",
                "--configurations",
                "robot_behind",
                "--max-time",
                "1",
                "--checkpoint",
                str(ck),
                "--training-data",
                str(data),
                "--workers",
                "2",
                "--out",
                str(out),
                "--no-progress",
            )
        )
        == 0
    )
    assert "4 trial(s) run" in capsys.readouterr().out
    study = json.loads((out / "study.json").read_text())
    assert study["config"]["power"] is True and study["config"]["trials_per_condition"] == 1
    assert len(list((out / "trials").glob("*.parquet"))) == 4
    report = (out / "report.md").read_text()
    assert "## Power analysis" in report and "## Effect sizes (bootstrap 95 % CI)" in report
    assert "this run has 2 user(s)" in report
