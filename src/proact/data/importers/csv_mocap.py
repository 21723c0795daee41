"""Motion-capture CSV files: a generic column layout and the OptiTrack Motive export.

Generic CSV (:func:`import_csv`): one header line, then one row per sample. A ``mapping`` names
the source column of each field ``t, x, y, z, qx, qy, qz, qw`` (default: the same names), so any
column order and naming works; ``time_unit`` scales the time column to seconds.

Motive CSV (:func:`import_motive_csv`), as exported by OptiTrack Motive 2.x/3.x with header
information on::

    Format Version,1.23,...,Export Frame Rate,120,...,Rotation Type,Quaternion,Length Units,Meters
    <blank>
    ,Type,Rigid Body,Rigid Body,...,Rigid Body Marker,...,Marker,...
    ,Name,stretcher,stretcher,...
    ,ID,1,1,...
    (,Parent,...  in newer versions)
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,...
    0,0.000000,...

The rigid body's ``Rotation`` X, Y, Z, W columns are its quaternion (scalar last, as in PROACT) and
``Position`` X, Y, Z its position in the header's ``Length Units``. Frames where the rigid body
was not tracked have empty cells; they are dropped, and the gap check decides what happens to
the hole. Motive's world is Y-up unless configured otherwise: ``up_axis="y"`` (default) rotates it
to PROACT's z-up world (:func:`proact.data.checks.to_z_up`).
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from proact.data.checks import (
    TIME_UNITS,
    CleanOptions,
    data_warning,
    segments_to_trials,
    to_z_up,
    validate_and_clean,
)
from proact.data.trial import COLUMNS, Trial
from proact.errors import DataFileError, InputError

__all__ = ["DELIMITERS", "import_csv", "import_motive_csv", "is_motive_csv"]

#: Field separators tried when the header does not split into the expected columns, and how
#: ``--delimiter`` spells them.
DELIMITERS = {",": "','", ";": "';'", "\t": "tab", "|": "'|'", " ": "' '"}

#: Metres per Motive "Length Units".
_MOTIVE_UNITS = {"meters": 1.0, "centimeters": 1e-2, "millimeters": 1e-3}


def _read_rows(path: Path, delimiter: str = ",") -> list[list[str]]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            return list(csv.reader(fh, delimiter=delimiter))
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{path}: not a text CSV file ({exc})") from None
    except csv.Error as exc:
        raise DataFileError(f"{path}: malformed CSV: {exc}") from None


def _parse_numbers(
    path: Path,
    rows: Sequence[Sequence[str]],
    cols: Sequence[int],
    names: Sequence[str],
    lines: Sequence[int],
) -> tuple[np.ndarray, np.ndarray]:
    """(values (len(rows), len(cols)), empty-cell mask). Empty cells are NaN in ``values``; text
    that is not a number is an error naming the line and the column. ``nan``/``inf`` text parses
    (and is reported by the checks as a non-finite value)."""
    out = np.full((len(rows), len(cols)), np.nan)
    empty = np.zeros(out.shape, dtype=bool)
    for i, row in enumerate(rows):
        for j, c in enumerate(cols):
            cell = row[c].strip() if c < len(row) else ""
            if cell == "":
                empty[i, j] = True
                continue
            try:
                out[i, j] = float(cell)
            except ValueError:
                hint = ""
                if "," in cell and _is_number(cell.replace(",", ".", 1)):
                    hint = "; decimal commas are not read: export with '.' as the decimal separator"
                raise DataFileError(
                    f"{path}: line {lines[i]}, column {names[j]!r}: {cell!r} is not a number{hint}"
                ) from None
    return out, empty


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _delimiter_hint(path: Path, names: Sequence[str], delimiter: str) -> str:
    """``"; the file looks ';'-separated: pass --delimiter ';'"`` when the first line splits
    into the expected columns with another separator, else ``""``."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            first = fh.readline()
    except (OSError, UnicodeDecodeError):
        return ""
    partial = ""
    own = first.rstrip("\r\n").split(delimiter)
    for cand, spelled in DELIMITERS.items():
        if cand == delimiter or cand not in first:
            continue
        cells = [
            c.strip().strip('"')
            for c in (first.split() if cand == " " else first.rstrip("\r\n").split(cand))
        ]
        if all(n in cells for n in names):
            return (
                f"; the file looks {spelled}-separated: pass --delimiter {spelled}"
                f" (delimiter={cand!r})"
            )
        if not partial and len(own) == 1 and len(cells) >= len(names) and cand != " ":
            partial = (
                f"; the header is one cell but splits into {len(cells)} at {spelled}: pass "
                f"--delimiter {spelled} (and map the names with --columns FIELD=COLUMN,...)"
            )
    return partial


def _missing_cells_error(
    path: Path, empty: np.ndarray, names: Sequence[str], lines: Sequence[int]
) -> None:
    if empty.any():
        i, j = np.argwhere(empty)[0]
        raise DataFileError(
            f"{path}: line {lines[i]}, column {names[j]!r}: missing value "
            f"({int(empty.any(axis=1).sum())} row(s) with missing values)"
        )


def import_csv(
    path: str | Path,
    mapping: Mapping[str, str] | None = None,
    *,
    time_unit: str = "s",
    up_axis: Literal["y", "z"] = "z",
    delimiter: str = ",",
    clean: CleanOptions | None = None,
    meta: Mapping[str, Any] | None = None,
    trial_id: str | None = None,
) -> list[Trial]:
    """Trials from a generic motion-capture CSV file (one header line, one row per sample).

    Args:
        path: the CSV file.
        mapping: field -> source column name for the fields ``t, x, y, z, qx, qy, qz, qw``; fields
            not given keep their own name. Quaternions are read scalar last via the mapping, so a
            file with ``qw`` first just maps the names.
        time_unit: unit of the time column, one of :data:`TIME_UNITS`.
        up_axis: ``"z"`` (PROACT's world) or ``"y"`` (converted, see :func:`to_z_up`).
        delimiter: the field separator.
        clean: cleaning options (gaps, units, quaternion tolerance).
        meta: metadata for the trials (``pair``, ``layout``, ...), over the import defaults.
        trial_id: id of the trial (default: the file stem); segments get ``_s00``, ``_s01``, ...

    Errors name the file, the line (1-based, as an editor shows it) and the column.
    """
    path = Path(path)
    unknown = sorted(set(mapping or {}) - set(COLUMNS))
    if unknown:
        raise InputError(
            f"{path}: mapping has unknown field(s) {unknown}; fields are {list(COLUMNS)}"
        )
    if time_unit not in TIME_UNITS:
        raise InputError(f"time_unit must be one of {list(TIME_UNITS)}, got {time_unit!r}")
    if len(delimiter) != 1:
        raise InputError(f"delimiter must be one character, got {delimiter!r}")
    names = [dict(mapping or {}).get(f, f) for f in COLUMNS]
    rows = _read_rows(path, delimiter)
    if not rows:
        raise DataFileError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    missing = [n for n in names if n not in header]
    if missing:
        shown = header if len(header) <= 12 else [*header[:12], "..."]
        raise DataFileError(
            f"{path}: missing column(s) {missing} in the header (line 1), which has {shown}"
            + (
                _delimiter_hint(path, names, delimiter)
                or " (map names with --columns FIELD=COLUMN,...)"
            )
        )
    dupes = sorted({n for n in names if header.count(n) > 1})
    if dupes:
        raise DataFileError(f"{path}: column name(s) {dupes} appear more than once in the header")
    cols = [header.index(n) for n in names]
    body = [(i + 1, r) for i, r in enumerate(rows) if i > 0 and any(c.strip() for c in r)]
    if not body:
        raise DataFileError(f"{path}: no data rows after the header")
    lines = [ln for ln, _ in body]
    data, empty = _parse_numbers(path, [r for _, r in body], cols, names, lines)
    _missing_cells_error(path, empty, names, lines)
    t = data[:, 0] * TIME_UNITS[time_unit]
    pose7 = to_z_up(data[:, 1:], up_axis)
    opts = clean or CleanOptions()
    segments = validate_and_clean(
        t,
        pose7,
        str(path),
        row_labels=[f"line {ln}" for ln in lines],
        columns=names,
        time_unit=time_unit,
        **opts.kwargs(),
    )
    return segments_to_trials(segments, trial_id or path.stem, f"csv:{path.name}", meta)


def is_motive_csv(path: str | Path) -> bool:
    """Whether the file starts like a Motive export (first cell ``Format Version``)."""
    try:
        with Path(path).open(newline="", encoding="utf-8-sig") as fh:
            first = next(csv.reader(fh), [])
    except (OSError, UnicodeDecodeError, csv.Error):
        return False
    return bool(first) and first[0].strip().lower() == "format version"


def _motive_header(
    path: Path, rows: list[list[str]]
) -> tuple[dict[str, str], dict[str, list[str]], int]:
    """(take info from line 1, labelled header rows, index of the 'Frame, Time' row)."""
    first = [c.strip() for c in rows[0]]
    if not first or first[0].lower() != "format version":
        raise DataFileError(
            f"{path}: line 1 must start with 'Format Version' (a Motive CSV export with header "
            "information on); for other CSV layouts use the generic importer"
        )
    info = {first[i]: first[i + 1] for i in range(0, len(first) - 1, 2) if first[i]}
    frame_row = None
    for i, row in enumerate(rows[1:40], start=1):
        cells = [c.strip().lower() for c in row[:2]]
        if len(cells) == 2 and cells[0] == "frame" and cells[1].startswith("time"):
            frame_row = i
            break
    if frame_row is None:
        raise DataFileError(
            f"{path}: no 'Frame,Time (Seconds),...' header row in the first 40 lines"
        )
    labelled: dict[str, list[str]] = {}
    for row in rows[1:frame_row]:
        cells = [c.strip() for c in row]
        if not any(cells):
            continue
        label = next((c for c in cells[:2] if c), "")
        if label.lower() in ("type", "name", "id", "parent"):
            labelled[label.lower()] = cells
        elif not cells[0] and (len(cells) < 2 or not cells[1]):
            labelled["property"] = cells
    for needed in ("type", "name", "property"):
        if needed not in labelled:
            raise DataFileError(
                f"{path}: Motive header row {needed.capitalize()!r} not found above "
                f"line {frame_row + 1}"
            )
    return info, labelled, frame_row


def import_motive_csv(
    path: str | Path,
    rigid_body: str | None = None,
    *,
    up_axis: Literal["y", "z"] = "y",
    clean: CleanOptions | None = None,
    meta: Mapping[str, Any] | None = None,
    trial_id: str | None = None,
) -> list[Trial]:
    """Trials of one rigid body from an OptiTrack Motive CSV export (layout in the module doc).

    Args:
        path: the exported CSV.
        rigid_body: the rigid body's name (the ``Name`` row); may be omitted when the file holds
            exactly one rigid body.
        up_axis: the export's up axis: ``"y"`` (Motive's default; rotated to z-up) or ``"z"``.
        clean: cleaning options. The header's ``Length Units`` converts positions to metres and the
            millimetre check then runs as a consistency check (``units="m"``); an explicit
            ``clean.units`` other than ``"auto"`` overrides the header.
        meta: metadata for the trials, over the import defaults.
        trial_id: id (default: the file stem, plus ``_<rigid body>`` when the file holds several).
    """
    path = Path(path)
    rows = _read_rows(path)
    if not rows:
        raise DataFileError(f"{path}: empty file")
    info, hdr, frame_row = _motive_header(path, rows)
    rot_type = info.get("Rotation Type", "Quaternion")
    if rot_type.lower() != "quaternion":
        raise DataFileError(
            f"{path}: Rotation Type {rot_type!r} is not supported; export with "
            "Rotation Type 'Quaternion'"
        )
    types, names, props, axes = (
        hdr["type"],
        hdr["name"],
        hdr["property"],
        [c.strip() for c in rows[frame_row]],
    )
    width = max(len(types), len(names), len(props), len(axes))

    def cell(row: list[str], i: int) -> str:
        return row[i] if i < len(row) else ""

    bodies = sorted(
        {cell(names, i) for i in range(2, width) if cell(types, i).lower() == "rigid body"}
    )
    if not bodies:
        raise DataFileError(
            f"{path}: no 'Rigid Body' columns in the Type row (export rigid bodies)"
        )
    if rigid_body is None:
        if len(bodies) > 1:
            raise DataFileError(
                f"{path}: several rigid bodies {bodies}; choose one with rigid_body= (--rigid-body)"
            )
        rigid_body = bodies[0]
    elif rigid_body not in bodies:
        raise DataFileError(f"{path}: no rigid body {rigid_body!r}; the file has {bodies}")
    wanted = [
        ("Position", "X"),
        ("Position", "Y"),
        ("Position", "Z"),
        ("Rotation", "X"),
        ("Rotation", "Y"),
        ("Rotation", "Z"),
        ("Rotation", "W"),
    ]
    cols = []
    for prop, axis in wanted:
        hits = [
            i
            for i in range(2, width)
            if cell(types, i).lower() == "rigid body"
            and cell(names, i) == rigid_body
            and cell(props, i).lower() == prop.lower()
            and cell(axes, i).upper() == axis
        ]
        if len(hits) != 1:
            raise DataFileError(
                f"{path}: rigid body {rigid_body!r}: expected one {prop} {axis} "
                f"column, found {len(hits)}"
                + (" (export with Rotation Type 'Quaternion')" if prop == "Rotation" else "")
            )
        cols.append(hits[0])
    col_names = ["Time (Seconds)"] + [f"{rigid_body} {p} {a}" for p, a in wanted]
    body = [(i + 1, r) for i, r in enumerate(rows) if i > frame_row and any(c.strip() for c in r)]
    if not body:
        raise DataFileError(f"{path}: no data rows after the header (line {frame_row + 1})")
    lines = [ln for ln, _ in body]
    data, empty = _parse_numbers(path, [r for _, r in body], [1, *cols], col_names, lines)

    # Untracked frames: every pose cell empty. Drop them; the gap check handles the hole.
    untracked = np.all(empty[:, 1:], axis=1) & ~empty[:, 0]
    if untracked.any():
        first = lines[int(np.argmax(untracked))]
        data_warning(
            str(path),
            f"rigid body {rigid_body!r} untracked in {int(untracked.sum())} of {len(lines)} frames "
            f"(first at line {first}); dropped",
            f"line {first}",
        )
        keep = ~untracked
        data, empty, lines = (
            data[keep],
            empty[keep],
            [ln for ln, k in zip(lines, keep, strict=True) if k],
        )
        if not lines:
            raise DataFileError(f"{path}: rigid body {rigid_body!r} is never tracked")
    _missing_cells_error(path, empty, col_names, lines)
    # Reorder to pose7 = [x, y, z, qx, qy, qz, qw] (the columns were collected in that order).
    t, pose7 = data[:, 0], data[:, 1:]

    opts = clean or CleanOptions()
    unit_name = info.get("Length Units")
    if opts.units == "auto" and unit_name is not None:
        scale = _MOTIVE_UNITS.get(unit_name.strip().lower())
        if scale is None:
            raise DataFileError(
                f"{path}: unknown Length Units {unit_name!r} (expected one of "
                f"{list(_MOTIVE_UNITS)})"
            )
        pose7[:, :3] *= scale
        opts = dataclasses.replace(opts, units="m")
    pose7 = to_z_up(pose7, up_axis)
    segments = validate_and_clean(
        t,
        pose7,
        str(path),
        row_labels=[f"line {ln}" for ln in lines],
        columns=col_names,
        **opts.kwargs(),
    )
    source_meta: dict[str, Any] = {"rigid_body": rigid_body, "up_axis_source": up_axis}
    for key, meta_key in (
        ("Take Name", "take_name"),
        ("Capture Start Time", "capture_start_time"),
        ("Format Version", "motive_format_version"),
    ):
        if key in info:
            source_meta[meta_key] = info[key]
    rate = None
    try:
        rate = float(info["Export Frame Rate"])
    except (KeyError, ValueError):
        pass
    default_id = path.stem if len(bodies) == 1 else f"{path.stem}_{rigid_body}"
    return segments_to_trials(
        segments,
        trial_id or default_id,
        f"motive:{path.name}",
        meta,
        source_meta=source_meta,
        rate_hz=rate,
    )
