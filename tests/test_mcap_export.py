"""Trial logs as ROS 2 bags (proact.ros2.mcap_export, `proact log export --mcap`): read back with
rosbags' own reader and deserializer, topics, types, counts and values equal the log's."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from proact.cli import main as cli_main
from proact.data.trial import Trial, read_trial, write_trial
from proact.robot.urdf import ARM_JOINTS
from proact.ros2.mcap_export import DYAD_TOPICS, TOPICS, export_mcap
from proact.sim.trial_log import COLUMN_GROUPS, COLUMNS, TrialLog, read_trial_log, write_trial_log

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
N_ROWS = 12
DT_LOG = 0.01  # 100 Hz, as the study logs
DT_CONTROL = 0.002


def _unit_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def synthetic_log() -> TrialLog:
    """A log with every column distinct and known, plus the metadata the export maps."""
    rng = np.random.default_rng(7)
    data = rng.normal(size=(N_ROWS, len(COLUMNS)))
    col = {name: i for i, name in enumerate(COLUMNS)}
    data[:, col["t"]] = np.arange(N_ROWS) * DT_LOG
    for group in ("pose7", "ee_pose7"):
        names = COLUMN_GROUPS[group]
        data[:, [col[n] for n in names[3:]]] = _unit_quats(rng, N_ROWS)
    data[:, col["grasp_attached"]] = (np.arange(N_ROWS) < 9).astype(float)
    data[0, [col[n] for n in COLUMN_GROUPS["u"]]] = 0.0  # row 0: no command yet
    meta = {
        "trial_id": "synthetic",
        "layout": "evaluation",
        "configuration": "robot_ahead",
        "controller": "PROACT",
        "outcome": "success",
        "control_rate_hz": 500.0,
        "log_rate_hz": 100.0,
        "events": [{"t": 0.05, "kind": "collision", "detail": "robot-wall"}],
        "controller_info": {
            "nominal_trace": {
                "t": [0.0, 0.05, 0.1],
                "twist_obj": rng.normal(size=(3, 6)).round(6).tolist(),
            },
            "events": [{"t": 0.1, "kind": "stale_prediction", "detail": "160 ms"}],
        },
    }
    return TrialLog(data=data, meta=meta)


def read_bag(path) -> tuple[dict[str, str], dict[str, list[tuple[int, object]]]]:
    """{topic: msgtype} and {topic: [(bag time ns, message), ...]} in bag order."""
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        msgs: dict[str, list[tuple[int, object]]] = {t: [] for t in types}
        for conn, ns, raw in reader.messages():
            msgs[conn.topic].append((ns, TYPESTORE.deserialize_cdr(raw, conn.msgtype)))
    return types, msgs


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def pose7_of(p) -> np.ndarray:
    return np.array(
        [
            p.position.x,
            p.position.y,
            p.position.z,
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            p.orientation.w,
        ]
    )


def vec6(a, b) -> np.ndarray:
    return np.array([a.x, a.y, a.z, b.x, b.y, b.z])


def tf_matrix(tr) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    r = tr.transform.rotation
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    m[:3, 3] = [tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z]
    return m


def planar_matrix(x: float, y: float, yaw: float) -> np.ndarray:
    m = np.eye(4)
    m[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    m[:2, 3] = [x, y]
    return m


def test_an_episode_log_becomes_a_bag_of_standard_messages_equal_to_the_log(tmp_path) -> None:
    log = synthetic_log()
    src = tmp_path / "trial.parquet"
    write_trial_log(src, log)
    log = read_trial_log(src)
    summary = export_mcap(src)
    assert (
        summary.out == tmp_path / "trial.mcap"
        and summary.out.is_file()
        and summary.kind == "episode"
    )
    types, msgs = read_bag(summary.out)

    assert types == {s.topic: s.msgtype for s in TOPICS}
    per_row = {s.topic for s in TOPICS if s.rate == "per row"}
    for topic in per_row:
        assert len(msgs[topic]) == N_ROWS, topic
    assert len(msgs["/forward_velocity_controller/commands"]) == len(msgs["/cmd_vel"]) == N_ROWS - 1
    assert len(msgs["/controller/nominal_twist"]) == 3 and len(msgs["/events"]) == 2
    assert summary.counts == {t: len(m) for t, m in msgs.items()}

    t = log.t
    g = log.group
    for i, (ns, msg) in enumerate(msgs["/object/pose"]):
        assert ns == round(t[i] * 1e9) and stamp_s(msg) == pytest.approx(t[i], abs=1e-9)
        assert msg.header.frame_id == "map"
        np.testing.assert_array_equal(pose7_of(msg.pose), g("pose7")[i])
    for i, (_, msg) in enumerate(msgs["/object/twist"]):
        assert msg.header.frame_id == "object"
        np.testing.assert_array_equal(
            vec6(msg.twist.linear, msg.twist.angular), g("twist_obj_body")[i]
        )
    for i, (_, msg) in enumerate(msgs["/ee/pose"]):
        np.testing.assert_array_equal(pose7_of(msg.pose), g("ee_pose7")[i])
    for i, (_, msg) in enumerate(msgs["/ee/wrench"]):
        assert msg.header.frame_id == "ee"
        np.testing.assert_array_equal(vec6(msg.wrench.force, msg.wrench.torque), g("wrench_ee")[i])
    for i, (_, msg) in enumerate(msgs["/ee/wrench_true"]):
        np.testing.assert_array_equal(
            vec6(msg.wrench.force, msg.wrench.torque), g("wrench_ee_true")[i]
        )
    for i, (_, msg) in enumerate(msgs["/person/wrench"]):
        np.testing.assert_array_equal(
            vec6(msg.wrench.force, msg.wrench.torque), g("person_wrench")[i]
        )
    for i, (_, msg) in enumerate(msgs["/joint_states"]):
        assert (
            list(msg.name)
            == list(ARM_JOINTS)
            == [
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint",
            ]
        )
        np.testing.assert_array_equal(msg.position, g("q_arm")[i])
        assert len(msg.velocity) == 0  # not logged: not invented
    for i, (_, msg) in enumerate(msgs["/base/pose"]):
        x, y, yaw = g("base_pose")[i]
        p = pose7_of(msg.pose)
        np.testing.assert_allclose(
            p, [x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], atol=1e-15
        )
    for i, (_, msg) in enumerate(msgs["/person/position"]):
        assert (msg.point.x, msg.point.y, msg.point.z) == (*g("person_xy")[i], 0.0)
    for i, (_, msg) in enumerate(msgs["/grasp/attached"]):
        assert msg.data is (i < 9)
    np.testing.assert_array_equal([m.data for _, m in msgs["/grasp/load"]], g("grasp")[:, 0])

    # commands: rows 1.., stamped one control period before the row (when they were sent)
    for k, ((ns_a, arm), (ns_b, base)) in enumerate(
        zip(msgs["/forward_velocity_controller/commands"], msgs["/cmd_vel"], strict=True), start=1
    ):
        assert ns_a == ns_b == round((t[k] - DT_CONTROL) * 1e9)
        np.testing.assert_array_equal(arm.data, g("u")[k, :6])
        assert (base.linear.x, base.linear.y, base.angular.z) == tuple(g("u")[k, 6:])
        assert (base.linear.z, base.angular.x, base.angular.y) == (0.0, 0.0, 0.0)

    trace = log.meta["controller_info"]["nominal_trace"]
    for (ns, msg), tt, v in zip(
        msgs["/controller/nominal_twist"], trace["t"], trace["twist_obj"], strict=True
    ):
        assert ns == round(tt * 1e9) and msg.header.frame_id == "object"
        np.testing.assert_array_equal(vec6(msg.twist.linear, msg.twist.angular), v)
    assert [(ns, m.data) for ns, m in msgs["/events"]] == [
        (50_000_000, "episode: collision: robot-wall"),
        (100_000_000, "controller: stale_prediction: 160 ms"),
    ]

    # TF: map -> odom -> base_link is the true base pose, odom -> base_link the odometry,
    # base_link -> ee puts the ee at its world pose, map -> object the object
    from proact.geometry.lie import pose7_to_matrix

    for i, (_, msg) in enumerate(msgs["/tf"]):
        tfs = {(tr.header.frame_id, tr.child_frame_id): tr for tr in msg.transforms}
        assert set(tfs) == {
            ("map", "odom"),
            ("odom", "base_link"),
            ("base_link", "ee"),
            ("map", "object"),
            ("map", "person"),
        }
        assert all(stamp_s(tr) == pytest.approx(t[i], abs=1e-9) for tr in msg.transforms)
        map_base = tf_matrix(tfs["map", "odom"]) @ tf_matrix(tfs["odom", "base_link"])
        np.testing.assert_allclose(map_base, planar_matrix(*g("base_pose")[i]), atol=1e-12)
        np.testing.assert_allclose(
            tf_matrix(tfs["odom", "base_link"]), planar_matrix(*g("base_pose_odom")[i]), atol=1e-12
        )
        np.testing.assert_allclose(
            map_base @ tf_matrix(tfs["base_link", "ee"]),
            pose7_to_matrix(g("ee_pose7")[i]),
            atol=1e-12,
        )
        np.testing.assert_allclose(
            tf_matrix(tfs["map", "object"]), pose7_to_matrix(g("pose7")[i]), atol=1e-12
        )

    # bag order is time order (ros2 bag play and the viewers expect it)
    with Reader(summary.out) as reader:
        stamps = [ns for _, ns, _ in reader.messages()]
        assert stamps == sorted(stamps) and reader.message_count == sum(summary.counts.values())


def test_a_simulated_trial_exports_as_a_bag_directory(tmp_path) -> None:
    """A real (short) Compliance-only episode, as `proact study` logs it, as a bag directory."""
    from proact.control.factory import make_controller
    from proact.sim.episode import Episode
    from proact.sim.person_params import PersonParams
    from proact.study.trial import drive_episode
    from proact.workspace import builtin_workspace

    ws = builtin_workspace("evaluation")
    episode = Episode(
        ws,
        PersonParams(),
        "robot_behind",
        "container",
        seed=0,
        max_time_s=0.3,
        controller_name="Compliance-only",
    )
    controller = make_controller(
        "Compliance-only", ws, robot=episode.robot_model, object_size=episode.obj.size
    )
    drive_episode(episode, controller)
    log = episode.log()
    log.meta["controller_info"] = controller.summary()
    src = tmp_path / "episode.parquet"
    write_trial_log(src, log)

    out = tmp_path / "bag"
    summary = export_mcap(src, out)
    assert (out / "metadata.yaml").is_file() and summary.mcap_file == out / "bag.mcap"
    _types, msgs = read_bag(out)
    assert (
        len(msgs["/object/pose"]) == len(msgs["/joint_states"]) == len(log) == 31
    )  # 0.3 s at 100 Hz + row 0
    assert len(msgs["/controller/nominal_twist"]) == controller.summary()["timing"]["updates"] == 6
    np.testing.assert_array_equal(pose7_of(msgs["/object/pose"][-1][1].pose), log.pose7[-1])
    np.testing.assert_array_equal(msgs["/joint_states"][-1][1].position, log.group("q_arm")[-1])
    assert [m.data for _, m in msgs["/events"]] == ["episode: timeout: 0.3 s"]
    import yaml

    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["message_count"] == sum(
        summary.counts.values()
    )
    assert (
        info["custom_data"]["proact.controller"] == "Compliance-only"
    )  # the trial's identity travels along
    assert info["custom_data"]["proact.trial_id"] == log.trial_id


def test_a_dyad_trial_gives_the_object_topics_only(tmp_path) -> None:
    rng = np.random.default_rng(3)
    n = 5
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    pose7 = np.column_stack([rng.normal(size=(n, 3)), q])
    meta = {
        "pair": "p01-p02",
        "persons": ["p01", "p02"],
        "layout": "corridor",
        "behaviour": "normal",
        "object": "stretcher",
        "seed": 0,
        "rate_hz": 200.0,
        "split": "train",
        "source": "test",
    }
    src = tmp_path / "dyad.parquet"
    write_trial(src, Trial("dyad_000", np.arange(n) / 200.0, pose7, meta))
    assert read_trial(src).n_samples == n
    summary = export_mcap(src, tmp_path / "dyad.mcap")
    types, msgs = read_bag(summary.out)
    assert summary.kind == "dyad" and set(types) == set(DYAD_TOPICS)
    assert [len(msgs[t]) for t in DYAD_TOPICS] == [n, n]
    np.testing.assert_array_equal(
        np.array([pose7_of(m.pose) for _, m in msgs["/object/pose"]]), pose7
    )


def test_errors_name_the_file_and_nothing_half_written_is_left(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match=re.escape("missing.parquet: no such trial log")):
        export_mcap(tmp_path / "missing.parquet")
    junk = tmp_path / "junk.parquet"
    junk.write_text("not parquet")
    with pytest.raises(ValueError, match=re.escape("junk.parquet")):
        export_mcap(junk)

    log = synthetic_log()
    log.meta["controller_info"]["nominal_trace"]["twist_obj"][1] = [1.0, 2.0]  # malformed metadata
    bad = tmp_path / "bad.parquet"
    write_trial_log(bad, log)
    with pytest.raises(ValueError, match=r"bad.parquet: controller_info.nominal_trace at t=0.05"):
        export_mcap(bad, tmp_path / "out.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "bad.parquet",
        "junk.parquet",
    ]  # no output, no temp

    good = tmp_path / "good.parquet"
    write_trial_log(good, synthetic_log())
    first = export_mcap(good)
    with pytest.raises(ValueError, match=re.escape("good.mcap: exists already")):
        export_mcap(good)
    before = first.out.stat().st_mtime_ns
    export_mcap(good, overwrite=True)
    assert first.out.stat().st_mtime_ns >= before and read_bag(first.out)[0]
    export_mcap(good, tmp_path / "bag")
    export_mcap(good, tmp_path / "bag", overwrite=True)  # a bag directory is replaced whole
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    (tmp_path / "was_a_file").write_text("x")
    export_mcap(good, tmp_path / "was_a_file", overwrite=True)  # a file replaced by a bag directory
    assert (tmp_path / "was_a_file" / "was_a_file.mcap").is_file()
    (tmp_path / "dir.mcap").mkdir()
    with pytest.raises(
        ValueError, match=re.escape("dir.mcap: is a directory")
    ):  # never a file over a directory
        export_mcap(good, tmp_path / "dir.mcap", overwrite=True)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind


def test_cli_log_export(tmp_path, capsys) -> None:
    src = tmp_path / "trial.parquet"
    write_trial_log(src, synthetic_log())
    assert (
        cli_main(["log", "export", str(src), "--mcap", "-o", str(tmp_path / "x.mcap"), "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert (
        out["kind"] == "episode"
        and out["counts"]["/tf"] == N_ROWS
        and out["mcap_file"].endswith("x.mcap")
    )
    assert cli_main(["log", "export", str(tmp_path / "nope.parquet"), "--mcap"]) == 2
    assert "nope.parquet: no such trial log" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # the format is named explicitly
        cli_main(["log", "export", str(src)])
    with pytest.raises(SystemExit):
        cli_main(["log", "export", "--help"])
    text = capsys.readouterr().out
    assert "--mcap" in text and "ros2 bag" in text and "REP-105" in text


def test_the_docs_topic_table_is_the_exports() -> None:
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "robot_bridge.md").read_text(
        encoding="utf-8"
    )
    section = text[text.index("## Trial logs as ROS 2 bags") :]
    rows = re.findall(r"^\| `(/[\w/]+)` \| `(\w+/\w+)` \|", section, flags=re.M)
    assert rows == [(s.topic, s.msgtype.replace("/msg/", "/")) for s in TOPICS]
