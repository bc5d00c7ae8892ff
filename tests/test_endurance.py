"""Sorties a crew can fly: transits, time on station and reserve within the endurance.

The limit is checked independently of the planner's own arithmetic: from the exported route, with
pyproj.Geod from the base and the cruise speed, and the route's own times.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from pyproj import Geod

from tisearch.config import fleet
from tisearch.errors import InputError
from tisearch.search import planner as pl
from tisearch.search.planner.plan import AircraftPlan

GEOD = Geod(ellps="WGS84")


def _straight(n=200, step=500.0, v=100.0, t0=0.0):
    xy = np.stack([np.arange(n) * step, np.zeros(n)], 1)
    return AircraftPlan(label_xy=xy.copy(), xy=xy, t_s=t0 + np.arange(n) * step / v, speed_ms=v,
                        duration_s=(n - 1) * step / v)


def _transit(base_xy, cruise):
    return lambda p: np.hypot(*(np.asarray(p, float).reshape(-1, 2) - base_xy).T) / cruise


def test_a_sortie_too_long_ends_where_the_flight_home_just_fits():
    a = _straight()  # 99.5 km east at 100 m/s from (0, 0); base 50 km west, cruise 200 m/s
    f = _transit(np.array([-50e3, 0.0]), 200.0)
    full = pl.airborne_s(a, f)  # 250 + 995 + 747.5 s
    assert full == pytest.approx(250.0 + 995.0 + 747.5)
    limit = 1500.0
    cut = pl.fit_endurance(a, f, limit)
    # analytic end: 250 + s/100 + (50e3 + s)/200 = limit - slack  ->  s = (limit - slack - 500) * 200 / 3
    s_end = (limit - pl.endurance.SLACK_S - 500.0) * 200.0 / 3.0
    assert cut.xy[-1, 0] == pytest.approx(s_end, abs=1e-3)
    assert pl.airborne_s(cut, f) <= limit
    assert pl.airborne_s(cut, f) == pytest.approx(limit - pl.endurance.SLACK_S, abs=1e-3)
    assert np.all(np.diff(cut.t_s) >= 0) and cut.label_xy.shape == cut.xy.shape
    assert pl.fit_endurance(a, f, full + 10.0) is a  # fits: unchanged


def test_the_window_end_cuts_too_and_an_unreachable_path_is_not_flown():
    a = _straight(t0=100.0)
    f = _transit(np.array([0.0, 0.0]), 200.0)
    cut = pl.fit_endurance(a, f, 1e9, end_s=600.0)
    assert cut.t_s[-1] <= 600.0 and cut.t_s[-1] == pytest.approx(600.0, abs=1e-6)
    far = _transit(np.array([-50e3, 0.0]), 200.0)  # 250 s each way
    gone = pl.fit_endurance(a, far, 400.0)  # not even the first vertex can be reached and left
    assert len(gone.xy) == 0 and pl.airborne_s(gone, far) == 0.0
    assert len(pl.fit_endurance(a, far, 510.0).xy) >= 2  # 10 s on station, less the slack


def _group(**over):
    g = dict(name="P-3", base_lon_deg=116.0, base_lat_deg=-31.7, cruise_speed_kmh=600.0, search_speed_kmh=380.0,
             endurance_h=12.0, count=1, window_start_utc=None, window_end_utc=None)
    g.update(over)
    return SimpleNamespace(**g)


SPLASH = ((100.0, -32.0), (101.0, -32.0), (101.0, -33.0), (100.0, -33.0))


def test_a_reserve_comes_off_the_time_on_station():
    plain = fleet.sorties([_group()], SPLASH, "14:00")[0]
    kept = fleet.sorties([_group(reserve_h=1.5)], SPLASH, "14:00")[0]
    assert kept.on_station_s == pytest.approx(plain.on_station_s - 1.5 * 3600.0)
    assert kept.airborne_max_s == pytest.approx(12.0 * 3600.0 - 1.5 * 3600.0)
    assert plain.reserve_s == 0.0


def test_a_reserve_not_shorter_than_the_endurance_names_its_key():
    with pytest.raises(InputError) as e:
        fleet.check_fleet([_group(reserve_h=12.0)], SPLASH, "14:00", "fleet.toml")
    assert "aircraft[0].reserve_h" in str(e.value) and "fleet.toml" in str(e.value)


@pytest.fixture(scope="module")
def bases_plan(tmp_path_factory):
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import plan_window, write_plan

    res = plan_window(load_scenario("mh370-area-a-bases"), log=lambda *a: None)
    out = tmp_path_factory.mktemp("plan") / "a-bases"
    write_plan(res, out)
    return res, out


@pytest.mark.slow
def test_every_exported_sortie_of_the_bases_scenario_fits_its_endurance(bases_plan):
    res, out = bases_plan
    doc = json.loads((out / "plan.geojson").read_text())
    routes = [f for f in doc["features"] if not f["properties"].get("transit")]
    assert len(routes) == len(res.sorties) == res.window.aircraft
    flown = 0
    for f, so in zip(routes, res.sorties, strict=True):
        if f["geometry"] is None:
            assert f["properties"]["status"] == "not needed"
            continue
        flown += 1
        c = np.asarray(f["geometry"]["coordinates"], float)
        t = np.array(f["properties"]["times"], dtype="datetime64[s]")
        on_station = float((t[-1] - t[0]) / np.timedelta64(1, "s"))
        (blon, blat), cruise = so.base, so.cruise_ms
        out_m = GEOD.inv(blon, blat, c[0, 0], c[0, 1])[2]
        back_m = GEOD.inv(c[-1, 0], c[-1, 1], blon, blat)[2]
        airborne = out_m / cruise + on_station + back_m / cruise
        assert airborne + so.reserve_s <= so.endurance_s + 1.0, f["properties"]["aircraft"]
        # on station within its window: from the window's opening to its time on station's end
        w0 = res.t_splash + np.timedelta64(int(round(res.window.start_s)), "s")
        assert t[0] >= w0 - np.timedelta64(1, "s")
        assert t[-1] <= w0 + np.timedelta64(int(round(res.window.duration_s)) + 1, "s")
        # every leg flyable at the search speed in its time (the ETAs are to the second: each leg's time is
        # known within one)
        legs = GEOD.inv(c[:-1, 0], c[:-1, 1], c[1:, 0], c[1:, 1])[2]
        dt = np.diff(t).astype(float)
        assert np.all(legs <= so.search_ms * (dt + 1.0) * 1.01 + 50.0)
    assert flown >= 1
    # the first plan overran (what this guards against): the limits were needed
    assert min(so.airborne_max_s - a for so, a in zip(res.sorties, res.first_airborne_s, strict=True)) < 0
