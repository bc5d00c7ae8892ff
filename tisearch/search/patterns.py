"""IAMSAR standard search patterns and the IAMSAR hand method, as pure geometry on the search plane.

The patterns of IAMSAR Vol. II (parallel track PS, creeping line CS, expanding square SS, sector VS,
track line TS), each from a commence search point (CSP) with a track spacing S and an orientation.
Orientations are bearings: degrees clockwise from the plane's +y axis (north), the first leg's (SS, VS)
or the major axis' (PS legs along it, CS legs across it advancing along it, TS the track's). Every
pattern turns right. Coordinates are search-plane metres; a pattern is one (K, 2) polyline per aircraft,
laid in the label (window-start) frame; :mod:`tisearch.search.strategies.patterns` flies it in the
drifting frame.

The hand method (:func:`hand_method`): datum (:func:`incident_datum`: the LKP drifted by the total drift; a case
without one :func:`mode_datum` or :func:`centroid_datum`), total probable error E, relative effort Z_r = Z / E^2,
the optimal search factor f_s maximising POS = POC(f_s E) POD(C) with C = Z / (2 f_s E)^2, search radius
R = f_s E, the square of side 2R split among the units by effort, track spacing S = W / C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.optimize import minimize_scalar
from scipy.special import erf

from tisearch.errors import InputError

SECTOR_ROTATION_DEG = 30.0  # IAMSAR: a sector pattern repeated is turned 30 degrees to the right
CONDITIONS = ("ideal", "normal")


def bearing_vector(bearing_deg: float) -> np.ndarray:
    """Unit vector (east, north) of a bearing (degrees clockwise from north)."""
    b = math.radians(bearing_deg)
    return np.array([math.sin(b), math.cos(b)])


def polyline_length(xy) -> float:
    """Length (m) of a polyline (K, 2)."""
    xy = np.asarray(xy, float)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def cut_at_length(xy, length_m: float) -> np.ndarray:
    """The first ``length_m`` metres of a polyline (all of it when shorter), its end interpolated."""
    xy = np.asarray(xy, float)
    if len(xy) < 2:
        return xy.copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    if length_m >= s[-1]:
        return xy.copy()
    k = int(np.searchsorted(s, length_m, side="right"))  # s[k-1] <= length < s[k]
    f = (length_m - s[k - 1]) / (s[k] - s[k - 1])
    return np.vstack([xy[:k], xy[k - 1] + f * (xy[k] - xy[k - 1])])


def _check(field: str, value: float, source: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise InputError(source, field, "a finite value > 0 (m)", value)
    return v


def expanding_square(csp, spacing_m: float, bearing_deg: float, length_m: float | None = None,
                     legs: int | None = None) -> np.ndarray:
    """Expanding square (SS) from the datum: legs S, S, 2S, 2S, 3S, 3S, ..., a right turn of 90 deg after each.

    Parameters
    ----------
    csp : (2,) array
        The commence search point, the datum (m).
    spacing_m : float
        Track spacing S (m), > 0.
    bearing_deg : float
        Bearing of the first leg (deg).
    length_m : float, optional
        Build legs until the path is this long (m), and cut it there.
    legs : int, optional
        Build exactly this many legs (ignored when ``length_m`` is given and shorter).

    Returns
    -------
    (K, 2) array of vertices (m).
    """
    s = _check("spacing_m", spacing_m, "expanding_square")
    if legs is None and length_m is None:
        raise ValueError("expanding_square needs length_m or legs")
    pts, total, k = [np.asarray(csp, float)], 0.0, 0
    while (legs is None or k < legs) and (length_m is None or total < length_m):
        leg = s * (k // 2 + 1)
        pts.append(pts[-1] + leg * bearing_vector(bearing_deg + 90.0 * k))
        total, k = total + leg, k + 1
    out = np.array(pts)
    return cut_at_length(out, length_m) if length_m is not None else out


def sector(datum, radius_m: float, bearing_deg: float, length_m: float | None = None,
           patterns: int | None = None) -> np.ndarray:
    """Sector search (VS): legs of R through the datum, 120 deg right turns, three triangles per pattern.

    One pattern: from the datum out R on the bearing, turn 120 deg right, a cross leg R, turn, back through
    the datum and R beyond, and so on: six spokes 60 deg apart, 9 R flown, ending at the datum. Each next
    pattern is turned ``SECTOR_ROTATION_DEG`` to the right. The datum is a vertex wherever a leg passes it.

    Parameters
    ----------
    datum : (2,) array (m)
    radius_m : float
        Search radius R (m), > 0: the length of every leg.
    bearing_deg : float
        Bearing of the first leg (deg).
    length_m : float, optional
        Build patterns until the path is this long, and cut it there (m).
    patterns : int, optional
        Whole patterns to build (when ``length_m`` is not given).
    """
    r = _check("radius_m", radius_m, "sector")
    d = np.asarray(datum, float)
    if patterns is None and length_m is None:
        raise ValueError("sector needs length_m or patterns")
    spokes = (0.0, 60.0, None, 240.0, 300.0, None, 120.0, 180.0, None)  # None: through the datum
    pts, j = [d], 0
    while (patterns is None or j < patterns) and (length_m is None or 9.0 * r * j < length_m):
        rot = bearing_deg + SECTOR_ROTATION_DEG * j
        pts += [d if a is None else d + r * bearing_vector(rot + a) for a in spokes]
        j += 1
    out = np.array(pts)
    return cut_at_length(out, length_m) if length_m is not None else out


def snake(csp, leg_bearing_deg: float, advance_bearing_deg: float, leg_m: float, spacing_m: float,
          legs: int) -> np.ndarray:
    """Parallel legs of ``leg_m`` metres, ``spacing_m`` apart, flown alternately, advancing on a bearing.

    The first leg starts at ``csp`` on ``leg_bearing_deg``; the k-th leg lies ``k * spacing_m`` from the
    first towards ``advance_bearing_deg``. PS, CS and TS are this with their own bearings and CSP.
    """
    leg_m = _check("leg_m", leg_m, "snake")
    s = _check("spacing_m", spacing_m, "snake")
    u, w = bearing_vector(leg_bearing_deg), bearing_vector(advance_bearing_deg)
    c = np.asarray(csp, float)
    pts = []
    for k in range(int(legs)):
        a = c + k * s * w
        ends = (a, a + leg_m * u) if k % 2 == 0 else (a + leg_m * u, a)
        pts += list(ends)
    return np.array(pts)


def legs_for_length(length_m: float, leg_m: float, spacing_m: float) -> int:
    """Legs of a snake whose flight (legs plus cross legs) reaches ``length_m``: ceil((L + S) / (l + S))."""
    return max(1, int(math.ceil((length_m + spacing_m) / (leg_m + spacing_m) - 1e-12)))


# --- the density as a coordinator reads it: datum, axes, probable error -----------------------------------


@dataclass(frozen=True)
class DensityShape:
    """Datum (the density's centroid, m), its major axis' bearing (deg), the standard deviations along and
    across it (m), and the total probable error E (m): the radius about the datum holding half the mass."""

    datum: tuple[float, float]
    major_bearing_deg: float
    sigma_major_m: float
    sigma_minor_m: float
    probable_error_m: float


def density_shape(p, x, y) -> DensityShape:
    """The :class:`DensityShape` of a density ``p`` (ny, nx) on cell centres ``x`` (nx,), ``y`` (ny,) (m).

    Raises ValueError for a density with no mass.
    """
    p = np.asarray(p, float)
    m = p.sum()
    if not (m > 0 and math.isfinite(m)):
        raise ValueError("density_shape: a density with positive, finite mass")
    X, Y = np.meshgrid(np.asarray(x, float), np.asarray(y, float))
    w = p / m
    cx, cy = float((w * X).sum()), float((w * Y).sum())
    dx, dy = X - cx, Y - cy
    cov = np.array([[(w * dx * dx).sum(), (w * dx * dy).sum()], [(w * dx * dy).sum(), (w * dy * dy).sum()]])
    vals, vecs = np.linalg.eigh(cov)
    major = vecs[:, 1]
    bearing = math.degrees(math.atan2(major[0], major[1])) % 180.0
    r = np.hypot(dx, dy).ravel()
    order = np.argsort(r, kind="stable")
    cum = np.cumsum(w.ravel()[order])
    e = float(r[order][min(int(np.searchsorted(cum, 0.5)), r.size - 1)])
    return DensityShape((cx, cy), bearing, float(math.sqrt(max(vals[1], 0.0))), float(math.sqrt(max(vals[0], 0.0))),
                        e)


# --- sub-areas: the density split among the aircraft, as a coordinator splits it ------------------------------

CONTAINMENT_MAX = 0.99  # the searched region holds at most this much of the density (more: the tails' noise)
MODE_SMOOTH_CELLS = 1.0  # the mode is the peak of the density smoothed over this many cells (a Gaussian's sigma)
LINE_BIN_CELLS = 3.0  # the principal line: the mass-weighted middle of bins this many cells long
SPACING_MIN = 0.25  # a sub-area smaller than its flight sweeps: the spacing narrows to at most W / 4 (coverage 4)


@dataclass(frozen=True)
class SubArea:
    """One aircraft's sub-area: a box in a strip of the searched region, in the label frame (m).

    The sub-areas cut the region by straight lines (:func:`sub_areas`); ``cuts`` are the half-planes
    (normal (2,), offset) whose intersection is this sub-area's convex cell of the plane, ``n . x <= d``.
    ``axis_deg`` is the long axis of the oriented minimum-area box of its cells; ``lo_m`` .. ``hi_m`` and
    ``across_lo_m`` .. ``across_hi_m`` that box (coordinates along the unit vectors of ``axis_deg`` and
    ``axis_deg + 90``). ``mode``: the
    densest point; ``centroid``: the centre of its mass; ``radius_m``: the radius about the mode holding
    ``containment`` of its mass; ``line``: the principal line (K, 2), the mass-weighted middle of the
    cells across the axis along it; ``mass``: its share of the density; ``area_m2``: its cells' area.
    """

    axis_deg: float
    lo_m: float
    hi_m: float
    across_lo_m: float
    across_hi_m: float
    mode: tuple[float, float]
    centroid: tuple[float, float]
    radius_m: float
    line: np.ndarray
    mass: float
    area_m2: float
    cuts: tuple = ()

    @property
    def box_m2(self) -> float:
        return (self.hi_m - self.lo_m) * (self.across_hi_m - self.across_lo_m)

    def to_xy(self, a, c) -> np.ndarray:
        """Plane points (m) of coordinates ``a`` along the axis and ``c`` across it."""
        u, w = bearing_vector(self.axis_deg), bearing_vector(self.axis_deg + 90.0)
        return np.outer(np.atleast_1d(a), u) + np.outer(np.atleast_1d(c), w)

    def to_ac(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates along and across the axis (m) of plane points ``xy`` (..., 2)."""
        xy = np.asarray(xy, float)
        return xy @ bearing_vector(self.axis_deg), xy @ bearing_vector(self.axis_deg + 90.0)

    def turned(self, bearing_deg: float) -> SubArea:
        """The same sub-area with its box the bounding box, on ``bearing_deg``, of this one's box."""
        corners = self.to_xy([self.lo_m, self.hi_m, self.hi_m, self.lo_m],
                             [self.across_lo_m, self.across_lo_m, self.across_hi_m, self.across_hi_m])
        a, c = corners @ bearing_vector(bearing_deg), corners @ bearing_vector(bearing_deg + 90.0)
        return replace(self, axis_deg=float(bearing_deg), lo_m=float(a.min()), hi_m=float(a.max()),
                       across_lo_m=float(c.min()), across_hi_m=float(c.max()))

    def inside(self, xy, margin_m: float = 0.0) -> np.ndarray:
        """Whether plane points ``xy`` lie in the sub-area's cell of the plane, ``margin_m`` (m) from its cuts."""
        xy = np.atleast_2d(np.asarray(xy, float))
        ok = np.ones(len(xy), bool)
        for n, d in self.cuts:
            ok &= xy @ np.asarray(n) <= d - margin_m + 1e-6
        return ok


def region_mask(p, cell_m2: float, area_m2: float | None = None, containment: float = CONTAINMENT_MAX):
    """The densest cells of ``p``: those holding ``containment`` of the mass, and no more than ``area_m2``
    (m^2) of them when given (at least one cell). Returns a bool mask like ``p``."""
    p = np.asarray(p, float)
    flat = p.ravel()
    order = np.argsort(-flat, kind="stable")
    cum = np.cumsum(flat[order]) / flat.sum()
    k = int(np.searchsorted(cum, containment - 1e-12)) + 1
    if area_m2 is not None:
        k = min(k, max(1, int(area_m2 // cell_m2)))
    k = min(k, int(np.count_nonzero(flat > 0)) or 1)
    mask = np.zeros(flat.size, bool)
    mask[order[:k]] = True
    if area_m2 is None or np.count_nonzero(flat >= flat[order[k - 1]]) * cell_m2 <= area_m2:
        mask |= flat >= flat[order[k - 1]]  # cells as dense as the last one in: a uniform density whole
    return mask.reshape(p.shape)


def _box_bearing(pts: np.ndarray, fallback_deg: float) -> float:
    """Bearing (deg, [0, 180)) of the long side of the oriented minimum-area box of points (K, 2)."""
    import shapely

    if len(pts) >= 3:
        box = shapely.MultiPoint(pts).convex_hull
        if box.geom_type == "Polygon":
            ring = np.asarray(shapely.minimum_rotated_rectangle(box).exterior.coords)[:3]
            e = np.diff(ring, axis=0)
            k = int(np.argmax(np.hypot(*e.T)))
            if np.hypot(*e[k]) > 0:
                return math.degrees(math.atan2(e[k, 0], e[k, 1])) % 180.0
    return fallback_deg % 180.0


def _radius_holding(d: np.ndarray, w: np.ndarray, frac: float) -> float:
    order = np.argsort(d, kind="stable")
    cum = np.cumsum(w[order]) / max(w.sum(), 1e-300)
    return float(d[order][min(int(np.searchsorted(cum, frac - 1e-12)), d.size - 1)])


def sub_areas(p, x, y, efforts, area_m2: float | None = None, containment: float = CONTAINMENT_MAX) -> list[SubArea]:
    """Split the densest region of a density into one sub-area per aircraft, each sized to its effort.

    The region (:func:`region_mask`: ``containment`` of the mass, at most ``area_m2``) is cut in two across the
    long axis of its oriented minimum-area box, the cells' areas in proportion to the two halves of the fleet's
    ``efforts`` (aircraft in order), and each part again, until one part per aircraft: a long arc becomes a
    chain of boxes along it, each aircraft's own. The cuts are straight, so each sub-area's cell of the plane is
    convex, and the cells of two aircraft do not overlap.

    Parameters
    ----------
    p : (ny, nx) array
        The density (any positive scale).
    x, y : (nx,), (ny,) arrays
        Cell centres (m), evenly spaced.
    efforts : (n,) sequence
        Each aircraft's effort (any unit, > 0 for at least one).
    area_m2 : float, optional
        The most area the region may have (m^2): the fleet's effort, sweep width times flight.
    containment : float
        The most mass the region holds.

    Raises ValueError for a density with no mass.
    """
    p = np.asarray(p, float)
    x, y = np.asarray(x, float), np.asarray(y, float)
    m = p.sum()
    if not (m > 0 and math.isfinite(m)):
        raise ValueError("sub_areas: a density with positive, finite mass")
    dx = float(x[1] - x[0]) if x.size > 1 else 1.0
    dy = float(y[1] - y[0]) if y.size > 1 else dx
    mask = region_mask(p, abs(dx * dy), area_m2, containment)
    X, Y = np.meshgrid(x, y)
    pts = np.column_stack([X[mask], Y[mask]])
    w = p[mask] / m
    smooth = gaussian_filter(p, MODE_SMOOTH_CELLS, mode="constant")[mask]
    e = np.maximum(np.asarray(efforts, float), 0.0)
    if not e.sum() > 0:
        e = np.ones_like(e)
    fallback = density_shape(p, x, y).major_bearing_deg
    out: list = [None] * e.size

    def half(bearing):
        u = bearing_vector(bearing)
        return 0.5 * (abs(dx * u[0]) + abs(dy * u[1]))  # a cell's half-extent along a bearing

    def split(idx, first, last, cuts):
        bearing = _box_bearing(pts[idx], fallback)
        if last - first == 1:
            out[first] = _sub_area(bearing, idx, cuts, half)
            return
        k = (first + last) // 2
        f = e[first:k].sum() / max(e[first:last].sum(), 1e-300)
        u = bearing_vector(bearing)
        a = pts[idx] @ u
        order = idx[np.argsort(a, kind="stable")]
        j = int(np.clip(round(f * idx.size), 1, idx.size - 1)) if idx.size > 1 else idx.size
        if idx.size > 1:
            cut = 0.5 * (pts[order[j - 1]] @ u + pts[order[j]] @ u)
            left, right = order[:j], order[j:]
        else:  # one cell for several aircraft: the others get the same cell, on its far side
            cut, left, right = float(pts[idx[0]] @ u + half(bearing)), idx, idx
        split(left, first, k, cuts + ((tuple(u), float(cut)),))
        split(right, k, last, cuts + ((tuple(-u), float(-cut)),))

    def _sub_area(bearing, idx, cuts, half_of):
        u, v = bearing_vector(bearing), bearing_vector(bearing + 90.0)
        ps_, ws = pts[idx], w[idx]
        as_, cs_ = ps_ @ u, ps_ @ v
        ha, hc = half_of(bearing), half_of(bearing + 90.0)
        lo, hi = float(as_.min() - ha), float(as_.max() + ha)
        mode = ps_[int(np.argmax(smooth[idx]))]
        cen = (ws[:, None] * ps_).sum(axis=0) / max(ws.sum(), 1e-300)
        radius = _radius_holding(np.hypot(*(ps_ - mode).T), ws, containment)
        nb = max(1, int(math.ceil((hi - lo) / (LINE_BIN_CELLS * 2.0 * ha))))
        edges = np.linspace(lo, hi, nb + 1)
        k = np.clip(np.searchsorted(edges, as_, side="right") - 1, 0, nb - 1)
        mass_b = np.bincount(k, ws, nb)
        mid_c = np.bincount(k, ws * cs_, nb) / np.where(mass_b > 0, mass_b, 1.0)
        centres = 0.5 * (edges[:-1] + edges[1:])
        has = mass_b > 0
        line_c = np.interp(centres, centres[has], mid_c[has]) if has.any() else np.full(nb, cs_.mean())
        line_a = np.concatenate([[lo], centres, [hi]])
        line_c = np.concatenate([[line_c[0]], line_c, [line_c[-1]]])
        return SubArea(float(bearing), lo, hi, float(cs_.min() - hc), float(cs_.max() + hc),
                       (float(mode[0]), float(mode[1])), (float(cen[0]), float(cen[1])), radius,
                       np.outer(line_a, u) + np.outer(line_c, v), float(ws.sum()), float(idx.size * abs(dx * dy)),
                       tuple(cuts))

    split(np.arange(len(pts)), 0, e.size, ())
    return out


def clip_to(xy, sub: SubArea, margin_m: float = 0.0) -> np.ndarray:
    """The parts of a polyline inside ``sub``'s cell of the plane, ``margin_m`` (m) from its cuts, joined in order.

    The cell is convex, so the straight joins between the parts stay inside it.
    """
    xy = np.asarray(xy, float)
    if not sub.cuts or len(xy) < 2:
        return xy[sub.inside(xy, margin_m)] if len(xy) else xy.copy()
    out = []
    for a, b in zip(xy[:-1], xy[1:], strict=True):
        t0, t1 = 0.0, 1.0
        for n, d in sub.cuts:
            n = np.asarray(n)
            fa, fb = a @ n - (d - margin_m), b @ n - (d - margin_m)  # <= 0 inside
            if fa > 0 and fb > 0:
                t0, t1 = 1.0, 0.0
                break
            if fa > 0:
                t0 = max(t0, fa / (fa - fb))
            elif fb > 0:
                t1 = min(t1, fa / (fa - fb))
        if t1 > t0:
            for t in (t0, t1):
                q = a + t * (b - a)
                if not out or np.hypot(*(q - out[-1])) > 1e-9:
                    out.append(q)
    return np.array(out) if out else np.empty((0, 2))


def sub_spacing(sub: SubArea, flight_m: float, sweep_width_m: float, area_m2: float | None = None) -> float:
    """Track spacing (m) that sweeps ``area_m2`` (default the sub-area's box) with the flight: area / flight,
    at most the sweep width W (coverage 1) and at least ``SPACING_MIN`` W."""
    w = _check("sweep_width_m", sweep_width_m, "sub_spacing")
    area = sub.box_m2 if area_m2 is None else area_m2
    return float(np.clip(area / max(flight_m, 1e-9), SPACING_MIN * w, w))


def _band(centre: float, width: float, lo: float, hi: float) -> float:
    """The start of a band of ``width`` centred on ``centre`` as far as it stays in [lo, hi]."""
    if width >= hi - lo:
        return 0.5 * (lo + hi - width)
    return float(np.clip(centre - 0.5 * width, lo, hi - width))


def box_sweep(sub: SubArea, flight_m: float, spacing_m: float, across_legs: bool = False,
              leg_m: float | None = None, on_axis: bool = False) -> np.ndarray:
    """Parallel track (PS; ``across_legs``: creeping line, CS) over a sub-area's box.

    PS legs run along the box's longer side, CS legs across it; the legs advance S apart, the first S/2
    inside the band, as many as the flight flies and the box needs (their swaths cover it, the band past it by
    less than S), the band of legs centred on the sub-area's centroid as far as the box allows; legs shorten to
    the flight when it is shorter than one. ``leg_m``: the legs' length; ``on_axis``: the box's axis taken as
    its long side (a given orientation).
    """
    s = _check("spacing_m", spacing_m, "box_sweep")
    L = _check("flight_m", flight_m, "box_sweep")
    ca, cc = sub.to_ac(np.asarray(sub.centroid))
    box = [(sub.lo_m, sub.hi_m), (sub.across_lo_m, sub.across_hi_m)]
    along_longer = on_axis or (box[0][1] - box[0][0]) >= (box[1][1] - box[1][0])
    leg_dim = 0 if along_longer != across_legs else 1  # 0: legs along the axis
    adv_dim = 1 - leg_dim
    centre = (float(ca), float(cc))
    (l0, l1), (a0, a1) = box[leg_dim], box[adv_dim]
    leg = min(leg_m or max(l1 - l0, s), L)
    fit = max(1, int(math.ceil((a1 - a0) / s - 1e-9)))  # legs S apart whose swaths cover the box
    legs = min(fit, legs_for_length(L, leg, s))
    start_l = _band(centre[leg_dim], leg, l0, l1)
    start_a = _band(centre[adv_dim], legs * s, a0, a1) + 0.5 * s
    pts = []
    for k in range(legs):
        ends = (start_l, start_l + leg) if k % 2 == 0 else (start_l + leg, start_l)
        for e in ends:
            q = [0.0, 0.0]
            q[leg_dim], q[adv_dim] = e, start_a + k * s
            pts.append(q)
    ac = np.asarray(pts)
    return cut_at_length(sub.to_xy(ac[:, 0], ac[:, 1]), L)


def track_line(sub: SubArea, flight_m: float, spacing_m: float, leg_m: float | None = None) -> np.ndarray:
    """Track line (TS) in a sub-area: legs along its principal line, S apart across it, alternately flown.

    The line runs the box's length; the legs lie at offsets 0, +S, -S, +2S, ... about
    it in snake order across, as many as the flight flies and the box holds; a flight shorter than the line
    flies the part about the centroid.
    """
    s = _check("spacing_m", spacing_m, "track_line")
    L = _check("flight_m", flight_m, "track_line")
    la, lc = sub.to_ac(sub.line)
    lo, hi = sub.lo_m, sub.hi_m
    ca, _ = sub.to_ac(np.asarray(sub.centroid))
    length = min(leg_m or max(hi - lo, s), L)
    a0 = _band(float(ca), length, lo, hi)
    a = np.unique(np.concatenate([[a0, a0 + length], la[(la > a0) & (la < a0 + length)]]))
    c = np.interp(a, la, lc)
    fit_lo, fit_hi = sub.across_lo_m + 0.5 * s - c.min(), sub.across_hi_m - 0.5 * s - c.max()  # offsets allowed
    n = legs_for_length(L, polyline_length(sub.to_xy(a, c)), s)
    ring = [0.0] + [k * s for j in range(1, n + 1) for k in (j, -j)]  # nearest the line first
    offs = sorted(([o for o in ring if fit_lo - 1e-9 <= o <= fit_hi + 1e-9] or [0.0])[:n])
    pts = []
    for k, o in enumerate(offs):
        seg = sub.to_xy(a, c + o)
        pts.append(seg if k % 2 == 0 else seg[::-1])
    return cut_at_length(np.vstack(pts), L)


def square_about_mode(sub: SubArea, flight_m: float, sweep_width_m: float, bearing_deg: float,
                      spacing_m: float | None = None) -> np.ndarray:
    """Expanding square (SS) from the sub-area's mode.

    The spacing sweeps the square of side 2R (R: the containment radius about the mode) with the flight
    (:func:`sub_spacing`), narrower where the box cannot hold the square the flight flies; the datum moves
    in from the box's edges as far as the square needs.
    """
    s = spacing_m or sub_spacing(sub, flight_m, sweep_width_m, (2.0 * sub.radius_m) ** 2)
    room = min(sub.hi_m - sub.lo_m, sub.across_hi_m - sub.across_lo_m) - s  # the square's side the box holds
    if spacing_m is None and room > 0 and flight_m * s > room * room:
        s = max(room * room / flight_m, SPACING_MIN * sweep_width_m)
    half = 0.5 * math.sqrt(flight_m * s) + s
    ma, mc = sub.to_ac(np.asarray(sub.mode))
    da = _band(float(ma), 2 * half, sub.lo_m, sub.hi_m) + half
    dc = _band(float(mc), 2 * half, sub.across_lo_m, sub.across_hi_m) + half
    datum = sub.to_xy(da, dc)[0]
    return expanding_square(datum, s, bearing_deg, length_m=flight_m)


def sector_about_mode(sub: SubArea, flight_m: float, sweep_width_m: float, bearing_deg: float) -> np.ndarray:
    """Sector search (VS) about the sub-area's mode: R the containment radius about it, at most what two
    patterns (9 R each) of the flight fly and what the box holds, at least W."""
    w = _check("sweep_width_m", sweep_width_m, "sector_about_mode")
    room = 0.5 * min(sub.hi_m - sub.lo_m, sub.across_hi_m - sub.across_lo_m)
    r = max(w, min(sub.radius_m, flight_m / 18.0, room if room > 0 else w))
    ma, mc = sub.to_ac(np.asarray(sub.mode))
    da = _band(float(ma), 2 * r, sub.lo_m, sub.hi_m) + r
    dc = _band(float(mc), 2 * r, sub.across_lo_m, sub.across_hi_m) + r
    datum = sub.to_xy(da, dc)[0]
    return sector(datum, r, bearing_deg, length_m=flight_m)


def suited_pattern(sub: SubArea, flight_m: float, sweep_width_m: float) -> str:
    """The pattern that suits a sub-area: ``"ts"`` for a long thin one (its box at least ``THIN_ASPECT`` times
    longer than wide), ``"ss"`` for a small compact one (at most ``COMPACT_ASPECT``, and a box the flight sweeps
    whole at coverage 1: a datum's neighbourhood), else ``"ps"``. Legs along the whole region's long axis
    instead (CS where a sub-area lies across it) find less on the areas' arcs (benchmarks/studies/pattern_table.py).
    """
    sides = sorted((sub.hi_m - sub.lo_m, sub.across_hi_m - sub.across_lo_m))
    aspect = sides[1] / max(sides[0], 1e-9)
    if aspect >= THIN_ASPECT:
        return "ts"
    if aspect <= COMPACT_ASPECT and sub.box_m2 <= flight_m * sweep_width_m:
        return "ss"
    return "ps"


THIN_ASPECT = 4.0
COMPACT_ASPECT = 1.5


# --- the IAMSAR hand method ---------------------------------------------------------------------------------


DRIFT_ERROR_FRACTION = 0.125  # IAMSAR: the drift error De of a manual plot, one eighth of the total drift
NAV_ERROR_M = 185.2  # IAMSAR: a search craft's navigational fix error Y with GNSS, 0.1 NM
PROBABLE_PER_SIGMA = math.sqrt(2.0 * math.log(2.0))  # a circular normal's probable error (50 % circle) over sigma


@dataclass(frozen=True)
class Datum:
    """The hand method's datum: its position (m), total probable error E (m) with its parts (X, Y, De; m), the total
    drift of the last known position (LKP) to it (m), the leeway divergence distance (m, the left and right
    datums' separation), and where it came from (``"incident datum"`` or ``"density mode"``)."""

    xy: tuple[float, float]
    probable_error_m: float
    position_error_m: float
    nav_error_m: float
    drift_error_m: float
    drift_m: float
    divergence_m: float
    source: str


def incident_datum(lkp_xy, drifted_xy, position_sigma_m: float, nav_error_m: float = NAV_ERROR_M,
                   divergence_m: float = 0.0) -> Datum:
    """IAMSAR's datum of a last known position: the LKP drifted by the total drift, with its total probable error.

    E = sqrt(X^2 + Y^2 + De^2) (:func:`total_probable_error`): X the LKP's probable error (its 1 sigma times
    :data:`PROBABLE_PER_SIGMA`), Y the search craft's navigational error, De the drift error,
    :data:`DRIFT_ERROR_FRACTION` of the total drift, with half the leeway divergence distance in quadrature
    (the square about the datum between the left and right datums must hold both).

    Parameters
    ----------
    lkp_xy, drifted_xy : (2,) arrays
        The last known position and the datum it drifted to by the search time (m).
    position_sigma_m : float
        The LKP's 1-sigma position error (m).
    nav_error_m : float
        The search craft's navigational error Y (m).
    divergence_m : float
        The leeway divergence distance (m).
    """
    lkp, d = np.asarray(lkp_xy, float), np.asarray(drifted_xy, float)
    drift = float(np.hypot(*(d - lkp)))
    x = PROBABLE_PER_SIGMA * float(position_sigma_m)
    de = math.hypot(DRIFT_ERROR_FRACTION * drift, 0.5 * float(divergence_m))
    return Datum((float(d[0]), float(d[1])), total_probable_error(x, nav_error_m, de), x, float(nav_error_m), de,
                 drift, float(divergence_m), "incident datum")


def mode_datum(p, x, y) -> Datum:
    """The datum of a case without one: the density's mode (its peak smoothed over ``MODE_SMOOTH_CELLS``), on the
    density where the centroid of an arc or of two clusters is not, and E the radius about it holding half the mass.

    ``p`` (ny, nx) on cell centres ``x`` (nx,), ``y`` (ny,) (m). Raises ValueError for a density with no mass.
    """
    p = np.asarray(p, float)
    m = p.sum()
    if not (m > 0 and math.isfinite(m)):
        raise ValueError("mode_datum: a density with positive, finite mass")
    X, Y = np.meshgrid(np.asarray(x, float), np.asarray(y, float))
    k = int(np.argmax(gaussian_filter(p, MODE_SMOOTH_CELLS, mode="constant")))
    mx, my = float(X.ravel()[k]), float(Y.ravel()[k])
    cell = abs(float(x[1] - x[0])) if len(x) > 1 else 1.0
    e = max(_radius_holding(np.hypot(X - mx, Y - my).ravel(), p.ravel() / m, 0.5), 0.5 * cell)  # one cell: its half
    return Datum((mx, my), e, e, 0.0, 0.0, 0.0, 0.0, "density mode")


def centroid_datum(shape: DensityShape) -> Datum:
    """The datum of a case without one at the density's centroid, E the radius about it holding half the mass."""
    e = float(shape.probable_error_m)
    return Datum(tuple(map(float, shape.datum)), e, e, 0.0, 0.0, 0.0, 0.0, "density centroid")


def square_mass(p, x, y, centre, half_m: float, bearing_deg: float) -> float:
    """The share of a density ``p`` (ny, nx) on cell centres ``x``, ``y`` (m) in the square of half-side ``half_m``
    (m) about ``centre`` (2,), its sides along and across ``bearing_deg``: a search area's POC."""
    p = np.asarray(p, float)
    m = p.sum()
    if not m > 0:
        return 0.0
    X, Y = np.meshgrid(np.asarray(x, float), np.asarray(y, float))
    dx, dy = X - float(centre[0]), Y - float(centre[1])
    u, w = bearing_vector(bearing_deg), bearing_vector(bearing_deg + 90.0)
    inside = (np.abs(dx * u[0] + dy * u[1]) <= half_m) & (np.abs(dx * w[0] + dy * w[1]) <= half_m)
    return float(p[inside].sum() / m)


def total_probable_error(x_m: float, y_m: float, drift_error_m: float) -> float:
    """IAMSAR total probable error of position E = sqrt(X^2 + Y^2 + De^2) (m).

    X: the initial position error, Y: the search unit's navigational error, De: the drift error (IAMSAR:
    one eighth of the total drift), all probable errors (m).
    """
    return float(math.sqrt(x_m * x_m + y_m * y_m + drift_error_m * drift_error_m))


def pod(coverage: float, conditions: str = "ideal") -> float:
    """Average probability of detection over a parallel-swept area at coverage C = W / S.

    ``"ideal"``: the inverse-cube law of perfectly flown parallel tracks, erf(sqrt(pi) C / 2); ``"normal"``:
    the exponential (random-search) law 1 - exp(-C).
    """
    if conditions == "ideal":
        return float(erf(math.sqrt(math.pi) * coverage / 2.0))
    if conditions == "normal":
        return float(-math.expm1(-coverage))
    raise ValueError(f"pod: conditions one of {CONDITIONS}, got {conditions!r}")


def poc_square(search_factor: float) -> float:
    """Probability of containment of the square of side 2 f E about the datum of a circular normal
    distribution whose probable error (50 % circle) is E: erf(f E / (sigma sqrt 2))^2, sigma = E / sqrt(2 ln 2)."""
    return float(erf(search_factor * math.sqrt(math.log(2.0))) ** 2)


def pos(search_factor: float, relative_effort: float, conditions: str = "ideal") -> float:
    """POS = POC(f) POD(C) of a square of side 2 f E swept with effort Z = Z_r E^2: C = Z_r / (4 f^2)."""
    return poc_square(search_factor) * pod(relative_effort / (4.0 * search_factor * search_factor), conditions)


def optimal_search_factor(relative_effort: float, conditions: str = "ideal") -> float:
    """IAMSAR's optimal search factor f_s for a point datum: the f maximising :func:`pos` at Z_r = Z / E^2."""
    if not relative_effort > 0:
        raise ValueError("optimal_search_factor: relative effort > 0")
    hi = 10.0 + math.sqrt(relative_effort)
    res = minimize_scalar(lambda f: -pos(f, relative_effort, conditions), bounds=(1e-3, hi), method="bounded",
                          options={"xatol": 1e-10})
    return float(res.x)


@dataclass(frozen=True)
class HandPlan:
    """The hand method's numbers: effort Z (m^2), relative effort Z_r, optimal search factor f_s, search
    radius R = f_s E (m), area A = (2R)^2 (m^2), coverage C = Z / A, track spacing S = W / C (m), each unit's
    area (m^2), in proportion to its effort, and the POS the method expects."""

    effort_m2: float
    relative_effort: float
    search_factor: float
    radius_m: float
    area_m2: float
    coverage: float
    spacing_m: float
    unit_areas_m2: tuple[float, ...]
    pos: float


def hand_method(probable_error_m: float, speeds_ms, times_s, sweep_width_m: float,
                conditions: str = "ideal") -> HandPlan:
    """IAMSAR's manual search planning for a point datum.

    Parameters
    ----------
    probable_error_m : float
        Total probable error E (m).
    speeds_ms, times_s : sequences
        Each unit's search speed (m/s) and time on station (s): its effort Z_i = v_i T_i W.
    sweep_width_m : float
        Sweep width W (m).
    conditions : str
        ``"ideal"`` or ``"normal"`` search conditions (:func:`pod`).
    """
    e = _check("probable_error_m", probable_error_m, "hand_method")
    w = _check("sweep_width_m", sweep_width_m, "hand_method")
    z_i = np.asarray(speeds_ms, float) * np.asarray(times_s, float) * w
    z = float(z_i.sum())
    zr = z / (e * e)
    f = optimal_search_factor(zr, conditions)
    r = f * e
    area = 4.0 * r * r
    c = z / area
    return HandPlan(z, zr, f, r, area, c, w / c, tuple(float(a) for a in area * z_i / z), pos(f, zr, conditions))
