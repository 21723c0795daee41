"""Validation and cleaning of imported pose time series, shared by every importer.

:func:`validate_and_clean` takes raw times and poses from a source (CSV file, bag topic) and
returns clean segments, or raises DataFileError naming the source, the row and the column:

=============================  ==============================================================
problem                        handling
=============================  ==============================================================
no samples, wrong shape        error
NaN / inf                      error naming row and column
duplicate / decreasing time    error naming both rows
millimetres instead of metres  detected (rule below); ``units="auto"`` converts with a warning,
                               ``units="m"`` rejects, ``units="mm"`` always divides by 1000
non-unit quaternion            ``|‖q‖ − 1| <= quat_norm_tol``: normalised (warning when above
                               1e-6); beyond the tolerance (or ‖q‖ = 0): error naming the row
quaternion sign flips          made continuous (q ≡ −q), counted in the log
time steps in the wrong unit   median step > ``gap_threshold_s`` or < :data:`MIN_TIME_STEP_S`:
                               one error naming the median step and the unit that fits
                               (``--time-unit ms``), instead of a gap at every sample
gap longer than threshold      ``on_gap="split"``: split into segments (warning);
                               ``on_gap="reject"``: error naming the rows and the gap
jump (one implausible step)    a step faster than :data:`MAX_OBJECT_SPEED` over more than
                               :data:`JUMP_MIN_STEP_M`, or turning faster than
                               :data:`MAX_OBJECT_ANGULAR_SPEED` by more than
                               :data:`JUMP_MIN_ANGLE_RAD`: ``on_jump="split"`` cuts the series
                               there like a gap (warning naming the line and the value; pieces
                               shorter than :data:`GLITCH_MAX_S` next to a jump are dropped as
                               the glitch itself); ``on_jump="reject"``: error
sustained implausible motion   speed over :data:`PLAUSIBILITY_WINDOW_S` above
                               :data:`MAX_OBJECT_SPEED`, or acceleration between consecutive
                               windows above :data:`MAX_OBJECT_ACCEL`: error naming the line and
                               the value (wrong units, or a glitch the exporter interpolated)
vertical range implausible     warning (a Y-up export read as Z-up)
=============================  ==============================================================

Plausibility limits: :mod:`proact.data.plausibility` (the jump and sustained-motion checks and
their constants, re-exported here).

Millimetre rule (positions in the source's length unit): the data is taken to be in mm when
the median distance from the origin exceeds :data:`MM_MEDIAN_NORM` (50, i.e. 50 m if it were
metres: larger than any motion-capture room) or the median speed between samples exceeds
:data:`MM_MEDIAN_SPEED` (20 per s, i.e. 20 m/s: no carried object moves that fast). Medians make
the rule robust to single outliers; either test alone suffices, so a recording near the origin
(small norms) is still caught by its speed and a stationary one far from the origin by its norm.
"""

from __future__ import annotations

import itertools
import logging
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from proact.data.plausibility import (
    GLITCH_MAX_S,
    check_jump_runs,
    check_sustained,
    find_jumps,
    row_label,
)
from proact.data.trial import COLUMNS, Trial
from proact.errors import DataFileError, InputError
from proact.geometry.lie import quat_make_continuous

__all__ = [
    "IMPORT_META_DEFAULTS",
    "MIN_TIME_STEP_S",
    "MM_MEDIAN_NORM",
    "MM_MEDIAN_SPEED",
    "TIME_UNITS",
    "CleanOptions",
    "DataWarning",
    "estimate_rate_hz",
    "looks_like_millimetres",
    "safe_trial_id",
    "segments_to_trials",
    "to_z_up",
    "validate_and_clean",
]

log = logging.getLogger(__name__)

MM_MEDIAN_NORM = 50.0
MM_MEDIAN_SPEED = 20.0
#: Below this deviation of ‖q‖ from 1 a quaternion is normalised silently (float round-off,
#: exports printed with 6 decimals).
QUAT_SILENT_TOL = 1e-6
#: Vertical-axis plausibility: warn when the z range exceeds this (m) and twice the horizontal
#: range.
UP_AXIS_MIN_RANGE = 1.0

#: Seconds per unit of a time column (``--time-unit``).
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: A median time step below this (s; 10 kHz) is no motion-capture rate: the time unit is wrong.
MIN_TIME_STEP_S = 1e-4


Segment = tuple[np.ndarray, np.ndarray]


class DataWarning(UserWarning):
    """Something in imported data was repaired (units, quaternion norms, gaps or jumps split).

    ``source`` (file, file:topic) and ``line`` (``"line 12"``, ``"message 3"``, or None for the
    whole input) say where; ``str(w)`` is the one-line message ``"SOURCE: LINE: what was done"``.
    """

    def __init__(self, message: str, source: str | None = None, line: str | None = None) -> None:
        super().__init__(message)
        self.source = source
        self.line = line


def data_warning(source: str, what: str, line: str | None = None, *, stacklevel: int = 3) -> None:
    """Emit a :class:`DataWarning` ``"source: line: what"`` (one line)."""
    text = f"{source}: {line}: {what}" if line else f"{source}: {what}"
    warnings.warn(DataWarning(" ".join(text.split()), source, line), stacklevel=stacklevel)


def _warn(msg: str, source: str | None = None, line: str | None = None) -> None:
    warnings.warn(DataWarning(" ".join(msg.split()), source, line), stacklevel=3)


def suggest_time_unit(median_step: float, unit: str = "s") -> str | None:
    """The unit of :data:`TIME_UNITS` under which a median time step of ``median_step`` s (the
    column read as ``unit``) is a usual motion-capture rate (20 Hz to 1 kHz), if another unit than
    ``unit`` is the only one that fits."""
    raw = median_step / TIME_UNITS[unit]
    fits = [
        u
        for u, scale in TIME_UNITS.items()
        if 1e-3 * (1 - 1e-9) <= raw * scale <= 0.05 * (1 + 1e-9)
    ]
    return fits[0] if len(fits) == 1 and fits[0] != unit else None


def estimate_rate_hz(t: np.ndarray) -> float:
    """Nominal sampling rate (Hz) from the median time step, rounded to 3 decimals."""
    dt = np.diff(np.asarray(t, dtype=np.float64))
    if dt.size == 0 or not np.median(dt) > 0:
        raise DataFileError(
            "cannot estimate a sampling rate from fewer than 2 increasing time stamps"
        )
    return round(float(1.0 / np.median(dt)), 3)


def looks_like_millimetres(t: np.ndarray, p: np.ndarray) -> tuple[bool, float, float]:
    """(verdict, median |p|, median speed) of the millimetre rule (module docstring)."""
    median_norm = float(np.median(np.linalg.norm(p, axis=1)))
    if len(t) > 1:
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
        median_speed = float(np.median(speed))
    else:
        median_speed = 0.0
    return (
        (median_norm > MM_MEDIAN_NORM or median_speed > MM_MEDIAN_SPEED),
        median_norm,
        median_speed,
    )


#: World-from-source rotation of a Y-up frame: +90° about x takes the source's up axis (y) to z
#: and keeps x; the source's z becomes −y (right-handed).
_Y_UP_TO_Z_UP = Rotation.from_rotvec([np.pi / 2, 0.0, 0.0])


def to_z_up(pose7: np.ndarray, up_axis: Literal["y", "z"]) -> np.ndarray:
    """Poses re-expressed in a z-up world frame.

    ``up_axis="z"``: unchanged. ``up_axis="y"`` (OptiTrack Motive's default, and most graphics
    tools): ``T_world_obj = C @ T_source_obj`` with ``C`` the rotation +90° about x, so
    ``(x, y, z)_world = (x, −z, y)_source``. The object's body frame is not changed.
    """
    if up_axis == "z":
        return np.array(pose7, dtype=np.float64, copy=True)
    if up_axis != "y":
        raise InputError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    out = np.empty_like(np.asarray(pose7, dtype=np.float64))
    out[:, :3] = _Y_UP_TO_Z_UP.apply(pose7[:, :3])
    # Normalise first: the quaternions may be checked (and rejected) later, but Rotation needs
    # a non-zero norm; zero-norm rows pass through unchanged for validate_and_clean to report.
    q = np.asarray(pose7[:, 3:], dtype=np.float64)
    norms = np.linalg.norm(q, axis=1)
    ok = norms > 0
    out[:, 3:] = q
    if ok.any():
        rotated = (_Y_UP_TO_Z_UP * Rotation.from_quat(q[ok])).as_quat()
        out[ok, 3:] = rotated * norms[ok, None]  # keep the norm so the norm check still sees it
    return out


def validate_and_clean(
    t: np.ndarray,
    pose7: np.ndarray,
    source_name: str,
    *,
    gap_threshold_s: float = 0.1,
    on_gap: Literal["split", "reject"] = "split",
    quat_norm_tol: float = 0.05,
    units: Literal["auto", "m", "mm"] = "auto",
    on_jump: Literal["split", "reject"] = "split",
    row_labels: Sequence[str] | None = None,
    columns: Sequence[str] | None = None,
    min_samples: int = 2,
    time_unit: str | None = None,
) -> list[Segment]:
    """Check and repair one pose time series; return its segments ``[(t, pose7), ...]``.

    Args:
        t: (N,) time stamps, s (absolute source time is fine; segments keep it).
        pose7: (N, 7) ``[x, y, z, qx, qy, qz, qw]`` in the source's length unit.
        source_name: names the input in every message (file, file:topic).
        gap_threshold_s: a time step longer than this (s) is a gap.
        on_gap: ``"split"`` the series at gaps, or ``"reject"`` it.
        quat_norm_tol: largest ``|‖q‖ − 1|`` that is normalised instead of rejected.
        units: ``"auto"`` (detect mm), ``"m"`` (reject what looks like mm) or ``"mm"``.
        on_jump: ``"split"`` the series at implausible single steps (jumps), or ``"reject"`` it.
        row_labels: how row i is named in messages (e.g. ``"line 12"``); default ``"row i"``.
        columns: source names of the 8 columns (t, x, y, z, qx, qy, qz, qw) for messages.
        min_samples: segments with fewer samples (after splitting) are dropped with a warning.
        time_unit: the unit the caller read the time column in (``--time-unit``), if it had a
            choice: a time-unit error then names the option that fixes it.

    Returns: segments in time order, each with t strictly increasing, positions in m, unit and
    sign-continuous quaternions. Raises ValueError if nothing usable remains.
    """
    src = source_name
    cols = list(columns) if columns is not None else list(COLUMNS)
    if len(cols) != 8:
        raise InputError(
            f"{src}: columns must name 8 columns (t and the 7 pose values), got {cols}"
        )
    if on_gap not in ("split", "reject"):
        raise InputError(f"on_gap must be 'split' or 'reject', got {on_gap!r}")
    if on_jump not in ("split", "reject"):
        raise InputError(f"on_jump must be 'split' or 'reject', got {on_jump!r}")
    if units not in ("auto", "m", "mm"):
        raise InputError(f"units must be 'auto', 'm' or 'mm', got {units!r}")
    if not (gap_threshold_s > 0 and quat_norm_tol >= 0):
        raise InputError(
            "gap_threshold_s must be > 0 and quat_norm_tol >= 0, got "
            f"{gap_threshold_s}, {quat_norm_tol}"
        )
    t = np.asarray(t, dtype=np.float64)
    pose7 = np.array(pose7, dtype=np.float64, copy=True)
    if t.ndim != 1 or pose7.shape != (t.shape[0], 7):
        raise ValueError(
            f"{src}: expected t (N,) and pose7 (N, 7), got {t.shape} and {pose7.shape}"
        )
    if t.shape[0] == 0:
        raise DataFileError(f"{src}: no samples")
    if row_labels is not None and len(row_labels) != t.shape[0]:
        raise ValueError(f"{src}: {len(row_labels)} row labels for {t.shape[0]} samples")

    data = np.column_stack([t, pose7])
    bad = ~np.isfinite(data)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        raise DataFileError(
            f"{src}: {row_label(row_labels, i)}, column {cols[c]!r}: value {data[i, c]} is not "
            f"finite ({int(bad.any(axis=1).sum())} row(s) with NaN/inf)"
        )

    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0]) + 1
        what = "duplicate timestamp" if dt[k - 1] == 0 else "timestamp decreases"
        raise DataFileError(
            f"{src}: {row_label(row_labels, k)}, column {cols[0]!r}: {what} ({float(t[k])!r} after "
            f"{float(t[k - 1])!r} at {row_label(row_labels, k - 1)}); {int(np.sum(dt <= 0))} "
            "non-increasing step(s) in total"
        )

    if dt.size:
        _check_time_steps(src, cols[0], dt, gap_threshold_s, time_unit, row_labels, t)

    mm, median_norm, median_speed = looks_like_millimetres(t, pose7[:, :3])
    evidence = f"median |p| = {median_norm:.3g}, median speed = {median_speed:.3g} per s"
    if units == "mm":
        pose7[:, :3] /= 1000.0
    elif mm and units == "auto":
        _warn(
            f"{src}: positions look like millimetres ({evidence}); converted to metres (--units m "
            f"refuses, --units mm states it)",
            src,
        )
        pose7[:, :3] /= 1000.0
    elif mm:
        raise DataFileError(
            f"{src}: columns {cols[1]!r}..{cols[3]!r}: positions look like millimetres, not metres "
            f"({evidence}; metres would mean > {MM_MEDIAN_NORM:g} m from the origin or > "
            f"{MM_MEDIAN_SPEED:g} m/s); pass units='mm' or 'auto' (--units)"
        )

    p = pose7[:, :3]
    z_range = float(np.ptp(p[:, 2]))
    xy_range = float(np.ptp(p[:, :2], axis=0).max())
    if z_range > UP_AXIS_MIN_RANGE and z_range > 2.0 * xy_range:
        _warn(
            f"{src}: the object moves {z_range:.2f} m vertically but only {xy_range:.2f} m "
            "horizontally: is the up axis wrong (a Y-up export read as Z-up; "
            "--up-axis y)? kept as read",
            src,
        )

    norms = np.linalg.norm(pose7[:, 3:], axis=1)
    dev = np.abs(norms - 1.0)
    if np.any(dev > quat_norm_tol):
        k = int(np.argmax(dev > quat_norm_tol))
        raise DataFileError(
            f"{src}: {row_label(row_labels, k)}, columns {cols[4]!r}..{cols[7]!r}: quaternion norm "
            f"{norms[k]:.6g} is not 1 (tolerance {quat_norm_tol}); "
            f"{int(np.sum(dev > quat_norm_tol))} such row(s)"
        )
    if np.any(dev > QUAT_SILENT_TOL):
        k = int(np.argmax(dev))
        _warn(
            f"{src}: {row_label(row_labels, k)}: {int(np.sum(dev > QUAT_SILENT_TOL))} "
            f"quaternion(s) not unit (largest deviation {dev[k]:.3g} here); normalised",
            src,
            row_label(row_labels, k),
        )
    pose7[:, 3:] /= norms[:, None]

    gaps = np.flatnonzero(dt > gap_threshold_s)
    if gaps.size and on_gap == "reject":
        k = int(gaps[0])
        raise DataFileError(
            f"{src}: {row_label(row_labels, k + 1)}, column {cols[0]!r}: gap of {dt[k]:.3f} s "
            f"after {row_label(row_labels, k)} (threshold {gap_threshold_s} s); {gaps.size} gap(s) "
            "in total (on_gap='split' / --on-gap split splits the trial instead)"
        )
    if gaps.size:
        k = int(gaps[0])
        _warn(
            f"{src}: {row_label(row_labels, k + 1)}: {gaps.size} gap(s) longer than "
            f"{gap_threshold_s} s (first {dt[k]:.3f} s after {row_label(row_labels, k)}, longest "
            f"{dt[gaps].max():.3f} s); split into {gaps.size + 1} segments",
            src,
            row_label(row_labels, k + 1),
        )

    jumps = find_jumps(pose7, dt, gap_threshold_s)
    check_jump_runs(src, jumps, cols, row_labels)
    if jumps:
        k, (what, rate) = jumps[0]
        jumped = f"{what} after {row_label(row_labels, k)} ({rate})"
        if on_jump == "reject":
            raise DataFileError(
                f"{src}: {row_label(row_labels, k + 1)}, columns {cols[1]!r}..{cols[7]!r}: "
                f"{jumped}: a marker swap or tracking glitch?; {len(jumps)} jump(s) in total "
                "(on_jump='split' / --on-jump split cuts the trial there instead)"
            )
        _warn(
            f"{src}: {row_label(row_labels, k + 1)}: {jumped}, a marker swap or tracking glitch?; "
            f"{len(jumps)} jump(s) in total, the trial is split at each like at a gap",
            src,
            row_label(row_labels, k + 1),
        )
    jump_steps = {k for k, _ in jumps}
    cuts = sorted({int(g) for g in gaps} | jump_steps)
    bounds = np.concatenate([[0], np.asarray(cuts, dtype=int) + 1, [t.shape[0]]]).astype(int)

    segments: list[Segment] = []
    dropped: list[tuple[int, int, str]] = []
    for a, b in itertools.pairwise(bounds):
        a, b = int(a), int(b)
        next_to_jump = (a - 1) in jump_steps or (b - 1) in jump_steps
        if b - a < min_samples:
            dropped.append((a, b - a, f"fewer than {min_samples} samples"))
            continue
        if next_to_jump and t[b - 1] - t[a] < GLITCH_MAX_S:
            dropped.append(
                (a, b - a, f"shorter than {GLITCH_MAX_S} s next to a jump: the glitch itself")
            )
            continue
        check_sustained(src, t[a:b], pose7[a:b, :3], cols, row_labels, a)
        q_seg = pose7[a:b, 3:]
        flips = int(np.sum(np.sum(q_seg[1:] * q_seg[:-1], axis=1) < 0))
        if flips:
            log.info("%s: %d quaternion sign flip(s) made continuous", src, flips)
        seg = pose7[a:b].copy()
        seg[:, 3:] = quat_make_continuous(q_seg)
        segments.append((t[a:b].copy(), seg))
    if dropped:
        a, n, why = dropped[0]
        _warn(
            f"{src}: {row_label(row_labels, a)}: dropped {len(dropped)} piece(s) between "
            f"gaps/jumps ({sum(d[1] for d in dropped)} sample(s) in all); the first, {n} sample(s) "
            f"from here, is {why}",
            src,
            row_label(row_labels, a),
        )
    if not segments:
        raise DataFileError(
            f"{src}: no segment with at least {min_samples} samples remains after splitting at "
            f"{gaps.size} gap(s) and {len(jumps)} jump(s)"
        )
    return segments


def _check_time_steps(
    src: str,
    col: str,
    dt: np.ndarray,
    gap_threshold_s: float,
    time_unit: str | None,
    row_labels: Sequence[str] | None,
    t: np.ndarray,
) -> None:
    """One clear error when the time column's unit is wrong (every step a gap, or > 10 kHz)."""
    median = float(np.median(dt))
    if MIN_TIME_STEP_S <= median <= gap_threshold_s:
        return
    k = int(np.argmin(np.abs(dt - median)))
    unit = time_unit if time_unit in TIME_UNITS else "s"
    guess = suggest_time_unit(median, unit)
    raw = t / TIME_UNITS[unit]
    if np.allclose(np.diff(raw), 1.0) and np.allclose(raw, np.round(raw)):
        fix = (
            "the column counts frames (0, 1, 2, ...), it is not a time: map the time column "
            "(--columns t=NAME) or convert frames to seconds (frame / rate)"
        )
    elif guess is not None:
        names = {"s": "seconds", "ms": "milliseconds", "us": "microseconds", "ns": "nanoseconds"}
        fix = f"the column looks like {names[guess]}: pass --time-unit {guess}" + (
            f" (time_unit={guess!r})" if time_unit is not None else ""
        )
    elif median > gap_threshold_s:
        fix = (
            "is the time column in another unit, or is the gap threshold (--gap-threshold, now "
            f"{gap_threshold_s} s) too small?"
        )
    else:
        fix = "is the time column in another unit?"
    what = (
        f"every step would be a gap (threshold {gap_threshold_s} s)"
        if median > gap_threshold_s
        else f"that is faster than {1 / MIN_TIME_STEP_S:g} Hz, no motion-capture rate"
    )
    raise DataFileError(
        f"{src}: column {col!r}: median time step {median:.6g} s (e.g. "
        f"{row_label(row_labels, k + 1)} after {row_label(row_labels, k)}): {what}; {fix}"
    )


@dataclass(frozen=True)
class CleanOptions:
    """The cleaning options of :func:`validate_and_clean` that importers pass through."""

    gap_threshold_s: float = 0.1
    on_gap: Literal["split", "reject"] = "split"
    quat_norm_tol: float = 0.05
    units: Literal["auto", "m", "mm"] = "auto"
    on_jump: Literal["split", "reject"] = "split"

    def kwargs(self) -> dict[str, Any]:
        return asdict(self)


#: Metadata of an imported trial where neither the source nor the caller says otherwise.
#: ``pair`` matters: the train/validation split is by pair, so pass the real pair id.
IMPORT_META_DEFAULTS: dict[str, Any] = {
    "pair": "unknown",
    "persons": [],
    "layout": "unknown",
    "behaviour": "unknown",
    "object": "unknown",
    "seed": 0,
    "split": "train",
}


def safe_trial_id(name: str) -> str:
    """``name`` with every character outside ``[A-Za-z0-9_.-]`` replaced by ``_``."""
    out = re.sub(r"[^A-Za-z0-9_.\-]", "_", name).strip("_.-")
    if not out:
        raise InputError(f"cannot make a trial id from {name!r}")
    return out


def segments_to_trials(
    segments: Sequence[Segment],
    trial_id: str,
    source: str,
    meta: Mapping[str, Any] | None = None,
    source_meta: Mapping[str, Any] | None = None,
    rate_hz: float | None = None,
) -> list[Trial]:
    """One :class:`Trial` per segment, times shifted to start at 0.

    Ids: ``trial_id``, or ``trial_id_s00``, ``_s01``, ... when there are several segments. Meta:
    :data:`IMPORT_META_DEFAULTS`, then ``source_meta`` (what the file says), then ``meta`` (what
    the caller says), plus ``source``, ``rate_hz`` (``rate_hz`` or estimated from the time stamps),
    ``t0_source_s`` (the segment's first time stamp in the source's clock) and ``segment``.
    """
    base = safe_trial_id(trial_id)
    trials = []
    for k, (t, pose7) in enumerate(segments):
        m: dict[str, Any] = {**IMPORT_META_DEFAULTS, **dict(source_meta or {}), **dict(meta or {})}
        m["persons"] = list(m["persons"])
        m["source"] = source
        m["rate_hz"] = float(rate_hz) if rate_hz is not None else estimate_rate_hz(t)
        m["t0_source_s"] = float(t[0])
        m["segment"] = k
        tid = base if len(segments) == 1 else f"{base}_s{k:02d}"
        trials.append(Trial(trial_id=tid, t=t - t[0], pose7=pose7, meta=m))
    return trials
