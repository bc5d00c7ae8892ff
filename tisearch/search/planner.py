"""The search planner: per-aircraft timed tracks over the drifting density (issue 10).

Pure functions: density (or posterior) on a grid + a flow map + a fleet -> one timed path per
aircraft. Coordinates are search-plane metres (equal-area), times seconds since the window start.

The bound a day's effort can reach is the probability mass in the densest region whose area is
the effort Z = sum_i v_i D_i W (`effort_bound`). A plan reaches it when every metre flown sweeps a
fresh band of width W over the densest ground, at the time the targets are there. So:

- **Drifting frame.** Targets drift; the density at the window start p(x, t0), read in the labels
  x of the flow map X(t; x), is the density of where each target *will* be. The planner lays its
  tracks in that label frame and flies each vertex, planned for time t, at X(t; x)
  (`drift_path`), so a track lands on its targets when the aircraft passes, not where they were.
- **Strips, not cells.** The label plane is cut into strips one sweep width W wide along the track
  direction; each strip's mass per metre of track decides which stretches are flown (a threshold
  lambda, bisected until the fleet's flight is used), so no track sweeps half-empty ground.
- **Few dead legs.** Flown stretches are grouped into monotone cells (one stretch per strip,
  neighbouring strips overlapping), each swept in snake order; cells are chained nearest-first
  and the chain is cut into one piece per aircraft in proportion to its flight length.
- **Turns.** Between stretches an aircraft flies a Dubins path (minimum turn radius R) rather than
  a corner; its length is charged to the flight.
- **Posterior.** The caller passes p exp(-c), c the drifted coverage already flown.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from tisearch.errors import InputError

__all__ = [
    "PlannerInputError",
    "AircraftPlan",
    "Plan",
    "turn_radius_m",
    "effort_area_m2",
    "effort_bound",
    "dubins_path",
    "plan_search",
    "drift_path",
    "flow_map_from_drifter",
    "expected_pos",
]

G = 9.80665  # m s-2
DEFAULT_BANK_DEG = 30.0  # assumption: a gentle search-pattern turn; 1.97 km radius at 380 km/h
_SUPERSAMPLE = 3  # sub-points per cell side when binning mass into strips
_DENSIFY_M = 250.0  # vertex spacing of the drifted (ground) paths
_ARC_STEP_RAD = math.radians(10.0)  # vertex spacing along turns
_FILL = 0.995  # plan up to this fraction of the flight: the drifted paths are slightly longer


class PlannerInputError(InputError, ValueError):
    """Bad input to the planner (an `InputError` that is also a `ValueError`)."""


def _fail(field_: str, expected: str, got=None):
    raise PlannerInputError("plan_search", field_, expected, got)


# --------------------------------------------------------------------------- small pieces


def turn_radius_m(speed_ms: float, bank_deg: float = DEFAULT_BANK_DEG) -> float:
    """Turn radius (m) of a level coordinated turn, R = v^2 / (g tan(bank)).

    Parameters
    ----------
    speed_ms : float
        True airspeed (m/s).
    bank_deg : float
        Bank angle (degrees), in (0, 90).
    """
    if not 0.0 < bank_deg < 90.0:
        raise PlannerInputError("turn_radius_m", "bank_deg", "a bank angle in (0, 90) degrees", bank_deg)
    return float(speed_ms) ** 2 / (G * math.tan(math.radians(bank_deg)))


def effort_area_m2(speeds_ms, durations_s, sweep_width_m: float) -> float:
    """The day's effort area Z = sum_i v_i D_i W (m^2): speeds (m/s), times on station (s), W (m)."""
    return float(np.sum(np.asarray(speeds_ms, float) * np.asarray(durations_s, float))) * float(sweep_width_m)


def effort_bound(density, cell_area_m2: float, area_m2: float) -> float:
    """The bound: probability mass in the densest region of area ``area_m2``.

    Cells are taken in order of decreasing density, the last one in part, so the bound is
    continuous in the area. No search of that effort can expect to find more (a sweep of area Z
    finds at most the mass it sweeps).

    Parameters
    ----------
    density : array_like
        Probability density (m-2) on cells of area ``cell_area_m2`` (m^2); its sum times the cell
        area is the mass inside the grid (at most 1).
    cell_area_m2 : float
    area_m2 : float
        Effort area Z (m^2).

    Returns
    -------
    float
        Mass (a probability).
    """
    p = np.asarray(density, dtype=np.float64).ravel()
    p = np.sort(p[np.isfinite(p) & (p > 0)])[::-1]
    if p.size == 0 or area_m2 <= 0:
        return 0.0
    k = area_m2 / cell_area_m2
    whole = min(int(k), p.size)
    mass = float(p[:whole].sum())
    if whole < p.size:
        mass += float(p[whole]) * (k - whole)
    return mass * cell_area_m2


# --------------------------------------------------------------------------- Dubins turns

_TWO_PI = 2.0 * math.pi


def _mod2pi(a: float) -> float:
    return a - _TWO_PI * math.floor(a / _TWO_PI)


def _dubins_words(alpha: float, beta: float, d: float):
    """Normalised (t, p, q) of the six Dubins words (Shkel & Lumelsky 2001), None where infeasible."""
    sa, sb, ca, cb = math.sin(alpha), math.sin(beta), math.cos(alpha), math.cos(beta)
    cab = math.cos(alpha - beta)
    out = {}
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
    if p2 >= 0:
        t1 = math.atan2(cb - ca, d + sa - sb)
        out["LSL"] = (_mod2pi(-alpha + t1), math.sqrt(p2), _mod2pi(beta - t1))
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
    if p2 >= 0:
        t1 = math.atan2(ca - cb, d - sa + sb)
        out["RSR"] = (_mod2pi(alpha - t1), math.sqrt(p2), _mod2pi(-beta + t1))
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out["LSR"] = (_mod2pi(-alpha + t2), p, _mod2pi(-beta + t2))
    p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out["RSL"] = (_mod2pi(alpha - t2), p, _mod2pi(beta - t2))
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
    if abs(c) <= 1.0:
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        out["RLR"] = (t, p, _mod2pi(alpha - beta - t + p))
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) <= 1.0:
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(-alpha + math.atan2(-ca + cb, d + sa - sb) + p / 2.0)
        out["LRL"] = (t, p, _mod2pi(_mod2pi(beta) - alpha - t + p))
    return out


def _dubins_best(q0, q1, radius: float):
    dx, dy = q1[0] - q0[0], q1[1] - q0[1]
    d = math.hypot(dx, dy) / radius
    th = _mod2pi(math.atan2(dy, dx)) if d > 0 else 0.0
    alpha, beta = _mod2pi(q0[2] - th), _mod2pi(q1[2] - th)
    words = _dubins_words(alpha, beta, d)
    word = min(words, key=lambda k: sum(words[k]))
    return word, words[word]


def dubins_length(q0, q1, radius_m: float) -> float:
    """Length (m) of the shortest path of curvature <= 1/radius from pose q0 to q1 (x, y, heading)."""
    if radius_m <= 0:
        return math.hypot(q1[0] - q0[0], q1[1] - q0[1])
    _, tpq = _dubins_best(q0, q1, radius_m)
    return radius_m * sum(tpq)


def dubins_path(q0, q1, radius_m: float, step_rad: float = _ARC_STEP_RAD) -> np.ndarray:
    """Waypoints (K, 2) (m) of the shortest path of turn radius ``radius_m`` from pose q0 to pose q1.

    Poses are (x, y, heading in radians counter-clockwise from +x). The path is one of the six
    Dubins words (left/right arcs and a straight); arcs are sampled every ``step_rad``. Radius 0:
    the straight leg. The first point is q0's position, the last q1's.
    """
    if radius_m <= 0:
        return np.array([[q0[0], q0[1]], [q1[0], q1[1]]], float)
    word, tpq = _dubins_best(q0, q1, radius_m)
    x, y, h = float(q0[0]), float(q0[1]), float(q0[2])
    pts = [(x, y)]
    for kind, seg in zip(word, tpq, strict=True):
        if kind == "S":
            x, y = x + seg * radius_m * math.cos(h), y + seg * radius_m * math.sin(h)
            pts.append((x, y))
            continue
        sgn = 1.0 if kind == "L" else -1.0
        # centre of the turn circle, to the left (L) or right (R) of the heading
        cx, cy = x - sgn * radius_m * math.sin(h), y + sgn * radius_m * math.cos(h)
        n = max(1, int(math.ceil(seg / step_rad)))
        for i in range(1, n + 1):
            hh = h + sgn * seg * i / n
            pts.append((cx + sgn * radius_m * math.sin(hh), cy - sgn * radius_m * math.cos(hh)))
        h = h + sgn * seg
        x, y = pts[-1]
    pts[-1] = (float(q1[0]), float(q1[1]))  # land exactly (rounding of the closed forms)
    return np.asarray(pts, float)


# --------------------------------------------------------------------------- strips and runs


@dataclass
class _Strips:
    """Mass of a set of points binned into strips W wide across the track direction ``angle``."""

    angle: float
    width: float  # W (m): strip width across the tracks
    h: float  # bin length along the tracks (m)
    u0: float
    v0: float
    q: np.ndarray  # (nj, nk) mass per bin
    cq: np.ndarray  # (nj, nk + 1) cumulative mass along each strip

    def to_plane(self, u, v):
        c, s = math.cos(self.angle), math.sin(self.angle)
        return u * c - v * s, u * s + v * c


def _strip_mass(px, py, pm, angle, width, h) -> _Strips:
    c, s = math.cos(angle), math.sin(angle)
    u = px * c + py * s
    v = -px * s + py * c
    u0, v0 = float(u.min()) - h, float(v.min())
    j = np.floor((v - v0) / width).astype(np.int64)
    k = np.floor((u - u0) / h).astype(np.int64)
    nj, nk = int(j.max()) + 1, int(k.max()) + 2
    q = np.bincount(j * nk + k, weights=pm, minlength=nj * nk).reshape(nj, nk)
    cq = np.concatenate([np.zeros((nj, 1)), np.cumsum(q, axis=1)], axis=1)
    return _Strips(angle, width, h, u0, v0, q, cq)


def _runs(st: _Strips, lam: float, leg_m: float) -> np.ndarray:
    """Stretches worth flying at a marginal value ``lam`` (mass per metre): rows (j, k0, k1, mass).

    Bins whose mass per metre reaches lam are flown; gaps shorter than a turn's flight are flown
    through (cheaper than leaving and coming back); a stretch is kept only if it pays for its
    length and for the turn that reaches it, mass >= lam (length + leg_m).
    """
    sel = st.q >= lam * st.h
    nj, nk = sel.shape
    pad = np.zeros((nj, nk + 2), np.int8)
    pad[:, 1:-1] = sel
    d = np.diff(pad, axis=1)
    sj, sk = np.nonzero(d == 1)
    _, ek = np.nonzero(d == -1)
    if sj.size == 0:
        return np.empty((0, 4))
    bridge = max(1, int(leg_m // st.h))
    new = np.ones(sj.size, bool)
    new[1:] = (sj[1:] != sj[:-1]) | (sk[1:] - ek[:-1] > bridge)
    first = np.flatnonzero(new)
    last = np.concatenate([first[1:], [sj.size]]) - 1
    j, k0, k1 = sj[first], sk[first], ek[last]
    mass = st.cq[j, k1] - st.cq[j, k0]
    keep = mass >= lam * ((k1 - k0) * st.h + leg_m)
    return np.stack([j[keep], k0[keep], k1[keep], mass[keep]], axis=1)


def _cells(runs: np.ndarray):
    """Group stretches into monotone cells: chains over consecutive strips, one stretch per strip."""
    n = len(runs)
    j = runs[:, 0].astype(int)
    a, b = runs[:, 1], runs[:, 2]
    by_strip: dict[int, list[int]] = {}
    for i in range(n):
        by_strip.setdefault(int(j[i]), []).append(i)
    down = [[] for _ in range(n)]
    up = [[] for _ in range(n)]
    for i in range(n):
        for k in by_strip.get(int(j[i]) + 1, ()):
            if a[i] < b[k] and a[k] < b[i]:
                down[i].append(k)
                up[k].append(i)
    nxt = {i: down[i][0] for i in range(n) if len(down[i]) == 1 and len(up[down[i][0]]) == 1}
    has_prev = set(nxt.values())
    cells = []
    for i in range(n):
        if i in has_prev:
            continue
        chain = [i]
        while chain[-1] in nxt:
            chain.append(nxt[chain[-1]])
        cells.append(chain)
    return cells


def _leg(t_from, t_to, radius):
    """Flight (m) from the end of one track to the start of the next (tracks: x0, y0, x1, y1)."""
    return dubins_length(_pose_end(t_from), _pose_start(t_to), radius)


def _pose_start(t):
    return (t[0], t[1], math.atan2(t[3] - t[1], t[2] - t[0]))


def _pose_end(t):
    return (t[2], t[3], math.atan2(t[3] - t[1], t[2] - t[0]))


def _cell_variants(st: _Strips, runs, chain, radius):
    """The four ways to sweep a cell (from either end, either first direction): tracks in plane
    coordinates (x0, y0, x1, y1) in flight order, and the flight each takes (tracks + turns)."""
    out = []
    for order in (chain, chain[::-1]):
        for first_dir in (1, -1):
            tracks = []
            d = first_dir
            for i in order:
                j, a, b, _ = runs[i]
                ua, ub = st.u0 + a * st.h, st.u0 + b * st.h
                v = st.v0 + (j + 0.5) * st.width
                if d < 0:
                    ua, ub = ub, ua
                x0, y0 = st.to_plane(ua, v)
                x1, y1 = st.to_plane(ub, v)
                tracks.append((x0, y0, x1, y1))
                d = -d
            length = sum(math.hypot(t[2] - t[0], t[3] - t[1]) for t in tracks)
            length += sum(_leg(p, q, radius) for p, q in zip(tracks[:-1], tracks[1:], strict=True))
            out.append((tracks, length))
    return out


def _route(pieces, radius: float):
    """Chain the cells nearest-first; returns tracks in flight order and the flight (m), turns included.

    pieces: list of the four variants of each cell (see `_cell_variants`).
    """
    if not pieces:
        return [], 0.0
    n = len(pieces)
    # entry points (n, 4, 2) and each variant's own flight (n, 4)
    entry = np.array([[v[0][0][:2] for v in p] for p in pieces])
    inner = np.array([[v[1] for v in p] for p in pieces])
    mass_xy = entry.mean(axis=(0, 1))
    # start at an extreme cell (the route then sweeps across rather than out and back)
    first = int(np.argmax(np.hypot(*(entry[:, 0] - mass_xy).T)))
    k0 = int(np.argmin(inner[first]))
    path = list(pieces[first][k0][0])
    length = float(inner[first][k0])
    todo = np.ones(n, bool)
    todo[first] = False
    while todo.any():
        end = np.array(path[-1][2:])
        cost = np.hypot(*(entry - end).transpose(2, 0, 1)) + inner
        cost[~todo] = np.inf
        c, k = np.unravel_index(int(np.argmin(cost)), cost.shape)
        tracks = pieces[c][k][0]
        length += _leg(path[-1], tracks[0], radius) + float(inner[c][k])
        path.extend(tracks)
        todo[c] = False
    return path, length


def _tracks_to_polyline(tracks, radius: float) -> np.ndarray:
    """Waypoints (K, 2) in the plane: the tracks joined by Dubins legs."""
    pts = []
    for i, t in enumerate(tracks):
        if i > 0:
            leg = dubins_path(_pose_end(tracks[i - 1]), _pose_start(t), radius)
            pts.append(leg[1:-1])
        pts.append(np.array([[t[0], t[1]], [t[2], t[3]]]))
    xy = np.concatenate(pts, axis=0)
    keep = np.ones(len(xy), bool)
    keep[1:] = np.any(np.abs(np.diff(xy, axis=0)) > 1e-9, axis=1)
    return xy[keep]


# --------------------------------------------------------------------------- the plan


@dataclass
class AircraftPlan:
    """One aircraft's sortie on station.

    label_xy: (K, 2) its path in the window-start (Lagrangian) frame (m).
    xy: (K, 2) where it flies (m), each vertex at ``t_s``.
    t_s: (K,) seconds since the window start (constant ground speed along ``xy``).
    speed_ms: its search speed (m/s). duration_s: its time on station (s).
    """

    label_xy: np.ndarray
    xy: np.ndarray
    t_s: np.ndarray
    speed_ms: float
    duration_s: float
    expected_pos: float = float("nan")

    @property
    def length_m(self) -> float:
        d = np.diff(self.xy, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum()) if len(self.xy) > 1 else 0.0


@dataclass
class Plan:
    """A fleet's plan for one window: per aircraft paths, and what the planner expects of it."""

    aircraft: list
    angle: float
    sweep_width_m: float
    turn_radius_m: float
    effort_area_m2: float
    bound: float  # mass in the densest area of the effort (a probability)
    expected_pos: float  # expected probability of success of the plan
    info: dict = field(default_factory=dict)

    @property
    def fraction_of_bound(self) -> float:
        return self.expected_pos / self.bound if self.bound > 0 else float("nan")


def _points(density, x, y, sub: int):
    """Sub-cell points and their masses (piecewise-constant density)."""
    p = np.asarray(density, dtype=np.float64)
    x, y = np.asarray(x, float), np.asarray(y, float)
    dx, dy = abs(x[1] - x[0]), abs(y[1] - y[0])
    jj, ii = np.nonzero(np.isfinite(p) & (p > 0))
    m = p[jj, ii] * dx * dy / sub**2
    off = (np.arange(sub) + 0.5) / sub - 0.5
    ox, oy = np.meshgrid(off * dx, off * dy)
    px = (x[ii][:, None] + ox.ravel()[None]).ravel()
    py = (y[jj][:, None] + oy.ravel()[None]).ravel()
    cell = np.repeat(jj * p.shape[1] + ii, sub * sub)
    return px, py, np.repeat(m, sub * sub), dx * dy, cell


def _cut(poly: np.ndarray, fractions) -> list[np.ndarray]:
    """Cut a polyline into consecutive pieces whose lengths are in the given proportions."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    cuts = s[-1] * np.concatenate([[0.0], np.cumsum(fractions) / np.sum(fractions)])
    cuts[-1] = s[-1]
    pieces = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        inner = (s > a) & (s < b)
        pa, pb = _along(poly, s, a), _along(poly, s, b)
        pieces.append(np.concatenate([pa[None], poly[inner], pb[None]], axis=0))
    return pieces


def _along(poly, s, q):
    i = int(np.clip(np.searchsorted(s, q, side="right") - 1, 0, len(s) - 2))
    L = s[i + 1] - s[i]
    t = 0.0 if L <= 0 else min(max((q - s[i]) / L, 0.0), 1.0)
    return poly[i] + t * (poly[i + 1] - poly[i])


def _densify(poly: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices at most ``step`` apart (the originals kept) and their arc lengths."""
    poly = np.asarray(poly, float)
    a, d = poly[:-1], np.diff(poly, axis=0)
    # n_i points on segment i at t = 1/n_i .. 1, all segments at once (the path's planner asks for ~10^5)
    n = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / step)).astype(np.int64)
    seg = np.repeat(np.arange(n.size), n)
    k = np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n) + 1
    t = (k / n[seg])[:, None]
    pts = np.concatenate([poly[:1], a[seg] + t * d[seg]], axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    return pts, s


def _fragments(density, cell_area: float, area_m2: float, gap_m: float, dx: float) -> np.ndarray:
    """Label the fragments of the densest region: (H, W) int, 0 outside, 1..n the fragments.

    The region is the densest 1.5 Z (room for the planner to choose), grown by ``gap_m`` so that
    pieces closer than a turn are one fragment (one sweep direction, no transit between them).
    """
    from scipy import ndimage

    p = np.asarray(density, dtype=np.float64)
    flat = np.where(np.isfinite(p) & (p > 0), p, 0.0).ravel()
    order = np.argsort(-flat, kind="stable")
    k = min(int(math.ceil(1.5 * area_m2 / cell_area)), int((flat > 0).sum()))
    mask = np.zeros(flat.size, bool)
    mask[order[:k]] = True
    mask = mask.reshape(p.shape)
    grow = max(1, int(math.ceil(gap_m / dx)))
    lab, _ = ndimage.label(ndimage.binary_dilation(mask, iterations=grow))
    lab[~(p > 0)] = 0
    return lab


class _Fragment:
    """One fragment's strips for every track direction tried."""

    def __init__(self, px, py, pm, angles, width, h):
        self.strips = [_strip_mass(px, py, pm, float(a), width, h) for a in angles]
        self.mass = float(pm.sum())

    def choose(self, lam: float, leg_m: float):
        """The direction whose stretches are worth most at lam: (strips, runs, value)."""
        best = None
        for st in self.strips:
            runs = _runs(st, lam, leg_m)
            if runs.size == 0:
                continue
            value = float(runs[:, 3].sum() - lam * ((runs[:, 2] - runs[:, 1]).sum() * st.h + len(runs) * leg_m))
            if best is None or value > best[2]:
                best = (st, runs, value)
        return best


def _plan_fragments(frags, lam, leg_m, radius):
    """Route the stretches worth flying at lam, over all fragments: (tracks, flight m, strip mass, angles)."""
    pieces, mass, angles = [], 0.0, []
    for fr in frags:
        ch = fr.choose(lam, leg_m)
        if ch is None:
            continue
        st, runs, _ = ch
        mass += float(runs[:, 3].sum())
        angles.append((st.angle, float(runs[:, 3].sum())))
        for chain in _cells(runs):
            pieces.append(_cell_variants(st, runs, chain, radius))
    tracks, length = _route(pieces, radius)
    return tracks, length, mass, angles


# --------------------------------------------------------------------------- contour-parallel rings

_FINE = 2  # the rings are traced on a grid this many times finer than the density's


def _fine_density(p, x, y, f: int):
    """The density interpolated (bilinear) onto a grid f times finer, and its cell centres."""
    from scipy import ndimage

    pf = np.clip(ndimage.zoom(np.where(np.isfinite(p) & (p > 0), p, 0.0), f, order=1), 0.0, None)
    dx, dy = (x[1] - x[0]) / f, (y[1] - y[0]) / f
    xf = x[0] - (x[1] - x[0]) / 2 + dx * (np.arange(pf.shape[1]) + 0.5)
    yf = y[0] - (y[1] - y[0]) / 2 + dy * (np.arange(pf.shape[0]) + 0.5)
    return pf, xf, yf


def _rings(pf, xf, yf, area_m2: float, width: float, smooth_m: float) -> list[np.ndarray]:
    """Closed tracks W apart inside the densest region of area ``area_m2``: its inward offsets.

    The level sets d = W/2, 3W/2, ... of the distance d to the region's edge (a Euclidean distance
    transform) are offset curves exactly W apart, so each ring sweeps a band W wide that touches
    the next: contour-parallel coverage (pocket milling's tool paths), tracks along the shape of
    the density rather than across it, and no reversal turns. The region is smoothed at
    ``smooth_m`` first (a Gaussian of the mask, thresholded at one half: corners of radius about
    smooth_m, so rings can be flown at that turn radius).
    """
    import contourpy
    from scipy import ndimage

    dx = abs(float(xf[1] - xf[0]))
    dA = dx * abs(float(yf[1] - yf[0]))
    s = _sorted_desc(pf)
    k = min(int(area_m2 / dA), int((s > 0).sum()) - 1)
    if k < 1:
        return []
    mask = pf >= s[k]
    # work on the region's bounding box (plus the smoothing's reach): the rest is background
    r, c = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    pad = int(3 * smooth_m / dx) + 2
    rs, cs = slice(max(r[0] - pad, 0), r[-1] + pad + 1), slice(max(c[0] - pad, 0), c[-1] + pad + 1)
    mask, xf, yf = mask[rs, cs], xf[cs], yf[rs]
    if smooth_m > 0:
        mask = ndimage.gaussian_filter(mask.astype(np.float64), smooth_m / dx) >= 0.5
    d = ndimage.distance_transform_edt(mask) * dx
    gen = contourpy.contour_generator(xf, yf, d)
    out = []
    lev = 0.5 * width
    while lev <= float(d.max()):
        for line in gen.lines(lev):
            line = np.asarray(line, float)
            if len(line) >= 3 and _length(line) > 2.0 * width:
                out.append(line)
        lev += width
    return out


_SORTED: dict = {}


def _sorted_desc(a: np.ndarray) -> np.ndarray:
    """``a`` sorted in decreasing order, remembered for the array last asked about (bisections ask often)."""
    key = (id(a), a.shape, float(a.sum()))
    if _SORTED.get("key") != key:
        _SORTED.clear()
        _SORTED.update(key=key, value=np.sort(a.ravel())[::-1], ref=a)
    return _SORTED["value"]


def _length(pts) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


def _ring_route(rings, values=None, lam: float = 0.0, width: float = 0.0):
    """Chain rings into one route: items ``("loop", pts)`` and ``("jump", pts)`` (straight transits) in flight order.

    The order is built by cheapest insertion, longest ring first: each ring goes where it adds the
    least transit (a small ring next to its neighbour, not at the end of a nearest-first chain,
    where the leftovers lie far apart). A closed ring is entered at its vertex nearest the aircraft
    and flown round once; a ring cut by the grid's edge is flown end to end.

    ``values`` (mean density along each ring, m-2) and ``lam`` (the density at the region's edge)
    prune the rings that do not pay for their transit: a ring is dropped when reaching it costs more
    than a sweep width and its mass (about value x length x W) is below what its length plus its
    transit would sweep at the region's edge (lam x (length + transit) x W); the flight saved
    grows the region instead (the caller's bisection).
    """
    if not rings:
        return []
    rings = [np.asarray(r, float) for r in rings]
    closed = [bool(np.allclose(r[0], r[-1])) for r in rings]
    trees = [cKDTree(r) for r in rings]
    lens = np.array([_length(r) for r in rings])
    by_len = [int(k) for k in np.argsort(-lens, kind="stable")]
    seq = [by_len[0]]
    p_in = [rings[by_len[0]][0]]  # where each ring of the sequence is entered ...
    p_out = [rings[by_len[0]][0] if closed[by_len[0]] else rings[by_len[0]][-1]]  # ... and left
    for i in by_len[1:]:
        P_out, P_in = np.asarray(p_out), np.asarray(p_in)
        if closed[i]:
            d, q = trees[i].query(P_out)  # entered (and left) nearest where the previous ring is left
            qi = qo = rings[i][q]
        else:  # fixed orientation, the better one of the two
            rr = rings[i] if lens[i] == 0 or _open_cost(rings[i], P_out) <= _open_cost(rings[i][::-1], P_out) \
                else rings[i][::-1]
            rings[i] = rr
            d = np.hypot(*(P_out - rr[0]).T)
            qi, qo = np.repeat(rr[:1], len(seq), 0), np.repeat(rr[-1:], len(seq), 0)
        # after sequence item k (k = -1: before the first)
        nxt = np.hypot(*(qo[:-1] - P_in[1:]).T) - np.hypot(*(P_out[:-1] - P_in[1:]).T)
        cost = np.concatenate([d[:-1] + nxt, [d[-1]]])
        d_first = float(np.hypot(*(rings[i][-1] - P_in[0])))
        if closed[i]:
            d_first, q0 = trees[i].query(P_in[0])
        k = int(np.argmin(cost))
        if d_first < cost[k]:
            if closed[i]:
                qi = qo = np.repeat(rings[i][q0][None], len(seq), 0)
            seq.insert(0, i)
            p_in.insert(0, qi[0])
            p_out.insert(0, qo[0])
        else:
            seq.insert(k + 1, i)
            p_in.insert(k + 1, qi[k])
            p_out.insert(k + 1, qo[k])
    items, entries = _ring_walk(rings, closed, trees, seq)
    for _ in range(2 if values is not None else 0):
        if len(seq) < 3:
            break
        # each ring's transit in this route: the detour it adds over going straight past it
        e = np.asarray([en[0] for en in entries])
        x_ = np.asarray([en[1] for en in entries])
        detour = np.zeros(len(seq))
        detour[1:-1] = (np.hypot(*(e[1:-1] - x_[:-2]).T) + np.hypot(*(e[2:] - x_[1:-1]).T)
                        - np.hypot(*(e[2:] - x_[:-2]).T))
        detour[0] = np.hypot(*(e[1] - x_[0]))
        detour[-1] = np.hypot(*(e[-1] - x_[-2]))
        v = np.asarray([values[i] for i in seq])
        L = lens[seq]
        drop = (detour > width) & (v * L < lam * (L + detour))
        if not drop.any():
            break
        seq = [i for i, dr in zip(seq, drop, strict=True) if not dr]
        items, entries = _ring_walk(rings, closed, trees, seq)
    return items


def _open_cost(r, pts):
    return float(np.min(np.hypot(*(pts - r[0]).T)))


def _ring_walk(rings, closed, trees, seq):
    """Fly the rings in the order ``seq``: items, and each ring's (entry, exit) points."""
    items, entries, cur = [], [], None
    for i in seq:
        r = rings[i]
        if closed[i] and cur is not None:
            _, q = trees[i].query(cur)
            loop = np.concatenate([r[q:], r[1: q + 1]]) if q > 0 else r
        else:
            loop = r
        if cur is not None:
            items.append(("jump", np.array([cur, loop[0]])))
        items.append(("loop", loop))
        entries.append((loop[0], loop[-1]))
        cur = loop[-1]
    return items, entries


def _pack(items, flights):
    """Share a route among aircraft in order, each up to its flight (m); None if it does not fit.

    A fresh aircraft starts on station where it is needed, so a transit is flown only by an
    aircraft that has more flight left than the transit is long; otherwise that aircraft ends
    there and the next one starts at the far side.
    """
    pieces, cur = [], []
    k, cap = 0, float(flights[0])

    def close():
        nonlocal k, cap, cur
        pieces.append(np.concatenate(cur) if cur else np.empty((0, 2)))
        cur = []
        k += 1
        cap = float(flights[k]) if k < len(flights) else 0.0

    for kind, pts in items:
        L = _length(pts)
        if kind == "jump":
            if not cur:
                continue
            if L > cap:
                close()
                if k >= len(flights):
                    return None
            else:
                cur.append(pts)
                cap -= L
            continue
        while L > 0:
            if L <= cap:
                cur.append(pts)
                cap -= L
                break
            sp = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
            cut = _along(pts, sp, cap)
            cur.append(np.concatenate([pts[sp < cap], cut[None]]))
            pts = np.concatenate([cut[None], pts[sp > cap]])
            L = _length(pts)
            close()
            if k >= len(flights):
                return None
    if cur:
        close()
    while len(pieces) < len(flights):
        pieces.append(np.empty((0, 2)))
    return pieces[: len(flights)]


def _fit_rings(pf, xf, yf, flights, width: float, smooth_m: float, lo: float, hi: float):
    """Search the region's area in [lo, hi] (m2) until its rings just fit the flights: (pieces, area) or None.

    The largest area whose route packs into the flights (:func:`_pack`) is bracketed to 1 %, as a bisection
    would, but each trial is aimed (:func:`_next_area`) where the route's length, a nearly straight
    function of the area (rings W apart: length ~ area / W, plus the transits), meets the fleet's flight:
    on area A's five days 136 trials of :func:`_rings` instead of 185 (benchmarks/bench_planner.py).
    """
    total = float(np.sum(flights))
    best, tried = None, []  # tried: (area, the route's length less the flight)
    for _ in range(14):
        mid = _next_area(tried, total, lo, hi)
        rings = _rings(pf, xf, yf, mid, width, smooth_m)
        route = _ring_route(rings, _ring_values(rings, pf, xf, yf), _edge_density(pf, xf, yf, mid), width)
        pieces = _pack(route, flights)
        tried.append((mid, sum(_length(p) for _, p in route) - total))
        if pieces is not None and any(len(p) for p in pieces):
            lo, best = mid, (pieces, mid)
        else:
            hi = mid
        if hi / lo < 1.01:  # 1 % of the effort area: well inside the 2 % the transits vary by
            break
    return best


def _next_area(tried, flight: float, lo: float, hi: float) -> float:
    """The next area to try in the bracket (lo, hi): where the route's length meets ``flight``, by a line
    through the last two trials (one trial: length in proportion to the area), aimed 0.4 % past that
    estimate on the side the bracket still lacks so that the next trial can close it; the bracket's
    middle when there is no estimate or it falls outside the bracket's inner 96 %."""
    if tried:
        a2, n2 = tried[-1]
        if len(tried) >= 2:
            a1, n1 = tried[-2]
            slope = (n2 - n1) / (a2 - a1) if a2 != a1 else 0.0
        else:
            slope = (n2 + flight) / a2
        if slope > 0:
            est = a2 - n2 / slope
            if est > 0:
                trial = est * (1.004 if abs(np.log(est / lo)) < abs(np.log(hi / est)) else 0.996)
                if lo + 0.02 * (hi - lo) < trial < hi - 0.02 * (hi - lo):
                    return float(trial)
    return 0.5 * (lo + hi)


def _edge_density(pf, xf, yf, area_m2: float) -> float:
    """The density at the edge of the densest region of area ``area_m2`` (m-2): what the flight freed buys."""
    s = _sorted_desc(pf)
    dA = abs(float(xf[1] - xf[0]) * float(yf[1] - yf[0]))
    return float(s[max(min(int(area_m2 / dA), int((s > 0).sum()) - 1), 0)])


def _ring_values(rings, pf, xf, yf) -> list[float]:
    """Mean density (m-2) along each ring (bilinear on the fine grid)."""
    from scipy import ndimage

    dx, dy = float(xf[1] - xf[0]), float(yf[1] - yf[0])
    out = []
    for r in rings:
        rc = np.stack([(r[:, 1] - yf[0]) / dy, (r[:, 0] - xf[0]) / dx])
        out.append(float(ndimage.map_coordinates(pf, rc, order=1, mode="nearest").mean()))
    return out


def _plan_rings(density, x, y, flights, width: float, smooth_m: float, select_m: float = 0.0):
    """Rings over the densest region the fleet can fly: (per-aircraft label paths, the mass they sweep or None
    where it was not measured here), or None.

    First one region for the whole fleet. When that region falls into separate groups (lobes
    farther apart than a few sweep widths), the transits between them cost flight, so each group
    is also planned on its own with a whole number of aircraft (in proportion to the flight its
    rings need, largest remainders), every aircraft staying in its group; the better of the two
    plans (by the mass it sweeps) is kept.
    """
    from scipy import ndimage

    x, y = np.asarray(x, float), np.asarray(y, float)
    pf, xf, yf = _fine_density(np.asarray(density, float), x, y, _FINE)
    if select_m > 0:
        # the region is chosen on p smoothed at select_m: a nearly flat p (a fresh splash area) has
        # its densest cells scattered by sampling noise, and rings around scattered cells are all transit
        from scipy.ndimage import gaussian_filter

        pf = gaussian_filter(pf, select_m / abs(float(xf[1] - xf[0])), mode="constant")
    flights = np.asarray(flights, float)
    total = float(flights.sum())
    whole = _fit_rings(pf, xf, yf, flights, width, smooth_m, 0.7 * total * width, 1.1 * total * width)
    if whole is None or len(flights) < 2:
        return None if whole is None else (whole[0], None)
    # the groups of the region the whole fleet sweeps
    dx = abs(float(xf[1] - xf[0]))
    s = _sorted_desc(pf)
    mask = pf >= s[min(int(whole[1] / dx**2), s.size - 1)]
    grown = ndimage.binary_dilation(mask, iterations=max(1, int(4 * width / dx)))
    lab, n_groups = ndimage.label(grown)
    if n_groups < 2:
        return whole[0], None
    need = []
    for g in range(1, n_groups + 1):
        pg = np.where(lab == g, pf, 0.0)
        items = _ring_route(_rings(pg, xf, yf, float((mask & (lab == g)).sum()) * dx**2, width, smooth_m))
        need.append(sum(_length(p) for _, p in items))
    share = np.asarray(need) / np.sum(need) * len(flights)
    k = np.floor(share).astype(int)
    for i in np.argsort(-(share - k))[: len(flights) - int(k.sum())]:
        k[i] += 1
    pieces, a0 = [], 0
    for g in np.flatnonzero(k > 0):
        f = flights[a0: a0 + k[g]]
        pg = np.where(lab == g + 1, pf, 0.0)
        sub = _fit_rings(pg, xf, yf, f, width, smooth_m, 0.3 * f.sum() * width, 1.5 * f.sum() * width)
        pieces.extend(sub[0] if sub is not None else [np.empty((0, 2))] * k[g])
        a0 += k[g]
    m_groups, m_whole = _band_mass(density, x, y, pieces, width), _band_mass(density, x, y, whole[0], width)
    return (pieces, m_groups) if m_groups > m_whole else (whole[0], m_whole)


def _band_mass(density, x, y, pieces, width: float) -> float:
    """Mass within W/2 of any path (label frame): what the paths sweep, overlaps counted once."""
    px, py, pm, _, _ = _points(density, x, y, _SUPERSAMPLE)
    pts = [_densify(np.asarray(p, float), width / 8)[0] for p in pieces if len(p) > 1]
    if not pts:
        return 0.0
    pts = np.concatenate(pts)
    # only points in the paths' box (grown by W/2) can be within W/2 of them: the tree is asked about those
    near = _in_box(px, py, pts, 0.5 * width)
    dist, _ = cKDTree(pts).query(np.stack([px[near], py[near]], axis=1), distance_upper_bound=width)
    return float(pm[near][dist <= 0.5 * width].sum())


def _in_box(px, py, pts, reach: float) -> np.ndarray:
    """Which points (px, py) lie in the bounding box of ``pts`` (K, 2) grown by ``reach`` (m)."""
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    return (px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1])


def plan_search(density, x, y, speeds_ms, durations_s, sweep_width_m: float, turn_radius: float | None = None,
                flow_map: Callable | None = None, angles=None, radius_m: float | None = None,
                t_detect_s: float | None = None, methods=("rings",), samples=None, starts_s=None) -> Plan:
    """Plan one window for a fleet: timed per-aircraft paths over the (posterior) density.

    Parameters
    ----------
    density : array_like (H, W)
        Probability density (m-2) at the window start, posterior of earlier searches.
    x, y : array_like (W,), (H,)
        Cell-centre coordinates (m), uniformly spaced.
    speeds_ms : sequence of float
        Search speed of each aircraft (m/s).
    durations_s : sequence of float
        Time on station of each aircraft (s), from the window start.
    sweep_width_m : float
        Sweep width W (m): the track spacing.
    turn_radius : float, optional
        Minimum turn radius (m); default `turn_radius_m` of the slowest speed at a 30 degree bank.
        0: corners.
    flow_map : callable, optional
        ``flow_map(xy (N, 2), t_s (N,)) -> (N, 2)``: where a particle at xy at the window start is
        t_s seconds later. None: a still ocean (the ground paths are the label paths).
    angles : sequence of float, optional
        Track directions tried (rad); default every 15 degrees. The plan expecting most wins.
    radius_m, t_detect_s : float, optional
        Sensor radius (m) and detection time (s) for the expected POS; without them the POS is
        the mass within W/2 of the paths.
    methods : tuple of {"rings", "strips"}
        Track layouts tried; the one sweeping most mass is kept. "rings": closed tracks W apart
        along the region's shape (`_rings`), the region chosen on p and on p smoothed at W;
        "strips": straight parallel tracks per fragment with Dubins reversals. Strips are also the
        fallback when no ring fits.
    samples : (xy (N, 2), weight (N,)), optional
        Tracers standing for the targets in the expected POS (`expected_pos`, `tracer_samples`).
    starts_s : sequence of float, optional
        When each aircraft comes on station (s after the window start; transits from the bases);
        its path is flown from then for its duration. Default: all at the window start.

    Returns
    -------
    Plan
    """
    speeds = np.atleast_1d(np.asarray(speeds_ms, float))
    durs = np.atleast_1d(np.asarray(durations_s, float))
    if speeds.size == 0 or speeds.shape != durs.shape:
        _fail("speeds_ms", "one speed and one duration per aircraft", f"{speeds.size} and {durs.size}")
    if np.any(~np.isfinite(speeds)) or np.any(speeds <= 0):
        _fail("speeds_ms", "speeds > 0 m/s", speeds.tolist())
    if np.any(~np.isfinite(durs)) or np.any(durs <= 0):
        _fail("durations_s", "times on station > 0 s", durs.tolist())
    width = float(sweep_width_m)
    if not width > 0:
        _fail("sweep_width_m", "a sweep width > 0 m", sweep_width_m)
    radius = turn_radius_m(float(speeds.min())) if turn_radius is None else float(turn_radius)
    px, py, pm, dA, cell = _points(density, x, y, _SUPERSAMPLE)
    if pm.size == 0:
        _fail("density", "at least one cell of positive density", "none")
    flights = speeds * durs
    budget = float(flights.sum()) * _FILL
    area = float(flights.sum()) * width
    bound = effort_bound(density, dA, area)
    h = width / 2.0
    if angles is None:
        angles = np.radians(np.arange(0.0, 180.0, 15.0))
    dx = abs(float(np.asarray(x)[1] - np.asarray(x)[0]))

    def strips():
        # a reversal onto the next strip: what each stretch costs beyond its length
        leg_m = dubins_length((0.0, 0.0, 0.0), (0.0, width, math.pi), radius)
        lab = _fragments(density, dA, area, max(leg_m, 2 * width), dx).ravel()[cell]
        frags = [_Fragment(px[m], py[m], pm[m], angles, width, h)
                 for m in (lab == i for i in np.unique(lab[lab > 0]))]
        qmax = max(float(st.q.max()) / st.h for fr in frags for st in fr.strips)
        qmin = min(float(st.q[st.q > 0].min()) / st.h for fr in frags for st in fr.strips)
        lo, hi = 0.5 * qmin, 1.0001 * qmax  # lo: everything (too long, or all there is), hi: nothing
        best = None
        res = _plan_fragments(frags, lo, leg_m, radius)
        if res[1] <= budget and res[0]:
            best = res
        else:
            for _ in range(50):
                mid = math.sqrt(lo * hi)
                res = _plan_fragments(frags, mid, leg_m, radius)
                if res[1] <= budget:
                    hi = mid
                    if res[0]:
                        best = res
                    if res[1] >= 0.997 * budget:
                        break
                else:
                    lo = mid
                if hi / lo < 1.0 + 1e-7:
                    break
        if best is None:
            return None
        tracks, _, _, frag_angles = best
        return _cut(_tracks_to_polyline(tracks, radius), flights), max(frag_angles, key=lambda t: t[1])[0]

    candidates, main_angle, swept = {}, float("nan"), {}
    if "rings" in methods:
        # the region chosen on p as it is, and on p smoothed at one sweep width (`_plan_rings`): the
        # second wins where p is nearly flat and noisy, the first where p has sharp structure
        for key, select in (("rings", 0.0), ("rings-smoothed", width)):
            ringed = _plan_rings(density, x, y, flights * _FILL, width, max(radius, dx / 2), select_m=select)
            if ringed is not None:
                candidates[key] = ringed[0]
                if ringed[1] is not None:  # measured there already (the same sum)
                    swept[key] = ringed[1]
    if "strips" in methods or not candidates:
        st = strips()
        if st is not None:
            candidates["strips"], main_angle = st
    if not candidates:
        _fail("durations_s", "a flight long enough for one track and its turn", f"{budget:.6g} m of flight")
    swept = {k: swept[k] if k in swept else _band_mass(density, x, y, v, width) for k, v in candidates.items()}
    method = max(swept, key=swept.get)
    planes = []
    starts = np.zeros(speeds.size) if starts_s is None else np.asarray(starts_s, float)
    drifted = drift_paths(candidates[method], speeds, flow_map, starts)
    for piece, v, dur, t0, (xy, t) in zip(candidates[method], speeds, durs, starts, drifted, strict=True):
        if len(t) and t[-1] > dur:
            # the drifted path came out longer than the flight (stretching water): end it on time;
            # drift_path's vertices are the label path's, densified, so the label path is cut alike
            lab = _densify(np.asarray(piece, float), _DENSIFY_M)[0]
            keep = t < dur

            def cut(a, keep=keep, t=t, dur=dur):
                return np.concatenate([a[keep], [[np.interp(dur, t, a[:, 0]), np.interp(dur, t, a[:, 1])]]])

            xy, piece, t = cut(xy), cut(lab), np.concatenate([t[keep], [dur]])
        planes.append(AircraftPlan(label_xy=piece, xy=xy, t_s=t + t0, speed_ms=float(v), duration_s=float(dur)))
    plan = Plan(aircraft=planes, angle=main_angle if method == "strips" else float("nan"), sweep_width_m=width,
                turn_radius_m=radius, effort_area_m2=area, bound=bound, expected_pos=swept[method],
                info={"method": method, "swept": swept, "flight_m": float(flights.sum()),
                      "planned_m": float(sum(a.length_m for a in planes))})
    if radius_m is not None and t_detect_s is not None:
        total, per = expected_pos(density, x, y, planes, radius_m, t_detect_s, samples)
        plan.expected_pos = total
        for a, e in zip(planes, per, strict=True):
            a.expected_pos = e
    return plan


# --------------------------------------------------------------------------- drifting frame


def drift_path(label_xy: np.ndarray, speed_ms: float, flow_map: Callable | None, iterations: int = 3):
    """Fly a label-frame path in the drifting frame: ground vertices and their times.

    The aircraft flies at constant ground speed v along the ground path X_k = X(t_k; xi_k), xi_k
    the label vertices; t_k = s_k / v with s_k the ground arc length. The times depend on the
    ground path and the ground path on the times, so the fixed point is iterated (the ground
    path differs from the label path by the drift, a fraction of a percent of the flight, so
    three rounds settle it to well under a metre).

    Returns
    -------
    xy : (K, 2) ground vertices (m); t_s : (K,) seconds since the window start.
    """
    return drift_paths([label_xy], [speed_ms], flow_map, iterations=iterations)[0]


def drift_paths(label_paths, speeds_ms, flow_map: Callable | None, starts_s=None, iterations: int = 3) -> list:
    """`drift_path` for a fleet at once: one flow-map call per round for every aircraft's vertices.

    Aircraft ``k`` comes on station ``starts_s[k]`` seconds after the window start (its path's times
    count from then; the flow map is asked at those times plus the start). A point's drift does not
    depend on the others drifted with it, so the result is `drift_path`'s for each aircraft, bit
    for bit; the flow map's fixed costs (a launch per chunk) are paid once instead of per aircraft.

    Returns
    -------
    list of (xy (K, 2), t_s (K,)): ground vertices (m) and seconds since the aircraft came on station.
    """
    speeds = np.asarray(speeds_ms, float)
    starts = np.zeros(speeds.size) if starts_s is None else np.asarray(starts_s, float)
    dens = [_densify(np.asarray(p, float), _DENSIFY_M) if len(p) else (np.empty((0, 2)), np.empty(0))
            for p in label_paths]
    pts = [d[0] for d in dens]
    ts = [d[1] / v for d, v in zip(dens, speeds, strict=True)]
    if flow_map is None or not any(len(p) for p in pts):
        return list(zip(pts, ts, strict=True))
    cuts = np.cumsum([len(p) for p in pts])[:-1]
    xys = pts
    for _ in range(iterations):
        moved = np.asarray(flow_map(np.concatenate(pts), np.concatenate(
            [t + t0 for t, t0 in zip(ts, starts, strict=True)])), float)
        xys = np.split(moved, cuts)
        ts = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]) / v
              for xy, v in zip(xys, speeds, strict=True)]
    return list(zip(xys, ts, strict=True))


def flow_map_from_drifter(drifter, t0_s: float, horizon_s: float, chunk_s: float = 600.0) -> Callable:
    """A flow map ``(xy, t) -> positions`` for `plan_search`, by drifting the points in chunks.

    Points are advanced together from t0_s in steps of ``chunk_s``; each point's position at its
    own time is interpolated linearly between the two chunk ends around it (the flow is smooth on
    10-minute scales: the error is far below the sweep width).

    Parameters
    ----------
    drifter : tisearch.search.drift.Drifter
    t0_s : float
        The window start in the flow's time base (s).
    horizon_s : float
        Longest time after t0_s asked for (s).
    """
    from tisearch.search.drift import Particles

    def fmap(xy, t):
        xy = np.asarray(xy, float)
        t = np.clip(np.asarray(t, float), 0.0, horizon_s)
        n = max(1, int(math.ceil(float(t.max(initial=0.0)) / chunk_s)))
        out = xy.copy()
        live = np.arange(xy.shape[0])  # the points whose time is still ahead
        p = Particles(xy[:, 0], xy[:, 1])
        prev = xy.copy()
        for i in range(n):
            a, b = i * chunk_s, min((i + 1) * chunk_s, horizon_s)
            if b <= a:
                break
            drifter.advance(p, t0_s + a, t0_s + b)
            cur = np.stack([p.x, p.y], axis=1).astype(float)
            tl = t[live]
            m = (tl >= a) & (tl <= b)
            w = ((tl[m] - a) / (b - a))[:, None]
            out[live[m]] = prev[m] + w * (cur[m] - prev[m])
            # a point drifts on only while its time is ahead (each point drifts alone: the rest are unchanged)
            ahead = tl > b
            if not ahead.all():
                live, prev = live[ahead], cur[ahead]
                if live.size == 0:
                    break
                p = Particles(p.x[ahead], p.y[ahead], state=p.state[ahead], steps=p.steps)
            else:
                prev = cur
        return out

    return fmap


# --------------------------------------------------------------------------- expected POS


def expected_pos(density, x, y, planes, radius_m: float, t_detect_s: float, samples=None):
    """Expected probability of success of label-frame paths (the detection model).

    A target at label point z is inside the sensor radius r of an aircraft flying a label path
    at speed v for (length of path within r) / v seconds; its detection probability is
    1 - exp(-t / T) with t summed over all passes and aircraft (kernels/search.py `detect`). The
    paths are sampled every 50 m, each sample standing for 50 m / v seconds.

    The targets are either the density's mass (piecewise constant on its cells) or, better,
    ``samples``: the tracers at the window start, ``(xy (N, 2), weight (N,))``, each weight the
    probability the tracer stands for (1 / tracers, times its posterior factor; 0 if beached).
    The tracers are drawn as the targets are, so they carry no smoothing of p: the estimate then
    differs from the simulated success only by the targets' sampling noise.

    Returns
    -------
    total : float
        Expected POS of the fleet (a probability).
    per_aircraft : list of float
        Each aircraft's share: the mass it would find alone (sums to more than the total where
        paths overlap).
    """
    if samples is not None:
        pxy, pm = np.asarray(samples[0], float), np.asarray(samples[1], float)
    else:
        px, py, pm, _, _ = _points(density, x, y, _SUPERSAMPLE)
        pxy = np.stack([px, py], axis=1)
    step = 50.0
    expo = np.zeros(pm.size)
    per = []
    for a in planes:
        if len(a.label_xy) < 2:
            per.append(0.0)
            continue
        pts, _ = _densify(np.asarray(a.label_xy, float), step)
        # each target's samples within r, counted in C: the tree of the path's samples asked at the
        # targets in the path's box grown by r (the others have none)
        near = np.flatnonzero(_in_box(pxy[:, 0], pxy[:, 1], pts, radius_m))
        e = np.zeros(pm.size)
        e[near] = cKDTree(pts).query_ball_point(pxy[near], radius_m, return_length=True) * (
            step / (a.speed_ms * t_detect_s))
        per.append(float(np.sum(pm * (1.0 - np.exp(-e)))))
        expo += e
    return float(np.sum(pm * (1.0 - np.exp(-expo)))), per


def tracer_samples(tracers, weight_grid=None, grid=None):
    """Tracers as targets for `expected_pos`: adrift ones, weight 1/N (times the cell's factor)."""
    from tisearch.search.drift import ADRIFT

    xy = np.stack([tracers.x, tracers.y], axis=1).astype(float)
    w = (tracers.state == ADRIFT).astype(float) / max(tracers.n, 1)
    if weight_grid is not None:
        i = np.clip(((xy[:, 0] - grid.x0) / grid.dx).astype(int), 0, grid.nx - 1)
        j = np.clip(((xy[:, 1] - grid.y0) / grid.dx).astype(int), 0, grid.ny - 1)
        w = w * np.asarray(weight_grid)[j, i]
    keep = w > 0
    return xy[keep], w[keep]


# --------------------------------------------------------------------------- negative information


def searched_survival(x, y, tracks, t0_s: float, radius_m: float, t_detect_s: float, drifter=None,
                      step_s: float = 0.5, chunk_s: float = 300.0, sub: int = 3) -> np.ndarray:
    """Survival factor exp(-c) on the grid at t0_s of what flown tracks would have found.

    The detection model (kernels/search.py `detect`): a target within ``radius_m`` of an aircraft
    accrues exposure at 1 / ``t_detect_s`` per second and is found with probability 1 - exp(-c).
    Each track is resampled every ``step_s`` seconds; each sample, where the aircraft was at its
    time, is carried by the currents to t0_s (the target it could have seen drifts there), and a
    point's exposure is the number of samples within the radius times step_s / T. The factor is
    averaged over sub x sub points per cell (the band of a track is narrower than a cell).

    Parameters
    ----------
    x, y : array (W,), (H,)
        Cell centres (m).
    tracks : sequence of (xy (K, 2) m, t_s (K,) s in the flow's time base)
        Flown tracks, times ascending and at most t0_s.
    t0_s : float
        The time the posterior is wanted at.
    drifter : tisearch.search.drift.Drifter, optional
        Carries the samples; None: a still ocean.
    step_s, chunk_s : float
        Sampling step of the tracks (s); samples are carried in chunks of chunk_s (s), each starting
        from the end of the chunk it was flown in (an error of at most chunk_s x the current speed).

    Returns
    -------
    numpy.ndarray (H, W)
        exp(-c), averaged over each cell: multiply p by it for the posterior.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    pts, ts = [], []
    for xy, t in tracks:
        xy, t = np.asarray(xy, float), np.asarray(t, float)
        if len(t) < 2:
            continue
        tq = np.arange(t[0], t[-1], step_s)
        pts.append(np.stack([np.interp(tq, t, xy[:, 0]), np.interp(tq, t, xy[:, 1])], axis=1))
        ts.append(tq)
    out = np.ones((y.size, x.size))
    if not pts:
        return out
    pts, ts = np.concatenate(pts), np.concatenate(ts)
    if drifter is not None:
        from tisearch.search.drift import Particles

        order = np.argsort(ts, kind="stable")
        pts, ts = pts[order], ts[order]
        moved = np.empty((0, 2))
        t = float(ts[0])
        i = 0
        while t < t0_s - 1e-9:
            b = min(t + chunk_s, t0_s)
            if len(moved):
                p = Particles(moved[:, 0], moved[:, 1])
                drifter.advance(p, t, b)
                moved = np.stack([p.x, p.y], axis=1).astype(float)
            j = int(np.searchsorted(ts, b, side="right"))
            moved = np.concatenate([moved, pts[i:j]])
            i, t = j, b
        pts = np.concatenate([moved, pts[i:]])
    dx, dy = abs(x[1] - x[0]), abs(y[1] - y[0])
    lo, hi = pts.min(axis=0) - radius_m - max(dx, dy), pts.max(axis=0) + radius_m + max(dx, dy)
    ci = np.flatnonzero((x >= lo[0]) & (x <= hi[0]))
    cj = np.flatnonzero((y >= lo[1]) & (y <= hi[1]))
    if ci.size == 0 or cj.size == 0:
        return out
    off = (np.arange(sub) + 0.5) / sub - 0.5
    X, Y = np.meshgrid(x[ci], y[cj])
    q = np.stack([(X[..., None, None] + off[None, :] * dx + 0 * off[:, None]).ravel(),
                  (Y[..., None, None] + off[:, None] * dy + 0 * off[None, :]).ravel()], axis=1)
    n = cKDTree(pts).query_ball_point(q, radius_m, return_length=True)
    surv = np.exp(-n * step_s / t_detect_s).reshape(cj.size, ci.size, sub * sub).mean(axis=2)
    out[np.ix_(cj, ci)] = surv
    return out
