"""CF-1.8 NetCDF writing: the one path every tisearch NetCDF output goes through.

:func:`write_netcdf` conforms a Dataset (:func:`conform`) and writes it atomically. Conforming
makes the file readable by the field's tools (IOOS compliance-checker ``--test=cf:1.8``,
cfchecker, cf_xarray, GDAL, trajan, netCDF4/cftime):

- strings (strategy names, WKT polygons) are fixed-width char arrays, not netCDF-4 vlen strings,
  which the CF checkers reject; ``_Encoding = "utf-8"`` makes xarray decode them back to ``str``;
- times are doubles in ``seconds since`` a reference (the splash when known), with
  ``standard_name = "time"``; a time that may be missing (a target never found) has a
  ``_FillValue``, so netCDF4's and cftime's ``num2date`` give masked values and xarray gives NaT;
  CF-1.8 has no 64-bit integers, which xarray would otherwise write for datetimes;
- coordinates carry no ``_FillValue``;
- a file on the search plane (``x``, ``y`` and a ``crs_proj4`` attribute) gets a ``crs``
  grid-mapping variable (Lambert azimuthal equal-area, its parameters and the WKT), and every
  variable on the grid points at it, so cf_xarray finds it and GDAL georeferences the grid;
- a ``history`` line is always present.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pyproj
import xarray as xr

from tisearch.outputs.atomic import atomic_output

# netCDF's default fill value for doubles: far outside any time a search can have
TIME_FILL = 9.969209968386869e36
CONVENTIONS = "CF-1.8"


def grid_mapping_attrs(proj4: str) -> dict:
    """CF grid-mapping attributes of a tisearch plane (a spherical LAEA PROJ string).

    pyproj's own ``to_cf`` gives only ``crs_wkt`` for the spherical variant of the projection, so
    the named parameters are written here from the PROJ string; GDAL also reads ``spatial_ref``.
    """
    crs = pyproj.CRS.from_proj4(proj4)
    p = dict(tok.lstrip("+").split("=", 1) for tok in proj4.split() if "=" in tok)
    if p.get("proj") != "laea":
        raise ValueError(f"not a Lambert azimuthal equal-area plane: {proj4}")
    wkt = crs.to_wkt()
    attrs = {
        "grid_mapping_name": "lambert_azimuthal_equal_area",
        "longitude_of_projection_origin": float(p.get("lon_0", 0.0)),
        "latitude_of_projection_origin": float(p.get("lat_0", 0.0)),
        "false_easting": float(p.get("x_0", 0.0)),
        "false_northing": float(p.get("y_0", 0.0)),
    }
    if "R" in p:
        attrs["earth_radius"] = float(p["R"])
    else:
        ell = crs.ellipsoid
        attrs["semi_major_axis"] = float(ell.semi_major_metre)
        attrs["inverse_flattening"] = float(ell.inverse_flattening)
    attrs.update({"crs_wkt": wkt, "spatial_ref": wkt, "proj4_params": proj4, "long_name": "search plane projection"})
    return attrs


def history_line(what: str) -> str:
    """One ``history`` entry: UTC time stamp, then what made the file."""
    from tisearch import __version__

    return f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} tisearch {__version__}: {what}"


def conform(ds: xr.Dataset, history: str | None = None) -> tuple[xr.Dataset, dict]:
    """A CF-1.8 copy of ``ds`` and the encoding to write it with (see the module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        Any Dataset tisearch writes. Its ``splash_time`` attribute, if any, is the time reference.
    history : str, optional
        What made the file (a command line); appended to the ``history`` attribute.

    Returns
    -------
    (xarray.Dataset, dict)
        The Dataset and the ``encoding`` argument for :meth:`xarray.Dataset.to_netcdf`.
    """
    ds = ds.copy()
    attrs = dict(ds.attrs)
    attrs["Conventions"] = CONVENTIONS
    if history:
        attrs["history"] = "\n".join(h for h in (attrs.get("history"), history_line(history)) if h)
    elif not attrs.get("history"):
        attrs["history"] = history_line("written")
    ds.attrs = attrs
    enc: dict[str, dict] = {}
    proj4 = attrs.get("crs_proj4")
    if proj4 and "x" in ds.dims and "y" in ds.dims:
        ds["crs"] = xr.DataArray(np.int32(0), attrs=grid_mapping_attrs(str(proj4)))
        for var in ds.data_vars.values():
            if "x" in var.dims and "y" in var.dims:
                var.attrs["grid_mapping"] = "crs"
        for axis, name in (("X", "x"), ("Y", "y")):
            ds[name].attrs.setdefault("axis", axis)
    # object arrays of str (xarray's vlen strings) become fixed-width str, written as char arrays below
    for name in [n for n, v in ds.variables.items() if v.dtype.kind == "O"]:
        v = ds.variables[name]
        fixed = xr.Variable(v.dims, np.asarray(v.values).astype(str), v.attrs)
        ds = ds.assign_coords({name: fixed}) if name in ds.coords else ds.assign({name: fixed})
    ref = _time_reference(ds)
    for name in list(ds.variables):
        var = ds[name].variable
        e = {}
        kind = var.dtype.kind
        if kind == "M":
            e = {"units": f"seconds since {ref}", "calendar": "proleptic_gregorian", "dtype": "float64"}
            missing = bool(np.isnat(var.values).any())
            e["_FillValue"] = TIME_FILL if missing and name not in ds.coords else None
            var.attrs.setdefault("standard_name", "time")
            var.attrs.setdefault("long_name", name.replace("_", " "))
            if name in ds.dims:
                var.attrs.setdefault("axis", "T")
        elif kind in "OUS":
            # a char array as wide as the longest string (xarray sizes the dimension)
            e = {"dtype": "S1", "char_dim_name": f"{name}_strlen", "_FillValue": None}
        elif kind == "f":
            if name in ds.coords:
                e = {"_FillValue": None}
            else:
                e = {"zlib": True, "complevel": 3}
                if not np.isnan(var.values).any():
                    e["_FillValue"] = None
        elif kind in "iub":
            if var.dtype.itemsize == 8:  # CF-1.8 has no 64-bit integers
                v = np.asarray(var.values)
                if v.size and (v.min() < np.iinfo(np.int32).min or v.max() > np.iinfo(np.int32).max):
                    raise ValueError(f"{name}: integers beyond 32 bits cannot be written as CF-1.8")
                e["dtype"] = "int32"
            e["_FillValue"] = None
            if name in ds.coords and "units" not in var.attrs and "flag_values" not in var.attrs:
                var.attrs["units"] = "1"  # an index or a count: dimensionless (CF 3.1 wants units)
        if e:
            enc[name] = e
    return ds, enc


def write_netcdf(ds: xr.Dataset, path, history: str | None = None) -> Path:
    """Write ``ds`` as CF-1.8 NetCDF4 (compressed floats) to ``path``, atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        The Dataset.
    path : str or Path
        The file; it appears whole or not at all (:func:`tisearch.outputs.atomic.atomic_output`).
    history : str, optional
        What made the file, for the ``history`` attribute.

    Returns
    -------
    Path
        ``path``.
    """
    out, enc = conform(ds, history)
    with atomic_output(path, ".nc") as tmp:
        out.to_netcdf(tmp, encoding=enc)
    return Path(path)


def _time_reference(ds: xr.Dataset) -> str:
    """ISO time every time variable counts seconds from: the splash when known, else the earliest time."""
    if ds.attrs.get("splash_time"):
        try:
            return str(np.datetime64(str(ds.attrs["splash_time"]).replace("Z", ""), "s"))
        except ValueError:
            pass
    times = [np.asarray(v.values).ravel() for v in ds.variables.values() if v.dtype.kind == "M"]
    times = np.concatenate(times).astype("datetime64[s]") if times else np.array([], "datetime64[s]")
    times = times[~np.isnat(times)]
    return str(times.min()) if times.size else "1970-01-01T00:00:00"
