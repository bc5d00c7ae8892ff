"""The fleet as a coordinator knows it (``[[aircraft]]``): transits, time on station, bad input, the engine's
per-aircraft times, the plan's transit legs, and the report's fraction of the effort bound.

The transit is checked against an independent formula (haversine on the mean sphere); the engine's
times on station against the recorded tracks; the report's fractions against success / bound
recomputed here from the saved results.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from tisearch import backend
from tisearch.config import fleet
from tisearch.config import scenario as scn
from tisearch.errors import InputError

PEARCE = (116.015, -31.66778)  # MH370.md:16
R_MEAN_M = 6371008.8  # IUGG mean Earth radius


def haversine_m(lon0, lat0, lon1, lat1) -> float:
    p0, p1 = math.radians(lat0), math.radians(lat1)
    dp, dl = p1 - p0, math.radians(lon1 - lon0)
    a = math.sin(dp / 2) ** 2 + math.cos(p0) * math.cos(p1) * math.sin(dl / 2) ** 2
    return 2 * R_MEAN_M * math.asin(math.sqrt(a))


def group(**kw) -> dict:
    g = {"name": "P-8A", "base_lon_deg": PEARCE[0], "base_lat_deg": PEARCE[1], "cruise_speed_kmh": 815.0,
         "search_speed_kmh": 380.0, "endurance_h": 5.0, "count": 2}
    g.update(kw)
    return g


def demo_fleet(**changes):
    """The demo with two P-8A on station after their transit and one P-3 over its own 14:15-14:45 window."""
    groups = [group(), group(name="P-3", cruise_speed_kmh=610.0, search_speed_kmh=300.0, endurance_h=7.0, count=1,
                            window_start_utc="14:15", window_end_utc="14:45")]
    return scn.with_overrides(scn.load_scenario("demo"), aircraft=groups, **changes)


# --------------------------------------------------------------------------------------------- transit
@pytest.mark.parametrize("target", [(97.0, -31.0), (100.0, -25.0), (96.0, -38.0)])
def test_transit_time_is_the_great_circle_at_cruise_speed(target):
    """A tiny splash area (0.01 degree) far from the base: the geodesic transit agrees with haversine
    to 0.5 % (the ellipsoid and the sphere differ by less than that at these latitudes)."""
    lo, la = target
    poly = ((lo, la), (lo + 0.01, la), (lo + 0.01, la + 0.01), (lo, la + 0.01))
    g = scn.AircraftGroup(**group(count=1))
    s = fleet.sorties([g], poly, "14:00")[0]
    want = min(haversine_m(*PEARCE, x, y) for x, y in poly) / (815.0 / 3.6)
    assert s.transit_s == pytest.approx(want, rel=5e-3)
    assert s.transit_m == pytest.approx(fleet.geodesic_m(*PEARCE, *s.entry), abs=1.0)


def test_base_inside_the_area_has_no_transit():
    poly = ((115.0, -32.0), (117.0, -32.0), (117.0, -31.0), (115.0, -31.0))
    s = fleet.sorties([scn.AircraftGroup(**group(count=1))], poly, "14:00")[0]
    assert s.transit_m == 0.0 and s.on_station_s == pytest.approx(5.0 * 3600)


def test_time_on_station_is_endurance_less_two_transits_unless_a_window_is_given():
    sc = demo_fleet()
    so = sc.fleet()
    assert [s.group for s in so] == ["P-8A", "P-8A", "P-3"]
    p8, p3 = so[0], so[2]
    assert p8.on_station_s == pytest.approx(5.0 * 3600 - 2 * p8.transit_s)
    assert p8.start_s == 14 * 3600  # from the search window's opening
    assert (p3.start_s, p3.end_s) == (14.25 * 3600, 14.75 * 3600)
    # the engine's windows hold every time on station: 14:00 until the P-8As leave
    w0 = sc.windows()[0]
    assert w0[0] == np.datetime64("2014-03-10T14:00")
    assert float((w0[1] - w0[0]) / np.timedelta64(1, "s")) == pytest.approx(p8.on_station_s, abs=1.0)
    from tisearch.config.assemble import fleet_settings

    speeds, on = fleet_settings(sc)
    assert speeds == pytest.approx((380 / 3.6, 380 / 3.6, 300 / 3.6))
    assert on[0] == pytest.approx((0.0, p8.on_station_s)) and on[2] == pytest.approx((900.0, 2700.0))
    text = scn.show(sc)
    assert f"{p8.transit_m / 1e3:.1f}" in text and f"{p8.on_station_s / 3600:.2f}" in text
    assert scn.load_scenario("mh370-area-a-bases").fleet()[0].transit_m > 1.5e6  # Pearce to area A


def test_fleet_round_trips_through_toml(tmp_path):
    sc = demo_fleet()
    (tmp_path / "f.toml").write_text(scn.to_toml(sc))
    assert scn.load_scenario(tmp_path / "f.toml") == sc


# --------------------------------------------------------------------------------------------- bad input
BAD = {
    "aircraft[0].endurance_h": [group(endurance_h=4.0, count=3)],  # 2 x 2.07 h transit: beyond range
    "aircraft[1].endurance_h": [group(), group(endurance_h=5.0, window_start_utc="14:00", window_end_utc="15:30")],
    "aircraft[0].cruise_speed_kmh": [group(cruise_speed_kmh=0.0, count=3)],
    "aircraft[0].search_speed_kmh": [group(search_speed_kmh=-300.0, count=3)],
    "aircraft[0].base_lon_deg": [group(base_lon_deg=100.0, base_lat_deg=-30.0, count=3)],  # the ocean's open water
    "aircraft[0].window_end_utc": [group(window_start_utc="14:00", count=3)],
    "search.aircraft": [group(count=1)],  # the demo flies 3 a day
}


@pytest.mark.parametrize("key", sorted(BAD))
def test_bad_fleet_is_one_line_exit_2_naming_the_field(key, tmp_path, capsys):
    from tisearch.cli import main

    sc = scn.load_scenario("demo")
    text = scn.to_toml(sc)
    for g in BAD[key]:
        text += "\n[[aircraft]]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in g.items())
    path = tmp_path / "bad.toml"
    path.write_text(text)
    runs = [["show", str(path)]]
    if key == "aircraft[0].endurance_h":  # and once through plan: nothing written
        runs.append(["plan", str(path), "--out", str(tmp_path / "out")])
    for args in runs:
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and key in err[0] and str(path) in err[0], err
    assert not (tmp_path / "out").exists()


def test_a_base_in_the_currents_open_water_is_refused_on_land_or_outside_accepted():
    lon, lat = np.arange(100.0, 120.01, 0.25), np.arange(-40.0, -20.01, 0.25)
    land = np.zeros((lat.size, lon.size), bool)
    land[:, lon >= 115.0] = True  # a coast at 115 E
    ok = [scn.AircraftGroup(**group())]
    fleet.check_bases_on_land(ok, "f.toml", land, lon, lat)  # Pearce: on land
    fleet.check_bases_on_land([scn.AircraftGroup(**group(base_lon_deg=130.0))], "f.toml", land, lon, lat)  # outside
    with pytest.raises(InputError, match=r"aircraft\[0\]\.base_lon_deg"):
        fleet.check_bases_on_land([scn.AircraftGroup(**group(base_lon_deg=110.0))], "f.toml", land, lon, lat)


# --------------------------------------------------------------------------------------------- engine
def _setup_fields(setup) -> dict:
    out = {f.name: getattr(setup, f.name) for f in dataclasses.fields(setup) if f.compare}
    out["plane"] = setup.plane.proj4
    out["flow"] = (setup.flow.grid, setup.flow.t_ref)
    return out


def test_a_scenario_without_bases_gives_the_setup_it_gave_before():
    """Without [[aircraft]] nothing changes: the paper's windows, no per-aircraft speeds or times. With one group
    whose window is the search window and whose speed is the common one, the setup is the same but for
    the per-aircraft fields saying so."""
    from tisearch.config.assemble import build_setup

    backend.init("cpu", "f32")
    demo = scn.load_scenario("demo")
    d0 = demo.search.days[0]
    sc = scn.with_overrides(demo, **{"drift.tracers": 1000, "search.days": [d0], "search.aircraft": [3],
                                     "reported_areas": [r for r in demo.reported_areas if r.day == d0]})
    plain, meta = build_setup(sc)
    assert plain.aircraft_on_station_s is None and plain.aircraft_speeds_ms is None
    def sec(t):
        return float((t - meta["t_splash"]) / np.timedelta64(1, "s"))

    t_s = [(sec(a), sec(b)) for a, b, _ in sc.search.windows()]
    assert [(w.start_s, w.end_s) for w in plain.windows] == t_s
    same = scn.with_overrides(sc, aircraft=[group(count=3, endurance_h=6.0, window_start_utc="14:00",
                                                  window_end_utc="15:00")])
    based, _ = build_setup(same)
    assert based.aircraft_on_station_s == ((0.0, 3600.0),) * 3
    assert based.aircraft_speeds_ms == pytest.approx((380 / 3.6,) * 3)
    back = dataclasses.replace(based, aircraft_on_station_s=None, aircraft_speeds_ms=None)
    assert _setup_fields(back) == _setup_fields(plain)


@pytest.fixture(scope="module")
def fleet_run(tmp_path_factory, cpu_f32_module):
    """One small run of the demo fleet (mdsmc and lawnmower-hull only: the sweep width's old NaN case)."""
    from tisearch.jobs.run import run_one
    from tisearch.outputs.report import write_report

    sc = demo_fleet(**{"drift.tracers": 2000, "targets.count": 100, "ensemble.realizations": 2,
                       "search.grid_cells": 64, "search.step_s": 30.0})
    out = tmp_path_factory.mktemp("fleet_run")
    ds, rt = run_one(sc, out, 0, ["mdsmc", "lawnmower-hull"], log=lambda *a: None, show_progress=False,
                     optimum=True)
    write_report(ds, out / "report.md")
    return sc, ds, out


@pytest.mark.slow
def test_aircraft_fly_only_their_time_on_station(fleet_run):
    sc, ds, _ = fleet_run
    so = sc.fleet()
    day0 = np.datetime64("2014-03-10")
    t = ds["track_time"].values
    for s in ("mdsmc", "lawnmower-hull"):
        x = ds["agent_x"].sel(strategy=s).values[0]  # (track_time, agent)
        for a, sortie in enumerate(so):
            flying = t[np.isfinite(x[:, a]) & (t < day0 + np.timedelta64(1, "D"))]
            rel = (flying - day0) / np.timedelta64(1, "s")
            assert rel.min() >= sortie.start_s - 1 and rel.max() <= sortie.end_s + 60, (s, a)
            if sortie.own_window:
                assert rel.max() - rel.min() < 0.55 * 3600  # the P-3's 30 minutes, not the window's 51
    assert math.isfinite(ds.attrs["sweep_width_m"]) and ds.attrs["sweep_width_m"] > 0
    w = ds.attrs["sweep_width_m"]
    want = w * sum(s.search_ms * s.on_station_s for s in so)
    assert ds["effort"].values == pytest.approx([want, want], rel=1e-6)


@pytest.mark.slow
def test_report_fraction_of_the_bound_is_success_gain_over_the_saved_bound(fleet_run):
    from tisearch.outputs.report import window_success

    _, ds, out = fleet_run
    dA = float(ds.attrs["dx_m"]) ** 2
    bounds = []
    for d in range(ds.sizes["day"]):
        # the bound recomputed here: densest cells first, the last one in part
        p = np.sort(np.asarray(ds["density_day"].values[d], np.float64).ravel())[::-1]
        k = float(ds["effort"].values[d]) / dA
        bounds.append((p[: int(k)].sum() + p[int(k)] * (k - int(k))) * dA)
    assert ds["effort_bound"].values == pytest.approx(bounds, rel=1e-9)
    text = (out / "report.md").read_text()
    for s in ("mdsmc", "lawnmower-hull"):
        w = window_success(ds, s)
        gain = np.diff(np.concatenate([np.zeros((w.shape[0], 1)), w], axis=1), axis=1)
        row = next(ln for ln in text.splitlines() if ln.startswith(f"| {s} |") and "±" in ln and "." in ln
                   and ln.count("|") == 2 + len(bounds))
        got = [float(m) for m in re.findall(r"(\d+\.\d{3}) ±", row)]
        # the report's fraction is of each strategy's own day bound (day_bound), not of the prior's
        assert got == pytest.approx((gain / ds["day_bound"].sel(strategy=s).values).mean(axis=0), abs=6e-4)


# --------------------------------------------------------------------------------------------- the plan
@pytest.mark.slow
def test_plan_exports_transit_legs_flagged_and_read_back_without_them(tmp_path):
    backend.init("cpu", "f32")
    from tisearch.jobs.plan import plan_window, write_plan
    from tisearch.search.trackfile import read_tracks

    sc = demo_fleet(**{"drift.tracers": 2000, "search.grid_cells": 64})
    res = plan_window(sc, log=lambda *a: None)
    so = sc.fleet()
    for a, s in zip(res.plan.aircraft, so, strict=True):
        assert a.t_s[0] == pytest.approx(s.start_s - 14 * 3600) and a.t_s[-1] <= s.end_s - 14 * 3600 + 1e-6
    write_plan(res, tmp_path)
    doc = json.loads((tmp_path / "plan.geojson").read_text())
    legs = [f for f in doc["features"] if f["properties"].get("transit")]
    station = {f["properties"]["aircraft"]: f for f in doc["features"] if not f["properties"].get("transit")}
    assert len(legs) == 2 * len(station) == 6
    for f in legs:
        p, c = f["properties"], f["geometry"]["coordinates"]
        st = station[p["aircraft"]]
        if p["leg"] == "out":
            assert c[0] == pytest.approx(list(PEARCE)) and c[-1] == pytest.approx(st["geometry"]["coordinates"][0])
            assert p["end_time"] == st["properties"]["start_time"]
        else:
            assert c[-1] == pytest.approx(list(PEARCE)) and p["start_time"] == st["properties"]["end_time"]
        d = haversine_m(*c[0], *c[-1])
        assert p["distance_km"] * 1e3 == pytest.approx(d, rel=5e-3)
        span = np.datetime64(p["end_time"][:-1]) - np.datetime64(p["start_time"][:-1])
        hours = span / np.timedelta64(1, "s") / 3600
        assert hours == pytest.approx(p["distance_km"] / p["cruise_speed_kmh"], abs=1e-3)
    for name in ("plan.geojson", "plan.gpx"):
        assert sorted(t["name"] for t in read_tracks(tmp_path / name)) == sorted(station)
    md = (tmp_path / "plan.md").read_text()
    assert "Transits" in md and md.count("| P-8A |") == 2 and md.count("| P-3 |") == 1
