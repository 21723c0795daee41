"""Plausibility of a carried object's motion: the jump and sustained-motion checks of
:func:`proact.data.checks.validate_and_clean` and their limits.

Plausibility limits (a person, or two, carrying a box, stretcher or container; see the
constants): walking with a load is 0.5-1.5 m/s and even hurrying stays below ~3 m/s, so more
than :data:`MAX_OBJECT_SPEED` = 5 m/s is not a carried object; sustained accelerations of a carried
load stay well below 1 g (hand/trunk accelerations in walking are 1-5 m/s^2), so above
:data:`MAX_OBJECT_ACCEL` = 10 m/s^2 over 0.1 s windows something else is measured. A single step is
only called a jump when it is also longer than :data:`JUMP_MIN_STEP_M` (2 cm) or turns more than
:data:`JUMP_MIN_ANGLE_RAD` (20 deg): far above motion-capture noise (< 1 mm, < 0.5 deg), so time
stamp jitter on a short step (two messages 1 ms apart) is never mistaken for a jump.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from proact.errors import DataFileError

__all__ = [
    "GLITCH_MAX_S",
    "JUMP_MIN_ANGLE_RAD",
    "JUMP_MIN_STEP_M",
    "MAX_JUMP_RUN",
    "MAX_OBJECT_ACCEL",
    "MAX_OBJECT_ANGULAR_SPEED",
    "MAX_OBJECT_SPEED",
    "PLAUSIBILITY_WINDOW_S",
    "check_jump_runs",
    "check_sustained",
    "find_jumps",
    "row_label",
]

#: m/s. Two people carrying a load walk at 0.5-1.5 m/s and hurry at < 3 m/s; 5 m/s leaves margin.
MAX_OBJECT_SPEED = 5.0
#: rad/s. Turning a stretcher at a corner is < 1 rad/s, flipping a box by hand a few rad/s;
#: 10 rad/s (1.6 turns per second) is beyond any carried object.
MAX_OBJECT_ANGULAR_SPEED = 10.0
#: m/s^2, sustained (between consecutive :data:`PLAUSIBILITY_WINDOW_S` windows): ~1 g, while a
#: carried load's accelerations in walking are 1-5 m/s^2.
MAX_OBJECT_ACCEL = 10.0
#: s. Speeds and accelerations are judged over windows this long, so mocap noise (which grows
#: as 1/dt and 1/dt^2 per sample) does not count as motion.
PLAUSIBILITY_WINDOW_S = 0.1
#: m. A single step shorter than this is never a jump (mocap noise < 1 mm; time-stamp jitter).
JUMP_MIN_STEP_M = 0.02
#: rad (20 deg). A single step turning less than this is never a jump.
JUMP_MIN_ANGLE_RAD = float(np.deg2rad(20.0))
#: s. A piece of the series this short next to a jump is the glitch itself (a swapped marker
#: set held for a few frames) and is dropped with the warning.
GLITCH_MAX_S = 0.25
#: More consecutive implausible steps than this are fast motion, not a glitch (a one-frame glitch
#: is two: out and back).
MAX_JUMP_RUN = 3


def row_label(row_labels: Sequence[str] | None, i: int) -> str:
    """How a message names sample `i`: its label (``"line 12"``) or ``"row i"``."""
    return row_labels[i] if row_labels is not None else f"row {i}"


def find_jumps(
    pose7: np.ndarray, dt: np.ndarray, gap_threshold_s: float
) -> list[tuple[int, tuple[str, str]]]:
    """(step index k: sample k -> k+1, description) of every implausible single step."""
    if dt.size == 0:
        return []
    step = np.linalg.norm(np.diff(pose7[:, :3], axis=0), axis=1)
    speed = step / dt
    dots = np.clip(np.abs(np.sum(pose7[1:, 3:] * pose7[:-1, 3:], axis=1)), 0.0, 1.0)
    angle = 2.0 * np.arccos(dots)
    rate = angle / dt
    lin = (step > JUMP_MIN_STEP_M) & (speed > MAX_OBJECT_SPEED)
    ang = (angle > JUMP_MIN_ANGLE_RAD) & (rate > MAX_OBJECT_ANGULAR_SPEED)
    out = []
    for k in np.flatnonzero((lin | ang) & (dt <= gap_threshold_s)).tolist():
        if lin[k]:
            what = (
                f"position jump of {step[k]:.3g} m in {dt[k]:.3g} s",
                f"{speed[k]:.3g} m/s; a carried object stays below {MAX_OBJECT_SPEED:g} m/s",
            )
        else:
            what = (
                f"orientation jump of {np.rad2deg(angle[k]):.3g} deg in {dt[k]:.3g} s",
                f"{rate[k]:.3g} rad/s; "
                f"a carried object stays below {MAX_OBJECT_ANGULAR_SPEED:g} rad/s",
            )
        out.append((k, what))
    return out


def check_jump_runs(
    src: str,
    jumps: list[tuple[int, tuple[str, str]]],
    cols: Sequence[str],
    row_labels: Sequence[str] | None,
) -> None:
    """Error when the 'jumps' are a run of consecutive steps (the whole motion is too fast)."""
    ks = [k for k, _ in jumps]
    run_start, run = 0, 1
    for n in range(1, len(ks) + 1):
        if n < len(ks) and ks[n] == ks[n - 1] + 1:
            run += 1
            continue
        if run > MAX_JUMP_RUN:
            k0, k1 = ks[run_start], ks[n - 1]
            raise DataFileError(
                f"{src}: {row_label(row_labels, k0)} to {row_label(row_labels, k1 + 1)}, columns "
                f"{cols[1]!r}..{cols[7]!r}: {run} consecutive implausible steps (first: "
                f"{jumps[run_start][1][0]}, {jumps[run_start][1][1]}): sustained motion no carried "
                "object makes; wrong units (--units, --time-unit)?"
            )
        run_start, run = n, 1


def check_sustained(
    src: str,
    t: np.ndarray,
    p: np.ndarray,
    cols: Sequence[str],
    row_labels: Sequence[str] | None,
    offset: int,
) -> None:
    """Error when speed over :data:`PLAUSIBILITY_WINDOW_S` or the acceleration between
    consecutive windows exceeds the carried-object limits (names the line and the value)."""
    n = t.shape[0]
    j = np.searchsorted(t, t + PLAUSIBILITY_WINDOW_S * (1 - 1e-9))
    i = np.flatnonzero(j < n)
    if i.size == 0:
        return
    j = j[i]
    span = t[j] - t[i]
    v = (p[j] - p[i]) / span[:, None]
    speed = np.linalg.norm(v, axis=1)
    where_cols = f"columns {cols[1]!r}..{cols[3]!r}"
    hint = (
        "wrong units (--units, --time-unit), or a glitch the exporter interpolated over several "
        "samples: cut it out of the recording"
    )
    if np.any(speed > MAX_OBJECT_SPEED):
        m = int(np.argmax(speed))
        a, b = offset + int(i[m]), offset + int(j[m])
        raise DataFileError(
            f"{src}: {row_label(row_labels, a)} to {row_label(row_labels, b)}, {where_cols}: the "
            f"object moves {np.linalg.norm(p[j[m]] - p[i[m]]):.3g} m in {span[m]:.3g} s "
            f"({speed[m]:.3g} m/s; a carried object stays below {MAX_OBJECT_SPEED:g} m/s); {hint}"
        )
    # window m ends where window k starts: k = index of i == j[m]
    pos = {int(x): c for c, x in enumerate(i)}
    pairs = [(m, pos[int(e)]) for m, e in enumerate(j) if int(e) in pos]
    if not pairs:
        return
    m_idx = np.array([a for a, _ in pairs])
    k_idx = np.array([b for _, b in pairs])
    mid = 0.5 * (t[i] + t[j])
    acc = np.linalg.norm(v[k_idx] - v[m_idx], axis=1) / (mid[k_idx] - mid[m_idx])
    if np.any(acc > MAX_OBJECT_ACCEL):
        c = int(np.argmax(acc))
        a, b = offset + int(i[m_idx[c]]), offset + int(j[k_idx[c]])
        raise DataFileError(
            f"{src}: {row_label(row_labels, a)} to {row_label(row_labels, b)}, {where_cols}: "
            f"acceleration {acc[c]:.3g} m/s^2 over {PLAUSIBILITY_WINDOW_S:g} s windows (speed "
            f"{speed[m_idx[c]]:.3g} -> {speed[k_idx[c]]:.3g} m/s; a carried object stays below "
            f"{MAX_OBJECT_ACCEL:g} m/s^2); {hint}"
        )
