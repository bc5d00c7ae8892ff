"""The mixture prior ([[hypotheses]]): seeding against the analytic laws, determinism, bad input."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest
from conftest import check, incident_head

from tisearch.config import hypotheses as hy
from tisearch.config.scenario import load_scenario, to_toml
from tisearch.ocean.plane import EARTH_RADIUS_M, Plane
from tisearch.search.prior import Component, MixturePrior, apportion, release_at_start

GEOD = pyproj.Geod(a=EARTH_RADIUS_M, b=EARTH_RADIUS_M)
N = 20000


def offsets(lon0, lat0, lon, lat):
    """East and north offsets (m) of points from (lon0, lat0): azimuthal equidistant about it."""
    az, _, d = GEOD.inv(np.full(lon.size, lon0), np.full(lon.size, lat0), lon, lat)
    a = np.deg2rad(az)
    return d * np.sin(a), d * np.cos(a)


def lonlat(prior, xy):
    lon, lat = prior.plane.inverse(xy[:, 0], xy[:, 1])
    return np.asarray(lon), np.asarray(lat)


DATUM = Component("datum", 1.0, lon=106.5, lat=-31.0, sigma_major_m=12e3, sigma_minor_m=4e3, orientation_deg=30.0)


def ellipse_cov(c: Component) -> np.ndarray:
    th = np.deg2rad(c.orientation_deg)
    major, minor = np.array([np.sin(th), np.cos(th)]), np.array([np.cos(th), -np.sin(th)])  # (east, north)
    return c.sigma_major_m**2 * np.outer(major, major) + c.sigma_minor_m**2 * np.outer(minor, minor)


@pytest.mark.parametrize("which", ["tracers", "targets"])
def test_datum_mean_and_covariance_are_the_ellipse(which):
    prior = MixturePrior([DATUM], Plane(106.5, -31.0))
    xy, t, _ = prior.tracers(N) if which == "tracers" else prior.targets(N, np.random.default_rng(7))
    e, n = offsets(DATUM.lon, DATUM.lat, *lonlat(prior, xy))
    want = ellipse_cov(DATUM)
    # sampling error of a mean: sigma / sqrt(N); of a covariance entry: about sqrt(2 / N) of the variance
    assert abs(e.mean()) < 4 * DATUM.sigma_major_m / np.sqrt(N) and abs(n.mean()) < 4 * DATUM.sigma_major_m / np.sqrt(N)
    got = np.cov(np.stack([e, n]))
    assert np.allclose(got, want, atol=5 * np.sqrt(2.0 / N) * DATUM.sigma_major_m**2), (got, want)
    assert np.all(t == 0.0)


def test_weights_split_the_tracers_and_targets_exactly():
    cs = [Component("datum", w, lon=106.5, lat=-31.0, sigma_major_m=5e3, sigma_minor_m=5e3) for w in (0.5, 0.3, 0.2)]
    prior = MixturePrior(cs, Plane(106.5, -31.0))
    for n in (1000, 4999):
        _, _, h = prior.tracers(n)
        frac = np.bincount(h, minlength=3) / n
        assert np.all(np.abs(frac - [0.5, 0.3, 0.2]) <= 1.0 / n), frac
        _, _, h = prior.targets(n, np.random.default_rng(1))
        assert np.all(np.abs(np.bincount(h, minlength=3) / n - [0.5, 0.3, 0.2]) <= 1.0 / n)
    assert apportion([1, 1, 1], 10).tolist() == [4, 3, 3]
    assert apportion([0.0, 2.0], 7).tolist() == [0, 7]


LINE = Component("line", 1.0, points=((106.5, -31.0), (105.9, -30.8), (105.9, -30.0)), cross_track_m=2e3)


def along(c: Component, lon, lat):
    """Arc length (m) of each point's foot on the line: the nearest leg's start plus the along-leg distance."""
    az, cum = c.line_legs()
    pts = np.asarray(c.points, float)
    best = np.full(lon.size, np.inf)
    s = np.zeros(lon.size)
    for k in range(az.size):
        a, _, d = GEOD.inv(np.full(lon.size, pts[k, 0]), np.full(lon.size, pts[k, 1]), lon, lat)
        rel = np.deg2rad(a - az[k])
        x, y = d * np.cos(rel), d * np.sin(rel)  # along and across the leg, locally
        inside = (x >= 0) & (x <= cum[k + 1] - cum[k])
        dist = np.where(inside, np.abs(y), np.inf)
        take = dist < best
        best[take], s[take] = dist[take], cum[k] + x[take]
    return s, best


@pytest.mark.parametrize("which", ["tracers", "targets"])
def test_line_positions_uniform_in_arc_length(which):
    from scipy import stats

    prior = MixturePrior([LINE], Plane(106.2, -30.5))
    xy, _, _ = prior.tracers(N) if which == "tracers" else prior.targets(N, np.random.default_rng(3))
    s, cross = along(LINE, *lonlat(prior, xy))
    length = LINE.line_legs()[1][-1]
    ok = np.isfinite(cross)  # the feet beyond a bend's outer corner belong to no leg: a sliver
    assert ok.mean() > 0.97
    d = stats.kstest(s[ok] / length, "uniform").statistic
    assert d < 0.03, d
    # the cross-track error: a normal of the stated sigma (half-normal of |y|: mean sigma sqrt(2 / pi))
    assert np.mean(cross[ok]) == pytest.approx(LINE.cross_track_m * np.sqrt(2 / np.pi), rel=0.05)


def test_voyage_time_follows_position():
    c = Component("line", 1.0, t0_s=-6 * 3600.0, points=((106.5, -31.0), (105.87, -30.8)), cross_track_m=1.0,
                  speed_ms=3.0)
    prior = MixturePrior([c], Plane(106.2, -30.9))
    xy, t, _ = prior.tracers(2000)
    s, _ = along(c, *lonlat(prior, xy))
    assert np.allclose(t, c.t0_s + s / c.speed_ms, atol=30.0)


@pytest.mark.parametrize("which", ["tracers", "targets"])
def test_bearing_line_bearings_and_ranges_as_stated(which):
    from scipy import stats

    c = Component("bearing", 1.0, lon=106.0, lat=-31.0, bearing_deg=250.0, bearing_sigma_deg=3.0,
                  range_min_m=20e3, range_max_m=80e3)
    prior = MixturePrior([c], Plane(105.5, -31.1))
    xy, _, _ = prior.tracers(N) if which == "tracers" else prior.targets(N, np.random.default_rng(5))
    lon, lat = lonlat(prior, xy)
    az, _, r = GEOD.inv(np.full(lon.size, c.lon), np.full(lon.size, c.lat), lon, lat)
    az = np.mod(az, 360.0)
    assert az.mean() == pytest.approx(250.0, abs=4 * 3.0 / np.sqrt(N))
    assert az.std() == pytest.approx(3.0, rel=0.03)
    assert stats.kstest((az - 250.0) / 3.0, "norm").statistic < 0.02
    assert stats.kstest((r - 20e3) / 60e3, "uniform").statistic < 0.02


def test_distress_times_uniform_in_the_window():
    c = Component("datum", 1.0, t0_s=-6 * 3600.0, t1_s=-3600.0, lon=106.5, lat=-31.0, sigma_major_m=5e3,
                  sigma_minor_m=5e3)
    _, t, _ = MixturePrior([c], Plane(106.5, -31.0)).tracers(N)
    assert t.min() >= c.t0_s and t.max() <= c.t1_s
    counts = np.histogram(t, bins=10, range=(c.t0_s, c.t1_s))[0]
    assert np.all(np.abs(counts - N / 10) <= 0.01 * N / 10 + 2), counts


def test_same_seed_same_numbers_and_leeway_blocks():
    from tisearch.ocean import leeway

    raft, piw = leeway.leeway_class("life-raft-4-14"), leeway.leeway_class("person-in-water")
    c = Component("datum", 1.0, lon=106.5, lat=-31.0, sigma_major_m=5e3, sigma_minor_m=5e3,
                  objects=((lambda n, r: leeway.draw_leeway(raft, n, r), 0.6),
                           (lambda n, r: leeway.draw_leeway(piw, n, r), 0.4)))
    d = Component("area", 1.0, points=((106, -31), (106.2, -31), (106.2, -30.8)))
    plane = Plane(106.3, -30.9)
    d = Component(**{**d.__dict__, "polygon_plane": plane.polygon_to_plane(d.points)})
    prior = MixturePrior([c, d], plane)
    a = prior.targets(1000, np.random.default_rng(11))
    b = prior.targets(1000, np.random.default_rng(11))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert np.array_equal(prior.tracers(999)[0], prior.tracers(999)[0])
    coef, _ = prior.leeway(10000, np.random.default_rng(2))
    assert np.array_equal(coef, prior.leeway(10000, np.random.default_rng(2))[0])
    # the datum's 5000: 3000 rafts then 2000 persons; the area's 5000 without leeway
    assert coef[:3000, 0].mean() == pytest.approx(raft.dw_slope_pct / 100, rel=0.05)
    assert coef[3000:5000, 0].mean() == pytest.approx(piw.dw_slope_pct / 100, rel=0.15)
    assert not coef[5000:].any()


def test_release_drifts_each_cloud_from_its_time():
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import Drifter, leeway_streams

    u, v = 0.2, -0.1
    grid = Grid(-500e3, -500e3, 10e3, 100, 100)
    flow = FlowField.from_function(grid, [-86400.0, 0.0, 86400.0], lambda x, y, t: (0 * x + u, 0 * y + v))
    drifter = Drifter(flow, "rk4", 3600.0)
    t = np.array([0.0, -3600.0, -5 * 3600.0, -5.4 * 3600.0, -5.6 * 3600.0])
    xy = np.zeros((t.size, 2))
    out = release_at_start(xy, t, leeway_streams(t.size, None, np.random.default_rng(0)), drifter, 3600.0)
    hours = np.rint(-t / 3600.0)  # released at the nearest whole step
    assert np.allclose(out[:, 0], u * hours * 3600.0) and np.allclose(out[:, 1], v * hours * 3600.0)


def test_yacht_scenario_resolves_and_round_trips(tmp_path):
    s = load_scenario("yacht-perth")
    assert [h.kind for h in s.hypotheses] == ["datum", "line"]
    assert hy.shares(s.hypotheses, s.drift.tracers, s.targets.count) == [(3500, 140), (1500, 60)]
    p = tmp_path / "resolved.toml"
    p.write_text(to_toml(s))
    assert load_scenario(p) == s


# ----------------------------------------------------------------------------- bad input through the CLI

BASE = incident_head(wind=False, strategies=False)

DATUM_OK = 'kind = "datum"\nlon_deg = 106.5\nlat_deg = -31.0\nerror_km = 5.0\n'


@pytest.mark.usefixtures("cpu_env")
@pytest.mark.parametrize("tables, field, expected", [
    ([DATUM_OK + "weight = -1.0"], "hypotheses[0].weight", ">= 0"),
    ([DATUM_OK + "weight = 0.0", DATUM_OK + "weight = 0.0"], "hypotheses.weight", "more than 0"),
    ([DATUM_OK + "time_start = 2014-03-20T05:00:00Z\ntime_end = 2014-03-20T04:00:00Z"], "hypotheses[0].time_end",
     "after time_start"),
    ([DATUM_OK + "time_start = 2014-03-20T09:00:00Z"], "hypotheses[0].time_end", "before splash.time"),
    ([DATUM_OK.replace("106.5", "400.0")], "hypotheses[0].lon_deg", "longitude"),
    ([DATUM_OK.replace("-31.0", "-95.0")], "hypotheses[0].lat_deg", "latitude"),
    (['kind = "bearing"\nlon_deg = 106\nlat_deg = -31\nbearing_deg = 400\nbearing_error_deg = 2\n'
      'range_max_km = 50'], "hypotheses[0].bearing_deg", "azimuth"),
    (['kind = "bearing"\nlon_deg = 106\nlat_deg = -31\nbearing_deg = 40\nbearing_error_deg = 2\n'
      'range_min_km = 60\nrange_max_km = 50'], "hypotheses[0].range_max_km", "beyond the nearest"),
    ([DATUM_OK + 'object = "raft:0.6, person-in-water:0.4"'], "hypotheses[0].object", "leeway classes"),
    ([DATUM_OK + 'object = "person-in-water:-1"'], "hypotheses[0].object", "leeway classes"),
    ([DATUM_OK + "bearing_deg = 40.0"], "hypotheses[0].bearing_deg", "only the keys of kind 'datum'"),
    (['kind = "datum"\nlon_deg = 106.5\nlat_deg = -31.0'], "hypotheses[0].error_km", "required"),
    (['kind = "line"\npoints = [[106, -31], [105, -30]]\ncross_track_km = 1\ncross_track_nm = 1'],
     "hypotheses[0].cross_track_nm", "not both"),
    (['kind = "line"\npoints = [[106, -31], [105, -30]]\ncross_track_km = 1\nspeed_kn = 6\n'
      'time_start = 2014-03-20T06:00:00Z'], "hypotheses[0].speed_kn", "before splash.time"),
    (['kind = "pond"'], "hypotheses[0].kind", "'datum'"),
])
def test_bad_hypotheses_one_line_exit_2_nothing_written(capsys, tmp_path, tables, field, expected):
    p = tmp_path / "bad.toml"
    p.write_text(BASE + "".join("\n[[hypotheses]]\n" + t + "\n" for t in tables))
    check(capsys, tmp_path, ["run", p, "--out", tmp_path / "out", "--no-progress"], "bad.toml", field, expected)
    assert not (tmp_path / "out").exists()


def test_object_needs_wind(capsys, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(BASE + "\n[[hypotheses]]\n" + DATUM_OK + 'object = "person-in-water"\n')
    check(capsys, tmp_path, ["show", p], "bad.toml", "wind.source", "[wind]")


def test_one_area_hypothesis_is_the_splash_polygon_prior():
    from tisearch.search.seeding import halton_in_polygon, uniform_in_polygon

    s = load_scenario("demo")
    plane = Plane(98.0, -30.7)
    splash = plane.polygon_to_plane(s.splash.polygon)
    h = hy.Hypothesis(kind="area", polygon=s.splash.polygon)
    prior = MixturePrior(hy.components([h], s.splash.time, plane, None), plane)
    assert np.array_equal(prior.tracers(5000)[0], halton_in_polygon(splash, 5000))
    got = prior.targets(200, np.random.default_rng(4))[0]
    assert np.array_equal(got, uniform_in_polygon(splash, 200, np.random.default_rng(4)))
    assert not prior.has_release_window
