"""The web application's jobs in their own processes: drift, plan, upload the flown tracks, plan again,
the KML, cancellation and two plans at once (the demo scenario: tens of seconds)."""

from __future__ import annotations

import io
import json
import os
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pytest.importorskip("flask")

from tisearch.web.app import create_app  # noqa: E402

pytestmark = pytest.mark.slow
KML = "{http://www.opengis.net/kml/2.2}"


def _wait(c, cid, jid, timeout=240):
    t0 = time.time()
    while time.time() - t0 < timeout:
        j = c.get(f"/api/cases/{cid}/jobs/{jid}").json
        if j["state"] not in ("queued", "running"):
            return j
        time.sleep(0.5)
    raise AssertionError(f"job {jid} still {j['state']} after {timeout} s")


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    os.environ.setdefault("TISEARCH_BACKEND", "cpu")
    app = create_app(tmp_path_factory.mktemp("cases"), slots=2)
    c = app.test_client()
    cid = c.post("/api/cases", json={"name": "example", "source": "scenario", "scenario": "demo"}).json["id"]
    drift = c.post(f"/api/cases/{cid}/drift").json
    plan1 = c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-10"}).json
    drift, plan1 = _wait(c, cid, drift["id"]), _wait(c, cid, plan1["id"])
    yield app, c, cid, drift, plan1
    app.extensions["tisearch"]["jobs"].shutdown()


def test_drift_and_plan_run_at_once(served):
    _, _, _, drift, plan1 = served
    assert drift["state"] == "done" and plan1["state"] == "done", (drift["error"], plan1["error"])
    # two jobs of the same case overlapped: neither waited for the other
    assert drift["started"] < plan1["finished"] and plan1["started"] < drift["finished"]


def test_drift_frames_cover_the_windows(served):
    _, c, cid, drift, _ = served
    fr = json.loads(c.get(f"/api/cases/{cid}/files/jobs/{drift['id']}/frames.json").data)
    assert fr["frames"][0]["time"] == "2014-03-08T00:30:00Z" and fr["frames"][-1]["time"] == "2014-03-11T15:00:00Z"
    assert [w["start"] for w in fr["windows"]] == ["2014-03-10T14:00:00Z", "2014-03-11T14:00:00Z"]
    for f in fr["frames"]:
        a50, a90 = f["containment"]["0.5"]["area_km2"], f["containment"]["0.9"]["area_km2"]
        assert 0 < a50 < a90
        png = c.get(f"/api/cases/{cid}/files/jobs/{drift['id']}/{f['image']}")
        assert png.status_code == 200 and png.data[:8] == b"\x89PNG\r\n\x1a\n"
    # the splash disc (about 2,700 km2, uniform) holds 50% in about half its area at the start
    assert 0.35 < fr["frames"][0]["containment"]["0.5"]["area_km2"] / 2700 < 0.7
    # the cloud spreads as it drifts
    assert fr["frames"][-1]["containment"]["0.9"]["area_km2"] > fr["frames"][0]["containment"]["0.9"]["area_km2"]


def test_upload_the_flown_plan_and_plan_again(served):
    _, c, cid, _, plan1 = served
    gpx = c.get(f"/api/cases/{cid}/files/jobs/{plan1['id']}/plan/plan.gpx?download=1")
    assert gpx.status_code == 200 and "attachment" in gpx.headers["Content-Disposition"]
    up = c.post(f"/api/cases/{cid}/tracks", data={"file": (io.BytesIO(gpx.data), "day1.gpx")},
                content_type="multipart/form-data")
    assert up.status_code == 201, up.json
    p_free = c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-11"}).json
    p_after = c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-11", "searched": [up.json["name"]]}).json
    p_free, p_after = _wait(c, cid, p_free["id"]), _wait(c, cid, p_after["id"])
    assert p_free["state"] == p_after["state"] == "done", (p_free["error"], p_after["error"])
    s_free = json.loads(c.get(f"/api/cases/{cid}/files/jobs/{p_free['id']}/summary.json").data)
    s_after = json.loads(c.get(f"/api/cases/{cid}/files/jobs/{p_after['id']}/summary.json").data)
    assert s_after["day"] == "2014-03-11" and len(s_after["aircraft"]) == 3
    # what day 1 searched is mostly gone: the same fleet expects less on day 2
    assert s_after["expected_pos"] < s_free["expected_pos"]
    kml = c.get(f"/api/cases/{cid}/files/jobs/{p_after['id']}/plan/plan.kml?download=1")
    root = ET.fromstring(kml.data)
    names = {p.findtext(f"{KML}name") for p in root.iter(f"{KML}Placemark")}
    assert {"aircraft-1", "aircraft-2", "aircraft-3"} <= names
    coords = [ln.findtext(f"{KML}coordinates") for ln in root.iter(f"{KML}LineString")]
    lon, lat = np.array([[float(v) for v in pt.split(",")[:2]] for s in coords for pt in s.split()]).T
    assert 96 < lon.min() and lon.max() < 100 and -32.5 < lat.min() and lat.max() < -29


def test_cancel_a_running_plan(served):
    app, c, cid, _, _ = served
    j = c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-10"}).json
    store = app.extensions["tisearch"]["store"]
    prog = store.job_dir(cid, j["id"]) / "progress.json"
    t0 = time.time()
    while not prog.exists() and time.time() - t0 < 60:
        time.sleep(0.1)
    pid = json.loads(prog.read_text())["pid"]
    r = c.post(f"/api/cases/{cid}/jobs/{j['id']}/cancel")
    assert r.status_code == 200 and r.json["state"] == "cancelled"
    t0 = time.time()
    while time.time() - t0 < 10:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("the cancelled job's process is still alive")
    assert _wait(c, cid, j["id"])["state"] == "cancelled"
    assert not (store.job_dir(cid, j["id"]) / "plan").exists()  # nothing half-written
    assert c.post(f"/api/cases/{cid}/jobs/{j['id']}/cancel").status_code == 409


def _listed_and_downloadable(app, c, cid, job):
    """Every file the job wrote is in its listing, and each downloads whole as an attachment."""
    store = app.extensions["tisearch"]["store"]
    d, base = store.job_dir(cid, job["id"]), store.case_dir(cid)
    on_disk = {str(p.relative_to(base)) for p in d.rglob("*") if p.is_file() and p.name != "progress.json"
               and not any(s.startswith(".") for s in p.relative_to(base).parts)}
    files = c.get(f"/api/cases/{cid}/jobs/{job['id']}").json["files"]
    assert set(files) == on_disk
    for rel in files:
        r = c.get(f"/api/cases/{cid}/files/{rel}?download=1")
        assert r.status_code == 200 and "attachment" in r.headers["Content-Disposition"], rel
        assert r.data == (base / rel).read_bytes(), rel
    return {f.split("/", 2)[2] for f in files}


def test_every_plan_export_is_listed_and_downloadable(served):
    app, c, cid, _, plan1 = served
    names = _listed_and_downloadable(app, c, cid, plan1)
    plan = {n[5:] for n in names if n.startswith("plan/")}
    assert {"plan.geojson", "plan.kml", "plan.gpx", "waypoints.csv", "probability.nc", "containment.geojson",
            "plan.png", "plan.md", "sap.md", "probability.tif"} <= plan
    flying = [a for a in json.loads(c.get(f"/api/cases/{cid}/files/jobs/{plan1['id']}/summary.json").data)[
        "aircraft"] if a["start"]]
    for n in range(1, len(flying) + 1):
        assert {f"briefing-aircraft-{n}.png", f"briefing-aircraft-{n}.pdf"} <= plan, sorted(plan)


@pytest.fixture(scope="module")
def compared(served):
    _, c, cid, _, plan1 = served
    j = c.post(f"/api/cases/{cid}/compare", json={"strategies": ["mdsmc", "pattern-ps", f"plan:{plan1['id']}"],
                                                  "realizations": 2}).json
    return _wait(c, cid, j["id"])


def _report_rows(md: str) -> dict:
    rows = {}
    for line in md.splitlines():
        cells = [x.strip() for x in line.strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 9 and cells[1].replace(".", "").isdigit():
            rows[cells[0]] = (float(cells[1]), float(cells[6]))
    return rows


def test_compare_shows_report_numbers_and_curves(served, compared):
    app, c, cid, _, plan1 = served
    assert compared["state"] == "done", compared["error"]
    cmp = json.loads(c.get(f"/api/cases/{cid}/files/jobs/{compared['id']}/comparison.json").data)
    labels = [s["label"] for s in cmp["strategies"]]
    assert labels[:2] == ["mdsmc", "pattern-ps"] and plan1["id"] in labels[2]
    md = c.get(f"/api/cases/{cid}/files/jobs/{compared['id']}/run/report.md").data.decode()
    rows = _report_rows(md)
    assert len(rows) == 3
    for s, (mean_pct, day1_pct) in zip(cmp["strategies"], rows.values(), strict=True):
        assert s["realizations"] == 2
        assert abs(100 * s["mean"] - mean_pct) <= 0.051 and abs(100 * s["first_day_mean"] - day1_pct) <= 0.051
        curve = np.array(s["curve"])
        assert len(curve) == len(cmp["time_h"]) and np.all(np.diff(curve) >= -1e-6)  # success never falls
        assert abs(curve[-1] - s["mean"]) < 1e-4  # the curve ends on the final success
    assert np.all(np.diff(cmp["time_h"]) > 0) and cmp["time_h"][0] == 0
    names = _listed_and_downloadable(app, c, cid, compared)
    assert {"comparison.json", "run/results.nc", "run/report.md", "run/success.png"} <= names


def test_compare_refuses_unknown_strategies_and_paths(served):
    _, c, cid, drift, _ = served
    for bad in (["nope"], [f"tracks:{__file__}"], [f"plan:{drift['id']}"], [], "mdsmc"):
        r = c.post(f"/api/cases/{cid}/compare", json={"strategies": bad})
        assert r.status_code in (400, 404) and "error" in r.json, bad
    assert c.post(f"/api/cases/{cid}/video", json={"run": drift["id"]}).status_code == 400


def test_video_of_a_compare_run(served, compared):
    app, c, cid, _, _ = served
    j = c.post(f"/api/cases/{cid}/video", json={"run": compared["id"]}).json
    j = _wait(c, cid, j["id"])
    assert j["state"] == "done", j["error"]
    mp4 = c.get(f"/api/cases/{cid}/files/jobs/{j['id']}/search.mp4?download=1")
    assert mp4.status_code == 200 and mp4.data[4:8] == b"ftyp"  # an MP4 container
    assert _listed_and_downloadable(app, c, cid, j) == {"search.mp4"}


def _pid(store, cid, job) -> int:
    return json.loads((store.job_dir(cid, job["id"]) / "progress.json").read_text())["pid"]


def test_every_job_but_a_cases_plans_had_a_process_of_its_own_and_a_spare_waits(served):
    """The spare worker (JobRunner.spare) is taken by one job only: the processes of the jobs other than plans all
    differ, none ran a plan, and a new spare, none of them nor a case's kept plan process, waits for the next job."""
    app, _, _, _, _ = served
    runner, store = app.extensions["tisearch"]["jobs"], app.extensions["tisearch"]["store"]
    pids, plans = [], set()
    for cid in [c["id"] for c in store.list_cases()]:
        for j in store.list_jobs(cid):
            if j["state"] == "done":
                (plans.add if j["kind"] == "plan" else pids.append)(_pid(store, cid, j))
    assert len(pids) >= 3 and len(set(pids)) == len(pids) and not plans & set(pids)
    t0 = time.time()
    while time.time() - t0 < 120 and not (runner._spare is not None and runner._spare._processes):
        time.sleep(0.5)
    spare = set(runner._spare._processes)
    kept = {p for ex in runner._kept.values() for p in ex._processes}
    assert len(spare) == 1 and not spare & (set(pids) | plans | kept)


def test_a_case_plans_again_in_its_kept_process_from_its_kept_state(served):
    """A case's next plan runs in the process of its last (the window's start state in memory), and makes the
    same plan as one built afresh; the state is kept in the case's folder too, and an edited case builds anew."""
    app, c, cid, _, plan1 = served
    store = app.extensions["tisearch"]["store"]
    a = _wait(c, cid, c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-10"}).json["id"])
    b = _wait(c, cid, c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-10"}).json["id"])
    assert a["state"] == b["state"] == "done", (a["error"], b["error"])
    assert _pid(store, cid, a) == _pid(store, cid, b)
    summary = [c.get(f"/api/cases/{cid}/files/jobs/{j['id']}/summary.json").json for j in (plan1, a, b)]
    assert summary[0] == summary[1] == summary[2]
    path = store.case_dir(cid) / "state" / "window-2014-03-10.npz"
    with np.load(path) as z:
        key = str(z["key"])
    scenario = store.scenario_path(cid)
    scenario.write_text(scenario.read_text() + "\n[search]\naircraft = [2, 3]\n")  # the case edited
    e = _wait(c, cid, c.post(f"/api/cases/{cid}/plan", json={"day": "2014-03-10"}).json["id"])
    assert e["state"] == "done", e["error"]
    with np.load(path) as z:
        assert str(z["key"]) != key
    assert len(c.get(f"/api/cases/{cid}/files/jobs/{e['id']}/summary.json").json["aircraft"]) == 2
