"""Importers and shared input checks, on small good and bad files written here."""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact.data import cli as data_cli
from proact.data.checks import CleanOptions, DataWarning, to_z_up, validate_and_clean
from proact.data.importers import detect_format, import_csv, import_motive_csv, import_rosbag
from proact.data.trial import open_dataset, read_trial
from proact.geometry.lie import quat_make_continuous

RATE = 200.0


def carry(n=400, rate=RATE, t0=10.0):
    """A planar carry: 0.6 m/s along x with a slow yaw turn, object centre at 0.8 m height."""
    t = t0 + np.arange(n) / rate
    s = t - t0
    pos = np.column_stack([0.6 * s + 1.0, 0.2 * np.sin(s), np.full(n, 0.8)])
    yaw = np.column_stack([np.zeros(n), np.zeros(n), 0.3 * s])
    q = quat_make_continuous(Rotation.from_rotvec(yaw).as_quat())
    return t, np.column_stack([pos, q])


# --------------------------------------------------------------------------- checks


def test_clean_series_passes_through_unchanged():
    t, pose = carry()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (seg,) = validate_and_clean(t, pose, "src")
    np.testing.assert_allclose(seg[0], t)
    np.testing.assert_allclose(seg[1], pose, atol=1e-15)


def test_gap_split_or_reject():
    t, pose = carry()
    t[200:] += 0.5  # a 0.5 s hole
    with pytest.warns(DataWarning, match="1 gap"):
        segs = validate_and_clean(t, pose, "src", gap_threshold_s=0.1, on_gap="split")
    assert [len(s[0]) for s in segs] == [200, 200]
    with pytest.raises(ValueError, match=r"src: row 200, column 't': gap of 0.505 s after row 199"):
        validate_and_clean(t, pose, "src", on_gap="reject")


def test_quaternion_norms_normalised_within_tolerance_rejected_beyond():
    t, pose = carry()
    pose[10, 3:] *= 1.03
    with pytest.warns(DataWarning, match="1 quaternion"):
        (seg,) = validate_and_clean(t, pose, "src", quat_norm_tol=0.05)
    np.testing.assert_allclose(np.linalg.norm(seg[1][:, 3:], axis=1), 1.0, atol=1e-12)
    pose[20, 3:] *= 1.2
    with pytest.raises(ValueError, match=r"row 20, columns 'qx'..'qw': quaternion norm 1.2"):
        validate_and_clean(t, pose, "src", quat_norm_tol=0.05)


def test_sign_flips_made_continuous():
    t, pose = carry()
    pose[100:150, 3:] *= -1.0
    (seg,) = validate_and_clean(t, pose, "src")
    q = seg[1][:, 3:]
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)
    # Same rotations as before.
    np.testing.assert_allclose(np.abs(np.sum(q * pose[:, 3:], axis=1)), 1.0, atol=1e-12)


def test_millimetres_detected():
    t, pose = carry()
    mm = pose.copy()
    mm[:, :3] *= 1000.0
    with pytest.warns(DataWarning, match="look like millimetres"):
        (seg,) = validate_and_clean(t, mm, "src", units="auto")
    np.testing.assert_allclose(seg[1][:, :3], pose[:, :3], atol=1e-12)
    with pytest.raises(ValueError, match="positions look like millimetres, not metres"):
        validate_and_clean(t, mm, "src", units="m")
    (seg,) = validate_and_clean(t, mm, "src", units="mm")
    np.testing.assert_allclose(seg[1][:, :3], pose[:, :3], atol=1e-12)
    # Near the origin the norm test alone would miss it; the speed test catches it.
    mm[:, :3] -= mm[0, :3]
    with pytest.warns(DataWarning, match="look like millimetres"):
        validate_and_clean(t, mm, "src", units="auto")


def test_y_up_conversion():
    t, pose = carry()
    # Express the z-up poses in a Y-up frame (source = C^-1 world), then convert back.
    C = Rotation.from_rotvec([np.pi / 2, 0, 0])
    src = pose.copy()
    src[:, :3] = C.inv().apply(pose[:, :3])
    src[:, 3:] = (C.inv() * Rotation.from_quat(pose[:, 3:])).as_quat()
    assert np.allclose(src[:, 1], 0.8)  # height is the source's y
    back = to_z_up(src, "y")
    np.testing.assert_allclose(back[:, :3], pose[:, :3], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(back[:, 3:] * pose[:, 3:], axis=1)), 1.0, atol=1e-12)
    # Motion that is mostly vertical in a z-up world (a Y-up export read as z-up): warned.
    tall = pose.copy()
    tall[:, 2] = np.linspace(0.0, 3.0, len(t))
    tall[:, :2] = 0.0
    with pytest.warns(DataWarning, match="up axis"):
        validate_and_clean(t, tall, "src")


# --------------------------------------------------------------------------- generic CSV


def write_csv(path, header, rows):
    lines = [",".join(header)] + [",".join(str(v) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def test_csv_with_mapping_round_trip(tmp_path):
    t, pose = carry(t0=0.0)
    cols = ["time_ms", "qw", "qx", "qy", "qz", "px", "py", "pz"]
    rows = np.column_stack([t * 1000.0, pose[:, 6], pose[:, 3:6], pose[:, :3]])
    write_csv(tmp_path / "rec 1.csv", cols, [[f"{v:.9f}" for v in r] for r in rows])
    mapping = {
        "t": "time_ms",
        "x": "px",
        "y": "py",
        "z": "pz",
        "qx": "qx",
        "qy": "qy",
        "qz": "qz",
        "qw": "qw",
    }
    (tr,) = import_csv(
        tmp_path / "rec 1.csv", mapping, time_unit="ms", meta={"pair": "pairA", "layout": "lab"}
    )
    assert tr.trial_id == "rec_1"
    np.testing.assert_allclose(tr.pose7, pose, atol=1e-8)
    np.testing.assert_allclose(tr.t, t - t[0], atol=1e-9)
    assert tr.meta["rate_hz"] == pytest.approx(200.0)
    assert (
        tr.meta["pair"] == "pairA"
        and tr.meta["source"] == "csv:rec 1.csv"
        and tr.meta["split"] == "train"
    )


def good_rows(n=100):
    t, pose = carry(n=n, t0=0.0)
    return [[f"{v:.9f}" for v in r] for r in np.column_stack([t, pose])]


HEADER = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda rows: rows.__setitem__(4, [*rows[4][:3], "nan", *rows[4][4:]]),
            r"line 6, column 'z': value nan is not finite",
        ),
        (
            lambda rows: rows.__setitem__(2, [*rows[2][:1], "inf", *rows[2][2:]]),
            r"line 4, column 'x': value inf is not finite",
        ),
        (
            lambda rows: rows.__setitem__(7, [rows[6][0], *rows[7][1:]]),
            r"line 9, column 't': duplicate timestamp",
        ),
        (
            lambda rows: rows.__setitem__(7, [rows[3][0], *rows[7][1:]]),
            r"line 9, column 't': timestamp decreases",
        ),
        (
            lambda rows: rows.__setitem__(9, [*rows[9][:2], "abc", *rows[9][3:]]),
            r"line 11, column 'y': 'abc' is not a number",
        ),
        (
            lambda rows: rows.__setitem__(3, [*rows[3][:7], ""]),
            r"line 5, column 'qw': missing value",
        ),
        (
            lambda rows: rows.__setitem__(5, [*rows[5][:4], "0.0", "0.0", "0.0", "0.5"]),
            r"line 7, columns 'qx'..'qw': quaternion norm 0.5",
        ),
    ],
)
def test_csv_bad_rows_are_named(tmp_path, edit, message):
    rows = good_rows()
    edit(rows)
    write_csv(tmp_path / "bad.csv", HEADER, rows)
    with pytest.raises(ValueError, match=message) as info:
        import_csv(tmp_path / "bad.csv")
    assert "bad.csv" in str(info.value)


def test_csv_missing_column_and_gap_options(tmp_path):
    rows = good_rows()
    write_csv(tmp_path / "nocol.csv", HEADER[:-1], [r[:-1] for r in rows])
    with pytest.raises(ValueError, match=r"nocol.csv: missing column\(s\) \['qw'\]"):
        import_csv(tmp_path / "nocol.csv")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['W'\]"):
        import_csv(tmp_path / "nocol.csv", {"qw": "W"})
    rows = good_rows(200)
    for r in rows[120:]:
        r[0] = f"{float(r[0]) + 1.0:.9f}"
    write_csv(tmp_path / "gap.csv", HEADER, rows)
    with pytest.warns(DataWarning, match="gap"):
        trials = import_csv(tmp_path / "gap.csv")
    assert [tr.trial_id for tr in trials] == ["gap_s00", "gap_s01"]
    assert [tr.n_samples for tr in trials] == [120, 80]
    assert trials[1].t[0] == 0.0 and trials[1].meta["t0_source_s"] == pytest.approx(
        120 / RATE + 1.0
    )
    with pytest.raises(ValueError, match=r"gap.csv: line 122, column 't': gap of 1.005 s"):
        import_csv(tmp_path / "gap.csv", clean=CleanOptions(on_gap="reject"))
    with pytest.raises(FileNotFoundError):
        import_csv(tmp_path / "none.csv")


def test_csv_millimetres(tmp_path):
    rows = good_rows()
    for r in rows:
        r[1:4] = [f"{float(v) * 1000:.6f}" for v in r[1:4]]
    write_csv(tmp_path / "mm.csv", HEADER, rows)
    with pytest.raises(
        ValueError, match=r"mm.csv: columns 'x'..'z': positions look like millimetres"
    ):
        import_csv(tmp_path / "mm.csv", clean=CleanOptions(units="m"))
    with pytest.warns(DataWarning, match="millimetres"):
        (tr,) = import_csv(tmp_path / "mm.csv")
    assert tr.pose7[:, 2] == pytest.approx(0.8)


# --------------------------------------------------------------------------- Motive CSV


def motive_text(t, bodies, units="Millimeters", rotation_type="Quaternion", drop=()):
    """A Motive 1.23-style export. bodies: name -> (N, 7) pose in the file's Y-up frame and
    units."""
    names = list(bodies)
    head = (
        "Format Version,1.23,Take Name,Take 2024-05-01 10.00.00 AM,Capture Frame "
        f"Rate,{RATE:.6f},Export Frame Rate,{RATE:.6f},Capture Start Time,2024-05-01 10.00.00.000 "
        f"AM,Total Frames in Take,{len(t)},Total Exported Frames,{len(t)},Rotation "
        f"Type,{rotation_type},Length Units,{units},Coordinate Space,Global"
    )
    typ, name, ident, prop, axis = [",Type"], [",Name"], [",ID"], [","], ["Frame,Time (Seconds)"]
    for i, b in enumerate(names):
        for p, a in [
            ("Rotation", "X"),
            ("Rotation", "Y"),
            ("Rotation", "Z"),
            ("Rotation", "W"),
            ("Position", "X"),
            ("Position", "Y"),
            ("Position", "Z"),
            ("Mean Marker Error", ""),
        ]:
            typ.append(",Rigid Body")
            name.append(f",{b}")
            ident.append(f",{i + 1}")
            prop.append(f",{p}")
            axis.append(f",{a}")
        # one marker column triple that must be ignored
        for a in "XYZ":
            typ.append(",Rigid Body Marker")
            name.append(f",{b}:Marker1")
            ident.append(",x")
            prop.append(",Position")
            axis.append(f",{a}")
    lines = [head, "", "".join(typ), "".join(name), "".join(ident), "".join(prop), "".join(axis)]
    for k in range(len(t)):
        cells = [str(k), f"{t[k]:.6f}"]
        for b in names:
            p = bodies[b][k]
            vals = [*p[3:], *p[:3], 0.0001, 1.0, 2.0, 3.0]
            cells += ["" if (b, k) in drop and j < 7 else f"{v:.6f}" for j, v in enumerate(vals)]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def to_motive_frame(pose, scale):
    C = Rotation.from_rotvec([np.pi / 2, 0, 0])
    out = pose.copy()
    out[:, :3] = C.inv().apply(pose[:, :3]) * scale
    out[:, 3:] = (C.inv() * Rotation.from_quat(pose[:, 3:])).as_quat()
    return out


def test_motive_export_mm_and_y_up(tmp_path):
    t, pose = carry(n=300, t0=0.0)
    f = tmp_path / "take.csv"
    f.write_text(
        motive_text(
            t,
            {"stretcher": to_motive_frame(pose, 1000.0)},
            drop={("stretcher", k) for k in range(140, 150)},
        )
    )
    assert detect_format(f) == "motive"
    with pytest.warns(DataWarning, match="untracked in 10 of 300 frames"):
        (tr,) = import_motive_csv(f)
    assert tr.n_samples == 290  # the 10-frame (0.05 s) hole is below the gap threshold
    keep = np.r_[0:140, 150:300]
    np.testing.assert_allclose(tr.pose7[:, :3], pose[keep, :3], atol=2e-6)
    np.testing.assert_allclose(
        np.abs(np.sum(tr.pose7[:, 3:] * pose[keep, 3:], axis=1)), 1.0, atol=1e-6
    )
    assert tr.meta["rigid_body"] == "stretcher" and tr.meta["rate_hz"] == 200.0
    assert tr.meta["take_name"].startswith("Take 2024") and tr.meta["source"] == "motive:take.csv"


def test_motive_choices_and_errors(tmp_path):
    t, pose = carry(n=50, t0=0.0)
    f = tmp_path / "two.csv"
    f.write_text(
        motive_text(
            t,
            {"box": to_motive_frame(pose, 1.0), "robot": to_motive_frame(pose, 1.0)},
            units="Meters",
        )
    )
    with pytest.raises(ValueError, match=r"several rigid bodies \['box', 'robot'\]"):
        import_motive_csv(f)
    with pytest.raises(ValueError, match=r"no rigid body 'lid'; the file has \['box', 'robot'\]"):
        import_motive_csv(f, "lid")
    (tr,) = import_motive_csv(f, "box")
    assert tr.trial_id == "two_box"
    np.testing.assert_allclose(tr.pose7[:, :3], pose[:, :3], atol=2e-6)
    f.write_text(motive_text(t, {"box": to_motive_frame(pose, 1.0)}, rotation_type="XYZ"))
    with pytest.raises(ValueError, match="Rotation Type 'XYZ' is not supported"):
        import_motive_csv(f)
    # The header says metres but the numbers are millimetres: reported, not guessed.
    f.write_text(motive_text(t, {"box": to_motive_frame(pose, 1000.0)}, units="Meters"))
    with pytest.raises(ValueError, match="look like millimetres"):
        import_motive_csv(f)
    g = tmp_path / "plain.csv"
    write_csv(g, HEADER, good_rows())
    with pytest.raises(ValueError, match="line 1 must start with 'Format Version'"):
        import_motive_csv(g)


# --------------------------------------------------------------------------- ROS 2 bags


def write_bag(path, storage, messages):
    """messages: list of (topic, msgtype, bag_time_ns, msg-builder(types))."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.LATEST)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    conns = {}
    with Writer(path, version=9, storage_plugin=plugin) as w:
        for topic, msgtype, t_ns, build in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t_ns, ts.serialize_cdr(build(ts.types), msgtype))


def pose_msg(stamp, p, frame="world"):
    def build(T):
        sec = int(np.floor(stamp))
        return T["geometry_msgs/msg/PoseStamped"](
            header=T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((stamp - sec) * 1e9)),
                frame_id=frame,
            ),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=p[3], y=p[4], z=p[5], w=p[6]),
            ),
        )

    return build


def tf_msg(stamp, edges):
    """edges: list of (parent, child, pose7)."""

    def build(T):
        sec = int(np.floor(stamp))
        tfs = [
            T["geometry_msgs/msg/TransformStamped"](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](
                        sec=sec, nanosec=round((stamp - sec) * 1e9)
                    ),
                    frame_id=parent,
                ),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=p[3], y=p[4], z=p[5], w=p[6]),
                ),
            )
            for parent, child, p in edges
        ]
        return T["tf2_msgs/msg/TFMessage"](transforms=tfs)

    return build


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag_pose_stamped(tmp_path, storage):
    t, pose = carry(n=120, t0=1000.0)
    msgs = [
        (
            "/mocap/box/pose",
            "geometry_msgs/msg/PoseStamped",
            int((tk + 0.003) * 1e9),
            pose_msg(tk, pk),
        )
        for tk, pk in zip(t, pose, strict=True)
    ]
    msgs.insert(
        5, ("/other", "geometry_msgs/msg/PoseStamped", int(t[5] * 1e9), pose_msg(t[5], pose[0]))
    )
    bag = tmp_path / f"bag_{storage}"
    write_bag(bag, storage, msgs)
    assert detect_format(bag) == "rosbag"
    with pytest.raises(ValueError, match=r"several pose topics \['/mocap/box/pose', '/other'\]"):
        import_rosbag(bag)
    with pytest.raises(
        ValueError,
        match=r"no topic '/nope'; topics: /mocap/box/pose \[geometry_msgs/msg/PoseStamped\]",
    ):
        import_rosbag(bag, "/nope")
    (tr,) = import_rosbag(bag, "/mocap/box/pose", meta={"pair": "pairZ"})
    np.testing.assert_allclose(tr.pose7, pose, atol=1e-12)
    np.testing.assert_allclose(
        tr.t, t - t[0], atol=1e-6
    )  # header stamps, not the bag's receive times
    assert (
        tr.meta["frame"] == "world"
        and tr.meta["topic"] == "/mocap/box/pose"
        and tr.meta["pair"] == "pairZ"
    )
    with pytest.raises(ValueError, match=r"poses are in frame\(s\) \['world'\], not 'map'"):
        import_rosbag(bag, "/mocap/box/pose", frame="map")
    # The raw storage file alone (no metadata.yaml) also reads.
    raw = next(bag.glob("*.mcap" if storage == "mcap" else "*.db3"))
    (tr2,) = import_rosbag(raw, "/mocap/box/pose")
    np.testing.assert_allclose(tr2.pose7, pose, atol=1e-12)


def test_rosbag_tf_picks_the_edge(tmp_path):
    t, pose = carry(n=100, t0=50.0)
    other = pose.copy()
    other[:, 0] += 3.0
    msgs = [
        (
            "/tf",
            "tf2_msgs/msg/TFMessage",
            int(tk * 1e9),
            tf_msg(tk, [("world", "robot", ok), ("/world", "box", pk)]),
        )
        for tk, pk, ok in zip(t, pose, other, strict=True)
    ]
    bag = tmp_path / "tfbag"
    write_bag(bag, "mcap", msgs)
    with pytest.raises(
        ValueError, match="no PoseStamped/TransformStamped topic; for TF give child_frame="
    ):
        import_rosbag(bag)
    with pytest.raises(
        ValueError, match=r"several transforms match \(world -> box, world -> robot\)"
    ):
        import_rosbag(bag, "/tf")
    (tr,) = import_rosbag(bag, child_frame="box")
    np.testing.assert_allclose(tr.pose7, pose, atol=1e-12)
    assert tr.meta["child_frame"] == "box" and tr.meta["frame"] == "world"
    (tr,) = import_rosbag(bag, "/tf", frame="world", child_frame="robot")
    np.testing.assert_allclose(tr.pose7[:, 0], other[:, 0], atol=1e-12)
    with pytest.raises(ValueError, match=r"no transform map -> box"):
        import_rosbag(bag, "/tf", frame="map", child_frame="box")


def test_rosbag_bad_stamps(tmp_path):
    t, pose = carry(n=60, t0=5.0)
    stamps = t.copy()
    stamps[30] = stamps[28]  # out of order
    msgs = [
        ("/pose", "geometry_msgs/msg/PoseStamped", int(tk * 1e9), pose_msg(sk, pk))
        for tk, sk, pk in zip(t, stamps, pose, strict=True)
    ]
    write_bag(tmp_path / "b1", "sqlite3", msgs)
    with pytest.raises(
        ValueError,
        match=r"b1:/pose \(frame 'world'\): message 30, column 'stamp': timestamp decreases",
    ):
        import_rosbag(tmp_path / "b1")
    msgs = [
        ("/pose", "geometry_msgs/msg/PoseStamped", int(tk * 1e9), pose_msg(0.0, pk))
        for tk, pk in zip(t, pose, strict=True)
    ]
    write_bag(tmp_path / "b2", "sqlite3", msgs)
    with pytest.warns(DataWarning, match="every header stamp is zero"):
        (tr,) = import_rosbag(tmp_path / "b2")
    np.testing.assert_allclose(tr.t, t - t[0], atol=1e-6)
    with pytest.raises(FileNotFoundError):
        import_rosbag(tmp_path / "missing")


# --------------------------------------------------------------------------- CLI


def run_cli(argv):
    parser = argparse.ArgumentParser(prog="proact")
    data_cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_import_writes_and_extends_a_dataset(tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    write_csv(src / "r1.csv", HEADER, good_rows(300))
    write_csv(src / "r2.csv", HEADER, good_rows(250))
    out = tmp_path / "ds"
    assert (
        run_cli(
            [
                "data",
                "import",
                str(src),
                "--out",
                str(out),
                "--pair",
                "pair07",
                "--layout",
                "lab",
                "--persons",
                "a,b",
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["imported"] == 2 and summary["layouts"] == ["lab"]
    ds = open_dataset(out)
    assert ds.trial_ids() == ["r1", "r2"]
    tr = read_trial(out / "trials" / "r1.parquet")
    assert (
        tr.meta["pair"] == "pair07"
        and tr.meta["persons"] == ["a", "b"]
        and tr.meta["layout"] == "lab"
    )
    ws = ds.layout("lab")
    assert ws.reference_path is not None
    steps = np.linalg.norm(np.diff(ws.reference_path, axis=0), axis=1)
    # 0.1 m of arc length apart: chords of the curved path are a little shorter.
    assert np.allclose(steps[:-1], 0.1, atol=1e-4) and 0 < steps[-1] <= 0.1 + 1e-9
    # A second pair into the same directory; a clashing id is refused.
    bag = tmp_path / "rec3"
    t, pose = carry(n=200, t0=3.0)
    write_bag(
        bag,
        "mcap",
        [
            ("/pose", "geometry_msgs/msg/PoseStamped", int(tk * 1e9), pose_msg(tk, pk))
            for tk, pk in zip(t, pose, strict=True)
        ],
    )
    assert (
        run_cli(
            [
                "data",
                "import",
                str(bag),
                "--out",
                str(out),
                "--pair",
                "pair08",
                "--layout",
                "lab",
                "--split",
                "test",
            ]
        )
        == 0
    )
    ds = open_dataset(out)
    assert ds.trial_ids() == ["r1", "r2", "rec3"] and ds.trial_ids("test") == ["rec3"]
    with pytest.raises(ValueError, match=r"trial id\(s\) \['r1'\] already taken"):
        run_cli(["data", "import", str(src / "r1.csv"), "--out", str(out)])


def test_cli_imports_a_dataset_directory(tmp_path, capsys):
    src = tmp_path / "src_csv"
    src.mkdir()
    write_csv(src / "a.csv", HEADER, good_rows(300))
    first = tmp_path / "generated"
    run_cli(
        [
            "data",
            "import",
            str(src / "a.csv"),
            "--out",
            str(first),
            "--pair",
            "pair01",
            "--layout",
            "lab",
        ]
    )
    assert detect_format(first) == "dataset"
    copy = tmp_path / "copy"
    assert run_cli(["data", "import", str(first), "--out", str(copy), "--split", "test"]) == 0
    (orig,), (back,) = list(open_dataset(first).trials()), list(open_dataset(copy).trials())
    np.testing.assert_array_equal(orig.pose7, back.pose7)
    assert back.meta["split"] == "test" and back.meta["pair"] == "pair01"
    np.testing.assert_allclose(
        open_dataset(copy).layout("lab").reference_path,
        open_dataset(first).layout("lab").reference_path,
    )
    capsys.readouterr()
