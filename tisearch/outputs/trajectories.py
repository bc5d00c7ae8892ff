"""CF trajectory files in lon/lat, in OpenDrift's layout (which trajan and OpenDrift's tools read).

Layout: ``lon`` and ``lat`` (degrees, NaN where there is no position) with dimensions
``(trajectory, time)``, a 1-D ``time`` coordinate, a ``trajectory`` coordinate with
``cf_role = "trajectory_id"`` and the global ``featureType = "trajectory"``: CF's "orthogonal
multidimensional array" representation of trajectories (CF-1.8 section 9.3.1).

:func:`trajectory_dataset` builds one; :func:`run_trajectories` turns a results file's drifting
targets and aircraft (plane metres) into two; :func:`write_run_trajectories` writes them beside
results.nc as ``targets.nc`` and ``aircraft.nc``. :class:`TrajectoryStream` writes the same layout
one output time at a time (``drift --points``), so a long drift never holds its whole trajectory.
"""

from __future__ import annotations

import sys
from contextlib import ExitStack, nullcontext
from pathlib import Path

import numpy as np
import xarray as xr
from pyproj import Transformer

from tisearch.outputs.atomic import atomic_output
from tisearch.outputs.cf import CONVENTIONS, history_line, write_netcdf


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


STATUS_ATTRS = {"long_name": "particle status", "flag_meanings": "adrift beached outside_currents",
                "flag_values": np.array([0, 1, 2], np.int8)}


def _netcdf_lock():
    """xarray's lock around its netCDF4 calls (reads of the currents among them), or None where this
    xarray has none by that name: then :class:`TrajectoryStream` writes in the caller's thread."""
    try:
        from xarray.backends.netCDF4_ import NETCDF4_PYTHON_LOCK
    except ImportError:
        return None
    return NETCDF4_PYTHON_LOCK


_NO_LOCK = nullcontext()


class TrajectoryStream:
    """Write an OpenDrift-layout CF trajectory file (as :func:`trajectory_dataset`) column by column.

    The file has ``lon``, ``lat`` (float32, degrees) and ``status`` (int8, :data:`STATUS_ATTRS`) on
    ``(trajectory, time)``, preallocated to the known output times, chunked ``(trajectory block,
    time block)`` and zlib-compressed (level 1 with byte shuffle: the low mantissa bytes of
    positions are noise, and higher levels cost several times the time for a few per cent of size).
    :meth:`write` buffers one time block of columns and writes it whole, so memory is about
    ``3 * n * time_block`` values (flat in the drift's length) and each chunk is compressed once.
    With ``background`` a full block is compressed and written by a writer thread while the caller
    drifts on (two blocks of memory): the compression took a quarter of a ``drift`` command's time.
    Every netCDF call, the writer's and xarray's reads of the currents in the caller's thread, holds
    xarray's netCDF4 lock (HDF5 is not thread-safe; :func:`_netcdf_lock`).
    Attributes follow :mod:`tisearch.outputs.cf` (Conventions, history, time in ``seconds since``
    the first time, ``standard_name = "time"``, ``axis = "T"``; no ``_FillValue`` on coordinates).

    Use as a context manager: the file is written to a temporary file beside ``path`` and renamed
    over it only when the block ends without an error and every time was written
    (:func:`tisearch.outputs.atomic.atomic_output`); otherwise nothing is left.

    Parameters
    ----------
    path : str or Path
        The trajectory file.
    n : int
        Number of trajectories.
    times : array of datetime64, shape (T,)
        The output times (UTC), increasing.
    title : str
        The ``title`` attribute.
    attrs : dict, optional
        More global attributes.
    history : str, optional
        What made the file (a command line), for ``history``.
    per_trajectory : dict, optional
        Name to attrs of float32 variables along ``trajectory``, filled by :meth:`set` before the end.
    time_block : int
        Output times per chunk (and per buffered write).
    trajectory_block : int
        Most trajectories per chunk (the blocks are made equal).
    background : bool
        Compress and write full blocks in a writer thread (where xarray's lock is at hand).
    before_block : callable, optional
        ``before_block(k)``, called in the caller's thread as a full block goes to the writer, ``k`` the
        next output time's index: the ``drift`` job reads its next block's currents there
        (:meth:`tisearch.ocean.flow.FlowField.prefetch`), so that its reads need not wait for the writer.
    """

    def __init__(self, path, n: int, times, title: str, attrs: dict | None = None, history: str | None = None,
                 per_trajectory: dict | None = None, time_block: int = 24, trajectory_block: int = 16384,
                 background: bool = True, before_block=None):
        self.path = Path(path)
        self.n = int(n)
        self.times = np.asarray(times).astype("datetime64[ns]")
        self.title, self.attrs, self.history = title, dict(attrs or {}), history
        self.per_trajectory = dict(per_trajectory or {})
        self.tb = max(1, min(int(time_block), self.times.size))
        # equal blocks (7 of 14 286 for 1e5, not 6 of 16 384 and a padded seventh): no chunk is mostly padding
        blocks = -(-max(self.n, 1) // max(1, int(trajectory_block)))
        self.nb = max(1, -(-self.n // blocks))
        self.k = 0  # columns written or buffered
        self._done: set[str] = set()
        self._lock = _netcdf_lock() if background else None
        self._pool = None  # the writer thread
        self._pending = None  # its block being written (a Future)
        self._before_block = before_block

    def __enter__(self) -> TrajectoryStream:
        import netCDF4

        self._stack = ExitStack()
        tmp = self._stack.enter_context(atomic_output(self.path, ".nc"))
        self._nc = None
        # Every write is whole chunks: with no chunk cache each is compressed and written at once.
        # HDF5's default (64 MiB per variable, taken when the file is made) would hold them until
        # close, and grow the memory with the drift's length; per-variable settings come too late.
        cache = netCDF4.get_chunk_cache()
        netCDF4.set_chunk_cache(0, 1, 1.0)
        try:
            self._nc = netCDF4.Dataset(tmp, "w", format="NETCDF4")
            self._define(self._nc)
        except BaseException:
            self._close_quietly()
            self._stack.__exit__(*sys.exc_info())
            raise
        finally:
            netCDF4.set_chunk_cache(*cache)
        self._buf = self._block()
        self._spare = None  # the buffers of the block the writer has (reused once it is done)
        self._k0 = 0
        if self._lock is not None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="tisearch-trajectory-writer")
        return self

    def _block(self) -> dict:
        return {"lon": np.empty((self.tb, self.n), np.float32), "lat": np.empty((self.tb, self.n), np.float32),
                "status": np.empty((self.tb, self.n), np.int8)}

    def _define(self, nc) -> None:
        nc.createDimension("trajectory", self.n)
        nc.createDimension("time", self.times.size)
        t0 = self.times[0].astype("datetime64[s]")
        ref = str(t0).replace("T", " ")
        traj = nc.createVariable("trajectory", "i4", ("trajectory",), fill_value=False)
        traj.setncatts({"cf_role": "trajectory_id", "long_name": "trajectory number", "units": "1"})
        traj[:] = np.arange(1, self.n + 1, dtype=np.int32)
        tv = nc.createVariable("time", "f8", ("time",), fill_value=False)
        tv.setncatts({"long_name": "time", "standard_name": "time", "axis": "T", "units": f"seconds since {ref}",
                      "calendar": "proleptic_gregorian"})
        tv[:] = (self.times - t0.astype("datetime64[ns]")) / np.timedelta64(1, "s")
        chunks = (self.nb, self.tb)
        packed = {"zlib": True, "complevel": 1, "shuffle": True, "chunksizes": chunks, "fill_value": False}
        for name, units in (("lon", "degrees_east"), ("lat", "degrees_north")):
            long = {"lon": "longitude", "lat": "latitude"}[name]
            v = nc.createVariable(name, "f4", ("trajectory", "time"), **packed)
            v.setncatts({"standard_name": long, "long_name": long, "units": units})
        v = nc.createVariable("status", "i1", ("trajectory", "time"), **packed)
        v.setncatts(STATUS_ATTRS)
        for name, a in self.per_trajectory.items():
            v = nc.createVariable(name, "f4", ("trajectory",), zlib=True, complevel=1, shuffle=True,
                                  fill_value=False)
            v.setncatts(dict(a))
        nc.setncatts({"Conventions": CONVENTIONS, "featureType": "trajectory", "title": self.title, **self.attrs,
                      "history": history_line(self.history or "written")})

    def write(self, lon, lat, status) -> None:
        """Append the positions at the next output time: lon, lat (degrees) and status, each shape (n,)."""
        if self.k >= self.times.size:
            raise ValueError(f"all {self.times.size} output times are written already")
        j = self.k - self._k0
        lon = np.asarray(lon, np.float64)
        self._buf["lon"][j] = np.where(lon > 180.0, lon - 360.0, lon)
        self._buf["lat"][j] = lat
        self._buf["status"][j] = status
        self.k += 1
        if self.k - self._k0 == self.tb or self.k == self.times.size:
            self._flush()

    def _flush(self) -> None:
        m = self.k - self._k0
        if m and self._pool is None:
            self._write_block(self._buf, self._k0, self.k)
        elif m:
            self._wait()  # one block at a time: its error is raised here, and its buffers are free again
            if self._before_block is not None and self.k < self.times.size:
                self._before_block(self.k)
            self._pending = self._pool.submit(self._write_block, self._buf, self._k0, self.k)
            self._buf, self._spare = self._spare or self._block(), self._buf
        self._k0 = self.k

    def _write_block(self, buf: dict, k0: int, k1: int) -> None:
        with self._lock or _NO_LOCK:
            for name, b in buf.items():
                self._nc[name][:, k0:k1] = b[:k1 - k0].T

    def _wait(self) -> None:
        """Wait for the writer's block; raise its error."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def _stop_writer(self) -> None:
        """Wait for the writer (quietly: an error is being raised already) and end its thread."""
        if self._pool is not None:
            try:
                self._wait()
            except Exception:
                pass
            self._pool.shutdown(wait=True)
            self._pool = None

    def set(self, name: str, values) -> None:
        """Fill the per-trajectory variable ``name`` (declared in ``per_trajectory``), shape (n,)."""
        if name not in self.per_trajectory:
            raise KeyError(f"{name} is not a per-trajectory variable of this file")
        with self._lock or _NO_LOCK:
            self._nc[name][:] = np.asarray(values, np.float32)
        self._done.add(name)

    def _close_quietly(self) -> None:
        self._stop_writer()
        try:
            if self._nc is not None and self._nc.isopen():
                with self._lock or _NO_LOCK:
                    self._nc.close()
        except Exception:  # the error being raised already says what went wrong
            pass

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                missing = sorted(set(self.per_trajectory) - self._done)
                if self.k != self.times.size or missing:
                    raise RuntimeError(f"{self.path}: {self.k} of {self.times.size} output times written"
                                       + (f", {', '.join(missing)} not set" if missing else ""))
                self._wait()  # the writer's last block: its error (a full disk) is raised here
                self._stop_writer()
                with self._lock or _NO_LOCK:
                    self._nc.close()  # HDF5 writes its last chunks here: a full disk fails here
            except BaseException:
                self._close_quietly()
                self._stack.__exit__(*sys.exc_info())
                raise
        else:
            self._close_quietly()
        return bool(self._stack.__exit__(exc_type, exc, tb))
