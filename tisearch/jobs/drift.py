"""The drift analyst's jobs: drift a scenario's splash area, or a list of sightings.

Outputs are written atomically (temporary file, then rename).
"""

from __future__ import annotations

import csv
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import xarray as xr

from tisearch import __version__, backend
from tisearch.errors import InputError
from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import EARTH_RADIUS_M, Grid, Plane
from tisearch.search.drift import Drifter, Particles, density


def _atomic_netcdf(ds: xr.Dataset, path: Path, history: str | None = None) -> Path:
    from tisearch.outputs.cf import write_netcdf

    return write_netcdf(ds, path, history)


def _seconds(t, t_ref) -> float:
    return float((np.datetime64(t, "ns") - np.datetime64(t_ref, "ns")) / np.timedelta64(1, "s"))


def drift_scenario(scenario, until, out_dir, grid_cells: int = 400, log=print) -> dict:
    """Drift the scenario's splash tracers to ``until``; write density.nc and density.png in out_dir (the returned
    dict has the tracers' ``lonlat`` at ``until`` too).

    The tracers drift as the search's do: current, plus the scenario's leeway in its [wind] and
    its diffusivity when it has them. With ``[[hypotheses]]`` they are the search's tracers (the
    mixture prior's, every cloud drifted to the splash time, with the same leeway streams), and
    their state changes (``[[hypotheses.transitions]]``) apply as the search applies them.
    """
    from tisearch.config.assemble import drift_forcing, first_release, prepare_drift
    from tisearch.search import transitions
    from tisearch.search.drift import leeway_streams
    from tisearch.search.forcing import drifter_for
    from tisearch.search.seeding import halton_in_polygon  # scipy.stats: seconds of import the points drift skips

    plane, flow, splash, currents, t_splash = prepare_drift(scenario, until, ensemble=True)
    # a forcing ensemble: each member's share of the tracers through its own flow (tisearch.search.forcing)
    flow, wind, leeway, jibe, members = drift_forcing(scenario, plane, flow, currents, t_splash, until,
                                                      t_open=first_release(scenario))
    if scenario.hypotheses:
        from tisearch.config.assemble import mixture_seeding
        from tisearch.search.engine import TRACER_LEEWAY_STREAM
        from tisearch.search.seeding import realization_rng

        xy, release, _, leeway, jibe = mixture_seeding(scenario, plane, flow, wind, leeway, jibe, members)
        rng = realization_rng(scenario.ensemble.seed, 0, TRACER_LEEWAY_STREAM)  # the engine's tracer streams
    else:
        xy, rng = halton_in_polygon(splash, scenario.drift.tracers), np.random.default_rng(scenario.ensemble.seed)
        release = None
    streams = leeway_streams(xy.shape[0], leeway, rng)
    tr = transitions.attach_for(Particles(xy[:, 0], xy[:, 1], release_s=release, **streams), leeway, xy.shape[0])
    dr = drifter_for(flow, members, scenario.drift.method, scenario.drift.dt_s, scenario.drift.tolerance_m, wind=wind,
                     diffusivity_m2s=scenario.drift.diffusivity, jibe_per_hour=jibe)
    t1 = _seconds(until, t_splash)
    for a, b in transitions.pieces([tr], 0.0, t1, scenario.drift.dt_s):  # one piece without state changes
        dr.advance(tr, a, b)
    out = _write_density(scenario, tr, plane, splash, currents, until, t_splash, out_dir, grid_cells,
                         f"tisearch drift {scenario.name} --until {until}", log)
    out["lonlat"] = plane.inverse(tr.x, tr.y)  # the tracers at ``until`` (deg)
    return out


BACKWARD_STREAM = 60  # realization_rng stream (realization 0, one per find from here) of the finds' clouds


def drift_scenario_backward(scenario, until, out_dir, grid_cells: int = 400, log=print) -> dict:
    """Drift the scenario's sightings and debris finds back to ``until``; write density.nc and density.png.

    Every ``[[hypotheses.finds]]`` of its ``kind = "sightings"`` hypotheses is a cloud of the scenario's
    tracers (``drift.tracers``, split equally among the finds): a circular normal of the find's ``error_km``
    about its position (quasi-random, as a datum's), with its object's leeway (the find's ``object``, else
    its hypothesis', else ``[targets]``'s). The clouds drift backward in time (current and leeway reversed,
    the random walk spreading as forward, :meth:`tisearch.search.drift.Drifter.advance`), each from its
    own time: the latest first, the others joining as the drift reaches their times; the random walk is
    ``drift.diffusivity_m2s``'s (a diffusivity schedule by age is a forward drift's). The outputs are
    :func:`drift_scenario`'s, the density where the finds may have come from at ``until``; the returned dict
    has the tracers' ``lonlat`` at ``until`` too.
    """
    import shapely

    from tisearch.config.assemble import drift_grid_for, open_scenario_currents, scenario_wind
    from tisearch.config.hypotheses import components
    from tisearch.ocean.leeway import JIBE_PER_HOUR
    from tisearch.search.drift import leeway_streams
    from tisearch.search.prior import Component, apportion, radical_inverse
    from tisearch.search.seeding import realization_rng

    sc, t_ref = scenario, np.datetime64(until, "ns")
    finds = [(i, k, f) for i, h in enumerate(sc.hypotheses) if h.kind == "sightings" for k, f in enumerate(h.finds)]
    if not finds:
        raise InputError(sc.path, "hypotheses", "a kind = \"sightings\" hypothesis with [[hypotheses.finds]] "
                         "(drift SCENARIO --backward drifts the finds back)", got="no finds")
    if sc.drift.method == "rk45":
        raise InputError(sc.path, "drift.method", "euler or rk4 with --backward", got="rk45")
    first = min(f.time for _, _, f in finds)
    if not t_ref < first:
        raise InputError("--until", "until", f"a time before the earliest find ({str(np.datetime64(first, 's'))}Z) "
                         "with --backward", got=str(until))
    t_last = max(f.time for _, _, f in finds)
    allp = np.concatenate([np.asarray(p, float) for p in sc.all_polygons_lonlat()])
    plane = Plane.around(allp[:, 0], allp[:, 1])
    currents = open_scenario_currents(sc, t_ref, t_last)
    flow = FlowField.from_currents(currents, plane, drift_grid_for(currents, plane), t_ref,
                                   dtype=backend.current().dtype)
    wind, draw, jibe = scenario_wind(sc, plane, flow, currents, t_ref, t_last, t_open=t_ref)
    if any(h.object is not None for h in sc.hypotheses):
        jibe = JIBE_PER_HOUR
    fbox = shapely.box(*flow.grid.bounds())
    comps = components(sc.hypotheses, sc.splash.time, None, draw)
    clouds = []
    for j, ((i, k, f), m) in enumerate(zip(finds, apportion([1.0] * len(finds), sc.drift.tracers), strict=True)):
        x, y = plane.forward(np.array([f.lon_deg]), np.array([f.lat_deg]))
        if not fbox.contains(shapely.Point(float(x[0]), float(y[0]))):
            raise InputError(sc.path, f"hypotheses[{i}].finds[{k}].lon_deg", "a find inside the currents' coverage",
                             got=f"{f.lon_deg:.3f},{f.lat_deg:.3f} outside " + currents.describe())
        lon0, lat0, t_s, sigma_m, leeway = comps[i].finds[k]
        idx = np.arange(1, int(m) + 1)
        lon, lat, _ = Component("datum", 1.0, lon=lon0, lat=lat0, sigma_major_m=sigma_m,
                                sigma_minor_m=sigma_m).place(radical_inverse(idx, 2), radical_inverse(idx, 3))
        cx, cy = plane.forward(lon, lat)
        streams = leeway_streams(int(m), leeway, realization_rng(sc.ensemble.seed, 0, BACKWARD_STREAM + j))
        clouds.append((_seconds(f.time, t_ref), np.stack([cx, cy], axis=1), streams))
    tr = _drift_back(clouds, Drifter(flow, sc.drift.method, sc.drift.dt_s, sc.drift.tolerance_m, wind=wind,
                                     diffusivity_m2s=sc.drift.diffusivity, jibe_per_hour=jibe))
    splash = plane.polygon_to_plane(np.asarray(sc.splash.polygon, float))
    out = _write_density(sc, tr, plane, splash, currents, until, sc.splash.time, out_dir, grid_cells,
                         f"tisearch drift {sc.name} --until {until} --backward", log,
                         extra={"direction": "backward", "finds": len(finds)})
    out["lonlat"] = plane.inverse(tr.x, tr.y)  # the tracers at ``until``, the finds' clouds in order (deg)
    return out


def _drift_back(clouds, drifter) -> Particles:
    """The clouds ((t_s, xy (m, 2), streams), t_s > 0 the time of each, s since the end) drifted back to t = 0 as
    one set of particles in the clouds' order: the latest first, each joining when the drift reaches its time."""
    order = sorted(range(len(clouds)), key=lambda j: -clouds[j][0])
    xy = np.concatenate([c[1] for c in clouds])
    streams = {k: np.concatenate([c[2][k] for c in clouds]) for k in ("coef", "sign", "key")}
    start = np.cumsum([0] + [c[1].shape[0] for c in clouds])
    state = np.zeros(xy.shape[0], np.int8)
    steps = 0
    times = [clouds[j][0] for j in order] + [0.0]
    for n in range(len(order)):
        if times[n] <= times[n + 1]:
            continue
        idx = np.concatenate([np.arange(start[jj], start[jj + 1]) for jj in order[: n + 1]])
        p = Particles(xy[idx, 0], xy[idx, 1], state=state[idx], coef=streams["coef"][idx],
                      sign=streams["sign"][idx], key=streams["key"][idx], steps=steps)
        drifter.advance(p, times[n], times[n + 1])
        steps = p.steps
        xy[idx, 0], xy[idx, 1], state[idx], streams["sign"][idx] = p.x, p.y, p.state, p.sign
    return Particles(xy[:, 0], xy[:, 1], state=state, **streams)


def _write_density(scenario, tr, plane, splash, currents, until, t_splash, out_dir, grid_cells: int, history: str,
                   log, extra: dict | None = None) -> dict:
    """density.nc and density.png in out_dir of the tracers ``tr`` at ``until``, on a grid covering them and
    ``splash`` (a polygon on ``plane``) with 50 km about; ``extra``: more global attributes."""
    keep = tr.state != 2
    b = (tr.x[keep].min(), tr.y[keep].min(), tr.x[keep].max(), tr.y[keep].max()) if keep.any() else splash.bounds
    b = np.asarray(b)
    b = (min(b[0], splash.bounds[0]) - 50e3, min(b[1], splash.bounds[1]) - 50e3,
         max(b[2], splash.bounds[2]) + 50e3, max(b[3], splash.bounds[3]) + 50e3)
    grid = Grid.covering(b, grid_cells)
    p = density(tr, grid, tr.n)
    lon, lat = plane.lonlat_grid(grid)
    counts = tr.counts()
    info = backend.current()
    ds = xr.Dataset(
        {"density": (("time", "y", "x"), p.astype(np.float32)[None],
                     {"long_name": "tracer probability density", "units": "m-2"})},
        coords={"time": ("time", [np.datetime64(until, "ns")], {"long_name": "time of the drifted density"}),
                "x": ("x", grid.x, {"standard_name": "projection_x_coordinate", "units": "m"}),
                "y": ("y", grid.y, {"standard_name": "projection_y_coordinate", "units": "m"}),
                "lon": (("y", "x"), lon, {"standard_name": "longitude", "units": "degrees_east"}),
                "lat": (("y", "x"), lat, {"standard_name": "latitude", "units": "degrees_north"})},
        attrs={"Conventions": "CF-1.8", "title": f"drifted density of {scenario.name}",
               "time": str(np.datetime64(until, "s")), "splash_time": str(t_splash),
               "crs_proj4": plane.proj4, "splash_polygon": splash.wkt, "tracers": tr.n,
               "tracers_adrift": counts["adrift"], "tracers_beached": counts["beached"],
               "tracers_outside": counts["outside"], "method": scenario.drift.method,
               "dt_s": scenario.drift.dt_s, "currents": currents.describe(),
               "backend": info.label, "precision": info.precision,
               "tisearch_version": __version__, **(extra or {})},
    )
    out_dir = Path(out_dir)
    nc = _atomic_netcdf(ds, out_dir / "density.nc", history=history)
    from tisearch.outputs.figures import plot_drift_density

    png = plot_drift_density(ds, out_dir / "density.png")
    log(f"drifted {tr.n} tracers to {np.datetime64(until, 's')}: {counts}; wrote {nc} and {png}")
    return {"density": nc, "png": png, "counts": counts}


TIME_BLOCK = 24  # output times per chunk of the trajectory file (and per block its writer thread takes)


def read_points(path) -> np.ndarray:
    """lon, lat points (N, 2) from a CSV with a header naming lon/longitude and lat/latitude columns."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "file", "an existing CSV file of lon,lat points")
    with open(path, newline="") as f:
        first = next(csv.reader(f), None)
    if first is None:
        raise InputError(path, "header", "a header with lon and lat columns", got="an empty file")
    head = [h.strip().lower() for h in first]
    try:
        ilon = next(i for i, h in enumerate(head) if h in ("lon", "longitude", "lon_deg"))
        ilat = next(i for i, h in enumerate(head) if h in ("lat", "latitude", "lat_deg"))
    except StopIteration:
        raise InputError(path, "header", "columns named lon and lat", got=",".join(first)) from None
    fast = _points_fast(path, ilon, ilat)
    if fast is not None:
        return fast
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    pts = []  # the row by row reading, which names the first bad line
    for n, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            lon, lat = float(row[ilon]), float(row[ilat])
        except (ValueError, IndexError):
            raise InputError(path, f"line {n}", "numeric lon and lat", got=",".join(row)) from None
        if not (-90 <= lat <= 90):
            raise InputError(path, f"line {n}: lat", "a latitude in -90..90", got=lat)
        if not (-180 <= lon <= 360):  # NaN fails this too
            raise InputError(path, f"line {n}: lon", "a longitude in -180..360", got=lon)
        pts.append((lon, lat))
    if not pts:
        raise InputError(path, "rows", "at least one lon,lat point")
    return np.asarray(pts)


def _points_fast(path, ilon: int, ilat: int) -> np.ndarray | None:
    """The points of a well-formed CSV (every row numeric, in range) by numpy's parser; None otherwise.

    numpy's C parser reads 1e5 rows in a few hundredths of a second where the row by row loop of
    :func:`read_points` takes about a second; its numbers are Python's ``float`` of the same text
    (both correctly rounded). Anything it does not read cleanly, or a value out of range, goes back to the
    loop, which says which line is wrong.
    """
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # "input contained no data" and the like: the loop's business
            a = np.loadtxt(path, delimiter=",", skiprows=1, usecols=(ilon, ilat), ndmin=2, dtype=np.float64,
                           quotechar='"', comments=None)
    except (ValueError, IndexError, UserWarning):
        return None
    if a.shape[0] == 0 or a.shape[1] != 2:
        return None
    lon, lat = a[:, 0], a[:, 1]
    if not (np.all((lat >= -90) & (lat <= 90)) and np.all((lon >= -180) & (lon <= 360))):
        return None
    return np.ascontiguousarray(a)


@contextmanager
def _read_chunk_cache(size_bytes: int = 8 << 20):
    """Files opened inside get an HDF5 chunk cache of ``size_bytes`` per variable (restored after).

    The drift reads each snapshot once (two at a time); netCDF's default cache (64 MiB per
    variable) would keep the chunks read, and the memory would grow with the drift's length until
    it is full. A few MiB still
    hold the chunks of files chunked along time, which several snapshots share.
    """
    import netCDF4

    cache = netCDF4.get_chunk_cache()
    netCDF4.set_chunk_cache(int(size_bytes), 61, 1.0)
    try:
        yield
    finally:
        netCDF4.set_chunk_cache(*cache)


def plane_to_lonlat(plane: Plane, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Plane metres -> (lon, lat) degrees: the closed-form inverse spherical LAEA, vectorised.

    The formulas of the drift kernel's ``to_sphere`` (Snyder 1987 eq. 24-2, 25-1, 25-3 with
    s = rho / 2R, so the centre needs no special case), in float64 numpy: the same numbers as
    ``plane.inverse`` (pyproj) to ~1e-12 degree without pyproj's per-call transform, because the drift
    converts every particle at every output time.

    Parameters
    ----------
    plane : Plane
        The search plane (its centre lon0, lat0; sphere of radius EARTH_RADIUS_M).
    x, y : array_like
        Positions on the plane (m).

    Returns
    -------
    (ndarray, ndarray)
        Longitude (degrees east, lon0 - 180 .. lon0 + 180) and latitude (degrees north), float64.
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    r = EARTH_RADIUS_M
    phi0 = np.radians(plane.lat0)
    sp0, cp0 = np.sin(phi0), np.cos(phi0)
    s2 = (x * x + y * y) * (1.0 / (4.0 * r * r))
    q = np.sqrt(np.maximum(1.0 - s2, 0.0)) * (1.0 / r)
    cc = 1.0 - 2.0 * s2
    yq = y * q
    lat = np.degrees(np.arcsin(np.clip(cc * sp0 + yq * cp0, -1.0, 1.0)))
    lon = plane.lon0 + np.degrees(np.arctan2(x * q, cp0 * cc - yq * sp0))
    return lon, lat


def output_interval(dt_s: float, output_every_s: float | None = None) -> float:
    """The output interval (s): ``output_every_s`` checked, or the default.

    Default (None): one hour, or the first multiple of ``dt_s`` above it when ``dt_s`` does not
    divide an hour (a step of 7200 s alone is not an error). A given interval must be a positive
    multiple of ``dt_s`` (any positive interval when ``dt_s`` is 0): else an InputError.
    """
    if output_every_s is None:
        return 3600.0 if dt_s <= 0 else float(dt_s * np.ceil(3600.0 / dt_s - 1e-9))
    ratio = output_every_s / dt_s if dt_s > 0 else 1.0
    if not (np.isfinite(output_every_s) and output_every_s > 0 and abs(ratio - round(ratio)) <= 1e-9 * ratio):
        raise InputError("--output-every", "output-every", f"a positive multiple of --dt ({dt_s:g} s)",
                         got=f"{output_every_s:g}")
    return float(output_every_s)


def output_times(total_s: float, every_s: float) -> np.ndarray:
    """Output times (s from the start): 0, every, 2 every, ... and the end itself.

    The end is always an output time (a drift whose length is not a multiple of the interval ends
    with a shorter one), so a reader's last column is the position at ``--until``.
    """
    if total_s <= 0:
        return np.zeros(1)
    k = int(np.ceil(total_s / every_s - 1e-9))
    return np.minimum(np.arange(k + 1) * float(every_s), float(total_s))


def drift_points(currents_path, points_csv, start, until, out_path, dt_s: float = 3600.0,
                 method: str = "rk4", margin_deg: float = 5.0, log=print, wind_path=None, windage=None,
                 leeway_class=None, diffusivity_m2s: float = 0.0, seed: int = 0,
                 output_every_s: float | None = None, backward: bool = False) -> Path:
    """Drift lon/lat points from ``start`` to ``until``; write a CF trajectory NetCDF (OpenDrift's layout).

    Drift = current + leeway + diffusion: with ``wind_path`` (10 m wind, read on its own grid and
    times), each point drifts with a simple ``windage`` (fraction of the wind, downwind) or the
    coefficients it draws from ``leeway_class``; ``diffusivity_m2s`` (m^2/s) adds a random walk.
    ``seed`` makes the draws and the walk reproducible.

    ``dt_s`` (s) is the integration step (0: nothing moves; rk45: its first step); positions are
    written every ``output_every_s`` (s, a positive multiple of ``dt_s``, as OpenDrift's
    ``time_step_output``; None: see :func:`output_interval`) and at ``until``, streamed to the file as the drift goes
    (:class:`tisearch.outputs.trajectories.TrajectoryStream`): memory does not grow with the drift's
    length, and the file appears only when the drift is done.

    ``backward``: ``until`` is before ``start`` and the points drift backward in time (fixed-step methods,
    :meth:`tisearch.search.drift.Drifter.advance`): current and leeway reversed, the random walk
    spreading as forward (where the points may have come from); outputs at decreasing times.
    """
    pts = read_points(points_csv)
    t0, t1 = np.datetime64(start, "ns"), np.datetime64(until, "ns")
    output_every_s, draw, jibe = _check_drift_options(start, until, t0, t1, backward, method, dt_s, output_every_s,
                                                      diffusivity_m2s, wind_path, leeway_class, windage)
    lo, hi = min(t0, t1), max(t0, t1)  # the currents' and wind's span
    cur, plane, flow, wind, info = _open_fields(currents_path, wind_path, pts, points_csv, margin_deg, lo, hi, t0)
    x, y = plane.forward(pts[:, 0], pts[:, 1])
    _check_inside(pts, cur, points_csv)
    total = abs(_seconds(t1, t0))
    times = output_times(total, output_every_s) * (-1.0 if backward else 1.0)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x1EE3A7]))
    coef, sign = draw(x.size, rng) if draw is not None else (None, None)
    part = Particles(x, y, coef=coef, sign=sign, key=rng.integers(0, 2**32, x.size, dtype=np.uint32))
    dr = Drifter(flow, method, dt_s if dt_s > 0 else max(total, 1.0), wind=wind, diffusivity_m2s=diffusivity_m2s,
                 jibe_per_hour=jibe)
    tt = t0 + (times * 1e9).astype("int64").astype("timedelta64[ns]")
    attrs = {"currents": cur.describe(), "method": method, "dt_s": float(dt_s), "output_every_s": float(output_every_s),
             "backend": info.label, "precision": info.precision, "tisearch_version": __version__}
    history = (f"tisearch drift --currents {currents_path} --points {points_csv} --start {start} --until {until} "
               f"--dt {dt_s:g} --output-every {output_every_s:g} --method {method}"
               + (" --backward" if backward else ""))
    t_drift, t_out = _write_trajectories(out_path, pts, part, dr, (flow, wind), plane, times, tt, dt_s, attrs,
                                         history)
    # where the time went, for whoever times the command (the first drift interval includes Taichi's compilation)
    log(f"drifted {part.n} points {start} -> {until}: {part.counts()}; wrote {out_path} "
        f"(drift {t_drift:.1f} s, output {t_out:.1f} s)")
    return Path(out_path)


def _check_drift_options(start, until, t0, t1, backward: bool, method: str, dt_s: float, output_every_s,
                         diffusivity_m2s: float, wind_path, leeway_class, windage):
    """Check the options of `drift_points` against each other; `InputError` naming the first wrong one.

    Returns
    -------
    output_every_s : float
        The output interval (s), from :func:`output_interval`.
    draw, jibe
        The leeway drawer and its jibes per hour, from `tisearch.config.assemble.leeway_drawer`
        (``draw`` None without windage or a leeway class).
    """
    from tisearch.config.assemble import leeway_drawer

    if backward and not t1 < t0:
        raise InputError("--until", "until", f"a time before --start {start} (--backward)", got=str(until))
    if backward and method == "rk45":
        raise InputError("--method", "method", "euler or rk4 with --backward", got="rk45")
    if t1 < t0 and not backward:
        raise InputError("--until", "until", f"a time not before --start {start} (or --backward)", got=str(until))
    if not dt_s >= 0:
        raise InputError("--dt", "dt", "a step of 0 s or more", got=dt_s)
    output_every_s = output_interval(dt_s, output_every_s)
    if not diffusivity_m2s >= 0:
        raise InputError("--diffusivity", "diffusivity", "a horizontal diffusivity >= 0 m2/s", got=diffusivity_m2s)
    draw, jibe = leeway_drawer(leeway_class, windage, where="--leeway-class" if leeway_class else "--windage")
    if draw is not None and wind_path is None:
        raise InputError("--wind", "wind", "a 10 m wind file for --windage / --leeway-class", got="none")
    if method == "rk45" and (wind_path is not None or diffusivity_m2s > 0):
        raise InputError("--method", "method", "euler or rk4 with wind or diffusion", got="rk45")
    return output_every_s, draw, jibe


def _open_fields(currents_path, wind_path, pts: np.ndarray, points_csv, margin_deg: float, lo, hi, t0):
    """The currents (and wind) over the points' box widened by ``margin_deg`` (degrees) and the times
    ``lo`` to ``hi``, on the drift grid of a plane around the points.

    Returns
    -------
    cur, plane, flow, wind, info
        The opened currents, the plane, the current and wind `FlowField` (``wind`` None without
        ``wind_path``) with times from ``t0``, and the backend's `backend.current()`.
    """
    from tisearch.config.assemble import clipped_box, drift_grid_for, open_wind_for
    from tisearch.ocean.currents import open_currents, validate_currents

    box = clipped_box(pts[:, 0], pts[:, 1], margin_deg, points_csv, "lon/lat")
    with _read_chunk_cache():
        cur = open_currents(currents_path, box=box, time_range=(lo, hi))  # opened once, coverage checked there
    validate_currents(cur)  # the velocities themselves: an all-NaN file, wrong units
    plane = Plane.around(pts[:, 0], pts[:, 1])
    grid = drift_grid_for(cur, plane)
    info = backend.current()
    flow = FlowField.from_currents(cur, plane, grid, t0, dtype=info.dtype)
    wind = None
    if wind_path is not None:
        with _read_chunk_cache():
            wind_file = open_wind_for(wind_path, cur, lo, hi)
        wind = FlowField.from_currents(wind_file, plane, grid, t0, dtype=info.dtype)
    return cur, plane, flow, wind, info


def _check_inside(pts: np.ndarray, cur, points_csv) -> None:
    """`InputError` naming the first point (lon, lat degrees) outside the band the currents' nodes span."""
    # the drift samples the currents on their own nodes: a point must lie in the band they span
    lon_pt = np.mod(pts[:, 0] - cur.lon[0], 360.0) + cur.lon[0]
    inside = (lon_pt <= cur.lon[-1]) & (pts[:, 1] >= cur.lat[0]) & (pts[:, 1] <= cur.lat[-1])
    if not inside.all():
        bad = int(np.flatnonzero(~inside)[0])
        raise InputError(points_csv, f"point {bad + 1}", "points inside the currents' coverage",
                         got=f"{pts[bad, 0]:.3f},{pts[bad, 1]:.3f}")


def _write_trajectories(out_path, pts: np.ndarray, part, dr, fields: tuple, plane, times: np.ndarray, tt: np.ndarray,
                        dt_s: float, attrs: dict, history: str) -> tuple[float, float]:
    """Drift ``part`` through ``times`` (s from the start, at ``tt``) and stream every output to ``out_path``.

    ``fields`` (current, wind or None) are read ahead a block at a time; ``dt_s`` (s) 0: nothing moves.

    Returns
    -------
    t_drift, t_out : float
        Wall time (s) in the drift and in the rest (reading ahead, writing).
    """
    from tisearch.outputs.trajectories import TrajectoryStream

    flow, wind = fields
    end = {"standard_name": "longitude", "long_name": "longitude at the end", "units": "degrees_east"}
    ends = {"end_lon": end, "end_lat": {**end, "standard_name": "latitude", "long_name": "latitude at the end",
                                        "units": "degrees_north"}}
    t_drift = 0.0
    t_start = time.perf_counter()
    def read_ahead(k):  # the next block's currents (and wind), read before the writer takes xarray's lock
        k1 = min(k + TIME_BLOCK, times.size - 1)
        for f in (flow, wind):
            if f is not None:
                f.prefetch(min(times[k - 1], times[k1]), max(times[k - 1], times[k1]))

    with TrajectoryStream(out_path, part.n, tt, "tisearch drift of points", attrs, history, ends,
                          time_block=TIME_BLOCK, before_block=read_ahead if dt_s > 0 else None) as out:
        lon, lat = pts[:, 0], pts[:, 1]
        out.write(lon, lat, part.state)
        # fixed steps on the currents' own grid stay on the sphere between outputs: no projection per output
        sphere = dr.method != "rk45" and flow.nodes.geo
        if sphere:
            dr.put_on_sphere(part, pts[:, 0], pts[:, 1])
        if dt_s > 0:
            # every output time of a snapshot interval in one launch (Drifter.advance_recording)
            steps = dr.advance_recording(part, times, on_sphere=sphere)
            while True:
                t = time.perf_counter()
                got = next(steps, None)
                t_drift += time.perf_counter() - t
                if got is None:
                    break
                _, a, b, state = got
                lon, lat = dr.lonlat_of(a, b) if sphere else plane_to_lonlat(plane, a, b)
                out.write(lon, lat, state)
        else:  # dt = 0: nothing moves
            for _ in range(1, times.size):
                out.write(lon, lat, part.state)
        lon = np.where(lon > 180, lon - 360, lon)
        out.set("end_lon", lon)
        out.set("end_lat", lat)
    return t_drift, time.perf_counter() - t_start - t_drift
