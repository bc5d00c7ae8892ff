"""Calibrated containment: HDR areas of Gaussian clouds, twin rates against their closed form, the K fit.

The oracle: truth and forecast drift through the same uniform flow, the truth a random walk of
diffusivity K0, the forecast a cloud of diffusivity K. The forecast's level-q area is then the disc
of radius^2 = -2 ln(1 - q) 2 K t and the truth lies inside with probability 1 - (1 - q)^(K / K0):
q at K = K0, less below it. Rates are fractions of M independent cases, so they are judged within
3.5 binomial standard deviations sqrt(q (1 - q) / M).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tisearch.search.containment import LEVELS, Cloud, fit_diffusivity, gaussian_hdr_area, gaussian_rate

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
DAY = 86400.0
K0 = 100.0  # the truth's diffusivity in the twin tests (m^2/s)
CASES = 300


def _sd(q, m=CASES):
    return np.sqrt(q * (1 - q) / m)


@pytest.mark.parametrize("level", LEVELS)
def test_hdr_area_of_a_gaussian(level):
    """The HDR of an isotropic Gaussian cloud has area -2 ln(1 - q) pi sigma^2 (within 5 % at 4000 tracers)."""
    sigma = 2000.0
    cloud = Cloud(np.random.default_rng(1).normal(0.0, sigma, (4000, 2)))
    assert cloud.area_m2(level) == pytest.approx(gaussian_hdr_area(sigma, level), rel=0.05)


def test_hdr_area_of_a_sheared_gaussian():
    """An elongated, rotated Gaussian (sd a, b): the HDR is the ellipse of area -2 ln(1 - q) pi a b."""
    rng = np.random.default_rng(2)
    a, b, th = 5000.0, 1000.0, 0.6
    z = rng.normal(size=(4000, 2)) * [a, b]
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    cloud = Cloud(z @ rot.T + [3e5, -2e5])
    assert cloud.area_m2(0.9) == pytest.approx(-2 * np.log(0.1) * np.pi * a * b, rel=0.06)


def test_contains_fraction_of_draws_from_the_same_law():
    """Points drawn from the cloud's own law fall inside the level-q area a fraction q of the time."""
    rng = np.random.default_rng(3)
    cloud = Cloud(rng.normal(0.0, 1000.0, (2000, 2)))
    got = cloud.contains(rng.normal(0.0, 1000.0, (4000, 2))).mean(axis=1)
    assert np.all(np.abs(got - np.asarray(LEVELS)) < 3.5 * _sd(np.asarray(LEVELS), 4000))


def test_bimodal_cloud_area_leaves_the_gap_out():
    """Two separated Gaussian blobs: the point between them, the centre of the Mahalanobis ellipse of the whole
    cloud, is outside the 90 % HDR, and the HDR is under half that ellipse's area -2 ln(0.1) pi sqrt(det cov).
    (Scott's bandwidth, sized on the whole cloud's covariance, widens each blob's part beyond its own 90 % disc.)"""
    rng = np.random.default_rng(4)
    s = 1000.0
    xy = np.vstack([rng.normal(0, s, (2000, 2)) + [-2e4, 0], rng.normal(0, s, (2000, 2)) + [2e4, 0]])
    cloud = Cloud(xy)
    assert not cloud.contains([[0.0, 0.0]], [0.9])[0, 0]
    ellipse = -2 * np.log(0.1) * np.pi * np.sqrt(np.linalg.det(np.cov(xy.T)))
    assert 2 * gaussian_hdr_area(s, 0.9) < cloud.area_m2(0.9) < 0.5 * ellipse


def test_gaussian_rate_closed_form():
    """The closed form itself: q at K = K0, 0 at K = 0, 1 - (1 - q)^(1/4) at K0 / 4."""
    assert gaussian_rate(K0, K0, 0.9) == pytest.approx(0.9)
    assert gaussian_rate(0.0, K0, 0.5) == 0.0
    assert gaussian_rate(K0 / 4, K0, 0.9) == pytest.approx(1 - 0.1**0.25)


def test_fit_recovers_a_known_k_from_closed_form_rates():
    """Rates of the closed form at a scan of K: the fit lands on K0 (within the log-interpolation's error)."""
    ks = np.array([10.0, 30.0, 100.0, 300.0, 1000.0])
    k0 = 170.0
    rates = np.array([[[gaussian_rate(k, k0, q) for q in LEVELS]] * 2 for k in ks])
    fit = fit_diffusivity(ks, rates)
    assert fit["k_m2s"] == pytest.approx(k0, rel=0.1)
    assert not fit["at_edge"]
    assert fit_diffusivity(ks, np.zeros_like(rates))["at_edge"]


@pytest.fixture(scope="module")
def twin(cpu_f64_module):
    """CASES independent start points in a uniform flow of 0.2, -0.1 m/s; the truth walks with K0."""
    from tisearch.jobs.calibrate import Twin
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid

    g = Grid(-2e6, -2e6, 50e3, 80, 80)
    flow = FlowField.from_arrays(g, [0.0, 8 * DAY], np.full((2, 80, 80), 0.2), np.full((2, 80, 80), -0.1))
    xy = np.random.default_rng(0).uniform(-3e5, 3e5, (CASES, 2))
    return Twin(flow, flow, xy, (0.0,), (DAY, 3 * DAY), tracers=100, truth_diffusivity_m2s=K0, dt_s=3600.0,
                method="euler", seed=1)


def test_twin_rates_follow_the_closed_form(twin):
    """At K = K0 the rates are nominal; at K0 / 4 they fall to 1 - (1 - q)^(1/4), at each horizon."""
    from tisearch.jobs.calibrate import containment_hits, rates_of, truth_positions

    truth = truth_positions(twin)
    for k in (K0, K0 / 4):
        want = np.array([gaussian_rate(k, K0, q) for q in LEVELS])
        got = rates_of(containment_hits(twin, k, truth))
        assert np.all(np.abs(got - want) < 3.5 * _sd(want) + 1e-9), (k, got, want)
    assert np.all(rates_of(containment_hits(twin, K0 / 4, truth)) < np.asarray(LEVELS) - 0.2)


def test_calibration_recovers_k0(twin):
    """The scan-and-fit finds K0 within 25 % (the rates' sampling error moves it by ~7 % per standard deviation),
    and the rates at the fit are nominal."""
    from tisearch.jobs.calibrate import calibrate_twin

    out = calibrate_twin(twin, (25.0, 100.0, 400.0), before_k_m2s=K0 / 4, log=lambda m: None)
    assert out["fit"]["k_m2s"] == pytest.approx(K0, rel=0.25)
    assert np.all(np.abs(out["after"] - np.asarray(LEVELS)) < 3.5 * _sd(np.asarray(LEVELS)))
    assert np.all(out["before"] < np.asarray(LEVELS))
    assert out["cases"] == [CASES, CASES]


def test_write_calibration_is_toml_with_the_drift_key(tmp_path):
    """The record parses as TOML and carries the scenario's key, [drift] diffusivity_schedule, which read_schedule
    reads back; the one K goes to [calibration]."""
    import tomllib

    from tisearch.jobs.calibrate import write_calibration
    from tisearch.search.containment import read_schedule

    res = {"fit": {"k_m2s": 1234.5, "k_by_horizon_m2s": [1000.0, 1500.0], "at_edge": False},
           "cases": [10, 9], "horizons_days": [1.0, 3.0], "levels": list(LEVELS), "before_k_m2s": 10.0,
           "before": np.full((2, 3), 0.3), "after": np.full((2, 3), 0.6), "truth": "a.nc", "forecast": "b.nc",
           "schedule": [[0.0, 1000.0], [DAY, 1000.0], [3 * DAY, 1750.0]], "after_schedule": np.full((2, 3), 0.5)}
    path = write_calibration(res, tmp_path / "k.toml")
    doc = tomllib.loads(path.read_text())
    assert doc["drift"]["diffusivity_schedule"] == [[0, 1000], [86400, 1000], [259200, 1750]]
    assert "diffusivity_m2s" not in doc["drift"]  # a scenario takes one or the other
    assert doc["calibration"]["k_m2s"] == pytest.approx(1234.0, abs=1.0)
    assert doc["calibration"]["after_schedule"] == [[0.5] * 3] * 2
    assert read_schedule(path).points == ((0.0, 1000.0), (DAY, 1000.0), (3 * DAY, 1750.0))


@pytest.mark.parametrize("text,match", [(None, "no readable"), ("[drift\n", "not TOML"),
                                        ("[drift]\ndiffusivity_m2s = 5\n", "no \\[drift\\] diffusivity_schedule"),
                                        ("[drift]\ndiffusivity_schedule = [[0, 5], [0, 6]]\n", "increasing")])
def test_read_schedule_refuses_what_is_no_calibration(tmp_path, text, match):
    """A missing file, bad TOML, no schedule, a schedule not increasing in age: ValueError saying which."""
    from tisearch.search.containment import read_schedule

    path = tmp_path / "k.toml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_schedule(path)


def test_schedule_through_holds_each_horizons_variance():
    """The schedule through per-horizon K: 2 * integral_0^h K = 2 K_h h at every horizon, flat over the first;
    a K that would have to be negative is 0 (the variance then stays above the target)."""
    from tisearch.search.containment import schedule_through

    hz, kh = [DAY, 3 * DAY, 7 * DAY], [1200.0, 2900.0, 4800.0]
    s = schedule_through(hz, kh)
    assert s.ages_s == (0.0, DAY, 3 * DAY, 7 * DAY) and s.k_m2s[0] == s.k_m2s[1] == 1200.0
    np.testing.assert_allclose(s.variance_m2(hz), 2 * np.asarray(kh) * hz, rtol=1e-12)
    # 30 m2/s to a day, then the mean over 3 days 220 m2/s: K at 3 d must be (660 - 30) * 2 / 2 - 30 = 600
    assert schedule_through([DAY, 3 * DAY], [30.0, 220.0]).k_m2s[-1] == pytest.approx(600.0)
    low = schedule_through([DAY, 2 * DAY], [1000.0, 100.0])
    assert low.k_m2s[-1] == 0.0 and low.variance_m2(2 * DAY) > 2 * 100.0 * 2 * DAY


def test_calibrated_schedule_is_honest_where_one_k_is_not(cpu_f64):
    """The truth walks with a K that grows with its age (30 m2/s over the first day, rising to 600 at day 3):
    its variance at 1 and 3 days is that of 30 and 220 m2/s. The per-horizon fits find those, the schedule
    through them is the truth's own, and its drift is nominal at both horizons; the one K of both horizons
    misses at least one by more than the sampling error."""
    from tisearch.jobs.calibrate import Twin, calibrate_twin
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import DiffusivitySchedule

    g = Grid(-2e6, -2e6, 50e3, 80, 80)
    flow = FlowField.from_arrays(g, [0.0, 8 * DAY], np.full((2, 80, 80), 0.2), np.full((2, 80, 80), -0.1))
    xy = np.random.default_rng(0).uniform(-3e5, 3e5, (CASES, 2))
    truth_k = DiffusivitySchedule((0.0, DAY, 3 * DAY), (30.0, 30.0, 600.0))
    twin = Twin(flow, flow, xy, (0.0,), (DAY, 3 * DAY), tracers=100, truth_diffusivity_m2s=truth_k, dt_s=3600.0,
                method="euler", seed=1)
    out = calibrate_twin(twin, (10.0, 30.0, 100.0, 300.0, 1000.0), before_k_m2s=10.0, log=lambda m: None)
    np.testing.assert_allclose(out["fit"]["k_by_horizon_m2s"], [30.0, 220.0], rtol=0.25)
    assert np.all(np.abs(out["after_schedule"] - np.asarray(LEVELS)) < 3.5 * _sd(np.asarray(LEVELS)))
    assert np.any(np.abs(out["after"] - np.asarray(LEVELS)) > 3.5 * _sd(np.asarray(LEVELS)))


def test_cli_bad_box_is_one_line(tmp_path, capsys, cpu_env):
    """A box with lon0 > lon1: exit 2 and one line naming --box."""
    from tisearch.cli import main

    f = tmp_path / "missing.nc"
    assert main(["calibrate", "--truth", str(f), "--forecast", str(f), "--box", "120,-15,60,-45"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--box" in err[0]


@pytest.mark.skipif(not (DATA / "cmems_glo_cur_2024-01_1deg_5day.nc").is_file(), reason="../shared/data is absent")
def test_ocean_starts_are_ocean_inside_the_box():
    """Start points drawn from the CMEMS file: inside the box, on ocean nodes."""
    from tisearch.jobs.calibrate import ocean_starts
    from tisearch.ocean.currents import open_currents

    cur = open_currents(DATA / "cmems_glo_cur_2024-01_1deg_5day.nc", box=(50.0, 130.0, -55.0, -5.0))
    pts = ocean_starts(cur, (60.0, -45.0, 120.0, -15.0), 30, seed=2)
    assert pts.shape == (30, 2)
    assert np.all((pts[:, 0] >= 60) & (pts[:, 0] <= 120) & (pts[:, 1] >= -45) & (pts[:, 1] <= -15))
    land = cur.land_mask()
    j = np.searchsorted(cur.lat, pts[:, 1])
    i = np.searchsorted(np.mod(cur.lon - 60.0, 360.0) + 60.0, pts[:, 0])
    assert not land[j, i].any()


def test_area_estimate_from_the_tracers_matches_the_gaussian():
    """The grid-free estimate (mean of 1[f >= c] / f over the tracers) has the Gaussian HDR's area within 8 %."""
    sigma = 1500.0
    cloud = Cloud(np.random.default_rng(5).normal(0.0, sigma, (4000, 2)))
    want = np.array([gaussian_hdr_area(sigma, q) for q in LEVELS])
    assert np.allclose(cloud.area_estimate_m2(LEVELS), want, rtol=0.08)
