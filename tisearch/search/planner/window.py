"""`plan_search`: one window's timed per-aircraft paths for a fleet, over the (posterior) density.

The layouts tried (rings, strips) are laid in the label frame; the one sweeping most mass is flown
through the flow map (`tisearch.search.planner.flowmap`) and, given a sensor, judged by the
detection model (`tisearch.search.planner.detection`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from tisearch.search.planner.density import SUPERSAMPLE, cell_points, effort_bound
from tisearch.search.planner.detection import band_mass, expected_pos
from tisearch.search.planner.dubins import turn_radius_m
from tisearch.search.planner.flowmap import DENSIFY_M, drift_paths
from tisearch.search.planner.paths import densify
from tisearch.search.planner.plan import AircraftPlan, Plan, fail
from tisearch.search.planner.rings import straight_rings, with_level_sets
from tisearch.search.planner.strips import plan_strips

FILL = 0.995  # plan up to this fraction of the flight: the drifted paths are slightly longer
TAIL_ROOM = 1.1  # tails are laid where the density's support is smaller than this times the effort area
TAIL_WEIGHT = 1e-3  # the tails' peak against the least positive density: they order only the cells p leaves at 0
STRIPS_ROOM = 0.5  # strips are tried too where the support is under this fraction of the effort area


def plan_search(density, x, y, speeds_ms, durations_s, sweep_width_m: float, turn_radius: float | None = None,
                flow_map: Callable | None = None, angles=None, radius_m: float | None = None,
                t_detect_s: float | None = None, methods=("rings",), samples=None, starts_s=None,
                sensors=None) -> Plan:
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
        along the region's shape (`tisearch.search.planner.rings.trace_rings`), the region chosen on
        p and on p smoothed at W; "strips": straight parallel tracks per fragment with Dubins
        reversals. Strips are also the fallback when no ring fits.
    samples : (xy (N, 2), weight (N,)), optional
        Tracers standing for the targets in the expected POS (`expected_pos`, `tracer_samples`).
    starts_s : sequence of float, optional
        When each aircraft comes on station (s after the window start; transits from the bases);
        its path is flown from then for its duration. Default: all at the window start.
    sensors : sequence of Sensor, optional
        Each aircraft's sensor for the expected POS (`expected_pos`); default the paper's law of ``radius_m``
        and ``t_detect_s``.

    Returns
    -------
    Plan
    """
    speeds, durs, width = _checked_fleet(speeds_ms, durations_s, sweep_width_m)
    radius = turn_radius_m(float(speeds.min())) if turn_radius is None else float(turn_radius)
    points = cell_points(density, x, y, SUPERSAMPLE)
    if points[2].size == 0:
        fail("density", "at least one cell of positive density", "none")
    flights = speeds * durs
    area = float(flights.sum()) * width
    bound = effort_bound(density, points[3], area)
    if angles is None:
        angles = np.radians(np.arange(0.0, 180.0, 15.0))
    candidates, main_angle, swept = _candidates(density, x, y, points, methods, flights, area, angles, width,
                                                radius)
    method = max(swept, key=swept.get)
    starts = np.zeros(speeds.size) if starts_s is None else np.asarray(starts_s, float)
    planes = _fly(candidates[method], speeds, durs, starts, flow_map)
    plan = Plan(aircraft=planes, angle=main_angle if method == "strips" else float("nan"), sweep_width_m=width,
                turn_radius_m=radius, effort_area_m2=area, bound=bound, expected_pos=swept[method],
                info={"method": method, "swept": swept, "flight_m": float(flights.sum()),
                      "planned_m": float(sum(a.length_m for a in planes))})
    if radius_m is not None and t_detect_s is not None:
        total, per = expected_pos(density, x, y, planes, radius_m, t_detect_s, samples, sensors)
        plan.expected_pos = total
        for a, e in zip(planes, per, strict=True):
            a.expected_pos = e
    return plan


def _checked_fleet(speeds_ms, durations_s, sweep_width_m):
    """The fleet's speeds (m/s) and times on station (s) as arrays, and W (m); `PlannerInputError` if bad."""
    speeds = np.atleast_1d(np.asarray(speeds_ms, float))
    durs = np.atleast_1d(np.asarray(durations_s, float))
    if speeds.size == 0 or speeds.shape != durs.shape:
        fail("speeds_ms", "one speed and one duration per aircraft", f"{speeds.size} and {durs.size}")
    if np.any(~np.isfinite(speeds)) or np.any(speeds <= 0):
        fail("speeds_ms", "speeds > 0 m/s", speeds.tolist())
    if np.any(~np.isfinite(durs)) or np.any(durs <= 0):
        fail("durations_s", "times on station > 0 s", durs.tolist())
    width = float(sweep_width_m)
    if not width > 0:
        fail("sweep_width_m", "a sweep width > 0 m", sweep_width_m)
    return speeds, durs, width


def _candidates(density, x, y, points, methods, flights, area: float, angles, width: float, radius: float):
    """Every layout's per-aircraft label paths, the strips' main direction (rad; NaN without strips) and
    the mass each layout sweeps."""
    budget = float(flights.sum()) * FILL
    dx = abs(float(np.asarray(x)[1] - np.asarray(x)[0]))
    judged = density
    density = with_tails(density, x, y, area, width)
    compact = False
    if density is not judged:
        points = cell_points(density, x, y, SUPERSAMPLE)
        cell = dx * abs(float(np.asarray(y)[1] - np.asarray(y)[0]))
        compact = np.count_nonzero(np.asarray(judged) > 0) * cell < STRIPS_ROOM * area
    candidates, main_angle, swept = {}, float("nan"), {}
    if "rings" in methods:
        # the region chosen on p as it is, and on p smoothed at one sweep width (`plan_rings`): the
        # second wins where p is nearly flat and noisy, the first where p has sharp structure
        straight = {key: straight_rings(density, x, y, flights * FILL, width, max(radius, dx / 2), select_m=select)
                    for key, select in (("rings", 0.0), ("rings-smoothed", width))}
        # the level sets are tried on the region whose straight sides sweep most: they follow the same region's
        # outline more closely, and do not make the other region's plan the better one (bench_plan.py)
        lead = max(straight, key=lambda k: straight[k].mass)
        for key, st in straight.items():
            ringed = with_level_sets(st) if key == lead else st.best
            if ringed is not None:
                candidates[key] = ringed[0]
                if ringed[1] is not None and density is judged:  # measured there already (the same sum)
                    swept[key] = ringed[1]
    # a compact density under a far larger effort: rings round its centre are loops too small to fly
    # there, which strips sweep (where the support is nearly the effort, rings keep their shorter routes)
    if "strips" in methods or not candidates or compact:
        st = plan_strips(density, points, area, dx, angles, width, radius, flights, budget)
        if st is not None:
            candidates["strips"], main_angle = st
    if not candidates:
        fail("durations_s", "a flight long enough for one track and its turn", f"{budget:.6g} m of flight")
    swept = {k: swept[k] if k in swept else band_mass(judged, x, y, v, width) for k, v in candidates.items()}
    return candidates, main_angle, swept


def with_tails(density, x, y, area_m2: float, width: float):
    """The density with tails where the effort area exceeds its support, else ``density`` itself.

    A density made of tracers is zero past the outermost ones, while the targets it stands for are
    not: an effort larger than the support would stop at its edge and leave aircraft idle. The tails
    are p smoothed by a Gaussian reaching past the support to the effort's area (the support and the
    effort as discs: sigma half the difference of their radii, at least one sweep width), scaled so
    that their peak is ``TAIL_WEIGHT`` of the least positive p. They rank the cells p leaves at zero
    by their nearness to its mass, and barely reorder the others; the plans are judged on p alone.

    Parameters
    ----------
    density : array_like (H, W)
        Probability density (m-2).
    x, y : array_like (W,), (H,)
        Cell-centre coordinates (m), uniformly spaced.
    area_m2 : float
        Effort area Z (m^2).
    width : float
        Sweep width W (m).
    """
    from scipy.ndimage import gaussian_filter

    p = np.asarray(density, float)
    pos = np.isfinite(p) & (p > 0)
    dx, dy = abs(float(x[1] - x[0])), abs(float(y[1] - y[0]))
    support = float(pos.sum()) * dx * dy
    if TAIL_ROOM * area_m2 <= support or not pos.any():
        return density
    clean = np.where(pos, p, 0.0)
    reach = math.sqrt(TAIL_ROOM * area_m2 / math.pi) - math.sqrt(support / math.pi)
    sigma = max(0.5 * reach, width)
    tails = gaussian_filter(clean, (sigma / dy, sigma / dx), mode="constant")
    return np.where(np.isfinite(p), clean + tails * (TAIL_WEIGHT * float(clean[pos].min()) / float(tails.max())), p)


def _fly(pieces, speeds, durs, starts, flow_map) -> list[AircraftPlan]:
    """Each aircraft's label path flown in the drifting frame, ended on time."""
    planes = []
    drifted = drift_paths(pieces, speeds, flow_map, starts)
    for piece, v, dur, t0, (xy, t) in zip(pieces, speeds, durs, starts, drifted, strict=True):
        if len(t) and t[-1] > dur:
            xy, piece, t = _end_on_time(piece, xy, t, dur)
        planes.append(AircraftPlan(label_xy=piece, xy=xy, t_s=t + t0, speed_ms=float(v), duration_s=float(dur)))
    return planes


def _end_on_time(piece, xy, t, dur: float):
    """A drifted path longer than the flight (stretching water) ended at ``dur`` (s): (xy, label path, t).

    drift_path's vertices are the label path's, densified, so the label path is cut alike.
    """
    lab = densify(np.asarray(piece, float), DENSIFY_M)[0]
    keep = t < dur

    def cut(a):
        return np.concatenate([a[keep], [[np.interp(dur, t, a[:, 0]), np.interp(dur, t, a[:, 1])]]])

    return cut(xy), cut(lab), np.concatenate([t[keep], [dur]])
