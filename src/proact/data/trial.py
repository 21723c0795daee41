"""One trial and one dataset directory: the project's data format (``docs/data_format.md``).

A trial is the carried object's pose in the world over time plus its metadata:

- ``t`` (N,) float64, s from the trial start, strictly increasing,
- ``pose7`` (N, 7) float64, ``[x, y, z, qx, qy, qz, qw]`` in m, unit quaternions, sign continuous,
- ``meta``: ``pair, persons, layout, behaviour, object, seed, rate_hz, split, source`` (required)
  and any further JSON-serialisable keys.

File: Parquet, columns ``t, x, y, z, qx, qy, qz, qw`` (float64); the JSON object stored under the
schema metadata key ``proact.trial`` is ``meta`` plus the reserved key ``trial_id``.

A dataset directory::

    DIR/dataset.json        {"format": "proact-dataset", "version": 1, "preset", "seed",
                             "created_by", "n_trials", ...}
    DIR/metadata.parquet    one row per trial (INDEX_COLUMNS)
    DIR/trials/<trial_id>.parquet
    DIR/layouts/<layout>.yaml   workspace files (proact.workspace.save_workspace)

Everybody reads and writes trials through this module; readers validate and name the file, the
column and the row of what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from proact.errors import DataFileError, InputError
from proact.io_atomic import atomic_path, write_json

if TYPE_CHECKING:
    from proact.workspace import Workspace

__all__ = [
    "COLUMNS",
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "INDEX_COLUMNS",
    "META_KEY",
    "POSE_COLUMNS",
    "REQUIRED_META",
    "SPLITS",
    "Dataset",
    "Trial",
    "index_row",
    "open_dataset",
    "read_trial",
    "trial_file",
    "validate_trial",
    "write_dataset_index",
    "write_trial",
]

POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")
COLUMNS = ("t", *POSE_COLUMNS)
META_KEY = b"proact.trial"
SPLITS = ("train", "test")
DATASET_FORMAT = "proact-dataset"
DATASET_VERSION = 1

#: Required metadata keys and the Python types their values must have.
REQUIRED_META: dict[str, type | tuple[type, ...]] = {
    "pair": str,
    "persons": list,
    "layout": str,
    "behaviour": str,
    "object": str,
    "seed": int,
    "rate_hz": (int, float),
    "split": str,
    "source": str,
}

INDEX_COLUMNS = (
    "trial_id",
    "file",
    "pair",
    "persons",
    "layout",
    "behaviour",
    "object",
    "seed",
    "rate_hz",
    "split",
    "n_samples",
    "duration_s",
)

#: Stored quaternions must be unit to this tolerance (|‖q‖ − 1|). Importers normalise
#: (proact.data.checks); this only catches files written by something else.
STORED_QUAT_TOL = 1e-6

_TRIAL_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")


@dataclass
class Trial:
    """One demonstration: object pose ``pose7`` (N, 7) at times ``t`` (N,) s, and ``meta``.

    Construction only fixes dtypes and checks shapes; :func:`validate_trial` checks the content
    (it runs in :func:`read_trial` and :func:`write_trial`).
    """

    trial_id: str
    t: np.ndarray
    pose7: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.ascontiguousarray(self.t, dtype=np.float64)
        self.pose7 = np.ascontiguousarray(self.pose7, dtype=np.float64)
        if self.t.ndim != 1:
            raise ValueError(f"trial {self.trial_id!r}: t must be 1-D, got shape {self.t.shape}")
        if self.pose7.shape != (self.t.shape[0], 7):
            raise ValueError(
                f"trial {self.trial_id!r}: pose7 must have shape ({self.t.shape[0]}, 7) to match "
                f"t, got {self.pose7.shape}"
            )
        self.meta = dict(self.meta)

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.n_samples else 0.0

    def T_world_obj(self) -> np.ndarray:
        """The poses as homogeneous transforms (N, 4, 4)."""
        from proact.geometry.lie import pose7_to_matrix

        return pose7_to_matrix(self.pose7)


def trial_file(trial_id: str) -> str:
    """Path of a trial's file relative to the dataset directory."""
    return f"trials/{trial_id}.parquet"


def _first_bad_row(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def validate_trial(trial: Trial, where: str | None = None) -> None:
    """Raise DataFileError (message starts with ``where``, e.g. the file) unless ``trial`` is valid.

    Checks: trial id usable as a file name; at least 2 samples; finite values (names column and
    row); ``t`` strictly increasing; unit quaternions (to 1e-6); consecutive quaternions with a
    non-negative dot product; required meta keys with the right types; ``split`` in SPLITS; meta
    JSON-serialisable.
    """
    w = where or f"trial {trial.trial_id!r}"
    if not isinstance(trial.trial_id, str) or not _TRIAL_ID.match(trial.trial_id):
        raise DataFileError(
            f"{w}: trial_id {trial.trial_id!r} must be non-empty and use only letters, digits, "
            "'_', '.', '-' (it names the trial's file)"
        )
    n = trial.n_samples
    if n < 2:
        raise DataFileError(f"{w}: a trial needs at least 2 samples, got {n}")
    data = np.column_stack([trial.t, trial.pose7])
    bad = ~np.isfinite(data)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DataFileError(
            f"{w}: column {COLUMNS[col]!r}, row {row}: non-finite value {data[row, col]}"
        )
    dt = np.diff(trial.t)
    if np.any(dt <= 0):
        k = _first_bad_row(dt <= 0) + 1
        raise DataFileError(
            f"{w}: column 't' must be strictly increasing; row {k} has t = {float(trial.t[k])!r} "
            f"after t = {float(trial.t[k - 1])!r} at row {k - 1}"
        )
    q = trial.pose7[:, 3:]
    norm_err = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    if np.any(norm_err > STORED_QUAT_TOL):
        k = _first_bad_row(norm_err > STORED_QUAT_TOL)
        raise DataFileError(
            f"{w}: columns qx..qw, row {k}: quaternion norm {np.linalg.norm(q[k]):.9f} is not 1 "
            f"(tolerance {STORED_QUAT_TOL})"
        )
    dots = np.sum(q[1:] * q[:-1], axis=1)
    if np.any(dots < 0):
        k = _first_bad_row(dots < 0) + 1
        raise DataFileError(
            f"{w}: columns qx..qw, row {k}: quaternion sign flips (q and -q): the sequence must be "
            "sign continuous (proact.geometry.lie.quat_make_continuous)"
        )
    _validate_meta(trial.meta, w)


def _validate_meta(meta: Mapping[str, Any], w: str) -> None:
    for key, typ in REQUIRED_META.items():
        if key not in meta:
            raise DataFileError(f"{w}: meta is missing required key {key!r}")
        value = meta[key]
        if isinstance(value, bool) or not isinstance(value, typ):
            raise DataFileError(
                f"{w}: meta[{key!r}] = {value!r} has the wrong type (expected {typ})"
            )
    if not all(isinstance(p, str) for p in meta["persons"]):
        raise DataFileError(
            f"{w}: meta['persons'] must be a list of strings, got {meta['persons']!r}"
        )
    if any(";" in p for p in meta["persons"]):
        raise DataFileError(f"{w}: person ids may not contain ';' (the index joins them with it)")
    rate = float(meta["rate_hz"])
    if not (math.isfinite(rate) and rate > 0):
        raise DataFileError(
            f"{w}: meta['rate_hz'] must be a positive number, got {meta['rate_hz']!r}"
        )
    if meta["split"] not in SPLITS:
        raise DataFileError(f"{w}: meta['split'] must be one of {SPLITS}, got {meta['split']!r}")
    if "trial_id" in meta:
        raise DataFileError(f"{w}: 'trial_id' is reserved and may not be a meta key")
    try:
        json.dumps(dict(meta), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DataFileError(f"{w}: meta is not JSON-serialisable: {exc}") from None


def write_trial(path: str | Path, trial: Trial) -> None:
    """Validate ``trial`` and write it to ``path`` (Parquet), atomically."""
    path = Path(path)
    validate_trial(trial, f"{path} (writing trial {trial.trial_id!r})")
    columns = {"t": pa.array(trial.t, type=pa.float64())}
    for i, name in enumerate(POSE_COLUMNS):
        columns[name] = pa.array(trial.pose7[:, i], type=pa.float64())
    table = pa.table(columns)
    header = {"trial_id": trial.trial_id, **trial.meta}
    table = table.replace_schema_metadata({META_KEY: json.dumps(header, allow_nan=False).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_table_with_header(
    path: str | Path, key: bytes, kind: str, hint: str = ""
) -> tuple[pa.Table, dict]:
    """A Parquet table and the JSON object stored under schema-metadata `key` (trial files and
    episode logs share this layout); errors name the file and say which `kind` of file was
    expected."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {kind} not found")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataFileError(f"{path}: not a readable Parquet file: {exc}") from None
    raw = (table.schema.metadata or {}).get(key)
    if raw is None:
        article = "an" if kind[0] in "aeiou" else "a"
        raise DataFileError(
            f"{path}: Parquet schema metadata has no {key.decode()!r} key (not "
            f"{article} {kind}{hint})"
        )
    try:
        header = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: metadata {key.decode()!r} is not valid JSON: {exc}") from None
    if not isinstance(header, dict):
        raise DataFileError(f"{path}: metadata {key.decode()!r} must be a JSON object")
    return table, header


def read_trial(path: str | Path) -> Trial:
    """Read and validate a trial file; errors name the file, the column and the row."""
    path = Path(path)
    table, header = read_table_with_header(path, META_KEY, "trial file")
    trial_id = header.pop("trial_id", path.stem)
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise DataFileError(f"{path}: missing column(s) {missing} (expected {list(COLUMNS)})")
    arrays = []
    for name in COLUMNS:
        col = table.column(name)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise DataFileError(f"{path}: column {name!r} has type {col.type}, expected float64")
        if col.null_count:
            row = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise DataFileError(f"{path}: column {name!r}, row {row}: missing value")
        arrays.append(col.to_numpy().astype(np.float64))
    data = np.column_stack(arrays) if arrays[0].size else np.zeros((0, len(COLUMNS)))
    trial = Trial(trial_id=str(trial_id), t=data[:, 0], pose7=data[:, 1:], meta=header)
    validate_trial(trial, str(path))
    return trial


# --------------------------------------------------------------------------- dataset directory


def index_row(trial: Trial, file: str | None = None) -> dict[str, Any]:
    """The ``metadata.parquet`` row of ``trial`` (``file`` defaults to ``trials/<id>.parquet``)."""
    m = trial.meta
    return {
        "trial_id": trial.trial_id,
        "file": file if file is not None else trial_file(trial.trial_id),
        "pair": m["pair"],
        "persons": ";".join(m["persons"]),
        "layout": m["layout"],
        "behaviour": m["behaviour"],
        "object": m["object"],
        "seed": int(m["seed"]),
        "rate_hz": float(m["rate_hz"]),
        "split": m["split"],
        "n_samples": trial.n_samples,
        "duration_s": trial.duration_s,
    }


def write_dataset_index(
    directory: str | Path, trials_meta: Iterable[Trial | Mapping[str, Any]], info: Mapping[str, Any]
) -> None:
    """Write ``metadata.parquet`` and then ``dataset.json`` (last: its presence marks a complete
    dataset) for trials already written under ``directory``.

    ``trials_meta``: :class:`Trial` objects (their file is ``trials/<id>.parquet``) or rows with
    the keys of INDEX_COLUMNS (``persons`` a list or a ";"-joined string). ``info``: ``preset``,
    ``seed``, ``created_by`` and any further JSON keys; ``format``, ``version``, ``n_trials`` are
    set here.
    """
    directory = Path(directory)
    rows = []
    for item in trials_meta:
        row = index_row(item) if isinstance(item, Trial) else dict(item)
        missing = [c for c in INDEX_COLUMNS if c not in row]
        if missing:
            raise DataFileError(
                f"{directory}: index row {row.get('trial_id')!r} is missing {missing}"
            )
        if isinstance(row["persons"], (list, tuple)):
            row["persons"] = ";".join(row["persons"])
        if row["split"] not in SPLITS:
            raise DataFileError(
                f"{directory}: trial {row['trial_id']!r}: split {row['split']!r} not in {SPLITS}"
            )
        if not (directory / row["file"]).is_file():
            raise FileNotFoundError(
                f"{directory}: trial {row['trial_id']!r}: file {row['file']!r} does not exist"
            )
        rows.append({c: row[c] for c in INDEX_COLUMNS})
    ids = [r["trial_id"] for r in rows]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise DataFileError(f"{directory}: duplicate trial ids in the index: {dupes}")
    frame = _index_frame(rows)
    with atomic_path(directory / "metadata.parquet") as tmp:
        pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), tmp)
    reserved = {"format": DATASET_FORMAT, "version": DATASET_VERSION, "n_trials": len(rows)}
    header = {"preset": None, "seed": None, "created_by": None, **dict(info), **reserved}
    write_json(directory / "dataset.json", header)


def _index_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=list(INDEX_COLUMNS))
    dtypes = {"seed": "int64", "rate_hz": "float64", "n_samples": "int64", "duration_s": "float64"}
    for c in INDEX_COLUMNS:
        frame[c] = frame[c].astype(dtypes.get(c, "object"))
    return frame


class Dataset:
    """An opened dataset directory. ``metadata`` is the index (one row per trial)."""

    def __init__(self, root: Path, info: dict[str, Any], metadata: pd.DataFrame) -> None:
        self.root = root
        self.info = info
        self.metadata = metadata

    def __len__(self) -> int:
        return len(self.metadata)

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r}, n_trials={len(self)})"

    def _rows(self, split: str | None) -> pd.DataFrame:
        if split is None:
            return self.metadata
        if split not in SPLITS:
            raise InputError(f"split must be one of {SPLITS} or None, got {split!r}")
        return self.metadata[self.metadata["split"] == split]

    def trial_ids(self, split: str | None = None) -> list[str]:
        return list(self._rows(split)["trial_id"])

    def trials(self, split: str | None = None) -> Iterator[Trial]:
        """Read the trials (in index order), optionally only one split."""
        for trial_id, file in zip(
            self._rows(split)["trial_id"], self._rows(split)["file"], strict=True
        ):
            yield self._read(trial_id, file)

    def trial(self, trial_id: str) -> Trial:
        rows = self.metadata[self.metadata["trial_id"] == trial_id]
        if rows.empty:
            raise InputError(f"{self.root}: no trial {trial_id!r} in the index")
        return self._read(trial_id, rows["file"].iloc[0])

    def _read(self, trial_id: str, file: str) -> Trial:
        path = self.root / file
        trial = read_trial(path)
        if trial.trial_id != trial_id:
            raise DataFileError(
                f"{path}: holds trial {trial.trial_id!r} but the index says {trial_id!r}"
            )
        return trial

    def layout_names(self) -> list[str]:
        return sorted(set(self.metadata["layout"]))

    def layout(self, name: str) -> Workspace:
        """The workspace file ``layouts/<name>.yaml`` (with its reference path)."""
        from proact.workspace import load_workspace

        path = self.root / "layouts" / f"{name}.yaml"
        if not path.is_file():
            raise FileNotFoundError(f"{self.root}: no layout file layouts/{name}.yaml")
        return load_workspace(path)

    def fingerprint(self) -> str:
        """Short content hash (12 hex digits): what the trials hold, not how the files are written.

        SHA-256 over the info (``dataset.json``), the index rows, every trial's time and pose
        columns (as little-endian float64 bytes) and metadata header (canonical JSON), and the
        text of each ``layouts/*.yaml``. Independent of the Parquet writer (library version,
        compression, statistics), which changes file sizes but not content: the fingerprint of
        dataset version 1 hashed file sizes, and a regeneration on another machine with identical
        trials got another fingerprint. Reads every trial (a few seconds for the default dataset).
        """
        h = hashlib.sha256()
        h.update(json.dumps(self.info, sort_keys=True).encode())
        h.update(self.metadata.to_json(orient="records", double_precision=15).encode())
        for trial in self.trials():
            h.update(trial.trial_id.encode() + b"\0")
            h.update(np.ascontiguousarray(trial.t, dtype="<f8").tobytes())
            h.update(np.ascontiguousarray(trial.pose7, dtype="<f8").tobytes())
            h.update(json.dumps(trial.meta, sort_keys=True, allow_nan=False).encode())
        for p in sorted((self.root / "layouts").glob("*.yaml")):
            h.update(f"{p.name}\0".encode() + p.read_bytes())
        return h.hexdigest()[:12]


def open_dataset(directory: str | Path) -> Dataset:
    """Open a dataset directory, checking ``dataset.json`` and the index columns."""
    root = Path(directory)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: dataset directory not found")
    info_path = root / "dataset.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"{root}: not a proact dataset (no dataset.json)")
    from proact.config_files import DuplicateKeyError, loads_json_strict

    try:
        info = loads_json_strict(info_path.read_text(encoding="utf-8"))
    except DuplicateKeyError as exc:
        raise DataFileError(f"{info_path}: {exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataFileError(f"{info_path}: invalid JSON: {exc}") from None
    if not isinstance(info, dict) or info.get("format") != DATASET_FORMAT:
        raise DataFileError(f"{info_path}: 'format' must be {DATASET_FORMAT!r}")
    if info.get("version") != DATASET_VERSION:
        raise DataFileError(
            f"{info_path}: unsupported dataset version {info.get('version')!r} (this code reads "
            f"{DATASET_VERSION})"
        )
    index_path = root / "metadata.parquet"
    if not index_path.is_file():
        raise FileNotFoundError(f"{root}: missing metadata.parquet")
    try:
        metadata = pq.read_table(index_path).to_pandas()
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataFileError(f"{index_path}: not a readable Parquet file: {exc}") from None
    missing = [c for c in INDEX_COLUMNS if c not in metadata.columns]
    if missing:
        raise DataFileError(f"{index_path}: missing column(s) {missing}")
    bad_split = ~metadata["split"].isin(SPLITS)
    if bad_split.any():
        row = int(np.flatnonzero(bad_split.to_numpy())[0])
        raise DataFileError(
            f"{index_path}: column 'split', row {row}: "
            f"{metadata['split'].iloc[row]!r} not in {SPLITS}"
        )
    if metadata["trial_id"].duplicated().any():
        dupes = sorted(set(metadata["trial_id"][metadata["trial_id"].duplicated()]))
        raise DataFileError(f"{index_path}: duplicate trial ids {dupes}")
    if info.get("n_trials") != len(metadata):
        raise DataFileError(
            f"{info_path}: n_trials = {info.get('n_trials')!r} but the index has "
            f"{len(metadata)} rows"
        )
    return Dataset(root, info, metadata.reset_index(drop=True))
