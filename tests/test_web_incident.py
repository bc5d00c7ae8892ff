"""A case of every incident kind from the page's form, and its currents and wind from files, the embedded
ocean or a fetch job: the scenario each writes is the one the loader reads back."""

from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("flask")

from tisearch.config import scenario as scn  # noqa: E402
from tisearch.web import incident  # noqa: E402
from tisearch.web.app import create_app  # noqa: E402
from tisearch.web.fleet import fleet_block, with_fleet  # noqa: E402
from tisearch.web.store import CaseStore  # noqa: E402

# inside yacht-perth's box and times (the embedded ocean): the datum base of a page's case
KINDS = {
    "datum": {"kind": "datum", "lon": 104.25, "lat": -29.5, "error_nm": 3},
    "line": {"kind": "line", "points": [[106.5, -31.0], [106.2, -30.9], [105.95, -30.85]], "cross_track_nm": 2,
             "speed_kn": 6, "time_start": "2014-03-20T02:00Z"},
    "bearing": {"kind": "bearing", "lon": 106.0, "lat": -30.5, "bearing_deg": 250, "bearing_error_deg": 4,
                "range_max_nm": 30, "range_min_nm": 5},
    "area": {"kind": "area", "polygon": [[105.0, -31.0], [105.6, -31.0], [105.6, -30.4], [105.0, -30.4]],
             "time_start": "2014-03-20T04:00Z", "time_end": "2014-03-20T08:00Z", "object": "person-in-water"},
    "sightings": {"kind": "sightings", "polygon": [[105.0, -31.2], [106.0, -31.2], [106.0, -30.2], [105.0, -30.2]],
                  "time_start": "2014-03-20T02:00Z", "candidates": 500,
                  "finds": [{"lon": 105.5, "lat": -30.7, "time": "2014-03-20T12:00Z", "error_km": 8}]},
}


class _NoJobs:
    def __init__(self, store):
        self.store, self.asked = store, []

    def submit(self, case_id, kind, params):
        self.asked.append((kind, params))
        return self.store.create_job(case_id, kind, params)

    def progress(self, case_id, job_id):
        return {"fraction": 0.0, "message": ""}


@pytest.fixture()
def app(tmp_path):
    store = CaseStore(tmp_path / "cases")
    return create_app(tmp_path / "cases", runner=_NoJobs(store))


@pytest.fixture()
def client(app):
    return app.test_client()


def _error(r, status, *words):
    assert r.status_code == status, (r.status_code, r.data[:300])
    assert r.mimetype == "application/json" and "Traceback" not in r.json["error"]
    for w in words:
        assert w in r.json["error"], r.json["error"]


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_case_of_each_kind_loads_as_written(client, app, kind):
    r = client.post("/api/cases", json={"name": kind, "source": "hypothesis", "hypothesis": KINDS[kind]})
    assert r.status_code == 201, r.json
    c = r.json
    assert [h["kind"] for h in c["hypotheses"]] == [kind]
    sc = scn.load_scenario(app.extensions["tisearch"]["store"].scenario_path(c["id"]))
    (h,) = sc.hypotheses
    form = KINDS[kind]
    if kind in ("datum", "bearing"):
        assert (h.lon_deg, h.lat_deg) == (form["lon"], form["lat"])
    if kind == "line":
        assert [list(p) for p in h.points] == form["points"] and h.speed_kn == 6.0
    if kind in ("area", "sightings"):
        assert [list(p) for p in h.polygon] == form["polygon"]
    if kind == "sightings":
        assert len(h.finds) == 1 and h.finds[0].error_km == 8.0
        assert h.finds[0].time == np.datetime64("2014-03-20T12:00:00")
    if kind == "area":
        assert h.time_end == np.datetime64("2014-03-20T08:00:00") and h.object == "person-in-water"
    # the rest of the case is the datum base's: its days and embedded ocean
    assert c["days"] == ["2014-03-20", "2014-03-21"]
    assert c["forcing"]["currents"]["source"] == "synthetic"


@pytest.mark.parametrize("hyp, words", [
    ({"kind": "volcano"}, ["hypothesis.kind", "datum, line"]),
    ({"kind": "line", "points": [[106.5, -31.0]]}, ["hypothesis.points", "2 to"]),
    ({"kind": "area", "polygon": [[1, 2], [3, "x"], [4, 5]]}, ["hypothesis.polygon[1]"]),
    ({"kind": "bearing", "lon": 106, "lat": -30, "bearing_deg": 10}, ["hypothesis.range_max_nm"]),
    ({"kind": "datum", "lon": 104, "lat": -29, "time_start": "yesterday"}, ["hypothesis.time_start", "ISO"]),
    ({"kind": "sightings", "polygon": [[105, -31], [106, -31], [106, -30]]}, ["hypothesis.finds"]),
    # the form is well made, the scenario refuses it: a window ending after the common start
    ({"kind": "datum", "lon": 104, "lat": -29, "time_start": "2014-03-20T06:00Z", "time_end": "2014-03-21T00:00Z"},
     ["scenario: ", "time_end"]),
])
def test_a_bad_incident_is_a_400_naming_the_field(client, hyp, words):
    _error(client.post("/api/cases", json={"name": "x", "source": "hypothesis", "hypothesis": hyp}), 400, *words)
    assert client.get("/api/cases").json["cases"] == []  # nothing kept


@pytest.fixture()
def currents_nc(tmp_path):
    from tisearch.ocean.synth import synthesize

    return synthesize(tmp_path / "cur.nc", box=(100.0, 110.0, -35.0, -26.0), start="2014-03-19T00:00",
                      end="2014-03-23T00:00", step_h=6.0, res_deg=0.5)


def test_currents_from_a_file_then_the_embedded_ocean_again(client, app, currents_nc):
    c = client.post("/api/cases", json={"name": "d", "source": "hypothesis", "hypothesis": KINDS["datum"]}).json
    r = client.post(f"/api/cases/{c['id']}/forcing/currents",
                    data={"file": (io.BytesIO(currents_nc.read_bytes()), "my-ocean.nc")})
    assert r.status_code == 200, r.json
    assert r.json["currents"]["source"] == "case file forcing/currents.nc"
    store = app.extensions["tisearch"]["store"]
    sc = scn.load_scenario(store.scenario_path(c["id"]))
    assert sc.currents.source == str(store.case_dir(c["id"]) / "forcing" / "currents.nc")
    assert sc.wind.source == "synthetic"  # the other forcing untouched
    # a fleet set afterwards keeps the file; the file set again replaces its table, not adds one
    group = {"name": "P-8A", "base_lon_deg": 116.015, "base_lat_deg": -31.66778, "cruise_speed_kmh": 815.0,
             "search_speed_kmh": 380.0, "endurance_h": 10.0, "count": 3}
    r = client.put(f"/api/cases/{c['id']}/fleet", json={"aircraft": [group]})
    assert r.status_code == 200, r.json
    r = client.post(f"/api/cases/{c['id']}/forcing/currents",
                    data={"file": (io.BytesIO(currents_nc.read_bytes()), "again.nc")})
    assert r.status_code == 200, r.json
    text = store.scenario_path(c["id"]).read_text()
    assert text.count("[currents]") == 1 and text.count("[[aircraft]]") == 1
    r = client.post(f"/api/cases/{c['id']}/forcing/currents", json={"source": "default"})
    assert r.json["currents"]["source"] == "synthetic" and "[currents]" not in \
        store.scenario_path(c["id"]).read_text()


def test_a_bad_forcing_upload_is_refused_and_nothing_changes(client, app, tmp_path):
    c = client.post("/api/cases", json={"name": "d", "source": "hypothesis", "hypothesis": KINDS["datum"]}).json
    store = app.extensions["tisearch"]["store"]
    before = store.scenario_path(c["id"]).read_text()
    _error(client.post(f"/api/cases/{c['id']}/forcing/currents",
                       data={"file": (io.BytesIO(b"<html>not a netcdf</html>"), "x.nc")}), 400, "NetCDF")
    _error(client.post(f"/api/cases/{c['id']}/forcing/currents",
                       data={"file": (io.BytesIO(b"CDF\x01"), "x.txt")}), 400, ".nc")
    _error(client.post(f"/api/cases/{c['id']}/forcing/..%2F..%2Fetc", json={"source": "synthetic"}), 404)
    _error(client.post(f"/api/cases/{c['id']}/forcing/wind", json={"source": "/etc/passwd"}), 400)
    _error(client.post(f"/api/cases/{c['id']}/forcing/wind", json={"job": "0000000000000000"}), 404)
    assert store.scenario_path(c["id"]).read_text() == before
    assert not any(p.name.startswith(".upload-") for p in (store.case_dir(c["id"]) / "forcing").iterdir())


def test_fetch_starts_a_job_and_shows_the_command(client, app):
    c = client.post("/api/cases", json={"name": "d", "source": "hypothesis", "hypothesis": KINDS["datum"]}).json
    f = client.get(f"/api/cases/{c['id']}/forcing").json
    assert f["currents"]["fetch"]["hycom"] == "python -m tisearch fetch hycom scenario.toml --out currents.nc"
    assert set(f["wind"]["fetch"]) == {"era5", "gfs"}
    r = client.post(f"/api/cases/{c['id']}/fetch", json={"which": "currents", "service": "hycom"})
    assert r.status_code == 202 and r.json["kind"] == "fetch"
    assert app.extensions["tisearch"]["jobs"].asked[-1] == ("fetch", {"which": "currents", "service": "hycom"})
    _error(client.post(f"/api/cases/{c['id']}/fetch", json={"which": "currents", "service": "era5"}), 400,
           "hycom, cmems")


def test_fetch_job_asks_for_the_box_and_times_the_cli_asks_for(tmp_path, monkeypatch):
    """The job calls the CLI's fetch with `fetch_request` of the case (the network is stubbed)."""
    from tisearch.config.assemble import fetch_request
    from tisearch.ocean import fetch
    from tisearch.web import jobs

    asked = []

    def fake(req, out, **kw):
        asked.append(req)
        out.write_bytes(b"CDF\x01")
        return out

    monkeypatch.setattr(fetch, "fetch", fake)
    out = jobs.fetch_case("yacht-perth", tmp_path, {"which": "wind", "service": "era5"})
    assert out == tmp_path / "wind.nc" and out.is_file()
    assert asked == [fetch_request(scn.load_scenario("yacht-perth"), "era5")]


def test_forcing_and_fleet_blocks_compose_in_either_order():
    base = 'extends = "yacht-perth"\n'
    fleet = fleet_block([{"name": "P-3", "count": 1}])
    a = incident.with_forcing(with_fleet(base, fleet), "wind", "/x/wind.nc")
    b = with_fleet(incident.with_forcing(base, "wind", "/x/wind.nc"), fleet)
    assert a == b
    assert incident.with_forcing(a, "wind", None) == with_fleet(base, fleet)
    with pytest.raises(incident.IncidentError, match=r"own \[wind\] table"):
        incident.with_forcing(base + "[wind]\nsource = 'synthetic'\n", "wind", "/x.nc")
