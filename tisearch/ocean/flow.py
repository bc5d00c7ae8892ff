"""Velocity fields as the drift kernels read them: node grid, snapshots, land, streamed.

A :class:`FlowField` serves velocity snapshots at its times, converted lazily and at most
four at a time (SNAPSHOTS_KEPT), so memory does not grow with the length of a drift. Two layouts:

* on the currents' own lon/lat grid (:meth:`FlowField.from_currents`): eastward/northward
  velocities exactly as the file holds them, land (NaN) as zero velocity; the kernels map
  each particle from the plane to the sphere and back by the closed-form projection, so
  nothing is regridded and the only interpolation is the kernel's bilinear-in-lon/lat,
  linear-in-time sampling (``kernels/drift.py``);
* on a uniform plane grid (:meth:`FlowField.from_arrays`, :meth:`FlowField.from_function`):
  plane-axis velocities at cell centres (analytic and idealised fields).

Either way ``grid`` is a plane rectangle (for the currents: the one inscribed in their
lon/lat box) and ``land`` a plane raster on it, which the search uses for its own land
mask; the kernels use :attr:`FlowField.nodes` and :attr:`FlowField.node_land`.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tisearch.errors import InputError
from tisearch.ocean.plane import EARTH_RADIUS_M, Grid, Plane

# A search drifts three populations on their own clocks (tracers up to 10 min ahead, targets at the
# step, coverage samples up to an hour behind), which straddle a snapshot boundary for part of every
# window: with one interval kept they reread the file in turn (benchmarks/diagnostics/count_interval_reads.py
# counts the reads). Three intervals (four snapshots) serve them all; each is (nb, na, 4) floats.
SNAPSHOTS_KEPT = 4
INTERVALS_KEPT = 3
# A field whose provider reads a block of snapshots at once (a file's reader: one call's work a block, not a
# snapshot) reads ahead in the direction it is walked: 2 snapshots at a jump, doubling while the reads stay in
# sequence, up to BLOCK_MOST and BLOCK_BYTES of float64 (u, v) held ahead (benchmarks/speed/bench_drift_plan.py).
BLOCK_MOST = 32
BLOCK_BYTES = 32 << 20


@dataclass(frozen=True)
class Nodes:
    """The velocity nodes as the kernels take them (see ``kernels/drift.py``).

    Attributes
    ----------
    a0, b0 : float
        First node: plane metres (plane layout) or lon/lat in radians (geo layout).
    ia, ib : float
        Inverse node spacing (1/m or 1/rad).
    na, nb : int
        Node counts; arrays are (nb, na).
    geo : int
        1 on the currents' own lon/lat grid, 0 on a plane grid.
    lam0, sp0, cp0 : float
        The plane's centre longitude (rad) and the sine and cosine of its centre latitude.
    radius_m : float
        The sphere's radius (m): the plane's.
    """

    a0: float
    b0: float
    ia: float
    ib: float
    na: int
    nb: int
    geo: int = 0
    lam0: float = 0.0
    sp0: float = 0.0
    cp0: float = 1.0
    radius_m: float = EARTH_RADIUS_M

    def params(self) -> tuple:
        """The scalars in the kernels' order: a0, b0, ia, ib, na, nb, lam0, sp0, cp0, R."""
        return (float(self.a0), float(self.b0), float(self.ia), float(self.ib), int(self.na), int(self.nb),
                float(self.lam0), float(self.sp0), float(self.cp0), float(self.radius_m))

    @staticmethod
    def of_grid(grid: Grid) -> Nodes:
        """A plane grid's cell centres as nodes."""
        return Nodes(grid.x0 + 0.5 * grid.dx, grid.y0 + 0.5 * grid.dx, 1.0 / grid.dx, 1.0 / grid.dx,
                     grid.nx, grid.ny)


def _uniform_axis(axis, label, name) -> tuple[float, float]:
    """(first value, step) of a uniformly spaced ascending axis (degrees); InputError otherwise."""
    a = np.asarray(axis, np.float64)
    if a.size < 2:
        raise InputError(label, name, "at least two grid nodes along each axis", got=f"{a.size}")
    step = (a[-1] - a[0]) / (a.size - 1)
    # float32 coordinates in files err by ~1e-6 degrees; a non-uniform axis by a good part of a cell
    if np.max(np.abs(a - (a[0] + step * np.arange(a.size)))) > 1e-3 * step:
        raise InputError(label, name, "uniformly spaced coordinates within the drift's box",
                         got=f"spacings {np.diff(a).min():g} .. {np.diff(a).max():g} degrees")
    return float(a[0]), float(step)


class FlowField:
    """Velocity snapshots on a node grid (the currents' own, or a plane grid).

    Parameters
    ----------
    grid : Grid
        The plane rectangle the field covers (for a plane layout: its velocity grid, values
        at cell centres).
    times_s : array of float
        Snapshot times (s since the field's reference time ``t_ref``), ascending.
    provider : callable
        ``provider(i) -> (u, v)``: arrays (nb, na) of m/s, plane axes (plane layout) or
        east/north (geo layout), finite everywhere.
    land : array of bool or uint8, (grid.ny, grid.nx)
        Land on the plane raster ``grid``.
    t_ref : numpy.datetime64, optional
        The datetime of ``times_s == 0``.
    dtype : numpy dtype
        Float dtype of the arrays handed to kernels.
    nodes : Nodes, optional
        The velocity nodes; default the cell centres of ``grid``.
    node_land : array (nb, na), optional
        Land on the nodes (a particle whose nearest node is land beaches); default ``land``.
    provider_block : callable, optional
        ``provider_block(i0, i1) -> [(u, v), ...]``: snapshots i0 .. i1 - 1 at once, each as ``provider``
        gives it (bit for bit); the field then reads ahead a block at a time (BLOCK_MOST).
    """

    def __init__(self, grid: Grid, times_s, provider: Callable, land, t_ref=None, dtype=np.float64,
                 description: str = "", nodes: Nodes | None = None, node_land=None,
                 provider_block: Callable | None = None):
        self.grid = grid
        self.times_s = np.asarray(times_s, dtype=np.float64)
        if self.times_s.ndim != 1 or self.times_s.size < 1:
            raise ValueError("a flow field needs at least one snapshot time")
        if self.times_s.size > 1 and np.any(np.diff(self.times_s) <= 0):
            raise ValueError("snapshot times must be strictly ascending")
        self._provider = provider
        self._provider_block = provider_block
        self._ahead: dict[int, tuple] = {}  # snapshots read ahead in a block, as the provider gives them
        self._walk = (0, 0)  # the next index of a sequential walk and its step (+1 or -1; 0 before the first)
        self._block = 1  # the size of the last block read
        self.land = np.ascontiguousarray(np.asarray(land, dtype=np.uint8))
        self.nodes = Nodes.of_grid(grid) if nodes is None else nodes
        self.node_land = self.land if node_land is None else np.ascontiguousarray(
            np.asarray(node_land, dtype=np.uint8))
        self.t_ref = t_ref
        self.dtype = np.dtype(dtype)
        self.description = description
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._pairs: OrderedDict[int, np.ndarray] = OrderedDict()
        self._pinned: dict[int, np.ndarray] = {}  # intervals read ahead (prefetch), kept until the next one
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
        """The currents on their own lon/lat grid, for particles on ``plane``.

        Snapshots are the reader's east/north velocities untouched, land and fill (NaN) set
        to zero; a node where the first snapshot has no velocity is land (the reader's
        definition), and a particle whose nearest node is land beaches. ``grid`` is only the
        plane rectangle the search may use (its ``land`` raster takes the nearest node).
        """
        label = currents.files[0] if currents.files else "currents"
        lon_first, dlon = _uniform_axis(currents.lon, label, "longitude")
        lat_first, dlat = _uniform_axis(currents.lat, label, "latitude")
        # the kernel's longitudes are lam0 + (-pi..pi]: put the axis in the plane's window
        mid = lon_first + 0.5 * dlon * (currents.lon.size - 1)
        lon_first -= 360.0 * np.round((mid - plane.lon0) / 360.0)
        phi0 = np.deg2rad(plane.lat0)
        nodes = Nodes(np.deg2rad(lon_first), np.deg2rad(lat_first), 1.0 / np.deg2rad(dlon), 1.0 / np.deg2rad(dlat),
                      currents.lon.size, currents.lat.size, 1, np.deg2rad(plane.lon0), np.sin(phi0),
                      np.cos(phi0), EARTH_RADIUS_M)
        node_land = currents.land_mask()
        # the search's raster: the nearest node of each plane cell centre (outside the nodes: land)
        lon, lat = plane.lonlat_grid(grid)
        fa = (np.mod(lon - lon_first + 180.0, 360.0) - 180.0) / dlon
        fb = (lat - lat_first) / dlat
        i, j = np.floor(fa + 0.5).astype(np.int64), np.floor(fb + 0.5).astype(np.int64)
        ok = (fa >= 0) & (fa <= nodes.na - 1) & (fb >= 0) & (fb <= nodes.nb - 1)
        land = np.ones(lon.shape, np.uint8)
        land[ok] = node_land[j[ok], i[ok]]
        times_s = (currents.times - np.datetime64(t_ref, "ns")) / np.timedelta64(1, "s")

        def provider(k):
            ue, vn = currents.snapshot(k)
            return np.nan_to_num(ue, nan=0.0), np.nan_to_num(vn, nan=0.0)

        def provider_block(k0, k1):
            return [(np.nan_to_num(ue, nan=0.0), np.nan_to_num(vn, nan=0.0)) for ue, vn in currents.snapshots(k0, k1)]

        return FlowField(grid, times_s, provider, land, t_ref=t_ref, dtype=dtype,
                         description=currents.describe(), nodes=nodes, node_land=node_land,
                         provider_block=provider_block)

    def perturbed(self, scale: float = 1.0, offset_ms=(0.0, 0.0)) -> FlowField:
        """This field with every sea node's velocity ``scale * (u, v) + offset_ms``: a forcing ensemble's copy.

        Parameters
        ----------
        scale : float
            Factor on the velocities (1).
        offset_ms : pair of float
            Constant added to (u, v) (m/s): east/north on the currents' own grid, plane axes otherwise.

        Returns
        -------
        FlowField
            The same nodes, land and times, its snapshots converted lazily from this field's; land nodes
            keep zero velocity (a particle does not drift onto them by the offset). ``self`` when
            ``scale`` is 1 and the offset 0.
        """
        du, dv = float(offset_ms[0]), float(offset_ms[1])
        scale = float(scale)
        if scale == 1.0 and du == 0.0 and dv == 0.0:
            return self
        sea = self.node_land == 0
        base, base_block = self._provider, self._provider_block

        def shifted(u, v):
            return np.where(sea, scale * np.asarray(u) + du, 0.0), np.where(sea, scale * np.asarray(v) + dv, 0.0)

        def provider(i):
            return shifted(*base(i))

        def provider_block(i0, i1):
            return [shifted(u, v) for u, v in base_block(i0, i1)]

        return FlowField(self.grid, self.times_s, provider, self.land, t_ref=self.t_ref, dtype=self.dtype,
                         description=f"{self.description} x {scale:g} + ({du:g}, {dv:g}) m/s", nodes=self.nodes,
                         node_land=self.node_land, provider_block=None if base_block is None else provider_block)

    def land_covering(self, plane: Plane, grid: Grid) -> np.ndarray:
        """Land on ``grid`` (ny, nx uint8) wherever any part of a cell is nearest to a land node.

        The drift beaches a particle whose *nearest node* is land; a search cell whose centre is
        at sea can still reach past the midline to a land node. Marking every cell that any of its
        k x k sample points (corners and edges included, k set so samples are closer than half a
        node spacing) puts on land keeps aircraft and the density off every point the drift calls
        land. Plane layouts (nodes at the grid's own cell centres) return ``land`` itself.
        """
        n = self.nodes
        if not n.geo:
            return self.land
        spacing_m = n.radius_m * min(1.0 / n.ia, 1.0 / n.ib) * max(n.cp0, 0.1)  # the nodes' smallest spacing
        k = int(min(9, max(3, np.ceil(2.0 * grid.dx / max(spacing_m, 1.0)) + 1)))
        frac = np.linspace(0.0, 1.0, k)
        land = np.zeros((grid.ny, grid.nx), bool)
        lam0 = np.rad2deg(n.lam0)
        for fy in frac:
            for fx in frac:
                xx, yy = np.meshgrid(grid.x0 + (np.arange(grid.nx) + fx) * grid.dx,
                                     grid.y0 + (np.arange(grid.ny) + fy) * grid.dx)
                lon, lat = plane.inverse(xx, yy)
                lon = lam0 + (np.mod(lon - lam0 + 180.0, 360.0) - 180.0)  # the kernel's window about lam0
                fa = (np.deg2rad(lon) - n.a0) * n.ia
                fb = (np.deg2rad(lat) - n.b0) * n.ib
                i, j = np.floor(fa + 0.5).astype(np.int64), np.floor(fb + 0.5).astype(np.int64)
                ok = (fa >= 0) & (fa <= n.na - 1) & (fb >= 0) & (fb <= n.nb - 1)
                hit = np.ones(lon.shape, bool)
                hit[ok] = self.node_land[j[ok], i[ok]] != 0
                land |= hit
        return land.astype(np.uint8)

    # ----------------------------------------------------------------- access
    def snapshot(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Snapshot ``i`` as C-contiguous arrays of the kernel dtype; the SNAPSHOTS_KEPT latest used are kept."""
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        u, v = self._provide(i)
        pair = (np.ascontiguousarray(u, dtype=self.dtype), np.ascontiguousarray(v, dtype=self.dtype))
        self.snapshots_loaded += 1
        self._cache[i] = pair
        while len(self._cache) > SNAPSHOTS_KEPT:
            self._cache.popitem(last=False)
        return pair

    def _provide(self, i: int) -> tuple:
        """Snapshot ``i`` as the provider gives it: from the block read ahead, or a new block where the field
        reads in blocks (in the direction of the walk, larger while it stays in sequence), else alone."""
        nt = self.times_s.size
        got = self._ahead.pop(i, None)
        if got is not None:
            self._walk = (i + self._walk[1], self._walk[1])
            return got
        if self._provider_block is None or nt == 1 or not 0 <= i < nt:
            return self._provider(i)
        nxt, step = self._walk
        if step == 0 or i != nxt:  # a jump: a small block, forward unless it came from above
            step = -1 if step and i < nxt else 1
            size = 2
        else:
            size = 2 * self._block
        nb, na = self.node_land.shape
        size = max(1, min(size, BLOCK_MOST, BLOCK_BYTES // (16 * nb * na)))
        i0, i1 = (i, min(nt, i + size)) if step > 0 else (max(0, i - size + 1), i + 1)
        block = self._provider_block(i0, i1)
        self._ahead = {k: pair for k, pair in zip(range(i0, i1), block, strict=True) if k != i}
        self._block = i1 - i0
        self._walk = (i + step, step)
        return block[i - i0]

    def interval(self, i: int) -> np.ndarray:
        """The velocities the kernels read over interval i: (nb, na, 4) = u, v at snapshot i, then at i + 1.

        Interleaved so that each bilinear corner's four values share one cache line (four separate
        arrays would cost four). A steady (one-snapshot) field repeats snapshot 0. The INTERVALS_KEPT
        latest used are kept, so memory stays that of a few snapshots however long the drift.
        """
        if i in self._pinned:
            return self._pinned[i]
        if i in self._pairs:
            self._pairs.move_to_end(i)
            return self._pairs[i]
        ua, va = self.snapshot(i)
        ub, vb = (ua, va) if self.times_s.size == 1 else self.snapshot(i + 1)
        self._pairs[i] = pair = np.ascontiguousarray(np.stack([ua, va, ub, vb], axis=-1))
        while len(self._pairs) > INTERVALS_KEPT:
            self._pairs.popitem(last=False)
        return pair

    def prefetch(self, t0: float, t1: float, most_bytes: int = 64 << 20) -> int:
        """Read the intervals of [t0, t1] (s) now and keep them until the next prefetch; return how many.

        The ``drift`` job reads ahead the intervals of its next block of output times while its writer
        thread compresses the last one: the reads would otherwise wait for the writer (both hold xarray's
        netCDF4 lock). At most ``most_bytes`` of intervals are kept (the first ones of the span).
        """
        keep, total = {}, 0
        for i, _, _ in self.intervals(t0, t1):
            pair = self._pinned.get(i)
            if pair is None:
                pair = self.interval(i)
            if keep and total + pair.nbytes > most_bytes:
                break
            keep[i] = pair
            total += pair.nbytes
        self._pinned = keep
        return len(keep)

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
