"""Reverse drift: backward in time through the forward kernels, and origins from sightings.

Oracles: forward then backward without diffusion returns to the start (the demo's synthetic currents,
float64); in a uniform current (and a uniform wind's leeway) a backward drift lands at x - u t exactly;
with diffusion the backward cloud holds the true origin at its nominal containment rate.
"""

import numpy as np
import pytest
from conftest import demo_sightings

pytestmark = pytest.mark.usefixtures("cpu_f64")


def _grid(n=200, dx=2000.0):
    from tisearch.ocean.plane import Grid

    return Grid(-n * dx / 2, -n * dx / 2, dx, n, n)


def _uniform(u, v, times=(0.0,)):
    from tisearch.ocean.flow import FlowField

    return FlowField.from_function(_grid(), list(times), lambda x, y, t: (np.full_like(x, u), np.full_like(y, v)))


def test_forward_then_backward_returns_to_the_start_on_the_demo_currents():
    """Five days forward and back through the demo's unsteady synthetic ocean, RK4 at 1 h, without diffusion:
    every particle returns within 10 m (on the plane and on the sphere)."""
    from tisearch.config.assemble import prepare_drift
    from tisearch.config.scenario import load_scenario
    from tisearch.search.drift import Drifter, Particles

    sc = load_scenario("demo")
    T = 5 * 86400.0
    plane, flow, *_ = prepare_drift(sc, np.datetime64(sc.splash.time, "ns") + np.timedelta64(int(T), "s"))
    rng = np.random.default_rng(1)
    lon, lat = rng.uniform(97.5, 98.5, 100), rng.uniform(-31.0, -30.4, 100)
    x, y = plane.forward(lon, lat)
    dr = Drifter(flow, "rk4", 3600.0)
    p = Particles(x, y)
    dr.advance(p, 0.0, T)
    assert np.median(np.hypot(p.x - x, p.y - y)) > 2e4  # it did move
    dr.advance(p, T, 0.0)
    assert p.counts()["adrift"] == 100
    print(f"return distance after 5 days forward and back: {np.hypot(p.x - x, p.y - y).max():.2e} m")
    assert np.hypot(p.x - x, p.y - y).max() < 10.0
    q = dr.put_on_sphere(Particles(x, y), lon, lat)  # hour by hour on the sphere, as the drift job goes
    for k in range(120):
        dr.advance(q, 3600.0 * k, 3600.0 * (k + 1), on_sphere=True)
    for k in range(120, 0, -1):
        dr.advance(q, 3600.0 * k, 3600.0 * (k - 1), on_sphere=True)
    lo, la = dr.lonlat(q)
    d_m = np.hypot((lo - lon) * np.cos(np.radians(lat)), la - lat) * np.pi / 180.0 * 6371e3
    assert d_m.max() < 10.0, d_m.max()


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_backward_drift_in_a_uniform_current_lands_at_x_minus_u_t(method):
    from tisearch.search.drift import Drifter, Particles

    u, v, t = 0.3, -0.2, 2.5 * 86400.0
    # a time-dependent field (three snapshots) that is uniform at every time: every interval's launch runs
    flow = _uniform(u, v, times=(0.0, 86400.0, 2 * 86400.0, 3 * 86400.0))
    x, y = np.array([1e4, -3e4, 0.0]), np.array([2e4, 0.0, -1e4])
    p = Particles(x, y)
    Drifter(flow, method, 1800.0).advance(p, t + 3600.0, 3600.0)
    np.testing.assert_allclose(p.x, x - u * t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(p.y, y - v * t, rtol=0, atol=1e-6)


def test_backward_leeway_in_a_uniform_wind_is_reversed():
    """Current plus a windage of 3 % of a uniform wind: backward, x - (u + 0.03 W) t."""
    from tisearch.search.drift import Drifter, Particles

    t = 86400.0
    coef = np.zeros((2, 5))
    coef[:, 0] = 0.03
    flow, wind = _uniform(0.1, 0.0), _uniform(0.0, 10.0)
    p = Particles(np.zeros(2), np.zeros(2), coef=coef)
    Drifter(flow, "rk4", 3600.0, wind=wind).advance(p, t, 0.0)
    np.testing.assert_allclose(p.x, -0.1 * t, atol=1e-6)
    np.testing.assert_allclose(p.y, -0.3 * t, atol=1e-6)


def test_rk45_backward_is_refused():
    from tisearch.search.drift import Drifter, Particles

    with pytest.raises(ValueError, match="fixed-step"):
        Drifter(_uniform(0.1, 0.0), "rk45", 3600.0).advance(Particles([0.0], [0.0]), 3600.0, 0.0)


def _inside_region(cloud: np.ndarray, truth: np.ndarray, level: float) -> bool:
    """Whether ``truth`` (2,) lies in the ``level`` region of ``cloud`` (m, 2): the cloud's points nearest its
    mean in the Mahalanobis distance of its covariance, ``level`` of them."""
    mu = cloud.mean(axis=0)
    inv = np.linalg.inv(np.cov(cloud.T))

    def d2(z):
        z = np.atleast_2d(z) - mu
        return np.einsum("ij,jk,ik->i", z, inv, z)

    return float(np.mean(d2(cloud) < d2(truth)[0])) < level


def test_backward_cloud_holds_the_true_origin_at_its_nominal_rate():
    """200 trials: a true origin drifts forward with a random walk (K) in a uniform current to its find; the
    find's backward cloud (with the same K) holds the origin in its 90 % region 90 % of the time, within
    three binomial standard deviations; and its mean is x - u t, its variance 2 K t per axis."""
    from tisearch.search.drift import Drifter, Particles

    trials, m, K, t, u, v = 200, 300, 50.0, 2 * 86400.0, 0.2, 0.1
    rng = np.random.default_rng(7)
    x0, y0 = rng.uniform(-3e4, 3e4, trials), rng.uniform(-3e4, 3e4, trials)
    dr = Drifter(_uniform(u, v), "rk4", 3600.0, diffusivity_m2s=K)
    truth = Particles(x0, y0, key=rng.integers(0, 2**32, trials, dtype=np.uint32))
    dr.advance(truth, 0.0, t)
    cloud = Particles(np.repeat(truth.x, m), np.repeat(truth.y, m),
                      key=rng.integers(0, 2**32, trials * m, dtype=np.uint32))
    dr.advance(cloud, t, 0.0)
    cx, cy = cloud.x.reshape(trials, m), cloud.y.reshape(trials, m)
    hits = np.mean([_inside_region(np.stack([cx[i], cy[i]], 1), np.array([x0[i], y0[i]]), 0.9)
                    for i in range(trials)])
    print(f"backward cloud: 90 % region holds the true origin in {hits:.3f} of {trials} trials")
    assert abs(hits - 0.9) < 3 * np.sqrt(0.9 * 0.1 / trials), hits
    # the cloud about its find: centred on x - u t, variance 2 K t (each axis)
    dx, dy = cx - (truth.x[:, None] - u * t), cy - (truth.y[:, None] - v * t)
    s2 = 2.0 * K * t
    assert abs(dx.mean()) < 4 * np.sqrt(s2 / dx.size) and abs(dy.mean()) < 4 * np.sqrt(s2 / dy.size)
    assert abs(dx.var() / s2 - 1.0) < 0.03 and abs(dy.var() / s2 - 1.0) < 0.03


def _weighted_inside(xy: np.ndarray, w: np.ndarray, truth: np.ndarray, level: float) -> bool:
    """Whether ``truth`` lies in the ``level`` region of the weighted points: the weight nearest their weighted
    mean in the Mahalanobis distance of their weighted covariance."""
    mu = w @ xy
    z = xy - mu
    inv = np.linalg.inv((z * w[:, None]).T @ z)
    d2 = np.einsum("ij,jk,ik->i", z, inv, z)
    zt = truth - mu
    return float(w[d2 < zt @ inv @ zt].sum()) < level


def test_importance_sampled_origins_hold_the_true_origin_at_their_nominal_rate():
    """200 trials in a uniform current with a random walk: a true origin drifts to its find, seen with a
    position error; the origins weighted by the find (candidates uniform in a broad box) hold the true origin in
    their 90 % region 90 % of the time within three binomial standard deviations, their weighted mean is the
    exact posterior's x_f - u t and their effective sample size is what a normal posterior in a uniform prior
    gives."""
    from tisearch.search.drift import Drifter, Particles
    from tisearch.search.sightings import origin_pool

    trials, m, K, t, u, v, sigma = 200, 2000, 30.0, 86400.0, 0.25, -0.1, 4e3
    rng = np.random.default_rng(11)
    dr = Drifter(_uniform(u, v), "rk4", 3600.0, diffusivity_m2s=K)
    x0, y0 = rng.uniform(-2e4, 2e4, trials), rng.uniform(-2e4, 2e4, trials)
    truth = Particles(x0, y0, key=rng.integers(0, 2**32, trials, dtype=np.uint32))
    dr.advance(truth, 0.0, t)
    fx, fy = truth.x + rng.normal(0.0, sigma, trials), truth.y + rng.normal(0.0, sigma, trials)
    s_post = np.sqrt(2.0 * K * t + sigma**2)  # the exact posterior's standard deviation per axis (m)
    hits, err_mean, ess = [], [], []
    for i in range(trials):
        cand = np.stack([rng.uniform(-6e4, 6e4, m), rng.uniform(-6e4, 6e4, m)], axis=1)
        pool = origin_pool(cand, np.zeros(m), [(fx[i], fy[i], t, sigma, None)], dr, t, rng)
        hits.append(_weighted_inside(pool.xy, pool.weights, np.array([x0[i], y0[i]]), 0.9))
        err_mean.append(pool.weights @ pool.xy - np.array([fx[i] - u * t, fy[i] - v * t]))
        ess.append(pool.ess)
    rate = float(np.mean(hits))
    print(f"origin density: 90 % region holds the true origin in {rate:.3f} of {trials} trials, ESS "
          f"{np.mean(ess):.1f} of {m}")
    assert abs(rate - 0.9) < 3 * np.sqrt(0.9 * 0.1 / trials), rate
    # the weighted mean's error: within 4 standard errors of a posterior of ESS samples
    assert np.abs(np.mean(err_mean, axis=0)).max() < 4 * s_post / np.sqrt(trials * np.mean(ess))
    # kernels of sigma about walks of 2 K t, a uniform box of side 120 km: E[w] integrates to 2 pi sigma^2, E[w^2]
    # to pi sigma^2 whatever K, so ESS = m * 4 pi sigma^2 / area
    expect = m * 4.0 * np.pi * sigma**2 / 1.2e5**2
    assert abs(np.mean(ess) / expect - 1.0) < 0.15, (np.mean(ess), expect)


_SIGHTINGS = demo_sightings()


def test_sightings_seed_tracers_that_drift_to_the_find(tmp_path):
    """The demo with one find 47.5 h after the prior's time (splash.time): the origins weighted by it (the tracers drawn
    from them at their times, drifted to splash.time) drift on, current only, to within a few error radii of
    the find at its time."""
    from tisearch.config.assemble import mixture_seeding, prepare_drift
    from tisearch.config.scenario import load_scenario
    from tisearch.search.drift import Drifter, Particles

    (tmp_path / "s.toml").write_text(_SIGHTINGS)
    sc = load_scenario(tmp_path / "s.toml")
    t_find = 47.5 * 3600.0  # the find, s after splash.time
    plane, flow, *_ = prepare_drift(sc, np.datetime64("2014-03-10T00:00:00", "ns"))
    tracers, *_ = mixture_seeding(sc, plane, flow, None, None, 0.0)
    p = Particles(tracers[:, 0], tracers[:, 1])
    Drifter(flow, "rk4", 3600.0).advance(p, 0.0, t_find)
    fx, fy = plane.forward(np.array([98.1]), np.array([-30.7]))
    d = np.hypot(p.x - fx[0], p.y - fy[0])
    assert np.median(d) < 15e3 and np.quantile(d, 0.95) < 35e3, (np.median(d), np.quantile(d, 0.95))


@pytest.mark.parametrize("key,value,expect", [
    ("time", "2014-03-12T00:00:00Z", "hypotheses[0].finds[0].time: expected a time at or before the search starts"),
    ("time", "2014-03-08T00:00:00Z", "hypotheses[0].finds[0].time: expected a time at or after the prior's time"),
    ("error_km", "0.0", "hypotheses[0].finds[0].error_km: expected a positive number"),
    ("error_km", "-1.0", "hypotheses[0].finds[0].error_km: expected a positive number"),
])
def test_bad_sightings_are_one_line_naming_the_key_exit_2(tmp_path, key, value, expect):
    import re
    import subprocess
    import sys

    text = re.sub(rf"^{key} = .*$", f"{key} = {value}", _SIGHTINGS, count=1, flags=re.M)
    (tmp_path / "s.toml").write_text(text)
    r = subprocess.run([sys.executable, "-m", "tisearch", "show", str(tmp_path / "s.toml")], capture_output=True,
                       text=True)
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("[Taichi]")]
    assert r.returncode == 2 and len(lines) == 1 and expect in lines[0], (r.returncode, r.stderr)


def test_drift_points_backward_on_the_command_line_returns_to_the_start(tmp_path):
    """`drift --points` forward 12 h, then its end points `--backward` to the start: back within 10 m, at
    decreasing output times; a --backward --until after --start is one line naming --until, exit 2."""
    import xarray as xr

    from tisearch import cli
    from tisearch.ocean.synth import synthesize

    ocean = synthesize(tmp_path / "ocean.nc", box=(95.0, 101.0, -33.0, -28.0), start="2014-03-08T00:00",
                       end="2014-03-09T00:00")
    pts = np.array([[98.0, -30.5], [97.6, -31.0], [98.4, -30.2]])
    (tmp_path / "a.csv").write_text("lon,lat\n" + "".join(f"{lo},{la}\n" for lo, la in pts))
    start, until = "2014-03-08T03:00", "2014-03-08T15:00"
    base = ["drift", "--currents", str(ocean), "--dt", "1800"]
    assert cli.main(base + ["--points", str(tmp_path / "a.csv"), "--start", start, "--until", until,
                            "--out", str(tmp_path / "f.nc")]) == 0
    with xr.open_dataset(tmp_path / "f.nc") as ds:
        end = np.stack([ds["end_lon"].values, ds["end_lat"].values], axis=1)
    (tmp_path / "b.csv").write_text("lon,lat\n" + "".join(f"{float(lo)!r},{float(la)!r}\n" for lo, la in end))
    assert cli.main(base + ["--points", str(tmp_path / "b.csv"), "--start", until, "--until", start, "--backward",
                            "--out", str(tmp_path / "b.nc")]) == 0
    with xr.open_dataset(tmp_path / "b.nc") as ds:
        back = np.stack([ds["end_lon"].values, ds["end_lat"].values], axis=1)
        assert (np.diff(ds["time"].values.astype(np.int64)) < 0).all()
    d_m = np.hypot((back[:, 0] - pts[:, 0]) * np.cos(np.radians(pts[:, 1])), back[:, 1] - pts[:, 1]) * 111.2e3
    assert np.hypot(*(end - pts).T).min() > 0.01  # they moved (degrees)
    assert d_m.max() < 10.0, d_m
    assert cli.main(base + ["--points", str(tmp_path / "a.csv"), "--start", start, "--until", until, "--backward",
                            "--out", str(tmp_path / "c.nc")]) == 2
