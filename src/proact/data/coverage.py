"""Does the training data cover what the test asks for? (`proact data coverage`)

A learned model only interpolates: where the test split turns faster, moves faster or follows
tighter curves than any training demonstration, its error says little about the model. This
module compares the motion of the two splits, sample by sample at the model's rate (20 Hz, the
object body twists the windows are built from, `proact.data.preprocess`), in three quantities:

- ``speed``: planar speed ``|(v_x, v_y)|`` (m/s);
- ``yaw_rate``: ``|omega_z|`` (rad/s);
- ``curvature``: ``|omega_z| / speed`` (1/m), only where the team walks (speed >= 0.1 m/s; at
  rest the ratio is noise).

Every 20 Hz sample is the target of some window, so the sample distribution is the distribution
the windows' targets are drawn from. The test range counts as covered when its central 98 %
(1st-99th percentile) lies inside the training's central 99.8 % (0.1th-99.9th): the extremes of a
noisy measurement are not a range a model has to have seen.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.data.preprocess import DEFAULT_RATE_HZ, downsample, object_twists
from proact.data.trial import Dataset
from proact.errors import DataFileError
from proact.geometry.lie import pose7_to_matrix

__all__ = ["QUANTITIES", "Coverage", "coverage", "motion_samples", "plot_coverage"]

#: (name, unit) of the compared quantities, in report order.
QUANTITIES = (("speed", "m/s"), ("yaw_rate", "rad/s"), ("curvature", "1/m"))
#: Curvature is only defined while walking (m/s).
CURVATURE_MIN_SPEED = 0.1
_TEST_RANGE = (1.0, 99.0)  # percentiles of the test split that must be covered
_TRAIN_RANGE = (0.1, 99.9)  # percentiles of the training split that cover


def motion_samples(
    dataset: Dataset, split: str, rate_hz: float = DEFAULT_RATE_HZ
) -> dict[str, NDArray[np.float64]]:
    """``{quantity: samples}`` over all trials of `split` at `rate_hz` (see the module doc)."""
    speed, yaw_rate = [], []
    for trial in dataset.trials(split):
        low = downsample(trial, rate_hz)
        if low.n_samples < 2:
            continue
        twists = object_twists(pose7_to_matrix(low.pose7), 1.0 / rate_hz)
        speed.append(np.hypot(twists[:, 0], twists[:, 1]))
        yaw_rate.append(np.abs(twists[:, 5]))
    if not speed:
        raise DataFileError(f"{dataset.root}: no trials with motion in split {split!r}")
    v, w = np.concatenate(speed), np.concatenate(yaw_rate)
    walking = v >= CURVATURE_MIN_SPEED
    return {"speed": v, "yaw_rate": w, "curvature": w[walking] / v[walking]}


@dataclass(frozen=True)
class Coverage:
    """Percentiles per split and quantity, and whether the test range lies inside the training's."""

    percentiles: dict[str, dict[str, dict[str, float]]]  # split -> quantity -> {p1, p50, ...}
    covered: dict[str, bool]  # quantity -> test range inside the training range
    n_samples: dict[str, int]  # split -> 20 Hz samples
    samples: dict[str, dict[str, NDArray[np.float64]]]  # split -> quantity -> samples (for figures)

    @property
    def all_covered(self) -> bool:
        return all(self.covered.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "percentiles": self.percentiles,
            "covered": self.covered,
            "all_covered": self.all_covered,
            "n_samples": self.n_samples,
            "test_range": list(_TEST_RANGE),
            "train_range": list(_TRAIN_RANGE),
        }

    def table(self) -> str:
        """Plain-text table: quantity, train and test percentiles, covered."""
        head = (
            f"{'quantity':<10} {'split':<6} {'p1':>7} {'p50':>7} {'p90':>7} {'p99':>7} {'max':>7}"
        )
        lines = [head]
        for q, unit in QUANTITIES:
            for split in ("train", "test"):
                p = self.percentiles[split][q]
                lines.append(
                    f"{q:<10} {split:<6} "
                    + " ".join(f"{p[k]:7.3f}" for k in ("p1", "p50", "p90", "p99", "max"))
                    + (
                        f"  ({unit})"
                        if split == "train"
                        else f"  covered: {'yes' if self.covered[q] else 'NO'}"
                    )
                )
        return "\n".join(lines)


def _percentiles(x: NDArray[np.float64]) -> dict[str, float]:
    keys = {"p0.1": 0.1, "p1": 1.0, "p50": 50.0, "p90": 90.0, "p99": 99.0, "p99.9": 99.9}
    out = {k: float(np.percentile(x, q)) for k, q in keys.items()}
    out["max"] = float(x.max())
    return out


def coverage(dataset: Dataset) -> Coverage:
    """Compare the train and test splits of `dataset` (module doc)."""
    samples = {split: motion_samples(dataset, split) for split in ("train", "test")}
    pct = {split: {q: _percentiles(samples[split][q]) for q, _ in QUANTITIES} for split in samples}
    covered = {}
    for q, _ in QUANTITIES:
        lo_test, hi_test = (float(np.percentile(samples["test"][q], p)) for p in _TEST_RANGE)
        lo_train, hi_train = (float(np.percentile(samples["train"][q], p)) for p in _TRAIN_RANGE)
        covered[q] = bool(lo_train <= lo_test and hi_test <= hi_train)
    return Coverage(pct, covered, {s: int(samples[s]["speed"].size) for s in samples}, samples)


def plot_coverage(cov: Coverage, path: str | Path) -> Path:
    """Histograms (density) of each quantity, train vs test, with the test's checked range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from proact.io_atomic import atomic_path

    fig, axes = plt.subplots(1, len(QUANTITIES), figsize=(4.2 * len(QUANTITIES), 3.4))
    for ax, (q, unit) in zip(axes, QUANTITIES, strict=True):
        train, test = cov.samples["train"][q], cov.samples["test"][q]
        top = float(np.percentile(np.concatenate([train, test]), 99.9))
        bins = np.linspace(0.0, top, 50)
        ax.hist(train, bins=bins, density=True, alpha=0.55, label=f"train ({train.size} samples)")
        ax.hist(test, bins=bins, density=True, alpha=0.55, label=f"test ({test.size} samples)")
        ax.axvline(cov.percentiles["test"][q]["p99"], color="C1", ls="--", lw=1, label="test p99")
        ax.axvline(
            cov.percentiles["train"][q]["p99.9"], color="C0", ls=":", lw=1, label="train p99.9"
        )
        ax.set_xlabel(f"{q.replace('_', ' ')} ({unit})")
        ax.set_title(f"{q}: {'covered' if cov.covered[q] else 'NOT covered'}", fontsize=10)
        ax.set_yscale("log")
    axes[0].set_ylabel("density")
    axes[0].legend(fontsize=7)
    fig.suptitle("Training vs test motion at 20 Hz (proact data coverage)", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120, format=out.suffix.lstrip(".") or "png")
    plt.close(fig)
    return out
