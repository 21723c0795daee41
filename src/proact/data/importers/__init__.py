"""Importers: turn recorded object poses into :class:`proact.data.trial.Trial` objects.

Every importer returns a list of trials (a recording split at gaps gives several) cleaned by
:func:`proact.data.checks.validate_and_clean`, and raises DataFileError naming the file, row and
column of bad input.

=========  ============================================  ====================================
format     source                                        function
=========  ============================================  ====================================
dataset    a PROACT dataset directory (dataset.json)     :func:`import_dataset`
csv        generic CSV with a column mapping             :func:`~.csv_mocap.import_csv`
motive     OptiTrack Motive CSV export                   :func:`~.csv_mocap.import_motive_csv`
rosbag     rosbag2 directory, ``.mcap`` or ``.db3``      :func:`~.rosbag.import_rosbag`
=========  ============================================  ====================================
"""

from __future__ import annotations

from pathlib import Path

from proact.data.importers.csv_mocap import import_csv, import_motive_csv, is_motive_csv
from proact.data.importers.rosbag import import_rosbag, is_rosbag
from proact.data.trial import Trial, open_dataset
from proact.errors import InputError

__all__ = [
    "FORMATS",
    "detect_format",
    "import_csv",
    "import_dataset",
    "import_motive_csv",
    "import_rosbag",
]

FORMATS = ("dataset", "csv", "motive", "rosbag")


def import_dataset(path: str | Path, split: str | None = None) -> list[Trial]:
    """All trials (or one split's) of a PROACT dataset directory, e.g. a generated one."""
    return list(open_dataset(path).trials(split))


def detect_format(path: str | Path) -> str:
    """One of :data:`FORMATS` for ``path``, from its layout (not only its name).

    A directory with ``dataset.json`` is a dataset, with ``metadata.yaml`` a rosbag2 bag;
    ``.mcap``/``.db3`` files are bags; a ``.csv`` whose first cell is ``Format Version`` is a
    Motive export, any other ``.csv`` generic.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: not found")
    if p.is_dir() and (p / "dataset.json").is_file():
        return "dataset"
    if is_rosbag(p):
        return "rosbag"
    if p.is_file() and p.suffix.lower() == ".csv":
        return "motive" if is_motive_csv(p) else "csv"
    raise InputError(
        f"{p}: cannot tell the format (expected a dataset directory, a rosbag2 directory, a "
        ".mcap/.db3 file or a .csv file); pass the format explicitly"
    )
