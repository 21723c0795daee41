"""The robot file: the shipped MMO-700 + UR10e parses; every mistake names the file and the
field."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from proact.config_files import read_mapping_file
from proact.ros2.robot_file import (
    COMMAND_TOPICS,
    SENSOR_TOPICS,
    builtin_robot_file,
    load_robot_file,
    parse_robot_file,
    resolve_robot_file,
)

BASE = read_mapping_file(builtin_robot_file(), "robot file")


def _with(path: str, value, *, delete: bool = False) -> dict:
    data = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node[key]
    if delete:
        del node[last]
    else:
        node[last] = value
    return data


def test_the_shipped_robot_file_is_the_papers_robot():
    robot = resolve_robot_file("mmo700_ur10e")
    assert robot.joints[0] == "shoulder_pan_joint" and robot.joints[-1] == "wrist_3_joint"
    assert set(robot.topics) == set(SENSOR_TOPICS + COMMAND_TOPICS)
    assert robot.topics["arm_command"].name == "/forward_velocity_controller/commands"
    assert robot.topics["arm_command"].msg_type == "std_msgs/msg/Float64MultiArray"
    assert robot.topics["base_command"].name == "/cmd_vel"
    assert (
        robot.topics["joint_states"].rate_hz == 500
        and robot.topics["joint_states"].reliability == "best_effort"
    )
    assert (robot.frames.world, robot.frames.odom, robot.frames.base) == (
        "map",
        "odom",
        "base_link",
    )
    assert robot.frames.T_ft_ee[2, 3] == pytest.approx(0.125) and not robot.frames.ft_is_ee
    assert robot.limits.u_max[6:] == (0.8, 0.8, 1.5)
    assert robot.limits.max_age_s["joint_states"] > 0 and robot.control_dt == pytest.approx(0.002)
    assert load_robot_file(builtin_robot_file()) == robot


def test_the_ee_offset_matches_the_robot_model():
    from proact.robot.model import RobotModel

    robot = resolve_robot_file("mmo700_ur10e")
    np.testing.assert_allclose(robot.frames.T_ft_ee, RobotModel().T_tool0_ee, atol=1e-9)


@pytest.mark.parametrize(
    "path,value,delete,message",
    [
        ("topics.wrench", None, True, "robot.yaml: topics.wrench: missing"),
        (
            "limits.max_age_s.joint_states",
            -1,
            False,
            "robot.yaml: limits.max_age_s.joint_states: must be > 0, got -1",
        ),
        ("limits.max_age_s.odometry", None, True, "robot.yaml: limits.max_age_s.odometry: missing"),
        ("limits.max_age_s.odom", 0.1, False, "robot.yaml: limits.max_age_s.odom: unknown key"),
        (
            "topics.joint_states.name",
            "joint_states",
            False,
            "robot.yaml: topics.joint_states.name: expected an absolute",
        ),
        (
            "topics.odometry.reliability",
            "sometimes",
            False,
            "robot.yaml: topics.odometry.reliability: must be one of",
        ),
        (
            "topics.odometry.depth",
            0,
            False,
            "robot.yaml: topics.odometry.depth: must be an integer >= 1",
        ),
        (
            "topics.wrench.type",
            "geometry_msgs/msg/Wrench",
            False,
            "robot.yaml: topics.wrench.type: the bridge reads",
        ),
        (
            "topics.mocap_object.rate_hz",
            None,
            True,
            "robot.yaml: topics.mocap_object.rate_hz: missing",
        ),
        (
            "topics.base_command.name",
            "/odom",
            False,
            "robot.yaml: topics.base_command.name: '/odom' is also topics.odometry",
        ),
        ("joints", ["a", "b"], False, "robot.yaml: joints: expected the 6 arm joint names"),
        (
            "joints",
            ["a", "a", "b", "c", "d", "e"],
            False,
            "robot.yaml: joints: names must be distinct",
        ),
        (
            "domain_id",
            300,
            False,
            "robot.yaml: domain_id: must be an integer DDS domain id in 0..232",
        ),
        (
            "limits.joint_velocity_rad_s",
            [1, 1, 1, 1, 1, 0],
            False,
            "robot.yaml: limits.joint_velocity_rad_s[5]: must be > 0",
        ),
        (
            "limits.base_velocity.wz_rad_s",
            "fast",
            False,
            "robot.yaml: limits.base_velocity.wz_rad_s: must be a finite number",
        ),
        ("frames.ft_sensor", "", False, "robot.yaml: frames.ft_sensor: must be a non-empty string"),
        (
            "frames.ee_in_ft_sensor.quat_xyzw",
            [0, 0, 0, 0],
            False,
            "robot.yaml: frames.ee_in_ft_sensor.quat_xyzw: must be a unit",
        ),
        ("ft_zero_s", -0.5, False, "robot.yaml: ft_zero_s: must be >= 0, got -0.5"),
        ("colour", "red", False, "robot.yaml: colour: unknown key"),
    ],
)
def test_errors_name_the_file_and_the_field(path, value, delete, message):
    with pytest.raises(ValueError) as info:
        parse_robot_file(_with(path, value, delete=delete), source="robot.yaml")
    assert str(info.value).startswith(message), str(info.value)


def test_a_file_on_disk_names_its_path(tmp_path):
    path = tmp_path / "my_robot.yaml"
    path.write_text(yaml.safe_dump(_with("limits.command_timeout_s", 0)))
    with pytest.raises(
        ValueError, match=r"my_robot\.yaml: limits\.command_timeout_s: must be > 0, got 0"
    ):
        resolve_robot_file(path)
    with pytest.raises(FileNotFoundError, match="shipped"):
        resolve_robot_file("no_such_robot")


def test_a_rotated_sensor_mount_gives_a_rotation():
    robot = parse_robot_file(
        _with("frames.ee_in_ft_sensor", {"xyz": [0, 0, 0.1], "quat_xyzw": [0, 0, 1, 0]})
    )
    np.testing.assert_allclose(robot.frames.T_ft_ee[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)


def test_proact_robot_topics_prints_the_table(capsys):
    import json

    from proact.cli import main

    assert main(["robot", "topics", "--robot", "mmo700_ur10e", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = {r["role"]: r for r in out["topics"]}
    assert rows["arm_command"]["dds_topic"] == "rt/forward_velocity_controller/commands"
    assert rows["odometry"]["type"] == "nav_msgs/msg/Odometry" and out["domain_id"] == 0
