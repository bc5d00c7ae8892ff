"""Snapshots read in blocks: the same bits as one read each, whatever the layout, the files or the walk."""

from __future__ import annotations

import netCDF4
import numpy as np
import xarray as xr

from tisearch.ocean import flow as flow_mod
from tisearch.ocean.currents import open_currents
from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid, Plane

T0 = np.datetime64("2024-01-01T00:00", "ns")
HOUR = np.timedelta64(1, "h")


def _fields(lon, lat, k):
    lo, la = np.meshgrid(np.radians(lon), np.radians(lat))
    return np.cos(lo) * np.cos(la) + 0.013 * k, np.sin(2 * lo) * np.cos(la) - 0.007 * k


def _write(path, lon, lat, ks, land=None):
    """A CF file of snapshots ``ks`` (hourly from T0), float32, NaN where ``land``."""
    u = np.stack([_fields(lon, lat, k)[0] for k in ks]).astype(np.float32)
    v = np.stack([_fields(lon, lat, k)[1] for k in ks]).astype(np.float32)
    if land is not None:
        u[:, land] = np.nan
        v[:, land] = np.nan
    dims = ("time", "latitude", "longitude")
    xr.Dataset({"uo": (dims, u, {"units": "m s-1", "standard_name": "eastward_sea_water_velocity"}),
                "vo": (dims, v, {"units": "m s-1", "standard_name": "northward_sea_water_velocity"})},
               coords={"time": T0 + np.asarray(ks) * HOUR, "latitude": lat, "longitude": lon}).to_netcdf(path)
    return path


def _hycom(path, nt=9):
    """int16, scale_factor and _FillValue, a depth dimension, descending latitudes: HYCOM's decoding."""
    lon, lat = np.linspace(100.0, 106.0, 7), np.linspace(-25.0, -30.0, 6)
    with netCDF4.Dataset(path, "w") as nc:
        for d, n in (("time", nt), ("depth", 2), ("lat", lat.size), ("lon", lon.size)):
            nc.createDimension(d, n)
        t = nc.createVariable("time", "f8", ("time",))
        t.units = "hours since 2000-01-01 00:00:00"
        t[:] = 210000.0 + 3.0 * np.arange(nt)
        nc.createVariable("depth", "f8", ("depth",))[:] = [0.0, 2.0]
        nc.createVariable("lat", "f8", ("lat",))[:] = lat
        nc.createVariable("lon", "f8", ("lon",))[:] = lon
        rng = np.random.default_rng(3)
        for name in ("water_u", "water_v"):
            var = nc.createVariable(name, "i2", ("time", "depth", "lat", "lon"), fill_value=-30000)
            var.set_auto_maskandscale(False)
            var.scale_factor, var.add_offset, var.units = np.float32(0.001), np.float32(0.0), "m/s"
            raw = rng.integers(-2000, 2000, (nt, 2, lat.size, lon.size)).astype(np.int16)
            raw[:, :, 0, :2] = -30000
            var[:] = raw
    return path


def _one_by_one(c):
    out = []
    for i in range(c.times.size):
        c._cache.clear()
        out.append(c.snapshot(i))
    return out


def _same(a, b):
    return len(a) == len(b) and all(np.array_equal(x[0], y[0], equal_nan=True) and
                                    np.array_equal(x[1], y[1], equal_nan=True) for x, y in zip(a, b, strict=True))


def test_block_reads_equal_single_reads_across_layouts(tmp_path):
    """HYCOM's int16 decoding at a depth, a box across a 0..360 file's seam (two slices of longitude), and
    three files joined in time with a repeated time: every block is the snapshots read one by one, bit for bit."""
    hy = open_currents(_hycom(tmp_path / "hy.nc"), depth_index=1)
    assert _same(hy.snapshots(0, hy.times.size), _one_by_one(hy))
    assert _same(hy.snapshots(2, 5), _one_by_one(hy)[2:5]) and hy.snapshots(4, 4) == []

    lon, lat = np.arange(0.0, 360.0, 5.0), np.arange(-40.0, 41.0, 5.0)
    land = np.zeros((lat.size, lon.size), bool)
    land[3, 2] = land[5, -1] = True
    seam = open_currents(_write(tmp_path / "g.nc", lon, lat, range(6), land), box=(-20.0, 20.0, -10.0, 10.0))
    assert len(seam._grids[0].lon_runs) == 2
    assert _same(seam.snapshots(0, 6), _one_by_one(seam))

    lon, lat = np.linspace(100.0, 104.0, 5), np.linspace(-30.0, -27.0, 4)
    paths = [_write(tmp_path / f"d{s}.nc", lon, lat, range(s, s + 4)) for s in (0, 3, 7)]
    joined = open_currents([str(p) for p in paths])
    assert joined.times.size == 11 and len(joined.files) == 3
    assert _same(joined.snapshots(0, 11), _one_by_one(joined))
    assert _same(joined.snapshots(2, 9), _one_by_one(joined)[2:9])


def _field(tmp_path, nt=40, block=True):
    lon, lat = np.linspace(100.0, 104.0, 9), np.linspace(-30.0, -27.0, 7)
    path = tmp_path / f"f{nt}.nc"
    c = open_currents(path if path.exists() else _write(path, lon, lat, range(nt)))
    plane = Plane(102.0, -28.5)
    f = FlowField.from_currents(c, plane, Grid(-1.0e5, -1.0e5, 1.0e4, 20, 20), T0)
    if not block:
        f._provider_block = None
    return f


def test_flow_intervals_the_same_forward_backward_and_in_jumps(tmp_path, monkeypatch):
    """The field's intervals, walked forward, backward and at random, equal those of a field reading one
    snapshot a call; blocks grow while the walk stays in sequence and never pass BLOCK_MOST."""
    monkeypatch.setattr(flow_mod, "BLOCK_MOST", 8)
    ref = _field(tmp_path, block=False)
    want = [ref.interval(i).copy() for i in range(39)]
    forward = _field(tmp_path)
    sizes = []
    got = []
    for i in range(39):
        got.append(forward.interval(i).copy())
        sizes.append(forward._block)
    assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
    assert max(sizes) == 8 and sizes[0] == 2
    assert forward.snapshots_loaded == 40  # each snapshot converted once, as reading one a call does

    backward = _field(tmp_path)
    got = [backward.interval(i).copy() for i in range(38, -1, -1)][::-1]
    assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
    assert backward._block == 8

    jumps = _field(tmp_path)
    for i in np.random.default_rng(5).integers(0, 39, 30):
        assert np.array_equal(jumps.interval(int(i)), want[int(i)])
    assert jumps._block <= 4


def test_perturbed_field_reads_blocks_of_its_base(tmp_path):
    """A forcing member's field (scale and offset on the sea nodes) reads its base's blocks: the same bits as
    its base read one snapshot a call and shifted."""
    base, single = _field(tmp_path), _field(tmp_path, block=False)
    a, b = base.perturbed(1.1, (0.02, -0.01)), single.perturbed(1.1, (0.02, -0.01))
    assert a._provider_block is not None and b._provider_block is None
    for i in range(0, 39, 3):
        assert np.array_equal(a.interval(i), b.interval(i))
