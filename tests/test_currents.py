"""The currents reader: layouts, longitude conventions, laziness, time handling, errors."""

from __future__ import annotations

from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr
from xarray.backends import BackendArray
from xarray.core import indexing

from tisearch.errors import InputError
from tisearch.ocean.currents import open_currents

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CMEMS_2024 = DATA / "cmems_glo_cur_2024-01_1deg_5day.nc"
CMEMS_2021 = DATA / "cmems_glo_cur_2021-01_1deg_5day.nc"
needs_data = pytest.mark.skipif(not CMEMS_2024.is_file() or not CMEMS_2021.is_file(),
                                reason="../shared/data is absent")

T0 = np.datetime64("2024-01-01T00:00", "ns")
HOUR = np.timedelta64(1, "h")


def _u_field(lon, lat, k=0):
    """A smooth field periodic in longitude, so that either convention gives the same values."""
    lo, la = np.meshgrid(np.radians(lon), np.radians(lat))
    return np.cos(lo) * np.cos(la) + 0.1 * k


def _v_field(lon, lat, k=0):
    lo, la = np.meshgrid(np.radians(lon), np.radians(lat))
    return np.sin(2 * lo) * np.cos(la) - 0.05 * k


def _write_cf(path, lon, lat, times, u, v, names=("uo", "vo"), dims=("time", "latitude", "longitude"),
              u_attrs=None, v_attrs=None, coord_attrs=None):
    """A file written with xarray: u, v of shape (nt, nlat, nlon)."""
    coord_attrs = coord_attrs or {}
    ua = {"units": "m s-1", "standard_name": "eastward_sea_water_velocity"} if u_attrs is None else u_attrs
    va = {"units": "m s-1", "standard_name": "northward_sea_water_velocity"} if v_attrs is None else v_attrs
    ds = xr.Dataset(
        {names[0]: (dims, np.asarray(u, np.float32), ua), names[1]: (dims, np.asarray(v, np.float32), va)},
        coords={dims[0]: (dims[0], times, coord_attrs.get(dims[0], {})),
                dims[1]: (dims[1], np.asarray(lat, np.float64), coord_attrs.get(dims[1], {})),
                dims[2]: (dims[2], np.asarray(lon, np.float64), coord_attrs.get(dims[2], {}))})
    ds.to_netcdf(path)
    return path


def _global_file(path, lon, lat, nt=2):
    times = T0 + np.arange(nt) * 24 * HOUR
    u = np.stack([_u_field(lon, lat, k) for k in range(nt)])
    v = np.stack([_v_field(lon, lat, k) for k in range(nt)])
    return _write_cf(path, lon, lat, times, u, v)


# ------------------------------------------------------------------------- layouts
def test_hycom_int16_scale_fill(tmp_path):
    """int16 + scale_factor + _FillValue written raw with netCDF4: land decodes to NaN, values to 1e-3."""
    rng = np.random.default_rng(1)
    nt, nz, ny, nx = 2, 3, 5, 6
    true_u = np.round(rng.uniform(-2, 2, (nt, nz, ny, nx)), 3)
    true_v = np.round(rng.uniform(-2, 2, (nt, nz, ny, nx)), 3)
    land = np.zeros((ny, nx), bool)
    land[0, :2] = land[3, 4] = True
    path = tmp_path / "hycom.nc"
    with netCDF4.Dataset(path, "w") as nc:
        for d, n in (("time", nt), ("depth", nz), ("lat", ny), ("lon", nx)):
            nc.createDimension(d, n)
        t = nc.createVariable("time", "f8", ("time",))
        t.units = "hours since 2000-01-01 00:00:00"
        t[:] = [210000.0, 210003.0]
        nc.createVariable("depth", "f8", ("depth",))[:] = [0.0, 2.0, 4.0]
        nc.createVariable("lat", "f8", ("lat",))[:] = np.linspace(-30, -26, ny)
        nc.createVariable("lon", "f8", ("lon",))[:] = np.linspace(100, 105, nx)
        for name, vals in (("water_u", true_u), ("water_v", true_v)):
            var = nc.createVariable(name, "i2", ("time", "depth", "lat", "lon"), fill_value=-30000)
            var.set_auto_maskandscale(False)
            var.scale_factor, var.add_offset, var.units = 0.001, 0.0, "m/s"
            raw = np.round(vals / 0.001).astype(np.int16)
            raw[:, :, land] = -30000
            var[:] = raw
    c = open_currents(path)
    assert c.kind == "hycom" and c.variables == ("water_u", "water_v")
    assert c.times[0] == np.datetime64("2000-01-01", "ns") + 210000 * HOUR
    for depth in (0, 2):
        cd = open_currents(path, depth_index=depth)
        u, v = cd.snapshot(1)
        assert np.array_equal(np.isnan(u), land) and np.array_equal(np.isnan(v), land)
        np.testing.assert_allclose(u[~land], true_u[1, depth][~land], atol=1e-6)
        np.testing.assert_allclose(v[~land], true_v[1, depth][~land], atol=1e-6)
        assert u.dtype == np.float64
    assert np.array_equal(c.land_mask(), land)
    with pytest.raises(InputError, match="depth"):
        open_currents(path, depth_index=3)


def test_cmems_layout_nan_land_and_depth_dim(tmp_path):
    lon, lat = np.arange(80.0, 90.0, 1.0), np.arange(-40.0, -30.0, 1.0)
    u = np.stack([_u_field(lon, lat, k) for k in range(3)])[:, None]  # (time, depth=1, lat, lon)
    v = np.stack([_v_field(lon, lat, k) for k in range(3)])[:, None]
    u[:, :, 2:4, 5:8] = np.nan
    v[:, :, 2:4, 5:8] = np.nan
    times = T0 + np.arange(3) * 24 * HOUR
    dims = ("time", "depth", "latitude", "longitude")
    ds = xr.Dataset({"uo": (dims, u.astype(np.float32), {"units": "m s-1"}),
                     "vo": (dims, v.astype(np.float32), {"units": "m s-1"})},
                    coords={"time": times, "depth": ("depth", [0.494], {"positive": "down"}),
                            "latitude": lat, "longitude": lon})
    ds.to_netcdf(tmp_path / "cmems.nc")
    c = open_currents(tmp_path / "cmems.nc")
    assert c.kind == "cmems" and c.variables == ("uo", "vo")
    uu, vv = c.snapshot(2)
    np.testing.assert_allclose(uu, u[2, 0], atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(vv, v[2, 0], atol=1e-6, equal_nan=True)
    expected_land = np.zeros((10, 10), bool)
    expected_land[2:4, 5:8] = True
    assert np.array_equal(c.land_mask(), expected_land)


def test_cf_names_found_by_standard_name_only_and_cm_per_s(tmp_path):
    lon, lat = np.linspace(10, 20, 6), np.linspace(-5, 5, 4)
    times = T0 + np.arange(2) * 6 * HOUR
    u = np.stack([_u_field(lon, lat, k) for k in range(2)]) * 100.0  # cm/s
    v = np.stack([_v_field(lon, lat, k) for k in range(2)]) * 100.0
    _write_cf(tmp_path / "odd.nc", lon, lat, times, u, v, names=("ucur_sfc", "vcur_sfc"),
              dims=("tt", "yy", "xx"),
              u_attrs={"units": "cm/s",
                       "standard_name": "surface_eastward_sea_water_velocity_assuming_no_tide"},
              v_attrs={"units": "cm s-1",
                       "standard_name": "surface_northward_sea_water_velocity_assuming_no_tide"},
              coord_attrs={"tt": {"standard_name": "time"}, "yy": {"axis": "Y"},
                           "xx": {"standard_name": "longitude"}})
    c = open_currents(tmp_path / "odd.nc")
    assert c.kind == "cf" and c.variables == ("ucur_sfc", "vcur_sfc")
    uu, vv = c.snapshot(1)
    np.testing.assert_allclose(uu, _u_field(lon, lat, 1), atol=1e-5)
    np.testing.assert_allclose(vv, _v_field(lon, lat, 1), atol=1e-5)


def test_unknown_units_rejected(tmp_path):
    lon, lat = np.linspace(10, 20, 3), np.linspace(-5, 5, 3)
    u = np.zeros((1, 3, 3))
    _write_cf(tmp_path / "knots.nc", lon, lat, T0 + np.arange(1) * HOUR, u, u,
              u_attrs={"units": "knots"}, v_attrs={"units": "knots"})
    with pytest.raises(InputError, match="knots") as e:
        open_currents(tmp_path / "knots.nc")
    assert "units" in e.value.field


# ------------------------------------------------------------------------- longitude / latitude
def test_file_0_360_read_with_minus180_box(tmp_path):
    lon, lat = np.arange(0.0, 360.0, 5.0), np.arange(-60.0, 61.0, 5.0)
    path = _global_file(tmp_path / "g360.nc", lon, lat)
    c = open_currents(path, box=(-20.0, 20.0, -10.0, 10.0))
    # the box crosses the file's seam at 0: read as two slices, returned ascending in -180..180
    np.testing.assert_allclose(c.lon, np.arange(-25.0, 26.0, 5.0))
    np.testing.assert_allclose(c.lat, np.arange(-15.0, 16.0, 5.0))
    u, v = c.snapshot(1)
    np.testing.assert_allclose(u, _u_field(c.lon, c.lat, 1), atol=1e-6)
    np.testing.assert_allclose(v, _v_field(c.lon, c.lat, 1), atol=1e-6)


def test_file_minus180_read_with_0_360_box(tmp_path):
    lon, lat = np.arange(-180.0, 180.0, 5.0), np.arange(-60.0, 61.0, 5.0)
    path = _global_file(tmp_path / "g180.nc", lon, lat)
    c = open_currents(path, box=(170.0, 200.0, 0.0, 20.0))  # across the antimeridian, given in 0..360
    np.testing.assert_allclose(c.lon, np.arange(165.0, 206.0, 5.0))
    assert np.all(np.diff(c.lon) > 0)
    u, v = c.snapshot(0)
    np.testing.assert_allclose(u, _u_field(c.lon, c.lat, 0), atol=1e-6)
    np.testing.assert_allclose(v, _v_field(c.lon, c.lat, 0), atol=1e-6)
    # the same box in -180..180 cannot be ordered: the message says how to give it
    with pytest.raises(InputError, match="0..360") as e:
        open_currents(path, box=(170.0, -160.0, 0.0, 20.0))
    assert e.value.field == "box"


def test_descending_latitudes_flipped_with_the_field(tmp_path):
    lon = np.linspace(100.0, 110.0, 5)
    lat = np.array([10.0, 7.0, 2.0, 0.0, -5.0, -6.0])  # descending and irregular
    u = np.broadcast_to(lat[:, None], (6, 5))[None] * np.ones((2, 1, 1))  # u = latitude
    v = np.broadcast_to(lon[None, :] - 100.0, (6, 5))[None] * np.ones((2, 1, 1))
    _write_cf(tmp_path / "desc.nc", lon, lat, T0 + np.arange(2) * HOUR, u, v)
    c = open_currents(tmp_path / "desc.nc")
    np.testing.assert_array_equal(c.lat, lat[::-1])
    uu, vv = c.snapshot(0)
    np.testing.assert_allclose(uu, np.broadcast_to(c.lat[:, None], uu.shape), atol=1e-6)
    np.testing.assert_allclose(vv[0], lon - 100.0, atol=1e-6)
    cb = open_currents(tmp_path / "desc.nc", box=(102.0, 108.0, -4.0, 6.0))
    np.testing.assert_array_equal(cb.lat, [-5.0, 0.0, 2.0, 7.0])  # one row beyond each edge
    np.testing.assert_allclose(cb.snapshot(0)[0][:, 0], cb.lat, atol=1e-6)


def test_box_reads_only_the_box_and_matches_the_full_read(tmp_path):
    lon, lat = np.arange(0.0, 360.0, 2.0), np.arange(-80.0, 81.0, 2.0)
    path = _global_file(tmp_path / "g.nc", lon, lat)
    box = (101.0, 111.0, -31.0, -21.0)  # edges between nodes: five nodes inside + one each side
    c = open_currents(path, box=box)
    np.testing.assert_allclose(c.lon, np.arange(100.0, 113.0, 2.0))
    np.testing.assert_allclose(c.lat, np.arange(-32.0, -19.0, 2.0))
    u, _ = c.snapshot(1)
    assert u.shape == (7, 7)
    with netCDF4.Dataset(path) as nc:  # an independent read of the same cells
        i = np.searchsorted(lon, 100.0)
        j = np.searchsorted(lat, -32.0)
        np.testing.assert_allclose(u, nc["uo"][1, j:j + 7, i:i + 7], atol=0)


class _Recorder(BackendArray):
    """A lazily indexed array that records the hyperslabs read from it."""

    def __init__(self, data, log):
        self.data, self.log = data, log
        self.shape, self.dtype = data.shape, data.dtype

    def __getitem__(self, key):
        return indexing.explicit_indexing_adapter(key, self.shape, indexing.IndexingSupport.BASIC,
                                                  self._raw)

    def _raw(self, key):
        out = self.data[key]
        self.log.append(np.shape(out))
        return out


def test_lazy_reads_only_one_time_of_the_box():
    lon, lat = np.arange(0.0, 360.0, 1.0), np.arange(-80.0, 81.0, 1.0)
    nt = 4
    u = np.stack([_u_field(lon, lat, k) for k in range(nt)])
    log: list = []
    dims = ("time", "lat", "lon")
    ds = xr.Dataset(
        {"uo": xr.Variable(dims, indexing.LazilyIndexedArray(_Recorder(u, log)), {"units": "m/s"}),
         "vo": xr.Variable(dims, indexing.LazilyIndexedArray(_Recorder(-u, log)), {"units": "m/s"})},
        coords={"time": T0 + np.arange(nt) * HOUR, "lat": lat, "lon": lon})
    c = open_currents(ds, box=(-10.0, 10.0, -30.0, -20.0))
    assert log == []  # opening reads no velocity
    uu, vv = c.snapshot(2)
    assert uu.shape == (13, 23)
    # the box straddles lon 0 of a 0..360 grid: two slices per component, nothing else
    assert sorted(log) == sorted([(13, 12), (13, 11)] * 2)
    np.testing.assert_allclose(uu, _u_field(c.lon, c.lat, 2), atol=1e-12)
    np.testing.assert_allclose(vv, -uu)


def test_box_outside_the_file(tmp_path):
    lon, lat = np.linspace(80.0, 100.0, 11), np.linspace(-40.0, -20.0, 11)
    path = _global_file(tmp_path / "regional.nc", lon, lat)
    for box in ((70.0, 90.0, -30.0, -25.0), (85.0, 95.0, -45.0, -25.0), (120.0, 130.0, -30.0, -25.0)):
        with pytest.raises(InputError, match="regional.nc") as e:
            open_currents(path, box=box)
        assert e.value.field == "box"
    c = open_currents(path, box=(80.0, 100.0, -40.0, -20.0))  # exactly the file: no margin to add
    np.testing.assert_allclose(c.lon, lon)


# ------------------------------------------------------------------------- time
def _day_files(tmp_path, starts):
    """Files with 3 daily snapshots each; u holds the day number since T0 everywhere."""
    lon, lat = np.linspace(100, 104, 3), np.linspace(-30, -28, 3)
    paths = []
    for s in starts:
        days = s + np.arange(3)
        u = np.broadcast_to(days[:, None, None], (3, 3, 3)).astype(float)
        paths.append(_write_cf(tmp_path / f"day{s:02d}.nc", lon, lat, T0 + days * 24 * HOUR, u, -u))
    return paths


def test_glob_and_list_concatenate_in_time(tmp_path):
    paths = _day_files(tmp_path, [2, 0, 4])  # day02: 2,3,4 overlaps day04: 4,5,6 at day 4
    for source in (str(tmp_path / "day*.nc"), [paths[2], paths[0], str(paths[1])]):
        c = open_currents(source)
        days = (c.times - T0) / (24 * HOUR)
        np.testing.assert_array_equal(days, np.arange(7))
        for i in range(7):
            u, v = c.snapshot(i)
            assert np.all(u == i) and np.all(v == -i)
        assert len(c.files) == 3


def test_time_range_keeps_only_the_bracketing_snapshots(tmp_path):
    paths = _day_files(tmp_path, [0, 3, 6])
    c = open_currents(paths, time_range=(T0 + 30 * HOUR, T0 + 96 * HOUR))  # day 1.25 .. day 4
    np.testing.assert_array_equal((c.times - T0) / (24 * HOUR), [1, 2, 3, 4])
    assert c.snapshot(0)[0][0, 0] == 1 and c.snapshot(3)[0][0, 0] == 4
    assert len(c.files) == 2  # day06.nc holds none of them
    i, frac = c.bracket(T0 + 30 * HOUR)
    assert (i, frac) == (0, pytest.approx(0.25))
    assert c.bracket(T0 + 96 * HOUR) == (2, 1.0)
    with pytest.raises(InputError) as e:
        c.bracket(T0 + 97 * HOUR)
    assert e.value.field == "time"


def test_time_range_not_covered(tmp_path):
    (path,) = _day_files(tmp_path, [0])
    with pytest.raises(InputError, match="day00.nc") as e:
        open_currents(path, time_range=(T0 + 12 * HOUR, T0 + 72 * HOUR))
    assert e.value.field == "time"
    assert "2024-01-01T12:00:00 .. 2024-01-04" in e.value.expected
    assert e.value.got == "2024-01-01 .. 2024-01-03"


def test_time_shift_relabels(tmp_path):
    (path,) = _day_files(tmp_path, [0])
    shift = np.datetime64("2014-01-01", "ns") - T0
    c = open_currents(path, time_shift=shift, time_range=(np.datetime64("2014-01-01T06"),
                                                          np.datetime64("2014-01-02T06")))
    np.testing.assert_array_equal(c.times, np.datetime64("2014-01-01", "ns") + np.arange(3) * 24 * HOUR)
    with pytest.raises(InputError, match="time_shift"):
        open_currents(path, time_shift=shift, time_range=(T0, T0 + HOUR))  # the 2024 labels are gone
    with pytest.raises(InputError) as e:
        open_currents(path, time_shift=5)  # a number without a unit
    assert e.value.field == "time_shift"


def test_non_monotonic_time(tmp_path):
    lon, lat = np.linspace(100, 104, 3), np.linspace(-30, -28, 3)
    u = np.zeros((3, 3, 3))
    _write_cf(tmp_path / "bad_t.nc", lon, lat, T0 + np.array([0, 2, 1]) * HOUR, u, u)
    with pytest.raises(InputError, match="bad_t.nc") as e:
        open_currents(tmp_path / "bad_t.nc")
    assert e.value.field == "time" and "increasing" in e.value.expected


# ------------------------------------------------------------------------- bad input
def test_missing_file_and_empty_glob(tmp_path):
    with pytest.raises(InputError) as e:
        open_currents(tmp_path / "nope.nc")
    assert (e.value.field, e.value.expected) == ("file", "an existing NetCDF file")
    assert e.value.file.endswith("nope.nc")
    with pytest.raises(InputError, match="matching") as e:
        open_currents(str(tmp_path / "*.nc"))
    assert e.value.field == "file"


def test_not_a_netcdf_file(tmp_path):
    path = tmp_path / "notes.nc"
    path.write_text("these are not currents\n")
    with pytest.raises(InputError, match="notes.nc") as e:
        open_currents(path)
    assert e.value.field == "file" and "readable NetCDF" in e.value.expected


def test_no_velocity_variables_names_what_was_found(tmp_path):
    ds = xr.Dataset({"temperature": (("time", "lat", "lon"), np.zeros((1, 2, 2))),
                     "salinity": (("time", "lat", "lon"), np.zeros((1, 2, 2)))},
                    coords={"time": [T0], "lat": [0.0, 1.0], "lon": [0.0, 1.0]})
    ds.to_netcdf(tmp_path / "ts.nc")
    with pytest.raises(InputError, match="ts.nc") as e:
        open_currents(tmp_path / "ts.nc")
    assert e.value.field == "variables"
    assert "eastward_sea_water_velocity" in e.value.expected
    assert "salinity" in e.value.got and "temperature" in e.value.got


def test_missing_coordinates(tmp_path):
    with netCDF4.Dataset(tmp_path / "nocoord.nc", "w") as nc:
        for d in ("time", "a", "b"):
            nc.createDimension(d, 2)
        t = nc.createVariable("time", "f8", ("time",))
        t.units = "hours since 2000-01-01"
        t[:] = [0.0, 1.0]
        for name in ("uo", "vo"):
            var = nc.createVariable(name, "f4", ("time", "a", "b"))
            var.units = "m/s"
            var[:] = 0.0
    with pytest.raises(InputError, match="nocoord.nc") as e:
        open_currents(tmp_path / "nocoord.nc")
    assert e.value.field == "coordinates" and "lat" in e.value.got


# ------------------------------------------------------------------------- interpolation
@pytest.mark.shared_data
@needs_data
def test_cmems_real_box_west_of_australia():
    c = open_currents(CMEMS_2024, box=(85.0, 110.0, -42.0, -18.0))
    assert c.kind == "cmems" and c.variables == ("uo", "vo")
    with netCDF4.Dataset(CMEMS_2024) as nc:  # the expected shape from the raw coordinates
        lat, lon = nc["latitude"][:], nc["longitude"][:]
    ny = np.count_nonzero((lat >= -42) & (lat <= -18)) + 2
    nx = np.count_nonzero((lon >= 85) & (lon <= 110)) + 2
    assert (c.lat.size, c.lon.size) == (ny, nx)
    assert c.lon[1] >= 85.0 > c.lon[0] and c.lon[-2] <= 110.0 < c.lon[-1]
    for i in range(c.times.size):
        u, v = c.snapshot(i)
        assert u.shape == (ny, nx)
        ok = np.isfinite(u) & np.isfinite(v)
        assert ok.mean() > 0.95  # open Indian Ocean
        speed = np.hypot(u[ok], v[ok])
        assert 0.02 < speed.mean() < 0.5 and speed.max() < 3.0


@pytest.mark.shared_data
@needs_data
def test_cmems_real_land_and_full_globe():
    c = open_currents(CMEMS_2024, box=(120.0, 140.0, -30.0, -20.0))  # inland Australia
    assert c.land_mask().mean() > 0.8
    whole = open_currents(CMEMS_2024)
    assert whole.lat.size == 171 and whole.lon.size == 360
    np.testing.assert_allclose(whole.lat[-2:], [89.458336, 90.0], atol=1e-5)
    assert np.diff(whole.lat)[-1] == pytest.approx(0.541664, abs=1e-5)  # the irregular row kept
    # the box is the same numbers as its cells in the whole-globe read
    j = np.searchsorted(whole.lat, c.lat[0])
    i = np.searchsorted(whole.lon, c.lon[0])
    ub, _ = c.snapshot(3)
    uw, _ = whole.snapshot(3)
    np.testing.assert_array_equal(ub, uw[j:j + c.lat.size, i:i + c.lon.size])


@pytest.mark.shared_data
@needs_data
def test_cmems_real_two_years_and_shift():
    both = open_currents([CMEMS_2024, CMEMS_2021], box=(85.0, 110.0, -42.0, -18.0))
    assert both.times.size == 12 and np.all(np.diff(both.times) > np.timedelta64(0))
    assert str(both.times[0])[:4] == "2021" and str(both.times[-1])[:4] == "2024"
    shift = np.datetime64("2014-01-01", "ns") - np.datetime64("2024-01-01", "ns")
    c = open_currents(CMEMS_2024, box=(85.0, 110.0, -42.0, -18.0), time_shift=shift,
                      time_range=(np.datetime64("2014-01-08"), np.datetime64("2014-01-20")))
    assert c.times[0] <= np.datetime64("2014-01-08") and c.times[-1] >= np.datetime64("2014-01-20")
    assert c.times.size == 4  # 01-08, 13, 18, 23: the 2024-01-03 + 5 d axis moved to 2014
    np.testing.assert_array_equal(c.snapshot(0)[0], both.snapshot(6 + 1)[0])
