"""The bridge against the simulator over DDS on loopback: a closed-loop trial reaches the goal as
in-process, the watchdog stops the robot on stale or NaN data, every exit sends zero.

Each test uses its own DDS domain (loopback only, so parallel runs do not see each other). The
lockstep tests are deterministic (sim time); the real-time one allows for a loaded machine."""

from __future__ import annotations

import copy
import itertools
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("cyclonedds")

from proact.config_files import read_mapping_file
from proact.ros2.interface import DdsRobotInterface
from proact.ros2.robot_cli import build_controller, build_episode
from proact.ros2.robot_file import builtin_robot_file, parse_robot_file
from proact.ros2.run import robot_trial_log, run_robot_trial
from proact.ros2.sim_server import Fault, SimServer
from proact.workspace import parse_workspace

SHORT = {
    "name": "short_corridor",
    "clearance": 0.45,
    "boundary": {"rectangle": {"xmin": 0.0, "ymin": 0.0, "xmax": 6.0, "ymax": 3.0}},
    "start": {"x": 1.5, "y": 1.5, "yaw_deg": 0.0},
    "goal": {"x": 3.0, "y": 1.5, "yaw_deg": 0.0},
}
_IDS = itertools.count()


def _domain() -> int:
    """A DDS domain of this test's own: 30 per pytest-xdist worker (100..219), none reused in a
    process (participants of earlier tests may linger until collected)."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:] or 0) % 4
    return 100 + 30 * worker + next(_IDS) % 30


def _robot_data(**changes) -> dict:
    """The shipped robot file with odometry every tick (the simulator's odometry is per tick, so
    the in-process and the DDS trial see the same data), no F/T re-zeroing, a fresh domain."""
    data = copy.deepcopy(read_mapping_file(builtin_robot_file(), "robot file"))
    data["topics"]["odometry"]["rate_hz"] = 500
    data["ft_zero_s"] = 0.0
    data["domain_id"] = _domain()
    for key, value in changes.items():
        node = data
        *parents, last = key.split(".")
        for k in parents:
            node = node[k]
        node[last] = value
    return data


@pytest.fixture(scope="module")
def workspace():
    return parse_workspace(SHORT, source="test layout")


def _serve_in_thread(server: SimServer) -> tuple[threading.Thread, dict, threading.Event]:
    out: dict = {}
    stop = threading.Event()
    th = threading.Thread(target=lambda: out.update(server.run(stop)), daemon=True)
    th.start()
    return th, out, stop


def _executed_zero(server: SimServer, timeout_s: float = 10.0) -> bool:
    """Wait until the simulator has executed a zero command (it may lag behind the run)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if server.stats.ticks > 0 and all(v == 0.0 for v in server.last_u):
            return True
        time.sleep(0.01)
    return False


def test_nan_from_the_ft_sensor_stops_the_robot_at_once(workspace):
    """Lockstep: from t = 0.6 s the wrench carries NaN; the loop stops at that tick, without
    waiting for a good wrench (the simulator gives up after 2 s without commands: it must not
    have to)."""
    robot = parse_robot_file(_robot_data(), "test robot")
    episode = build_episode(robot, workspace, "robot_ahead", "container", 3, 5.0)
    server = SimServer(
        robot,
        episode,
        lockstep=True,
        loopback=True,
        faults=(Fault("wrench", 0.6, "nan"),),
        lockstep_timeout_s=2.0,
    )
    bridge = DdsRobotInterface(robot, loopback=True)
    th, out, stop = _serve_in_thread(server)
    try:
        res = run_robot_trial(
            bridge,
            build_controller("Compliance-only", workspace),
            workspace,
            duration_s=5.0,
            lockstep=True,
            lockstep_timeout_s=2.0,
        )
        executed_zero = _executed_zero(server)
    finally:
        stop.set()
        th.join(10)
    assert res.termination == "watchdog"
    assert "wrench" in res.reason and "non-finite" in res.reason
    assert res.duration_s == pytest.approx(
        0.598, abs=1e-9
    )  # the last good observation: 2 ms before the NaN
    assert res.zero_sent >= 1 and res.zero_acked and np.all(bridge.last_command == 0.0)
    assert executed_zero, (server.last_u, server.stats, out.get("end"))
    assert (
        out["end"] != "no_commands" or out["events"][-1]["t"] > 0.6
    )  # the stop came at once, not after a wait
    u_log = episode.log().group("u")
    assert any(np.any(row != 0.0) for row in u_log)  # it was moving before


def test_stale_motion_capture_trips_the_watchdog_at_its_age(workspace):
    """Lockstep (sensor time): the object's mocap stops at 0.5 s; the watchdog trips on the
    first tick its age exceeds limits.max_age_s.mocap_object (0.1 s)."""
    robot = parse_robot_file(_robot_data(), "test robot")
    episode = build_episode(robot, workspace, "robot_ahead", "container", 4, 5.0)
    server = SimServer(
        robot, episode, lockstep=True, loopback=True, faults=(Fault("mocap_object", 0.5, "stop"),)
    )
    bridge = DdsRobotInterface(robot, loopback=True)
    th, _out, stop = _serve_in_thread(server)
    try:
        res = run_robot_trial(
            bridge,
            build_controller("Compliance-only", workspace),
            workspace,
            duration_s=5.0,
            lockstep=True,
        )
    finally:
        stop.set()
        th.join(10)
    assert (
        res.termination == "watchdog" and "mocap_object" in res.reason and "max_age_s" in res.reason
    )
    last_capture = (bridge.streams["mocap_object"].stamp_ns - bridge.t0_ns) / 1e9
    assert last_capture < 0.5
    trip_t = (bridge.streams["joint_states"].stamp_ns - bridge.t0_ns) / 1e9
    assert 0.1 < trip_t - last_capture <= 0.1 + robot.control_dt + 1e-9
    assert np.all(bridge.last_command == 0.0)


def test_an_exception_in_the_loop_sends_zero_and_is_raised(workspace):
    robot = parse_robot_file(_robot_data(), "test robot")
    episode = build_episode(robot, workspace, "robot_ahead", "container", 5, 5.0)
    server = SimServer(robot, episode, lockstep=True, loopback=True)
    bridge = DdsRobotInterface(robot, loopback=True)
    controller = build_controller("Compliance-only", workspace)
    calls = {"n": 0}
    real_step = controller.step

    def failing_step(obs):
        calls["n"] += 1
        if calls["n"] == 50:
            raise RuntimeError("injected")
        return real_step(obs)

    controller.step = failing_step
    th, _out, stop = _serve_in_thread(server)
    try:
        with pytest.raises(RuntimeError, match="injected"):
            run_robot_trial(bridge, controller, workspace, duration_s=5.0, lockstep=True)
        executed_zero = _executed_zero(server)
    finally:
        stop.set()
        th.join(10)
    assert np.all(bridge.last_command == 0.0)
    assert executed_zero


def test_a_stop_request_ends_the_run_with_zero(workspace):
    robot = parse_robot_file(_robot_data(), "test robot")
    episode = build_episode(robot, workspace, "robot_ahead", "container", 6, 5.0)
    server = SimServer(robot, episode, lockstep=True, loopback=True)
    bridge = DdsRobotInterface(robot, loopback=True)
    th, _out, stop_sim = _serve_in_thread(server)
    stop = threading.Event()
    timer = threading.Timer(1.5, stop.set)  # as SIGINT would (`stop_on_signals`)
    timer.start()
    try:
        res = run_robot_trial(
            bridge,
            build_controller("Compliance-only", workspace),
            workspace,
            duration_s=30.0,
            lockstep=True,
            stop=stop,
        )
        executed_zero = _executed_zero(server)
    finally:
        timer.cancel()
        stop_sim.set()
        th.join(10)
    assert res.termination == "interrupted" and res.zero_sent >= 1
    assert executed_zero


def _sim_subprocess(
    robot_path: Path, layout_path: Path, log_path: Path, *extra: str
) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-c",
        "import sys; from proact.cli import main; sys.exit(main())",
        "robot",
        "sim",
        "--robot",
        str(robot_path),
        "--layout",
        str(layout_path),
        "--loopback",
        "--seed",
        "1",
        "--max-time",
        "20",
        "--log",
        str(log_path),
        "--json",
        *extra,
    ]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_a_trial_over_dds_has_the_outcome_of_the_in_process_trial(workspace, tmp_path):
    """`proact robot sim --lockstep` in another process, the study's Compliance-only controller
    here: the simulator reaches the goal at the same tick as the same trial run in-process."""
    from proact.sim.trial_log import read_trial_log
    from proact.study.trial import drive_episode

    robot_path, layout_path = tmp_path / "robot.yaml", tmp_path / "layout.yaml"
    robot_path.write_text(yaml.safe_dump(_robot_data()))
    layout_path.write_text(yaml.safe_dump(SHORT))
    robot = parse_robot_file(read_mapping_file(robot_path, "robot file"), str(robot_path))
    proc = _sim_subprocess(
        robot_path, layout_path, tmp_path / "sim.parquet", "--lockstep", "--lockstep-timeout", "20"
    )
    try:
        # meanwhile, the reference: the same episode and controller in-process
        episode = build_episode(robot, workspace, "robot_ahead", "container", 1, 20.0)
        drive_episode(episode, build_controller("Compliance-only", workspace))
        assert episode.termination == "goal"
        t_in = next(e.t for e in episode.events if e.kind == "goal")

        bridge = DdsRobotInterface(robot, loopback=True)
        controller = build_controller("Compliance-only", workspace)
        res = run_robot_trial(
            bridge,
            controller,
            workspace,
            duration_s=20.0,
            lockstep=True,
            lockstep_timeout_s=1.0,
            wait_timeout_s=20.0,
            stop_at_goal=False,
        )
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    summary = json.loads(out)
    assert summary["termination"] == "goal"
    assert summary["completion_time_s"] == pytest.approx(t_in, abs=1e-9)  # lockstep: the same trial
    # the run saw the simulator end (its data stopped) and stopped the robot
    assert res.termination == "watchdog" and "no new message" in res.reason
    assert (
        res.completion_time_s is not None and abs(res.completion_time_s - t_in) < 0.2
    )  # its own goal test
    sim_log = read_trial_log(tmp_path / "sim.parquet")
    assert sim_log.meta["termination"] == "goal"
    # the run's log is a study log: the metrics read it
    from proact.study.metrics import compute_metrics

    meta = {
        "trial_id": "dds",
        "layout": workspace.name,
        "workspace": workspace.to_dict(),
        "person": {"person_id": "p"},
        "configuration": "robot_ahead",
        "controller": "Compliance-only",
        "events": [],
    }
    run_log = robot_trial_log(res, controller, workspace, meta)
    assert (
        run_log.meta["termination"] == "watchdog"
        and "person_xy" in run_log.meta["unmeasured_columns"]
    )
    # the logged object speed (encoders through the grasp) follows the simulator's true one
    t_sim, v_sim = sim_log.t, np.linalg.norm(sim_log.group("twist_obj_body")[:, :2], axis=1)
    v_run = np.interp(
        t_sim, run_log.t, np.linalg.norm(run_log.group("twist_obj_body")[:, :2], axis=1)
    )
    assert np.max(np.abs(v_run - v_sim)[t_sim < t_in - 0.1]) < 0.1
    m = compute_metrics(
        run_log.t,
        run_log.pose7,
        run_log.group("twist_obj_body"),
        run_log.group("wrench_ee"),
        run_log.group("twist_ee_body"),
        "goal",
        t_goal=res.completion_time_s,
    )
    assert m.time_s > 0


def test_the_real_time_simulator_stops_without_commands_and_the_watchdog_sees_lost_joint_states(
    workspace, tmp_path
):
    """Real time, two processes: joint states stop at 1.0 s; the loop stops the robot within
    the configured age (plus a tick and this machine's scheduling slack); then the simulator,
    left without commands, zeroes the robot itself after limits.command_timeout_s."""
    robot_path, layout_path = tmp_path / "robot.yaml", tmp_path / "layout.yaml"
    data = _robot_data(
        **{
            "limits.max_age_s.joint_states": 0.05,
            "limits.max_age_s.wrench": 0.1,
            "limits.max_age_s.odometry": 0.1,
        }
    )
    robot_path.write_text(yaml.safe_dump(data))
    layout_path.write_text(yaml.safe_dump(SHORT))
    robot = parse_robot_file(data, str(robot_path))
    bridge = DdsRobotInterface(robot, loopback=True)
    proc = _sim_subprocess(
        robot_path,
        layout_path,
        tmp_path / "sim.parquet",
        "--fault",
        "joint_states:1.0:stop",
        "--max-time",
        "2.5",
    )
    try:
        res = run_robot_trial(
            bridge,
            build_controller("Compliance-only", workspace),
            workspace,
            duration_s=10.0,
            wait_timeout_s=30.0,
        )
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    assert res.termination == "watchdog" and "joint_states" in res.reason, res.reason
    age = res.watchdog_wall_s - bridge.streams["joint_states"].recv_s
    assert 0.05 < age < 0.05 + 0.1, (
        age
    )  # the configured 50 ms, plus a tick and this shared machine's slack (< 100 ms)
    summary = json.loads(out)
    assert summary["command_timeouts"] >= 1
    assert any(e["kind"] == "command_timeout" for e in summary["events"])
    from proact.sim.trial_log import read_trial_log

    u = read_trial_log(tmp_path / "sim.parquet").group("u")
    assert np.all(u[-1] == 0.0)


@pytest.mark.slow
def test_sigint_ends_proact_robot_run_with_zero_and_a_log(workspace, tmp_path):
    """`proact robot run` in a child process, the simulator (lockstep) here: SIGINT → the loop
    ends, zero commands reach the robot, the trial log (study format) is written."""
    import signal

    from proact.sim.trial_log import read_trial_log

    data = _robot_data()
    robot_path, layout_path, log_path = (
        tmp_path / "robot.yaml",
        tmp_path / "layout.yaml",
        tmp_path / "run.parquet",
    )
    robot_path.write_text(yaml.safe_dump(data))
    layout_path.write_text(yaml.safe_dump(SHORT))
    robot = parse_robot_file(data, str(robot_path))
    episode = build_episode(robot, workspace, "robot_ahead", "container", 7, 20.0)
    server = SimServer(robot, episode, lockstep=True, loopback=True, lockstep_timeout_s=30.0)
    th, _out, stop = _serve_in_thread(server)
    cmd = [
        sys.executable,
        "-c",
        "import sys; from proact.cli import main; sys.exit(main())",
        "robot",
        "run",
        "--robot",
        str(robot_path),
        "--layout",
        str(layout_path),
        "--loopback",
        "--lockstep",
        "--controller",
        "Compliance-only",
        "--duration",
        "20",
        "--log",
        str(log_path),
        "--json",
        "--wait",
        "30",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        while server.stats.commands < 200 and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
        assert server.stats.commands >= 200, (
            proc.stderr.read() if proc.poll() is not None else "no commands"
        )
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
        executed_zero = _executed_zero(server)
    finally:
        if proc.poll() is None:
            proc.kill()
        stop.set()
        th.join(10)
    assert proc.returncode == 3, stderr[-2000:]  # not a scored trial
    summary = json.loads(stdout)
    assert summary["termination"] == "interrupted" and summary["zero_commands_sent"] >= 1
    assert executed_zero  # the robot was commanded zero last
    log = read_trial_log(log_path)
    assert log.meta["termination"] == "interrupted" and log.meta["controller"] == "Compliance-only"
    assert log.meta["bridge"]["lockstep"] is True and len(log) > 10
    np.testing.assert_allclose(log.t[-1], summary["duration_s"], atol=1e-3)
