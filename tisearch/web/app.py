"""The HTTP API and the page: a Flask application over a `CaseStore` and a `JobRunner`.

Every answer is JSON or a file of the case store or of the package's ``static/`` folder. A bad
request gets a 4xx with ``{"error": "..."}`` (never an HTML traceback page); an error inside the
server a 500 with a one-line message.
"""

from __future__ import annotations

import functools
import gzip
import hmac
import json
import os
import re
import secrets
import tempfile
from pathlib import Path

from flask import Flask, Response, jsonify, request, send_file, send_from_directory
from werkzeug.exceptions import HTTPException

from tisearch.errors import TisearchError
from tisearch.web import basemap
from tisearch.web.fleet import FleetError, fleet_block, fleet_json, with_fleet
from tisearch.web.incident import FETCH_SERVICES, FORCINGS, IncidentError, fetch_command, hypothesis_toml, with_forcing
from tisearch.web.jobs import JobRunner
from tisearch.web.store import NAME_RE, CaseStore, StoreError, write_atomic

STATIC = Path(__file__).parent / "static"
MAX_UPLOAD_BYTES = 5 * 1024 * 1024  # a day's tracks of a fleet are well under this
MAX_FORCING_BYTES = 500 * 1024 * 1024  # a month of hourly currents over a search area at 1/12 degree
NETCDF_MAGIC = (b"CDF\x01", b"CDF\x02", b"CDF\x05", b"\x89HDF\r\n\x1a\n")
TRACK_SUFFIXES = (".gpx", ".geojson", ".json", ".csv")
DATUM_BASE = "yacht-perth"  # a datum case extends this shipped case: its ocean, wind, days and fleet
DAY_RE = re.compile(r"^\d{4}-\d{2}-\d{2}$")
TOKEN_COOKIE = "tisearch_token"
MAX_COMPARE_REALIZATIONS = 200  # a compare job is a quick look; the study is `python -m tisearch run`
GZIP_TYPES = ("application/json", "application/geo+json", "text/html", "text/css", "text/javascript",
              "application/javascript", "text/plain", "text/markdown", "text/csv", "application/gpx+xml",
              "application/vnd.google-earth.kml+xml", "image/svg+xml")
GZIP_MIN_BYTES = 1024  # smaller answers gain less than the header costs
GZIP_LEVEL = 6
GZIP_CACHED = 32  # compressed answers kept (by content)


class BadRequest(Exception):
    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


def _json_body() -> dict:
    data = request.get_json(silent=True)
    if not isinstance(data, dict):
        raise BadRequest("the request body: expected a JSON object")
    return data


def _number(data: dict, key: str, lo: float, hi: float, default=None) -> float:
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= float(v) <= hi:
        raise BadRequest(f"{key}: expected a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _toml_str(s: str) -> str:
    return json.dumps(s)  # a JSON string of printable text is a valid TOML basic string


def scenario_text(data: dict) -> tuple[str, str]:
    """The TOML of a new case from the form: (source, text). ``scenario``: a shipped one to start from;
    ``datum``: ``{lon, lat, error_nm}`` clicked on the map, a single datum hypothesis on `DATUM_BASE`."""
    from tisearch.config import scenario as scn

    kind = data.get("source", "scenario")
    if kind == "scenario":
        name = data.get("scenario")
        if name not in scn.SHIPPED:
            raise BadRequest(f"scenario: expected one of {', '.join(scn.SHIPPED)}, got {name!r}")
        return name, f"extends = {_toml_str(name)}\n"
    if kind == "datum":
        d = data.get("datum")
        if not isinstance(d, dict):
            raise BadRequest("datum: expected an object {lon, lat, error_nm}")
        lon, lat = _number(d, "lon", -180, 180), _number(d, "lat", -90, 90)
        err = _number(d, "error_nm", 0.1, 200, default=5.0)
        text = (f"extends = {_toml_str(DATUM_BASE)}\n"
                'description = "A datum point set on the map"\n\n'
                "[[hypotheses]]\n"
                'kind = "datum"\n'
                'label = "datum set on the map"\n'
                "weight = 1.0\n"
                f"lon_deg = {lon:.5f}\nlat_deg = {lat:.5f}\nerror_nm = {err:g}\n"
                'object = "life-raft-4-14"\n')
        return f"datum {lon:.4f}, {lat:.4f} on {DATUM_BASE}", text
    if kind == "hypothesis":
        try:
            label, table = hypothesis_toml(data.get("hypothesis"))
        except IncidentError as e:
            raise BadRequest(str(e)) from None
        text = (f"extends = {_toml_str(DATUM_BASE)}\n"
                f"description = {_toml_str('An incident set on the page: ' + label)}\n\n" + table)
        return f"{label} on {DATUM_BASE}", text
    raise BadRequest(f"source: expected scenario, datum or hypothesis, got {kind!r}")


def _check_track(path: Path, suffix: str) -> list[dict]:
    """Parse an upload as the format its name claims; BadRequest naming what is wrong."""
    from tisearch.search.trackfile import read_tracks

    head = path.read_bytes()[:512].lstrip()
    if suffix == ".gpx" and not head.startswith(b"<"):
        raise BadRequest("track: a .gpx file must be a GPX (XML) document")
    if suffix in (".geojson", ".json") and not head.startswith(b"{"):
        raise BadRequest("track: a .geojson file must be a GeoJSON object")
    try:
        return read_tracks(path)
    except TisearchError as e:
        raise BadRequest("track: " + str(e).replace(str(path), path.name.split(".", 2)[-1])) from None


def create_app(store_root=None, token: str | None = None, slots: int = 2, runner: JobRunner | None = None) -> Flask:
    """The application: cases in ``store_root`` (default `tisearch.web.store.default_root`).

    Parameters
    ----------
    store_root : path, optional
    token : str, optional
        When given, every request but the static files must carry it (``Authorization: Bearer``,
        the ``X-Tisearch-Token`` header, the ``token`` query parameter or the cookie the page gets).
    slots : int
        Jobs running at once.
    """
    app = Flask(__name__, static_folder=None)
    app.config["MAX_CONTENT_LENGTH"] = MAX_FORCING_BYTES  # tracks: MAX_UPLOAD_BYTES, checked by their route
    app.url_map.merge_slashes = False  # its redirect would answer HTML; a doubled slash is a 404 here
    store = CaseStore(store_root)
    jobs = runner or JobRunner(store, slots)
    app.extensions["tisearch"] = {"store": store, "jobs": jobs, "token": token}
    _register_errors(app)
    _register_token_guard(app, token)
    _register_gzip(app)
    _register_page(app)
    _register_cases(app, store, jobs)
    _register_tracks(app, store)
    _register_forcing(app, store, jobs)
    _register_jobs(app, store, jobs)
    return app


def warm_caches() -> None:
    """Decode the coastline and read the shipped scenarios now, so that the first page opened does not wait
    for them (benchmarks/speed/bench_web.py times the opening of a case)."""
    from tisearch.config import scenario as scn
    from tisearch.search.strategies import registry

    for land in (basemap.land_low_geojson_bytes(), basemap.land_geojson_bytes()):
        _gzipped(land)
    scn.list_scenarios()
    registry.names()


@functools.lru_cache(maxsize=GZIP_CACHED)
def _gzipped(data: bytes) -> bytes:
    """``data`` gzip-compressed (kept for the answers asked again: the scripts, the coastline, a case's files)."""
    return gzip.compress(data, GZIP_LEVEL, mtime=0)


def _register_gzip(app: Flask) -> None:
    """Answers of the text kinds (`GZIP_TYPES`) over `GZIP_MIN_BYTES` go gzip-compressed to a client that
    takes it: the coastline and the scripts are most of what the page loads (benchmarks/speed/bench_web.py)."""

    @app.after_request
    def _gzip(resp):
        if (resp.status_code != 200 or request.method != "GET" or resp.mimetype not in GZIP_TYPES
                or "Content-Encoding" in resp.headers or "gzip" not in request.headers.get("Accept-Encoding", "")):
            return resp
        resp.direct_passthrough = False  # a static file: read into the answer
        data = resp.get_data()
        if len(data) < GZIP_MIN_BYTES:
            return resp
        resp.set_data(_gzipped(data))
        resp.headers["Content-Encoding"] = "gzip"
        resp.headers.add("Vary", "Accept-Encoding")
        return resp


def _register_errors(app: Flask) -> None:
    """Every error answers JSON ``{"error": "..."}``: HTTP errors with their code, store and request
    errors with theirs, a `TisearchError` with 400, anything else with a one-line 500."""

    @app.errorhandler(HTTPException)
    def _http(e):
        return jsonify(error=f"{e.code} {e.name}: {e.description}"), e.code

    @app.errorhandler(StoreError)
    def _store(e):
        return jsonify(error=str(e)), e.status

    @app.errorhandler(BadRequest)
    def _bad(e):
        return jsonify(error=str(e)), e.status

    @app.errorhandler(TisearchError)
    def _tis(e):
        return jsonify(error=str(e)), 400

    @app.errorhandler(Exception)
    def _any(e):
        app.logger.exception("unhandled error")
        return jsonify(error=f"internal error: {type(e).__name__}"), 500


def _register_token_guard(app: Flask, token: str | None) -> None:
    """Before each request: a 401 unless it carries ``token`` (no check when ``token`` is None, or for
    ``/static/``). After each: the security headers, and the token cookie for a page opened with it."""

    @app.before_request
    def _auth():
        if token is None or request.path.startswith("/static/"):
            return None
        given = (request.headers.get("X-Tisearch-Token") or request.args.get("token")
                 or request.cookies.get(TOKEN_COOKIE) or "")
        auth = request.headers.get("Authorization", "")
        if auth.startswith("Bearer "):
            given = auth[7:]
        if not hmac.compare_digest(given.encode(), token.encode()):
            return jsonify(error="401 Unauthorized: this server needs its token (printed at its start, or "
                                 "TISEARCH_TOKEN): open the page as /?token=TOKEN"), 401
        return None

    @app.after_request
    def _headers(resp):
        resp.headers["X-Content-Type-Options"] = "nosniff"
        resp.headers["Content-Security-Policy"] = ("default-src 'self'; img-src 'self' data: "
                                                   "https://tile.openstreetmap.org; style-src 'self' 'unsafe-inline'")
        if token is not None and request.args.get("token") and request.path == "/" and resp.status_code == 200:
            resp.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="Strict")
        return resp


def _register_page(app: Flask) -> None:
    """The page and what it reads that belongs to no case: static files, the land basemap, the shipped
    scenarios."""

    @app.get("/")
    def index():
        return send_from_directory(STATIC, "index.html")

    @app.get("/static/<path:name>")
    def static_file(name):
        return send_from_directory(STATIC, name)  # safe_join: 404 for a path leaving static/

    @app.get("/api/basemap/land.geojson")
    def land():
        return Response(basemap.land_geojson_bytes(), mimetype="application/geo+json",
                        headers={"Cache-Control": "max-age=86400"})

    @app.get("/api/basemap/land-low.geojson")
    def land_low():
        return Response(basemap.land_low_geojson_bytes(), mimetype="application/geo+json",
                        headers={"Cache-Control": "max-age=86400"})

    @app.get("/api/scenarios")
    def scenarios():
        from tisearch.config import scenario as scn

        return jsonify(scenarios=[{"name": n, "description": d} for n, d in scn.list_scenarios()],
                       datum_base=DATUM_BASE)

    @app.get("/api/strategies")
    def strategies():
        from tisearch.search.strategies import registry

        return jsonify(strategies=[{"name": n, "label": registry.info(n).label} for n in registry.names()])


def _job_json(store: CaseStore, jobs: JobRunner, j: dict) -> dict:
    """A job's record with its progress and, once done, its files."""
    out = dict(j)
    out["progress"] = jobs.progress(j["case_id"], j["id"])
    if j["state"] == "done":
        out["progress"]["fraction"] = 1.0
    out["files"] = store.job_files(j["case_id"], j["id"]) if j["state"] == "done" else []
    return out


def _case_json(store: CaseStore, jobs: JobRunner, cid: str) -> dict:
    """A case's record with what its scenario resolves to (days, splash polygon in degrees,
    hypotheses), its uploaded tracks and its jobs."""
    from tisearch.config import scenario as scn

    c = store.get_case(cid)
    sc = scn.load_scenario(store.scenario_path(cid))
    hyp = [{"kind": h.kind, "label": h.label, "lon": h.lon_deg, "lat": h.lat_deg} for h in sc.hypotheses]
    c.update(scenario=sc.name, description=sc.description, days=[str(d)[:10] for d in sc.search.days],
             splash=[list(p) for p in sc.splash.polygon] if sc.splash.polygon else [], hypotheses=hyp,
             tracks=store.list_tracks(cid), jobs=[_job_json(store, jobs, j) for j in store.list_jobs(cid)],
             fleet=fleet_json(sc), forcing=_forcing_json(store, cid, sc))
    return c


def _check_scenario(store: CaseStore, text: str, what: str) -> None:
    """Load ``text`` as a scenario from a file beside the store (nothing of the case changes): a BadRequest
    naming ``what`` and the first thing wrong with it, the temporary path hidden."""
    from tisearch.config import scenario as scn

    with tempfile.TemporaryDirectory(dir=store.root) as tmp:
        p = write_atomic(Path(tmp) / "scenario.toml", text)
        try:
            scn.load_scenario(p)
        except TisearchError as e:
            raise BadRequest(f"{what}: " + str(e).replace(str(p), "the case's scenario")) from None


def _register_cases(app: Flask, store: CaseStore, jobs: JobRunner) -> None:
    """Cases: list, create (its scenario checked before the case exists), read, set its fleet, its
    scenario TOML."""

    @app.get("/api/cases")
    def list_cases():
        return jsonify(cases=store.list_cases())

    @app.post("/api/cases")
    def create_case():
        data = _json_body()
        name = data.get("name") or ""
        if not isinstance(name, str) or not 0 < len(name.strip()) <= 100:
            raise BadRequest("name: expected a case name of 1 to 100 characters")
        source, text = scenario_text(data)
        _check_scenario(store, text, "scenario")  # before the case exists
        c = store.create_case(name.strip(), source, text)
        return jsonify(_case_json(store, jobs, c["id"])), 201

    @app.get("/api/cases/<cid>")
    def get_case(cid):
        return jsonify(_case_json(store, jobs, cid))

    @app.put("/api/cases/<cid>/fleet")
    def set_fleet(cid):
        """The case's ``[[aircraft]]`` groups and aircraft a day: ``{"aircraft": [groups], "per_day": [n]}``,
        checked as the scenario it makes before it replaces the case's scenario.toml."""
        data = _json_body()
        path = store.scenario_path(cid)
        try:
            text = with_fleet(path.read_text(), fleet_block(data.get("aircraft"), data.get("per_day")))
        except FleetError as e:
            raise BadRequest(str(e)) from None
        _check_scenario(store, text, "fleet")
        write_atomic(path, text)
        return jsonify(_case_json(store, jobs, cid))

    @app.get("/api/cases/<cid>/scenario.toml")
    def case_scenario(cid):
        return send_file(store.scenario_path(cid), mimetype="text/plain")


def _track_json(t: dict) -> dict:
    """A track as the page draws it: ``[lon, lat]`` degrees rounded to 5 decimals, start and end in UTC."""
    return {"name": t["name"], "coordinates": [[round(float(a), 5), round(float(b), 5)]
                                               for a, b in zip(t["lon"], t["lat"], strict=True)],
            "start": str(t["time"][0])[:19] + "Z", "end": str(t["time"][-1])[:19] + "Z"}


def _register_tracks(app: Flask, store: CaseStore) -> None:
    """A case's searched tracks: upload (checked as its format before it is kept), read."""

    @app.post("/api/cases/<cid>/tracks")
    def upload_track(cid):
        tracks_dir = store.tracks_dir(cid)
        if (request.content_length or 0) > MAX_UPLOAD_BYTES:
            raise BadRequest(f"file: a track upload is at most {MAX_UPLOAD_BYTES // 2**20} MB", 413)
        f = request.files.get("file")
        if f is None or not f.filename:
            raise BadRequest("file: expected a multipart upload named 'file'")
        suffix = Path(f.filename).suffix.lower()
        if suffix not in TRACK_SUFFIXES:
            raise BadRequest(f"file: expected a {', '.join(TRACK_SUFFIXES)} track file, got {suffix or 'no suffix'}")
        stem = re.sub(r"[^A-Za-z0-9_-]+", "-", Path(f.filename).stem)[:40].strip("-") or "track"
        name = f"{len(store.list_tracks(cid)) + 1:02d}-{stem}{suffix}"
        assert NAME_RE.match(name)
        fd, tmp = tempfile.mkstemp(prefix=".upload-", suffix=suffix, dir=tracks_dir)
        os.close(fd)
        try:
            f.save(tmp)
            tracks = _check_track(Path(tmp), suffix)
            os.replace(tmp, tracks_dir / name)
        finally:
            Path(tmp).unlink(missing_ok=True)
        return jsonify(name=name, tracks=[_track_json(t) for t in tracks]), 201

    @app.get("/api/cases/<cid>/tracks/<name>")
    def get_track(cid, name):
        from tisearch.search.trackfile import read_tracks

        return jsonify(name=name, tracks=[_track_json(t) for t in read_tracks(store.track_path(cid, name))])


def _forcing_json(store: CaseStore, cid: str, sc=None) -> dict:
    """The case's currents and wind as the page shows them: the source (``synthetic``, a file of the case
    by its name, another path, or none) and the ``fetch`` commands for each service."""
    from tisearch.config import scenario as scn

    sc = sc or scn.load_scenario(store.scenario_path(cid))
    base = store.case_dir(cid).resolve()
    out = {}
    for which in FORCINGS:
        src = getattr(sc, which).source
        if isinstance(src, str) and src != "synthetic" and Path(src).resolve().is_relative_to(base):
            src = "case file " + Path(src).resolve().relative_to(base).as_posix()
        out[which] = {"source": src if isinstance(src, (str, type(None))) else list(src),
                      "fetch": {sv: fetch_command(which, sv) for sv in FETCH_SERVICES[which]}}
    return out


def _check_netcdf(path: Path, which: str) -> None:
    """Open an upload as the currents or wind reader opens a source; BadRequest naming what is wrong."""
    if not path.read_bytes()[:8].startswith(NETCDF_MAGIC):
        raise BadRequest(f"file: a {which} file must be a NetCDF (classic or NetCDF-4) file")
    if which == "currents":
        from tisearch.ocean.currents import open_currents as reader
    else:
        from tisearch.ocean.wind import open_wind as reader
    try:
        reader(str(path))
    except TisearchError as e:
        raise BadRequest(f"file: {which}: " + str(e).replace(str(path), f"{which}.nc")) from None
    except (OSError, ValueError, KeyError) as e:
        raise BadRequest(f"file: {which}: not readable as {which} ({type(e).__name__})") from None


def _register_forcing(app: Flask, store: CaseStore, jobs: JobRunner) -> None:
    """A case's currents and wind: a NetCDF upload, the embedded ocean, a finished fetch job's file, or a
    fetch job (``tisearch.ocean.fetch``, as ``python -m tisearch fetch SERVICE scenario.toml``)."""

    def set_source(cid: str, which: str, source) -> None:
        path = store.scenario_path(cid)
        try:
            text = with_forcing(path.read_text(), which, source)
        except IncidentError as e:
            raise BadRequest(str(e)) from None
        _check_scenario(store, text, which)
        write_atomic(path, text)

    @app.get("/api/cases/<cid>/forcing")
    def get_forcing(cid):
        return jsonify(_forcing_json(store, cid))

    @app.post("/api/cases/<cid>/forcing/<which>")
    def set_forcing(cid, which):
        """Multipart ``file`` (a NetCDF), or JSON ``{"source": "synthetic"}``, ``{"source": "default"}`` (the
        case's scenario's own again) or ``{"job": JOB}`` (a finished fetch job's file)."""
        if which not in FORCINGS:
            raise BadRequest(f"which: expected one of {', '.join(FORCINGS)}, got {which!r}", 404)
        d = store.case_dir(cid)
        store.get_case(cid)
        if request.files:
            f = request.files.get("file")
            if f is None or not f.filename or Path(f.filename).suffix.lower() not in (".nc", ".nc4"):
                raise BadRequest("file: expected a multipart upload named 'file' of a .nc file")
            (d / "forcing").mkdir(exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".upload-", suffix=".nc", dir=d / "forcing")
            os.close(fd)
            try:
                f.save(tmp)
                _check_netcdf(Path(tmp), which)
                final = d / "forcing" / f"{which}.nc"
                os.replace(tmp, final)
            finally:
                Path(tmp).unlink(missing_ok=True)
            set_source(cid, which, str(final))
        else:
            data = _json_body()
            if "job" in data:
                j = store.get_job(str(data["job"]))
                f = store.job_dir(cid, j["id"]) / f"{which}.nc"
                if j["case_id"] != cid or j["kind"] != "fetch" or j["state"] != "done" or not f.is_file():
                    raise BadRequest(f"job: expected a finished fetch job of this case's {which}, got {j['id']}")
                set_source(cid, which, str(f))
            elif data.get("source") in ("synthetic", "default"):
                set_source(cid, which, "synthetic" if data["source"] == "synthetic" else None)
            else:
                raise BadRequest('the request body: expected a NetCDF upload, {"source": "synthetic"}, '
                                 '{"source": "default"} or {"job": JOB}')
        return jsonify(_forcing_json(store, cid))

    @app.post("/api/cases/<cid>/fetch")
    def start_fetch(cid):
        data = _json_body()
        which, service = data.get("which"), data.get("service")
        if which not in FORCINGS or service not in FETCH_SERVICES[which]:
            raise BadRequest("which, service: expected currents with one of "
                             f"{', '.join(FETCH_SERVICES['currents'])}, or wind with one of "
                             f"{', '.join(FETCH_SERVICES['wind'])}")
        store.get_case(cid)
        return jsonify(_job_json(store, jobs, jobs.submit(cid, "fetch", {"which": which, "service": service}))), 202


def compare_strategies(store: CaseStore, cid: str, given) -> tuple[list[str], list[str]]:
    """The strategies of a compare job from the page's list: registry names (``pattern-ps``,
    ``mdsmc``, ...) and ``plan:JOB`` for a finished plan job of the case, judged as ``tracks:`` its
    plan.geojson. Returns the names ``run`` takes and the labels the page shows."""
    from tisearch.search.strategies import registry

    if not isinstance(given, list) or not 0 < len(given) <= 12 or not all(isinstance(g, str) for g in given):
        raise BadRequest("strategies: expected a list of 1 to 12 strategy names")
    names, labels = [], []
    for g in given:
        if g.startswith("plan:"):
            j = store.get_job(g[5:])
            geo = store.job_dir(cid, j["id"]) / "plan" / "plan.geojson"
            if j["case_id"] != cid or j["kind"] != "plan" or j["state"] != "done" or not geo.is_file():
                raise BadRequest(f"strategies: {g}: expected a finished plan job of this case")
            names.append(f"tracks:{geo}")
            labels.append(f"plan {j['params'].get('day', '')} ({j['id']})")
            continue
        try:
            known = not g.startswith("tracks:") and registry.resolve(g).name in registry.REGISTRY
        except TisearchError as e:
            raise BadRequest(f"strategies: {e}") from None
        if not known:  # a tracks: file is named by its plan job: no server path from a request
            raise BadRequest(f"strategies: expected plan:JOB or one of {', '.join(registry.names())}, got {g!r}")
        names.append(g)
        labels.append(g)
    return names, labels


def _register_jobs(app: Flask, store: CaseStore, jobs: JobRunner) -> None:
    """A case's jobs: start a drift or a plan (202 with the queued job), read, cancel, its files."""

    def job_json(j: dict) -> dict:
        return _job_json(store, jobs, j)

    @app.post("/api/cases/<cid>/drift")
    def start_drift(cid):
        store.get_case(cid)
        return jsonify(job_json(jobs.submit(cid, "drift", {}))), 202

    @app.post("/api/cases/<cid>/plan")
    def start_plan(cid):
        from tisearch.config import scenario as scn

        data = request.get_json(silent=True) or {}
        if not isinstance(data, dict):
            raise BadRequest("the request body: expected a JSON object")
        sc = scn.load_scenario(store.scenario_path(cid))
        days = [str(d)[:10] for d in sc.search.days]
        day = data.get("day") or days[0]
        if not isinstance(day, str) or not DAY_RE.match(day) or day not in days:
            raise BadRequest(f"day: expected one of the case's search days {', '.join(days)}, got {day!r}")
        searched = data.get("searched", [])
        if not isinstance(searched, list):
            raise BadRequest("searched: expected a list of uploaded track names")
        paths = [str(store.track_path(cid, n)) for n in searched]
        mw = int(_number(data, "max_waypoints", 2, 1000, default=100))
        job = jobs.submit(cid, "plan", {"day": day, "searched": paths, "searched_names": searched,
                                        "max_waypoints": mw})
        return jsonify(job_json(job)), 202

    @app.post("/api/cases/<cid>/compare")
    def start_compare(cid):
        store.get_case(cid)
        data = _json_body()
        names, labels = compare_strategies(store, cid, data.get("strategies"))
        n = int(_number(data, "realizations", 1, MAX_COMPARE_REALIZATIONS, default=4))
        job = jobs.submit(cid, "compare", {"strategies": names, "labels": labels, "realizations": n})
        return jsonify(job_json(job)), 202

    @app.post("/api/cases/<cid>/video")
    def start_video(cid):
        data = _json_body()
        run = _job_of(cid, str(data.get("run", "")))
        results = store.job_dir(cid, run["id"]) / "run" / "results.nc"
        if run["kind"] != "compare" or run["state"] != "done" or not results.is_file():
            raise BadRequest(f"run: expected a finished compare job of this case, got {run['id']}")
        return jsonify(job_json(jobs.submit(cid, "video", {"results": str(results), "run": run["id"]}))), 202

    def _job_of(cid, jid) -> dict:
        j = store.get_job(jid)
        if j["case_id"] != store.get_case(cid)["id"]:
            raise StoreError(f"job {jid}: no such job in case {cid}", 404)
        return j

    @app.get("/api/cases/<cid>/jobs/<jid>")
    def get_job(cid, jid):
        return jsonify(job_json(_job_of(cid, jid)))

    @app.post("/api/cases/<cid>/jobs/<jid>/cancel")
    def cancel_job(cid, jid):
        _job_of(cid, jid)
        if not jobs.cancel(jid):
            raise BadRequest(f"job {jid}: already ended", 409)
        return jsonify(job_json(store.get_job(jid)))

    @app.get("/api/cases/<cid>/files/<path:rel>")
    def case_file(cid, rel):
        p = store.case_file(cid, rel)
        return send_file(p, as_attachment=request.args.get("download") == "1", download_name=p.name)


def new_token() -> str:
    return secrets.token_urlsafe(24)
