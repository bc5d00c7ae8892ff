"""Contour-parallel rings: closed tracks W apart inside the densest region the fleet can fly.

The region's area is searched until its rings' route just fits the fleet's flight; a region that
falls into separate groups is also planned group by group, a whole number of aircraft to each.
The rings have straight sides (the region's outline as a polygon of few vertices, and its inward
offsets), so that an aircraft's route of a hundred waypoints flies them exactly.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from tisearch.search.planner.detection import band_mass
from tisearch.search.planner.paths import length
from tisearch.search.planner.ring_route import pack, ring_route
from tisearch.search.planner.route import MAX_WAYPOINTS, _corners, route_swept_mass

FINE = 2  # the rings are traced on a grid this many times finer than the density's
# the outline's tolerances tried (sweep widths), smallest first, until every aircraft's rings have at most its
# route's waypoints: a deviation of the outline costs the low density at the region's edge, where a cut of
# curved rings to that many waypoints costs the density of every ring (benchmarks/accuracy/route_cost.py)
SIDE_TOLERANCES = (0.5, 1.0, 2.0, 4.0)
SIDE_TRIES = 2  # straight-sided layouts tried at most: each costs a fit of the region's area
# an inner ring simplified within this fraction of the outline's tolerance: a small ring needs fewer sides, and the
# aircraft flying the inner rings would otherwise have the most corners (benchmarks/accuracy/route_cost.py)
SIDE_INNER = 0.5
SIDE_REACH = 2.0  # a second outline tried only up to this many times the first's tolerance
MAX_TRANSIT = 0.12  # the transit's share of the rings' route past which p's own region is given up for p smoothed's
NEAR = 0.03  # the fraction of a known fitting area searched first for another outline's rings


def fine_density(p, x, y, f: int):
    """The density interpolated (bilinear) onto a grid f times finer, and its cell centres."""
    from scipy import ndimage

    pf = np.clip(ndimage.zoom(np.where(np.isfinite(p) & (p > 0), p, 0.0), f, order=1), 0.0, None)
    dx, dy = (x[1] - x[0]) / f, (y[1] - y[0]) / f
    xf = x[0] - (x[1] - x[0]) / 2 + dx * (np.arange(pf.shape[1]) + 0.5)
    yf = y[0] - (y[1] - y[0]) / 2 + dy * (np.arange(pf.shape[0]) + 0.5)
    return pf, xf, yf


def trace_rings(pf, xf, yf, area_m2: float, width: float, smooth_m: float, side_m: float = 0.0
                ) -> list[np.ndarray]:
    """Closed tracks W apart inside the densest region of area ``area_m2``: its inward offsets.

    The level sets d = W/2, 3W/2, ... of the distance d to the region's edge (a Euclidean distance
    transform) are offset curves exactly W apart, so each ring sweeps a band W wide that touches
    the next: contour-parallel coverage (pocket milling's tool paths), tracks along the shape of
    the density rather than across it, and no reversal turns. The region is smoothed at
    ``smooth_m`` first (a Gaussian of the mask, thresholded at one half: corners of radius about
    smooth_m, so rings can be flown at that turn radius).

    With ``side_m`` > 0 (m) the rings have straight sides (`polygon_rings`): the region inside the
    first level set simplified to a polygon within ``side_m`` of it, and that polygon's inward offsets.

    Parameters
    ----------
    pf : array_like (H, W)
        Density (m-2) on the fine grid.
    xf, yf : array_like (W,), (H,)
        The fine grid's cell centres (m).
    area_m2 : float
        The region's area (m^2).
    width : float
        Sweep width W (m): the rings' spacing.
    smooth_m : float
        Smoothing of the region's outline (m).
    side_m : float
        Tolerance of the straight-sided outline (m); 0: the rings are the level sets themselves.

    Returns
    -------
    list of numpy.ndarray (K, 2)
        The rings (m), closed ones with their first vertex repeated last.
    """
    import contourpy

    region = _region_distance(pf, xf, yf, area_m2, smooth_m)
    if region is None:
        return []
    d, xf, yf = region
    if side_m > 0:
        return polygon_rings(_filled_region(xf, yf, d, 0.5 * width), width, side_m)
    gen = contourpy.contour_generator(xf, yf, d)
    out = []
    lev = 0.5 * width
    while lev <= float(d.max()):
        for line in gen.lines(lev):
            line = np.asarray(line, float)
            if len(line) >= 3 and length(line) > 2.0 * width:
                out.append(line)
        lev += width
    return out


def _filled_region(xf, yf, d, level: float):
    """Where ``d`` >= ``level``: its separate parts as an array of shapely polygons, holes included (filled
    contours)."""
    import contourpy
    import shapely

    gen = contourpy.contour_generator(xf, yf, d, fill_type="OuterOffset")
    polys = []
    for pts, offs in zip(*gen.filled(level, np.inf), strict=True):
        rings = [pts[i:j] for i, j in zip(offs[:-1], offs[1:], strict=True) if j - i >= 4]
        if rings:
            polys.append(shapely.Polygon(rings[0], rings[1:]))
    # a zero buffer mends a boundary that touches itself (a pinched region)
    return shapely.get_parts(shapely.buffer(np.asarray(polys, dtype=object), 0.0))


def polygon_rings(region, width: float, side_m: float) -> list[np.ndarray]:
    """Rings with straight sides W apart inside ``region`` (shapely polygons: the outermost ring's track).

    The region's outline is simplified to a polygon within ``side_m`` of it (Douglas-Peucker,
    topology kept) and the rings are that polygon and its inward offsets by W, 2 W, ... (mitred:
    each side moves parallel to itself, so a ring has no more sides than the outline and the bands
    W wide still touch), each simplified again within ``SIDE_INNER`` of the tolerance (a small ring
    needs fewer sides). A ring is a few straight legs, which a route of few waypoints flies without
    cutting them.

    Parameters
    ----------
    region : array_like of shapely.Polygon
        The region inside the outermost ring, part by part (m).
    width : float
        Sweep width W (m).
    side_m : float
        The outline's tolerance (m).

    Returns
    -------
    list of numpy.ndarray (K, 2)
        Closed rings (m), first vertex repeated last, outermost first.
    """
    import shapely

    parts = shapely.get_parts(shapely.simplify(np.asarray(region, dtype=object), side_m, preserve_topology=True))
    out, k = [], 0
    # the parts one at a time: disjoint parts have disjoint inward offsets, and GEOS offsets each part faster alone
    while len(parts):
        g = parts if k == 0 else shapely.buffer(parts, -k * width, join_style="mitre")
        alive = ~shapely.is_empty(g)
        parts = parts[alive]
        for poly in shapely.get_parts(shapely.simplify(g[alive], SIDE_INNER * side_m)):
            for ring in (poly.exterior, *poly.interiors):
                c = np.asarray(ring.coords, float)
                if len(c) >= 4 and length(c) > 2.0 * width:
                    out.append(c)
        k += 1
    return out


_RANKED = threading.local()


def ranked(pf) -> np.ndarray:
    """The positive values of ``pf`` in decreasing order: the levels of its densest regions, by area.

    Remembered for the two arrays last asked about in this thread (an area search asks about one array many
    times, and the planner's candidates may run in threads of their own)."""
    memo = getattr(_RANKED, "memo", None)
    if memo is None:
        memo = _RANKED.memo = []
    for a, s in memo:
        if a is pf:
            return s
    v = np.asarray(pf).ravel()
    s = np.sort(v[v > 0])[::-1]
    memo.insert(0, (pf, s))
    del memo[2:]
    return s


def _region_distance(pf, xf, yf, area_m2: float, smooth_m: float):
    """Distance (m) to the edge of the densest region of area ``area_m2``, smoothed at ``smooth_m``, on
    the region's bounding box: (d, its xf, its yf), or None when the region has under two cells."""
    from scipy import ndimage

    dx = abs(float(xf[1] - xf[0]))
    dA = dx * abs(float(yf[1] - yf[0]))
    s = ranked(pf)
    k = min(int(area_m2 / dA), s.size - 1)
    if k < 1:
        return None
    mask = pf >= s[k]
    # work on the region's bounding box (plus the smoothing's reach): the rest is background
    r, c = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    pad = int(3 * smooth_m / dx) + 2
    rs, cs = slice(max(r[0] - pad, 0), r[-1] + pad + 1), slice(max(c[0] - pad, 0), c[-1] + pad + 1)
    mask, xf, yf = mask[rs, cs], xf[cs], yf[rs]
    if smooth_m > 0:
        mask = ndimage.gaussian_filter(mask.astype(np.float64), smooth_m / dx) >= 0.5
    return ndimage.distance_transform_edt(mask) * dx, xf, yf


class Scattered(Exception):
    """The region's rings spend more of their route in transit than ``max_transit`` (`fit_rings`)."""


def fit_rings(pf, xf, yf, flights, width: float, smooth_m: float, lo: float, hi: float, side_m: float = 0.0,
              max_transit: float | None = None):
    """Search the region's area in [lo, hi] (m2) until its rings just fit the flights: (pieces, area) or None.

    The largest area whose route packs into the flights (`pack`) is bracketed to 1 %, as a bisection
    would, but each trial is aimed (`next_area`) where the route's length, a nearly straight function
    of the area (rings W apart: length ~ area / W, plus the transits), meets the fleet's flight, which
    takes fewer trials of `trace_rings` (benchmarks/speed/bench_planner.py). With ``max_transit``, a first
    trial whose route's transits exceed that fraction of it raises `Scattered`.
    """
    total = float(np.sum(flights))
    best, tried = None, []  # tried: (area, the route's length less the flight)
    for _ in range(14):
        mid = next_area(tried, total, lo, hi)
        rings = trace_rings(pf, xf, yf, mid, width, smooth_m, side_m)
        route = ring_route(rings, ring_values(rings, pf, xf, yf), edge_density(pf, xf, yf, mid), width)
        pieces = pack(route, flights)
        flown = sum(length(p) for _, p in route)
        if max_transit is not None and not tried and sum(length(p) for k, p in route if k == "jump") > \
                max_transit * flown:
            raise Scattered
        tried.append((mid, flown - total))
        if pieces is not None and any(len(p) for p in pieces):
            lo, best = mid, (pieces, mid)
        else:
            hi = mid
        if hi / lo < 1.01:  # 1 % of the effort area: well inside the 2 % the transits vary by
            break
    return best


def fit_near(pf, xf, yf, flights, width: float, smooth_m: float, lo: float, hi: float, side_m: float = 0.0,
             near: float | None = None, max_transit: float | None = None):
    """`fit_rings` over areas [lo, hi] (m2), searched first near ``near``: (pieces, area) or None.

    With ``near`` (m2), the area another outline's rings fit, the search starts in ``NEAR`` of it (rings
    of any outline W apart fill about the same area) and widens to the whole bracket only where the answer
    lies outside, which takes a few trials instead of a whole search (benchmarks/speed/bench_plan.py).
    ``max_transit``: `fit_rings`' (the whole bracket's search only).
    """
    if near is None or not lo < near < hi:
        return fit_rings(pf, xf, yf, flights, width, smooth_m, lo, hi, side_m, max_transit)
    n_lo, n_hi = max(lo, near * (1.0 - NEAR)), min(hi, near * (1.0 + NEAR))
    got, step = fit_rings(pf, xf, yf, flights, width, smooth_m, n_lo, n_hi, side_m), NEAR
    while got is None and n_lo > lo:  # even the bracket's low end is too large: the next one below, 3 times wider
        step *= 3.0
        n_lo, n_hi = max(lo, near * (1.0 - step)), n_lo
        got = fit_rings(pf, xf, yf, flights, width, smooth_m, n_lo, n_hi, side_m)
    if got is None:
        return None
    while step == NEAR and got[1] * 1.01 >= n_hi and n_hi < hi:  # its high end fits: the next one above
        n_hi = min(hi, near * (1.0 + 3.0 * (n_hi / near - 1.0)))
        more = fit_rings(pf, xf, yf, flights, width, smooth_m, got[1], n_hi, side_m)
        if more is None:
            break
        got = more
    return got


def next_area(tried, flight: float, lo: float, hi: float) -> float:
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


def edge_density(pf, xf, yf, area_m2: float) -> float:
    """The density at the edge of the densest region of area ``area_m2`` (m-2): what the flight freed buys."""
    s = ranked(pf)
    dA = abs(float(xf[1] - xf[0]) * float(yf[1] - yf[0]))
    return float(s[min(int(area_m2 / dA), s.size - 1)]) if s.size else 0.0


def ring_values(rings, pf, xf, yf) -> list[float]:
    """Mean density (m-2) along each ring (bilinear on the fine grid)."""
    from scipy import ndimage

    dx, dy = float(xf[1] - xf[0]), float(yf[1] - yf[0])
    out = []
    for r in rings:
        rc = np.stack([(r[:, 1] - yf[0]) / dy, (r[:, 0] - xf[0]) / dx])
        out.append(float(ndimage.map_coordinates(pf, rc, order=1, mode="nearest").mean()))
    return out


def plan_rings(density, x, y, flights, width: float, smooth_m: float, select_m: float = 0.0,
               max_points: int = MAX_WAYPOINTS):
    """Rings over the densest region the fleet can fly: (per-aircraft label paths, the mass they sweep or None
    where it was not measured here), or None.

    First one region for the whole fleet. When that region falls into separate groups (lobes
    farther apart than a few sweep widths), the transits between them cost flight, so each group
    is also planned on its own with a whole number of aircraft (in proportion to the flight its
    rings need, largest remainders), every aircraft staying in its group; the better of the two
    plans (by the mass it sweeps) is kept.

    The rings are the level sets themselves, or have straight sides (`polygon_rings`): the outline's
    tolerances ``SIDE_TOLERANCES`` (sweep widths) are tried from the finest (at most ``SIDE_TRIES``)
    until every aircraft's path has at most ``max_points`` corners (its route,
    `tisearch.search.planner.route`, then flies it as planned). Of the plans tried, the one sweeping
    most mass once cut to ``max_points`` waypoints (`route_swept_mass`) is kept. A second outline is tried only
    up to ``SIDE_REACH`` times the first's tolerance. The level sets are tried only where the finest outline's
    rings fit their routes (where straight sides need more waypoints, curved rings lose still more to the cut),
    their areas searched near those the last straight-sided layout fitted (`fit_near`).

    Parameters
    ----------
    density : array_like (H, W)
        Probability density (m-2).
    x, y : array_like (W,), (H,)
        Cell-centre coordinates (m), uniformly spaced.
    flights : array_like (A,)
        Each aircraft's flight on station (m).
    width : float
        Sweep width W (m).
    smooth_m : float
        Smoothing of the region's outline (m): about the turn radius.
    select_m : float
        The region chosen on the density smoothed at this (m); 0: on the density itself.
    max_points : int
        Most waypoints of an aircraft's route.

    `straight_rings` and then `with_level_sets`: a caller planning several candidates may try the level sets
    on one of them only.
    """
    return with_level_sets(straight_rings(density, x, y, flights, width, smooth_m, select_m, max_points))


@dataclass
class StraightRings:
    """`straight_rings`' plan and what `with_level_sets` needs to try the level sets against it."""

    density: np.ndarray  # (H, W) m-2, and its cell centres x, y (m)
    x: np.ndarray
    y: np.ndarray
    pf: np.ndarray  # the fine grid's density the region is chosen on (m-2), its cell centres xf, yf (m)
    xf: np.ndarray
    yf: np.ndarray
    flights: np.ndarray  # (A,) m
    width: float  # W (m)
    smooth_m: float
    max_points: int
    best: tuple | None  # (label paths, their mass or None), as plan_rings returns them
    mass: float  # the best plan's mass once cut to max_points waypoints (-1 without one)
    near: tuple | None  # the areas it fitted (`_plan_rings_at`)
    fitted: bool  # the finest outline's rings fit their routes


def straight_rings(density, x, y, flights, width: float, smooth_m: float, select_m: float = 0.0,
                   max_points: int = MAX_WAYPOINTS) -> StraightRings:
    """`plan_rings`' straight-sided layouts (same arguments), the best of them kept."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    pf, xf, yf = fine_density(np.asarray(density, float), x, y, FINE)
    if select_m > 0:
        # the region is chosen on p smoothed at select_m: a nearly flat p (a fresh splash area) has
        # its densest cells scattered by sampling noise, and rings around scattered cells are all transit
        from scipy.ndimage import gaussian_filter

        pf = gaussian_filter(pf, select_m / abs(float(xf[1] - xf[0])), mode="constant")
    flights = np.asarray(flights, float)
    best, best_mass, near, fitted = None, -1.0, None, False
    tol, sides = next(iter(SIDE_TOLERANCES)), iter(SIDE_TOLERANCES[1:])
    for _ in range(SIDE_TRIES):
        if tol is None:
            break
        # each outline's own whole search: a coarser outline's route length meets the flight at areas
        # that the finer one's do not predict well enough (benchmarks/speed/bench_plan.py)
        try:
            # p as it is, its region scattered into specks (sampling noise) whose rings are mostly transit: the
            # region chosen on p smoothed covers it (bench_plan.py: mh370-area-p)
            out = _plan_rings_at(density, x, y, pf, xf, yf, flights, width, smooth_m, tol * width,
                                 max_transit=MAX_TRANSIT if select_m == 0 and near is None else None)
        except Scattered:
            break
        corners = 0
        if out is not None:
            near = out[2]
            corners = max((len(_corners(np.asarray(p, float))) for p in out[0] if len(p) > 2), default=0)
            fits = corners <= max_points  # flown as planned: the cut sweeps what the rings do
            if fits:
                mass = out[1] if out[1] is not None else band_mass(density, x, y, out[0], width)
            else:
                mass = route_swept_mass(density, x, y, out[0], width, max_points)
            if mass > best_mass:
                best, best_mass = (out[0], mass if fits else out[1]), mass
            fitted = fitted or (fits and tol == SIDE_TOLERANCES[0])
            if fits:  # a coarser outline only loses mass
                break
        # the corners go about as the tolerance's inverse square root: skip the tolerances too fine to fit
        need = tol * (corners / max_points) ** 2
        # an outline coarser by more than SIDE_REACH loses more at the region's edge than the cut of these rings
        # does (benchmarks/accuracy/route_cost.py)
        tol = next((t for t in sides if t >= need), None) if need <= SIDE_REACH * tol else None
    return StraightRings(np.asarray(density, float), x, y, pf, xf, yf, flights, float(width), float(smooth_m),
                         int(max_points), best, best_mass, near, fitted)


def with_level_sets(st: StraightRings):
    """`StraightRings`' plan, or the level sets' where they sweep more once cut (`plan_rings`'s result)."""
    density, x, y, pf, xf, yf = st.density, st.x, st.y, st.pf, st.xf, st.yf
    flights, width, smooth_m, max_points, best, best_mass, near = (st.flights, st.width, st.smooth_m,
                                                                   st.max_points, st.best, st.mass, st.near)
    # the level sets themselves: their cut sweeps no more than they do, so it is measured only where that could win;
    # and only where the finest straight sides fit the routes: where they do not, curved rings lose more to the cut
    if best is not None and not st.fitted:
        return best
    out = _plan_rings_at(density, x, y, pf, xf, yf, flights, width, smooth_m, 0.0, near)
    if out is not None:
        dense = out[1] if out[1] is not None else band_mass(density, x, y, out[0], width)
        if dense > best_mass and route_swept_mass(density, x, y, out[0], width, max_points) > best_mass:
            return out[0], dense
    return best


def _plan_rings_at(density, x, y, pf, xf, yf, flights, width: float, smooth_m: float, side_m: float,
                   near: tuple | None = None, max_transit: float | None = None):
    """`plan_rings` with the outline's tolerance ``side_m`` (m): (label paths, their mass or None, the areas
    fitted) or None. The areas (m2): the whole fleet's and {(group, its aircraft): the group's}; ``near``:
    another outline's, where the areas are searched first (`fit_near`); ``max_transit``: the whole fleet's
    search's (`fit_rings`)."""
    total = float(flights.sum())
    near = near or (None, {})
    whole = fit_near(pf, xf, yf, flights, width, smooth_m, 0.7 * total * width, 1.1 * total * width, side_m,
                     near[0], max_transit)
    if whole is None or len(flights) < 2:
        return None if whole is None else (whole[0], None, (whole[1], {}))
    groups = _groups(pf, xf, whole[1], width)
    if groups is None:
        return whole[0], None, (whole[1], {})
    grouped = _plan_groups(pf, xf, yf, flights, width, smooth_m, *groups, side_m=side_m, near=near[1])
    if grouped is None:
        return whole[0], None, (whole[1], {})
    pieces, areas = grouped
    m_groups, m_whole = band_mass(density, x, y, pieces, width), band_mass(density, x, y, whole[0], width)
    return (pieces, m_groups, (whole[1], areas)) if m_groups > m_whole else (whole[0], m_whole, (whole[1], areas))


def _groups(pf, xf, area_m2: float, width: float):
    """The groups of the densest region of area ``area_m2``: (region mask, group labels, count), or None
    when it is one group (parts closer than four sweep widths are one)."""
    from scipy import ndimage

    dx = abs(float(xf[1] - xf[0]))
    s = ranked(pf)
    k = int(area_m2 / dx**2)
    # past the positive cells the level is the largest of the rest (0 for a density of no negative values)
    mask = pf >= (s[k] if k < s.size else np.sort(pf[~(pf > 0)])[::-1][min(k - s.size, pf.size - s.size - 1)])
    grown = ndimage.binary_dilation(mask, iterations=max(1, int(4 * width / dx)))
    lab, n_groups = ndimage.label(grown)
    return None if n_groups < 2 else (mask, lab, n_groups)


def _plan_groups(pf, xf, yf, flights, width: float, smooth_m: float, mask, lab, n_groups: int,
                 side_m: float = 0.0, near: dict | None = None):
    """Each group's rings flown by its own aircraft: per-aircraft label paths, the aircraft shared
    among the groups in proportion to the flight their rings need (largest remainders), and the areas
    fitted {(group, its first aircraft, their count): area (m2)}, searched first at ``near``'s (`fit_near`);
    None where one group gets every aircraft."""
    near = near or {}
    areas = {}
    dx = abs(float(xf[1] - xf[0]))
    need = []
    for g in range(1, n_groups + 1):
        pg = np.where(lab == g, pf, 0.0)
        items = ring_route(trace_rings(pg, xf, yf, float((mask & (lab == g)).sum()) * dx**2, width, smooth_m,
                                       side_m))
        need.append(sum(length(p) for _, p in items))
    share = np.asarray(need) / np.sum(need) * len(flights)
    k = np.floor(share).astype(int)
    for i in np.argsort(-(share - k))[: len(flights) - int(k.sum())]:
        k[i] += 1
    if np.count_nonzero(k) < 2:  # one group's rings take every aircraft: the whole region's plan, but for specks
        return None
    pieces, a0 = [], 0
    for g in np.flatnonzero(k > 0):
        f = flights[a0: a0 + k[g]]
        pg = np.where(lab == g + 1, pf, 0.0)
        key = (int(g), int(a0), int(k[g]))
        sub = fit_near(pg, xf, yf, f, width, smooth_m, 0.3 * f.sum() * width, 1.5 * f.sum() * width, side_m,
                       near.get(key))
        pieces.extend(sub[0] if sub is not None else [np.empty((0, 2))] * k[g])
        if sub is not None:
            areas[key] = sub[1]
        a0 += k[g]
    return pieces, areas
