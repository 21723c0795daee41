r"""Per-feature standardisation of model inputs and targets.

Statistics come from the TRAINING windows only (never validation or test) and travel in the
checkpoint's config.json, so a deployed model sees exactly the scaling it was trained with:

.. math::
    \tilde{s} = (s - \mu_s) / \sigma_s, \quad \tilde{p} = (p - \mu_p) / \sigma_p, \quad
    \xi = \mu_\xi + \sigma_\xi \, \tilde{\xi}

for the 13-D state tokens ``s``, the 2-D path points ``p`` (m) and the 6-D body twists ``xi``
(m/s, rad/s). Means and standard deviations are taken over all windows and all time steps of a
feature. A standard deviation below ``std_floor`` (in the feature's SI unit: 1 mm, 1 mm/s,
1e-3 rad/s, 1e-3 for quaternion components) is raised to ``std_floor``: a feature that is nearly
constant in training (e.g. z of a planar carry) must not have its sensor noise amplified
a million-fold at deployment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from proact.errors import DataFileError

DEFAULT_STD_FLOOR = 1e-3


_CHUNK_ROWS = 1 << 16


def _stats(x: np.ndarray, name: str, std_floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and floored std over all leading axes, accumulated in float64 chunk by
    chunk (a float32 window set of 10^5 windows would otherwise need a full float64 copy)."""
    flat = np.asarray(x).reshape(-1, x.shape[-1])
    if flat.shape[0] == 0:
        raise ValueError(f"cannot compute normalisation of {name}: no samples")
    total = np.zeros(flat.shape[1])
    for i in range(0, flat.shape[0], _CHUNK_ROWS):
        chunk = flat[i : i + _CHUNK_ROWS].astype(np.float64)
        if not np.all(np.isfinite(chunk)):
            raise ValueError(f"cannot compute normalisation of {name}: it contains NaN or inf")
        total += chunk.sum(axis=0)
    mean = total / flat.shape[0]
    sq = np.zeros(flat.shape[1])
    for i in range(0, flat.shape[0], _CHUNK_ROWS):
        sq += ((flat[i : i + _CHUNK_ROWS].astype(np.float64) - mean) ** 2).sum(axis=0)
    return mean, np.maximum(np.sqrt(sq / flat.shape[0]), std_floor)


@dataclass(frozen=True, eq=False)
class Normalization:
    """Means and standard deviations (float64, SI units) of state, path and twist features."""

    state_mean: np.ndarray  # (13,)
    state_std: np.ndarray  # (13,)
    path_mean: np.ndarray  # (2,)
    path_std: np.ndarray  # (2,)
    twist_mean: np.ndarray  # (6,)
    twist_std: np.ndarray  # (6,)

    _FIELDS: ClassVar[tuple[str, ...]] = (
        "state_mean",
        "state_std",
        "path_mean",
        "path_std",
        "twist_mean",
        "twist_std",
    )

    @classmethod
    def from_windows(
        cls,
        state: np.ndarray,
        path: np.ndarray,
        future: np.ndarray,
        std_floor: float = DEFAULT_STD_FLOOR,
    ) -> Normalization:
        """Statistics of training windows: state (N,T,13), path (N,P,2), future twists (N,K,6)."""
        s_mu, s_sd = _stats(state, "state", std_floor)
        p_mu, p_sd = _stats(path, "path", std_floor)
        t_mu, t_sd = _stats(future, "future", std_floor)
        return cls(s_mu, s_sd, p_mu, p_sd, t_mu, t_sd)

    @classmethod
    def identity(cls, state_dim: int = 13, path_dim: int = 2, out_dim: int = 6) -> Normalization:
        """No scaling (a random-init model in benchmarks)."""
        z, o = np.zeros, np.ones
        return cls(z(state_dim), o(state_dim), z(path_dim), o(path_dim), z(out_dim), o(out_dim))

    def to_dict(self) -> dict[str, list[float]]:
        return {k: [float(v) for v in getattr(self, k)] for k in self._FIELDS}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalization:
        missing = [k for k in cls._FIELDS if k not in d]
        if missing:
            raise DataFileError(f"normalisation statistics are missing {missing}")
        arrays = {k: np.asarray(d[k], dtype=np.float64) for k in cls._FIELDS}
        for k, a in arrays.items():
            if a.ndim != 1 or not np.all(np.isfinite(a)):
                raise DataFileError(
                    f"normalisation field {k!r} must be a finite 1-D list, got {d[k]!r}"
                )
            if k.endswith("_std") and np.any(a <= 0):
                raise DataFileError(f"normalisation field {k!r} must be positive, got {d[k]!r}")
        for prefix in ("state", "path", "twist"):
            if arrays[f"{prefix}_mean"].shape != arrays[f"{prefix}_std"].shape:
                raise DataFileError(
                    f"normalisation {prefix}_mean and {prefix}_std differ in length"
                )
        return cls(**arrays)

    def dims(self) -> tuple[int, int, int]:
        """(state_dim, path_dim, out_dim) these statistics describe."""
        return len(self.state_mean), len(self.path_mean), len(self.twist_mean)

    @staticmethod
    def _apply(x: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
        # float32 arithmetic: no float64 temporaries the size of a whole window set
        x = np.asarray(x, dtype=np.float32)
        return (x - mean.astype(np.float32)) / std.astype(np.float32)

    def normalize_state(self, state: np.ndarray) -> np.ndarray:
        return self._apply(state, self.state_mean, self.state_std)

    def normalize_path(self, path: np.ndarray) -> np.ndarray:
        return self._apply(path, self.path_mean, self.path_std)

    def normalize_twist(self, twist: np.ndarray) -> np.ndarray:
        return self._apply(twist, self.twist_mean, self.twist_std)

    def denormalize_twist(self, twist_normalized: np.ndarray) -> np.ndarray:
        return twist_normalized * self.twist_std + self.twist_mean


class NormalizedModel(nn.Module):
    """Wraps a model trained on normalised data so it takes and returns SI units.

    forward(state (B,T,13) SI, path (B,P,2) m) -> twists (B,K,6) in m/s, rad/s. Used by the
    predictor's torch backends and for ONNX export, so every backend computes the same graph.
    """

    # Buffers (registered in __init__), declared for the type checker.
    state_mean: torch.Tensor
    state_inv_std: torch.Tensor
    path_mean: torch.Tensor
    path_inv_std: torch.Tensor
    twist_mean: torch.Tensor
    twist_std: torch.Tensor

    def __init__(self, model: nn.Module, norm: Normalization) -> None:
        super().__init__()
        self.model = model

        def buf(a: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(a, dtype=torch.float32)

        self.register_buffer("state_mean", buf(norm.state_mean))
        self.register_buffer("state_inv_std", buf(1.0 / norm.state_std))
        self.register_buffer("path_mean", buf(norm.path_mean))
        self.register_buffer("path_inv_std", buf(1.0 / norm.path_std))
        self.register_buffer("twist_mean", buf(norm.twist_mean))
        self.register_buffer("twist_std", buf(norm.twist_std))

    def forward(self, state: torch.Tensor, path: torch.Tensor) -> torch.Tensor:
        state_n = (state - self.state_mean) * self.state_inv_std
        path_n = (path - self.path_mean) * self.path_inv_std
        return self.model(state_n, path_n) * self.twist_std + self.twist_mean
