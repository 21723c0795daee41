"""Reference paths (§IV-A): the average demonstrated object path of each layout, which the model
sees as its path tokens (:mod:`proact.data.preprocess`).

A layout file's stored ``reference_path`` is this same average, written by whoever wrote the
dataset (`proact data import`); :func:`reference_paths_by_layout` uses it where present.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable

import numpy as np

from proact.data.checks import DataWarning
from proact.data.trial import Dataset, Trial
from proact.errors import DataFileError
from proact.geometry.polyline import arc_length, point_at, resample
from proact.rates import SOURCE_RATE_HZ

__all__ = [
    "AVERAGE_OVERSAMPLING",
    "DEFAULT_PATH_SPACING",
    "THIN_FRACTION",
    "dataset_reference_paths",
    "reference_path_from_trials",
    "reference_paths_by_layout",
]

#: Reference-path spacing (m): "2D points spaced 0.1 m apart" (§IV-A).
DEFAULT_PATH_SPACING = 0.1
#: Reference paths: demonstrated paths are first thinned to points at least this fraction of the
#: spacing apart, so that sensor jitter while the object stands still adds no arc length.
THIN_FRACTION = 0.5
#: Reference paths: samples per spacing of the averaged normalised-arc-length grid.
AVERAGE_OVERSAMPLING = 4


def _thin(points: np.ndarray, min_step: float) -> np.ndarray:
    """Keep a point only when it is at least ``min_step`` (m) from the last kept one; the last
    kept point is moved to the final position so the path ends where the object stopped."""
    kept = [0]
    lx, ly = float(points[0, 0]), float(points[0, 1])
    for i, (x, y) in enumerate(points.tolist()[1:], start=1):
        if (x - lx) ** 2 + (y - ly) ** 2 >= min_step * min_step:
            kept.append(i)
            lx, ly = x, y
    last = points.shape[0] - 1
    if kept[-1] != last and np.any(points[last] != points[kept[-1]]):
        if len(kept) == 1:
            kept.append(last)
        else:
            kept[-1] = last
    return points[kept]


def reference_path_from_trials(
    trials: Iterable[Trial], spacing: float = DEFAULT_PATH_SPACING
) -> np.ndarray:
    r"""The average of the demonstrated object paths, resampled at ``spacing`` (m): ``(M, 2)``.

    1. Each trial's object xy path, taken at (at most) 20 Hz (every m-th sample, as
       :func:`proact.data.preprocess.downsample`), is thinned to points at least ``spacing/2``
       apart, so standing still adds no length; trials that move less than ``spacing`` are
       skipped.
    2. Paths are put in the same direction: a path whose start is nearer the first path's end
       (sum of end-point distances) is reversed.
    3. Each path is parametrised by normalised arc length :math:`u = s/L \in [0, 1]` and sampled
       on a common grid of :math:`n = 4\,\bar L/\mathrm{spacing} + 1` values of :math:`u`
       (:math:`\bar L` the mean length); the paths are averaged point-wise,
       :math:`\bar p(u) = \frac{1}{n_{tr}}\sum_i p_i(u)`.
    4. The average is resampled at ``spacing`` by arc length
       (:func:`proact.geometry.polyline.resample`).
    """
    paths, skipped = [], []
    for trial in trials:
        dt_med = float(np.median(np.diff(trial.t))) if trial.n_samples > 1 else 1.0
        step = max(1, round(1.0 / (dt_med * SOURCE_RATE_HZ)))
        xy = trial.pose7[::step, :2]
        if (trial.n_samples - 1) % step:
            xy = np.vstack([xy, trial.pose7[-1:, :2]])
        xy = _thin(xy, THIN_FRACTION * spacing)
        if xy.shape[0] < 2 or arc_length(xy) < spacing:
            skipped.append(trial.trial_id)
            continue
        paths.append(xy)
    if skipped:
        warnings.warn(
            f"reference path: skipped {len(skipped)} trial(s) that barely move: {skipped[:5]}",
            DataWarning,
            stacklevel=2,
        )
    if not paths:
        raise DataFileError("reference path: no trial moves the object more than the path spacing")
    start_ref, end_ref = paths[0][0], paths[0][-1]
    for i, xy in enumerate(paths):
        same = np.linalg.norm(xy[0] - start_ref) + np.linalg.norm(xy[-1] - end_ref)
        flipped = np.linalg.norm(xy[0] - end_ref) + np.linalg.norm(xy[-1] - start_ref)
        if flipped < same:
            paths[i] = xy[::-1]
    lengths = np.array([arc_length(xy) for xy in paths])
    n = int(np.ceil(AVERAGE_OVERSAMPLING * lengths.mean() / spacing)) + 1
    u = np.linspace(0.0, 1.0, n)
    mean = np.mean([point_at(xy, u * L) for xy, L in zip(paths, lengths, strict=True)], axis=0)
    return resample(mean, spacing)


def reference_paths_by_layout(
    source: Dataset | Iterable[Trial],
    spacing: float = DEFAULT_PATH_SPACING,
    use_layout_files: bool = True,
) -> dict[str, np.ndarray]:
    """Reference path of every layout in ``source``.

    For a :class:`Dataset` with ``use_layout_files``, a layout file's ``reference_path`` is used
    where present (it is this same average, stored by whoever wrote the dataset); every other
    layout gets :func:`reference_path_from_trials` of all its trials (any split).
    """
    if isinstance(source, Dataset):
        return dataset_reference_paths(source, None, spacing, use_layout_files)
    groups: dict[str, list[Trial]] = {}
    for tr in source:
        groups.setdefault(str(tr.meta.get("layout", "unknown")), []).append(tr)
    return {name: reference_path_from_trials(group, spacing) for name, group in groups.items()}


def dataset_reference_paths(
    ds: Dataset, trials: list[Trial] | None, spacing: float, use_layout_files: bool
) -> dict[str, np.ndarray]:
    """Layout files' paths where present, else the average of the layout's trials (read once:
    ``trials`` may already hold all of the dataset's trials)."""
    out: dict[str, np.ndarray] = {}
    missing = []
    for name in ds.layout_names():
        if use_layout_files and (ds.root / "layouts" / f"{name}.yaml").is_file():
            ws_path = ds.layout(name).reference_path
            if ws_path is not None:
                out[name] = np.asarray(ws_path, dtype=np.float64)
                continue
        missing.append(name)
    if missing:
        pool = trials if trials is not None else ds.trials()
        out.update(
            reference_paths_by_layout([tr for tr in pool if tr.meta["layout"] in missing], spacing)
        )
    return out
