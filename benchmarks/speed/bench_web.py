"""How fast `tisearch serve` shows an open case, and how long a re-plan after an upload takes.

On the demo scenario, with a server on loopback (the application of `tisearch.web.app.create_app` in a
thread, its jobs in their own processes as `tisearch serve` runs them):

- open: the requests the page makes to show a case with a finished drift and plan, one after another
  (index, scripts, styles, Leaflet, the coastline, the case, the strategies, frames.json, the first frame,
  plan.geojson, summary.json), the median over ``--repeat`` openings; the browser issues them partly in
  parallel, so this is the longer bound. The target is under 2 s.
- page: headless Chromium (Playwright) from ``goto`` to the drift's image and the plan's routes drawn, the
  median over ``--repeat`` fresh pages (absent where Chromium or Playwright is).
- re-plan: upload the first day's plan.gpx as flown, plan the second day on what it left: wall time from the
  request to the job done, beside a plan of the same day without the upload, and from the request to the
  job's first own step (``replan_start_s``: its process up, Taichi and the modules loaded). First without the
  window's start state kept (``replan_fresh_s``: `tisearch.web.jobs.JobRunner` ``reuse`` off, so the job
  drifts the density to the window itself, in a spare process), then with it: the second day planned
  without the upload (which builds its state), then on the upload in the case's kept process
  (``replan_after_upload_s``), and again after the kept processes end, from the state file
  (``replan_from_file_s``). The server keeps a spare worker started ahead (``spare``); ``--no-spare`` times
  the jobs without it.

    python benchmarks/speed/bench_web.py [--scenario mh370-area-a] [--repeat 5] [--no-record] [--no-spare]
                                         [--think-s 5]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import _benchmarks  # noqa: F401
from records import this_command, write_record

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
STATIC = ("/", "/static/app.css", "/static/app.js", "/static/vendor/leaflet/leaflet.css",
          "/static/vendor/leaflet/leaflet.js", "/api/basemap/land.geojson", "/api/scenarios", "/api/cases",
          "/api/strategies")


def _serve(root: Path, spare: bool = True):
    from werkzeug.serving import make_server

    from tisearch.web.app import create_app, warm_caches
    from tisearch.web.jobs import JobRunner
    from tisearch.web.store import CaseStore

    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request
    app = create_app(root, runner=JobRunner(CaseStore(root), 2, spare=spare))
    warm_caches()  # as `tisearch serve` does before it listens
    srv = make_server("127.0.0.1", 0, app, threaded=True)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return app, srv, f"http://127.0.0.1:{srv.server_port}"


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=60) as r:
        return r.read()


def _post(url: str, body: dict | None = None, data: bytes | None = None, ctype="application/json") -> dict:
    req = urllib.request.Request(url, data=data if data is not None else json.dumps(body or {}).encode(),
                                 headers={"Content-Type": ctype}, method="POST")
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


#: a job's progress past its process's start (the backend up, the job's own first step)
STARTED = ("waiting for a worker", "starting", "starting the compute backend")


def _wait(base: str, cid: str, jid: str, t0: float, timeout=600) -> tuple[dict, float | None]:
    """The ended job, and the seconds from ``t0`` to its first own step (None if never seen)."""
    t_start = None
    while time.perf_counter() - t0 < timeout:
        j = json.loads(_get(f"{base}/api/cases/{cid}/jobs/{jid}"))
        if t_start is None and j["progress"].get("message") not in STARTED:
            t_start = time.perf_counter() - t0
        if j["state"] not in ("queued", "running"):
            return j, t_start
        time.sleep(0.05)
    raise RuntimeError(f"job {jid} still running after {timeout} s")


def _run_job(base, cid, kind, body=None, starts=None) -> tuple[dict, float]:
    t0 = time.perf_counter()
    j = _post(f"{base}/api/cases/{cid}/{kind}", body)
    j, t_start = _wait(base, cid, j["id"], t0)
    if j["state"] != "done":
        raise RuntimeError(f"{kind}: {j['state']}: {j['error']}")
    if starts is not None:
        starts.append(t_start)
    return j, time.perf_counter() - t0


def open_case(base, cid, drift_id, plan_id) -> float:
    """Seconds for the page's requests of an open case, one after another."""
    t0 = time.perf_counter()
    for p in STATIC:
        _get(base + p)
    _get(f"{base}/api/cases/{cid}")
    frames = json.loads(_get(f"{base}/api/cases/{cid}/files/jobs/{drift_id}/frames.json"))
    _get(f"{base}/api/cases/{cid}/files/jobs/{drift_id}/{frames['frames'][0]['image']}")
    _get(f"{base}/api/cases/{cid}/files/jobs/{plan_id}/plan/plan.geojson")
    _get(f"{base}/api/cases/{cid}/files/jobs/{plan_id}/summary.json")
    return time.perf_counter() - t0


def page_load(base, cid, repeat) -> tuple[list[float], list[float]] | None:
    """Seconds from goto to the case's drift image and plan routes drawn in headless Chromium, and from goto
    to the page ready (the case list and the coastline), per fresh page."""
    if not Path(CHROMIUM).exists():
        return None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    out, t_ready = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for _ in range(repeat):
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            t0 = time.perf_counter()
            page.goto(base + "/")
            page.wait_for_selector(f"#case-select option[value='{cid}']", state="attached")
            page.wait_for_selector("#map svg path", state="attached")  # the coastline drawn
            t_ready.append(time.perf_counter() - t0)
            page.select_option("#case-select", cid)
            page.wait_for_selector("img.leaflet-image-layer", state="attached")
            page.wait_for_selector("#aircraft-table tbody tr", state="attached")
            page.wait_for_function("document.querySelector('img.leaflet-image-layer').complete")
            out.append(time.perf_counter() - t0)
            page.close()
        browser.close()
    return out, t_ready


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="demo", help="the shipped scenario of the case (its first two days)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-record", action="store_true")
    ap.add_argument("--no-spare", action="store_true", help="no worker started ahead of the jobs (JobRunner spare)")
    ap.add_argument("--think-s", type=float, default=5.0, help="seconds between the last plan and the re-plan")
    args = ap.parse_args(argv)
    os.environ.setdefault("TISEARCH_BACKEND", "cpu")
    from tisearch.config.scenario import load_scenario

    day1, day2 = (str(d)[:10] for d in load_scenario(args.scenario).search.days[:2])
    with tempfile.TemporaryDirectory() as tmp:
        app, srv, base = _serve(Path(tmp) / "cases", spare=not args.no_spare)
        runner = app.extensions["tisearch"]["jobs"]
        try:
            cid = _post(f"{base}/api/cases", {"name": "bench", "source": "scenario", "scenario": args.scenario})["id"]
            drift, t_drift = _run_job(base, cid, "drift")
            plan1, t_plan1 = _run_job(base, cid, "plan", {"day": day1})
            opens = [open_case(base, cid, drift["id"], plan1["id"]) for _ in range(args.repeat)]
            pages, ready = page_load(base, cid, args.repeat) or (None, None)
            gpx = _get(f"{base}/api/cases/{cid}/files/jobs/{plan1['id']}/plan/plan.gpx")
            boundary = "tisearchbench"
            body = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"day1.gpx\"\r\n"
                    f"Content-Type: application/gpx+xml\r\n\r\n").encode() + gpx + f"\r\n--{boundary}--\r\n".encode()
            t0 = time.perf_counter()
            up = _post(f"{base}/api/cases/{cid}/tracks", data=body, ctype=f"multipart/form-data; boundary={boundary}")
            t_upload = time.perf_counter() - t0
            replan = {"day": day2, "searched": [up["name"]]}
            runner.reuse = False  # before: each plan drifts the density to its window
            time.sleep(args.think_s)
            fresh_starts = []
            _, t_fresh = _run_job(base, cid, "plan", replan, fresh_starts)
            runner.reuse = True
            _, t_free = _run_job(base, cid, "plan", {"day": day2})
            time.sleep(args.think_s)  # the coordinator looks at the plan: the spare worker has started meanwhile
            starts = []
            _, t_replan = _run_job(base, cid, "plan", replan, starts)
            runner.release_kept()  # as after a restart: the state from the case's folder, in the spare process
            time.sleep(args.think_s)
            file_starts = []
            _, t_file = _run_job(base, cid, "plan", replan, file_starts)
        finally:
            app.extensions["tisearch"]["jobs"].shutdown()
            srv.shutdown()
    figures = {"open_case_s": statistics.median(opens), "open_case_max_s": max(opens),
               "open_under_2s": max(opens) < 2.0,
               "page_load_s": statistics.median(pages) if pages else None,
               "page_load_max_s": max(pages) if pages else None,
               "page_ready_s": statistics.median(ready) if ready else None,
               "upload_s": t_upload, "replan_after_upload_s": t_replan, "replan_start_s": starts[0],
               "replan_under_10s": t_replan < 10.0, "replan_fresh_s": t_fresh, "replan_fresh_start_s": fresh_starts[0],
               "replan_from_file_s": t_file, "replan_from_file_start_s": file_starts[0],
               "plan_same_day_s": t_free, "scenario": args.scenario,
               "first_plan_s": t_plan1, "drift_job_s": t_drift, "spare_worker": not args.no_spare,
               "think_s": args.think_s}
    for k, v in figures.items():
        print(f"{k:24s} {v:.3f}" if isinstance(v, float) else f"{k:24s} {v}")
    if not args.no_record:
        units = {k: "s" for k in figures if k.endswith("_s")}
        path = write_record("bench_web", "speed", this_command(), figures, units,
                            notes=f"{args.scenario} scenario, CPU backend, loopback server; open: the page's "
                                  f"requests of a case with a finished drift and plan, in sequence, median of "
                                  f"{args.repeat}; page: headless Chromium, goto to the drift image and plan drawn, "
                                  f"median of {args.repeat}; plans: request to job done, one each")
        print(f"record: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
