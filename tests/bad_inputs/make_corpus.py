"""Writes the bad-input corpus next to this file (run once; the files are committed).

    .venv/bin/python tests/bad_inputs/make_corpus.py

Each file is one mistake a user makes (or one good file as the control); what PROACT must do
with it -- accept, warn or reject, and a fragment of the message -- is in ``cases.yaml``, checked
by ``tests/test_bad_inputs.py``. The motion is a two-person carry: 0.6 m/s along x with a slow
yaw turn at 100 Hz, 1.5 s, object centre 0.8 m high.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
RATE = 100.0
N = 150
HEADER = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]


def carry(n: int = N) -> tuple[np.ndarray, np.ndarray]:
    t = 10.0 + np.arange(n) / RATE
    s = t - 10.0
    pos = np.column_stack([0.6 * s + 1.0, 0.2 * np.sin(s), np.full(n, 0.8)])
    q = Rotation.from_rotvec(np.column_stack([np.zeros(n), np.zeros(n), 0.3 * s])).as_quat()
    return t, np.column_stack([pos, q])


def fmt(v: float) -> str:
    return f"{v:.6f}"


def write(name: str, t, pose, *, delim: str = ",", header=HEADER, cells=None) -> None:
    rows = [delim.join(header)]
    for k in range(len(t)):
        row = [fmt(t[k]), *(fmt(v) for v in pose[k])]
        if cells and k in cells:
            for j, text in cells[k].items():
                row[j] = text
        rows.append(delim.join(row))
    (HERE / "csv" / name).write_text("\n".join(rows) + "\n", encoding="utf-8")


def motive(name: str, t, pose_yup, *, units="Meters", rotation_type="Quaternion", drop=()) -> None:
    head = (
        f"Format Version,1.23,Take Name,Take 1,Capture Frame Rate,{RATE:.6f},"
        f"Export Frame Rate,{RATE:.6f},Total Exported Frames,{len(t)},"
        f"Rotation Type,{rotation_type},Length Units,{units},Coordinate Space,Global"
    )
    typ, nam, ident, prop, axis = [",Type"], [",Name"], [",ID"], [","], ["Frame,Time (Seconds)"]
    for p, a in [
        ("Rotation", "X"),
        ("Rotation", "Y"),
        ("Rotation", "Z"),
        ("Rotation", "W"),
        ("Position", "X"),
        ("Position", "Y"),
        ("Position", "Z"),
    ]:
        typ.append(",Rigid Body")
        nam.append(",box")
        ident.append(",1")
        prop.append(f",{p}")
        axis.append(f",{a}")
    lines = [head, "", "".join(typ), "".join(nam), "".join(ident), "".join(prop), "".join(axis)]
    for k in range(len(t)):
        vals = [*pose_yup[k, 3:], *pose_yup[k, :3]]
        lines.append(
            ",".join([str(k), fmt(t[k] - t[0])] + ["" if k in drop else fmt(v) for v in vals])
        )
    (HERE / "motive" / name).write_text("\n".join(lines) + "\n", encoding="utf-8")


def to_y_up(pose: np.ndarray) -> np.ndarray:
    c = Rotation.from_rotvec([np.pi / 2, 0, 0])
    out = pose.copy()
    out[:, :3] = c.inv().apply(pose[:, :3])
    out[:, 3:] = (c.inv() * Rotation.from_quat(pose[:, 3:])).as_quat()
    return out


def main() -> None:
    for sub in ("csv", "motive", "config", "dataset_dupkey"):
        (HERE / sub).mkdir(exist_ok=True)
    t, pose = carry()

    # controls and fixable mistakes
    write("good.csv", t, pose)
    write("semicolon.csv", t, pose, delim=";")
    write("tab.csv", t, pose, delim="\t")
    write("time_ms.csv", t * 1000.0, pose)
    write("time_us.csv", t * 1e6, pose)
    write("time_is_frame_number.csv", np.arange(N, dtype=float), pose)
    write(
        "renamed_columns.csv",
        t,
        pose[:, [6, 0, 1, 2, 3, 4, 5]],
        header=["time", "qw", "px", "py", "pz", "qx", "qy", "qz"],
    )
    write(
        "semicolon_renamed.csv",
        t,
        pose[:, [6, 0, 1, 2, 3, 4, 5]],
        delim=";",
        header=["time", "qw", "px", "py", "pz", "qx", "qy", "qz"],
    )
    p = pose.copy()
    p[:, :3] *= 1000.0
    write("millimetres.csv", t, p)
    write("gap.csv", np.concatenate([t[:75], t[75:] + 0.5]), pose)
    p = pose.copy()
    p[40, 3:] *= 1.02
    write("quat_not_unit.csv", t, p)
    p = pose.copy()
    p[:, 2] = 0.8 + 2.0 * (t - t[0])  # rises 3 m while moving 0.9 m
    p[:, 0] = 1.0 + 0.1 * (t - t[0])
    write("vertical.csv", t, p)

    # jumps: one frame out and back, a persistent offset (marker swap), an orientation flip
    p = pose.copy()
    p[60, 0] += 1.5
    write("glitch_one_frame.csv", t, p)
    p = pose.copy()
    p[80:, 1] += 0.8
    write("marker_swap_offset.csv", t, p)
    p = pose.copy()
    p[70, 3:] = (
        Rotation.from_euler("x", 170, degrees=True) * Rotation.from_quat(p[70, 3:])
    ).as_quat()
    write("orientation_flip.csv", t, p)
    # sustained implausible motion: 8 m/s, and a glitch interpolated over 10 frames (accel)
    p = pose.copy()
    p[60:, 0] += (t[60:] - t[60]) * 8.0
    write("too_fast.csv", t, p)
    p = pose.copy()
    p[60:70, 0] += np.linspace(0.0, 0.18, 10)
    p[70:, 0] += 0.2
    write("interpolated_swap.csv", t, p)

    # broken content
    write("nan.csv", t, pose, cells={30: {2: "nan"}})
    write("text_cell.csv", t, pose, cells={12: {1: "n/a"}})
    write("missing_cell.csv", t, pose, cells={20: {4: ""}})
    write(
        "decimal_comma.csv",
        t,
        pose,
        delim=";",
        cells={k: {1: fmt(pose[k, 0]).replace(".", ",")} for k in range(N)},
    )
    tt = t.copy()
    tt[50] = tt[49]
    write("duplicate_time.csv", tt, pose)
    tt = t.copy()
    tt[50] = tt[48]
    write("time_decreases.csv", tt, pose)
    p = pose.copy()
    p[33, 3:] = 0.0
    write("zero_quaternion.csv", t, p)
    write(
        "duplicate_column.csv",
        np.column_stack([t, pose])[:, 0],
        np.column_stack([pose, pose[:, 0]]),
        header=[*HEADER, "x"],
    )
    write("missing_column.csv", t, pose[:, :6], header=HEADER[:7])
    (HERE / "csv" / "empty.csv").write_text("", encoding="utf-8")
    (HERE / "csv" / "header_only.csv").write_text(",".join(HEADER) + "\n", encoding="utf-8")
    (HERE / "csv" / "binary.csv").write_bytes(bytes(range(256)) * 4)

    # Motive exports
    motive("good_take.csv", t, to_y_up(pose))
    motive("untracked_frames.csv", t, to_y_up(pose), drop=set(range(50, 55)))
    p = pose.copy()
    p[90, 0] += 2.0
    motive("glitch_take.csv", t, to_y_up(p))
    motive("euler_take.csv", t, to_y_up(pose), rotation_type="XYZ")

    # user YAML/JSON files with a key given twice, and one that does not parse
    cfg = HERE / "config"
    (cfg / "workspace_dupkey.yaml").write_text(
        "name: dup\nboundary:\n  rectangle: {xmin: 0.0, ymin: 0.0, xmax: 4.0, ymax: 4.0}\n"
        "start: {x: 1.0, y: 1.0, yaw_deg: 0.0}\ngoal: {x: 3.0, y: 3.0, yaw_deg: 0.0}\n"
        "start: {x: 1.5, y: 1.0, yaw_deg: 0.0}\n",
        encoding="utf-8",
    )
    (cfg / "workspace_dupkey.json").write_text(
        '{"name": "dup", "boundary": {"rectangle": {"xmin": 0, "ymin": 0, "xmax": 4, "xmax": 5}},\n'
        ' "start": {"x": 1, "y": 1, "yaw_deg": 0}, "goal": {"x": 3, "y": 3, "yaw_deg": 0}}\n',
        encoding="utf-8",
    )
    (cfg / "workspace_syntax.yaml").write_text("name: broken\nboundary: [1, 2\n", encoding="utf-8")
    (cfg / "cohort_dupkey.yaml").write_text(
        "name: dup\npopulation:\n  preferred_speed: {dist: uniform, min: 0.6, max: 1.0}\n"
        "  preferred_speed: {dist: uniform, min: 0.7, max: 1.1}\n",
        encoding="utf-8",
    )
    (cfg / "study_dupkey.yaml").write_text("users: 2\nseed: 3\nusers: 4\n", encoding="utf-8")
    (cfg / "study_dupkey_nested.json").write_text(
        '{"users": 2, "controllers": ["MPC"], "users": 3}\n', encoding="utf-8"
    )

    # a dataset directory whose dataset.json repeats a key (its other files do not matter)
    (HERE / "dataset_dupkey" / "dataset.json").write_text(
        '{"format": "proact-dataset", "version": 1, "n_trials": 0, "version": 2}\n',
        encoding="utf-8",
    )


if __name__ == "__main__":
    main()
