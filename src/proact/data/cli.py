"""``proact data ...`` commands.

Register in ``proact.cli.COMMAND_MODULES`` as ``"proact.data.cli"``. Each subcommand is a
function ``(subparsers) -> None`` listed in :data:`DATA_COMMANDS` that adds its parser and sets
``func``; adding a subcommand (e.g. ``data generate``) is one such function and one list entry.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from proact.errors import ConfigError, InputError

log = logging.getLogger(__name__)


def _parse_mapping(text: str | None) -> dict[str, str] | None:
    """``"t=Time,x=PosX,..."`` -> ``{"t": "Time", "x": "PosX"}``."""
    if not text:
        return None
    out = {}
    for item in text.split(","):
        if "=" not in item:
            raise InputError(
                f"--columns: expected FIELD=COLUMN items separated by ',', got {item!r}"
            )
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def _parse_delimiter(text: str) -> str:
    """``--delimiter``: one character, or ``tab`` / ``\\t`` / ``space``."""
    named = {"tab": "\t", "\\t": "\t", "space": " ", "comma": ",", "semicolon": ";"}
    out = named.get(text.lower(), text) if text else ","
    if len(out) != 1:
        raise InputError(f"--delimiter: expected one character (or tab, space), got {text!r}")
    return out


def _expand_sources(sources: list[str], fmt: str) -> list[tuple[Path, str]]:
    """(path, format) of every input: files and bags as given; a plain directory (not a bag or a
    dataset) contributes its ``.csv``, ``.mcap``, ``.db3`` files and bag subdirectories."""
    from proact.data.importers import detect_format
    from proact.data.importers.rosbag import is_rosbag

    out: list[tuple[Path, str]] = []
    for s in sources:
        p = Path(s)
        if not p.exists():
            raise FileNotFoundError(f"{p}: not found")
        if p.is_dir() and not (p / "dataset.json").is_file() and not is_rosbag(p):
            children = sorted(
                c
                for c in p.iterdir()
                if (c.is_file() and c.suffix.lower() in (".csv", ".mcap", ".db3"))
                or (c.is_dir() and is_rosbag(c))
            )
            if not children:
                raise InputError(
                    f"{p}: directory holds no .csv, .mcap, .db3 files or bag directories"
                )
            out.extend((c, detect_format(c) if fmt == "auto" else fmt) for c in children)
        else:
            out.append((p, detect_format(p) if fmt == "auto" else fmt))
    return out


def _read_source(path: Path, fmt: str, args: argparse.Namespace, meta: dict[str, Any]) -> list[Any]:
    from proact.data.checks import CleanOptions
    from proact.data.importers import import_csv, import_dataset, import_motive_csv, import_rosbag

    clean = CleanOptions(args.gap_threshold, args.on_gap, args.quat_tol, args.units, args.on_jump)
    if fmt == "dataset":
        trials = import_dataset(path)
        for tr in trials:
            tr.meta.update(meta)
        return trials
    if fmt == "csv":
        return import_csv(
            path,
            _parse_mapping(args.columns),
            time_unit=args.time_unit,
            up_axis=args.up_axis or "z",
            delimiter=_parse_delimiter(args.delimiter),
            clean=clean,
            meta=meta,
        )
    if fmt == "motive":
        return import_motive_csv(
            path, args.rigid_body, up_axis=args.up_axis or "y", clean=clean, meta=meta
        )
    if fmt == "rosbag":
        return import_rosbag(
            path,
            args.topic,
            args.frame,
            args.child_frame,
            time_source=args.time_source,
            clean=clean,
            meta=meta,
        )
    raise InputError(f"unknown format {fmt!r}")


def _build_layouts(
    out: Path, trials: list[Any], sources: list[tuple[Path, str]], workspace_file: str | None
) -> list[Any]:
    """The workspace of every layout (written to ``layouts/<layout>.yaml`` by the caller, after
    everything has been checked, so a bad workspace file leaves nothing half-written), with the
    average demonstrated path as its reference path. The geometry comes from (first found):
    ``--workspace FILE``, the output's existing layout file, a source dataset's layout file, the
    built-in layout of that name, or else a room without walls around the demonstrations (1 m
    margin)."""
    import numpy as np

    from proact.data.checks import data_warning
    from proact.data.reference_paths import reference_path_from_trials
    from proact.geometry.polyline import arc_length, heading_at
    from proact.workspace import (
        Pose2D,
        Workspace,
        builtin_workspace,
        list_builtin_workspaces,
        load_workspace,
    )

    built = []
    layouts = sorted({tr.meta["layout"] for tr in trials})
    for name in layouts:
        group = [tr for tr in trials if tr.meta["layout"] == name]
        path = reference_path_from_trials(group)
        candidates = [Path(workspace_file)] if workspace_file else []
        candidates.append(out / "layouts" / f"{name}.yaml")
        candidates += [p / "layouts" / f"{name}.yaml" for p, fmt in sources if fmt == "dataset"]
        ws = next((load_workspace(c) for c in candidates if c.is_file()), None)
        if ws is None and name in list_builtin_workspaces():
            ws = builtin_workspace(name)
        if ws is None:
            xy = np.concatenate([tr.pose7[:, :2] for tr in group])
            lo, hi = xy.min(axis=0) - 1.0, xy.max(axis=0) + 1.0
            L = arc_length(path)
            ws = Workspace(
                name=name,
                walls=np.zeros((0, 2, 2)),
                start=Pose2D(float(path[0, 0]), float(path[0, 1]), float(heading_at(path, 0.0))),
                goal=Pose2D(float(path[-1, 0]), float(path[-1, 1]), float(heading_at(path, L))),
                bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
                description="imported demonstrations; no wall geometry known",
            )
        if ws.name != name:
            raise ConfigError(f"layout {name!r}: workspace file names the layout {ws.name!r}")
        try:
            ws = ws.with_reference_path(path)
        except ValueError as exc:
            data_warning(
                str(out / "layouts" / f"{name}.yaml"),
                f"layout {name!r}: average demonstrated path rejected by the workspace ({exc}); "
                "layout written without it",
            )
            ws = ws.with_reference_path(None)
        built.append(ws)
    return built


def cmd_import(args: argparse.Namespace) -> int:
    from proact.data.trial import open_dataset, trial_file, write_dataset_index, write_trial
    from proact.workspace import save_workspace

    out = Path(args.out)
    meta: dict[str, Any] = {}
    for key in ("layout", "pair", "behaviour", "object", "split"):
        if getattr(args, key) is not None:
            meta[key] = getattr(args, key)
    if args.persons is not None:
        meta["persons"] = [p for p in args.persons.split(",") if p]
    sources = _expand_sources(args.src, args.format)
    new: list[Any] = []
    for path, fmt in sources:
        trials = _read_source(path, fmt, args, meta)
        log.info("%s (%s): %d trial(s)", path, fmt, len(trials))
        new.extend(trials)

    existing: list[Any] = []
    info: dict[str, Any] = {"preset": None, "seed": None, "created_by": "proact data import"}
    if (out / "dataset.json").is_file():
        ds = open_dataset(out)
        existing = list(ds.trials())
        info = {k: v for k, v in ds.info.items() if k not in ("format", "version", "n_trials")}
    taken = {tr.trial_id for tr in existing}
    clashes = sorted({tr.trial_id for tr in new} & taken)
    ids = [tr.trial_id for tr in new]
    clashes += sorted({i for i in ids if ids.count(i) > 1})
    if clashes:
        raise InputError(
            f"{out}: trial id(s) {clashes} already taken; rename the source files or import "
            "into another directory"
        )
    everything = existing + new
    workspaces = _build_layouts(
        out, everything, sources, args.workspace
    )  # may refuse: before any write
    for tr in new:
        write_trial(out / trial_file(tr.trial_id), tr)
    for ws in workspaces:
        save_workspace(ws, out / "layouts" / f"{ws.name}.yaml")
    layouts = [ws.name for ws in workspaces]
    info["sources"] = sorted(set(info.get("sources", [])) | {str(p) for p, _ in sources})
    write_dataset_index(out, everything, info)
    summary = {
        "out": str(out),
        "imported": len(new),
        "n_trials": len(everything),
        "trial_ids": [tr.trial_id for tr in new],
        "layouts": layouts,
        "duration_s": round(sum(tr.duration_s for tr in new), 3),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"imported {len(new)} trial(s), {summary['duration_s']:.1f} s, into {out} "
            f"({len(everything)} trials, layouts {', '.join(layouts)})"
        )
    return 0


def add_import(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "import",
        help=(
            "import trials (dataset, mocap CSV, OptiTrack Motive CSV, ROS 2 bags) into "
            "a dataset directory"
        ),
        description=(
            "Import object-pose recordings into PROACT's trial format (docs/data_format.md). SRC "
            "may be a dataset directory, a .csv file, a rosbag2 directory or .mcap/.db3 file, or a "
            "directory of such files. Importing into an existing dataset adds the trials."
        ),
    )
    p.add_argument("src", nargs="+", metavar="SRC", help="input file(s) or directory(ies)")
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="dataset directory to write (created or extended)",
    )
    p.add_argument(
        "--format", default="auto", choices=["auto", "dataset", "csv", "motive", "rosbag"]
    )
    g = p.add_argument_group("metadata (applies to every imported trial)")
    g.add_argument("--layout", help="workspace layout name (a built-in name reuses its walls)")
    g.add_argument(
        "--workspace", metavar="FILE", help="workspace file of the layout (walls, start, goal)"
    )
    g.add_argument(
        "--pair", metavar="ID", help="participant pair id (the train/validation split is by pair)"
    )
    g.add_argument("--persons", metavar="A,B", help="person ids, comma separated")
    g.add_argument("--behaviour", help="instruction condition, e.g. normal, quickly")
    g.add_argument("--object", help="carried object, e.g. stretcher, container")
    g.add_argument("--split", choices=["train", "test"])
    g = p.add_argument_group("checks")
    g.add_argument(
        "--on-gap",
        default="split",
        choices=["split", "reject"],
        help="at a gap in the time stamps: split the trial there (warning) or reject the file "
        "(default: split)",
    )
    g.add_argument(
        "--on-jump",
        default="split",
        choices=["split", "reject"],
        help="at a jump (one step faster than 5 m/s over > 2 cm, or 10 rad/s over > 20 deg: a "
        "marker swap or tracking glitch): split there like at a gap, dropping the glitch "
        "(warning), or reject the file (default: split). Sustained implausible motion "
        "is always rejected",
    )
    g.add_argument(
        "--gap-threshold",
        type=float,
        default=0.1,
        metavar="S",
        help="a time step longer than this is a gap (s)",
    )
    g.add_argument(
        "--units",
        default="auto",
        choices=["auto", "m", "mm"],
        help="position unit (auto: detect millimetres)",
    )
    g.add_argument(
        "--quat-tol",
        type=float,
        default=0.05,
        metavar="TOL",
        help="largest |‖q‖-1| that is normalised, not rejected",
    )
    g = p.add_argument_group("CSV")
    g.add_argument(
        "--columns",
        metavar="MAP",
        help="column mapping, e.g. t=time,x=px,y=py,z=pz,qx=qx,qy=qy,qz=qz,qw=qw",
    )
    g.add_argument(
        "--time-unit",
        default="s",
        choices=["s", "ms", "us", "ns"],
        help=(
            "unit of the CSV time column (default: s); a wrong unit is reported "
            "with the one that fits"
        ),
    )
    g.add_argument(
        "--delimiter",
        default=",",
        metavar="CHAR",
        help="CSV field separator: one character, or 'tab' (default: ','); a header that splits "
        "with another separator is reported with the option to pass",
    )
    g.add_argument("--rigid-body", metavar="NAME", help="Motive rigid body name")
    g.add_argument(
        "--up-axis", choices=["y", "z"], help="source up axis (default: z for CSV, y for Motive)"
    )
    g = p.add_argument_group("ROS 2 bags")
    g.add_argument("--topic", help="PoseStamped, TransformStamped or TF topic")
    g.add_argument("--frame", help="parent frame (TF) / expected header frame (PoseStamped)")
    g.add_argument("--child-frame", help="object frame (TF)")
    g.add_argument("--time-source", default="header", choices=["header", "bag"])
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_import)


def cmd_coverage(args: argparse.Namespace) -> int:
    from proact.data.coverage import coverage, plot_coverage
    from proact.data.trial import open_dataset

    cov = coverage(open_dataset(args.data))
    figure = plot_coverage(cov, args.figure) if args.figure else None
    if args.json:
        print(json.dumps({**cov.to_dict(), "figure": str(figure) if figure else None}, indent=2))
    else:
        print(
            f"{args.data}: {cov.n_samples['train']} train and {cov.n_samples['test']} "
            "test samples at 20 Hz"
        )
        print(cov.table())
        print(
            "test range (p1-p99) inside the training range (p0.1-p99.9): "
            + (
                "yes, for every quantity"
                if cov.all_covered
                else "NO for " + ", ".join(q for q, ok in cov.covered.items() if not ok)
            )
        )
        if figure:
            print(f"figure: {figure}")
    return 0 if cov.all_covered or not args.strict else 1


def add_coverage(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "coverage",
        help="does the training split cover the test split's speeds, yaw rates and curvatures?",
        description=(
            "Compare the object motion of the train and test splits at 20 Hz (the model's rate): "
            "planar speed, |yaw rate| and curvature (|yaw rate| / speed while walking). The test "
            "range counts as covered when its 1st-99th percentiles lie inside the training's "
            "0.1th-99.9th. Definitions: proact.data.coverage."
        ),
    )
    p.add_argument("data", metavar="DIR", help="dataset directory (with train and test trials)")
    p.add_argument(
        "--figure", metavar="PNG", help="also write histograms of both splits to this image"
    )
    p.add_argument(
        "--strict", action="store_true", help="exit with status 1 when a quantity is not covered"
    )
    p.add_argument(
        "--json", action="store_true", help="print the percentiles and the check as JSON"
    )
    p.set_defaults(func=cmd_coverage)


#: The ``data`` subcommands, in ``--help`` order. Add one by appending its function.
def add_generate(subparsers: argparse._SubParsersAction) -> None:
    """`proact data generate` lives with the simulator that produces the demonstrations."""
    from proact.sim.generate import add_generate_parser

    add_generate_parser(subparsers)


DATA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    add_generate,
    add_import,
    add_coverage,
]


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    data = subparsers.add_parser(
        "data",
        help="dataset commands (import recordings, ...)",
        description="Dataset commands. File formats: docs/data_format.md.",
    )
    sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND", required=True)
    for add in DATA_COMMANDS:
        add(sub)
