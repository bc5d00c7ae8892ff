"""Calibrated containment: a twin experiment that measures how often the truth falls inside the forecast's areas.

The truth is one particle (a drifter) drifted through one source of currents; the forecast is a cloud of
tracers from the same start drifted through another source (or a shifted copy) with a random walk of
diffusivity K. For each start point and start time the truth is inside the containment area of level q
(:mod:`tisearch.search.containment`) or not; the fraction of cases inside, after each horizon, is the
containment rate. An honest forecast has rate q at level q; scanning K and fitting it to the rates gives
the diffusivity that makes the areas honest.

One K cannot be honest at every horizon when the forecast's error grows faster than a random walk spreads
(as t, not sqrt(t)), so each horizon is fitted alone too, and the schedule K(age) through those fits
(:func:`tisearch.search.containment.schedule_through`) is judged by its own drift: those rates, not the
fits', are the calibration's. A scenario takes the schedule as ``[drift] diffusivity_schedule`` or reads
the file :func:`write_calibration` writes with ``[drift] diffusivity_from``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tisearch.errors import InputError
from tisearch.search.containment import LEVELS, Cloud, fit_diffusivity, schedule_through
from tisearch.search.drift import OUTSIDE, Drifter, Particles

DAY_S = 86400.0
HORIZONS_DAYS = (1.0, 3.0, 7.0)
K_SCAN_M2S = (30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0)


@dataclass(frozen=True)
class Twin:
    """The twin experiment's cases and drift settings.

    Parameters
    ----------
    truth_flow, forecast_flow : FlowField
        The truth's and the forecast's currents, in one layout and one time base (s).
    starts_xy : ndarray (p, 2)
        Start points on the plane (m).
    start_times_s : sequence of float
        Start times (s in the flows' time base); each point starts at each time.
    horizons_s : sequence of float
        Times after the start (s, ascending) at which containment is judged.
    tracers : int
        Forecast tracers per case.
    truth_diffusivity_m2s : float or DiffusivitySchedule
        The truth's own random walk (m^2/s, or K of its age): motion no source of currents resolves.
    dt_s : float
        Drift step (s); ``method`` euler or rk4.
    seed : int
        Seeds the random walks' streams.
    """

    truth_flow: object
    forecast_flow: object
    starts_xy: np.ndarray
    start_times_s: tuple
    horizons_s: tuple
    tracers: int = 1000
    truth_diffusivity_m2s: float = 0.0
    dt_s: float = 3600.0
    method: str = "rk4"
    seed: int = 0

    @property
    def cases(self) -> int:
        return len(self.starts_xy) * len(self.start_times_s)


def _keys(seed: int, offset: int, n: int) -> np.ndarray:
    """Disjoint random streams: the truth's never share the tracers' (a shared stream would correlate them)."""
    base = (int(seed) * 0x9E3779B1 + offset) % (1 << 32)
    return ((base + np.arange(n, dtype=np.uint64)) % (1 << 32)).astype(np.uint32)


def _drift(flow, xy, keys, k_m2s, t0, horizons, twin) -> list:
    """Positions (x, y, state) at t0 + each horizon of particles started at ``xy`` (released at t0), their walk
    of diffusivity ``k_m2s`` (m^2/s, or a :class:`~tisearch.search.drift.DiffusivitySchedule` of their age)."""
    p = Particles(xy[:, 0], xy[:, 1], key=keys)
    dr = Drifter(flow, twin.method, twin.dt_s, diffusivity_m2s=k_m2s)
    out, t = [], t0
    for h in horizons:
        dr.advance(p, t, t0 + h)
        t = t0 + h
        out.append((p.x.astype(np.float64), p.y.astype(np.float64), p.state.copy()))
    return out


def truth_positions(twin: Twin) -> list:
    """The truth at each start time and horizon: a list (start times) of lists (horizons) of (x, y, state)."""
    n = len(twin.starts_xy)
    return [_drift(twin.truth_flow, twin.starts_xy, _keys(twin.seed, (1 << 31) + s * n, n),
                   twin.truth_diffusivity_m2s, t0, twin.horizons_s, twin)
            for s, t0 in enumerate(twin.start_times_s)]


def containment_hits(twin: Twin, k_m2s, truth=None, levels=LEVELS, areas: bool = False, only=None) -> dict:
    """Whether the truth lies inside each level's area, case by case, for a forecast of diffusivity ``k_m2s``
    (m^2/s, or a :class:`~tisearch.search.drift.DiffusivitySchedule`); ``only``: judge that horizon's index
    alone (the drift stops there, the other horizons' cases stay invalid).

    Returns
    -------
    dict
        ``hits`` bool (horizons, levels, cases); ``valid`` bool (horizons, cases): the truth and at least
        half the tracers still inside the currents; with ``areas``, ``area_km2`` (horizons, levels, cases),
        NaN where not valid.
    """
    truth = truth_positions(twin) if truth is None else truth
    p, n, nh = len(twin.starts_xy), twin.tracers, len(twin.horizons_s)
    xy = np.repeat(np.asarray(twin.starts_xy, np.float64), n, axis=0)
    hits = np.zeros((nh, len(levels), twin.cases), bool)
    valid = np.zeros((nh, twin.cases), bool)
    area = np.full((nh, len(levels), twin.cases), np.nan)
    for s, t0 in enumerate(twin.start_times_s):
        # the same streams at every K: the scan's rates differ by K, not by draw
        upto = nh if only is None else only + 1
        cloud = _drift(twin.forecast_flow, xy, _keys(twin.seed, s * p * n, p * n), k_m2s, t0, twin.horizons_s[:upto],
                       twin)
        for h in range(nh) if only is None else (only,):
            tx, ty, ts = truth[s][h]
            cx, cy, cs = cloud[h]
            for i in range(p):
                c = s * p + i
                sl = slice(i * n, (i + 1) * n)
                keep = cs[sl] != OUTSIDE
                if ts[i] == OUTSIDE or keep.sum() < max(3, n // 2):
                    continue
                cl = Cloud(np.column_stack([cx[sl][keep], cy[sl][keep]]))
                valid[h, c] = True
                hits[h, :, c] = cl.contains([tx[i], ty[i]], levels)[:, 0]
                if areas:
                    area[h, :, c] = cl.area_estimate_m2(levels) / 1e6
    return {"hits": hits, "valid": valid, "area_km2": area}


def rates_of(got: dict) -> np.ndarray:
    """Containment rate (horizons, levels) over the valid cases of :func:`containment_hits`."""
    n = got["valid"].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (got["hits"] & got["valid"][:, None, :]).sum(axis=2) / np.where(n > 0, n, np.nan)[:, None]


def calibrate_twin(twin: Twin, k_values=K_SCAN_M2S, before_k_m2s: float = 0.0, levels=LEVELS,
                   fit_levels=(0.5, 0.9), log=print) -> dict:
    """Scan K, fit it over all horizons and per horizon, and judge the fits once more by their own drift:
    the one K, each horizon at its own K, and the schedule through the per-horizon K (a forecast of K(age)).

    Returns
    -------
    dict
        ``levels``, ``horizons_days``, ``k_values_m2s``, ``scan`` (nk, nh, nl rates), ``before`` and
        ``after`` (nh, nl rates at ``before_k_m2s`` and at the one fitted K), ``after_by_horizon`` (each
        horizon's row at its own K), ``schedule`` (the (age_s, K_m2s) points) and ``after_schedule`` (its
        rates), ``before_k_m2s``, ``fit`` (see :func:`tisearch.search.containment.fit_diffusivity`),
        ``cases`` (valid cases per horizon, after), ``area_km2`` and ``area_schedule_km2`` (nh, nl: median
        areas at the one K and at the schedule).
    """
    truth = truth_positions(twin)
    scan = []
    for k in k_values:
        r = rates_of(containment_hits(twin, k, truth, levels))
        scan.append(r)
        log(f"K = {k:g} m2/s: " + "; ".join(
            f"{h / DAY_S:g} d " + " ".join(f"{x:.2f}" for x in row) for h, row in zip(twin.horizons_s, r, strict=True)))
    scan = np.asarray(scan)
    fit = fit_diffusivity(k_values, scan, levels, fit_levels)
    before = rates_of(containment_hits(twin, before_k_m2s, truth, levels))
    got = containment_hits(twin, fit["k_m2s"], truth, levels, areas=True)
    # one K cannot be honest at every horizon when the error grows faster than a random walk's:
    # each horizon at its own fitted K, judged by its own drift
    own = np.array([rates_of(containment_hits(twin, k, truth, levels, only=h))[h]
                    for h, k in enumerate(fit["k_by_horizon_m2s"])])
    # the per-horizon fits as one forecast: a walk whose K grows with the tracers' age, judged by its own drift
    schedule = schedule_through(twin.horizons_s, fit["k_by_horizon_m2s"])
    sched = containment_hits(twin, schedule, truth, levels, areas=True)
    after_schedule = rates_of(sched)
    log("schedule " + ", ".join(f"({a:g} s, {k:.4g} m2/s)" for a, k in schedule.points) + ": " + "; ".join(
        f"{h / DAY_S:g} d " + " ".join(f"{x:.2f}" for x in row)
        for h, row in zip(twin.horizons_s, after_schedule, strict=True)))

    def median_area(g):
        return np.nanmedian(np.where(g["valid"][:, None, :], g["area_km2"], np.nan), axis=2)

    return {"levels": list(levels), "horizons_days": [h / DAY_S for h in twin.horizons_s],
            "k_values_m2s": list(map(float, k_values)), "scan": scan, "before": before, "before_k_m2s": before_k_m2s,
            "after": rates_of(got), "after_by_horizon": own, "schedule": [list(p) for p in schedule.points],
            "after_schedule": after_schedule, "fit": fit, "cases": got["valid"].sum(axis=1).tolist(),
            "area_km2": median_area(got), "area_schedule_km2": median_area(sched)}


def table(rates, levels, horizons_days) -> str:
    """A markdown table of containment rates (%): one row per horizon, one column per level."""
    head = "| horizon | " + " | ".join(f"{q:.0%}" for q in levels) + " |"
    rule = "|---|" + "---:|" * len(levels)
    rows = [f"| {h:g} d | " + " | ".join(f"{100 * x:.0f}" for x in row) + " |"
            for h, row in zip(horizons_days, rates, strict=True)]
    return "\n".join([head, rule, *rows])


def schedule_toml(points) -> str:
    """(age_s, K_m2s) points as the TOML value of ``[drift] diffusivity_schedule``: [[age_s, K_m2s], ...]."""
    return "[" + ", ".join(f"[{a:.0f}, {k:.4g}]" for a, k in points) + "]"


def report(result: dict) -> str:
    """The calibration in words and tables: rates before, at the one fitted K, at each horizon's own K, and
    with the schedule K(age) through those (the calibration a scenario takes)."""
    f, lv, hd = result["fit"], result["levels"], result["horizons_days"]
    own = ", ".join(f"{h:g} d {k:.4g}" for h, k in zip(hd, f["k_by_horizon_m2s"], strict=True))
    lines = [f"containment rates (%), before: K = {result['before_k_m2s']:g} m2/s", table(result["before"], lv, hd), "",
             f"one K = {f['k_m2s']:.4g} m2/s (all horizons)", table(result["after"], lv, hd), "",
             f"each horizon at its own K ({own} m2/s)", table(result["after_by_horizon"], lv, hd), ""]
    if "schedule" in result:
        lines += ["after: the schedule K(age) through them, drifted", table(result["after_schedule"], lv, hd), "",
                  f"cases per horizon: {result['cases']}",
                  f"[drift] diffusivity_schedule = {schedule_toml(result['schedule'])}"]
    else:
        lines += [f"cases per horizon: {result['cases']}", f"[drift] diffusivity_m2s = {f['k_m2s']:.4g}"]
    if f["at_edge"]:
        lines.append("the fit is at the edge of the scanned K: widen --k")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------- real currents
def ocean_starts(currents, box, count: int, seed: int = 0, clear_cells: int = 1) -> np.ndarray:
    """``count`` start points (lon, lat) drawn among the currents' ocean nodes inside ``box``.

    A node qualifies when it and its neighbours within ``clear_cells`` are ocean, so that a
    drifter does not start on a coast.
    """
    lon0, lat0, lon1, lat1 = box
    land = currents.land_mask()
    lon = np.mod(currents.lon - lon0, 360.0) + lon0
    lat = currents.lat
    ok = ~land
    for dj in range(-clear_cells, clear_cells + 1):
        for di in range(-clear_cells, clear_cells + 1):
            ok &= ~np.roll(np.roll(land, dj, axis=0), di, axis=1)
    ok &= (lat[:, None] >= lat0) & (lat[:, None] <= lat1) & (lon[None, :] <= lon1)
    j, i = np.nonzero(ok)
    if j.size < count:
        raise InputError("--box", "box", f"at least {count} ocean nodes in the box", got=int(j.size))
    pick = np.random.default_rng(seed).choice(j.size, count, replace=False)
    return np.column_stack([lon[i[pick]], lat[j[pick]]])


def calibrate_files(truth_path, forecast_path, box, points: int = 100, starts: int = 4, tracers: int = 1000,
                    horizons_days=HORIZONS_DAYS, k_values=K_SCAN_M2S, before_k_m2s: float = 0.0,
                    forecast_shift_days: float | None = None, truth_diffusivity_m2s: float = 0.0,
                    dt_s: float = 3600.0, margin_deg: float = 12.0, seed: int = 0, log=print) -> dict:
    """The twin experiment on two currents files: the truth through ``truth_path``, the forecast through
    ``forecast_path`` with its times shifted by ``forecast_shift_days`` (None: its first snapshot on the
    truth's first), from ``points`` ocean points of ``box`` (lon0, lat0, lon1, lat1 degrees) at ``starts``
    start times spread over the span both files cover less the longest horizon.

    Returns :func:`calibrate_twin`'s dict plus ``truth``, ``forecast``, ``forecast_shift_days``, ``box``,
    ``points``, ``starts``, ``tracers``, ``start_times``.
    """
    from tisearch import backend
    from tisearch.config.assemble import drift_grid_for
    from tisearch.ocean.currents import open_currents
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Plane

    lon0, lat0, lon1, lat1 = box
    if not (lon1 > lon0 and -90 <= lat0 < lat1 <= 90):
        raise InputError("--box", "box", "lon0 < lon1 and -90 <= lat0 < lat1 <= 90", got=box)
    hz = np.asarray(sorted(horizons_days), np.float64) * DAY_S
    big = (lon0 - margin_deg, lon1 + margin_deg, max(lat0 - margin_deg, -80.0), min(lat1 + margin_deg, 89.0))
    truth = open_currents(truth_path, box=big)
    if forecast_shift_days is None:
        first = open_currents(forecast_path, box=big)
        shift = truth.times[0] - first.times[0]
    else:
        shift = np.timedelta64(int(round(forecast_shift_days * DAY_S)), "s").astype("timedelta64[ns]")
    fc = open_currents(forecast_path, box=big, time_shift=shift)
    t_first, t_last = max(truth.times[0], fc.times[0]), min(truth.times[-1], fc.times[-1])
    span = (t_last - t_first) / np.timedelta64(1, "s") - hz[-1]
    if span < 0:
        raise InputError(forecast_path, "time", f"times overlapping the truth's by {hz[-1] / DAY_S:g} days or more",
                         got=f"{(t_last - t_first) / np.timedelta64(1, 'D'):.1f} days")
    lonlat = ocean_starts(truth, box, points, seed)
    plane = Plane.around(lonlat[:, 0], lonlat[:, 1])
    grid = drift_grid_for(truth, plane)
    dtype = backend.current().dtype
    flows = [FlowField.from_currents(c, plane, grid, t_first, dtype=dtype) for c in (truth, fc)]
    t_starts = tuple(np.linspace(0.0, span, starts)) if starts > 1 else (0.0,)
    x, y = plane.forward(lonlat[:, 0], lonlat[:, 1])
    twin = Twin(flows[0], flows[1], np.column_stack([x, y]), t_starts, tuple(hz), tracers, truth_diffusivity_m2s,
                dt_s, "rk4", seed)
    log(f"twin: truth {truth.describe()}; forecast {fc.describe()} shifted {shift / np.timedelta64(1, 'D'):g} days; "
        f"{points} points x {starts} starts, {tracers} tracers")
    out = calibrate_twin(twin, k_values, before_k_m2s, log=log)
    out.update({"truth": str(truth_path), "forecast": str(forecast_path),
                "forecast_shift_days": float(shift / np.timedelta64(1, "D")), "box": list(map(float, box)),
                "points": points, "starts": starts, "tracers": tracers,
                "truth_diffusivity_m2s": truth_diffusivity_m2s,
                "start_times": [str(t_first + np.timedelta64(int(t), "s")) for t in t_starts]})
    return out


def write_calibration(result: dict, path) -> Path:
    """The fit as TOML: a ``[drift]`` table with the schedule (a scenario's ``[drift] diffusivity_from`` reads
    it, or it is pasted in), and the experiment that gave it in ``[calibration]``."""
    from tisearch.outputs.atomic import atomic_output

    f = result["fit"]
    lines = ["# tisearch calibrate: the diffusivity that makes the containment areas honest", "[drift]",
             f"diffusivity_schedule = {schedule_toml(result['schedule'])}", "", "[calibration]",
             f"k_m2s = {f['k_m2s']:.4g}  # the one K of all horizons ([drift] diffusivity_m2s)",
             f"truth = {result.get('truth', '')!r}".replace("'", '"'),
             f"forecast = {result.get('forecast', '')!r}".replace("'", '"'),
             f"forecast_shift_days = {result.get('forecast_shift_days', 0.0):g}",
             f"cases = {result['cases']}", f"horizons_days = {result['horizons_days']}",
             f"levels = {result['levels']}",
             f"k_by_horizon_m2s = [{', '.join(f'{k:.4g}' for k in f['k_by_horizon_m2s'])}]",
             f"at_edge = {str(f['at_edge']).lower()}",
             f"before_k_m2s = {result['before_k_m2s']:g}",
             "before = [" + ", ".join("[" + ", ".join(f"{x:.3f}" for x in r) + "]" for r in result["before"]) + "]",
             "after = [" + ", ".join("[" + ", ".join(f"{x:.3f}" for x in r) + "]" for r in result["after"]) + "]"]
    for key in ("after_by_horizon", "after_schedule"):
        if key in result:
            lines.append(f"{key} = [" + ", ".join(
                "[" + ", ".join(f"{x:.3f}" for x in r) + "]" for r in result[key]) + "]")
    path = Path(path)
    with atomic_output(path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    return path
