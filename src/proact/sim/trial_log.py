"""The per-trial log of a human-robot episode: what happened at every control tick, as Parquet.

Columns (float64, one row per logged tick; groups in `COLUMN_GROUPS`):

| group | columns | what |
|---|---|---|
| ``t`` | ``t`` | s since the trial start |
| ``pose7`` | ``x y z qx qy qz qw`` | object pose in the world (true), as in a dyad trial file |
| ``twist_obj_body`` | ``obj_vx .. obj_wz`` | object body twist (linear, angular), ``obj`` frame |
| ``ee_pose7`` | ``ee_x .. ee_qw`` | ``ee`` pose in the world (true) |
| ``twist_ee_body`` | ``ee_vx .. ee_wz`` | ``ee`` body twist |
| ``wrench_ee`` | ``wrench_fx .. wrench_tz`` | F/T reading (zeroed), ``ee`` frame |
| ``wrench_ee_true`` | ``wrench_true_fx .. _tz`` | the true grasp wrench on the cup, ``ee`` frame |
| ``u`` | ``u_qd1 .. u_qd6 u_vx u_vy u_wz`` | the command received this tick (before clipping) |
| ``q_arm`` | ``q1 .. q6`` | arm joint positions (rad) |
| ``base_pose`` | ``base_x base_y base_yaw`` | true base pose in the world |
| ``base_pose_odom`` | ``odom_x odom_y odom_yaw`` | the base's odometry |
| ``person_xy`` | ``person_x person_y`` | the person's body centre (m) |
| ``person_wrench`` | ``person_fx .. person_tz`` | the person's hands on the object (grip, world) |
| ``grasp`` | ``grasp_load grasp_attached`` | suction load (1 = the holding limit), 1/0 attached |

Row 0 is the state at ``t = 0`` after `reset` with the command that follows it still unknown
(``u`` = 0); row k > 0 is the state after the k-th command, which its ``u`` columns hold.

Schema metadata: ``proact.episode`` holds the episode's settings and outcome as JSON (format,
version, trial_id, layout and the whole workspace, reference route, person parameters,
configuration, seed, controller, object, rates, the component parameters, ``events`` = a list of
``{t, kind, detail}``, ``termination``, ``outcome``); ``proact.trial`` holds the trial-contract
header (``docs/data_format.md``), so `proact.data.trial.read_trial` reads the object pose of an
episode log like any dyad trial. Files are written atomically.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from proact.data.trial import META_KEY as TRIAL_META_KEY
from proact.data.trial import POSE_COLUMNS, read_table_with_header
from proact.errors import DataFileError
from proact.geometry.lie import quat_make_continuous
from proact.io_atomic import atomic_path
from proact.rates import CONTROL_RATE_HZ

if TYPE_CHECKING:
    from proact.workspace import Workspace

__all__ = [
    "COLUMNS",
    "COLUMN_GROUPS",
    "EPISODE_FORMAT",
    "EPISODE_META_KEY",
    "EPISODE_VERSION",
    "TrialLog",
    "TrialLogRecorder",
    "is_episode_log",
    "read_trial_log",
    "write_trial_log",
]

EPISODE_META_KEY = b"proact.episode"
EPISODE_FORMAT = "proact-episode"
EPISODE_VERSION = 1


def _axes(prefix: str, names: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{prefix}{n}" for n in names)


_TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
_WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")

COLUMN_GROUPS: dict[str, tuple[str, ...]] = {
    "t": ("t",),
    "pose7": POSE_COLUMNS,
    "twist_obj_body": _axes("obj_", _TWIST),
    "ee_pose7": _axes("ee_", POSE_COLUMNS),
    "twist_ee_body": _axes("ee_", _TWIST),
    "wrench_ee": _axes("wrench_", _WRENCH),
    "wrench_ee_true": _axes("wrench_true_", _WRENCH),
    "u": ("u_qd1", "u_qd2", "u_qd3", "u_qd4", "u_qd5", "u_qd6", "u_vx", "u_vy", "u_wz"),
    "q_arm": ("q1", "q2", "q3", "q4", "q5", "q6"),
    "base_pose": ("base_x", "base_y", "base_yaw"),
    "base_pose_odom": ("odom_x", "odom_y", "odom_yaw"),
    "person_xy": ("person_x", "person_y"),
    "person_wrench": _axes("person_", _WRENCH),
    "grasp": ("grasp_load", "grasp_attached"),
}
COLUMNS: tuple[str, ...] = tuple(c for cols in COLUMN_GROUPS.values() for c in cols)
_SLICES: dict[str, slice] = {}
_start = 0
for _name, _cols in COLUMN_GROUPS.items():
    _SLICES[_name] = slice(_start, _start + len(_cols))
    _start += len(_cols)
N_COLUMNS = len(COLUMNS)
_QUAT_SLICES = (slice(4, 8), slice(_SLICES["ee_pose7"].start + 3, _SLICES["ee_pose7"].stop))


@dataclass
class TrialLog:
    """A logged episode: ``data`` (N, len(COLUMNS)) float64 and ``meta`` (JSON-serialisable)."""

    data: NDArray[np.float64]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.data = np.ascontiguousarray(self.data, dtype=np.float64)
        if self.data.ndim != 2 or self.data.shape[1] != N_COLUMNS:
            raise ValueError(
                f"TrialLog.data: expected shape (N, {N_COLUMNS}), got {self.data.shape}"
            )

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def group(self, name: str) -> NDArray[np.float64]:
        """The columns of group `name` (`COLUMN_GROUPS`), shape (N, k) (``t``: (N,))."""
        if name not in _SLICES:
            raise ValueError(f"unknown column group {name!r}; groups: {', '.join(COLUMN_GROUPS)}")
        block = self.data[:, _SLICES[name]]
        return block[:, 0] if name == "t" else block

    def column(self, name: str) -> NDArray[np.float64]:
        try:
            return self.data[:, COLUMNS.index(name)]
        except ValueError:
            raise ValueError(f"unknown column {name!r}") from None

    @property
    def t(self) -> NDArray[np.float64]:
        return self.group("t")

    @property
    def pose7(self) -> NDArray[np.float64]:
        return self.group("pose7")

    @property
    def events(self) -> list[dict[str, Any]]:
        return list(self.meta.get("events", []))

    @property
    def trial_id(self) -> str:
        return str(self.meta.get("trial_id", "episode"))

    def workspace(self) -> Workspace:
        """The layout the episode ran in (stored whole in the metadata)."""
        from proact.workspace import parse_workspace

        if "workspace" not in self.meta:
            raise DataFileError(f"episode log {self.trial_id!r}: metadata has no 'workspace'")
        return parse_workspace(self.meta["workspace"], source=f"episode log {self.trial_id!r}")


class TrialLogRecorder:
    """Preallocated rows for up to `capacity` ticks; `append` one row (a sequence of
    ``len(COLUMNS)`` floats), `finish` gives the `TrialLog`."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"TrialLogRecorder: capacity must be >= 1, got {capacity}")
        self._data = np.empty((int(capacity), N_COLUMNS))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, row: list[float]) -> None:
        if self._n >= self._data.shape[0]:  # longer than planned: grow (amortised)
            self._data = np.concatenate([self._data, np.empty_like(self._data)])
        self._data[self._n] = row
        self._n += 1

    def finish(self, meta: Mapping[str, Any]) -> TrialLog:
        data = self._data[: self._n].copy()
        for sl in _QUAT_SLICES:  # unit, sign-continuous quaternions (the trial contract)
            q = data[:, sl]
            q /= np.linalg.norm(q, axis=1, keepdims=True)
            if len(q) > 1:
                data[:, sl] = quat_make_continuous(q)
        return TrialLog(data=data, meta=dict(meta))


def _trial_header(log: TrialLog) -> dict[str, Any]:
    """The `proact.data.trial` header: trial_id and the contract's required keys."""
    m = log.meta
    person = m.get("person", {}).get("person_id", "person")
    return {
        "trial_id": log.trial_id,
        "pair": f"robot-{person}",
        "persons": [str(person)],
        "layout": str(m.get("layout", "")),
        "behaviour": "normal",
        "object": str(m.get("object", {}).get("name", "")),
        "seed": int(m.get("seed", 0)),
        "rate_hz": float(m.get("log_rate_hz", CONTROL_RATE_HZ)),
        "split": "test",
        "source": "sim:episode",
        "configuration": m.get("configuration"),
        "controller": m.get("controller"),
        "outcome": m.get("outcome"),
    }


def write_trial_log(path: str | Path, log: TrialLog) -> None:
    """Write `log` to `path` (Parquet, atomically)."""
    path = Path(path)
    if len(log) < 1:
        raise ValueError(f"{path}: an episode log needs at least one row")
    if not np.all(np.isfinite(log.data)):
        row, col = np.argwhere(~np.isfinite(log.data))[0]
        raise ValueError(f"{path}: column {COLUMNS[col]!r}, row {row}: non-finite value")
    meta = {"format": EPISODE_FORMAT, "version": EPISODE_VERSION, **log.meta}
    try:
        meta_json = json.dumps(meta, allow_nan=False)
        header_json = json.dumps(_trial_header(log), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: episode metadata is not JSON-serialisable: {exc}") from None
    table = pa.table(
        {name: pa.array(log.data[:, i], type=pa.float64()) for i, name in enumerate(COLUMNS)}
    )
    table = table.replace_schema_metadata(
        {EPISODE_META_KEY: meta_json.encode(), TRIAL_META_KEY: header_json.encode()}
    )
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def is_episode_log(path: str | Path) -> bool:
    """True if `path` is a Parquet file with episode metadata (False for a dyad trial file)."""
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataFileError(f"{path}: not a readable Parquet file: {exc}") from None
    return EPISODE_META_KEY in (schema.metadata or {})


def read_trial_log(path: str | Path) -> TrialLog:
    """Read an episode log written by `write_trial_log`; errors name the file and the column."""
    path = Path(path)
    table, meta = read_table_with_header(path, EPISODE_META_KEY, "episode log", "; a dyad trial?")
    if meta.get("format") != EPISODE_FORMAT:
        raise DataFileError(
            f"{path}: metadata format must be {EPISODE_FORMAT!r}, got {meta.get('format')!r}"
        )
    if meta.get("version") != EPISODE_VERSION:
        raise DataFileError(
            f"{path}: episode log version {meta.get('version')!r} is not supported "
            f"(expected {EPISODE_VERSION})"
        )
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise DataFileError(f"{path}: missing column(s) {missing}")
    cols = []
    for name in COLUMNS:
        col = table.column(name)
        if not pa.types.is_floating(col.type):
            raise DataFileError(f"{path}: column {name!r} has type {col.type}, expected float64")
        if col.null_count:
            raise DataFileError(f"{path}: column {name!r} has missing values")
        cols.append(col.to_numpy().astype(np.float64))
    data = np.column_stack(cols) if cols[0].size else np.zeros((0, N_COLUMNS))
    meta.pop("format")
    meta.pop("version")
    return TrialLog(data=data, meta=meta)
