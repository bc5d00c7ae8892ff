"""Track files read back: what aircraft flew (or are to fly), as lon/lat with a time per point.

GPX (tracks or routes), GeoJSON (LineStrings with a ``times`` property, as ``plan.geojson`` is
written by :mod:`tisearch.outputs.plan_export`) or CSV (``aircraft, lon, lat, time_utc``). Used by
``plan --searched`` (negative information) and the ``tracks:FILE`` strategy (judging a plan).
Anything that does not parse is an InputError naming the file and the field.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from tisearch.errors import InputError


def _bad(path, field, expected, got=None):
    raise InputError(str(path), field, expected, got)


def _parse_time(s, path, field):
    try:
        t = np.datetime64(str(s).rstrip("Z").replace("+00:00", ""), "s")
    except (ValueError, TypeError):
        _bad(path, field, "an ISO 8601 UTC time like 2014-03-28T14:00:00Z", s)
    if np.isnat(t):
        _bad(path, field, "an ISO 8601 UTC time", s)
    return t


def read_tracks(path) -> list[dict]:
    """Flown or planned tracks: a list of ``{"name", "lon", "lat", "time"}`` (one per aircraft).

    GPX (tracks or routes with a time on every point), GeoJSON (LineStrings with a ``times``
    property, as ``plan.geojson`` writes them) or CSV (columns ``aircraft, lon, lat, time_utc``;
    ``time`` also accepted). Anything else, or a point without a time: InputError.
    """
    path = Path(path)
    if not path.is_file():
        _bad(path, "file", "an existing track file (GPX, GeoJSON or CSV)")
    suffix = path.suffix.lower()
    if suffix == ".gpx":
        out = _read_gpx(path)
    elif suffix in (".geojson", ".json"):
        out = _read_geojson(path)
    elif suffix == ".csv":
        out = _read_csv(path)
    else:
        _bad(path, "file", "a .gpx, .geojson or .csv track file", suffix or "no extension")
    if not out:
        _bad(path, "tracks", "at least one track of two or more timed points", "none")
    for a in out:
        lon, lat = a["lon"], a["lat"]
        if not (np.all(np.isfinite(lon)) and np.all(np.isfinite(lat)) and np.all(np.abs(lat) <= 90)):
            _bad(path, f"{a['name']}: coordinates", "finite lon, lat with |lat| <= 90")
        if np.any(np.diff(a["time"].astype("datetime64[s]").astype(np.int64)) < 0):
            _bad(path, f"{a['name']}: time", "times that do not go backwards along the track")
    return out


def _read_gpx(path):
    import gpxpy

    try:
        g = gpxpy.parse(path.read_text())
    except Exception as e:  # gpxpy raises its own and XML errors
        _bad(path, "gpx", "a GPX 1.0/1.1 document", type(e).__name__)
    out = []
    # transit legs (plan.gpx: <type>transit</type>) are not searched
    groups = [(t.name or f"track-{i + 1}", [p for s in t.segments for p in s.points]) for i, t in enumerate(g.tracks)
              if t.type != "transit"]
    groups += [(r.name or f"route-{i + 1}", list(r.points)) for i, r in enumerate(g.routes) if r.type != "transit"]
    for name, pts in groups:
        if len(pts) < 2:
            continue
        if any(p.time is None for p in pts):
            _bad(path, f"{name}: time", "a time on every point")
        times = np.array([np.datetime64(p.time.replace(tzinfo=None).isoformat(), "ms") for p in pts])
        out.append({"name": name, "lon": np.array([p.longitude for p in pts], float),
                    "lat": np.array([p.latitude for p in pts], float), "time": times})
    return out


def _read_geojson(path):
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        _bad(path, "geojson", "a GeoJSON document", type(e).__name__)
    feats = doc.get("features", [doc]) if isinstance(doc, dict) else None
    if not isinstance(feats, list):
        _bad(path, "geojson", "a FeatureCollection or a Feature")
    out = []
    for i, f in enumerate(feats):
        geom = (f or {}).get("geometry") or {}
        if geom.get("type") != "LineString":
            continue
        props = f.get("properties") or {}
        if props.get("transit"):  # plan.geojson's transit legs, base to station and back: not searched
            continue
        name = str(props.get("aircraft", f"track-{i + 1}"))
        coords = np.asarray(geom.get("coordinates", []), float)
        times = props.get("times")
        if coords.ndim != 2 or coords.shape[0] < 2 or not isinstance(times, list) or len(times) != len(coords):
            _bad(path, f"{name}: times", "a 'times' property with one time per vertex")
        out.append({"name": name, "lon": coords[:, 0], "lat": coords[:, 1],
                    "time": np.array([_parse_time(t, path, f"{name}: times") for t in times])})
    return out


def _read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        _bad(path, "rows", "a header and at least two rows")
    cols = {c.strip().lower(): c for c in rows[0].keys() if c}
    tcol = cols.get("time_utc") or cols.get("time")
    if "lon" not in cols or "lat" not in cols or tcol is None:
        _bad(path, "columns", "lon, lat and time_utc (or time), optionally aircraft", ", ".join(cols))
    by: dict[str, list] = {}
    for k, r in enumerate(rows, start=2):
        try:
            lo, la = float(r[cols["lon"]]), float(r[cols["lat"]])
        except (TypeError, ValueError):
            _bad(path, f"line {k}: lon/lat", "numbers", f"{r[cols['lon']]!r}, {r[cols['lat']]!r}")
        name = r.get(cols.get("aircraft", ""), "track-1") or "track-1"
        by.setdefault(name, []).append((lo, la, _parse_time(r[tcol], path, f"line {k}: {tcol}")))
    out = []
    for name, pts in by.items():
        if len(pts) >= 2:
            out.append({"name": name, "lon": np.array([p[0] for p in pts]), "lat": np.array([p[1] for p in pts]),
                        "time": np.array([p[2] for p in pts])})
    return out
