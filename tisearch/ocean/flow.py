"""Currents on the search plane: regridded, rotated into the plane's axes, streamed.

A :class:`FlowField` serves velocity snapshots on a uniform plane grid (the drift
grid) at the file's times, converted lazily and at most two at a time, so memory does
not grow with the length of a drift. Analytic fields (tests, idealised flows) enter
through :meth:`FlowField.from_arrays` / :meth:`FlowField.from_function`.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from tisearch.ocean.plane import Grid, Plane


class FlowField:
    """Velocity snapshots on a plane grid.

    Parameters
    ----------
    grid : Grid
        The drift grid (velocities at cell centres).
    times_s : array of float
        Snapshot times (s since the field's reference time ``t_ref``), ascending.
    provider : callable
        ``provider(i) -> (u, v)`` plane-axis velocities (m/s), arrays (ny, nx).
    land : array of bool or uint8, (ny, nx)
        Land cells (particles that enter one stop there).
    t_ref : numpy.datetime64, optional
        The datetime of ``times_s == 0``.
    dtype : numpy dtype
        Float dtype of the arrays handed to kernels.
    """

    def __init__(self, grid: Grid, times_s, provider: Callable, land, t_ref=None, dtype=np.float64,
                 description: str = ""):
        self.grid = grid
        self.times_s = np.asarray(times_s, dtype=np.float64)
        if self.times_s.ndim != 1 or self.times_s.size < 1:
            raise ValueError("a flow field needs at least one snapshot time")
        if self.times_s.size > 1 and np.any(np.diff(self.times_s) <= 0):
            raise ValueError("snapshot times must be strictly ascending")
        self._provider = provider
        self.land = np.ascontiguousarray(np.asarray(land, dtype=np.uint8))
        self.t_ref = t_ref
        self.dtype = np.dtype(dtype)
        self.description = description
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._pair_key: int | None = None
        self._pair: np.ndarray | None = None
        self.snapshots_loaded = 0  # how many conversions were done (streaming is tested on it)

    # ----------------------------------------------------------------- builders
    @staticmethod
    def from_arrays(grid: Grid, times_s, u, v, land=None, dtype=np.float64, t_ref=None) -> FlowField:
        """A field from in-memory arrays u, v of shape (nt, ny, nx) (plane axes, m/s)."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        land = np.zeros((grid.ny, grid.nx), np.uint8) if land is None else land
        return FlowField(grid, times_s, lambda i: (u[i], v[i]), land, t_ref=t_ref, dtype=dtype,
                         description="in-memory arrays")

    @staticmethod
    def from_function(grid: Grid, times_s, fn: Callable, land=None, dtype=np.float64, t_ref=None) -> FlowField:
        """A field sampled from ``fn(x, y, t) -> (u, v)`` (plane metres, seconds, m/s) at the grid's cells."""
        xx, yy = np.meshgrid(grid.x, grid.y)
        times = np.asarray(times_s, dtype=np.float64)
        land = np.zeros((grid.ny, grid.nx), np.uint8) if land is None else land
        return FlowField(grid, times, lambda i: fn(xx, yy, times[i]), land, t_ref=t_ref, dtype=dtype,
                         description="analytic function")

    @staticmethod
    def from_currents(currents, plane: Plane, grid: Grid, t_ref, dtype=np.float64) -> FlowField:
        """Regrid a :class:`tisearch.ocean.currents.Currents` onto ``grid`` of ``plane``.

        Each snapshot is interpolated bilinearly in lon/lat at the grid's cell centres
        (land as zero weight, renormalised by the water fraction), and the east/north
        components are rotated and scaled into the plane's axes. Cells whose water
        fraction is under one half, or that fall outside the file, are land.
        """
        from tisearch.ocean.currents import interp_bilinear

        lon, lat = plane.lonlat_grid(grid)
        # the file's longitude convention: bring the grid's longitudes into it
        if currents.lon.max() > 180.0:
            lon = np.mod(lon, 360.0)
        # projection Jacobian once: plane velocity = A @ (u_east, v_north)
        one, zero = np.ones_like(lon), np.zeros_like(lon)
        a11, a21 = plane.velocity_to_plane(lon, lat, one, zero)
        a12, a22 = plane.velocity_to_plane(lon, lat, zero, one)
        u0, v0 = currents.snapshot(0)
        _, wet = interp_bilinear(currents.lon, currents.lat, np.where(np.isfinite(u0), 1.0, np.nan),
                                 lon.ravel(), lat.ravel())
        land = (wet.reshape(lon.shape) < 0.5).astype(np.uint8)
        times_s = (currents.times - np.datetime64(t_ref, "ns")) / np.timedelta64(1, "s")

        def provider(i):
            ue, vn = currents.snapshot(i)
            ui, _ = interp_bilinear(currents.lon, currents.lat, ue, lon.ravel(), lat.ravel())
            vi, _ = interp_bilinear(currents.lon, currents.lat, vn, lon.ravel(), lat.ravel())
            ui = np.nan_to_num(ui.reshape(lon.shape))
            vi = np.nan_to_num(vi.reshape(lon.shape))
            up, vp = a11 * ui + a12 * vi, a21 * ui + a22 * vi
            up[land == 1] = 0.0
            vp[land == 1] = 0.0
            return up, vp

        return FlowField(grid, times_s, provider, land, t_ref=t_ref, dtype=dtype,
                         description=currents.describe())

    # ----------------------------------------------------------------- access
    def snapshot(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Snapshot ``i`` as C-contiguous arrays of the kernel dtype; at most two are kept."""
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        u, v = self._provider(i)
        pair = (np.ascontiguousarray(u, dtype=self.dtype), np.ascontiguousarray(v, dtype=self.dtype))
        self.snapshots_loaded += 1
        self._cache[i] = pair
        while len(self._cache) > 2:
            self._cache.popitem(last=False)
        return pair

    def interval(self, i: int) -> np.ndarray:
        """The velocities the kernels read over interval i: (ny, nx, 4) = u, v at snapshot i, then at i + 1.

        Interleaved so that each bilinear corner is one cache line (15 % faster RK4 than four
        separate arrays). A steady (one-snapshot) field repeats snapshot 0. Only the current
        interval is kept, so memory stays that of a few snapshots however long the drift.
        """
        if self._pair_key == i and self._pair is not None:
            return self._pair
        ua, va = self.snapshot(i)
        ub, vb = (ua, va) if self.times_s.size == 1 else self.snapshot(i + 1)
        self._pair = np.ascontiguousarray(np.stack([ua, va, ub, vb], axis=-1))
        self._pair_key = i
        return self._pair

    @property
    def start_s(self) -> float:
        return float(self.times_s[0])

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])

    def intervals(self, t0: float, t1: float):
        """Yield (i, a, b) for the snapshot intervals [times[i], times[i+1]] overlapping [t0, t1].

        ``a`` and ``b`` are the overlap's ends (s). A single-snapshot field is steady:
        it yields (0, t0, t1) with both ends of the interval being snapshot 0.
        """
        ts = self.times_s
        if ts.size == 1 or t1 <= t0:
            if t1 > t0:
                yield 0, t0, t1
            return
        i = int(np.clip(np.searchsorted(ts, t0, side="right") - 1, 0, ts.size - 2))
        while i < ts.size - 1 and ts[i] < t1:
            a, b = max(t0, ts[i]), min(t1, ts[i + 1])
            if b > a:
                yield i, a, b
            i += 1

    def covers(self, t0: float, t1: float) -> bool:
        return self.times_s.size == 1 or (self.times_s[0] <= t0 + 1e-6 and t1 <= self.times_s[-1] + 1e-6)
