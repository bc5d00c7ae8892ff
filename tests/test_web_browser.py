"""The coordinator's page in a real browser (headless Chromium, Debian's, driven by Playwright):
create the example case, drift, plan, upload the flown GPX, plan again, download the KML.

Screenshots of each step are kept in the test's tmp folder; with ``TISEARCH_WEB_SCREENSHOTS=DIR``
they are copied there too (docs/img for docs/how-to/web.md).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
# skipped per test, not per module, so that under CI (ci_required) a missing browser fails the test
pytestmark = [pytest.mark.slow, pytest.mark.ci_required]


@pytest.fixture(autouse=True)
def _browser_present():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} absent (apt-get install chromium)")
    pytest.importorskip("playwright.sync_api")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
KML = "{http://www.opengis.net/kml/2.2}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def server(tmp_path):
    port = _free_port()
    env = dict(os.environ, TISEARCH_BACKEND="cpu", TISEARCH_CASES=str(tmp_path / "cases"))
    env.pop("TISEARCH_TOKEN", None)
    # the server's log to a file: a pipe nobody reads fills up and blocks the server's writes, then its answers
    log = open(tmp_path / "server.log", "w")  # noqa: SIM115 - closed after the server
    proc = subprocess.Popen([sys.executable, "-m", "tisearch", "serve", "--port", str(port)], env=env,
                            stdout=log, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}/"
    t0 = time.time()
    while time.time() - t0 < 60:
        try:
            urllib.request.urlopen(url + "api/cases", timeout=2)
            break
        except OSError:
            if proc.poll() is not None:
                raise AssertionError((tmp_path / "server.log").read_text()[-4000:]) from None
            time.sleep(0.3)
    yield url
    proc.terminate()
    proc.wait(20)
    log.close()


def plan_job(page) -> str:
    """The strategy value of the page's last finished plan."""
    return page.locator("#strategy-list input[value^='plan:']").last.get_attribute("value")


def test_the_coordinators_day_in_a_browser(server, tmp_path):
    shots = tmp_path / "screenshots"
    shots.mkdir()
    outside = []

    def shot(page, name):
        page.screenshot(path=str(shots / f"{name}.png"))

    from playwright.sync_api import expect, sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800}, accept_downloads=True)
        page.on("request", lambda r: None if r.url.startswith(server) else outside.append(r.url))
        page.goto(server)
        page.wait_for_selector("#case-source option[value='scenario:demo']", state="attached")
        page.wait_for_selector("#map svg path", state="attached")  # the shipped coastline
        page.fill("#case-name", "example")
        page.select_option("#case-source", "scenario:demo")
        page.click("#create-case")
        page.wait_for_selector("#plan-day option[value='2014-03-11']", state="attached")
        shot(page, "1-case")

        page.click("#run-drift")
        page.wait_for_selector("body[data-drift='done']", timeout=240_000)
        page.wait_for_selector("img.leaflet-image-layer")
        page.fill("#time-slider", "20")  # a frame inside the drift, with its containment contours
        page.dispatch_event("#time-slider", "input")
        assert "50% in" in page.inner_text("#time-label")
        shot(page, "2-drift")
        # Play steps the slider through the frames, each with its own image and contours
        before = page.inner_text("#time-label")
        page.click("#play")
        expect(page.locator("#time-slider")).not_to_have_value("20")
        page.click("#play")
        assert page.inner_text("#play") == "Play" and page.inner_text("#time-label") != before
        assert page.locator("path.leaflet-interactive").count() >= 2  # the 50 % and 90 % contours

        page.select_option("#plan-day", "2014-03-10")
        page.click("#run-plan")
        page.wait_for_selector("body[data-plan='done']", timeout=240_000)
        rows = page.locator("#aircraft-table tbody tr")
        assert rows.count() == 3
        shot(page, "3-plan")

        with page.expect_download() as dl:
            page.click("#downloads a[data-rel$='plan/plan.gpx']")
        gpx = tmp_path / "flown.gpx"
        dl.value.save_as(gpx)
        page.set_input_files("#track-file", str(gpx))
        page.click("#upload-track")
        page.wait_for_selector("#track-list input[value='01-flown.gpx']")
        assert "uploaded 01-flown.gpx" in page.inner_text("#msg")

        page.select_option("#plan-day", "2014-03-11")
        page.click("#run-plan")
        page.wait_for_selector("body[data-plan='running']", state="attached")
        page.wait_for_selector("body[data-plan='done']", timeout=240_000)
        assert "after 01-flown.gpx" in page.inner_text("#plan-status")
        shot(page, "4-replan")

        kmls = page.locator("#downloads a[data-rel$='plan/plan.kml']")
        assert kmls.count() == 2
        with page.expect_download() as dl:
            kmls.last.click()
        kml = tmp_path / "plan.kml"
        dl.value.save_as(kml)

        # every other export of the re-plan, each checked as the format it is
        got = {}
        for name in EXPORTS:
            with page.expect_download() as dl:
                page.locator(f"#downloads a[data-rel$='plan/{name}']").last.click()
            got[name] = tmp_path / "exports" / name
            dl.value.save_as(got[name])
        _check_exports(got)

        # the first plan's routes uploaded as GeoJSON and as CSV too: each format parsed as it claims
        for name, upload in (("plan.geojson", "flown.geojson"), ("waypoints.csv", "flown.csv")):
            with page.expect_download() as dl:
                page.locator(f"#downloads a[data-rel$='plan/{name}']").first.click()
            dl.value.save_as(tmp_path / upload)
            page.set_input_files("#track-file", str(tmp_path / upload))
            page.click("#upload-track")
            page.wait_for_selector(f"#track-list input[value$='-{upload}']", state="attached")
            assert "3 track(s)" in page.inner_text("#msg")

        # compare the second day's plan (ticked by default) with the IAMSAR parallel sweep, 2 realizations
        for box in page.locator("#strategy-list input").all():
            box.set_checked(box.get_attribute("value") in ("pattern-ps", plan_job(page)))
        page.fill("#compare-realizations", "2")
        page.click("#run-compare")
        page.wait_for_selector("body[data-compare='done']", timeout=240_000)
        cells = [r.split("\t") for r in page.inner_text("#success-table tbody").splitlines()]
        assert [c[0] for c in cells][0] == "pattern-ps" and len(cells) == 2
        assert page.locator("#success-curves polyline").count() == 2
        assert page.locator("#downloads a[data-rel$='run/report.md']").count() == 1
        page.locator("#run-video").scroll_into_view_if_needed()
        shot(page, "5-compare")

        page.click("#run-video")
        page.wait_for_selector("body[data-video='done']", timeout=300_000)
        with page.expect_download() as dl:
            page.click("#downloads a[data-rel$='search.mp4']")
        dl.value.save_as(tmp_path / "search.mp4")
        assert (tmp_path / "search.mp4").read_bytes()[4:8] == b"ftyp"  # an MP4 container

        # a fleet from a base: each aircraft's endurance left, before any plan
        page.click("#add-group")
        page.fill("#fleet-per-day", "3, 3")
        page.click("#set-fleet")
        page.wait_for_selector("body[data-fleet='set']", state="attached")
        assert page.locator("#sortie-table tbody tr").count() == 3
        browser.close()

    names = {pm.findtext(f"{KML}name") for pm in ET.parse(kml).getroot().iter(f"{KML}Placemark")}
    assert {"aircraft-1", "aircraft-2", "aircraft-3"} <= names
    assert outside == []  # the page asked nothing of the internet
    _keep(shots)


def test_a_plan_from_bases_tables_the_endurance_left(server, tmp_path):
    """The demo flown from a base (a fleet group set on the page): each aircraft's route with its time on
    station, expected POS and endurance left after the transits and the reserve."""
    from playwright.sync_api import sync_playwright

    shots = tmp_path / "screenshots"
    shots.mkdir()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(server)
        page.wait_for_selector("#case-source option[value='scenario:demo']", state="attached")
        page.fill("#case-name", "from-perth")
        page.select_option("#case-source", "scenario:demo")
        page.click("#create-case")
        page.wait_for_selector("#plan-day option[value='2014-03-10']", state="attached")
        page.click("#add-group")
        page.fill("#fleet-per-day", "3, 3")
        page.click("#set-fleet")
        page.wait_for_selector("body[data-fleet='set']", state="attached")
        page.select_option("#plan-day", "2014-03-10")
        page.click("#run-plan")
        page.wait_for_selector("body[data-plan='done'], body[data-plan='failed']", state="attached", timeout=300_000)
        state = page.evaluate("document.body.dataset.plan")
        assert state == "done", page.inner_text("#plan-status")
        left = [r.split("\t")[-1] for r in page.inner_text("#aircraft-table tbody").splitlines()]
        assert len(left) == 3 and all(0.0 <= float(v) < 10.0 for v in left), left
        page.locator("#aircraft-table").scroll_into_view_if_needed()
        page.screenshot(path=str(shots / "8-fleet-plan.png"))
        browser.close()
    _keep(shots)


def _keep(shots: Path) -> None:
    """Copy the screenshots to ``TISEARCH_WEB_SCREENSHOTS`` as ``web-NAME.png`` (less the step's number)."""
    dest = os.environ.get("TISEARCH_WEB_SCREENSHOTS")
    if dest:
        Path(dest).mkdir(parents=True, exist_ok=True)
        for f in shots.iterdir():
            shutil.copy(f, Path(dest) / f"web-{f.name.split('-', 1)[-1]}")


EXPORTS = ("plan.geojson", "plan.gpx", "waypoints.csv", "sap.md", "probability.tif", "briefing-aircraft-1.png",
           "briefing-aircraft-1.pdf", "containment.geojson")


def _check_exports(got: dict) -> None:
    """Each downloaded export parses as its format and names the plan's aircraft."""
    geo = json.loads(got["plan.geojson"].read_text())
    assert {f["properties"]["aircraft"] for f in geo["features"]} >= {"aircraft-1", "aircraft-2", "aircraft-3"}
    assert json.loads(got["containment.geojson"].read_text())["type"] == "FeatureCollection"
    gpx = ET.parse(got["plan.gpx"]).getroot()
    assert gpx.tag.endswith("gpx") and len([e for e in gpx.iter() if e.tag.endswith("rtept") or
                                            e.tag.endswith("trkpt")]) > 3
    with open(got["waypoints.csv"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert {"aircraft", "lon", "lat", "time_utc"} <= set(rows[0]) and {r["aircraft"] for r in rows} >= {"aircraft-1"}
    assert "aircraft-1" in got["sap.md"].read_text()
    assert got["probability.tif"].read_bytes()[:4] in (b"II*\x00", b"MM\x00*")
    assert got["briefing-aircraft-1.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert got["briefing-aircraft-1.pdf"].read_bytes()[:5] == b"%PDF-"


def _click_map(page, lon: float, lat: float) -> None:
    """A click on the map where (lon, lat) is drawn."""
    x, y = page.evaluate("([lat, lon]) => { const p = map.latLngToContainerPoint([lat, lon]); return [p.x, p.y]; }",
                         [lat, lon])
    box = page.locator("#map").bounding_box()
    page.mouse.click(box["x"] + x, box["y"] + y)


# the incident of each kind on the page's datum base (yacht-perth, the embedded ocean), clicked on the map
CLICKED = {
    "datum": {"point": (105.6, -30.7)},
    "line": {"vertices": [(106.5, -31.0), (106.2, -30.9), (105.95, -30.85)],
             "fill": {"#hyp-speed-kn": "6", "#hyp-time-start": "2014-03-20T02:00Z"}},
    "bearing": {"point": (106.0, -30.5), "fill": {"#hyp-range-min": "5"}},
    "area": {"vertices": [(105.0, -31.0), (105.6, -31.0), (105.6, -30.4), (105.0, -30.4)],
             "fill": {"#hyp-time-start": "2014-03-20T04:00Z", "#hyp-object": "person-in-water"}},
    "sightings": {"vertices": [(105.0, -31.2), (106.0, -31.2), (106.0, -30.2), (105.0, -30.2)],
                  "finds": [(105.5, -30.7)],
                  "fill": {"#hyp-time-start": "2014-03-20T02:00Z", "#hyp-candidates": "500"}},
}


def test_every_incident_kind_and_forcing_from_the_page(server, tmp_path):
    """A case of each kind from the form and map clicks; the currents of one from a NetCDF file, its drift
    on them; a fetch (offline here: its failure is one line on the page) beside the command it runs."""
    from playwright.sync_api import expect, sync_playwright

    from tisearch.ocean.synth import synthesize

    shots = tmp_path / "screenshots"
    shots.mkdir()
    nc = synthesize(tmp_path / "my-currents.nc", box=(100.0, 110.0, -35.0, -26.0), start="2014-03-19T00:00",
                    end="2014-03-23T00:00", step_h=6.0, res_deg=0.5)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(server)
        page.wait_for_selector("#case-source option[value='kind:sightings']", state="attached")
        page.evaluate("map.setView([-30.7, 105.7], 8)")
        for kind, how in CLICKED.items():
            page.fill("#case-name", kind)
            page.select_option("#case-source", f"kind:{kind}")
            if kind in ("line", "area", "sightings"):
                page.click("#clear-clicks")
            for sel, v in how.get("fill", {}).items():
                page.fill(sel, v)
            if "point" in how:
                _click_map(page, *how["point"])
                assert abs(float(page.input_value("#hyp-lon")) - how["point"][0]) < 0.01
            if kind == "sightings":
                page.select_option("#hyp-click", "prior")
            for v in how.get("vertices", []):
                _click_map(page, *v)
            if "finds" in how:
                page.select_option("#hyp-click", "find")
                for v in how["finds"]:
                    _click_map(page, *v)
                page.screenshot(path=str(shots / "6-incident.png"))
            page.evaluate("delete document.body.dataset.created")
            page.click("#create-case")
            page.wait_for_selector("body[data-created]", state="attached", timeout=30_000)
            info = page.inner_text("#case-info")
            assert "An incident set on the page" in info and page.inner_text("#msg") == f"case {kind} created", \
                page.inner_text("#msg")
        kinds = {c["name"]: [h["kind"] for h in c.get("hypotheses", [])] for c in _cases(server)}
        assert kinds == {k: [k] for k in CLICKED}, kinds

        # the last case (sightings) opened: its currents from a file, then back to the embedded ocean
        page.select_option("#forcing-which", "currents")
        page.set_input_files("#forcing-file", str(nc))
        page.click("#upload-forcing")
        page.wait_for_selector("body[data-forcing='set']", state="attached")
        assert page.inner_text("#forcing-currents") == "currents: case file forcing/currents.nc"
        page.select_option("#fetch-service", "currents:hycom")
        assert page.inner_text("#fetch-command") == "python -m tisearch fetch hycom scenario.toml --out currents.nc"
        page.click("#run-fetch")  # no network here: the job fails with the fetch's own one-line message
        page.wait_for_selector("body[data-fetch='failed']", state="attached", timeout=120_000)
        assert "OPeNDAP" in page.inner_text("#fetch-status") or "reachable" in page.inner_text("#fetch-status")
        page.click("#run-drift")
        page.wait_for_selector("body[data-drift='done']", timeout=300_000)
        page.wait_for_selector("img.leaflet-image-layer")
        page.locator("#forcing-currents").scroll_into_view_if_needed()
        page.screenshot(path=str(shots / "7-forcing.png"))
        page.click("#synthetic-forcing")
        expect(page.locator("#forcing-currents")).to_have_text("currents: synthetic")
        browser.close()
    _keep(shots)


def _cases(server: str) -> list[dict]:
    with urllib.request.urlopen(server + "api/cases") as r:
        ids = [c["id"] for c in json.load(r)["cases"]]
    out = []
    for cid in ids:
        with urllib.request.urlopen(server + f"api/cases/{cid}") as r:
            out.append(json.load(r))
    return out
