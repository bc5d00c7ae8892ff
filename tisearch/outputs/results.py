"""The results file: an xarray Dataset with CF attributes (layout in README, "results.nc").

Written through :func:`tisearch.outputs.cf.write_netcdf` (CF-1.8, atomic: an interrupted run
never leaves a half-written results.nc nor replaces a good one). The readers every output module
shares (:func:`open_results`, :func:`source`, :func:`ns`, :func:`text`) live here too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

SUCCESS_EVERY_S = 300.0


def _dt(t_ref, seconds) -> np.ndarray:
    s = np.asarray(seconds, dtype=np.float64)
    return np.datetime64(t_ref, "ns") + np.round(s * 1e9).astype("int64").astype("timedelta64[ns]")


def success_curve(det_abs: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Fraction of each realization's targets detected by each time: (R, T) from (R, M) detection times."""
    d = np.where(np.isnan(det_abs), np.inf, det_abs)
    d = np.sort(d, axis=1)
    out = np.empty((d.shape[0], times_s.size), np.float32)
    for r in range(d.shape[0]):
        out[r] = np.searchsorted(d[r], times_s, side="right") / d.shape[1]
    return out


def build_dataset(setup, meta: dict, runs: list, strategies, realizations, attrs: dict) -> xr.Dataset:
    """Assemble batches of :meth:`tisearch.search.engine.Simulation.run` output into one Dataset."""
    t_ref = meta["t_splash"]
    g = setup.grid
    wins = setup.windows
    t_first, t_last = wins[0].start_s - 3600.0, wins[-1].end_s + 3600.0
    times_s = np.arange(t_first, t_last + 1e-6, SUCCESS_EVERY_S)
    det = {name: np.concatenate([r["det_abs"][name] for r in runs], axis=0) for name in strategies}
    success = np.stack([success_curve(det[name], times_s) for name in strategies])
    det_time = np.stack([det[name] for name in strategies])
    det_dt = np.full(det_time.shape, np.datetime64("NaT"), dtype="datetime64[ns]")
    ok = ~np.isnan(det_time)
    det_dt[ok] = _dt(t_ref, det_time[ok])
    first = runs[0]
    tracks = np.stack([np.concatenate([r["tracks"][name] for r in runs], axis=0) for name in strategies])
    # (S, R, K, A, 2)
    A = tracks.shape[3]
    lon, lat = setup.plane.lonlat_grid(g)
    days = np.asarray([_dt(t_ref, w.start_s) for w in wins])
    ends = np.asarray([_dt(t_ref, w.end_s) for w in wins])
    day_p = np.stack([first["day_density"][w.day] for w in wins]).astype(np.float32)
    tracked = np.arange(first["target_x"].shape[0])
    effort = _effort_m2(setup, attrs.get("sweep_width_m"))
    ds = xr.Dataset(
        data_vars={
            "success": (("strategy", "realization", "time"), success,
                        {"long_name": "fraction of targets detected (cumulative POS estimate)", "units": "1"}),
            "detection_time": (("strategy", "realization", "target"), det_dt,
                               {"long_name": "time each target was detected (missing: never found)"}),
            "agent_x": (("strategy", "realization", "track_time", "agent"), tracks[..., 0],
                        {"long_name": "aircraft position, plane x", "units": "m"}),
            "agent_y": (("strategy", "realization", "track_time", "agent"), tracks[..., 1],
                        {"long_name": "aircraft position, plane y", "units": "m"}),
            "target_x": (("tracked", "target_time", "target"), first["target_x"],
                         {"long_name": "drifting target position, plane x", "units": "m"}),
            "target_y": (("tracked", "target_time", "target"), first["target_y"],
                         {"long_name": "drifting target position, plane y", "units": "m"}),
            "density": (("density_time", "y", "x"), first["density"],
                        {"long_name": "target probability density p", "units": "m-2"}),
            "density_day": (("day", "y", "x"), day_p,
                            {"long_name": "target probability density at the window start", "units": "m-2"}),
            "window_end": (("day",), ends, {"long_name": "end of the search window"}),
            "aircraft": (("day",), np.asarray([w.aircraft for w in wins], np.int32),
                         {"long_name": "aircraft searching that day", "units": "1"}),
            "effort": (("day",), effort,
                       {"long_name": "search effort of the window: sweep width x track length flown (area swept)",
                        "units": "m2"}),
            "reported_polygon": (("day",), np.asarray([first["reported"].get(w.day, "") for w in wins], object),
                                 {"long_name": "reported search area (WKT, plane metres)"}),
            "hull_polygon": (("day",), np.asarray([first["hull"].get(w.day, "") for w in wins], object),
                             {"long_name": "convex hull of the drifted density (WKT, plane metres)"}),
            "matched_polygon": (("day",), np.asarray([first["matched"].get(w.day, "") for w in wins], object),
                                {"long_name": "lawnmower-matched region (WKT, plane metres)"}),
        },
        coords={
            "strategy": ("strategy", np.asarray(list(strategies), dtype=str), {"long_name": "search strategy"}),
            "realization": ("realization", np.asarray(realizations, np.int32),
                            {"long_name": "Monte-Carlo realization number"}),
            "time": ("time", _dt(t_ref, times_s), {"long_name": "time of the success samples"}),
            "target": ("target", np.arange(det_time.shape[2], dtype=np.int32), {"long_name": "target number"}),
            "agent": ("agent", np.arange(A, dtype=np.int32), {"long_name": "aircraft number"}),
            "track_time": ("track_time", _dt(t_ref, first["track_t"]), {"long_name": "time of the aircraft positions"}),
            "tracked": ("tracked", np.asarray(realizations, np.int32)[tracked],
                        {"long_name": "realization whose drifting targets are stored"}),
            "target_time": ("target_time", _dt(t_ref, first["frame_t"]),
                            {"long_name": "time of the stored target positions"}),
            "density_time": ("density_time", _dt(t_ref, first["frame_t"]), {"long_name": "time of the densities"}),
            "day": ("day", days, {"long_name": "start of the search window"}),
            "x": ("x", g.x, {"standard_name": "projection_x_coordinate", "units": "m"}),
            "y": ("y", g.y, {"standard_name": "projection_y_coordinate", "units": "m"}),
            "lon": (("y", "x"), lon, {"standard_name": "longitude", "units": "degrees_east"}),
            "lat": (("y", "x"), lat, {"standard_name": "latitude", "units": "degrees_north"}),
        },
        attrs={"title": "tisearch search simulation", "Conventions": "CF-1.8", "crs_proj4": setup.plane.proj4,
               "dx_m": float(g.dx), "splash_polygon": setup.splash.wkt, "splash_time": str(t_ref),
               "sensor_radius_m": setup.radius_m, "detection_time_s": setup.t_detect_s,
               "speed_kmh": setup.speed_ms * 3.6, "seed": int(setup.seed),
               "sweep_width_m": float("nan") if attrs.get("sweep_width_m") is None else float(attrs["sweep_width_m"]),
               "realizations": int(len(realizations)), **attrs},
    )
    return ds


def _effort_m2(setup, sweep_width_m) -> np.ndarray:
    """Effort Z of each window (m2): sweep width x the track length the day's aircraft fly.

    Each aircraft flies the whole window at its speed (``aircraft_speeds_ms`` when the scenario
    sets them, else the common speed), or its own time on station (``aircraft_on_station_s``);
    NaN when the sweep width is not given.
    """
    w = float("nan") if sweep_width_m is None else float(sweep_width_m)
    speeds = getattr(setup, "aircraft_speeds_ms", None)
    on_station = getattr(setup, "aircraft_on_station_s", None)  # [[aircraft]]: each its own time on station
    out = []
    for win in setup.windows:
        n = int(win.aircraft)
        if on_station:
            v = np.resize(np.asarray(speeds or [setup.speed_ms], np.float64), n)
            out.append(w * float(np.sum(v * np.asarray([b - a for a, b in on_station[:n]], np.float64))))
            continue
        v = np.sum(np.resize(np.asarray(speeds, np.float64), n)) if speeds else n * float(setup.speed_ms)
        out.append(w * v * float(win.end_s - win.start_s))
    return np.asarray(out, np.float64)


def _station_s(setup) -> np.ndarray:
    """The aircraft's times on station summed over each window's aircraft (s), as :func:`_effort_m2` flies them."""
    on_station = getattr(setup, "aircraft_on_station_s", None)
    out = []
    for win in setup.windows:
        n = int(win.aircraft)
        if on_station:
            out.append(float(np.sum([b - a for a, b in on_station[:n]])))
        else:
            out.append(n * float(win.end_s - win.start_s))
    return np.asarray(out, np.float64)


def write_atomic(ds: xr.Dataset, path, history: str | None = None) -> Path:
    """Write a results Dataset to ``path`` as CF-1.8 NetCDF, atomically (see :mod:`tisearch.outputs.cf`)."""
    from tisearch.outputs.cf import write_netcdf

    return write_netcdf(ds, path, history)


def open_results(results) -> tuple[xr.Dataset, str, bool]:
    """(Dataset, source name, whether it was opened here) from a folder, a results.nc or a Dataset."""
    from tisearch.errors import InputError

    if isinstance(results, xr.Dataset):
        return results, source(results), False
    p = Path(results)
    if p.is_dir():
        p = p / "results.nc"
    if not p.is_file():
        raise InputError(str(p), "results.nc", "an existing results file", "no such file")
    try:
        ds = xr.open_dataset(p)
    except (OSError, ValueError) as e:
        raise InputError(str(p), "results.nc", "a NetCDF results file", type(e).__name__) from e
    return ds, str(p), True


def source(ds) -> str:
    """The file a Dataset was read from, for error messages ("results" when built in memory)."""
    return str(ds.encoding.get("source", "results")) if isinstance(ds, xr.Dataset) else str(ds)


def ns(values) -> np.ndarray:
    """Datetimes as int64 nanoseconds since 1970 (NaT: the int64 minimum)."""
    return np.asarray(values).astype("datetime64[ns]").astype(np.int64)


def text(v) -> str:
    """A string value as read back (str, bytes or a missing value) as str."""
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    return v.decode() if isinstance(v, bytes) else str(v)
