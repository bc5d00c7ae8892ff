"""CF trajectory files in lon/lat, in OpenDrift's layout (which trajan and OpenDrift's tools read).

Layout: ``lon`` and ``lat`` (degrees, NaN where there is no position) with dimensions
``(trajectory, time)``, a 1-D ``time`` coordinate, a ``trajectory`` coordinate with
``cf_role = "trajectory_id"`` and the global ``featureType = "trajectory"``: CF's "orthogonal
multidimensional array" representation of trajectories (CF-1.8 section 9.3.1).

:func:`trajectory_dataset` builds one; :func:`run_trajectories` turns a results file's drifting
targets and aircraft (plane metres) into two; :func:`write_run_trajectories` writes them beside
results.nc as ``targets.nc`` and ``aircraft.nc``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from pyproj import Transformer

from tisearch.outputs.cf import write_netcdf


def trajectory_dataset(lon, lat, time, title: str, per_trajectory: dict | None = None,
                       attrs: dict | None = None) -> xr.Dataset:
    """An OpenDrift-layout trajectory Dataset.

    Parameters
    ----------
    lon, lat : array_like, shape (N, T)
        Positions (degrees east, -180..180, and degrees north); NaN where there is none.
    time : array of datetime64, shape (T,)
        Times of the columns (UTC).
    title : str
        The ``title`` attribute.
    per_trajectory : dict, optional
        Name to ``(values of shape (N,), attrs)``: variables along ``trajectory``.
    attrs : dict, optional
        More global attributes.

    Returns
    -------
    xarray.Dataset
    """
    lon = np.asarray(lon, np.float64)
    lon = np.where(lon > 180.0, lon - 360.0, lon)
    data = {
        "lon": (("trajectory", "time"), lon.astype(np.float32),
                {"standard_name": "longitude", "long_name": "longitude", "units": "degrees_east"}),
        "lat": (("trajectory", "time"), np.asarray(lat, np.float32),
                {"standard_name": "latitude", "long_name": "latitude", "units": "degrees_north"}),
    }
    for name, (values, a) in (per_trajectory or {}).items():
        data[name] = (("trajectory",), np.asarray(values), dict(a))
    n = lon.shape[0]
    return xr.Dataset(
        data,
        coords={"trajectory": ("trajectory", np.arange(1, n + 1, dtype=np.int32),
                               {"cf_role": "trajectory_id", "long_name": "trajectory number"}),
                "time": ("time", np.asarray(time).astype("datetime64[ns]"), {"long_name": "time"})},
        attrs={"Conventions": "CF-1.8", "featureType": "trajectory", "title": title, **(attrs or {})},
    )


def run_trajectories(ds: xr.Dataset) -> dict[str, xr.Dataset]:
    """The drifting targets and the aircraft of a results file's tracked realizations, in lon/lat.

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset (``crs_proj4``, ``target_x``/``target_y``, ``agent_x``/``agent_y``).

    Returns
    -------
    dict
        ``{"targets": Dataset, "aircraft": Dataset}``. Targets: one trajectory per (tracked
        realization, target), with ``realization`` and ``target`` along ``trajectory``. Aircraft:
        one per (strategy, tracked realization, aircraft), NaN while it is not flying, with
        ``strategy``, ``realization`` and ``agent`` along ``trajectory``.
    """
    inv = Transformer.from_crs(str(ds.attrs["crs_proj4"]), "EPSG:4326", always_xy=True)
    common = {k: ds.attrs[k] for k in ("scenario", "splash_time", "seed", "tisearch_version") if k in ds.attrs}
    tracked = np.asarray(ds["tracked"].values, np.int32)
    tx = np.asarray(ds["target_x"].values, np.float64)  # (tracked, time, target)
    ty = np.asarray(ds["target_y"].values, np.float64)
    nk, nt, nm = tx.shape
    lon, lat = inv.transform(tx.transpose(0, 2, 1).reshape(nk * nm, nt), ty.transpose(0, 2, 1).reshape(nk * nm, nt))
    targets = trajectory_dataset(
        lon, lat, ds["target_time"].values, f"tisearch drifting targets: {ds.attrs.get('scenario', '')}".strip(),
        {"realization": (np.repeat(tracked, nm), {"long_name": "Monte-Carlo realization number"}),
         "target": (np.tile(np.arange(nm, dtype=np.int32), nk), {"long_name": "target number"})},
        {**common, "comment": "the targets of the tracked realizations, as drifted by the search simulation"})

    reals = np.asarray(ds["realization"].values, np.int32)
    ri = [int(np.nonzero(reals == r)[0][0]) for r in tracked if r in reals]
    ax = np.asarray(ds["agent_x"].values, np.float64)[:, ri]  # (S, tracked, time, agent)
    ay = np.asarray(ds["agent_y"].values, np.float64)[:, ri]
    ns_, nr, nt, na = ax.shape
    shape = (ns_ * nr * na, nt)
    flat_x, flat_y = ax.transpose(0, 1, 3, 2).reshape(shape), ay.transpose(0, 1, 3, 2).reshape(shape)
    ok = np.isfinite(flat_x) & np.isfinite(flat_y)
    lon = np.full(shape, np.nan)
    lat = np.full(shape, np.nan)
    lon[ok], lat[ok] = inv.transform(flat_x[ok], flat_y[ok])
    names = np.asarray([str(s) for s in ds["strategy"].values])
    aircraft = trajectory_dataset(
        lon, lat, ds["track_time"].values, f"tisearch aircraft tracks: {ds.attrs.get('scenario', '')}".strip(),
        {"strategy": (np.repeat(names, nr * na), {"long_name": "search strategy"}),
         "realization": (np.tile(np.repeat(reals[ri], na), ns_), {"long_name": "Monte-Carlo realization number"}),
         "agent": (np.tile(np.arange(na, dtype=np.int32), ns_ * nr), {"long_name": "aircraft number"})},
        {**common, "comment": "aircraft positions of the tracked realizations; NaN while not flying"})
    return {"targets": targets, "aircraft": aircraft}


def write_run_trajectories(ds: xr.Dataset, out_dir) -> list[Path]:
    """Write ``targets.nc`` and ``aircraft.nc`` (CF trajectories, lon/lat) into ``out_dir``."""
    out = Path(out_dir)
    return [write_netcdf(t, out / f"{name}.nc", history=f"tisearch run {ds.attrs.get('scenario', '')}: {name}")
            for name, t in run_trajectories(ds).items()]
