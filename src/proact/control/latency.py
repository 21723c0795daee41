"""Latency summaries of per-call times (µs), shared by the QP's solver measurement and `proact
bench`."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["latency_summary"]


def latency_summary(seconds: ArrayLike) -> dict[str, float]:
    """n, p50 / p99 / max / mean of per-call times given in s, in µs."""
    us = np.asarray(seconds, dtype=float) * 1e6
    return {
        "n": int(us.size),
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "mean_us": float(us.mean()),
    }
