"""`proact data generate`: the embedded dyad demonstration dataset, made by simulated persons.

Shaped like the paper's data (§IV-A, §V-A):

- **train** split: pairs of simulated persons (`proact.sim.cohort`) carry the ``stretcher``
  (27 kg, 1.220 x 0.602 x 0.167 m, as in Freeman et al. 2024) through the training layouts (the
  built-in ``train_*`` layouts of `proact.workspace.list_builtin_workspaces`, nine: open room,
  obstacle, slalom, a wide and a tight left corner, a right corner, a staircase of three turns,
  a U-turn and a doorway), each in both directions (``<layout>_reverse``, `Workspace.reversed`:
  every turn both ways, start and goal in both orientations), under the four instructed
  behaviours; preset ``default``: 31 pairs x 16 trials in a rotating balanced design over the
  72 layout x direction x instruction combinations, like the 31 pairs of the source dataset;
- **test** split: 2 further pairs (held-out persons) carry the ``container`` (3.75 kg) in the
  ``evaluation`` layout, 11 trials each = 22 trials (the paper's independent test set);
- every recording starts and ends at rest for at least ``REST_PADDING_S`` (3 s, the model's
  history): motion capture runs before the team starts and after it stops (`simulate_dyad`'s
  ``rest_before_s`` / ``rest_after_s``), so windows hold rest -> motion and motion -> rest. The
  pre-roll lasts 3 s plus up to ``REST_EXTRA_BEFORE_S`` (uniform, per trial): with a rest of
  always the same length a model learns that a 3 s rest is followed by the start, and in the
  closed loop it starts the object before the person (issue 11). Like the paper's recordings,
  which begin some variable time before the team moves, a rest's length tells nothing;
- object pose at 200 Hz with motion-capture noise (`proact.sim.dyad`), written with
  `proact.data.trial.write_trial` / `write_dataset_index`;
- ``layouts/<name>.yaml``: each layout with its reference path rebuilt the paper's way, as the
  average of the demonstrated object paths of that layout (`average_object_path`), resampled at
  0.1 m. During generation the persons' intent follows the layout's own path (``evaluation``) or
  the planner's route (`proact.sim.dyad.intent_route`).

Each trial's seed comes from the dataset seed, the pair and the trial number
(`numpy.random.SeedSequence`), so the dataset does not depend on the number of workers. Trials run
in a process pool and each worker writes its own trial files.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.errors import InputError
from proact.geometry.polyline import cumulative_arc_length, remove_duplicates, resample
from proact.rates import DEMONSTRATION_RATE_HZ, SOURCE_RATE_HZ
from proact.sim.cohort import Cohort, Pair, default_cohort, load_cohort
from proact.sim.person_params import PersonParams

__all__ = [
    "PRESETS",
    "GeneratePreset",
    "TrialJob",
    "add_generate_parser",
    "average_object_path",
    "generate_dataset",
    "plan_jobs",
    "run_job",
    "train_layouts",
]

_log = logging.getLogger(__name__)

PATH_SPACING = 0.1  # m, reference-path spacing (paper §IV-A)
AVERAGE_SAMPLES = 400  # points per trial path when averaging by normalised arc length
THIN_STEP = 0.02  # m, minimum step between path points before averaging (drops standing jitter)
END_CUT = 0.05  # m, a path ends where it first comes this close to where the team came to rest


@dataclass(frozen=True)
class GeneratePreset:
    """What a dataset holds: the train split (pairs x layouts x behaviours) and the test split."""

    name: str
    train_pairs: int
    train_layouts: tuple[str, ...] | None  # None: every built-in ``train_*`` layout
    behaviours: tuple[str, ...]
    trials_per_pair: int | None  # None: every layout x behaviour combination once
    test_pairs: int
    test_trials_per_pair: int
    test_layout: str = "evaluation"
    test_behaviours: tuple[str, ...] = ("normal",)
    train_object: str = "stretcher"
    test_object: str = "container"
    max_time_s: float = 60.0
    #: directions the training layouts are travelled in: ``forward`` (the file's start to goal) and
    #: ``reverse`` (`Workspace.reversed`: the same turns the other way, both orientations)
    directions: tuple[str, ...] = ("forward",)
    #: recording at rest before the persons start and after the goal (s), both splits: at least
    #: `rest_s`, plus a per-trial uniform draw of up to `rest_extra_before_s` /
    #: `rest_extra_after_s`
    rest_s: float = 0.0
    rest_extra_before_s: float = 0.0
    rest_extra_after_s: float = 0.0


_BEHAVIOURS = ("normal", "quickly", "smoothly", "avoiding_obstacles")
_DIRECTIONS = ("forward", "reverse")
REVERSE_SUFFIX = "_reverse"
#: rest recorded before the team starts and after it stops (s): the model's history, 60 steps at
#: 20 Hz (§IV-A), so that some windows see only rest before the first motion and after the last
REST_PADDING_S = 3.0
#: the most rest added to the pre-roll / post-roll (s, uniform per trial): pre-rolls of 3-7 s
#: make "3 s at rest" a poor predictor of the start (for a full-rest history the start comes
#: within the 1 s horizon in ~40 % of the windows instead of all), post-rolls of 3-5 s add
#: rest -> rest windows after the stop
REST_EXTRA_BEFORE_S = 4.0
REST_EXTRA_AFTER_S = 2.0

PRESETS: dict[str, GeneratePreset] = {
    # 31 pairs x 16 of the 9 layouts x 2 directions x 4 instructions (a rotating balanced design:
    # every pair travels every layout, each combination ~7 times) + 2 test pairs x 11 trials
    "default": GeneratePreset(
        "default",
        31,
        None,
        _BEHAVIOURS,
        16,
        2,
        11,
        directions=_DIRECTIONS,
        rest_s=REST_PADDING_S,
        rest_extra_before_s=REST_EXTRA_BEFORE_S,
        rest_extra_after_s=REST_EXTRA_AFTER_S,
    ),
    # a quick, complete dataset for tests: 4 pairs x 3 trials on the three shortest layouts + 4
    # test trials
    "small": GeneratePreset(
        "small",
        4,
        ("train_open", "train_obstacle", "train_corner"),
        _BEHAVIOURS,
        3,
        2,
        2,
        max_time_s=40.0,
        directions=_DIRECTIONS,
        rest_s=REST_PADDING_S,
        rest_extra_before_s=REST_EXTRA_BEFORE_S,
        rest_extra_after_s=REST_EXTRA_AFTER_S,
    ),
}


@dataclass(frozen=True)
class TrialJob:
    """One trial to simulate (picklable; everything random is fixed by `seed`)."""

    trial_id: str
    pair_id: str
    split: str
    layout: str
    behaviour: str
    object_name: str
    leader: PersonParams
    follower: PersonParams
    seed: int
    max_time_s: float
    cohort_behaviours: tuple[tuple[str, Any], ...] = ()
    rest_before_s: float = 0.0  # recording before the persons' go (s)
    rest_after_s: float = 0.0  # recording at rest after the goal (s; at least SETTLE_TIME)


def _trial_seed(seed: int, *keys: int) -> int:
    return int(np.random.SeedSequence([int(seed), *keys]).generate_state(1, dtype=np.uint32)[0])


def train_layouts(preset: GeneratePreset) -> tuple[str, ...]:
    """The preset's training layouts: its own list, or every built-in ``train_*`` layout."""
    from proact.workspace import list_builtin_workspaces

    builtin = list_builtin_workspaces()
    names = preset.train_layouts or tuple(n for n in builtin if n.startswith("train_"))
    missing = [n for n in (*names, preset.test_layout) if n not in builtin]
    if missing or not names:
        raise ValueError(
            f"preset {preset.name!r}: layouts {missing or names} are not built-in layouts {builtin}"
        )
    return tuple(names)


def layout_variant(name: str):  # -> Workspace
    """A built-in layout, or ``<layout>_reverse``: that layout travelled the other way."""
    from proact.workspace import builtin_workspace, list_builtin_workspaces

    if name.endswith(REVERSE_SUFFIX) and name not in list_builtin_workspaces():
        return builtin_workspace(name[: -len(REVERSE_SUFFIX)]).reversed()
    return builtin_workspace(name)


def _variants(preset: GeneratePreset) -> tuple[str, ...]:
    """The training layouts in each of the preset's directions (names as in the index)."""
    bad = [d for d in preset.directions if d not in _DIRECTIONS]
    if bad or not preset.directions:
        raise ValueError(
            f"preset {preset.name!r}: directions {preset.directions} must be from {_DIRECTIONS}"
        )
    return tuple(
        name if d == "forward" else name + REVERSE_SUFFIX
        for d in preset.directions
        for name in train_layouts(preset)
    )


def plan_jobs(preset: GeneratePreset, cohort: Cohort, seed: int) -> list[TrialJob]:
    """All trials of a dataset, in index order (deterministic for `seed`)."""
    for b in preset.behaviours + preset.test_behaviours:
        cohort.behaviour(b)  # raises for a behaviour the cohort does not define
    layouts = _variants(preset)
    rng = np.random.default_rng(_trial_seed(seed, 0))
    # one draw for both splits: test persons are new individuals (held out), and a cohort's explicit
    # pairs fill the train split first, in file order
    pairs = cohort.draw_pairs(preset.train_pairs + preset.test_pairs, rng)
    train_pairs, test_pairs = pairs[: preset.train_pairs], pairs[preset.train_pairs :]
    behaviours = tuple((name, cohort.behaviours[name]) for name in sorted(cohort.behaviours))
    combos = [(lay, beh) for lay in layouts for beh in preset.behaviours]
    jobs: list[TrialJob] = []

    def add(pair: Pair, k: int, j: int, split: str, layout: str, behaviour: str, obj: str) -> None:
        trial_rng = np.random.default_rng(_trial_seed(seed, 1, k, j))
        # the rests' lengths from a stream of their own: the persons' draws do not depend on them
        rest_rng = np.random.default_rng(_trial_seed(seed, 3, k, j))
        rest_before, rest_after = preset.rest_s + rest_rng.uniform(0.0, 1.0, 2) * np.array(
            (preset.rest_extra_before_s, preset.rest_extra_after_s)
        )
        jobs.append(
            TrialJob(
                trial_id=f"{pair.pair_id}_t{j:02d}",
                pair_id=pair.pair_id,
                split=split,
                layout=layout,
                behaviour=behaviour,
                object_name=obj,
                leader=cohort.trial_variant(pair.leader, trial_rng),
                follower=cohort.trial_variant(pair.follower, trial_rng),
                seed=_trial_seed(seed, 2, k, j),
                max_time_s=preset.max_time_s,
                cohort_behaviours=behaviours,
                # whole steps of the model's 20 Hz grid
                rest_before_s=round(float(rest_before) * SOURCE_RATE_HZ) / SOURCE_RATE_HZ,
                rest_after_s=round(float(rest_after) * SOURCE_RATE_HZ) / SOURCE_RATE_HZ,
            )
        )

    for k, pair in enumerate(train_pairs, start=1):
        if preset.trials_per_pair is None:
            order = [combos[i] for i in rng.permutation(len(combos))]
        else:
            # a rotating design: pair k takes the next `trials_per_pair` entries of the cycle, in
            # which the layout changes every entry, the direction every len(layouts) entries and
            # the instruction every entry (shifted each lap, so no pair is tied to one instruction)
            n_l, n_b = len(layouts), len(preset.behaviours)
            entries = [(k - 1) * preset.trials_per_pair + j for j in range(preset.trials_per_pair)]
            order = [(layouts[i % n_l], preset.behaviours[(i + i // n_l) % n_b]) for i in entries]
        for j, (layout, behaviour) in enumerate(order, start=1):
            add(pair, k, j, "train", layout, behaviour, preset.train_object)
    for k, pair in enumerate(test_pairs, start=preset.train_pairs + 1):
        for j in range(1, preset.test_trials_per_pair + 1):
            behaviour = preset.test_behaviours[(j - 1) % len(preset.test_behaviours)]
            add(pair, k, j, "test", preset.test_layout, behaviour, preset.test_object)
    return jobs


@lru_cache(maxsize=32)
def _layout(name: str):  # -> Workspace, parsed once per process
    return layout_variant(name)


@lru_cache(maxsize=32)
def _route(layout: str, clearance_margin: float) -> NDArray[np.float64]:
    """The intended route of a built-in layout for a behaviour's clearance margin (cached per
    process)."""
    from proact.sim.dyad import intent_route
    from proact.sim.person_params import Behaviour

    return intent_route(_layout(layout), Behaviour("route", clearance_margin=clearance_margin))


def _thin(xy: NDArray[np.float64], min_step: float = THIN_STEP) -> NDArray[np.float64]:
    """Keep a point only once it is `min_step` (m) from the last kept one (and always the last
    point).

    A standing object's mocap jitter would otherwise add centimetres of spurious arc length.
    """
    keep = [0]
    lx, ly = float(xy[0, 0]), float(xy[0, 1])
    for i, (x, y) in enumerate(xy.tolist()):
        if (x - lx) ** 2 + (y - ly) ** 2 >= min_step * min_step:
            keep.append(i)
            lx, ly = x, y
    if keep[-1] != len(xy) - 1:
        keep.append(len(xy) - 1)
    return xy[keep]


def _object_path(pose7: NDArray[np.float64]) -> NDArray[np.float64]:
    """A trial's object path for averaging: 50 ms means (the paper's 20 Hz), thinned, arc-resampled.

    A final overshoot and return (the team stops ~0.1 m past its end point and settles back,
    a few centimetres to the side) is cut: the path ends where it first comes within
    ``END_CUT`` of its final position.
    """
    n = (len(pose7) // 10) * 10
    xy = pose7[:n, :2].reshape(-1, 10, 2).mean(axis=1) if n >= 20 else pose7[:, :2]
    near_end = np.flatnonzero(np.linalg.norm(xy - xy[-1], axis=1) < END_CUT)
    xy = np.vstack((xy[: near_end[0]], xy[-1:]))
    return _arc_resample(_thin(xy), AVERAGE_SAMPLES)


def _arc_resample(xy: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    pts = remove_duplicates(xy)
    if pts.shape[0] < 2:
        return np.repeat(pts[:1], n, axis=0)
    cum = cumulative_arc_length(pts)
    u = np.linspace(0.0, cum[-1], n)
    return np.stack((np.interp(u, cum, pts[:, 0]), np.interp(u, cum, pts[:, 1])), axis=-1)


def average_object_path(
    paths: list[NDArray[np.float64]], spacing: float = PATH_SPACING
) -> NDArray[np.float64]:
    """The average of demonstrated object paths, resampled every `spacing` m (the paper's
    reference path).

    Each ``(N_i, 2)`` path is resampled to the same number of points by normalised arc length
    (start to goal), the points are averaged across paths, and the mean path is resampled at
    `spacing`. (Trials' paths are first averaged over 50 ms and thinned to steps of at least
    ``THIN_STEP``, see `_object_path`, so standing still adds no arc length.)
    """
    if not paths:
        raise ValueError("paths: need at least one path to average")
    stack = np.stack([_arc_resample(np.asarray(p, dtype=float), AVERAGE_SAMPLES) for p in paths])
    return resample(stack.mean(axis=0), spacing)


def run_job(job: TrialJob, out_dir: str) -> dict[str, Any]:
    """Simulate one trial, write ``trials/<trial_id>.parquet``; return its index row and summary."""
    from proact.data.trial import index_row, trial_file, write_trial
    from proact.sim.dyad import SETTLE_TIME, simulate_dyad

    behaviours = dict(job.cohort_behaviours)
    behaviour = behaviours[job.behaviour]
    ws = _layout(job.layout)
    t0 = time.perf_counter()
    result = simulate_dyad(
        ws,
        job.object_name,
        job.leader,
        job.follower,
        behaviour,
        seed=job.seed,
        max_time_s=job.max_time_s,
        route=_route(job.layout, behaviour.clearance_margin),
        rest_before_s=job.rest_before_s,
        rest_after_s=max(job.rest_after_s, SETTLE_TIME),
    )
    wall = time.perf_counter() - t0
    trial = result.to_trial(job.trial_id, pair=job.pair_id, split=job.split)
    write_trial(Path(out_dir) / trial_file(job.trial_id), trial)
    return {
        "row": index_row(trial),
        # the path starts where the team starts: the rest padding's standing sway is no route
        "path": _object_path(trial.pose7[round(job.rest_before_s * trial.meta["rate_hz"]) :]),
        "outcome": result.outcome,
        "sim_s": float(result.t[-1]),
        "wall_s": wall,
        "layout": job.layout,
        "split": job.split,
    }


def _prepare(out: Path, overwrite: bool) -> None:
    if (out / "dataset.json").exists() and not overwrite:
        raise InputError(
            f"{out}: a dataset already exists there (dataset.json); pass overwrite=True / --force"
        )
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    (out / "trials").mkdir(parents=True, exist_ok=True)
    (out / "layouts").mkdir(parents=True, exist_ok=True)
    if overwrite:  # remove only what a dataset consists of
        for p in [
            out / "dataset.json",
            out / "metadata.parquet",
            *(out / "trials").glob("*.parquet"),
            *(out / "layouts").glob("*.yaml"),
        ]:
            p.unlink(missing_ok=True)


def generate_dataset(
    out_dir: str | Path,
    preset: str = "default",
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
    *,
    cohort: Cohort | str | Path | None = None,
    overwrite: bool = False,
) -> Path:
    """Generate a dataset directory (format: `proact.data.trial`) and return its path.

    Args:
        out_dir: target directory (created).
        preset: ``'default'`` (31 pairs x 16 train trials + 22 test trials) or ``'small'``.
        seed: dataset seed.
        workers: processes (default: the CPU count); 1 runs in this process.
        progress: show a tqdm progress bar.
        cohort: the persons (a `Cohort` or a cohort file); default `default_cohort()`.
        overwrite: replace an existing dataset in `out_dir`.
    """
    from tqdm import tqdm

    from proact.data.trial import write_dataset_index
    from proact.workspace import save_workspace

    if preset not in PRESETS:
        raise InputError(f"preset: unknown preset {preset!r}; valid presets: {', '.join(PRESETS)}")
    spec = PRESETS[preset]
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed: must be a non-negative integer, got {seed!r}")
    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:
        raise InputError(f"workers: must be >= 1, got {workers!r}")
    coh = (
        default_cohort()
        if cohort is None
        else cohort
        if isinstance(cohort, Cohort)
        else load_cohort(cohort)
    )
    out = Path(out_dir)
    _prepare(out, overwrite)
    jobs = plan_jobs(spec, coh, int(seed))
    t_start = time.perf_counter()
    results: dict[str, dict[str, Any]] = {}
    bar = tqdm(total=len(jobs), desc=f"generate {preset}", unit="trial", disable=not progress)
    try:
        if n_workers == 1:
            for job in jobs:
                results[job.trial_id] = run_job(job, str(out))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=n_workers) as pool:
                futures = {pool.submit(run_job, job, str(out)): job.trial_id for job in jobs}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.update(1)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t_start

    ordered = [results[j.trial_id] for j in jobs]
    layouts: dict[str, list[NDArray[np.float64]]] = {}
    fallback: dict[str, list[NDArray[np.float64]]] = {}
    for r in ordered:
        fallback.setdefault(r["layout"], []).append(r["path"])
        if r["outcome"] == "goal":
            layouts.setdefault(r["layout"], []).append(r["path"])
    for name, all_paths in fallback.items():
        paths = layouts.get(name) or all_paths
        ws = layout_variant(name).with_reference_path(average_object_path(paths))
        save_workspace(ws, out / "layouts" / f"{name}.yaml")

    outcomes: dict[str, int] = {}
    for r in ordered:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    sim_s = sum(r["sim_s"] for r in ordered)
    info = {
        "preset": preset,
        "seed": int(seed),
        "created_by": "proact.sim.generate",
        "cohort": coh.name,
        "train_object": spec.train_object,
        "test_object": spec.test_object,
        "rate_hz": DEMONSTRATION_RATE_HZ,
        "rest_padding_s": spec.rest_s,
        "rest_extra_before_s": spec.rest_extra_before_s,
        "rest_extra_after_s": spec.rest_extra_after_s,
        "directions": list(spec.directions),
        "outcomes": outcomes,
        "simulated_s": round(sim_s, 3),
        "reference_paths": (
            "average of the demonstrated object paths (successful trials), 0.1 m spacing"
        ),
    }
    write_dataset_index(out, [r["row"] for r in ordered], info)
    # timing stays out of dataset.json so that the dataset (and its fingerprint) depends only on
    # the preset, the seed and the cohort, not on the machine or the worker count
    _log.info(
        "generated %d trials (%.1f simulated s) in %.1f s with %d worker(s)",
        len(ordered),
        sim_s,
        elapsed,
        n_workers,
    )
    return out


# --------------------------------------------------------------------------- command line


def add_generate_parser(data_subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``generate`` under ``proact data`` (sets ``func``; returns the sub-parser)."""
    p = data_subparsers.add_parser(
        "generate",
        help="generate the dyad demonstration dataset with simulated persons",
        description=(
            "Pairs of simulated persons carry the object through the training layouts (train "
            "split, stretcher) and the evaluation layout (test split, container); writes a proact "
            "dataset."
        ),
    )
    p.add_argument("--out", required=True, type=Path, help="output dataset directory")
    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="default",
        help="dataset size (default: default)",
    )
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: CPU count)"
    )
    p.add_argument(
        "--cohort",
        type=Path,
        default=None,
        help="cohort file (YAML/JSON) instead of the default cohort",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing dataset in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the dataset summary as JSON")
    p.set_defaults(func=_run_cli)
    return p


def _run_cli(args: argparse.Namespace, echo: Callable[[str], None] = print) -> int:
    from proact.data.trial import open_dataset

    t0 = time.perf_counter()
    out = generate_dataset(
        args.out,
        preset=args.preset,
        seed=args.seed,
        workers=args.workers,
        progress=not args.no_progress,
        cohort=args.cohort,
        overwrite=args.force,
    )
    wall = time.perf_counter() - t0
    ds = open_dataset(out)
    summary = {
        "dir": str(out),
        "n_trials": len(ds),
        "splits": {s: int((ds.metadata["split"] == s).sum()) for s in ("train", "test")},
        "fingerprint": ds.fingerprint(),
        **{k: ds.info[k] for k in ("preset", "seed", "outcomes", "simulated_s")},
        "wall_s": round(wall, 2),
        "workers": args.workers if args.workers is not None else (os.cpu_count() or 1),
    }
    if args.json:
        echo(json.dumps(summary, indent=2))
    else:
        echo(
            f"wrote {summary['n_trials']} trials ({summary['splits']['train']} train, "
            f"{summary['splits']['test']} test) "
            f"to {out} in {summary['wall_s']:.1f} s with {summary['workers']} worker(s); "
            f"outcomes {summary['outcomes']}; fingerprint {summary['fingerprint']}"
        )
    return 0
