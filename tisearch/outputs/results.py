"""The results file: an xarray Dataset with CF attributes (layout in README, "results.nc").

Written atomically: to a temporary file in the output folder, then renamed, so an
interrupted run never leaves a half-written results.nc (nor replaces a good one).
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
    ds = xr.Dataset(
        data_vars={
            "success": (("strategy", "realization", "time"), success,
                        {"long_name": "fraction of targets detected (cumulative POS estimate)", "units": "1"}),
            "detection_time": (("strategy", "realization", "target"), det_dt,
                               {"long_name": "time each target was detected (NaT: never)"}),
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
            "reported_polygon": (("day",), np.asarray([first["reported"].get(w.day, "") for w in wins], object),
                                 {"long_name": "reported search area (WKT, plane metres)"}),
            "hull_polygon": (("day",), np.asarray([first["hull"].get(w.day, "") for w in wins], object),
                             {"long_name": "convex hull of the drifted density (WKT, plane metres)"}),
            "matched_polygon": (("day",), np.asarray([first["matched"].get(w.day, "") for w in wins], object),
                                {"long_name": "lawnmower-matched region (WKT, plane metres)"}),
        },
        coords={
            "strategy": ("strategy", np.asarray(list(strategies), dtype=object)),
            "realization": ("realization", np.asarray(realizations, np.int32)),
            "time": ("time", _dt(t_ref, times_s)),
            "target": ("target", np.arange(det_time.shape[2], dtype=np.int32)),
            "agent": ("agent", np.arange(A, dtype=np.int32)),
            "track_time": ("track_time", _dt(t_ref, first["track_t"])),
            "tracked": ("tracked", np.asarray(realizations, np.int32)[tracked]),
            "target_time": ("target_time", _dt(t_ref, first["frame_t"])),
            "density_time": ("density_time", _dt(t_ref, first["frame_t"])),
            "day": ("day", days),
            "x": ("x", g.x, {"standard_name": "projection_x_coordinate", "units": "m"}),
            "y": ("y", g.y, {"standard_name": "projection_y_coordinate", "units": "m"}),
            "lon": (("y", "x"), lon, {"standard_name": "longitude", "units": "degrees_east"}),
            "lat": (("y", "x"), lat, {"standard_name": "latitude", "units": "degrees_north"}),
        },
        attrs={"title": "tisearch search simulation", "Conventions": "CF-1.8", "crs_proj4": setup.plane.proj4,
               "dx_m": float(g.dx), "splash_polygon": setup.splash.wkt, "splash_time": str(t_ref),
               "sensor_radius_m": setup.radius_m, "detection_time_s": setup.t_detect_s,
               "speed_kmh": setup.speed_ms * 3.6, "seed": int(setup.seed),
               "realizations": int(len(realizations)), **attrs},
    )
    return ds


def write_atomic(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` (NetCDF4, compressed) via a temporary file and a rename."""
    from tisearch.outputs.atomic import atomic_output

    enc = {name: {"zlib": True, "complevel": 3} for name, var in ds.data_vars.items() if var.dtype.kind == "f"}
    with atomic_output(path, ".nc") as tmp:
        ds.to_netcdf(tmp, encoding=enc)
    return Path(path)


def open_results(path) -> xr.Dataset:
    """Open a results.nc (or the results.nc inside a folder)."""
    from tisearch.errors import InputError

    p = Path(path)
    if p.is_dir():
        p = p / "results.nc"
    if not p.exists():
        raise InputError(p, "file", "a results.nc written by `tisearch run`")
    return xr.open_dataset(p)
