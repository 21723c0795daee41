r"""Global planner: a reference path for the object centre from start to goal, keeping clearance.

The paper assumes "a global path planner" that supplies the reference path :math:`\mathcal{P}^{xy}`
(§III, §IV-A): a geometric route with no timing, sampled at 0.1 m. Three steps:

1. **Shortest route with clearance** ``c``: a visibility graph. Every wall segment and obstacle is
   inflated by ``c`` (shapely ``buffer``, round caps); the nodes are the start and goal lead-in
   points and the reflex vertices of the remaining free region, the edges are the node pairs whose
   straight segment keeps distance ``>= c`` to every wall, and `networkx` finds the shortest path.
   The path leaves the start and reaches the goal straight along their yaw for ``lead_in`` metres
   (the pose's yaw is the direction of travel).
2. **Smoothing** by an elastic band (Quinlan & Khatib, 1993): the band's points minimise

   .. math:: E = \tfrac{w_b}{2} \sum_i \lVert p_{i-1} - 2 p_i + p_{i+1} \rVert^2
               + \tfrac{w_t}{2} \sum_i \lVert p_{i+1} - p_i \rVert^2
               + \tfrac{w_r}{2} \sum_i \sum_j \big(d^\star - d_j(p_i)\big)_+^2,

   bending, tension, and a push away from every wall ``j`` closer than the preferred clearance
   ``d*`` (``d_j(p)`` is the distance to wall segment ``j``). Each step solves the quadratic part
   implicitly (a banded linear solve), takes the wall push explicitly, limits the move to a few
   centimetres so the band cannot jump through a wall, and projects points back out to the hard
   clearance. The lead-in points stay fixed, so the start and goal headings are kept. The result
   turns corners on arcs wider than the clearance and runs near corridor centres where corridors
   are narrower than ``2 d*``.
3. **Resampling** at ``spacing`` (0.1 m) and an exact check: every segment of the final polyline is
   at least ``c`` from every wall (segment-to-segment distance), else RuntimeError.

Clearance default: the layout's ``clearance`` (`proact.workspace.layout.DEFAULT_CLEARANCE` = 0.5 m,
the MMO-700 base half-width ~0.40 m plus 0.10 m), i.e. the object-centre path stays that far from
every wall. Human-dyad training layouts set 0.45 m (stretcher half-width 0.30 m plus the carriers).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.linalg import solve_banded
from shapely.geometry import MultiLineString, Polygon
from shapely.geometry.polygon import orient

from proact.errors import InputError
from proact.geometry.polyline import (
    closest_points_on_segments,
    polyline_segments,
    resample,
    segments_min_distance,
)
from proact.workspace.layout import DEFAULT_PATH_SPACING, Workspace

__all__ = ["NoRouteError", "free_region", "path_clearance", "plan_reference_path", "shortest_route"]

# Segments per quarter circle of the inflated obstacles' round caps.
QUAD_SEGS = 8
# The shortest route is planned this much (m) farther from the walls than the requested clearance,
# so the band's hard constraint and the 0.1 m chords never fall below the requested clearance.
PLAN_MARGIN = 0.02
# Band sample spacing (m) and the largest move of one band point per iteration (m).
BAND_SPACING = 0.1
BAND_MAX_STEP = 0.03


class NoRouteError(InputError):
    """No collision-free route exists at the requested clearance (the layout or the clearance
    asked for is at fault: an `InputError`, so also a ValueError)."""


def free_region(ws: Workspace, clearance: float) -> shapely.Geometry:
    """The points of the room at least ``clearance`` (m) from every wall and outside every
    obstacle.

    Round caps are polygonised with `QUAD_SEGS` chords per quarter circle; the buffer radius is
    ``clearance / cos(pi / (4 QUAD_SEGS))`` so the chords, not only the vertices, keep the
    clearance.
    """
    inflate = clearance / math.cos(math.pi / (4 * QUAD_SEGS))
    blocked = [MultiLineString(list(ws.all_walls)).buffer(inflate, quad_segs=QUAD_SEGS)]
    blocked += [poly.buffer(inflate, quad_segs=QUAD_SEGS) for poly in ws.obstacle_polygons()]
    return ws.region().difference(shapely.union_all(blocked))


def _reflex_vertices(region: shapely.Geometry) -> NDArray[np.float64]:
    """Vertices where the free region is locally non-convex: where shortest paths bend."""
    polys = list(region.geoms) if hasattr(region, "geoms") else [region]
    out = []
    for poly in polys:
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        poly = orient(poly, sign=1.0)  # free space on the left of every ring
        for ring in (poly.exterior, *poly.interiors):
            v = np.asarray(ring.coords)[:-1]
            e_in = v - np.roll(v, 1, axis=0)
            e_out = np.roll(v, -1, axis=0) - v
            cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
            out.append(v[cross < -1e-12])
    return np.concatenate(out) if out else np.zeros((0, 2))


def path_clearance(path: NDArray[np.float64], walls: NDArray[np.float64]) -> float:
    """Smallest distance (m) from any segment of `path` (M, 2) to any wall segment (W, 2, 2)."""
    if walls.shape[0] == 0:
        return math.inf
    return float(segments_min_distance(polyline_segments(path), walls).min())


def _lead_length(
    walls: NDArray, point: NDArray, direction: NDArray, lead: float, c: float
) -> float:
    """Longest straight run <= `lead` (m) from `point` along `direction` that keeps clearance
    `c`."""
    while lead > 1e-3:
        seg = np.array([[point, point + lead * direction]])
        if walls.shape[0] == 0 or segments_min_distance(seg, walls).min() >= c:
            return lead
        lead *= 0.5
    return 0.0


def shortest_route(
    ws: Workspace, clearance: float | None = None, lead_in: float = 0.4
) -> NDArray[np.float64]:
    """Step 1: the shortest polyline start -> goal keeping `clearance` (m), with straight lead-ins.

    Raises:
        NoRouteError: the start or goal is too close to a wall, or no route exists.
    """
    return _shortest_route(ws, clearance, lead_in)[0]


def _shortest_route(
    ws: Workspace, clearance: float | None, lead_in: float
) -> tuple[NDArray[np.float64], float, float]:
    """`shortest_route` and the lengths (m) of its start and goal lead-ins."""
    c = ws.clearance if clearance is None else float(clearance)
    if not (math.isfinite(c) and c >= 0):
        raise InputError(f"clearance: must be a finite number >= 0 m, got {clearance!r}")
    walls = ws.all_walls
    where = f"workspace {ws.name!r}" + (f" ({ws.source})" if ws.source else "")
    for key in ("start", "goal"):
        pose = getattr(ws, key)
        d = float(ws.wall_distance(pose.position)[0])
        if d < c:
            raise NoRouteError(
                f"{where}: {key} ({pose.x:g}, {pose.y:g}) is {d:.3f} m from the nearest wall, "
                f"less than the planner clearance {c:g} m"
            )
    start, goal = ws.start.position, ws.goal.position
    gap = float(np.linalg.norm(goal - start))
    lead_max = min(lead_in, 0.25 * gap)
    lead_s = _lead_length(walls, start, ws.start.direction, lead_max, c)
    lead_g = _lead_length(walls, goal, -ws.goal.direction, lead_max, c)
    a = start + lead_s * ws.start.direction
    b = goal - lead_g * ws.goal.direction

    c_plan = c + PLAN_MARGIN
    nodes = np.vstack((a, b, _reflex_vertices(free_region(ws, c_plan))))
    i, j = np.triu_indices(nodes.shape[0], k=1)
    segs = np.stack((nodes[i], nodes[j]), axis=1)
    if walls.shape[0]:
        d = segments_min_distance(segs, walls).min(axis=1)
        # The lead-in points may sit between c and c_plan from a wall: hold their edges to c only.
        need = np.where((i < 2) | (j < 2), c, c_plan) - 1e-9
        ok = d >= need
    else:
        ok = np.ones(i.shape[0], dtype=bool)
    graph = nx.Graph()
    graph.add_nodes_from(range(nodes.shape[0]))
    lengths = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1)
    graph.add_weighted_edges_from(
        zip(i[ok].tolist(), j[ok].tolist(), lengths[ok].tolist(), strict=True)
    )
    try:
        route = nx.shortest_path(graph, 0, 1, weight="weight")
    except nx.NetworkXNoPath:
        raise NoRouteError(
            f"{where}: no route from start ({ws.start.x:g}, {ws.start.y:g}) to goal "
            f"({ws.goal.x:g}, {ws.goal.y:g}) with clearance {c:g} m"
        ) from None
    pts = [start, *nodes[route], goal]
    out = np.array(pts)
    keep = np.concatenate(([True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-9))
    return out[keep], lead_s, lead_g


def _banded_system(n: int, w_bend: float, w_tension: float, tau: float) -> NDArray[np.float64]:
    """Banded form of ``I + tau (w_b D2^T D2 + w_t D1^T D1)`` for `n` free points (ends held
    outside)."""
    # D2^T D2 on an infinite chain has stencil (1, -4, 6, -4, 1); D1^T D1 has (-1, 2, -1). Rows near
    # the ends keep the same stencil: the fixed neighbours move to the right-hand side.
    ab = np.zeros((5, n))
    ab[0, 2:] = tau * w_bend
    ab[1, 1:] = tau * (-4 * w_bend - w_tension)
    ab[2, :] = 1 + tau * (6 * w_bend + 2 * w_tension)
    ab[3, :-1] = tau * (-4 * w_bend - w_tension)
    ab[4, :-2] = tau * w_bend
    return ab


def _push_out(p: NDArray, walls: NDArray, distance: float, iterations: int = 3) -> NDArray:
    """Move points closer than `distance` to a wall out along the normal of their nearest wall."""
    for _ in range(iterations):
        closest, dist, _ = closest_points_on_segments(p, walls)
        k = np.argmin(dist, axis=1)
        rows = np.arange(p.shape[0])
        d = dist[rows, k]
        bad = (d < distance) & (d > 1e-12)
        if not bad.any():
            break
        q = closest[rows[bad], k[bad]]
        p[bad] = q + (p[bad] - q) * (distance / d[bad])[:, None]
    return p


def _elastic_band(
    route: NDArray[np.float64],
    walls: NDArray[np.float64],
    fixed_start: float,
    fixed_end: float,
    hard_clearance: float,
    preferred_clearance: float,
    iterations: int,
) -> NDArray[np.float64]:
    """Step 2: smooth `route` keeping `hard_clearance` (m); points within the fixed lengths stay."""
    band = resample(route, BAND_SPACING)
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(band, axis=0), axis=1))))
    total = s[-1]
    # At least two fixed points at each end, so the bending term sees the end headings.
    free = (s > max(fixed_start, 1.5 * BAND_SPACING)) & (
        s < total - max(fixed_end, 1.5 * BAND_SPACING)
    )
    idx = np.flatnonzero(free)
    if idx.size < 3 or walls.shape[0] == 0:
        return band
    lo, hi = idx[0], idx[-1]
    m = hi - lo + 1
    # Per-point weights at 0.1 m spacing. As a continuous curve: bending w_b h^3, tension w_t h and
    # wall push w_r / h per metre, so bending outweighs tension over lengths below
    # sqrt(w_b h^2 / w_t) = 1 m (turns round over about a metre) and the push outweighs bending
    # beyond (w_b h^4 / w_r)^(1/4) ~ 0.4 m (walls closer than d* move the path). tau: the step of
    # the gradient flow, implicit in the quadratic terms, explicit (and stable) in the push.
    w_bend, w_tension, w_wall, tau = 5.0, 0.05, 0.016, 20.0
    ab = _banded_system(m, w_bend, w_tension, tau)
    p = band.copy()
    for _ in range(iterations):
        x = p[lo : hi + 1]
        rhs = x.copy()
        # Fixed neighbours enter the right-hand side with the opposite sign of their stencil entry.
        left2, left1, right1, right2 = p[lo - 2], p[lo - 1], p[hi + 1], p[hi + 2]
        rhs[0] -= tau * (w_bend * left2 + (-4 * w_bend - w_tension) * left1)
        rhs[1] -= tau * (w_bend * left1)
        rhs[-1] -= tau * (w_bend * right2 + (-4 * w_bend - w_tension) * right1)
        rhs[-2] -= tau * (w_bend * right1)
        closest, dist, _ = closest_points_on_segments(x, walls)
        gap = np.clip(preferred_clearance - dist, 0.0, None)
        away = (x[:, None, :] - closest) / np.maximum(dist, 1e-12)[..., None]
        rhs += tau * w_wall * np.einsum("kw,kwi->ki", gap, away)
        new = solve_banded((2, 2), ab, rhs)
        step = new - x
        norm = np.linalg.norm(step, axis=1)
        scale = np.minimum(1.0, BAND_MAX_STEP / np.maximum(norm, 1e-12))
        p[lo : hi + 1] = _push_out(x + step * scale[:, None], walls, hard_clearance)
        if norm.max() < 5e-5:  # 0.05 mm per iteration: settled to well under a millimetre
            break
    return p


def plan_reference_path(
    ws: Workspace,
    clearance: float | None = None,
    spacing: float = DEFAULT_PATH_SPACING,
    preferred_clearance: float | None = None,
    lead_in: float = 0.4,
    iterations: int = 200,
) -> NDArray[np.float64]:
    """A smooth reference path ``(M, 2)`` start -> goal at `spacing` (m), `clearance` (m) from
    every wall.

    Args:
        ws: the layout (its walls, boundary, obstacles, start and goal).
        clearance: hard minimum distance from the path to every wall; default ``ws.clearance``.
        spacing: output point spacing (0.1 m in the paper).
        preferred_clearance: the band pushes the path away from walls closer than this; default
            ``clearance + 0.3`` m.
        lead_in: straight run along the start and goal yaw (m), shortened where a wall is near.
        iterations: most elastic-band iterations (each a banded solve, ~0.3 ms for 100 points); the
            band stops earlier once no point moves more than 0.05 mm.

    Raises:
        NoRouteError (an InputError, a ValueError): the start/goal is closer to a wall than
            `clearance`, or no route.
        InputError: `clearance` or `preferred_clearance` is out of range.
        RuntimeError: the smoothed path breaks the clearance (a bug, never expected).
    """
    c = ws.clearance if clearance is None else float(clearance)
    route, lead_s, lead_g = _shortest_route(ws, c, lead_in)
    walls = ws.all_walls
    d_star = c + 0.3 if preferred_clearance is None else float(preferred_clearance)
    if not (math.isfinite(d_star) and d_star >= c):
        raise InputError(
            f"preferred_clearance: must be finite and >= clearance ({c:g} m), "
            f"got {preferred_clearance!r}"
        )
    band = _elastic_band(route, walls, lead_s, lead_g, c + PLAN_MARGIN, d_star, iterations)
    path = resample(band, spacing)
    got = path_clearance(path, walls)
    if got < c - 1e-9:
        raise RuntimeError(
            f"workspace {ws.name!r}: smoothed path comes {got:.4f} m from a wall, less than the "
            f"clearance {c:g} m"
        )
    return path
