"""A case's incident and forcings set from the page: one ``[[hypotheses]]`` table of any kind
(`docs/how-to/incidents.md`: datum, line or voyage, bearing, area, sightings) and the currents and wind
as files of the case, the embedded ocean or a fetch.

Only the form's values are checked here (numbers, points, times, the shape of the lists); what they mean
(a time window after the common start, a polygon of three vertices, the leeway classes) is checked by
the scenario loader when the case's scenario.toml is loaded, as ``show`` and ``plan`` load it.
"""

from __future__ import annotations

import json
import math
import re

KINDS = ("datum", "line", "bearing", "area", "sightings")
MAX_POINTS = 200  # vertices of a route or a polygon clicked on the map
MAX_FINDS = 50
TIME_RE = re.compile(r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}(:\d{2})?Z?$")
FORCING_MARK = "# {which} set on the page (tisearch serve): replaced whole when it is set again\n"
FORCINGS = ("currents", "wind")
#: the services ``tisearch fetch`` downloads each forcing from (tisearch.ocean.fetch)
FETCH_SERVICES = {"currents": ("hycom", "cmems"), "wind": ("era5", "gfs")}


class IncidentError(ValueError):
    """A form value that cannot be written: names the field."""


class _Time(str):
    """An ISO UTC time written as a bare TOML offset date-time."""


def _num(d: dict, key: str, lo: float, hi: float, where: str, default=None, required=True):
    v = d.get(key, default)
    if v is None and not required:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
        raise IncidentError(f"{where}.{key}: expected a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _points(d: dict, key: str, n_min: int, where: str) -> list[tuple[float, float]]:
    pts = d.get(key)
    if not isinstance(pts, list) or not n_min <= len(pts) <= MAX_POINTS:
        raise IncidentError(f"{where}.{key}: expected {n_min} to {MAX_POINTS} points [lon, lat] (click the map)")
    out = []
    for i, p in enumerate(pts):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise IncidentError(f"{where}.{key}[{i}]: expected [lon, lat] in degrees, got {p!r}")
        out.append((_num({"lon": p[0]}, "lon", -180, 360, f"{where}.{key}[{i}]"),
                    _num({"lat": p[1]}, "lat", -90, 90, f"{where}.{key}[{i}]")))
    return out


def _time(d: dict, key: str, where: str, required=False) -> _Time | None:
    v = d.get(key)
    if v in (None, "") and not required:
        return None
    if not isinstance(v, str) or not TIME_RE.match(v.strip()):
        raise IncidentError(f"{where}.{key}: expected an ISO UTC time like 2014-03-20T02:00Z, got {v!r}")
    v = v.strip().rstrip("Z")
    return _Time((v if len(v) == 19 else v + ":00") + "Z")


def _text(d: dict, key: str, where: str, default: str | None = None) -> str | None:
    v = d.get(key, default)
    if v in (None, ""):
        return default
    if not isinstance(v, str) or len(v) > 200 or not v.isprintable():
        raise IncidentError(f"{where}.{key}: expected a short text, got {v!r}")
    return v


def _toml(v) -> str:
    """A TOML value: a JSON string of printable text is a TOML basic string; times are bare (offset dates)."""
    if isinstance(v, _Time):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(round(v, 6))
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return str(v)


def _rows(rows: dict) -> str:
    return "".join(f"{k} = {_toml(v)}\n" for k, v in rows.items() if v is not None)


def hypothesis_toml(h) -> tuple[str, str]:
    """The ``[[hypotheses]]`` table (and its ``[[hypotheses.finds]]``) of the page's form: (a label, the TOML).

    ``h``: ``kind`` (one of `KINDS`) and that kind's keys in the units the scenario takes them:
    ``lon``, ``lat`` (degrees) and ``error_nm`` for a datum; ``points`` ([lon, lat] list), ``cross_track_nm``
    and an optional ``speed_kn`` for a line (a voyage with the speed); ``lon``, ``lat``, ``bearing_deg``,
    ``bearing_error_deg``, ``range_max_nm`` and ``range_min_nm`` for a bearing; ``polygon`` for an area;
    ``polygon``, ``candidates`` and ``finds`` (each ``lon``, ``lat``, ``time``, ``error_km``) for sightings.
    Every kind takes ``time_start``, ``time_end`` (ISO UTC) and ``object`` (leeway classes).
    """
    if not isinstance(h, dict) or h.get("kind") not in KINDS:
        raise IncidentError(f"hypothesis.kind: expected one of {', '.join(KINDS)}, got "
                            f"{h.get('kind') if isinstance(h, dict) else h!r}")
    kind, w = h["kind"], "hypothesis"
    rows = {"kind": kind, "label": _text(h, "label", w, f"{kind} set on the page"), "weight": 1.0}
    if kind == "datum":
        rows.update(lon_deg=_num(h, "lon", -180, 360, w), lat_deg=_num(h, "lat", -90, 90, w),
                    error_nm=_num(h, "error_nm", 0.01, 500, w, default=5.0))
        label = f"datum {rows['lon_deg']:.4f}, {rows['lat_deg']:.4f}"
    elif kind == "line":
        pts = _points(h, "points", 2, w)
        rows.update(points=[[round(a, 5), round(b, 5)] for a, b in pts],
                    cross_track_nm=_num(h, "cross_track_nm", 0.01, 500, w, default=2.0),
                    speed_kn=_num(h, "speed_kn", 0.1, 100, w, required=False))
        label = f"{'voyage' if rows['speed_kn'] else 'line'} of {len(pts)} waypoints"
    elif kind == "bearing":
        rows.update(lon_deg=_num(h, "lon", -180, 360, w), lat_deg=_num(h, "lat", -90, 90, w),
                    bearing_deg=_num(h, "bearing_deg", -360, 360, w),
                    bearing_error_deg=_num(h, "bearing_error_deg", 0.01, 90, w, default=5.0),
                    range_min_nm=_num(h, "range_min_nm", 0, 5000, w, required=False),
                    range_max_nm=_num(h, "range_max_nm", 0.01, 5000, w))
        label = f"bearing {rows['bearing_deg']:g} deg from {rows['lon_deg']:.3f}, {rows['lat_deg']:.3f}"
    else:
        pts = _points(h, "polygon", 3, w)
        rows["polygon"] = [[round(a, 5), round(b, 5)] for a, b in pts]
        label = f"{kind} of {len(pts)} vertices"
        if kind == "sightings":
            c = _num(h, "candidates", 100, 200000, w, default=20000)
            rows["candidates"] = int(c)
    rows.update(time_start=_time(h, "time_start", w), time_end=_time(h, "time_end", w),
                object=_text(h, "object", w))
    text = "[[hypotheses]]\n" + _rows(rows)
    if kind == "sightings":
        finds = h.get("finds")
        if not isinstance(finds, list) or not 1 <= len(finds) <= MAX_FINDS:
            raise IncidentError(f"hypothesis.finds: expected 1 to {MAX_FINDS} finds (click the map)")
        for i, f in enumerate(finds):
            wf = f"hypothesis.finds[{i}]"
            if not isinstance(f, dict):
                raise IncidentError(f"{wf}: expected an object {{lon, lat, time, error_km}}")
            text += "\n[[hypotheses.finds]]\n" + _rows({
                "lon_deg": _num(f, "lon", -180, 360, wf), "lat_deg": _num(f, "lat", -90, 90, wf),
                "time": _time(f, "time", wf, required=True), "error_km": _num(f, "error_km", 0.01, 500, wf, 10.0),
                "object": _text(f, "object", wf)})
        label += f" and {len(finds)} finds"
    return label, text


def with_forcing(text: str, which: str, source: str | None) -> str:
    """``text`` (a case's scenario.toml) with its page-set ``[currents]`` or ``[wind]`` replaced by ``source``
    (a path, ``"synthetic"``; None: the case's own, or its parent's, again). The table goes before the
    page-set fleet (`tisearch.web.fleet.FLEET_MARK`), which is replaced from its mark to the end."""
    from tisearch.web.fleet import FLEET_MARK

    if which not in FORCINGS:
        raise IncidentError(f"which: expected one of {', '.join(FORCINGS)}, got {which!r}")
    mark = FORCING_MARK.format(which=which)
    head, fleet = (text.split(FLEET_MARK, 1) + [None])[:2]
    if mark in head:  # our own table: from its mark to the next blank line
        a = head.index(mark)
        b = head.find("\n\n", a)
        head = head[:a] + (head[b + 2:] if b >= 0 else "")
    elif re.search(rf"(?m)^\[{which}\]\s*$", head):
        raise IncidentError(f"{which}: this case's scenario.toml has its own [{which}] table; set its source there")
    head = head.rstrip("\n") + "\n"
    if source is not None:
        head += f"\n{mark}[{which}]\nsource = {json.dumps(str(source))}\n"
    return head + (("\n" + FLEET_MARK + fleet) if fleet is not None else "")


def fetch_command(which: str, service: str) -> str:
    """The command that fetches a case's forcing on a machine with the internet, run in the case's folder."""
    return f"python -m tisearch fetch {service} scenario.toml --out {which}.nc"
