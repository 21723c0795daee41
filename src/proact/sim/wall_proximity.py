"""Plan-view distances to fixed wall segments for the per-tick checks of an episode
(`WallProximity`; `proact.sim.robot_sim` re-exports it).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WallProximity"]

Array = NDArray[np.float64]


class WallProximity:
    """Distances (m) from plan-view points to the nearest of fixed wall segments ``(N, 2, 2)``.

    The same geometry as `proact.sim.scene.circle_wall_clearance` with the walls' arrays prepared
    once, for the per-tick checks of the episode (a few µs instead of tens).
    """

    def __init__(self, walls: ArrayLike) -> None:
        seg = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
        self.n = seg.shape[0]
        self._a = seg[:, 0, :]
        self._ab = seg[:, 1, :] - seg[:, 0, :]
        len2 = np.einsum("ij,ij->i", self._ab, self._ab)
        self._inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
        self._ax, self._ay = self._a[:, 0].copy(), self._a[:, 1].copy()
        self._bx, self._by = self._ab[:, 0].copy(), self._ab[:, 1].copy()
        self._rows = list(
            zip(
                *(
                    v.tolist()
                    for v in (
                        self._a[:, 0],
                        self._a[:, 1],
                        self._ab[:, 0],
                        self._ab[:, 1],
                        self._inv_len2,
                    )
                ),
                strict=True,
            )
        )

    def distances(self, points: ArrayLike) -> Array:
        """Distance of each point ``(K, 2)`` to the nearest wall, (K,) (inf without walls)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.n == 0:
            return np.full(p.shape[0], np.inf)
        px = p[:, 0:1] - self._ax  # (K, W); elementwise ops: einsum costs more at this size
        py = p[:, 1:2] - self._ay
        t = (px * self._bx + py * self._by) * self._inv_len2
        np.clip(t, 0.0, 1.0, out=t)
        px -= t * self._bx
        py -= t * self._by
        px *= px
        py *= py
        px += py
        return np.sqrt(px.min(axis=1))

    def distance(self, x: float, y: float) -> float:
        """Distance of one point to the nearest wall (plain floats)."""
        best = math.inf
        for ax, ay, bx, by, inv in self._rows:
            px, py = x - ax, y - ay
            t = (px * bx + py * by) * inv
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            dx, dy = px - t * bx, py - t * by
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
        return math.sqrt(best)

    def touching(
        self, x: float, y: float, radius: float
    ) -> list[tuple[int, float, tuple[float, float]]]:
        """The walls closer than `radius` (m) to the point: ``(segment index, distance, closest
        point on the segment)``, nearest first (empty if none)."""
        hits = []
        r2 = radius * radius
        for i, (ax, ay, bx, by, inv) in enumerate(self._rows):
            px, py = x - ax, y - ay
            t = (px * bx + py * by) * inv
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            dx, dy = px - t * bx, py - t * by
            d2 = dx * dx + dy * dy
            if d2 < r2:
                hits.append((i, math.sqrt(d2), (ax + t * bx, ay + t * by)))
        hits.sort(key=lambda h: (h[1], h[0]))
        return hits
