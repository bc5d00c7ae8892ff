"""The schema's machinery: kinds (a TOML value into one stored form and back), bounds, and
:func:`setting`, the one declaration of a scenario setting (default, kind, check, unit, doc).

The declarations themselves, the sections and the scenario are in :mod:`tisearch.config.scenario`;
adding a setting there is one ``setting(...)`` line using the kinds and checks below.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import re
from dataclasses import MISSING, field, fields
from pathlib import Path
from typing import ClassVar

import numpy as np

from tisearch.errors import InputError
from tisearch.search.strategies import registry

_NS_PER_S = 1_000_000_000


# --------------------------------------------------------------------------------------------
# Kinds: one per stored form. coerce() accepts TOML values and the stored form itself (so that
# re-coercing a stored value is the identity); it raises _Bad(expected) on a wrong type.
# --------------------------------------------------------------------------------------------
class _Bad(Exception):
    def __init__(self, expected: str):
        super().__init__(expected)
        self.expected = expected


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _resolve(path: str, base_dir: Path | None) -> str:
    p = os.path.expanduser(path)
    if base_dir is not None and not os.path.isabs(p):
        p = os.path.join(str(base_dir), p)
    return os.path.normpath(p) if base_dir is not None else p


def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _iso_utc(t: np.datetime64) -> str:
    ns = int(t.astype("datetime64[ns]").astype(np.int64))
    unit = "s" if ns % _NS_PER_S == 0 else "us"
    return str(np.datetime_as_string(t, unit=unit)) + "Z"


def _iso_date(t: np.datetime64) -> str:
    return str(np.datetime_as_string(t, unit="D"))


class _Kind:
    expected = "a value"
    type_name = "value"  # the reference's type column

    def coerce(self, v, base_dir: Path | None = None):
        raise NotImplementedError

    def toml(self, v) -> str:
        raise NotImplementedError

    def text(self, v) -> str:
        return self.toml(v)


class _Str(_Kind):
    expected = "a string"
    type_name = "string"

    def coerce(self, v, base_dir=None):
        if not isinstance(v, str):
            raise _Bad(self.expected)
        return v

    def toml(self, v):
        return _toml_str(v)


class _Bool(_Kind):
    expected = "true or false"
    type_name = "bool"

    def coerce(self, v, base_dir=None):
        if not isinstance(v, (bool, np.bool_)):
            raise _Bad(self.expected)
        return bool(v)

    def toml(self, v):
        return "true" if v else "false"


class _Float(_Kind):
    expected = "a number"
    type_name = "float"

    def coerce(self, v, base_dir=None):
        if not _is_number(v):
            raise _Bad(self.expected)
        f = float(v)
        if not math.isfinite(f):
            raise _Bad("a finite number")
        return f

    def toml(self, v):
        return repr(float(v))


class _Int(_Kind):
    expected = "an integer"
    type_name = "int"

    def coerce(self, v, base_dir=None):
        if not _is_number(v):
            raise _Bad(self.expected)
        # TOML has no integer exponent form, so accept 1e5 for 100000 but never 2.5.
        if isinstance(v, (float, np.floating)):
            if not (math.isfinite(v) and float(v).is_integer()):
                raise _Bad(self.expected)
        return int(v)

    def toml(self, v):
        return str(int(v))


class _Choice(_Kind):
    """One of ``options``: a tuple, or a function giving them when a value is checked (the registry)."""

    type_name = "choice"

    def __init__(self, options):
        self._options = options

    @property
    def options(self) -> tuple[str, ...]:
        return tuple(self._options() if callable(self._options) else self._options)

    @property
    def expected(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)

    def coerce(self, v, base_dir=None):
        if not isinstance(v, str) or v not in self.options:
            raise _Bad(self.expected)
        return v

    def toml(self, v):
        return _toml_str(v)


class _HHMM(_Kind):
    expected = 'a time of day "HH:MM" (UTC)'
    type_name = "time of day"
    _re = re.compile(r"^(\d{1,2}):(\d{2})$")

    def coerce(self, v, base_dir=None):
        if isinstance(v, _dt.time):
            if v.second or v.microsecond or v.tzinfo is not None:
                raise _Bad(self.expected)
            return f"{v.hour:02d}:{v.minute:02d}"
        m = self._re.match(v) if isinstance(v, str) else None
        if m is None:
            raise _Bad(self.expected)
        h, mi = int(m.group(1)), int(m.group(2))
        if mi > 59 or h > 24 or (h == 24 and mi != 0):
            raise _Bad(self.expected)
        return f"{h:02d}:{mi:02d}"

    def toml(self, v):
        return _toml_str(v)


class _DateTime(_Kind):
    expected = "a TOML date-time such as 2014-03-08T00:30:00Z"
    type_name = "date-time"

    def coerce(self, v, base_dir=None):
        if isinstance(v, str):
            try:
                v = _dt.datetime.fromisoformat(v.strip().replace("Z", "+00:00").replace("z", "+00:00"))
            except ValueError:
                raise _Bad(self.expected) from None
        if isinstance(v, _dt.datetime):
            if v.tzinfo is not None:
                v = v.astimezone(_dt.timezone.utc).replace(tzinfo=None)
            return np.datetime64(v, "us").astype("datetime64[ns]")
        if isinstance(v, np.datetime64) and not np.isnat(v):
            return v.astype("datetime64[ns]")
        raise _Bad(self.expected)

    def toml(self, v):
        return _iso_utc(v)


class _Date(_Kind):
    expected = "a TOML date such as 2014-03-28"
    type_name = "date"

    def coerce(self, v, base_dir=None):
        if isinstance(v, str):
            try:
                v = _dt.date.fromisoformat(v.strip())
            except ValueError:
                raise _Bad(self.expected) from None
        if isinstance(v, _dt.datetime):
            if v.tzinfo is not None or v.time() != _dt.time(0, 0):
                raise _Bad(self.expected)
            v = v.date()
        if isinstance(v, _dt.date):
            return np.datetime64(v, "D").astype("datetime64[ns]")
        if isinstance(v, np.datetime64) and not np.isnat(v):
            if v.astype("datetime64[D]") != v:
                raise _Bad(self.expected)
            return v.astype("datetime64[ns]")
        raise _Bad(self.expected)

    def toml(self, v):
        return _iso_date(v)


class _List(_Kind):
    def __init__(self, item: _Kind, expected):
        self.item, self._expected = item, expected

    @property
    def type_name(self) -> str:
        return f"list of {self.item.type_name}"

    @property
    def expected(self) -> str:
        return self._expected() if callable(self._expected) else self._expected

    def coerce(self, v, base_dir=None):
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if not isinstance(v, (list, tuple)):
            raise _Bad(self.expected)
        try:
            return tuple(self.item.coerce(x, base_dir) for x in v)
        except _Bad:
            raise _Bad(self.expected) from None

    def toml(self, v):
        return "[" + ", ".join(self.item.toml(x) for x in v) + "]"

    def text(self, v):
        return "[" + ", ".join(self.item.text(x) for x in v) + "]"


class _Polygon(_Kind):
    expected = "a list of [lon, lat] pairs"
    type_name = "polygon"

    def coerce(self, v, base_dir=None):
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if not isinstance(v, (list, tuple)):
            raise _Bad(self.expected)
        out = []
        for pair in v:
            if isinstance(pair, np.ndarray):
                pair = pair.tolist()
            if not (isinstance(pair, (list, tuple)) and len(pair) == 2 and all(_is_number(x) for x in pair)):
                raise _Bad(self.expected)
            lon, lat = float(pair[0]), float(pair[1])
            if not (math.isfinite(lon) and math.isfinite(lat)):
                raise _Bad("a list of [lon, lat] pairs of finite numbers")
            out.append((lon, lat))
        # A closed ring (last vertex = first) is the same polygon; store it open.
        if len(out) > 1 and out[0] == out[-1]:
            out.pop()
        return tuple(out)

    def toml(self, v):
        rows = []
        for i in range(0, len(v), 4):
            rows.append(", ".join(f"[{lon!r}, {lat!r}]" for lon, lat in v[i : i + 4]))
        if len(rows) <= 1:
            return "[" + (rows[0] if rows else "") + "]"
        return "[\n    " + ",\n    ".join(rows) + ",\n]"

    def text(self, v):
        if len(v) < 3:
            return f"{len(v)} vertices"
        lon, lat = polygon_centroid_lonlat(v)
        return f"{len(v)} vertices, centroid lon {lon:.3f} lat {lat:.3f}, {geodesic_area_km2(v):,.0f} km2"


class _Source(_Kind):
    expected = '"synthetic", a NetCDF path or glob, or a list of paths'
    type_name = "source"

    def coerce(self, v, base_dir=None):
        if isinstance(v, str):
            if not v.strip():
                raise _Bad(self.expected)
            return v if v == "synthetic" else _resolve(v, base_dir)
        if isinstance(v, (list, tuple)) and v and all(isinstance(x, str) and x.strip() for x in v):
            return tuple(_resolve(x, base_dir) for x in v)
        raise _Bad(self.expected)

    def toml(self, v):
        if isinstance(v, str):
            return _toml_str(v)
        return "[" + ", ".join(_toml_str(x) for x in v) + "]"


class _PathStr(_Kind):
    expected = "a file path (string)"
    type_name = "path"

    def coerce(self, v, base_dir=None):
        if not isinstance(v, (str, os.PathLike)) or not str(v).strip():
            raise _Bad(self.expected)
        return _resolve(os.fspath(v), base_dir)

    def toml(self, v):
        return _toml_str(v)


# --------------------------------------------------------------------------------------------
# Bounds: a check returns None when the (stored) value is fine, else the expected text, or a
# pair (expected, got) when the value itself would not say what is wrong.
# --------------------------------------------------------------------------------------------
def _positive(v):
    """> 0"""
    return None if v > 0 else "a positive number"


def _non_negative(v):
    """>= 0"""
    return None if v >= 0 else "a number >= 0"


def _negative(v):
    """< 0"""
    return None if v < 0 else "a negative number"


def _int_at_least(n):
    def check(v):
        return None if v >= n else f"an integer >= {n}"

    check.__doc__ = f">= {n}"
    return check


def _valid_name(v):
    """letters, digits, '-', '_', '.'"""
    if re.match(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", v):
        return None
    return "a name of letters, digits, '-', '_', '.'"


def _ascending_days(v):
    """at least one, strictly ascending"""
    if not v:
        return "at least one date"
    if any(b <= a for a, b in zip(v[:-1], v[1:], strict=True)):
        return "dates in strictly ascending order"
    return None


def _aircraft_counts(v):
    """each >= 0"""
    return None if all(n >= 0 for n in v) else "a list of integers >= 0"


def _speeds(v):
    """each > 0"""
    return None if all(x > 0 for x in v) else "a list of positive numbers"


def _delays(v):
    """non-empty, each >= 0, strictly ascending"""
    if not v or any(d < 0 for d in v) or any(b <= a for a, b in zip(v[:-1], v[1:], strict=True)):
        return "a non-empty list of distinct integers >= 0 in ascending order"
    return None


def _diffusivity_schedule(v):
    """[age_s, K_m2s] pairs, ages >= 0 strictly ascending, K >= 0"""
    if any(len(p) != 2 for p in v):
        return "a list of [age_s, K_m2s] pairs"
    ages, ks = [p[0] for p in v], [p[1] for p in v]
    if any(a < 0 for a in ages) or any(b <= a for a, b in zip(ages[:-1], ages[1:], strict=True)):
        return "[age_s, K_m2s] pairs with ages >= 0 s, strictly ascending"
    return None if all(k >= 0 for k in ks) else "[age_s, K_m2s] pairs with K >= 0 m2/s"


def _calibration_file(v):
    """a file of tisearch calibrate --out with a valid [drift] diffusivity_schedule"""
    from tisearch.search.containment import read_schedule

    try:
        read_schedule(v)
    except ValueError as e:
        return "a calibration file written by tisearch calibrate --out", f"{v}: {e}"
    return None


def _strategy_list(v):
    """non-empty, each at most once"""
    if not v:
        return "at least one of " + ", ".join(registry.names())
    if len(set(v)) != len(v):
        return "each strategy at most once"
    return None


def _valid_polygon(v):
    """at least 3 distinct vertices, lon in [-180, 360], lat in [-90, 90], simple, non-zero area"""
    import shapely

    if len(set(v)) < 3:
        return "a polygon of at least 3 distinct [lon, lat] vertices"
    if any(not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 360.0) for lon, lat in v):
        return "longitudes in [-180, 360] and latitudes in [-90, 90]"
    poly = shapely.Polygon(v)
    if not poly.is_valid:
        return "a valid polygon (not self-intersecting)", shapely.is_valid_reason(poly)
    if poly.area <= 0.0:
        return "a polygon with a non-zero area", "zero area"
    return None


def _non_empty(v):
    """not blank"""
    return None if v.strip() else "a non-empty citation"


# --------------------------------------------------------------------------------------------
# Field declarations
# --------------------------------------------------------------------------------------------
def setting(default, kind: _Kind, check=None, unit: str = "-", doc: str = "", compare: bool = True):
    """Declare one scenario setting: default (MISSING = required), type, bounds, unit, description.

    ``check`` returns None for a good stored value, else what was expected; its docstring is the rule
    as the settings reference prints it. ``unit`` is ``"-"`` for a value without one (a name, a flag)
    and ``"1"`` for a dimensionless number; ``doc`` is one line.
    """
    if not unit or not doc or "\n" in doc or (check is not None and not (check.__doc__ or "").strip()):
        raise ValueError(f"setting {doc!r}: needs a unit, a one-line doc and a check with a docstring")
    md = {"kind": kind, "check": check, "unit": unit, "doc": doc}
    if default is MISSING:
        return field(metadata=md, compare=compare)
    return field(default=default, metadata=md, compare=compare)


def _specs(cls) -> list:
    return [f for f in fields(cls) if "kind" in f.metadata]


def _check_text(kind: _Kind, check) -> str:
    rules = []
    if isinstance(kind, _Choice) or (isinstance(kind, _List) and isinstance(kind.item, _Choice)):
        opts = (kind if isinstance(kind, _Choice) else kind.item).options
        rules.append("one of " + ", ".join(opts))
    if check is not None:
        rules.append(check.__doc__.strip().splitlines()[0])
    return "; ".join(rules)


def settings_reference() -> list[dict]:
    """Every scenario setting as a row of the settings reference, in the order of a scenario file.

    Returns
    -------
    list of dict
        One per setting, with the keys ``section`` (the TOML table: ``"search"``, ``"reported_areas"``,
        ``"aircraft"`` for the arrays of tables, ``""`` for the top-level keys), ``name``, ``type``
        (``"float"``, ``"int"``, ``"list of date"``...), ``unit`` (``"-"``: none, ``"1"``: dimensionless),
        ``default`` (TOML text, ``"(required)"``, or ``"(unset)"`` for an optional setting left out),
        ``check`` (the bounds in words, ``""`` for none) and ``doc`` (one line). All values are strings.
    """
    from tisearch.config import scenario as sc
    from tisearch.config.hypotheses import Transition
    from tisearch.config.sightings import Find

    rows = [
        {"section": "", "name": "extends", "type": "string", "unit": "-", "default": "(unset)", "check": "",
         "doc": "the scenario this one starts from: a shipped name or a path relative to this file"},
    ]
    rows += [{"section": "", "name": key, "type": "string", "unit": "-",
              "default": "(required)" if key == "name" else '""',
              "check": _valid_name.__doc__ if key == "name" else "", "doc": doc}
             for key, doc in sc._TOP_DOCS.items()]
    sections = list(sc._SECTIONS.items()) + [("reported_areas", sc.ReportedArea), ("aircraft", sc.AircraftGroup),
                                             ("hypotheses", sc.Hypothesis), ("hypotheses.finds", Find),
                                             ("hypotheses.transitions", Transition),
                                             ("forcing", sc.ForcingTable)]
    for section, cls in sections:
        overrides = sc.STEERING_DEFAULTS.get(section, {})
        for f in _specs(cls):
            kind, md = f.metadata["kind"], f.metadata
            value = overrides.get(f.name, f.default)
            if value is MISSING:
                default = "(required)"
            elif value is None:
                default = "(unset)"
            else:
                default = kind.toml(value)
            rows.append({"section": section, "name": f.name, "type": kind.type_name, "unit": md["unit"],
                         "default": default, "check": _check_text(kind, md["check"]), "doc": md["doc"]})
    return rows


def _fmt_one(v) -> str:
    if isinstance(v, np.datetime64):
        return _iso_date(v) if v.astype("datetime64[D]") == v else _iso_utc(v)
    if isinstance(v, (_dt.date, _dt.time)):
        return v.isoformat()
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt_one(x) for x in v) + "]"
    return repr(v)


def _fmt_got(v) -> str:
    s = _fmt_one(v)
    return s if len(s) <= 80 else s[:77] + "..."


class _Section:
    """Base of the section dataclasses: normalises each field into its stored form.

    Bounds and cross-section rules are checked by :func:`validate` when the sections are put
    together into a :class:`Scenario` (which knows the file to name in errors).
    """

    SECTION: ClassVar[str] = ""

    def __post_init__(self):
        for f in _specs(self):
            v = getattr(self, f.name)
            if v is None and f.default is None:
                continue
            try:
                object.__setattr__(self, f.name, f.metadata["kind"].coerce(v, None))
            except _Bad as e:
                raise InputError(
                    f"<{type(self).__name__}>", f"{self.SECTION}.{f.name}", e.expected, _fmt_got(v)
                ) from None


# --------------------------------------------------------------------------------------------
# Geometry helpers (also used by show)
# --------------------------------------------------------------------------------------------
def geodesic_area_km2(polygon) -> float:
    """Area of a lon/lat polygon on the WGS84 ellipsoid (geodesic edges), in km2."""
    from pyproj import Geod

    lon = [p[0] for p in polygon]
    lat = [p[1] for p in polygon]
    area, _ = Geod(ellps="WGS84").polygon_area_perimeter(lon, lat)
    return abs(area) / 1e6


def polygon_centroid_lonlat(polygon) -> tuple[float, float]:
    """Area centroid (lon, lat) of a polygon, computed in a local equal-area projection."""
    import shapely
    from pyproj import Transformer

    lon = np.array([p[0] for p in polygon])
    lat = np.array([p[1] for p in polygon])
    crs = f"+proj=laea +lat_0={lat.mean()} +lon_0={lon.mean()} +ellps=WGS84 +units=m"
    fwd = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    x, y = fwd.transform(lon, lat)
    c = shapely.Polygon(np.column_stack([x, y])).centroid
    clon, clat = fwd.transform(c.x, c.y, direction="INVERSE")
    return float(clon), float(clat)
