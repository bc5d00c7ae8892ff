"""Flyable routes: a dense planned path cut to the few waypoints a flight management system takes.

The planner's paths have a vertex every few hundred metres. A route keeps at most ``max_points``
waypoints, chosen in three steps:

1. **Where** (`waypoint_indices`): the label (drifting-frame) path, where strips are straight and
   rings are the density's contours, is cut into the fewest legs whose chords stay within a
   tolerance of it, each leg as long as the tolerance allows (forward greedy), the tolerance the
   smallest that fits the budget, tighter where the density is high. The largest deviation is then
   nearly uniform along the path, smaller than that of top-down Douglas-Peucker splits of the same
   count on curved tracks. A leg may end a little short, where a neighbouring track (W away) has a
   waypoint, so that tracks side by side bend at the same places and their bands still touch.
2. **Drift-corrected** (`fit_waypoints`): each kept vertex is replaced by the ground waypoint that
   makes the legs, flown straight on the ground, closest (least squares) to the dense drifted path:
   the chords cross the curve instead of cutting inside it. The route is flown at one speed, no faster
   than the search speed, from the dense path's first time to its last (`timed_waypoints`): each
   waypoint's time (its ETA) follows from the distance flown to it.
3. **Judged as flown** (`flown_label`): the label path of the flown legs is the dense label path moved
   by the legs' ground deviation at the same instant (the flow map's inverse to first order), and the
   detection model judges it as it judges the dense path
   (`tisearch.search.planner.detection.expected_pos`).

The cost in POS against the dense paths is measured by ``benchmarks/accuracy/route_cost.py``.
"""

from __future__ import annotations

import numpy as np

from tisearch.search.planner.endurance import aligned_label
from tisearch.search.planner.plan import AircraftPlan, PlannerInputError

MAX_WAYPOINTS = 100  # a route's waypoints: what an FMS flight plan holds comfortably
TOLERANCE_M = 25.0  # no waypoint for a deviation under this (m): a fraction of a sweep width
COLLINEAR_M = 1e-3  # a vertex this close to its neighbours' chord is a densified one, not a candidate (m)
FIT_ITERATIONS = 3  # projection / least-squares rounds of `fit_waypoints`
SHRINK_ROUNDS = 20  # bisections of the fraction of the fitted moves kept where the route is too long
TIE = 0.5  # pull of each waypoint toward its dense vertex, in dense vertices' weight: keeps the fit posed
SEARCH_ROUNDS = 8  # tolerance searches of `waypoint_indices`
# a deviation costs about the density times its area; its full weight overspends on the core and starves the
# rim, a fourth power spends a little more of the budget where the mass is (benchmarks/accuracy/route_cost.py)
DENSITY_POWER = 0.25
WEIGHT_FLOOR = 0.5  # the tolerance at most doubles on empty water: a zero weight would let a chord skip it all
FULL = 0.97  # the search stops at a route of this fraction of the budget
SNAP_BACK = 0.3  # a leg may end this fraction short of its reach to meet a neighbouring track's waypoint
SNAP_SKIP = 3  # the route's own last waypoints are not its neighbours
SNAP_REACH = 1.6  # a neighbouring track's waypoint is within this many sweep widths


def _farthest(xy: np.ndarray, i: int, j: int) -> tuple[float, int]:
    """The vertex strictly between i and j farthest from the segment i-j: (distance m, index)."""
    if j - i < 2:
        return 0.0, -1
    a, b = xy[i], xy[j]
    p = xy[i + 1: j]
    ab = b - a
    L2 = float(ab @ ab)
    if L2 == 0.0:
        d = np.hypot(*(p - a).T)
    else:
        s = np.clip(((p - a) @ ab) / L2, 0.0, 1.0)
        d = np.hypot(*(p - (a + s[:, None] * ab)).T)
    k = int(np.argmax(d))
    return float(d[k]), i + 1 + k


def simplify_indices(xy, max_points: int = MAX_WAYPOINTS, tolerance_m: float = TOLERANCE_M) -> np.ndarray:
    """Indices of at most ``max_points`` vertices, the ends always, top-down by deviation (Douglas-Peucker).

    Parameters
    ----------
    xy : array_like (K, 2)
        Dense path (plane m).
    max_points : int
        Most vertices kept (at least 2).
    tolerance_m : float
        Stop once every dropped vertex lies within this of its leg (m).

    Returns
    -------
    numpy.ndarray of int
        Increasing indices into ``xy``, first 0 and last K - 1 (all of them for K <= 2).
    """
    import heapq

    _check_budget(max_points)
    xy = np.asarray(xy, float).reshape(-1, 2)
    n = len(xy)
    if n <= 2:
        return np.arange(n)
    keep = {0, n - 1}
    d, k = _farthest(xy, 0, n - 1)
    heap = [(-d, 0, n - 1, k)]
    while heap and len(keep) < max_points:
        negd, i, j, k = heapq.heappop(heap)
        if -negd <= tolerance_m or k < 0:
            break
        keep.add(k)
        for a, b in ((i, k), (k, j)):
            d, m = _farthest(xy, a, b)
            if m >= 0:
                heapq.heappush(heap, (-d, a, b, m))
    return np.array(sorted(keep), dtype=int)


def _check_budget(max_points) -> None:
    if not (isinstance(max_points, (int, np.integer)) and max_points >= 2):
        raise PlannerInputError("route", "max_points", "a whole number of waypoints, at least 2", max_points)


def _corners(xy: np.ndarray) -> np.ndarray:
    """Indices of the vertices not on the segment between their two neighbours (and the ends)."""
    a, b, c = xy[:-2], xy[1:-1], xy[2:]
    ac = c - a
    cross = np.abs(ac[:, 0] * (b - a)[:, 1] - ac[:, 1] * (b - a)[:, 0])
    off = cross > COLLINEAR_M * np.maximum(np.hypot(ac[:, 0], ac[:, 1]), 1e-9)
    off |= np.einsum("ij,ij->i", b - a, c - b) <= 0.0  # a reversal on the line is a corner too
    return np.concatenate([[0], 1 + np.flatnonzero(off), [len(xy) - 1]])


def _reach(p: np.ndarray, i: int, tol2: float, guess: int, w2=None) -> int:
    """The farthest vertex e > i of ``p`` whose chord i-e passes within sqrt(tol2) of every vertex between,
    searched in windows that double while their last chord fits (at least i + 1)."""
    n = len(p)
    m = max(4, guess)
    while True:
        hi = min(n - 1, i + m)
        if hi < i + 2:
            return hi
        a = p[i]
        ab = p[i + 2: hi + 1] - a  # chords to e = i + 2 .. hi
        ap = p[i + 1: hi] - a  # vertices j = i + 1 .. hi - 1
        L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        dot = ap @ ab.T  # (j, e)
        s = np.clip(dot / L2, 0.0, 1.0)
        d2 = np.einsum("ij,ij->i", ap, ap)[:, None] - 2.0 * s * dot + s * s * L2
        # vertex j counts for chord e only when it lies before e
        d2 = np.where(np.arange(ap.shape[0])[:, None] < np.arange(ab.shape[0])[None, :] + 1, d2, 0.0)
        if w2 is not None:
            d2 = d2 * w2[i + 1: hi, None]
        ok = d2.max(axis=0) <= tol2
        if hi == n - 1 or not ok[-1]:
            # the last chord within the tolerance (the deviation need not grow monotonically with e)
            return i + 2 + int(np.flatnonzero(ok)[-1]) if ok.any() else i + 1
        m *= 2


def _greedy(p: np.ndarray, tol: float, guess: int, limit: int, snap=None, w2=None) -> np.ndarray:
    """Forward greedy legs of ``p`` within ``tol``: vertex indices (stops early past ``limit`` of them).

    ``snap``: (tree of the waypoints already laid, reach m), see `waypoint_indices`."""
    n = len(p)
    keep = [0]
    i = 0
    while i < n - 1 and len(keep) <= limit:
        e = _reach(p, i, tol * tol, guess, w2)
        guess = 2 * (e - i)
        if snap is not None and e < n - 1 and e - i >= 4:
            e = _snapped(p, i, e, keep, *snap)
        keep.append(e)
        i = e
    return np.asarray(keep, dtype=int)


def _count(idx: np.ndarray, n: int) -> float:
    """The legs a pass would cut: those it cut, counted in proportion where it stopped at the budget."""
    return max(len(idx), 2) * (n - 1) / max(int(idx[-1]), 1)


def _snapped(p: np.ndarray, i: int, e: int, keep: list, tree, reach_m: float) -> int:
    """The leg's end moved back (to at most ``SNAP_BACK`` of the leg) to the vertex nearest a waypoint of a
    neighbouring track: its own earlier ones bar the last few, and those of ``tree``, within ``reach_m``."""
    s0 = i + max(1, int((1.0 - SNAP_BACK) * (e - i)))
    cand = p[s0: e + 1]
    best = np.full(len(cand), np.inf)
    if tree is not None:
        best = tree.query(cand, distance_upper_bound=reach_m)[0]
    own = keep[:-SNAP_SKIP]
    if own:
        d = np.sqrt(((cand[:, None, :] - p[own][None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
        best = np.minimum(best, d)
    if not np.isfinite(best).any() or best.min() > reach_m:
        return e
    return s0 + int(np.argmin(best))


def waypoint_indices(xy, max_points: int = MAX_WAYPOINTS, tolerance_m: float = TOLERANCE_M, neighbours=None,
                     width_m: float = 0.0, start_m: float = 0.0) -> np.ndarray:
    """Indices of at most ``max_points`` vertices of ``xy`` whose chords follow it within the smallest tolerance.

    The vertices on the segment between their neighbours (densified ones) are dropped first; the rest are
    cut into legs by a forward greedy (each leg the longest whose chord stays within the tolerance of the
    vertices it skips), the tolerance searched (the count goes about as its inverse square root on curved
    tracks) down to ``tolerance_m``.

    With a sweep width, a leg may end a little short of its reach (``SNAP_BACK``) at the vertex nearest a
    waypoint of a neighbouring track (within ``SNAP_REACH`` sweep widths: ``neighbours``, and the path's own
    earlier turns round a ring). Tracks W apart then bend at the same places, and their chords deviate
    alike: the bands they sweep still touch, where independent cuts open gaps between them.

    Parameters
    ----------
    xy : array_like (K, 2)
        Dense path (plane m).
    max_points : int
        Most vertices kept (at least 2).
    tolerance_m : float
        The tolerance sought no lower than this (m).
    neighbours : array_like (M, 2), optional
        Waypoints of the tracks already cut (same frame as ``xy``, m).
    width_m : float
        Sweep width W (m); 0: no snapping.
    start_m : float
        The tolerance tried first (m): a neighbouring track's (0: one and a half times ``tolerance_m``).

    Returns
    -------
    numpy.ndarray of int
        Increasing indices into ``xy``, first 0 and last K - 1 (all of them for K <= 2).
    """
    return _cut(xy, max_points, tolerance_m, neighbours, width_m, start_m)[0]


def _cut(xy, max_points: int, tolerance_m: float, neighbours, width_m: float, start_m: float, weights=None
         ) -> tuple[np.ndarray, float]:
    """`waypoint_indices`' indices and the tolerance they keep (m)."""
    from scipy.spatial import cKDTree

    _check_budget(max_points)
    xy = np.asarray(xy, float).reshape(-1, 2)
    n = len(xy)
    if n <= 2:
        return np.arange(n), 0.0
    cand = _corners(xy)
    if len(cand) <= max_points:
        return cand, 0.0
    p = xy[cand]
    snap = None
    if width_m > 0:
        nb = np.empty((0, 2)) if neighbours is None else np.asarray(neighbours, float).reshape(-1, 2)
        snap = (cKDTree(nb) if len(nb) else None, SNAP_REACH * width_m)
    guess = max(4, 2 * len(p) // max_points)
    w2 = None if weights is None else np.asarray(weights, float)[cand] ** 2
    best, best_tol = np.array([0, len(p) - 1]), np.inf  # the two ends: always within the budget
    floor = max(tolerance_m, 1.0)
    # the count goes as tol^-beta (1/2 on smooth curves): secant steps in log-log toward the budget, bracketed
    t = max(start_m, floor)
    lo, hi = 0.0, np.inf  # lo: too many legs; hi: fits
    seen = []
    for _ in range(SEARCH_ROUNDS):
        idx = _greedy(p, t, guess, max_points, snap, w2)
        k = _count(idx, len(p))
        if idx[-1] == len(p) - 1 and len(idx) <= max_points:
            if t < best_tol:
                best, best_tol = idx, t
            hi = min(hi, t)
            if len(idx) >= FULL * max_points or t <= floor:
                break
        else:
            lo = max(lo, t)
        seen.append((t, k))
        beta = 0.5
        if len(seen) > 1 and seen[-1][0] != seen[-2][0] and seen[-1][1] != seen[-2][1]:
            (t0, k0), (t1, k1) = seen[-2:]
            beta = min(max(-np.log(k1 / k0) / np.log(t1 / t0), 0.2), 1.5)
        t = max(t * (k / (0.995 * max_points)) ** (1.0 / beta), floor)
        if not lo < t < hi:
            t = np.sqrt(lo * hi) if lo > 0 and np.isfinite(hi) else (2.0 * lo if lo > 0 else max(0.5 * hi, floor))
    if not np.isfinite(best_tol):  # no tolerance searched fits: the farthest-point cut always does
        return simplify_indices(xy, max_points, tolerance_m), np.inf
    return cand[best], best_tol


def fit_waypoints(xy, idx, iterations: int = FIT_ITERATIONS, weights=None) -> np.ndarray:
    """Waypoints (K, 2) whose straight legs lie closest to the dense path ``xy``: least squares, ends fixed.

    Each dense vertex j belongs to the leg of its kept vertices idx[m] <= j < idx[m + 1]; its foot on that
    leg is V_m + s_j (V_{m+1} - V_m) with s_j its projection. Given the s_j the sum of weighted squared
    distances is quadratic in the waypoints, with a tridiagonal normal matrix (solved banded); projection
    and solve alternate ``iterations`` times, starting from the kept vertices. Each waypoint is also tied
    to its own vertex with the weight ``TIE`` so that a leg with no vertex between its ends stays put.

    Parameters
    ----------
    xy : array_like (N, 2)
        Dense path (plane m).
    idx : array_like of int (K,)
        Increasing indices of the kept vertices, first 0 and last N - 1.
    iterations : int
        Projection and solve rounds.
    weights : array_like (N,), optional
        Weight of each dense vertex (default 1).

    Returns
    -------
    numpy.ndarray (K, 2)
        Waypoints (plane m); the first and last are ``xy``'s ends.
    """
    from scipy.linalg import solve_banded

    xy = np.asarray(xy, float).reshape(-1, 2)
    idx = np.asarray(idx, int)
    K, n = len(idx), len(xy)
    V = xy[idx].copy()
    if K <= 2:
        return V
    w = np.ones(n) if weights is None else np.asarray(weights, float)
    m = np.clip(np.searchsorted(idx, np.arange(n), side="right") - 1, 0, K - 2)
    for _ in range(iterations):
        a, d = V[m], V[m + 1] - V[m]
        L2 = np.einsum("ij,ij->i", d, d)
        s = np.clip(np.einsum("ij,ij->i", xy - a, d) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
        diag = np.bincount(m, (1 - s) ** 2 * w, K) + np.bincount(m + 1, s * s * w, K) + TIE
        off = np.bincount(m, s * (1 - s) * w, K - 1)
        rhs = np.stack([np.bincount(m, (1 - s) * w * xy[:, c], K) + np.bincount(m + 1, s * w * xy[:, c], K)
                        for c in (0, 1)], axis=1) + TIE * xy[idx]
        r = rhs[1:-1]
        r[0] -= off[0] * V[0]
        r[-1] -= off[-1] * V[-1]
        band = np.zeros((3, K - 2))
        band[0, 1:] = off[1:-1]
        band[1] = diag[1:-1]
        band[2, :-1] = off[1:-1]
        V[1:-1] = solve_banded((1, 1), band, r)
    return V


def timed_waypoints(V, kept, t0_s: float, t1_s: float, speed_ms: float) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints flown at one constant speed from ``t0_s`` to ``t1_s``, no faster than ``speed_ms``: (V, t_s).

    The fitted legs cross the curve, so on a curve they are a fraction of a percent longer than the path
    between their dense vertices, and shorter past a corner; each leg keeping its dense vertices' times
    would ask some legs to be flown faster than the search speed. Instead the route is flown at one speed in
    the dense path's time, each waypoint's time in proportion to the distance flown; where the fitted
    route is longer than the search speed flies in that time, every waypoint is drawn back toward its dense
    vertex ``kept`` by the same fraction (bisected: the chords between dense vertices are never longer than
    the path).
    """
    V, kept = np.asarray(V, float), np.asarray(kept, float)
    budget = speed_ms * (t1_s - t0_s) + 1e-6

    def length(alpha):
        d = np.diff(kept + alpha * (V - kept), axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    alpha = 1.0
    if length(1.0) > budget:
        lo, hi = 0.0, 1.0
        for _ in range(SHRINK_ROUNDS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if length(mid) <= budget else (lo, mid)
        alpha = lo
    W = kept + alpha * (V - kept)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(W, axis=0).T))])
    if len(W) < 2 or s[-1] <= 0.0:
        return W, np.linspace(t0_s, t1_s, len(W))
    return W, t0_s + (t1_s - t0_s) * s / s[-1]


def flown_label(a: AircraftPlan, waypoints, times_s) -> np.ndarray:
    """The label path (N, 2) of the route flown: straight legs between ``waypoints`` at ``times_s``.

    At each dense vertex's time t_j the aircraft is at its route's point c_j (constant speed along each leg)
    instead of at the dense ground vertex x_j; the water under it was at the window start at
    label(x_j) + (c_j - x_j), to first order in the flow map's gradient (the legs deviate from the dense
    path by hundreds of metres, over which the drift since the window start varies far less).
    """
    xy, t = np.asarray(a.xy, float), np.asarray(a.t_s, float)
    V, tw = np.asarray(waypoints, float).reshape(-1, 2), np.asarray(times_s, float)
    lab = aligned_label(a)
    if len(V) < 2:
        return lab
    c = np.stack([np.interp(t, tw, V[:, 0]), np.interp(t, tw, V[:, 1])], axis=1)
    return lab + (c - xy)


def simplify_plan(a: AircraftPlan, max_points: int = MAX_WAYPOINTS, tolerance_m: float = TOLERANCE_M,
                  neighbours=None, width_m: float = 0.0) -> AircraftPlan:
    """``a`` as a route of at most ``max_points`` drift-corrected waypoints with their times (ETAs).

    The waypoints are chosen on the label path (`waypoint_indices`; ``neighbours``: label waypoints of the
    tracks already cut, ``width_m`` the sweep width) and fitted on the ground (`fit_waypoints`). The route's
    ``xy`` and ``t_s`` are its waypoints and their times (s since the window start); its ``label_xy`` is the
    label path of the legs flown (`flown_label`), what the detection model judges.
    """
    _check_budget(max_points)
    if len(a.xy) == 0:
        return a
    return _simplified(a, max_points, tolerance_m, neighbours, width_m)[0]


def _simplified(a: AircraftPlan, max_points: int, tolerance_m: float, neighbours, width_m: float,
                start_m: float = 0.0, density=None) -> tuple[AircraftPlan, float]:
    """`simplify_plan`'s route and the tolerance its waypoints keep (m)."""
    lab = aligned_label(a)
    w = None
    if density is not None:
        pd, gx, gy = density
        w = _density_weights(lab, pd, gx, gy)
    idx, tol = _cut(lab, max_points, tolerance_m, neighbours, width_m, start_m, w)
    t = np.asarray(a.t_s, float)
    V, tw = timed_waypoints(fit_waypoints(a.xy, idx), np.asarray(a.xy, float)[idx], t[idx[0]], t[idx[-1]],
                            a.speed_ms)
    return AircraftPlan(label_xy=flown_label(a, V, tw), xy=V, t_s=tw, speed_ms=a.speed_ms,
                        duration_s=a.duration_s, expected_pos=float("nan")), tol


def simplify_fleet(planes, max_points: int = MAX_WAYPOINTS, width_m: float = 0.0,
                   tolerance_m: float = TOLERANCE_M, density=None) -> list[AircraftPlan]:
    """Every aircraft's route (`simplify_plan`), in order, each cut to meet the waypoints of those before it.

    Parameters
    ----------
    planes : list of AircraftPlan
        The dense paths.
    max_points : int
        Most waypoints of each route (at least 2).
    width_m : float
        Sweep width W (m): the neighbouring tracks' waypoints within ``SNAP_REACH`` W are met (0: not).
    tolerance_m : float
        No waypoint for a deviation under this (m).
    density : (p (H, W), x (W,), y (H,)), optional
        The label-frame density (m-2) on its cell centres (m): the tolerance is tighter where it is high
        (``DENSITY_POWER``).
    """
    _check_budget(max_points)
    out, laid, tol = [], [], 0.0
    for a in planes:
        if len(a.xy) == 0:
            out.append(a)
            continue
        # the tolerance of the aircraft before starts the search: the fleet's tracks are alike
        r, tol = _simplified(a, max_points, tolerance_m, np.concatenate(laid) if laid else None, width_m, tol,
                             density)
        if len(r.xy):  # its waypoints' label points: the flown label path at their times
            t = np.asarray(a.t_s, float)
            laid.append(r.label_xy[np.clip(np.searchsorted(t, r.t_s), 0, len(t) - 1)])
        out.append(r)
    return out


def route_swept_mass(density, x, y, pieces, width_m: float, max_points: int = MAX_WAYPOINTS) -> float:
    """The mass a layout's label pieces sweep once each is cut to at most ``max_points`` waypoints: a layout's
    score where the routes, not the dense paths, are flown (curved rings lose more to the cut than strips).

    Parameters
    ----------
    density : array_like (H, W)
        Probability density (m-2) at the window start.
    x, y : array_like (W,), (H,)
        Cell-centre coordinates (m).
    pieces : list of array_like (K, 2)
        Each aircraft's label path (m), as `tisearch.search.planner.window` lays them.
    width_m : float
        Sweep width W (m).
    max_points : int
        Most waypoints of each route.

    Returns
    -------
    float
        The mass within W/2 of the cut pieces (a probability; `tisearch.search.planner.detection.band_mass`).
    """
    from tisearch.search.planner.detection import band_mass

    _check_budget(max_points)
    cut, laid = [], []
    for piece in pieces:
        piece = np.asarray(piece, float).reshape(-1, 2)
        if len(piece) < 2:
            continue
        idx = waypoint_indices(piece, max_points, neighbours=np.concatenate(laid) if laid else None,
                               width_m=width_m)
        cut.append(piece[idx])
        laid.append(piece[idx])
    return band_mass(density, x, y, cut, width_m)


def _density_weights(lab, p, x, y) -> np.ndarray:
    """Each label vertex's weight in the tolerance: (p / its mean along the path)^DENSITY_POWER, p the density
    of its cell (the deviation costs about p times its area)."""
    p = np.asarray(p, float)
    x, y = np.asarray(x, float), np.asarray(y, float)
    i = np.clip(np.round((lab[:, 0] - x[0]) / (x[1] - x[0])).astype(int), 0, len(x) - 1)
    j = np.clip(np.round((lab[:, 1] - y[0]) / (y[1] - y[0])).astype(int), 0, len(y) - 1)
    v = np.maximum(p[j, i], 0.0)
    mean = float(v.mean()) if v.size else 0.0
    return np.maximum((v / mean) ** DENSITY_POWER, WEIGHT_FLOOR) if mean > 0 else np.ones(len(lab))


def max_deviation_m(dense_xy, route_xy) -> float:
    """Largest distance (m) from a dense path's vertices to a route (shapely; a check of `simplify_plan`)."""
    import shapely

    if len(route_xy) < 2:
        return 0.0
    line = shapely.LineString(np.asarray(route_xy, float))
    return float(shapely.distance(shapely.points(np.asarray(dense_xy, float)), line).max())
