"""`proact data coverage`: the train vs test motion check, on datasets whose answer is known."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from proact.cli import main
from proact.data.coverage import coverage, motion_samples
from proact.data.trial import Trial, open_dataset, trial_file, write_dataset_index, write_trial


def _arc_trial(
    trial_id: str, split: str, speed: float, yaw_rate: float, seconds: float = 6.0
) -> Trial:
    """The object on a circular arc at constant speed and yaw rate, 200 Hz, after 1 s at rest."""
    t = np.arange(int(seconds * 200) + 1) / 200.0
    moving = np.clip(t - 1.0, 0.0, None)
    yaw = yaw_rate * moving
    if abs(yaw_rate) > 1e-12:
        x, y = speed / yaw_rate * np.sin(yaw), speed / yaw_rate * (1.0 - np.cos(yaw))
    else:
        x, y = speed * moving, np.zeros_like(t)
    pose = np.column_stack(
        [
            x + 1.0,
            y + 1.0,
            np.full_like(t, 0.75),
            np.zeros_like(t),
            np.zeros_like(t),
            np.sin(yaw / 2.0),
            np.cos(yaw / 2.0),
        ]
    )
    meta = {
        "pair": f"pair_{trial_id}",
        "persons": ["a", "b"],
        "layout": "open",
        "behaviour": "normal",
        "object": "box",
        "seed": 0,
        "rate_hz": 200.0,
        "split": split,
        "source": "synthetic",
    }
    return Trial(trial_id, t, pose, meta)


def _dataset(root: Path, train: list[tuple[float, float]], test: list[tuple[float, float]]) -> Path:
    trials = [_arc_trial(f"tr{i}", "train", v, w) for i, (v, w) in enumerate(train)]
    trials += [_arc_trial(f"te{i}", "test", v, w) for i, (v, w) in enumerate(test)]
    (root / "trials").mkdir(parents=True)
    for trial in trials:
        write_trial(root / trial_file(trial.trial_id), trial)
    write_dataset_index(root, trials, {"preset": "synthetic"})
    return root


def test_samples_measure_speed_yaw_rate_and_curvature(tmp_path: Path) -> None:
    ds = open_dataset(_dataset(tmp_path / "d", [(0.8, 0.4)], [(0.5, 0.0)]))
    s = motion_samples(ds, "train")
    moving = s["speed"] > 0.1
    assert np.median(s["speed"][moving]) == pytest.approx(0.8, rel=1e-3)
    assert np.median(s["yaw_rate"][moving]) == pytest.approx(0.4, rel=1e-3)
    assert np.median(s["curvature"]) == pytest.approx(0.5, rel=1e-3)  # 1 / radius = w / v
    assert (s["speed"] < 1e-9).sum() >= 19  # the second at rest: 20 samples at 20 Hz


def test_covered_when_the_test_moves_within_the_training_range(tmp_path: Path) -> None:
    ds = open_dataset(_dataset(tmp_path / "d", [(0.4, 0.2), (1.0, 1.2), (0.7, 0.0)], [(0.6, 0.5)]))
    cov = coverage(ds)
    assert cov.all_covered, cov.table()


def test_not_covered_when_the_test_turns_faster(tmp_path: Path) -> None:
    ds = open_dataset(_dataset(tmp_path / "d", [(0.6, 0.3), (0.8, 0.5)], [(0.6, 1.4)]))
    cov = coverage(ds)
    assert not cov.covered["yaw_rate"] and not cov.covered["curvature"] and cov.covered["speed"]
    assert math.isclose(cov.percentiles["test"]["yaw_rate"]["max"], 1.4, rel_tol=1e-3)
    assert "NO" in cov.table()


def test_command_prints_json_writes_the_figure_and_strict_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    root = _dataset(tmp_path / "d", [(0.6, 0.3)], [(0.6, 1.4)])
    fig = tmp_path / "cov.png"
    assert main(["data", "coverage", str(root), "--json", "--figure", str(fig)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (
        out["all_covered"] is False
        and out["covered"]["yaw_rate"] is False
        and fig.stat().st_size > 10_000
    )
    assert main(["data", "coverage", str(root), "--strict"]) == 1


def test_fingerprint_hashes_what_the_trials_hold_not_how_they_are_written(tmp_path: Path) -> None:
    """Another Parquet writer (another library version, compression, statistics) changes the files'
    sizes but not the fingerprint; a changed pose does."""
    import pyarrow.parquet as pq

    root = _dataset(tmp_path / "d", [(0.6, 0.3), (0.8, 0.0)], [(0.5, 0.4)])
    before = open_dataset(root).fingerprint()
    path = root / trial_file("tr0")
    size = path.stat().st_size
    pq.write_table(pq.read_table(path), path, compression="zstd", write_statistics=False)
    assert path.stat().st_size != size
    assert open_dataset(root).fingerprint() == before
    trial = open_dataset(root).trial("tr0")
    trial.pose7[100, 0] += 1e-9
    write_trial(path, trial)
    assert open_dataset(root).fingerprint() != before
