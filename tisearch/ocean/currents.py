"""Ocean surface currents from NetCDF: one lazy reader for HYCOM, CMEMS and any CF file.

:func:`open_currents` finds the eastward/northward velocity and the time, latitude,
longitude (and optional depth) coordinates of each file, selects the lon/lat box (plus a
one-cell margin) and the snapshots that bracket a time range, and returns a
:class:`Currents`. Nothing but coordinates is read at opening: :meth:`Currents.snapshot`
reads one time of the box with ``isel`` slices, so a global 1/12 degree file costs no more
than the box it is asked for.

Several files are joined along time without dask: each file stays one lazily opened
``xarray.Dataset`` and a global time index maps to (file, index in that file).

Longitudes: the box may be given in -180..180 or 0..360, whatever the file uses; the
returned axis is in the box's convention, ascending, and a box that spans the file's seam
(a 0..360 box over a -180..180 file crossing 180, or the reverse at 0) is read as two
slices and joined. Coordinate spacing is kept as in the file (no regridding here).
"""

from __future__ import annotations

import datetime
import glob as _glob
import os
from dataclasses import dataclass

import numpy as np
import xarray as xr

from tisearch.errors import InputError

__all__ = ["Currents", "VectorSpec", "CURRENTS", "open_currents", "validate_currents"]

# (kind, u name, v name): the fixed names of the two product layouts we know.
_LAYOUT_NAMES = (("hycom", "water_u", "water_v"), ("cmems", "uo", "vo"))

# CF standard names of the velocity pair, in order of preference.
_STD_PAIRS = tuple(
    (f"{pre}eastward_sea_water_velocity{suf}", f"{pre}northward_sea_water_velocity{suf}")
    for suf in ("", "_assuming_no_tide")
    for pre in ("", "surface_")
)

# What a vector field's reader looks for: the currents here, the 10 m wind in ocean/wind.py.
@dataclass(frozen=True)
class VectorSpec:
    """Names of one kind of east/north vector field: product layouts, CF standard-name pairs."""

    layouts: tuple  # (kind, u name, v name)
    std_pairs: tuple  # (eastward standard_name, northward standard_name)
    accepted: str  # the InputError's "expected" text


_ACCEPTED_VARIABLES = (
    "HYCOM water_u/water_v, CMEMS uo/vo, or variables with CF standard_name "
    "[surface_]eastward_sea_water_velocity[_assuming_no_tide] and the northward one"
)

CURRENTS = VectorSpec(_LAYOUT_NAMES, _STD_PAIRS, _ACCEPTED_VARIABLES)

_LON_NAMES = ("lon", "longitude", "x", "nav_lon")
_LAT_NAMES = ("lat", "latitude", "y", "nav_lat")
_TIME_NAMES = ("time", "t", "time_counter", "mt", "valid_time")
_DEPTH_NAMES = ("depth", "z", "deptht", "depthu", "depthv", "lev", "level", "zlev", "elevation")
_LON_UNITS = ("degrees_east", "degree_east", "degrees_e", "degree_e", "degreese", "degreee")
_LAT_UNITS = ("degrees_north", "degree_north", "degrees_n", "degree_n", "degreesn", "degreen")
_LENGTH_UNITS = ("m", "km", "meter", "meters", "metre", "metres")

# velocity units -> factor to m/s, after lower-casing and removing spaces, dots and stars
_MS_UNITS = ("m/s", "ms-1", "ms^-1", "ms**-1", "meter/s", "meters/s", "metre/s", "metres/s",
             "metersecond-1", "meterssecond-1", "metresecond-1", "metressecond-1",
             "meter/second", "meters/second", "metre/second", "metres/second",
             "meterspersecond", "metrespersecond", "mps")
_CMS_UNITS = ("cm/s", "cms-1", "cms^-1", "cms**-1", "centimeter/s", "centimeters/s",
              "centimetersecond-1", "centimeterssecond-1", "centimetresecond-1",
              "centimetressecond-1", "centimeter/second", "centimeters/second",
              "centimetre/second", "centimetres/second", "centimeterspersecond")
_ACCEPTED_UNITS = "velocity units m/s (m s-1, m.s-1, meter second-1) or cm/s"

# Velocities of this size are undeclared fill values (1e20, 9.97e36), never currents.
_UNDECLARED_FILL = 1e10

_IN_MEMORY = "<in-memory Dataset>"


# --------------------------------------------------------------------------- helpers
def _ns(t, file, field):
    """A datetime64[ns] from a numpy datetime64, a datetime or an ISO string."""
    try:
        out = np.datetime64(t, "ns")
    except (TypeError, ValueError) as exc:
        raise InputError(file, field, "a numpy.datetime64 (or ISO date string)", got=repr(t)) from exc
    if np.isnat(out):
        raise InputError(file, field, "a numpy.datetime64 (or ISO date string)", got=repr(t))
    return out


def _fmt_time(t) -> str:
    return str(np.datetime64(t, "s")).replace("T00:00:00", "")


def _files_label(files) -> str:
    files = list(files)
    if len(files) <= 3:
        return ", ".join(files)
    return f"{files[0]}, ... {files[-1]} ({len(files)} files)"


def _has_glob(s: str) -> bool:
    return any(c in s for c in "*?[")


def _expand_source(source) -> list:
    """Paths (str) or in-memory Datasets, in the order given, duplicates dropped."""
    if isinstance(source, xr.Dataset):
        return [source]
    if isinstance(source, (list, tuple)):
        if not source:
            raise InputError("<source>", "file", "at least one NetCDF file", got="an empty list")
        items = []
        for s in source:
            items.extend(_expand_source(s))
    elif isinstance(source, (str, os.PathLike)):
        s = os.fspath(source)
        if _has_glob(s):
            matches = sorted(_glob.glob(os.path.expanduser(s)))
            if not matches:
                raise InputError(s, "file", "a glob pattern matching at least one NetCDF file",
                                 got="no match")
            items = matches
        else:
            s = os.path.expanduser(s)
            if not os.path.isfile(s):
                raise InputError(s, "file", "an existing NetCDF file", got="no such file")
            items = [s]
    else:
        raise InputError("<source>", "file",
                         "a path, a glob pattern, a list of those, or an xarray.Dataset",
                         got=type(source).__name__)
    out, seen = [], set()
    for it in items:
        key = id(it) if isinstance(it, xr.Dataset) else os.path.realpath(it)
        if key not in seen:
            seen.add(key)
            out.append(it)
    return out


def _open(path: str) -> xr.Dataset:
    """Open lazily (coordinates only are read); decode scale/offset/fill and CF times."""
    kw = dict(engine="netcdf4", mask_and_scale=True, decode_timedelta=False, cache=False)
    try:
        return xr.open_dataset(path, decode_times=True, **kw)
    except Exception as exc:  # any failure to read is the user's file, reported as such
        first = exc
    try:
        ds = xr.open_dataset(path, decode_times=False, **kw)
    except Exception:
        raise InputError(path, "file", "a readable NetCDF file",
                         got=f"{type(first).__name__}: {first}") from first
    ds.close()
    raise InputError(path, "time", "CF time units such as 'hours since 2000-01-01'",
                     got=f"{type(first).__name__}: {first}") from first


def _velocity_names(ds: xr.Dataset, file, spec=None) -> tuple[str, str, str]:
    """(kind, u name, v name)."""
    spec = CURRENTS if spec is None else spec
    names = set(ds.data_vars) | set(ds.coords)
    for kind, u, v in spec.layouts:
        if u in names and v in names:
            return kind, u, v
    by_std: dict[str, str] = {}
    for name in ds.variables:
        std = str(ds.variables[name].attrs.get("standard_name", "")).strip().lower()
        if std and std not in by_std:
            by_std[std] = str(name)
    for su, sv in spec.std_pairs:
        if su in by_std and sv in by_std:
            return "cf", by_std[su], by_std[sv]
    found = sorted(str(n) for n in ds.data_vars) or sorted(str(n) for n in ds.variables)
    raise InputError(file, "variables", spec.accepted, got=", ".join(found) or "no variables")


def _units_factor(var, file, name) -> float:
    raw = var.attrs.get("units")
    if raw is None:
        raise InputError(file, f"{name} units", _ACCEPTED_UNITS, got="no units attribute")
    key = str(raw).strip().lower()
    for ch in " .*":
        key = key.replace(ch, "")
    key = key.replace("sec-1", "s-1").replace("/sec", "/s")
    if key in _MS_UNITS:
        return 1.0
    if key in _CMS_UNITS:
        return 0.01
    raise InputError(file, f"{name} units", _ACCEPTED_UNITS, got=repr(raw))


def _role(var, name: str):
    """'time' | 'lon' | 'lat' | 'depth' | None, from standard_name, axis, units, then name."""
    a = var.attrs
    std = str(a.get("standard_name", "")).strip().lower()
    std_roles = {"time": "time", "longitude": "lon", "latitude": "lat", "depth": "depth",
                 "height": "depth", "altitude": "depth"}
    if std in std_roles:
        return std_roles[std]
    axis = str(a.get("axis", "")).strip().upper()
    if axis in ("T", "X", "Y", "Z"):
        return {"T": "time", "X": "lon", "Y": "lat", "Z": "depth"}[axis]
    units = str(a.get("units", "")).strip().lower()
    if np.issubdtype(var.dtype, np.datetime64):
        return "time"
    if units.replace(" ", "") in _LON_UNITS:
        return "lon"
    if units.replace(" ", "") in _LAT_UNITS:
        return "lat"
    if "positive" in a:
        return "depth"
    n = name.lower()
    for role, names in (("time", _TIME_NAMES), ("lon", _LON_NAMES), ("lat", _LAT_NAMES),
                        ("depth", _DEPTH_NAMES)):
        if n in names:
            return role
    return None


def _is_bounds(ds: xr.Dataset, name: str) -> bool:
    if name.endswith(("_bnds", "_bounds")):
        return True
    return any(str(v.attrs.get("bounds", "")) == name for v in ds.variables.values())


def _classify_dims(ds: xr.Dataset, u: str, file):
    """{role: (dim, coordinate variable name or None)} for the dims of variable u."""
    dims = ds.variables[u].dims
    roles: dict[str, tuple[str, str | None]] = {}
    unknown = []
    for d in dims:
        cands = [d] if d in ds.variables and ds.variables[d].dims == (d,) else []
        cands += [str(n) for n, v in ds.variables.items()
                  if n != d and v.dims == (d,) and not _is_bounds(ds, str(n))]
        role, coord = None, None
        for c in cands:
            r = _role(ds.variables[c], c)
            if r is not None:
                role, coord = r, c
                break
        if role is None:
            r = _role(xr.Variable((), 0), d)  # the dimension's name alone
            role = r if r in ("depth", "time", "lon", "lat") else None
        if role is None:
            unknown.append(d)
            continue
        if role in roles:
            raise InputError(file, "coordinates", f"one {role} dimension for {u}",
                             got=f"{roles[role][0]} and {d}")
        roles[role] = (d, coord)
    if "depth" not in roles and len(unknown) == 1:
        # a lone unnamed extra dimension is the vertical (or a length-1 level)
        roles["depth"] = (unknown.pop(), None)
    missing = [r for r in ("time", "lat", "lon") if r not in roles or roles[r][1] is None]
    if missing or unknown:
        has_2d = any(_role(v, str(n)) in ("lon", "lat") and v.ndim == 2 for n, v in ds.variables.items())
        got = f"dimensions {tuple(dims)} of {u}"
        if missing:
            got += f"; no 1-D coordinate for {', '.join(missing)}"
        if unknown:
            got += f"; unrecognised dimensions {', '.join(unknown)}"
        if has_2d:
            got += "; 2-D (curvilinear) longitude/latitude are not supported"
        raise InputError(
            file, "coordinates",
            "1-D time, latitude and longitude coordinates on the velocity's dimensions (found by "
            "standard_name time/latitude/longitude, axis T/Y/X, or names time, lat/latitude/y, "
            "lon/longitude/x), and at most one depth dimension", got=got)
    for r in ("lon", "lat"):
        units = str(ds.variables[roles[r][1]].attrs.get("units", "")).strip().lower()
        if units in _LENGTH_UNITS:
            raise InputError(file, roles[r][1], "longitude/latitude in degrees (projected x/y grids "
                             "are not supported)", got=f"units {units!r}")
    return roles


def _strictly_monotonic(a: np.ndarray) -> int:
    """+1 ascending, -1 descending, 0 neither (or fewer than one value)."""
    if a.size == 1:
        return 1
    d = np.diff(a)
    if np.all(d > 0):
        return 1
    if np.all(d < 0):
        return -1
    return 0


def _axis_values(ds, name, file, field) -> np.ndarray:
    a = np.asarray(ds.variables[name].values, dtype=np.float64)
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise InputError(file, field, f"a non-empty finite 1-D {field} coordinate",
                         got=f"{a.size} values, some not finite" if a.size else "no values")
    if a.size < 2:  # bilinear sampling needs two nodes along each axis
        raise InputError(file, field, f"at least two {field} values (a grid of one cell cannot be interpolated)",
                         got=f"{a.size} value")
    return a


def _select_lat(lat: np.ndarray, box, file, name):
    """(slice into the file, flip, ascending lat values) for the box plus one cell."""
    sign = _strictly_monotonic(lat)
    if sign == 0:
        raise InputError(file, name, "strictly monotonic latitudes", got="repeated or unordered values")
    asc = lat if sign > 0 else lat[::-1]
    n = asc.size
    if box is None:
        lo, hi = 0, n - 1
    else:
        s0, s1 = box[2], box[3]
        tol = 1e-3 * (np.median(np.diff(asc)) if n > 1 else 1.0)
        if s0 < asc[0] - tol or s1 > asc[-1] + tol:
            raise InputError(file, "box", f"latitudes {s0:g} .. {s1:g} inside the file's "
                             f"{asc[0]:g} .. {asc[-1]:g}", got=f"box {tuple(float(b) for b in box)}")
        lo = max(int(np.searchsorted(asc, s0, "left")) - 1, 0)  # last row below s0
        hi = min(int(np.searchsorted(asc, s1, "right")), n - 1)  # first row above s1
    if sign > 0:
        return slice(lo, hi + 1), False, asc[lo:hi + 1].copy()
    return slice(n - 1 - hi, n - lo), True, asc[lo:hi + 1].copy()


def _select_lon(lon: np.ndarray, box, file, name):
    """(list of slices into the file, column order or None, ascending lon in the box's convention)."""
    sign = _strictly_monotonic(lon)
    if sign == 0:
        raise InputError(file, name, "strictly monotonic longitudes", got="repeated or unordered values")
    n = lon.size
    if box is None:
        if sign > 0:
            return [slice(0, n)], None, lon.copy()
        return [slice(0, n)], np.arange(n)[::-1].copy(), lon[::-1].copy()
    w0, w1 = float(box[0]), float(box[1])
    width = w1 - w0
    # the window the returned longitudes live in: the box's own convention when it has one,
    # else centred on the box so that margin cells stay contiguous with it
    if w0 < 0.0:
        base = -180.0
    elif w1 > 180.0:
        base = 0.0
    else:
        base = 0.5 * (w0 + w1) - 180.0
    lw = np.mod(lon - base, 360.0) + base
    step = float(np.median(np.abs(np.diff(lon)))) if n > 1 else 360.0
    tol = 1e-3 * step
    span = float(np.max(lon) - np.min(lon))
    is_global = span + step >= 360.0 - tol
    if not is_global:
        first = float(np.min(lon))  # the file's arc: first .. first + span
        off = np.mod(w0 - first, 360.0)
        if off > 360.0 - tol:
            off = 0.0
        if off + width > span + tol:
            raise InputError(file, "box", f"longitudes {w0:g} .. {w1:g} inside the file's "
                             f"{np.min(lon):g} .. {np.max(lon):g}",
                             got=f"box {tuple(float(b) for b in box)}")
    order = np.argsort(lw, kind="stable")
    lws = lw[order]
    keep = np.concatenate([[True], np.diff(lws) > 1e-9])  # a global file repeating its seam column
    order, lws = order[keep], lws[keep]
    lo = max(int(np.searchsorted(lws, w0, "left")) - 1, 0)
    hi = min(int(np.searchsorted(lws, w1, "right")), lws.size - 1)
    sel = order[lo:hi + 1]
    cols = np.sort(sel)
    breaks = np.nonzero(np.diff(cols) != 1)[0] + 1
    runs = [slice(int(r[0]), int(r[-1]) + 1) for r in np.split(cols, breaks)]
    perm = np.searchsorted(cols, sel)
    perm = None if np.array_equal(perm, np.arange(perm.size)) else perm
    return runs, perm, lws[lo:hi + 1].copy()


@dataclass
class _FileGrid:
    """One opened file (or Dataset): names, dims, the box selection, unit factors, times."""

    label: str
    ds: xr.Dataset
    owned: bool
    kind: str
    u: str
    v: str
    tdim: str
    ydim: str
    xdim: str
    zdim: str | None
    times: np.ndarray
    lat_slice: slice
    lat_flip: bool
    lon_runs: list
    lon_perm: np.ndarray | None
    lat: np.ndarray
    lon: np.ndarray
    fu: float
    fv: float


def _analyse(ds, label, owned, box, time_shift, depth_index, spec=None) -> _FileGrid:
    kind, u, v = _velocity_names(ds, label, spec)
    if ds.variables[u].dims != ds.variables[v].dims:
        raise InputError(label, "variables", f"{u} and {v} on the same dimensions",
                         got=f"{ds.variables[u].dims} and {ds.variables[v].dims}")
    roles = _classify_dims(ds, u, label)
    tdim, tname = roles["time"]
    ydim, yname = roles["lat"]
    xdim, xname = roles["lon"]
    zdim = roles["depth"][0] if "depth" in roles else None
    if zdim is None:
        if depth_index != 0:
            raise InputError(label, "depth", "depth_index 0 (the file has no depth dimension)",
                             got=depth_index)
    else:
        nz = ds.sizes[zdim]
        if not (0 <= depth_index < nz):
            raise InputError(label, "depth", f"depth_index in 0 .. {nz - 1}", got=depth_index)
    t = ds.variables[tname].values
    if not np.issubdtype(t.dtype, np.datetime64):
        raise InputError(label, tname, "a CF time coordinate ('UNITS since DATE', standard calendar)",
                         got=f"units {ds.variables[tname].attrs.get('units')!r}, dtype {t.dtype}")
    t = t.astype("datetime64[ns]")
    if np.any(np.isnat(t)):
        raise InputError(label, "time", "no missing times", got="NaT in the time coordinate")
    if t.size > 1 and np.any(np.diff(t) <= np.timedelta64(0, "ns")):
        k = int(np.nonzero(np.diff(t) <= np.timedelta64(0, "ns"))[0][0])
        raise InputError(label, "time", "strictly increasing times",
                         got=f"{_fmt_time(t[k])} then {_fmt_time(t[k + 1])} at index {k}")
    if time_shift is not None:
        t = t + time_shift
    lat_slice, flip, lat = _select_lat(_axis_values(ds, yname, label, "latitude"), box, label, yname)
    runs, perm, lon = _select_lon(_axis_values(ds, xname, label, "longitude"), box, label, xname)
    fu = _units_factor(ds.variables[u], label, u)
    fv = _units_factor(ds.variables[v], label, v)
    return _FileGrid(label, ds, owned, kind, u, v, tdim, ydim, xdim, zdim, t, lat_slice, flip,
                     runs, perm, lat, lon, fu, fv)


# --------------------------------------------------------------------------- public
class Currents:
    """Surface currents on the file's lon/lat grid, read one snapshot at a time.

    Made by :func:`open_currents`. Arrays are (nlat, nlon) float64, eastward ``u`` and
    northward ``v`` in m/s, NaN on land and fill.

    Attributes
    ----------
    kind : str
        ``"hycom"``, ``"cmems"`` or ``"cf"`` (found by standard_name).
    files : tuple of str
        The files read (those holding a retained snapshot).
    variables : tuple of str
        Names of u and v in the file.
    times : numpy.ndarray of datetime64[ns]
        Snapshot times (after ``time_shift``), strictly ascending.
    lon : numpy.ndarray of float64
        Longitudes (degrees east), ascending, in the box's convention.
    lat : numpy.ndarray of float64
        Latitudes (degrees north), ascending.
    box : tuple of float or None
        The box asked for (lon_min, lon_max, lat_min, lat_max), degrees.
    depth_index : int
        The level read along the file's depth dimension (0 = the first, the surface for
        HYCOM and CMEMS).
    """

    _CACHE = 2  # the drift holds two snapshots at a time

    def __init__(self, grids: list[_FileGrid], index: list[tuple[int, int]], times: np.ndarray,
                 box, depth_index: int, time_shift):
        self._grids = grids
        self._index = index
        g0 = grids[0]
        self.kind = g0.kind
        self.files = tuple(g.label for g in grids)
        self.variables = (g0.u, g0.v)
        self.times = times
        self.lon = g0.lon
        self.lat = g0.lat
        self.box = None if box is None else tuple(float(b) for b in box)
        self.depth_index = depth_index
        self.time_shift = time_shift
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ reading
    def _read(self, g: _FileGrid, name: str, k, factor: float) -> np.ndarray:
        """Variable ``name`` at file time index ``k`` (nlat, nlon), or at the indices of a slice ``k``
        (ntimes, nlat, nlon): float64 m/s, NaN on land and fill. The values of a slice's times are those of
        one read each (the decoding is elementwise)."""
        var = g.ds.variables[name]
        many = isinstance(k, slice)
        idx = {g.tdim: k, g.ydim: g.lat_slice}
        if g.zdim is not None:
            idx[g.zdim] = self.depth_index
        dims = (g.tdim, g.ydim, g.xdim) if many else (g.ydim, g.xdim)
        blocks = []
        for run in g.lon_runs:
            idx[g.xdim] = run
            blocks.append(np.asarray(var.isel(idx).transpose(*dims).values, dtype=np.float64))
        a = blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=-1)
        if g.lat_flip:
            a = a[..., ::-1, :]
        if g.lon_perm is not None:
            a = a[..., g.lon_perm]
        a = np.array(a, dtype=np.float64, order="C")  # a private, writable, contiguous copy
        bad = ~np.isfinite(a) | (np.abs(a) >= _UNDECLARED_FILL)
        if factor != 1.0:
            a *= factor
        a[bad] = np.nan
        return a

    def snapshots(self, i0: int, i1: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Velocities at ``times[i0:i1]``, each pair as :meth:`snapshot` returns it (bit for bit).

        The snapshots held by one file at consecutive time indices are read as one slice a variable: a
        drift through a span of snapshots pays the reader's per-call work once a block, not once a
        snapshot (``benchmarks/speed/bench_drift_plan.py``).

        Parameters
        ----------
        i0, i1 : int
            0 <= i0 <= i1 <= len(times).

        Returns
        -------
        list of (u, v)
            (nlat, nlon) float64 arrays of m/s, NaN on land and fill, the caller's own.
        """
        n = self.times.size
        if not (0 <= i0 <= i1 <= n):
            raise IndexError(f"snapshot range {i0!r}..{i1!r} outside 0 .. {n}")
        out = []
        i = i0
        while i < i1:
            fi, k0 = self._index[i]
            j = i + 1
            while j < i1 and self._index[j] == (fi, k0 + j - i):
                j += 1
            g = self._grids[fi]
            u = self._read(g, g.u, slice(k0, k0 + j - i), g.fu)
            v = self._read(g, g.v, slice(k0, k0 + j - i), g.fv)
            out.extend((u[m], v[m]) for m in range(j - i))
            i = j
        return out

    def snapshot(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Velocity at ``times[i]``.

        Parameters
        ----------
        i : int
            Snapshot index, 0 <= i < len(times) (negative counts from the end).

        Returns
        -------
        u, v : numpy.ndarray of float64, (nlat, nlon)
            Eastward and northward velocity (m/s); NaN on land and fill values. The arrays
            are the caller's own (C-contiguous, writable).
        """
        n = self.times.size
        if not isinstance(i, (int, np.integer)) or not -n <= i < n:
            raise IndexError(f"snapshot index {i!r} outside 0 .. {n - 1}")
        i = int(i) % n
        if i not in self._cache:
            fi, k = self._index[i]
            g = self._grids[fi]
            pair = (self._read(g, g.u, k, g.fu), self._read(g, g.v, k, g.fv))
            while len(self._cache) >= self._CACHE:
                self._cache.pop(next(iter(self._cache)))
            self._cache[i] = pair
        u, v = self._cache[i]
        return u.copy(), v.copy()

    def land_mask(self) -> np.ndarray:
        """True where the first snapshot has no valid velocity (land or fill), (nlat, nlon) bool."""
        u, v = self.snapshot(0)
        return ~(np.isfinite(u) & np.isfinite(v))

    # ------------------------------------------------------------------ time
    def check_covers(self, t0, t1) -> None:
        """Raise :class:`InputError` unless times[0] <= t0 <= t1 <= times[-1].

        Parameters
        ----------
        t0, t1 : numpy.datetime64
            Start and end of the interval needed.
        """
        label = _files_label(self.files)
        t0, t1 = _ns(t0, label, "time"), _ns(t1, label, "time")
        _check_covers(label, self.times, t0, t1, self.time_shift)

    def bracket(self, t) -> tuple[int, float]:
        """The snapshot interval holding ``t``.

        Parameters
        ----------
        t : numpy.datetime64
            The time asked for.

        Returns
        -------
        i : int
            Index with times[i] <= t <= times[i+1] (for t == times[-1], the last interval).
            With a single snapshot (t must equal it) i = 0 and there is no i + 1.
        frac : float
            (t - times[i]) / (times[i+1] - times[i]), in [0, 1]; 0 with a single snapshot.
        """
        self.check_covers(t, t)
        t = _ns(t, _files_label(self.files), "time")
        n = self.times.size
        if n == 1:
            return 0, 0.0
        i = int(np.searchsorted(self.times, t, "right")) - 1
        i = min(max(i, 0), n - 2)
        dt = (self.times[i + 1] - self.times[i]) / np.timedelta64(1, "ns")
        frac = float((t - self.times[i]) / np.timedelta64(1, "ns") / dt)
        return i, min(max(frac, 0.0), 1.0)

    # ------------------------------------------------------------------ text
    def describe(self) -> str:
        """One line: kind, files, box, times and grid resolution."""
        n = self.times.size
        if n > 1:
            steps = np.diff(self.times) / np.timedelta64(1, "h")
            step = f"every {np.median(steps):g} h" if np.ptp(steps) < 1e-6 else \
                f"every {steps.min():g}-{steps.max():g} h"
        else:
            step = "steady"
        times = f"{n} time{'s' if n != 1 else ''} {_fmt_time(self.times[0])} .. " \
            f"{_fmt_time(self.times[-1])} {step}"
        if self.time_shift is not None:
            times += f" (shifted {self.time_shift / np.timedelta64(1, 'D'):+g} d)"
        box = "whole file" if self.box is None else \
            "box lon {:g}..{:g} lat {:g}..{:g}".format(*self.box)
        res = []
        for name, ax in (("lon", self.lon), ("lat", self.lat)):
            d = np.diff(ax)
            res.append(f"{name} {np.median(d):.4g} deg" if d.size else f"{name} one cell")
        nf = len(self.files)
        files = f"{nf} file{'s' if nf != 1 else ''} ({_files_label(os.path.basename(f) for f in self.files)})"
        return (f"{self.kind} {self.variables[0]}/{self.variables[1]}: {files}, {box}, "
                f"{self.lat.size} x {self.lon.size} cells ({', '.join(res)}), {times}")

    def __repr__(self) -> str:
        return f"<Currents {self.describe()}>"

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Close the files this reader opened (in-memory Datasets are left alone)."""
        for g in self._grids:
            if g.owned:
                g.ds.close()
        self._cache.clear()

    def __enter__(self) -> Currents:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_covers(label, times, t0, t1, time_shift=None) -> None:
    if t1 < t0:
        raise InputError(label, "time", "a time range with t0 <= t1",
                         got=f"{_fmt_time(t0)} .. {_fmt_time(t1)}")
    if t0 < times[0] or t1 > times[-1]:
        got = f"{_fmt_time(times[0])} .. {_fmt_time(times[-1])}"
        if time_shift is not None:
            got += f" (after time_shift {time_shift / np.timedelta64(1, 'D'):+g} d)"
        raise InputError(label, "time", f"a time axis covering {_fmt_time(t0)} .. {_fmt_time(t1)}",
                         got=got)


def _check_box(box):
    """The box as four floats, validated (InputError otherwise)."""
    try:
        box = tuple(float(b) for b in box)
    except (TypeError, ValueError) as exc:
        raise InputError("box", "box", "(lon_min, lon_max, lat_min, lat_max) in degrees",
                         got=repr(box)) from exc
    if len(box) != 4 or not all(np.isfinite(box)):
        raise InputError("box", "box", "(lon_min, lon_max, lat_min, lat_max) in degrees", got=box)
    w0, w1, s0, s1 = box
    if not w0 < w1:
        raise InputError("box", "box", "lon_min < lon_max; a box crossing the antimeridian is "
                         "given in 0..360 (e.g. 170, 190)", got=box)
    if not (-180.0 <= w0 and w1 <= 360.0 and w1 - w0 <= 360.0) or (w0 < 0.0 and w1 > 180.0):
        raise InputError("box", "box", "longitudes all in -180..180 or all in 0..360", got=box)
    if not -90.0 <= s0 < s1 <= 90.0:
        raise InputError("box", "box", "-90 <= lat_min < lat_max <= 90", got=box)
    return box


def open_currents(source, box=None, time_range=None, time_shift=None, depth_index=0, spec=None) -> Currents:
    """Open surface currents lazily: only coordinates are read here.

    Parameters
    ----------
    source : str, pathlib.Path, list or tuple of those, or xarray.Dataset
        A NetCDF file, a glob pattern (``"data/*.nc"``), several of them (joined along
        time, sorted, repeated times kept from the first file in name order), or an
        in-memory Dataset (analytic fields) laid out like a file.
    box : tuple of float, optional
        (lon_min, lon_max, lat_min, lat_max), degrees east / north, in -180..180 or 0..360
        whatever the file uses. Only the box plus a one-cell margin is ever read. A box
        crossing the antimeridian is given in 0..360 (e.g. 170, 190). None reads the whole
        grid in the file's own convention.
        Or a callable ``box((lon_min, lon_max, lat_min, lat_max)) -> box`` given the first
        file's extent (in its own convention), for a box that depends on it.
    time_range : tuple of numpy.datetime64, optional
        (t0, t1): keep only the snapshots that bracket [t0, t1]. The files must cover it.
    time_shift : numpy.timedelta64, optional
        Added to the file's times (relabel e.g. a 2024 file to 2014).
    depth_index : int
        Level along the file's depth dimension (0 = the first, the surface in HYCOM and
        CMEMS); must be 0 for files without one.
    spec : VectorSpec, optional
        Which vector field to look for (default :data:`CURRENTS`; the wind reader passes its own).

    Returns
    -------
    Currents

    Raises
    ------
    InputError
        Missing, unmatched or unreadable files, no velocity variables, missing or
        non-monotonic coordinates, unknown velocity units, a box outside the file, a time
        range the files do not cover.
    """
    box, box_of_extent, time_shift, depth_index = _check_open_options(box, time_shift, depth_index)
    items = _expand_source(source)
    grids: list[_FileGrid] = []
    try:
        box = _analyse_all(items, box, box_of_extent, time_shift, depth_index, spec, grids)
        _check_same_grid(grids)
        ft, fi, fk = _join_times(grids)
        if time_range is not None:
            ft, fi, fk = _select_times(grids, ft, fi, fk, time_range, time_shift)
        kept, index = _keep_used(grids, fi, fk)
    except BaseException:
        for g in grids:
            if g.owned:
                g.ds.close()
        raise
    return Currents(kept, index, ft.astype("datetime64[ns]"), box, depth_index, time_shift)


def _check_open_options(box, time_shift, depth_index):
    """`open_currents`'s options checked and normalised: ``(box, box_of_extent, time_shift, depth_index)``.

    ``box`` is the checked box (degrees) or None; ``box_of_extent`` the callable box (then ``box`` is
    None); ``time_shift`` a ``numpy.timedelta64[ns]`` or None; ``depth_index`` an int >= 0.
    `InputError` for a bare-number ``time_shift`` or a negative or non-integer ``depth_index``.
    """
    box_of_extent = box if callable(box) else None
    if box_of_extent is not None:
        box = None
    if box is not None:
        box = _check_box(box)
    if time_shift is not None:
        # a bare number has no unit: refuse it rather than guess nanoseconds
        shift = np.timedelta64(time_shift, "ns") if isinstance(
            time_shift, (np.timedelta64, datetime.timedelta)) else None
        if shift is None or np.isnat(shift):
            raise InputError("time_shift", "time_shift", "a numpy.timedelta64 (e.g. "
                             "np.timedelta64(-3652, 'D'))", got=repr(time_shift))
        time_shift = shift
    if not isinstance(depth_index, (int, np.integer)) or depth_index < 0:
        raise InputError("depth_index", "depth_index", "an integer >= 0", got=repr(depth_index))
    return box, box_of_extent, time_shift, int(depth_index)


def _analyse_all(items, box, box_of_extent, time_shift, depth_index: int, spec, grids: list) -> tuple | None:
    """Open and analyse each file or Dataset of ``items``, appending its `_FileGrid` to ``grids`` (so
    that the caller closes what was opened if a later one fails; a file that fails is closed here).

    Returns the box (degrees) every file was cut to: ``box``, or ``box_of_extent`` of the first file's
    extent when given.
    """
    for it in items:
        if isinstance(it, xr.Dataset):
            src = it.encoding.get("source")
            label, ds, owned = (str(src) if src else _IN_MEMORY), it, False
        else:
            label, ds, owned = it, _open(it), True
        try:
            if box_of_extent is not None:
                # the box depends on the file's extent: read it from the coordinates of the
                # first file, already open (each file is opened once)
                g = _analyse(ds, label, owned, None, time_shift, depth_index, spec)
                box = _check_box(box_of_extent((float(g.lon.min()), float(g.lon.max()),
                                                float(g.lat.min()), float(g.lat.max()))))
                box_of_extent = None
            grids.append(_analyse(ds, label, owned, box, time_shift, depth_index, spec))
        except BaseException:
            if owned:
                ds.close()
            raise
    return box


def _check_same_grid(grids: list[_FileGrid]) -> None:
    """`InputError` unless every file has the first's velocity variables and lon/lat grid (to 1e-6 degrees)."""
    g0 = grids[0]
    for g in grids[1:]:
        if (g.kind, g.u, g.v) != (g0.kind, g0.u, g0.v):
            raise InputError(g.label, "variables", f"the same velocity variables as {g0.label} "
                             f"({g0.u}/{g0.v})", got=f"{g.u}/{g.v}")
        for name, a, b in (("longitude", g.lon, g0.lon), ("latitude", g.lat, g0.lat)):
            if a.shape != b.shape or not np.allclose(a, b, rtol=0.0, atol=1e-6):
                raise InputError(g.label, name, f"the same {name} grid as {g0.label}",
                                 got=f"{a.size} values {a[0]:g} .. {a[-1]:g}, "
                                 f"not {b.size} values {b[0]:g} .. {b[-1]:g}")


def _join_times(grids: list[_FileGrid]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The files' snapshots joined along time: sorted, the first file's copy of a repeated time kept.

    Returns ``(ft, fi, fk)``: each snapshot's time (datetime64[ns]), file number and index in that file.
    """
    ft = np.concatenate([g.times for g in grids])
    fi = np.concatenate([np.full(g.times.size, j) for j, g in enumerate(grids)])
    fk = np.concatenate([np.arange(g.times.size) for g in grids])
    order = np.lexsort((fi, ft))
    ft, fi, fk = ft[order], fi[order], fk[order]
    first = np.concatenate([[True], np.diff(ft) > np.timedelta64(0, "ns")])
    return ft[first], fi[first], fk[first]


def _select_times(grids: list[_FileGrid], ft, fi, fk, time_range, time_shift):
    """``(ft, fi, fk)`` cut to the snapshots that bracket ``time_range`` (t0, t1); `InputError` when it
    is not a pair of times or the files do not cover it."""
    label = _files_label(g.label for g in grids)
    try:
        t0, t1 = time_range
    except (TypeError, ValueError) as exc:
        raise InputError(label, "time", "time_range as (t0, t1)", got=repr(time_range)) from exc
    t0, t1 = _ns(t0, label, "time"), _ns(t1, label, "time")
    _check_covers(label, ft, t0, t1, time_shift)
    i0 = int(np.searchsorted(ft, t0, "right")) - 1
    i1 = int(np.searchsorted(ft, t1, "left"))
    return ft[i0:i1 + 1], fi[i0:i1 + 1], fk[i0:i1 + 1]


def _keep_used(grids: list[_FileGrid], fi, fk) -> tuple[list[_FileGrid], list[tuple[int, int]]]:
    """Close the files no retained snapshot comes from; the files kept and, per snapshot, its
    (kept file number, index in that file)."""
    used = sorted(set(int(j) for j in fi))
    for j, g in enumerate(grids):
        if j not in used and g.owned:
            g.ds.close()
    remap = {j: n for n, j in enumerate(used)}
    kept = [grids[j] for j in used]
    return kept, [(remap[int(j)], int(k)) for j, k in zip(fi, fk, strict=True)]


# Larger speeds are no ocean surface current: mislabelled units (cm/s called m/s) or garbage.
MAX_PLAUSIBLE_SPEED_MS = 20.0


def validate_currents(currents: Currents) -> Currents:
    """Check the velocities themselves (coordinates are checked at opening); returns ``currents``.

    Reads the first snapshot of the box: each component must have a finite value somewhere
    (an all-NaN file is all land: nothing would ever drift) and no speed above
    ``MAX_PLAUSIBLE_SPEED_MS``. Called where a job opens its currents, not by
    :func:`open_currents` (which reads coordinates only).

    Raises
    ------
    InputError
        Naming the file and the velocity variable.
    """
    label = _files_label(currents.files)
    u, v = currents.snapshot(0)
    for name, a in zip(currents.variables, (u, v), strict=True):
        finite = np.isfinite(a)
        if not finite.any():
            raise InputError(label, name, "finite velocities somewhere in the box read "
                             f"(lon {currents.lon[0]:g}..{currents.lon[-1]:g}, lat {currents.lat[0]:g}.."
                             f"{currents.lat[-1]:g})", got=f"all NaN or fill at {_fmt_time(currents.times[0])}")
        top = float(np.max(np.abs(a[finite])))
        if top > MAX_PLAUSIBLE_SPEED_MS:
            raise InputError(label, name, f"velocities under {MAX_PLAUSIBLE_SPEED_MS:g} m/s after the units "
                             f"attribute ({currents.variables[0]} units may be wrong)", got=f"{top:.4g} m/s")
    return currents
