"""The person's route tables (`proact.sim.person`): the intended object pose as a function of
arc length on a uniform grid (`Route`) and the turn-speed cap along it (`speed_profile`).
`proact.sim.person` re-exports both.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import gaussian_filter1d

from proact.geometry.polyline import cumulative_arc_length, remove_duplicates
from proact.sim.person_params import PersonParams

__all__ = ["ROUTE_GRID", "ROUTE_SMOOTHING", "Route", "speed_profile"]

# Fixed model constants (not person parameters; see docs/person_model.md, "Fixed constants").
ROUTE_GRID = 0.05  # m, arc-length spacing of the precomputed route and speed tables
ROUTE_SMOOTHING = 0.15  # m, Gaussian sigma: persons do not walk the corners of a polyline


class Route:
    r"""A route prepared for fast lookups: the intended object pose as a function of arc length.

    On a uniform grid :math:`s_k = k\,\Delta s` (``ROUTE_GRID``) over the smoothed route: centre
    :math:`p(s_k)`, unit tangent, chord heading :math:`\psi(s_k)` (unwrapped) and
    :math:`d\psi/ds`. The route is smoothed with a Gaussian of ``ROUTE_SMOOTHING`` (end points
    kept) and extended straight beyond its ends for the chord.

    Args:
        path: ``(M, 2)`` route (m), start to goal.
        half_chord: half the grip separation (m).
    """

    def __init__(self, path: ArrayLike, half_chord: float) -> None:
        pts = remove_duplicates(np.asarray(path, dtype=float))
        if pts.ndim != 2 or pts.shape[0] < 2:
            raise ValueError(f"route: needs at least 2 distinct points, got shape {np.shape(path)}")
        if not half_chord > 0:
            raise ValueError(f"half_chord: must be > 0 m, got {half_chord!r}")
        xy = self._smoothed(pts)
        cum = cumulative_arc_length(xy)
        length = float(cum[-1])
        n = max(2, math.ceil(length / ROUTE_GRID) + 1)
        s = np.linspace(0.0, length, n)
        ds = float(s[1] - s[0])
        xy = np.stack((np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])), axis=-1)
        tangent = np.gradient(xy, s, axis=0)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
        ahead = self._extended(xy, s, tangent, s + half_chord)
        behind = self._extended(xy, s, tangent, s - half_chord)
        chord = ahead - behind
        psi = np.unwrap(np.arctan2(chord[:, 1], chord[:, 0]))
        self.length = length
        self.ds = ds
        self.n = n
        self.half_chord = float(half_chord)
        self.s = s
        self.xy = xy
        self.tangent = tangent
        self.psi = psi
        self.dpsi_ds = np.gradient(psi, s)
        # plain lists for the per-tick lookups
        self._x, self._y = xy[:, 0].tolist(), xy[:, 1].tolist()
        self._tx, self._ty = tangent[:, 0].tolist(), tangent[:, 1].tolist()
        self._psi, self._k = psi.tolist(), self.dpsi_ds.tolist()

    @staticmethod
    def _smoothed(pts: NDArray) -> NDArray:
        """The route resampled at ``ROUTE_GRID`` and Gaussian-smoothed (sigma ``ROUTE_SMOOTHING``).

        Both ends are first extended straight along their end segments, so straight ends stay
        straight and the end points stay where they are.
        """
        cum = cumulative_arc_length(pts)
        n = max(2, math.ceil(cum[-1] / ROUTE_GRID) + 1)
        s = np.linspace(0.0, cum[-1], n)
        xy = np.stack((np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])), axis=-1)
        ds = s[1] - s[0]
        sigma = ROUTE_SMOOTHING / ds
        if n < 3 or sigma < 0.5:
            return xy
        pad = math.ceil(4 * sigma)
        t0 = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
        t1 = (pts[-1] - pts[-2]) / np.linalg.norm(pts[-1] - pts[-2])
        k = np.arange(1, pad + 1)[:, None] * ds
        padded = np.vstack((xy[0] - k[::-1] * t0, xy, xy[-1] + k * t1))
        out = gaussian_filter1d(padded, sigma, axis=0, mode="nearest")[pad:-pad]
        out[0], out[-1] = xy[0], xy[-1]
        return out

    @staticmethod
    def _extended(xy: NDArray, s: NDArray, tangent: NDArray, q: NDArray) -> NDArray:
        """Points at arc lengths `q`, continued straight along the end tangents outside [0, L]."""
        out = np.stack((np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])), axis=-1)
        lo, hi = q < 0, q > s[-1]
        out[lo] = xy[0] + q[lo, None] * tangent[0]
        out[hi] = xy[-1] + (q[hi, None] - s[-1]) * tangent[-1]
        return out

    def lookup(self, s: float) -> tuple[float, float, float, float, float, float]:
        """``(x, y, tx, ty, psi, dpsi_ds)`` at arc length `s` (clamped), linear interpolation."""
        u = s / self.ds
        if u <= 0.0:
            i, f = 0, 0.0
        elif u >= self.n - 1:
            i, f = self.n - 2, 1.0
        else:
            i = int(u)
            f = u - i
        g = 1.0 - f
        j = i + 1
        return (
            g * self._x[i] + f * self._x[j],
            g * self._y[i] + f * self._y[j],
            g * self._tx[i] + f * self._tx[j],
            g * self._ty[i] + f * self._ty[j],
            g * self._psi[i] + f * self._psi[j],
            g * self._k[i] + f * self._k[j],
        )

    def point_at(self, s: float) -> tuple[float, float]:
        """Route point ``(x, y)`` at arc length `s`, continued straight along the end tangents
        beyond ``[0, length]`` (a target ahead of the goal stays ahead of it)."""
        if s >= self.length:
            d = s - self.length
            return self._x[-1] + d * self._tx[-1], self._y[-1] + d * self._ty[-1]
        if s <= 0.0:
            return self._x[0] + s * self._tx[0], self._y[0] + s * self._ty[0]
        x, y, _, _, _, _ = self.lookup(s)
        return x, y

    def tangent_at(self, s: float) -> tuple[float, float]:
        """Unit tangent ``(tx, ty)`` at arc length `s` (clamped), linear interpolation."""
        u = s / self.ds
        if u <= 0.0:
            return self._tx[0], self._ty[0]
        if u >= self.n - 1:
            return self._tx[-1], self._ty[-1]
        i = int(u)
        f = u - i
        return self._tx[i] + f * (self._tx[i + 1] - self._tx[i]), self._ty[i] + f * (
            self._ty[i + 1] - self._ty[i]
        )

    def beyond_end(self, x: float, y: float) -> float:
        """How far ``(x, y)`` lies past the route's end along its end tangent, m (0 if not past
        it)."""
        beyond = (x - self._x[-1]) * self._tx[-1] + (y - self._y[-1]) * self._ty[-1]
        return beyond if beyond > 0.0 else 0.0

    def project(self, x: float, y: float, hint: int) -> tuple[float, int]:
        """Arc length of the closest route point to ``(x, y)``, searched locally from grid index
        `hint`.

        Hill-climbs over grid points from `hint` (the object moves less than a grid step per control
        tick, so tracking stays on the right branch of a winding route), then projects on the best
        neighbouring segment. Returns ``(s, index)``.
        """
        xs, ys, last = self._x, self._y, self.n - 1
        i = 0 if hint < 0 else last if hint > last else hint
        d = (xs[i] - x) ** 2 + (ys[i] - y) ** 2
        while i < last:
            dn = (xs[i + 1] - x) ** 2 + (ys[i + 1] - y) ** 2
            if dn >= d:
                break
            i, d = i + 1, dn
        while i > 0:
            dp = (xs[i - 1] - x) ** 2 + (ys[i - 1] - y) ** 2
            if dp >= d:
                break
            i, d = i - 1, dp
        best_s = i * self.ds
        best_d = d
        for a in (i - 1, i):
            if a < 0 or a >= last:
                continue
            ax, ay = xs[a], ys[a]
            bx, by = xs[a + 1] - ax, ys[a + 1] - ay
            len2 = bx * bx + by * by
            if len2 <= 0.0:
                continue
            t = ((x - ax) * bx + (y - ay) * by) / len2
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            cx, cy = ax + t * bx - x, ay + t * by - y
            dd = cx * cx + cy * cy
            if dd < best_d:
                best_d, best_s = dd, (a + t) * self.ds
        return best_s, i


def speed_profile(route: Route, params: PersonParams) -> NDArray[np.float64]:
    r"""The turn-speed cap :math:`v_{cap}(s_k)` on the route grid (m/s).

    :math:`v_{turn} = \min(v_{max}, \sqrt{a_{lat}/|d\psi/ds|})`, previewed over the lookahead
    with the deceleration limit: :math:`v_{cap}(s) = \min_{0 \le d \le L}
    \sqrt{v_{turn}(s+d)^2 + 2 a_{dec} d}`.
    """
    kappa = np.abs(route.dpsi_ds)
    v_turn = np.minimum(params.max_speed, np.sqrt(params.lateral_accel / np.maximum(kappa, 1e-9)))
    n = route.n
    window = round(params.lookahead / route.ds)
    v2 = v_turn**2
    cap = v_turn.copy()
    for d in range(1, min(window, n - 1) + 1):
        cand = np.sqrt(v2[d:] + 2.0 * params.max_decel * d * route.ds)
        np.minimum(cap[:-d], cand, out=cap[:-d])
    return cap
