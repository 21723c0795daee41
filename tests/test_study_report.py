"""The pilot study's run report and figures (proact.study.report, proact.study.study_figures)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from proact.sim.objects import object_preset
from proact.sim.trial_log import COLUMN_GROUPS, COLUMNS, TrialLog, write_trial_log
from proact.study.metrics import records_from_logs
from proact.study.report import (
    package_versions,
    write_report,
)
from proact.study.study_figures import (
    choose_snapshot_trials,
    failure_point,
    load_views,
    sample_at,
    snapshot_times,
)
from proact.study.table import CONTROLLERS, summarize
from proact.workspace import builtin_workspace

WS = builtin_workspace("evaluation")
OBJ = object_preset("container")
FOOTPRINT = [[0.495, -0.325], [0.495, 0.325], [-0.495, 0.325], [-0.495, -0.325]]
SPEED = {"Compliance-only": 0.40, "MPC": 0.45, "PROACT": 0.50}  # m/s cruise


def _put(data: np.ndarray, group: str, block: np.ndarray) -> None:
    data[:, [COLUMNS.index(c) for c in COLUMN_GROUPS[group]]] = block


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    z = np.zeros_like(yaw)
    return np.column_stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)])


def synthetic_log(
    trial_id: str,
    user: str,
    controller: str,
    configuration: str,
    *,
    speed: float,
    fail_at: float | None = None,
    outcome: str = "collision",
    rate_hz: float = 100.0,
) -> TrialLog:
    """An episode log whose object follows the evaluation layout's reference path: at rest for
    0.3 s, a 1 s ramp to `speed`, the goal at the path's end (or a failure at `fail_at`); the
    robot at the front end (robot_ahead) or the back end, the person at the other."""
    route = np.asarray(WS.reference_path, dtype=float)
    seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
    s_route = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s_route[-1])
    t_goal = 0.3 + 0.5 + (length - 0.5 * speed) / speed  # rest, ramp (covers speed/2), cruise
    t_end = t_goal if fail_at is None else fail_at
    t = np.arange(0.0, t_end + 1e-9, 1.0 / rate_hz)
    ramp = np.clip((t - 0.3) / 1.0, 0.0, 1.0)
    v = speed * ramp
    s = np.minimum(np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))]), length)
    x, y = np.interp(s, s_route, route[:, 0]), np.interp(s, s_route, route[:, 1])
    k = np.clip(np.searchsorted(s_route, s, side="right") - 1, 0, len(seg) - 1)
    d = np.diff(route, axis=0)[k]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    heading = np.column_stack([np.cos(yaw), np.sin(yaw)])
    n = t.size
    data = np.zeros((n, len(COLUMNS)))
    _put(data, "t", t[:, None])
    _put(data, "pose7", np.column_stack([x, y, np.full(n, 0.95), _yaw_quat(yaw)]))
    _put(data, "twist_obj_body", np.column_stack([v, np.zeros((n, 5))]))
    sign = 1.0 if configuration == "robot_ahead" else -1.0  # the robot's end of the object
    cup = np.column_stack([x, y]) + sign * 0.5 * OBJ.size[0] * heading
    base = cup + sign * 0.8 * heading
    _put(
        data,
        "ee_pose7",
        np.column_stack([cup, np.full(n, 0.95), _yaw_quat(yaw + (math.pi if sign > 0 else 0.0))]),
    )
    _put(data, "twist_ee_body", np.column_stack([v, np.zeros((n, 5))]))
    rng = np.random.default_rng(abs(hash(trial_id)) % 2**32)
    wrench = np.column_stack(
        [
            np.full(n, 8.0 + 20 * (0.5 - speed)),
            rng.normal(0, 0.4, (n, 2)),
            np.full(n, 2.0),
            rng.normal(0, 0.02, (n, 2)),
        ]
    )
    _put(data, "wrench_ee", wrench)
    _put(data, "wrench_ee_true", wrench)
    _put(data, "base_pose", np.column_stack([base, yaw + (math.pi if sign > 0 else 0.0)]))
    _put(data, "base_pose_odom", np.column_stack([base, yaw]))
    _put(data, "person_xy", np.column_stack([x, y]) - sign * (0.5 * OBJ.size[0] + 0.35) * heading)
    _put(data, "grasp", np.column_stack([np.full(n, 0.1), np.ones(n)]))
    if fail_at is None:
        events = [{"t": float(t[-1]), "kind": "goal", "detail": ""}]
        termination, completion = "goal", float(t[-1])
    else:
        events = [{"t": float(t[-1]), "kind": outcome, "detail": "synthetic"}]
        termination, completion = outcome, None
    meta = {
        "trial_id": trial_id,
        "layout": WS.name,
        "workspace": WS.to_dict(),
        "reference_route": route.tolist(),
        "person": {"person_id": user, "body_radius": 0.22},
        "configuration": configuration,
        "seed": 0,
        "controller": controller,
        "object": OBJ.to_dict(),
        "log_rate_hz": rate_hz,
        "robot_footprint_base": FOOTPRINT,
        "events": events,
        "termination": termination,
        "outcome": termination,
        "completion_time_s": completion,
        "duration_s": float(t[-1]),
    }
    return TrialLog(data=data, meta=meta)


FAILED = {
    "u2-MPC-robot_behind-1": ("grasp_loss", 4.0),
    "u1-PROACT-robot_ahead-0": ("collision", 6.0),
}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """2 users x 3 controllers x 2 configurations x 2 trials, two failures; logs outside the run."""
    folder = tmp_path_factory.mktemp("logs")
    paths = {}
    for user_i, user in enumerate(("u1", "u2")):
        for ctrl in CONTROLLERS:
            for cfg in ("robot_ahead", "robot_behind"):
                for rep in range(2):
                    tid = f"{user}-{ctrl}-{cfg}-{rep}"
                    outcome, fail_at = FAILED.get(tid, (None, None))
                    log = synthetic_log(
                        tid,
                        user,
                        ctrl,
                        cfg,
                        speed=SPEED[ctrl] * (1 + 0.05 * user_i + 0.02 * rep),
                        fail_at=fail_at,
                        outcome=outcome or "collision",
                    )
                    write_trial_log(folder / f"{tid}.parquet", log)
                    paths[tid] = folder / f"{tid}.parquet"
    records = records_from_logs(paths.values())
    records["failure"] = [
        "grasp_loss: synthetic at 4.00 s" if t == "u2-MPC-robot_behind-1" else ""
        for t in records["trial"]
    ]
    return records, paths


def png_ok(path, min_size=(400, 300)) -> tuple[int, int]:
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] >= min_size[0] and im.size[1] >= min_size[1]
        assert np.asarray(im.convert("L")).std() > 10  # something is drawn
        return im.size


def no_temp_files(run) -> None:
    assert not [p for p in run.rglob("*") if p.name.endswith(".tmp")]


def test_full_report(study, tmp_path) -> None:
    records, paths = study
    run = tmp_path / "run"
    settings = {
        "title": "Pilot study (test)",
        "users": 2,
        "layout": "evaluation",
        "out": tmp_path / "x",
    }
    report = write_report(run, records, settings=settings, log_paths=paths, seed=1234)
    assert report == run / "report.md"
    text = report.read_text()
    assert text.startswith("# Pilot study (test)\n")
    assert "24 trials: 2 user(s) (u1, u2)" in text and "22 reached the goal, 2 failed" in text
    # Table I overall and by configuration, the relative changes
    assert "| Algorithm | Success Rate ↑ | Time (s) ↓" in text
    assert (
        "| Compliance-only | 8/8 |" in text
        and "| MPC | 7/8 |" in text
        and "| PROACT | 7/8 |" in text
    )
    assert "| robot_behind | MPC | 3/4 |" in text
    assert "| PROACT vs Compliance-only |" in text and "| PROACT vs MPC |" in text
    assert "| Compliance-only | 36/36 | 20.1 (2.2) |" in text  # the paper's table for comparison
    # tests, overall and per configuration
    assert "## Significance tests" in text and "Starting configuration `robot_ahead`" in text
    assert "| time_s | friedman | Compliance-only / MPC / PROACT | 2 |" in text
    assert "| avg_force | wilcoxon | PROACT vs MPC |" in text
    # calibration: the simulated Compliance-only and MPC mean times against 20.1 s and 18.8 s
    s = summarize(records).set_index("controller")
    for ctrl, paper_t in (("Compliance-only", 20.1), ("MPC", 18.8)):
        mean_t = s.at[ctrl, "time_s_mean"]
        assert (
            f"| {ctrl} | Time (s) ↓ | {paper_t:.1f} | {mean_t:.1f} | "
            f"{100 * (mean_t - paper_t) / paper_t:+.1f} % |" in text
        )
    # failed trials with their outcomes and links to their logs
    t_fail = records.set_index("trial").at[
        "u2-MPC-robot_behind-1", "time_s"
    ]  # from first motion to the failure
    assert 3.0 < t_fail < 4.0
    assert (
        "| u2 | MPC | robot_behind | "
        "[u2-MPC-robot_behind-1](trials/u2-MPC-robot_behind-1.parquet) | grasp_loss | "
        f"{t_fail:.1f} | grasp_loss: synthetic at 4.00 s |" in text
    )
    assert "[u1-PROACT-robot_ahead-0](trials/u1-PROACT-robot_ahead-0.parquet) | collision |" in text
    # failures by attributed body; the synthetic collision event has no attribution, as an old log's
    assert "## Failures by attributed body" in text
    assert (
        "| Controller | Configuration | Trials | Failed | Base | Arm | Object, robot end | "
        "Object, person end | "
        "Person | Unattributed | Grasp loss | Timeout | Robot-caused |" in text
    )
    assert "| PROACT | robot_ahead | 4 | 1 | 0 | 0 | 0 | 0 | 0 | 1 | 0 | 0 | 0 |" in text
    assert "| MPC | robot_behind | 4 | 1 | 0 | 0 | 0 | 0 | 0 | 0 | 1 | 0 | 0 |" in text
    assert "**0 of 1 collision(s) robot-attributed**" in text and "1 unattributed" in text
    # where the time goes (proact.study.route_time): one row per configuration and controller
    section = text.split("## Where the time goes")[1].split("\n## ")[0]
    assert "| Configuration | Algorithm | Trials |" in section and "base at a wall (s)" in section
    assert section.count("| robot_ahead |") == 3 and section.count("| robot_behind |") == 3
    assert "![where the time goes](figures/route_time.png)" in section
    png_ok(run / "figures" / "route_time.png")
    # settings, versions, seed
    assert '"layout": "evaluation"' in text and f'"out": "{tmp_path / "x"}"' in text
    versions = package_versions()
    for name in ("proact", "numpy", "mujoco", "torch", "pinocchio", "qpsolvers", "daqp"):
        assert f"| {name} | {versions[name]} |" in text
    assert versions["numpy"] == np.__version__
    assert "## Seed\n\n`1234`" in text and "Seed: 1234." in text
    # figures and logs
    for name in ("boxplots", "trajectories", "snapshots"):
        assert f"](figures/{name}.png)" in text
        assert (run / "figures" / f"{name}.png").stat().st_size > 20_000
    png_ok(run / "figures" / "boxplots.png")
    w, h = png_ok(run / "figures" / "trajectories.png")
    assert w > 2 * h  # three panels side by side
    w, h = png_ok(run / "figures" / "snapshots.png")
    assert 1.2 < w / h < 2.2  # 3 rows x 5 columns of square-ish cells
    copied = sorted(p.name for p in (run / "trials").glob("*.parquet"))
    assert copied == sorted(p.name for p in paths.values())
    assert "24 episode logs" in text and "[trials/](trials/)" in text
    assert "Notes" not in text  # nothing to warn about
    no_temp_files(run)


def test_logs_inside_the_run_are_linked_not_copied(study, tmp_path) -> None:
    records, paths = study
    run = tmp_path / "run"
    inside = {}
    for tid, p in list(paths.items())[:6]:
        dest = run / "logs" / p.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(p.read_bytes())
        inside[tid] = dest
    text = write_report(run, records, settings={}, log_paths=inside).read_text()
    assert not (run / "trials").exists()
    assert "6 episode logs" in text and "[logs/](logs/)" in text
    assert "18 of 24 trials have no log file." in text
    assert "Seed: not given." in text and "## Seed\n\nNot given." in text
    missing = [t for t in records["trial"] if t not in inside]
    assert all(f"`{t}`" in text for t in missing)
    assert (run / "figures" / "trajectories.png").is_file() and (
        run / "figures" / "snapshots.png"
    ).is_file()


def test_no_logs_skips_the_figures_that_need_them(study, tmp_path) -> None:
    records, _paths = study
    run = tmp_path / "run"
    for name in ("trajectories", "snapshots", "route_time"):  # an earlier report's, with logs
        (run / "figures").mkdir(parents=True, exist_ok=True)
        (run / "figures" / f"{name}.png").write_bytes(b"stale")
    text = write_report(run, records, settings={"seed": 5}, log_paths=None).read_text()
    assert "Trajectories and snapshots: **skipped**, no trial log available." in text
    assert "24 of 24 trials have no log file (no logs were given)." in text
    assert (
        not (run / "figures" / "trajectories.png").exists()
        and not (run / "figures" / "snapshots.png").exists()
        and not (run / "figures" / "route_time.png").exists()
    )
    png_ok(run / "figures" / "boxplots.png")
    assert "Seed: 5." in text  # from the settings
    no_temp_files(run)


def test_missing_controller_and_single_user(study, tmp_path) -> None:
    records, paths = study
    sub = records[(records["user"] == "u1") & (records["controller"] != "PROACT")]
    run = tmp_path / "run"
    text = write_report(
        run, sub, settings={}, log_paths={t: paths[t] for t in sub["trial"]}
    ).read_text()
    assert "No trials of PROACT" in text and "No relative changes: PROACT has no trials." in text
    assert "A single user (u1)" in text
    assert "| PROACT |" not in text.split("The paper's Table I")[0]
    tests = text.split("## Significance tests")[1].split("## Calibration")[0]
    assert (
        "| time_s | friedman | Compliance-only / MPC / PROACT | 0 |" in tests
    )  # one user: no Friedman
    assert "| time_s | wilcoxon | MPC vs Compliance-only | 1 | 0 | 1.000 | 1.000 |" in tests
    assert "no logged trial of PROACT for this user and configuration" in text
    w, h = png_ok(run / "figures" / "trajectories.png")
    assert w > 1.3 * h  # two panels
    w, h = png_ok(run / "figures" / "snapshots.png")
    assert w / h > 2.0  # two rows


def test_bad_input_is_rejected(study, tmp_path) -> None:
    records, paths = study
    with pytest.raises(ValueError, match="not in the records"):
        write_report(
            tmp_path / "r",
            records,
            settings={},
            log_paths={**paths, "nope": paths["u1-MPC-robot_ahead-0"]},
        )
    with pytest.raises(ValueError, match="settings"):
        write_report(tmp_path / "r", records, settings=[("a", 1)])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="missing column"):
        write_report(tmp_path / "r", records.drop(columns=["time_s"]), settings={})
    dup = records.copy()
    dup.loc[dup.index[dup["controller"] == "MPC"][0], "trial"] = dup["trial"].iloc[
        0
    ]  # another trial, same id
    with pytest.raises(ValueError, match="appears twice"):
        write_report(tmp_path / "r", dup, settings={}, log_paths=paths)
    assert not (tmp_path / "r" / "report.md").exists()


def test_snapshot_choice_and_times(study) -> None:
    records, paths = study
    choice = choose_snapshot_trials(records, list(paths))
    # u1 robot_ahead has a failed PROACT trial but still one success: every (user, cfg) scores 3,
    # the first in sorted order wins; the successful trial of (lower) median time per controller
    assert (choice.user, choice.configuration, choice.missing) == ("u1", "robot_ahead", ())
    assert list(choice.trials) == list(CONTROLLERS)
    assert choice.trials["PROACT"] == "u1-PROACT-robot_ahead-1"
    assert (
        choice.trials["MPC"] == "u1-MPC-robot_ahead-1"
    )  # the faster (shorter) of two: the lower median
    logged = [t for t in paths if not t.startswith("u1-PROACT")]
    assert choose_snapshot_trials(records, logged).user == "u2"
    assert choose_snapshot_trials(records, []) is None
    assert snapshot_times([14.2, 16.0, 18.0]) == [0.0, 3.5, 7.0, 10.5, 14.0]
    assert snapshot_times([14.2, 3.0], succeeded=[True, False]) == [0.0, 3.5, 7.0, 10.5, 14.0]
    assert snapshot_times([2.0, 3.0], succeeded=[False, False], n=4) == [0.0, 1.0, 2.0, 3.0]
    assert snapshot_times([0.3], n=3) == [0.0, 0.15, 0.3]
    with pytest.raises(ValueError, match="durations"):
        snapshot_times([])


def test_sample_at_and_failure_point(study) -> None:
    _, paths = study
    views = load_views({t: paths[t] for t in ("u1-PROACT-robot_ahead-0", "u1-MPC-robot_ahead-0")})
    ok = views["u1-MPC-robot_ahead-0"]
    assert sample_at(ok, 0.0) == 0 and sample_at(ok, -1.0) == 0
    assert ok.t[sample_at(ok, 3.5)] == pytest.approx(3.5) and ok.t[
        sample_at(ok, 3.504)
    ] == pytest.approx(3.5)
    assert sample_at(ok, 1e3) == len(ok.t) - 1
    failed = views["u1-PROACT-robot_ahead-0"]
    k = sample_at(failed, 6.0)
    assert failure_point(failed) == (failed.pose7[k, 0], failed.pose7[k, 1])


def test_report_of_real_episode_logs(tmp_path) -> None:
    """Logs of the simulator itself (short episodes, zero command: timeouts)."""
    from proact.sim.episode import Episode, run_episode
    from proact.sim.person_params import PersonParams

    paths = {}
    for ctrl, cfg in (("Compliance-only", "robot_ahead"), ("MPC", "robot_behind")):
        ep = Episode(
            WS,
            PersonParams(),
            cfg,
            seed=3,
            max_time_s=1.0,
            controller_name=ctrl,
            trial_id=f"ep-{ctrl}",
        )
        log = run_episode(ep, lambda obs: np.zeros(9))
        paths[log.trial_id] = tmp_path / f"{log.trial_id}.parquet"
        write_trial_log(paths[log.trial_id], log)
    records = records_from_logs(paths.values())
    assert not records["success"].any()
    run = tmp_path / "run"
    text = write_report(
        run, records, settings={"max_time_s": 1.0}, log_paths=paths, seed=3
    ).read_text()
    assert "All 2 trials failed: there are no continuous metrics, only success rates." in text
    assert "No trials of PROACT" in text and "No relative changes: PROACT has no trials." in text
    assert "| Compliance-only | 0/1 | n/a |" in text
    assert "| Compliance-only | Success | 36/36 | 0/1 | – | >= 1/1 (35/36) | **no** |" in text
    assert text.count("| timeout |") == 2  # the failed trials with their outcome
    assert "Not available: no successful trial with a robot log." in text
    assert "| Metric | Test |" not in text and "No test could be computed" in text
    png_ok(run / "figures" / "trajectories.png")
    png_ok(run / "figures" / "snapshots.png")
