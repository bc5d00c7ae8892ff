"""Scenario ``[[hypotheses]]``: the incident as a weighted mixture of datum points, lines, bearings and areas.

One table per hypothesis, ``kind`` choosing which keys it takes (:data:`KIND_KEYS`); distances in km
or nautical miles (``_km`` or ``_nm``, one of the two), azimuths in degrees clockwise from north,
standard deviations (1 sigma) for every error. Each has a ``weight``, a distress-time window
``time_start`` .. ``time_end`` (unset: ``splash.time``) and an ``object``: leeway classes with
fractions, ``"life-raft-4-14:0.6, person-in-water:0.4"`` (unset: ``targets.leeway_class`` /
``targets.windage``). ``splash.time`` is the common start every hypothesis' cloud is drifted to;
without ``splash.polygon`` the splash area is the hull of the hypotheses' 3-sigma supports.
The sampling itself is :mod:`tisearch.search.prior`.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass
from typing import ClassVar

import numpy as np

from tisearch.config.settings import (
    _Bad,
    _Choice,
    _DateTime,
    _Float,
    _fmt_got,
    _Int,
    _int_at_least,
    _iso_utc,
    _non_negative,
    _Polygon,
    _positive,
    _Section,
    _specs,
    _Str,
    _valid_polygon,
    setting,
)
from tisearch.config.sightings import Finds, _leeway_class, check_finds
from tisearch.errors import InputError
from tisearch.search.prior import KINDS

NM_M = 1852.0  # metres in a nautical mile
KN_MS = NM_M / 3600.0  # m/s in a knot


def _longitude(v):
    """in [-180, 360]"""
    return None if -180.0 <= v <= 360.0 else "a longitude in [-180, 360] degrees east"


def _latitude(v):
    """in [-90, 90]"""
    return None if -90.0 <= v <= 90.0 else "a latitude in [-90, 90] degrees north"


def _azimuth(v):
    """in [-360, 360]"""
    return None if -360.0 <= v <= 360.0 else "an azimuth in [-360, 360] degrees clockwise from north"


def _bearing_sigma(v):
    """in (0, 90)"""
    return None if 0.0 < v < 90.0 else "a standard deviation in (0, 90) degrees"


def parse_objects(text: str) -> tuple[tuple[str, float], ...]:
    """``"class:fraction, class:fraction"`` (a lone class: fraction 1) as ((class name, fraction), ...).

    Class names or OpenDrift keys of :mod:`tisearch.ocean.leeway`; fractions positive, normalised to sum 1.
    Raises ValueError with the expectation.
    """
    from tisearch.ocean import leeway

    table = leeway.classes()
    expected = ("leeway classes with fractions, e.g. 'life-raft-4-14:0.6, person-in-water:0.4', from: "
                + ", ".join(table))
    out = []
    for part in str(text).split(","):
        name, _, frac = part.strip().partition(":")
        try:
            f = float(frac) if frac.strip() else 1.0
            cls = leeway.leeway_class(name.strip())
        except (ValueError, InputError):
            raise ValueError(expected) from None
        if not (np.isfinite(f) and f > 0.0):
            raise ValueError(expected)
        out.append((cls.name, f))
    total = sum(f for _, f in out)
    return tuple((n, f / total) for n, f in out)


def _objects(v):
    """leeway classes with positive fractions"""
    try:
        parse_objects(v)
    except ValueError as e:
        return str(e)
    return None


def _rate(v):
    """> 0 and at most 100 per hour"""
    return None if 0.0 < v <= 100.0 else "a rate in (0, 100] per hour"


@dataclass(frozen=True)
class Transition(_Section):
    """One state change of a hypothesis' object (``[[hypotheses.transitions]]``): a class that becomes others."""

    SECTION: ClassVar[str] = "hypotheses.transitions"
    from_class: str = setting(MISSING, _Str(), _leeway_class, "-",
                              "the leeway class that changes (one of the hypothesis' object classes)")
    to_class: str = setting(MISSING, _Str(), _objects, "-",
                            "what it becomes: leeway classes:fractions, e.g. 'life-raft-4-14:0.7, person-in-water:0.3'")
    at: np.datetime64 | None = setting(None, _DateTime(), None, "UTC", "every particle changes at this time")
    after_h: float | None = setting(None, _Float(), _non_negative, "h",
                                    "every particle changes this long after the hypothesis' time_start")
    rate_per_h: float | None = setting(None, _Float(), _rate, "1/h",
                                       "changes at this rate from time_start (exponential delays)")


class Transitions(Finds):
    """``[[hypotheses.transitions]]``: an array of tables, each a :class:`Transition`."""

    expected = ("an array of tables [[hypotheses.transitions]] with from_class, to_class and one of at, after_h, "
                "rate_per_h")
    type_name = "transitions"
    item = Transition

    def text(self, v):
        def when(t):
            if t.at is not None:
                return f"at {_iso_utc(t.at)}"
            return f"{t.after_h:g} h after time_start" if t.after_h is not None else f"at {t.rate_per_h:g} per hour"

        return "; ".join(f"{t.from_class} -> {t.to_class} {when(t)}" for t in v)


class _Points(_Polygon):
    """A line's waypoints: [lon, lat] pairs, kept as given (a closed ring is not opened)."""

    expected = "a list of [lon, lat] waypoints"
    type_name = "waypoints"

    def coerce(self, v, base_dir=None):
        if isinstance(v, (list, tuple)) and len(v) > 1 and v[0] == v[-1]:
            return super().coerce(v, base_dir) + (super().coerce([v[-1]], base_dir)[0],)
        try:
            return super().coerce(v, base_dir)
        except _Bad:
            raise _Bad(self.expected) from None

    def text(self, v):
        from tisearch.search.prior import _geod

        lon, lat = np.asarray(v, float).T
        km = float(np.sum(_geod().inv(lon[:-1], lat[:-1], lon[1:], lat[1:])[2])) / 1e3 if len(v) > 1 else 0.0
        return f"{len(v)} waypoints, {km:,.1f} km"


def _two_points(v):
    """at least 2 waypoints, lon in [-180, 360], lat in [-90, 90], not all at one place"""
    if len(v) < 2:
        return "at least 2 waypoints"
    if any(not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 360.0) for lon, lat in v):
        return "waypoints with longitudes in [-180, 360] and latitudes in [-90, 90]"
    if len(set(v)) < 2:
        return "waypoints at two places at least (a line of non-zero length)"
    return None


@dataclass(frozen=True)
class Hypothesis(_Section):
    """One hypothesis of where and when the object went into the water (``[[hypotheses]]``)."""

    SECTION: ClassVar[str] = "hypotheses"
    kind: str = setting(MISSING, _Choice(KINDS), None, "-",
                        "datum (point), line (or voyage), bearing, area, sightings (finds)")
    weight: float = setting(1.0, _Float(), _non_negative, "1", "weight in the mixture (tracers split by weight)")
    label: str | None = setting(None, _Str(), None, "-", "a name for show and the docs; unset: the kind")
    time_start: np.datetime64 | None = setting(
        None, _DateTime(), None, "UTC", "distress time window opens (a voyage: departs); unset: splash.time")
    time_end: np.datetime64 | None = setting(
        None, _DateTime(), None, "UTC", "distress time window closes (uniform between); unset: time_start")
    object: str | None = setting(
        None, _Str(), _objects, "-",
        "leeway classes:fractions, e.g. 'life-raft-4-14:0.6, person-in-water:0.4'; unset: [targets]'s")
    lon_deg: float | None = setting(None, _Float(), _longitude, "deg E", "datum point, or bearing origin")
    lat_deg: float | None = setting(None, _Float(), _latitude, "deg N", "datum point, or bearing origin")
    error_km: float | None = setting(None, _Float(), _positive, "km", "datum: circular position error, 1 sigma")
    error_nm: float | None = setting(None, _Float(), _positive, "NM", "datum: circular position error, 1 sigma")
    error_major_km: float | None = setting(None, _Float(), _positive, "km", "datum: ellipse, 1 sigma, major axis")
    error_major_nm: float | None = setting(None, _Float(), _positive, "NM", "datum: ellipse, 1 sigma, major axis")
    error_minor_km: float | None = setting(None, _Float(), _positive, "km", "datum: ellipse, 1 sigma, minor axis")
    error_minor_nm: float | None = setting(None, _Float(), _positive, "NM", "datum: ellipse, 1 sigma, minor axis")
    error_orientation_deg: float | None = setting(
        None, _Float(), _azimuth, "deg", "datum: azimuth of the ellipse's major axis, clockwise from north")
    points: tuple[tuple[float, float], ...] | None = setting(
        None, _Points(), _two_points, "deg E, deg N", "line: waypoints, the incident anywhere along them")
    speed_kn: float | None = setting(
        None, _Float(), _positive, "kn", "line: a voyage at this speed from time_start (time from position)")
    cross_track_km: float | None = setting(None, _Float(), _positive, "km", "line: cross-track error, 1 sigma")
    cross_track_nm: float | None = setting(None, _Float(), _positive, "NM", "line: cross-track error, 1 sigma")
    bearing_deg: float | None = setting(None, _Float(), _azimuth, "deg", "bearing: from the origin, true")
    bearing_error_deg: float | None = setting(None, _Float(), _bearing_sigma, "deg", "bearing: error, 1 sigma")
    range_min_km: float | None = setting(None, _Float(), _non_negative, "km", "bearing: nearest range (uniform)")
    range_min_nm: float | None = setting(None, _Float(), _non_negative, "NM", "bearing: nearest range (uniform)")
    range_max_km: float | None = setting(None, _Float(), _positive, "km", "bearing: farthest range")
    range_max_nm: float | None = setting(None, _Float(), _positive, "NM", "bearing: farthest range")
    polygon: tuple[tuple[float, float], ...] | None = setting(
        None, _Polygon(), _valid_polygon, "deg E, deg N", "area, sightings (the prior): polygon (uniform)")
    finds: tuple | None = setting(
        None, Finds(), None, "-", "sightings: the [[hypotheses.finds]] tables (lon_deg, lat_deg, time, error_km)")
    candidates: int | None = setting(
        None, _Int(), _int_at_least(10), "origins", "sightings: candidate origins drawn from the prior; unset: 20000")
    transitions: tuple | None = setting(
        None, Transitions(), None, "-",
        "state changes: [[hypotheses.transitions]] tables (from_class, to_class, at / after_h / rate_per_h)")


_COMMON = ("kind", "weight", "label", "time_start", "time_end", "object", "transitions")
# per kind: the keys it takes, and its required ones (a tuple: one of them, km or nm)
KIND_KEYS = {
    "datum": (("lon_deg", "lat_deg", "error_km", "error_nm", "error_major_km", "error_major_nm", "error_minor_km",
               "error_minor_nm", "error_orientation_deg"), ("lon_deg", "lat_deg")),
    "line": (("points", "speed_kn", "cross_track_km", "cross_track_nm"),
             ("points", ("cross_track_km", "cross_track_nm"))),
    "bearing": (("lon_deg", "lat_deg", "bearing_deg", "bearing_error_deg", "range_min_km", "range_min_nm",
                 "range_max_km", "range_max_nm"),
                ("lon_deg", "lat_deg", "bearing_deg", "bearing_error_deg", ("range_max_km", "range_max_nm"))),
    "area": (("polygon",), ("polygon",)),
    "sightings": (("polygon", "finds", "candidates"), ("polygon", "finds")),
}


def _km_or_nm(h: Hypothesis, stem: str, file: str, where: str, required: bool = False) -> float | None:
    """The distance ``stem_km`` or ``stem_nm`` in metres (None if neither and not required)."""
    km, nm = getattr(h, stem + "_km"), getattr(h, stem + "_nm")
    if km is not None and nm is not None:
        raise InputError(file, f"{where}.{stem}_nm", f"one of {stem}_km and {stem}_nm, not both", "both")
    if km is None and nm is None:
        if required:
            raise InputError(file, f"{where}.{stem}_km", f"{stem}_km or {stem}_nm (required for kind {h.kind!r})",
                             "nothing")
        return None
    return km * 1e3 if km is not None else nm * NM_M


def check_alone(h: Hypothesis, i: int, file: str) -> None:
    """The checks of one hypothesis that need nothing else: bounds, its kind's keys, its ranges."""
    where = f"hypotheses[{i}]"
    for f in _specs(h):
        v, check = getattr(h, f.name), f.metadata["check"]
        if v is not None and check is not None and (res := check(v)) is not None:
            expected, got = res if isinstance(res, tuple) else (res, _fmt_got(v))  # a check may say what it found
            raise InputError(file, f"{where}.{f.name}", expected, got)
    allowed, required = KIND_KEYS[h.kind]
    for f in _specs(h):
        if f.name not in _COMMON and f.name not in allowed and getattr(h, f.name) is not None:
            raise InputError(file, f"{where}.{f.name}", f"only the keys of kind {h.kind!r}: "
                             + ", ".join(_COMMON + allowed), _fmt_got(getattr(h, f.name)))
    for key in required:
        if isinstance(key, str) and getattr(h, key) is None:
            raise InputError(file, f"{where}.{key}", f"a value (required for kind {h.kind!r})", "nothing")
    if h.kind == "datum":
        circ = _km_or_nm(h, "error", file, where)
        major, minor = _km_or_nm(h, "error_major", file, where), _km_or_nm(h, "error_minor", file, where)
        if circ is None and (major is None or minor is None):
            raise InputError(file, f"{where}.error_km", "error_km / error_nm, or error_major_* with error_minor_* "
                             "(required for kind 'datum')", "nothing")
        if circ is not None and (major is not None or minor is not None):
            raise InputError(file, f"{where}.error_major_km", "a circular error or an ellipse, not both", "both")
        if major is not None and minor > major:
            raise InputError(file, f"{where}.error_minor_km", "a minor axis no longer than the major axis",
                             f"{minor / 1e3:g} km > {major / 1e3:g} km")
    if h.kind == "sightings":
        check_finds(h, i, file)
    if h.kind == "line":
        _km_or_nm(h, "cross_track", file, where, required=True)
        if h.speed_kn is not None and h.time_end is not None:
            raise InputError(file, f"{where}.time_end", "no time_end on a voyage (speed_kn gives the times)",
                             _iso_utc(h.time_end))
    if h.kind == "bearing":
        r0 = _km_or_nm(h, "range_min", file, where) or 0.0
        r1 = _km_or_nm(h, "range_max", file, where, required=True)
        if r1 <= r0:
            raise InputError(file, f"{where}.range_max_km", "a farthest range beyond the nearest",
                             f"{r1 / 1e3:g} km <= {r0 / 1e3:g} km")
        from tisearch.ocean.plane import EARTH_RADIUS_M

        if r1 > np.pi * EARTH_RADIUS_M:  # farther, the line of bearing comes back round the globe
            key = "range_max_km" if h.range_max_km is not None else "range_max_nm"
            raise InputError(file, f"{where}.{key}", f"a range within half the globe's circumference "
                             f"({np.pi * EARTH_RADIUS_M / 1e3:,.0f} km)", f"{r1 / 1e3:g} km")
    if h.time_start is not None and h.time_end is not None and h.time_end < h.time_start:
        raise InputError(file, f"{where}.time_end", f"a time at or after time_start ({_iso_utc(h.time_start)})",
                         _iso_utc(h.time_end))
    if h.transitions:
        check_transitions(h, i, file)


def check_transitions(h: Hypothesis, i: int, file: str) -> None:
    """Each state change: its bounds, one of at / after_h / rate_per_h, a class of the hypothesis' object
    that changes once into others (no chains), at or after time_start."""
    where = f"hypotheses[{i}]"
    if h.kind == "sightings":
        raise InputError(file, f"{where}.transitions", "state changes on kinds datum, line, bearing or area",
                         "kind 'sightings'")
    if h.object is None:
        raise InputError(file, f"{where}.object", "the hypothesis' object classes (state changes name one)",
                         "nothing")
    names = [n for n, _ in parse_objects(h.object)]
    sources = [t.from_class for t in h.transitions]
    from tisearch.ocean import leeway

    for j, t in enumerate(h.transitions):
        at = f"{where}.transitions[{j}]"
        for f in _specs(t):
            v, check = getattr(t, f.name), f.metadata["check"]
            if v is not None and check is not None and (res := check(v)) is not None:
                raise InputError(file, f"{at}.{f.name}", res, _fmt_got(v))
        given = [k for k in ("at", "after_h", "rate_per_h") if getattr(t, k) is not None]
        if len(given) != 1:
            raise InputError(file, f"{at}.{given[1] if given else 'after_h'}", "exactly one of at, after_h and "
                             "rate_per_h", ", ".join(given) or "none")
        src = leeway.leeway_class(t.from_class).name
        if src not in names:
            raise InputError(file, f"{at}.from_class", "one of the hypothesis' object classes: " + ", ".join(names),
                             _fmt_got(t.from_class))
        if sum(leeway.leeway_class(s).name == src for s in sources) > 1:
            raise InputError(file, f"{at}.from_class", "a class that changes once (one transition per class)",
                             _fmt_got(t.from_class))
        for to, _ in parse_objects(t.to_class):
            if to == src or any(leeway.leeway_class(s).name == to for s in sources):
                raise InputError(file, f"{at}.to_class", "classes other than any from_class (no chains)",
                                 _fmt_got(t.to_class))
        if t.at is not None and h.time_start is not None and t.at < h.time_start:
            raise InputError(file, f"{at}.at", f"a time at or after time_start ({_iso_utc(h.time_start)})",
                             _iso_utc(t.at))


def window(h: Hypothesis, splash_time: np.datetime64) -> tuple[np.datetime64, np.datetime64]:
    """The hypothesis' distress-time window (UTC); a voyage's is departure .. arrival."""
    t0 = h.time_start if h.time_start is not None else (h.time_end if h.time_end is not None else splash_time)
    t1 = h.time_end if h.time_end is not None else t0
    if h.kind == "line" and h.speed_kn is not None:
        lon, lat = np.asarray(h.points, float).T
        from tisearch.search.prior import _geod

        length = float(np.sum(_geod().inv(lon[:-1], lat[:-1], lon[1:], lat[1:])[2]))
        t1 = t0 + np.timedelta64(int(round(length / (h.speed_kn * KN_MS))), "s")
    return np.datetime64(t0, "ns"), np.datetime64(t1, "ns")


def check_all(hyps, splash_time, file: str, wind_source) -> None:
    """The checks across hypotheses and against the scenario: weights, windows before the common start, wind."""
    if not hyps:
        return
    for i, h in enumerate(hyps):
        if not isinstance(h, Hypothesis):
            raise InputError(file, f"hypotheses[{i}]", "a Hypothesis", type(h).__name__)
        check_alone(h, i, file)
        _, t1 = window(h, splash_time)
        if t1 > splash_time:
            key = "speed_kn" if h.kind == "line" and h.speed_kn is not None else "time_end"
            raise InputError(file, f"hypotheses[{i}].{key}", "a distress time at or before splash.time "
                             f"({_iso_utc(splash_time)}), the common start every cloud is drifted to",
                             _iso_utc(t1))
        if h.object is not None and wind_source is None:
            raise InputError(file, "wind.source", f"a [wind] source for hypotheses[{i}].object", "none")
    if sum(h.weight for h in hyps) <= 0.0:
        raise InputError(file, "hypotheses.weight", "weights summing to more than 0",
                         "[" + ", ".join(f"{h.weight:g}" for h in hyps) + "]")


def components(hyps, splash_time, plane, default_draw):
    """The :class:`tisearch.search.prior.Component` s of ``hyps`` on ``plane``.

    ``default_draw``: the leeway ``draw(n, rng)`` of a hypothesis without ``object`` (None: current only).
    """
    from tisearch.ocean import leeway
    from tisearch.search.prior import Component
    from tisearch.search.sightings import mixture_draw

    def seconds(t):
        return float((np.datetime64(t, "ns") - np.datetime64(splash_time, "ns")) / np.timedelta64(1, "s"))

    def class_draw(name):
        cls = leeway.leeway_class(name)
        return lambda n, rng: leeway.draw_leeway(cls, n, rng)

    out = []
    for h in hyps:
        t0, t1 = window(h, splash_time)
        objects = (((default_draw, 1.0),) if h.object is None
                   else tuple((class_draw(n), f) for n, f in parse_objects(h.object)))
        kw = {"kind": h.kind, "weight": h.weight, "t0_s": seconds(t0), "t1_s": seconds(t1), "objects": objects}
        if h.object is not None:
            kw["object_names"] = tuple(n for n, _ in parse_objects(h.object))
        if h.transitions:
            kw["transitions"] = rules(h, seconds(t0), seconds)
        if h.kind in ("datum", "bearing"):
            kw.update(lon=h.lon_deg, lat=h.lat_deg)
        if h.kind == "datum":
            circ = _km_or_nm(h, "error", "", "")
            major = circ if circ is not None else _km_or_nm(h, "error_major", "", "")
            minor = circ if circ is not None else _km_or_nm(h, "error_minor", "", "")
            kw.update(sigma_major_m=major, sigma_minor_m=minor, orientation_deg=h.error_orientation_deg or 0.0)
        elif h.kind == "line":
            kw.update(points=h.points, cross_track_m=_km_or_nm(h, "cross_track", "", ""),
                      speed_ms=None if h.speed_kn is None else h.speed_kn * KN_MS)
        elif h.kind == "bearing":
            kw.update(bearing_deg=h.bearing_deg, bearing_sigma_deg=h.bearing_error_deg,
                      range_min_m=_km_or_nm(h, "range_min", "", "") or 0.0,
                      range_max_m=_km_or_nm(h, "range_max", "", ""))
        else:
            kw.update(points=h.polygon, polygon_plane=None if plane is None else plane.polygon_to_plane(h.polygon))
        if h.kind == "sightings":
            kw.update(finds=tuple((f.lon_deg, f.lat_deg, seconds(f.time), f.error_km * 1e3,
                                   mixture_draw(objects) if f.object is None else class_draw(f.object))
                                  for f in h.finds),
                      candidates=h.candidates or 20000)
        out.append(Component(**kw))
    return out


def rules(h: Hypothesis, origin_s: float, seconds) -> tuple:
    """The :class:`tisearch.search.transitions.Rule` s of ``h``'s state changes; ``origin_s``: its time_start
    (s since the common start), ``seconds(t)``: a time in s since the common start."""
    from tisearch.ocean import leeway
    from tisearch.search.transitions import Rule

    out = []
    for t in h.transitions or ():
        out.append(Rule(source=leeway.leeway_class(t.from_class).name, targets=parse_objects(t.to_class),
                        at_s=None if t.at is None else seconds(t.at),
                        after_s=None if t.after_h is None else t.after_h * 3600.0,
                        rate_per_s=None if t.rate_per_h is None else t.rate_per_h / 3600.0, origin_s=origin_s))
    return tuple(out)


def support_polygon(hyps, splash_time) -> tuple[tuple[float, float], ...]:
    """The convex hull (lon, lat) of every hypothesis' 3-sigma support: the splash area of a case without one."""
    import shapely
    from shapely.geometry import MultiPoint

    from tisearch.search.prior import support_lonlat

    pts = np.concatenate([support_lonlat(c) for c in components(hyps, splash_time, None, None)])
    hull = shapely.oriented_envelope(MultiPoint(pts)) if len(pts) < 3 else MultiPoint(pts).convex_hull
    ring = np.asarray(hull.exterior.coords)[:-1]
    return tuple((round(float(lo), 4), round(float(la), 4)) for lo, la in ring)


def shares(hyps, tracers: int, targets: int) -> list[tuple[int, int]]:
    """(tracers, targets) of each hypothesis."""
    from tisearch.search.prior import apportion

    w = [h.weight for h in hyps]
    return list(zip(apportion(w, tracers).tolist(), apportion(w, targets).tolist(), strict=True))


def sightings_weights(scenario) -> dict[int, dict]:
    """The weighted origins of each ``kind = "sightings"`` hypothesis, as a run draws them (its drift, its stream).

    Returns
    -------
    dict
        Hypothesis index -> ``{"candidates": n, "ess": 1 / sum(w^2) (1 .. n), "max_weight": the heaviest
        origin's weight (1, the weights summing to 1)}``, or ``{"error": why}`` where the origins cannot be
        weighed here (currents not at hand, no candidate reaching the finds); empty without sightings. A
        scenario with ``[[forcing]]`` is weighed through every member (:func:`tisearch.search.sightings.origin_pool`).
    """
    if not any(h.kind == "sightings" for h in scenario.hypotheses):
        return {}

    try:
        return _sightings_weights(scenario)
    except (InputError, ValueError) as e:
        return {i: {"error": str(e)} for i, h in enumerate(scenario.hypotheses) if h.kind == "sightings"}


def _sightings_weights(sc) -> dict[int, dict]:
    from tisearch.config.assemble import drift_forcing, first_release, prepare_drift
    from tisearch.ocean.leeway import JIBE_PER_HOUR
    from tisearch.search.drift import Drifter
    from tisearch.search.seeding import realization_rng
    from tisearch.search.sightings import SIGHTINGS_STREAM, with_pools

    t_end = sc.windows(0)[-1][1]
    plane, flow, _, currents, t_splash = prepare_drift(sc, t_end, ensemble=True)
    flow, wind, draw, jibe, members = drift_forcing(sc, plane, flow, currents, t_splash, t_end,
                                                    t_open=first_release(sc))
    if any(h.object is not None for h in sc.hypotheses):
        jibe = JIBE_PER_HOUR
    step = sc.drift.dt_s

    def drifter(f, w):
        return Drifter(f, sc.drift.method, step, sc.drift.tolerance_m, wind=w, diffusivity_m2s=sc.drift.diffusivity,
                       jibe_per_hour=jibe)

    comps = with_pools(components(sc.hypotheses, sc.splash.time, plane, draw), plane, drifter(flow, wind), step,
                       realization_rng(sc.ensemble.seed, 0, SIGHTINGS_STREAM),
                       members=[(drifter(m.flow, m.wind), m.weight) for m in members])
    return {i: {"candidates": int(c.pool.weights.size), "ess": c.pool.ess, "max_weight": float(c.pool.weights.max())}
            for i, c in enumerate(comps) if c.kind == "sightings"}
