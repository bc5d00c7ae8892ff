"""The drift kernel with its wind, walk and jibes compiled out is the one with them compiled in and switched off."""

import numpy as np
import pytest
import xarray as xr

from tisearch import backend


def _geo_flow(tmp_path):
    """A 0.25-degree CF file with eddies, a jet and an island, on its own lon/lat grid."""
    from tisearch.config.assemble import drift_grid_for
    from tisearch.ocean.currents import open_currents
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Plane

    lon, lat = np.arange(100.0, 110.01, 0.25), np.arange(-35.0, -24.99, 0.25)
    times = np.datetime64("2021-01-01", "ns") + np.arange(4) * np.timedelta64(12, "h")
    lo, la = np.meshgrid(np.radians(lon), np.radians(lat))
    u = np.stack([0.3 * np.sin(3 * la + 0.4 * k) * np.cos(2 * lo) + 0.15 for k in range(4)]).astype(np.float32)
    v = np.stack([0.25 * np.cos(4 * lo - 0.3 * k) * np.sin(2 * la) - 0.05 for k in range(4)]).astype(np.float32)
    u[:, 18:22, 20:24] = np.nan  # an island
    v[:, 18:22, 20:24] = np.nan
    dims = ("time", "latitude", "longitude")
    path = tmp_path / "cur.nc"
    xr.Dataset({"uo": (dims, u, {"units": "m s-1"}), "vo": (dims, v, {"units": "m s-1"})},
               coords={"time": times, "latitude": lat, "longitude": lon}).to_netcdf(path)
    cur = open_currents(path)
    plane = Plane(105.0, -30.0)
    return FlowField.from_currents(cur, plane, drift_grid_for(cur, plane), times[0]), plane


def _plane_flow():
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid

    g = Grid(-1.0e5, -1.0e5, 2000.0, 100, 100)
    land = np.zeros((100, 100), np.uint8)
    land[40:50, 60:70] = 1
    return FlowField.from_function(g, [0.0, 43200.0, 86400.0],
                                   lambda x, y, t: (0.3 * np.sin(y / 3e4) + 2e-6 * t, 0.2 * np.cos(x / 2e4)), land)


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("layout", ["geo", "plane"])
def test_physics_compiled_out_is_the_physics_kernel_switched_off(tmp_path, precision, layout):
    """RK4 and Euler through a field's intervals, some particles beaching: the current alone (no wind, K = 0,
    no jibes: the kernel without them) against a zero wind, K = 0 and no jibes through the kernel that has them.
    Positions and states bit for bit; a real wind then moves the particles (the switch is not stuck off)."""
    from tisearch.search.drift import Drifter, Particles

    backend.init("cpu", precision)
    if layout == "geo":
        flow, plane = _geo_flow(tmp_path)
        rng = np.random.default_rng(2)
        x, y = plane.forward(rng.uniform(102.0, 108.0, 301), rng.uniform(-33.0, -27.0, 301))
        t1 = 36 * 3600.0
    else:
        flow = _plane_flow()
        rng = np.random.default_rng(2)
        x, y = rng.uniform(-6e4, 6e4, 301), rng.uniform(-6e4, 6e4, 301)
        t1 = 86400.0
    calm = flow.perturbed(0.0)
    for method in ("rk4", "euler"):
        alone, switched = Drifter(flow, method, 1800.0), Drifter(flow, method, 1800.0, wind=calm)
        assert not alone.physics and switched.physics
        p, q = Particles(x, y), Particles(x, y)
        alone.advance(p, 0.0, t1)
        switched.advance(q, 0.0, t1)
        np.testing.assert_array_equal(p.x, q.x)
        np.testing.assert_array_equal(p.y, q.y)
        np.testing.assert_array_equal(p.state, q.state)
        assert (p.state != 0).any() and (p.state == 0).any()
    windy = Particles(x, y, coef=np.tile([0.03, 0.0, 0.0, 0.0, 0.0], (301, 1)))
    Drifter(flow, "rk4", 1800.0, wind=flow.perturbed(0.0, (5.0, 0.0))).advance(windy, 0.0, t1)
    assert np.abs(windy.x - p.x).max() > 100.0
