"""Scenario ``[[hypotheses]] kind = "sightings"``: where the object went in, given where it (or its debris) was seen.

The hypothesis' ``polygon`` and window (``time_start`` .. ``time_end``) are the prior of the origin
(uniform in both); each ``[[hypotheses.finds]]`` table is one sighting or debris find: where
(``lon_deg``, ``lat_deg``), when (``time``), how well located (``error_km``, 1 sigma, circular normal)
and what was found (``object``, a leeway class; unset: the hypothesis'). The origin density given the
finds seeds the search; the importance sampling is :mod:`tisearch.search.sightings`.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass
from typing import ClassVar

import numpy as np

from tisearch.config.settings import (
    _Bad,
    _DateTime,
    _Float,
    _fmt_got,
    _iso_utc,
    _Kind,
    _positive,
    _Section,
    _specs,
    _Str,
    setting,
)
from tisearch.errors import InputError


def _longitude(v):
    """in [-180, 360]"""
    return None if -180.0 <= v <= 360.0 else "a longitude in [-180, 360] degrees east"


def _latitude(v):
    """in [-90, 90]"""
    return None if -90.0 <= v <= 90.0 else "a latitude in [-90, 90] degrees north"


def _leeway_class(v):
    """a leeway class of tisearch.ocean.leeway"""
    from tisearch.ocean import leeway

    try:
        leeway.leeway_class(v)
    except (ValueError, InputError):
        return "a leeway class, one of: " + ", ".join(leeway.classes())
    return None


@dataclass(frozen=True)
class Find(_Section):
    """One sighting or debris find (``[[hypotheses.finds]]``)."""

    SECTION: ClassVar[str] = "hypotheses.finds"
    lon_deg: float = setting(MISSING, _Float(), _longitude, "deg E", "where the object or debris was seen")
    lat_deg: float = setting(MISSING, _Float(), _latitude, "deg N", "where the object or debris was seen")
    time: np.datetime64 = setting(MISSING, _DateTime(), None, "UTC", "when it was seen (after the prior's time)")
    error_km: float = setting(MISSING, _Float(), _positive, "km", "position error of the find, 1 sigma (circular)")
    object: str | None = setting(None, _Str(), _leeway_class, "-",
                                 "leeway class of what was found; unset: the hypothesis' object (or [targets]'s)")


class ItemBad(_Bad):
    """A bad value in one table of an array of tables: ``suffix`` (``"[j].key"``) follows the array's key in the
    message, ``got`` is that value (the text, or the value itself)."""

    def __init__(self, suffix: str, expected: str, got):
        super().__init__(expected)
        self.suffix, self.got = suffix, got if isinstance(got, str) else _fmt_got(got)


class Finds(_Kind):
    """``[[hypotheses.finds]]``: an array of tables, each a :class:`Find`."""

    expected = "an array of tables [[hypotheses.finds]] with lon_deg, lat_deg, time, error_km (and object)"
    type_name = "finds"
    item = Find  # the table's section class

    def coerce(self, v, base_dir=None):
        if not isinstance(v, (list, tuple)) or not v:
            raise _Bad(self.expected)
        out = []
        specs = {f.name: f for f in _specs(self.item)}
        for j, t in enumerate(v):
            if isinstance(t, self.item):
                out.append(t)
                continue
            if not isinstance(t, dict):
                raise _Bad(self.expected)
            for k in t:
                if k not in specs:
                    raise ItemBad(f"[{j}].{k}", "one of the known keys: " + ", ".join(specs), k)
            kw = {}
            for key, f in specs.items():
                if key in t:
                    try:
                        kw[key] = f.metadata["kind"].coerce(t[key], base_dir)
                    except _Bad as e:
                        raise ItemBad(f"[{j}].{key}", e.expected, t[key]) from None
                elif f.default is MISSING:
                    raise ItemBad(f"[{j}].{key}", f.metadata["kind"].expected + " (required)", "nothing")
            out.append(self.item(**kw))
        return tuple(out)

    def toml(self, v):
        rows = []
        for f in v:
            keys = [f"{s.name} = {s.metadata['kind'].toml(getattr(f, s.name))}" for s in _specs(f)
                    if getattr(f, s.name) is not None]
            rows.append("{" + ", ".join(keys) + "}")
        return "[\n    " + ",\n    ".join(rows) + ",\n]"

    def text(self, v):
        t0, t1 = min(f.time for f in v), max(f.time for f in v)
        return f"{len(v)} finds, {_iso_utc(t0)} .. {_iso_utc(t1)}"


def check_finds(h, i: int, file: str) -> None:
    """Each find's bounds (the checks of :class:`Find`'s settings), by key ``hypotheses[i].finds[j].key``."""
    for j, fd in enumerate(h.finds or ()):
        for f in _specs(fd):
            v, check = getattr(fd, f.name), f.metadata["check"]
            if v is not None and check is not None and (res := check(v)) is not None:
                raise InputError(file, f"hypotheses[{i}].finds[{j}].{f.name}", res, _fmt_got(v))


def check_times(hyps, window, splash_time, search_start, file: str) -> None:
    """Every find at or after its prior's time (the window's start) and at or before the search starts."""
    for i, h in enumerate(hyps):
        if h.kind != "sightings":
            continue
        t0, _ = window(h, splash_time)
        for j, fd in enumerate(h.finds):
            if fd.time < t0:
                raise InputError(file, f"hypotheses[{i}].finds[{j}].time",
                                 f"a time at or after the prior's time, time_start ({_iso_utc(t0)})", _iso_utc(fd.time))
            if fd.time > search_start:
                raise InputError(file, f"hypotheses[{i}].finds[{j}].time",
                                 f"a time at or before the search starts ({_iso_utc(search_start)})",
                                 _iso_utc(fd.time))
