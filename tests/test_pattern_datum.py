"""The hand method's datum: the incident's LKP drifted by the total drift, with E = sqrt(X^2 + Y^2 + De^2), and the
density's mode or centroid for a case without a datum hypothesis."""

import dataclasses
import math

import numpy as np
import pytest

from tisearch.config.idealized import static_setup
from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid
from tisearch.search import patterns as pt
from tisearch.search.prior import Component
from tisearch.search.strategies import patterns as sp

U = (0.3, -0.2)  # m/s, a uniform current


def _uniform_setup():
    s = static_setup(realizations=1, aircraft=1, targets=10, tracers=500)
    fg = Grid(-400e3, -400e3, 400e3 / 32, 64, 64)
    flow = FlowField.from_function(fg, [-1e6, 1e6], lambda x, y, t: (0 * x + U[0], 0 * y + U[1]), dtype=np.float64)
    return dataclasses.replace(s, flow=flow)


def test_incident_datum_is_the_lkp_drifted_by_the_total_drift_in_a_uniform_current(cpu_f64):
    setup = _uniform_setup()
    lon, lat = setup.plane.inverse(np.array([20e3]), np.array([-10e3]))
    comp = Component(kind="datum", weight=1.0, t0_s=-7200.0, t1_s=0.0, objects=((None, 1.0),),
                     lon=float(np.asarray(lon)[0]), lat=float(np.asarray(lat)[0]), sigma_major_m=5000.0,
                     sigma_minor_m=5000.0, orientation_deg=0.0)
    t = 5 * 3600.0
    d = sp.drifted_datum(setup, comp, t, nav_error_m=300.0)
    dt = t - (-3600.0)  # from the middle of the distress window
    np.testing.assert_allclose(d.xy, (20e3 + U[0] * dt, -10e3 + U[1] * dt), atol=1.0)
    drift = math.hypot(*U) * dt
    assert d.drift_m == pytest.approx(drift, abs=1.0)
    assert d.divergence_m == 0.0  # current only: no leeway, one datum
    x = 5000.0 * math.sqrt(2.0 * math.log(2.0))  # the probable error (50 % circle) of a 1-sigma 5 km error
    assert d.probable_error_m == pytest.approx(math.sqrt(x * x + 300.0 ** 2 + (drift / 8.0) ** 2), rel=1e-6)
    assert d.source == "incident datum"


def test_incident_datum_divergence_widens_e_by_half_the_separation():
    d0 = pt.incident_datum((0.0, 0.0), (8000.0, 0.0), 1000.0, 0.0)
    d1 = pt.incident_datum((0.0, 0.0), (8000.0, 0.0), 1000.0, 0.0, divergence_m=6000.0)
    assert d0.drift_error_m == pytest.approx(1000.0)  # one eighth of 8 km
    assert d1.drift_error_m == pytest.approx(math.hypot(1000.0, 3000.0))
    assert d1.probable_error_m > d0.probable_error_m


def test_mode_datum_sits_on_an_arc_where_its_centroid_does_not():
    x = np.linspace(-150e3, 150e3, 151)
    X, Y = np.meshgrid(x, x)
    r = np.hypot(X, Y)
    p = np.exp(-0.5 * ((r - 90e3) / 5e3) ** 2) * (Y > 0) * (1.0 + 0.5 * np.exp(-0.5 * ((X - 30e3) / 20e3) ** 2))
    mode = pt.mode_datum(p, x, x)
    cen = pt.centroid_datum(pt.density_shape(p, x, x))
    assert abs(math.hypot(*mode.xy) - 90e3) < 6e3  # on the arc
    assert math.hypot(*cen.xy) < 70e3  # inside the ring, off the arc
    # E: half the mass within E of the datum
    w = p / p.sum()
    assert w[np.hypot(X - mode.xy[0], Y - mode.xy[1]) <= mode.probable_error_m].sum() == pytest.approx(0.5, abs=0.02)
    # the square's POC: all of the density in a square holding it, a quarter in one quadrant's square
    assert pt.square_mass(p, x, x, (0.0, 0.0), 200e3, 0.0) == pytest.approx(1.0)
    f = np.linspace(-150e3, 150e3, 1501)  # 200 m cells: the square's edge cuts few
    Xf, Yf = np.meshgrid(f, f)
    g = np.exp(-0.5 * (Xf ** 2 + Yf ** 2) / 20e3 ** 2)
    assert pt.square_mass(g, f, f, (75e3, 75e3), 75e3, 0.0) == pytest.approx(0.25, abs=0.005)
    # turned 45 degrees about the origin, a square of half-side 100 km holds the whole round Gaussian
    assert pt.square_mass(g, f, f, (0.0, 0.0), 100e3, 45.0) == pytest.approx(1.0, abs=1e-5)


def test_hand_method_flies_about_the_incident_datum_of_a_datum_case(cpu_f64, monkeypatch):
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario, with_overrides
    from tisearch.search.engine import Simulation

    sc = load_scenario("yacht-perth")
    sc = with_overrides(sc, **{"search.days": [sc.search.days[0]], "search.aircraft": [sc.search.aircraft[0]],
                               "search.delays_days": [0], "targets.count": 20, "ensemble.realizations": 1})
    setup, _ = build_setup(sc, strategies=("iamsar-hand",))
    comps = sp.incident_datums(setup)
    assert [c.kind for c in comps] == ["datum"] and (comps[0].lon, comps[0].lat) == (106.5, -31.0)
    seen = []
    real = sp.hand_layout

    def spy(plan, datum, bearing, lengths):
        seen.append((plan, tuple(datum)))
        return real(plan, datum, bearing, lengths)

    monkeypatch.setattr(sp, "hand_layout", spy)
    Simulation(setup).run()
    (plan, at), = seen
    want = sp.drifted_datum(setup, comps[0], setup.windows[0].start_s)
    np.testing.assert_allclose(at, want.xy, atol=1e-6)
    assert plan.radius_m == pytest.approx(plan.search_factor * want.probable_error_m, rel=1e-9)
    # the datum is where the datum hypothesis' LKP drifted: within a few E of it, not the mixture's centroid
    x0, y0 = setup.plane.forward(np.array([106.5]), np.array([-31.0]))
    assert 0 < math.hypot(at[0] - float(np.asarray(x0)[0]), at[1] - float(np.asarray(y0)[0])) < want.drift_m + 1.0


def test_a_case_without_a_datum_takes_the_mode_or_the_centroid(cpu_f64, monkeypatch):
    setup = static_setup(kind="filaments", strategies=("iamsar-hand",), realizations=1, aircraft=2, targets=20,
                         tracers=5000)
    assert sp.incident_datums(setup) == []
    seen = []
    real = sp.hand_layout

    def spy(plan, datum, bearing, lengths):
        seen.append(tuple(datum))
        return real(plan, datum, bearing, lengths)

    monkeypatch.setattr(sp, "hand_layout", spy)
    from tisearch.search.engine import Simulation

    Simulation(setup).run()
    assert len(seen) == 1 and all(math.isfinite(v) for v in seen[0])
