"""The four route exports (plan.geojson, plan.kml, plan.gpx, waypoints.csv) carry the same waypoints, the
same ETAs and the same degrees-and-minutes positions: each file parsed on its own and compared."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from tisearch.outputs import plan_export as pe

KML = "{http://www.opengis.net/kml/2.2}"


def _fleet():
    rng = np.random.default_rng(7)
    t0 = np.datetime64("2014-03-28T14:00:00.000")
    out = []
    for i, k in enumerate((5, 17)):
        # ETAs with milliseconds, rounded half up to the second in every file
        dt = np.concatenate([[0], np.cumsum(rng.uniform(60, 900, k - 1))]) * 1000 + [499, 500][i]
        out.append({"name": f"aircraft-{i + 1}", "lon": 95.0 + rng.uniform(-1, 1, k).cumsum() * 0.1,
                    "lat": -35.0 + rng.uniform(-1, 1, k).cumsum() * 0.1,
                    "time": t0 + np.round(dt).astype("timedelta64[ms]"), "properties": {"waypoints": k}})
    out.append({"name": "aircraft-3", "lon": np.empty(0), "lat": np.empty(0), "time": t0 + np.empty(0, "m8[ms]"),
                "properties": {"status": "not needed"}})
    return out


def _transit(a):
    return {"name": f"{a['name']} transit out", "lon": np.array([116.0, a["lon"][0]]),
            "lat": np.array([-31.7, a["lat"][0]]), "time": a["time"][:1] - np.array([7200, 0], "m8[s]"),
            "properties": {"aircraft": a["name"], "transit": True, "leg": "out"}}


def _read_geojson(path):
    out = {}
    for f in json.loads(path.read_text())["features"]:
        p = f["properties"]
        if p.get("transit") or f["geometry"] is None:
            continue
        lon, lat = np.asarray(f["geometry"]["coordinates"], float).T
        out[p["aircraft"]] = (lon, lat, p["times"], p["positions"])
    return out


def _read_gpx(path):
    import gpxpy

    out = {}
    for r in gpxpy.parse(path.read_text()).routes:
        if r.type == "transit":
            continue
        pts = r.points
        assert [p.name for p in pts] == [f"{k:03d}" for k in range(len(pts))]
        out[r.name] = (np.array([p.longitude for p in pts]), np.array([p.latitude for p in pts]),
                       [p.time.strftime("%Y-%m-%dT%H:%M:%SZ") for p in pts], [p.comment for p in pts])
    return out


def _read_kml(path):
    root = ET.parse(path).getroot()
    out = {}
    for folder in root.iter(f"{KML}Folder"):
        name = folder.findtext(f"{KML}name")
        if not name.endswith(" waypoints"):
            continue
        marks = folder.findall(f"{KML}Placemark")
        assert [m.findtext(f"{KML}name") for m in marks] == [f"{k:03d}" for k in range(len(marks))]
        ll = np.array([[float(v) for v in m.findtext(f".//{KML}coordinates").split(",")[:2]] for m in marks])
        out[name[: -len(" waypoints")]] = (ll[:, 0], ll[:, 1], [m.findtext(f".//{KML}when") for m in marks],
                                           [m.findtext(f"{KML}description") for m in marks])
    return out


def _read_csv(path):
    out = {}
    with open(path, encoding="utf-8", newline="") as f:
        for row in csv.DictReader(f):
            a = out.setdefault(row["aircraft"], ([], [], [], []))
            assert int(row["seq"]) == len(a[0])
            for col, v in zip(a, (float(row["lon"]), float(row["lat"]), row["time_utc"], row["position"]),
                              strict=True):
                col.append(v)
    return {k: (np.array(v[0]), np.array(v[1]), v[2], v[3]) for k, v in out.items()}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    d = tmp_path_factory.mktemp("exports")
    fleet = _fleet()
    transits = [_transit(a) for a in fleet if len(a["lon"])]
    pe.write_geojson(d / "plan.geojson", fleet, {}, transits)
    pe.write_kml(d / "plan.kml", fleet, ["#1f77b4"], transits)
    pe.write_gpx(d / "plan.gpx", fleet, transits)
    pe.write_waypoints_csv(d / "waypoints.csv", fleet)
    return fleet, {"geojson": _read_geojson(d / "plan.geojson"), "kml": _read_kml(d / "plan.kml"),
                   "gpx": _read_gpx(d / "plan.gpx"), "csv": _read_csv(d / "waypoints.csv")}


@pytest.mark.parametrize("fmt", ["geojson", "kml", "gpx", "csv"])
def test_each_export_carries_the_routes_waypoints_etas_and_positions(written, fmt):
    fleet, files = written
    got = files[fmt]
    assert sorted(got) == ["aircraft-1", "aircraft-2"]  # the aircraft not needed has no route
    for a in fleet[:2]:
        lon, lat, times, positions = got[a["name"]]
        np.testing.assert_allclose(lon, a["lon"], atol=1e-7)
        np.testing.assert_allclose(lat, a["lat"], atol=1e-7)
        # the ETA to the nearest second: ...499 ms rounds down, ...500 ms up
        want = [str((t + np.timedelta64(500, "ms")).astype("datetime64[s]")) + "Z" for t in a["time"]]
        assert times == want
        assert positions == [pe.degrees_minutes(lo, la) for lo, la in zip(a["lon"], a["lat"], strict=True)]
        back = np.array([pe.parse_degrees_minutes(p) for p in positions])
        assert np.abs(back - np.stack([a["lon"], a["lat"]], 1)).max() * 60 <= 0.0005 + 1e-9


def test_the_four_exports_agree_with_each_other(written):
    _, files = written
    ref = files["geojson"]
    for fmt in ("kml", "gpx", "csv"):
        for name, (lon, lat, times, positions) in files[fmt].items():
            rl, ra, rt, rp = ref[name]
            assert times == rt and positions == rp, fmt
            assert np.abs(lon - rl).max() < 1e-7 and np.abs(lat - ra).max() < 1e-7, fmt
