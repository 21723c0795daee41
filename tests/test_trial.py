"""Trial files and dataset directories (proact.data.trial)."""

from __future__ import annotations

import json
import re

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from proact.data.trial import (
    META_KEY,
    Trial,
    index_row,
    open_dataset,
    read_trial,
    trial_file,
    validate_trial,
    write_dataset_index,
    write_trial,
)
from proact.geometry.lie import quat_make_continuous


def make_meta(**over):
    meta = {
        "pair": "pair01",
        "persons": ["p01", "p02"],
        "layout": "train_open",
        "behaviour": "normal",
        "object": "stretcher",
        "seed": 3,
        "rate_hz": 200.0,
        "split": "train",
        "source": "sim",
    }
    meta.update(over)
    return meta


def make_trial(trial_id="p01_t00", n=50, rate=200.0, **meta):
    rng = np.random.default_rng(n)
    t = np.arange(n) / rate
    pos = np.column_stack([np.linspace(0, 1, n), 0.1 * np.sin(t), np.full(n, 0.8)])
    yaw = np.column_stack([np.zeros(n), np.zeros(n), np.linspace(0, 0.5, n)])
    rot = Rotation.from_rotvec(yaw) * Rotation.from_rotvec(rng.normal(0, 0.01, 3))
    q = quat_make_continuous(rot.as_quat())
    return Trial(trial_id, t, np.column_stack([pos, q]), make_meta(rate_hz=rate, **meta))


def test_round_trip_keeps_values_and_meta(tmp_path):
    tr = make_trial()
    tr.meta["extra"] = {"nested": [1, 2]}
    write_trial(tmp_path / "a.parquet", tr)
    back = read_trial(tmp_path / "a.parquet")
    assert back.trial_id == tr.trial_id
    np.testing.assert_array_equal(back.t, tr.t)
    np.testing.assert_array_equal(back.pose7, tr.pose7)
    assert back.meta == tr.meta
    schema = pq.read_schema(tmp_path / "a.parquet")
    assert schema.names == ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]
    assert all(schema.field(n).type == pa.float64() for n in schema.names)
    header = json.loads(schema.metadata[META_KEY])
    assert header["trial_id"] == "p01_t00" and header["pair"] == "pair01"


def test_constructor_checks_shapes():
    with pytest.raises(ValueError, match="pose7 must have shape"):
        Trial("x", np.arange(3.0), np.zeros((4, 7)), make_meta())


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda tr: tr.t.__setitem__(5, tr.t[4]), r"column 't' must be strictly increasing; row 5"),
        (lambda tr: tr.pose7.__setitem__((7, 1), np.nan), r"column 'y', row 7: non-finite"),
        (
            lambda tr: tr.pose7.__setitem__((3, slice(3, 7)), [0, 0, 0, 2.0]),
            r"row 3: quaternion norm",
        ),
        (
            lambda tr: tr.pose7.__setitem__((9, slice(3, 7)), -tr.pose7[9, 3:]),
            r"row 9: quaternion sign flips",
        ),
        (lambda tr: tr.meta.pop("layout"), r"missing required key 'layout'"),
        (lambda tr: tr.meta.__setitem__("split", "val"), r"meta\['split'\] must be one of"),
        (lambda tr: tr.meta.__setitem__("seed", 1.5), r"meta\['seed'\] = 1.5 has the wrong type"),
        (lambda tr: tr.meta.__setitem__("persons", "p01"), r"meta\['persons'\]"),
    ],
)
def test_validation_names_the_problem(mutate, message):
    tr = make_trial()
    mutate(tr)
    with pytest.raises(ValueError, match=message):
        validate_trial(tr, "somewhere")


def test_bad_trial_id_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="trial_id 'a/b'"):
        write_trial(tmp_path / "x.parquet", make_trial("a/b"))


def test_read_trial_reports_file_and_column(tmp_path):
    path = tmp_path / "bad.parquet"
    table = pa.table(
        {
            "t": [0.0, 0.1],
            "x": [0.0, 0.0],
            "y": [0.0, 0.0],
            "z": [0.0, 0.0],
            "qx": [0.0, 0.0],
            "qy": [0.0, 0.0],
            "qz": [0.0, 0.0],
        }
    )
    meta = {META_KEY: json.dumps({"trial_id": "bad", **make_meta()}).encode()}
    pq.write_table(table.replace_schema_metadata(meta), path)
    with pytest.raises(ValueError, match=r"bad.parquet: missing column\(s\) \['qw'\]"):
        read_trial(path)
    pq.write_table(table, path)
    with pytest.raises(ValueError, match=re.escape("no 'proact.trial' key")):
        read_trial(path)
    path.write_text("not parquet")
    with pytest.raises(ValueError, match="not a readable Parquet file"):
        read_trial(path)
    with pytest.raises(FileNotFoundError):
        read_trial(tmp_path / "missing.parquet")


def write_dataset(root, trials, info=None):
    for tr in trials:
        write_trial(root / trial_file(tr.trial_id), tr)
    write_dataset_index(root, trials, info or {"preset": "tiny", "seed": 1, "created_by": "test"})


def test_dataset_directory_round_trip(tmp_path):
    trials = [
        make_trial("p01_t00"),
        make_trial("p01_t01", split="test"),
        make_trial("p02_t00", pair="pair02", persons=["p03", "p04"], n=80),
    ]
    write_dataset(tmp_path, trials)
    ds = open_dataset(tmp_path)
    assert len(ds) == 3
    assert (
        ds.info["format"] == "proact-dataset"
        and ds.info["version"] == 1
        and ds.info["n_trials"] == 3
    )
    assert ds.info["preset"] == "tiny"
    row = ds.metadata.set_index("trial_id").loc["p02_t00"]
    assert (
        row["persons"] == "p03;p04"
        and row["n_samples"] == 80
        and row["file"] == "trials/p02_t00.parquet"
    )
    assert row["duration_s"] == pytest.approx(79 / 200.0)
    assert ds.trial_ids("test") == ["p01_t01"]
    assert [t.trial_id for t in ds.trials("train")] == ["p01_t00", "p02_t00"]
    np.testing.assert_array_equal(ds.trial("p02_t00").pose7, trials[2].pose7)
    assert ds.layout_names() == ["train_open"]


def test_fingerprint_is_stable_and_sees_changes(tmp_path):
    trials = [make_trial("a"), make_trial("b")]
    write_dataset(tmp_path, trials)
    f1 = open_dataset(tmp_path).fingerprint()
    assert f1 == open_dataset(tmp_path).fingerprint() and len(f1) == 12
    write_trial(tmp_path / trial_file("b"), make_trial("b", n=60))  # same id, other content
    write_dataset_index(
        tmp_path,
        [make_trial("a"), make_trial("b", n=60)],
        {"preset": "tiny", "seed": 1, "created_by": "test"},
    )
    assert open_dataset(tmp_path).fingerprint() != f1


def test_dataset_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=re.escape("no dataset.json")):
        open_dataset(tmp_path)
    tr = make_trial("a")
    with pytest.raises(
        FileNotFoundError, match=re.escape("file 'trials/a.parquet' does not exist")
    ):
        write_dataset_index(tmp_path, [tr], {})
    write_trial(tmp_path / trial_file("a"), tr)
    with pytest.raises(ValueError, match="duplicate trial ids"):
        write_dataset_index(tmp_path, [tr, index_row(tr)], {})
    write_dataset_index(tmp_path, [tr], {})
    (tmp_path / "dataset.json").write_text(
        json.dumps({"format": "proact-dataset", "version": 2, "n_trials": 1})
    )
    with pytest.raises(ValueError, match="unsupported dataset version 2"):
        open_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text(
        json.dumps({"format": "proact-dataset", "version": 1, "n_trials": 1})
    )
    write_trial(
        tmp_path / trial_file("a"), make_trial("other")
    )  # file content disagrees with the index
    with pytest.raises(ValueError, match="holds trial 'other' but the index says 'a'"):
        list(open_dataset(tmp_path).trials())
