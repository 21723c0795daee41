"""The study runner: plan, users distinct from the training data, local and Ray execution,
resume."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from proact.control.factory import CONTROLLERS
from proact.sim.cohort import default_cohort
from proact.sim.episode import CONFIGURATIONS
from proact.sim.trial_log import read_trial_log
from proact.study.config import StudyConfig, load_study_config
from proact.study.executors import LocalExecutor
from proact.study.plan import plan_study, study_users, training_person_ids
from proact.study.runner import run_study
from tiny_model import tiny_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return tiny_checkpoint(tmp_path_factory.mktemp("model"))


@pytest.fixture(scope="module")
def training_data(tmp_path_factory) -> Path:
    """A stand-in for a generated dataset's metadata: its persons must not become study users."""
    d = tmp_path_factory.mktemp("data")
    pd.DataFrame(
        {"trial_id": ["pair01_t01", "pair02_t01"], "persons": ["p01;p02", "u02;p04"]}
    ).to_parquet(d / "metadata.parquet")
    return d


def tiny_config(out: Path, checkpoint: Path, training_data: Path, **changes) -> StudyConfig:
    return StudyConfig(
        users=1,
        trials_per_condition=1,
        configurations=("robot_behind",),
        max_time_s=1.0,
        checkpoint=str(checkpoint),
        training_data=str(training_data),
        workers=2,
        out=str(out),
        **changes,
    )


def test_config_validation_and_file(tmp_path) -> None:
    with pytest.raises(ValueError, match="'users'"):
        StudyConfig(users=0)
    with pytest.raises(ValueError, match="'executor'"):
        StudyConfig(executor="slurm")
    with pytest.raises(ValueError, match="'controllers'"):
        StudyConfig(controllers=("PROACT", "PID"))
    f = tmp_path / "study.yaml"
    f.write_text("users: 2\ntrials_per_condition: 1\nexecutor: ray\nmax_time_s: 30\n")
    cfg = load_study_config(f)
    assert (cfg.users, cfg.trials_per_condition, cfg.executor, cfg.max_time_s) == (
        2,
        1,
        "ray",
        30.0,
    )
    assert cfg.n_trials == 12
    f.write_text("users: 2\nrepetitions: 3\n")
    with pytest.raises(ValueError, match=r"study.yaml.*unknown field.*repetitions"):
        load_study_config(f)
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        StudyConfig(checkpoint=str(tmp_path / "none")).checkpoint_dir()
    assert (
        StudyConfig().configurations == CONFIGURATIONS and StudyConfig().controllers == CONTROLLERS
    )


def test_users_are_distinct_from_the_training_pairs(training_data) -> None:
    excluded = training_person_ids(training_data)
    assert excluded == {"p01", "p02", "u02", "p04"}
    users = study_users(default_cohort(), 3, seed=0, exclude=excluded)
    assert [u.person_id for u in users] == ["u01", "u03", "u04"]
    assert all(u.role == "leader" for u in users)
    again = study_users(default_cohort(), 2, seed=0, exclude=excluded)
    assert again[0] == users[0] and again[1] == users[1]  # more users keep the first ones
    assert study_users(default_cohort(), 1, seed=1)[0] != users[0]
    assert training_person_ids(training_data / "missing") is None


def test_plan_is_deterministic_balanced_and_paired(tmp_path, checkpoint, training_data) -> None:
    cfg = StudyConfig(
        users=3, checkpoint=str(checkpoint), training_data=str(training_data), out=str(tmp_path)
    )
    plan = plan_study(cfg)
    again = plan_study(cfg)
    assert [j.describe() for j in plan.jobs] == [j.describe() for j in again.jobs]
    assert len(plan.jobs) == 3 * 18 and len({j.trial_id for j in plan.jobs}) == 54
    jobs = pd.DataFrame([{**j.describe(), "signature": j.signature} for j in plan.jobs])
    counts = jobs.groupby(["user", "controller", "configuration"]).size()
    assert (counts == 3).all() and len(counts) == 3 * 3 * 2
    for user, order in plan.controller_orders.items():
        assert sorted(order) == sorted(CONTROLLERS)
        mine = jobs[jobs["user"] == user].sort_values("order")
        assert mine["order"].tolist() == list(range(1, 19))
        assert mine["controller"].tolist()[:3] == order  # every block follows the user's order
    # common random numbers: one seed and one person variant per (user, configuration, repetition)
    by_cell = {}
    for j in plan.jobs:
        by_cell.setdefault((j.user, j.configuration, j.repetition), []).append(j)
    assert len(by_cell) == 3 * 2 * 3
    for cell in by_cell.values():
        assert len({j.seed for j in cell}) == 1 and len({j.controller for j in cell}) == 3
        assert all(j.person == cell[0].person for j in cell)
    assert len({cell[0].seed for cell in by_cell.values()}) == len(by_cell)
    assert len({j.signature for j in plan.jobs}) == 54


def test_local_executor_yields_every_result() -> None:
    with LocalExecutor(2) as ex:
        assert sorted(ex.map(abs, [-3, 1, -2, 5])) == [1, 2, 3, 5]
    assert list(LocalExecutor(1).map(abs, [-1, -2])) == [1, 2]
    with pytest.raises(ValueError, match="workers"):
        LocalExecutor(0)


@pytest.fixture(scope="module")
def local_study(tmp_path_factory, checkpoint, training_data):
    out = tmp_path_factory.mktemp("study_local")
    cfg = tiny_config(out, checkpoint, training_data)
    return cfg, run_study(cfg, progress=False)


def test_runner_end_to_end_with_the_local_executor_and_resume(local_study) -> None:
    cfg, result = local_study
    out = Path(cfg.out)
    assert len(result.ran) == 3 and result.skipped == []
    rec = result.records
    assert sorted(rec["controller"]) == sorted(CONTROLLERS)
    assert set(rec["user"]) == {"u01"} and set(rec["configuration"]) == {"robot_behind"}
    assert set(rec["outcome"]) == {"timeout"} and not rec["success"].any()  # 1 s trials
    assert (rec["duration_s"] == 1.0).all() and (rec["real_time_factor"] > 0).all()
    logs = sorted((out / "trials").glob("*.parquet"))
    assert [p.name for p in logs] == sorted(
        f"u01_robot_behind_r1_{s}.parquet" for s in ("compliance", "mpc", "proact")
    )
    meta = read_trial_log(logs[-1]).meta
    assert meta["controller"] == "PROACT" and meta["controller_info"]["timing"]["updates"] == 20
    assert meta["study"]["signature"] and meta["timing"]["simulated_s"] == 1.0
    for name in ("records.parquet", "records.csv", "table.md", "study.json", "report.md"):
        assert (out / name).is_file(), name
    assert "| PROACT |" in (out / "table.md").read_text()
    pd.testing.assert_frame_equal(pd.read_parquet(out / "records.parquet"), rec)

    mtimes = {p: p.stat().st_mtime_ns for p in logs}
    again = run_study(cfg, progress=False, report=False)
    assert again.ran == [] and sorted(again.skipped) == sorted(rec["trial"])
    assert {p: p.stat().st_mtime_ns for p in logs} == mtimes
    pd.testing.assert_frame_equal(again.records, rec)
    with pytest.raises(ValueError, match="other settings"):
        run_study(cfg.replace(max_time_s=1.5), progress=False)


def test_stale_trials_are_run_again_when_asked(local_study, tmp_path, capsys) -> None:
    """The main job after an update: trial logs made with other settings are replaced, not
    refused."""
    import shutil

    cfg, _ = local_study
    copy = tmp_path / "copy"
    shutil.copytree(cfg.out, copy)
    changed = cfg.replace(out=str(copy), max_time_s=1.5, controllers=("Compliance-only",))
    result = run_study(changed, progress=False, report=False, rerun_stale=True)
    assert len(result.ran) == 1 and result.skipped == []
    assert "made with other settings" in capsys.readouterr().err
    assert (
        read_trial_log(copy / "trials" / "u01_robot_behind_r1_compliance.parquet").meta["timing"][
            "simulated_s"
        ]
        == 1.5
    )


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_runner_with_a_local_ray_instance_gives_the_same_trials(
    tmp_path, local_study, checkpoint, training_data
) -> None:
    cfg_local, local = local_study
    cfg = tiny_config(tmp_path / "study_ray", checkpoint, training_data, executor="ray")
    result = run_study(cfg, progress=False, report=False)
    assert len(result.ran) == 3
    metrics = [
        "trial",
        "controller",
        "outcome",
        "time_s",
        "avg_speed",
        "avg_force",
        "interaction_work",
        "duration_s",
    ]
    a = local.records[metrics].sort_values("trial").reset_index(drop=True)
    b = result.records[metrics].sort_values("trial").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)  # the same seeds give the same trials on any executor
    la = read_trial_log(Path(cfg_local.out) / "trials" / "u01_robot_behind_r1_mpc.parquet")
    lb = read_trial_log(Path(cfg.out) / "trials" / "u01_robot_behind_r1_mpc.parquet")
    np.testing.assert_array_equal(la.data, lb.data)


def test_a_checkpoint_replaced_after_planning_is_refused(tmp_path) -> None:
    import json

    from proact.study.trial import _source

    ck = tiny_checkpoint(tmp_path / "m")
    planned = json.loads((ck / "config.json").read_text())["weights_sha256"]
    tiny_checkpoint(ck, history=8)  # a training run overwrote it with other weights
    with pytest.raises(ValueError, match="weights changed since the study was planned"):
        _source("PROACT", str(ck), "torch", planned)
    now = json.loads((ck / "config.json").read_text())["weights_sha256"]
    assert _source("PROACT", str(ck), "torch", now).history == 8


def test_cli_flags_select_controllers_and_configurations(tmp_path) -> None:
    import argparse

    from proact.study.study_cli import add_study_parser, config_from_args

    parser = argparse.ArgumentParser(prog="proact")
    add_study_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(
        [
            "study",
            "--controllers",
            "Compliance-only",
            "--configurations",
            "robot_behind, robot_ahead",
            "--users",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    cfg = config_from_args(args)
    assert cfg.controllers == ("Compliance-only",) and cfg.configurations == (
        "robot_behind",
        "robot_ahead",
    )
    assert cfg.n_trials == 2 * 1 * 2 * 3
    with pytest.raises(ValueError, match=r"'controllers'.*Compliance-only"):
        config_from_args(parser.parse_args(["study", "--controllers", "Compliance"]))
    with pytest.raises(SystemExit):
        parser.parse_args(["study", "--configurations", ","])


def test_paper_walls_reach_every_controllers_qp_and_the_signature(
    tmp_path, checkpoint, training_data
) -> None:
    """Default: every controller's QP has the rotation-aware footprint rows and the robot-part rows;
    ``paper_walls`` (--paper-walls) gives the paper's rows, and the two are different studies."""
    from proact.control.factory import make_controller

    default = plan_study(tiny_config(tmp_path / "a", checkpoint, training_data))
    paper = plan_study(tiny_config(tmp_path / "b", checkpoint, training_data, paper_walls=True))
    assert all(j.qp.obstacle_rotation_aware and j.qp.obstacle_parts for j in default.jobs)
    assert all(j.qp.is_paper_walls for j in paper.jobs)
    assert default.settings_signature["qp_params"]["obstacle_rotation_aware"] is True
    assert paper.settings_signature["qp_params"]["obstacle_parts"] is False
    assert {j.signature for j in paper.jobs}.isdisjoint({j.signature for j in default.jobs})
    with pytest.raises(ValueError, match="paper_walls"):
        StudyConfig(paper_walls="yes")
    ws = paper.jobs[0].workspace
    ctrl = make_controller("Compliance-only", ws, qp_params=paper.config.qp_params())
    assert ctrl.low_level.qp.params.is_paper_walls
    assert (
        make_controller("Compliance-only", ws).low_level.qp.params.obstacle_rotation_aware is True
    )


def test_the_signature_covers_the_trial_code(tmp_path, monkeypatch) -> None:
    """A changed person model, robot description or controller file changes the code hash of the
    settings signature (so old trial logs are not resumed as the same study); other files do not."""
    import proact.study.plan as plan

    fake = tmp_path / "proact"
    for part in plan._TRIAL_CODE:
        target = fake / part
        if part.endswith(".py"):
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text("x = 1\n")
        else:
            target.mkdir(parents=True, exist_ok=True)
            (target / "a.py").write_text("y = 2\n")
    (fake / "study").mkdir(exist_ok=True)
    (fake / "study" / "plan.py").write_text("")
    monkeypatch.setattr(plan, "__file__", str(fake / "study" / "plan.py"))
    before = plan.trial_code_sha256()
    (fake / "study" / "report.py").write_text("# a report change\n")
    assert plan.trial_code_sha256() == before
    (fake / "sim" / "person.yaml").write_text("k: 1\n")
    changed = plan.trial_code_sha256()
    assert changed != before
    (fake / "robot" / "robot.urdf").write_text("<robot/>")
    assert plan.trial_code_sha256() != changed
    changed = plan.trial_code_sha256()
    (fake / "rates.py").write_text("x = 2\n")  # a base module the trials run at
    assert plan.trial_code_sha256() != changed
