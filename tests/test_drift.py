"""Drift: convergence orders, an exact moving eddy, invariances, beaching, mass, streaming."""

import numpy as np
import pytest

from tisearch import backend


@pytest.fixture(autouse=True)
def f64():
    backend.init("cpu", "f64")


def _grid(n=200, dx=1000.0):
    from tisearch.ocean.plane import Grid

    return Grid(-n * dx / 2, -n * dx / 2, dx, n, n)


def _solid_body(omega=1e-5):
    from tisearch.ocean.flow import FlowField

    # linear in space: bilinear sampling is exact, so only the time integrator errs
    return FlowField.from_function(_grid(), [0.0], lambda x, y, t: (-omega * y, omega * x))


def _error(method, flow, dt, T, r0=5e4, omega=1e-5):
    from tisearch.search.drift import Drifter, Particles

    p = Particles(np.array([r0]), np.array([0.0]))
    Drifter(flow, method, dt).advance(p, 0.0, T)
    ang = omega * T
    return float(np.hypot(p.x[0] - r0 * np.cos(ang), p.y[0] - r0 * np.sin(ang)))


@pytest.mark.parametrize("method,order", [("euler", 1.0), ("rk4", 4.0)])
def test_convergence_order_solid_body(method, order):
    flow = _solid_body()
    T = 0.5 * np.pi / 1e-5
    dts = T / np.array([8, 16, 32, 64])
    errs = np.array([_error(method, flow, dt, T) for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.15, (errs, slope)


def test_rk45_meets_tolerance():
    flow = _solid_body()
    T = 0.5 * np.pi / 1e-5
    from tisearch.search.drift import Drifter, Particles

    for tol in (10.0, 0.1):
        p = Particles(np.array([5e4]), np.array([0.0]))
        Drifter(flow, "rk45", 3600.0, tol).advance(p, 0.0, T)
        err = np.hypot(p.x[0], p.y[0] - 5e4)
        # local tolerance per step; the global error stays within a few tolerances here
        assert err < 20 * tol


def test_moving_eddy_exact_trajectory():
    """Solid-body eddy whose centre translates at U: r = x - c(t) rotates rigidly.

    The field is linear in space and in time, so bilinear-in-space and linear-in-time
    sampling are exact and RK4 converges to the exact solution at 4th order.
    """
    from tisearch.ocean.flow import FlowField
    from tisearch.search.drift import Drifter, Particles

    w, U, V = 2e-5, 0.1, -0.05
    c0 = np.array([-2e4, 1e4])
    times = np.arange(0.0, 4 * 86400.0 + 1, 6 * 3600.0)  # 6-hourly snapshots

    def vel(x, y, t):
        cx, cy = c0[0] + U * t, c0[1] + V * t
        return U - w * (y - cy), V + w * (x - cx)

    flow = FlowField.from_function(_grid(400, 1000.0), times, vel)
    T = 3 * 86400.0
    x0 = np.array([0.0, 3e4, -1e4])
    y0 = np.array([0.0, -2e4, 2e4])
    rx, ry = x0 - c0[0], y0 - c0[1]
    ang = w * T
    ex = c0[0] + U * T + rx * np.cos(ang) - ry * np.sin(ang)
    ey = c0[1] + V * T + rx * np.sin(ang) + ry * np.cos(ang)
    errs = []
    for dt in (3600.0, 1800.0):
        p = Particles(x0, y0)
        Drifter(flow, "rk4", dt).advance(p, 0.0, T)
        errs.append(np.max(np.hypot(p.x - ex, p.y - ey)))
    assert errs[1] < 1.0  # metres after three days
    assert errs[0] / errs[1] > 12  # ~16 for 4th order


def test_zero_current_and_zero_dt_leave_positions():
    from tisearch.ocean.flow import FlowField
    from tisearch.search.drift import Drifter, Particles

    g = _grid()
    still = FlowField.from_function(g, [0.0], lambda x, y, t: (0 * x, 0 * y))
    x0 = np.linspace(-5e4, 5e4, 11)
    p = Particles(x0, x0[::-1])
    Drifter(still, "rk4", 600.0).advance(p, 0.0, 86400.0)
    assert np.array_equal(p.x, x0) and np.array_equal(p.y, x0[::-1])
    p = Particles(x0, x0)
    Drifter(_solid_body(), "rk4", 0.0).advance(p, 0.0, 86400.0)
    assert np.array_equal(p.x, x0)


def test_beaching_stops_particles_on_land():
    from tisearch.ocean.flow import FlowField
    from tisearch.search.drift import BEACHED, Drifter, Particles

    g = _grid(100, 1000.0)
    land = np.zeros((g.ny, g.nx), np.uint8)
    land[:, 80:] = 1  # a coast at x = +30 km
    flow = FlowField.from_function(g, [0.0], lambda x, y, t: (0 * x + 0.5, 0 * y), land=land)
    p = Particles(np.array([0.0, -45e3, 10e3]), np.array([0.0, 0.0, 5e3]))
    # 0.5 m/s for 1 day = 43 km: the first and third reach the coast, the second does not
    Drifter(flow, "rk4", 600.0).advance(p, 0.0, 86400.0)
    assert list(p.state) == [BEACHED, 0, BEACHED]
    assert p.counts()["beached"] == 2
    # stopped where they hit: inside the first land column, no further
    assert np.all((p.x[[0, 2]] >= 30e3) & (p.x[[0, 2]] < 30e3 + 0.5 * 600 + 1))
    assert abs(p.x[1] - (-45e3 + 0.5 * 86400)) < 1e-6


def test_density_conserves_mass():
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import Particles, density

    rng = np.random.default_rng(3)
    p = Particles(rng.normal(0, 3e4, 20000), rng.normal(0, 3e4, 20000))
    g = Grid(-5e4, -5e4, 2000.0, 50, 50)
    inside = np.mean((np.abs(p.x) < 5e4) & (np.abs(p.y) < 5e4))
    for smooth in (0.0, 1.5):
        d = density(p, g, smooth_cells=smooth)
        assert abs(d.sum() * g.cell_area - inside) < 1e-9


def test_snapshots_streamed_two_at_a_time():
    from tisearch.ocean.flow import FlowField
    from tisearch.search.drift import Drifter, Particles

    g = _grid(50, 2000.0)
    times = np.arange(0.0, 10 * 86400.0 + 1, 3 * 3600.0)
    flow = FlowField.from_function(g, times, lambda x, y, t: (0 * x + 0.1 * np.cos(t / 86400), 0 * y))
    p = Particles(np.zeros(10), np.zeros(10))
    Drifter(flow, "rk4", 3600.0).advance(p, 0.0, times[-1])
    assert len(flow._cache) <= 2
    assert flow.snapshots_loaded == times.size  # each snapshot converted once, in order
    # analytic: x = 0.1 * 86400 * sin(t / 86400); linear time interpolation of a cosine errs O(dt^2)
    assert abs(p.x[0] - 0.1 * 86400 * np.sin(times[-1] / 86400)) < 100.0


def test_run_to_run_identical():
    from tisearch.ocean.flow import FlowField
    from tisearch.search.drift import Drifter, Particles

    g = _grid(100, 2000.0)
    flow = FlowField.from_function(g, [0.0, 86400.0], lambda x, y, t: (0.2 * np.sin(y / 3e4), 0.2 * np.cos(x / 2e4)))
    rng = np.random.default_rng(0)
    x0, y0 = rng.uniform(-5e4, 5e4, 5000), rng.uniform(-5e4, 5e4, 5000)
    out = []
    for _ in range(2):
        p = Particles(x0, y0)
        Drifter(flow, "rk4", 900.0).advance(p, 0.0, 86400.0)
        out.append((p.x.copy(), p.y.copy()))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


def test_halton_seeding_fills_polygon_evenly():
    import shapely

    from tisearch.search.seeding import halton_in_polygon

    poly = shapely.Polygon([(0, 0), (1e5, 0), (1e5, 5e4), (0, 5e4)])
    pts = halton_in_polygon(poly, 10000)
    assert pts.shape == (10000, 2)
    assert shapely.contains_xy(poly, pts[:, 0], pts[:, 1]).all()
    # low discrepancy: quadrant counts within 1 % of a quarter (random would be ~1 % s.d.)
    q = np.histogram2d(pts[:, 0], pts[:, 1], bins=[2, 2], range=[[0, 1e5], [0, 5e4]])[0]
    assert np.all(np.abs(q / 10000 - 0.25) < 0.003)


def test_plane_velocity_rotation_matches_trajectory_on_sphere():
    """A due-east current at the plane's centre maps onto +x; elsewhere it is rotated and scaled."""
    from tisearch.ocean.plane import EARTH_RADIUS_M, Plane

    pl = Plane(97.0, -30.0)
    u, v = pl.velocity_to_plane(np.array([97.0]), np.array([-30.0]), np.array([1.0]), np.array([0.0]))
    assert abs(u[0] - 1.0) < 1e-6 and abs(v[0]) < 1e-6
    # one hour of 1 m/s due north at (100E, -25): compare with the projected displacement
    lon, lat = 100.0, -25.0
    u, v = pl.velocity_to_plane(np.array([lon]), np.array([lat]), np.array([0.0]), np.array([1.0]))
    dlat = np.rad2deg(3600.0 / EARTH_RADIUS_M)
    x0, y0 = pl.forward(lon, lat)
    x1, y1 = pl.forward(lon, lat + dlat)
    assert abs((x1 - x0) / 3600.0 - u[0]) < 1e-4 and abs((y1 - y0) / 3600.0 - v[0]) < 1e-4
