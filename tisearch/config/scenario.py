"""Scenarios: areas, dates, fleet and settings, read from a TOML file into frozen dataclasses.

Every setting is declared once, beside its dataclass field, by :func:`setting`: its type (a
``_Kind``, which converts a TOML value into the one stored form and writes it back), its bounds
(a check function), its unit and a one-line description. That one declaration drives loading,
:func:`validate`, :func:`show` and :func:`to_toml`, so the four cannot disagree. The kinds, the
checks and :func:`setting` itself are in :mod:`tisearch.config.settings`; the declarations are here.

Stored forms: times are ``numpy.datetime64[ns]`` in UTC (search days at 00:00 UTC), polygons are
tuples of ``(lon, lat)`` pairs in degrees, lists are tuples, relative paths are made absolute
against the scenario file's folder. Bad input of any kind raises
:class:`tisearch.errors.InputError` naming the file and the dotted key (``search.speed_kmh``).

A scenario may start from another: ``extends = "mh370-area-a"`` (a shipped name, or a path relative
to the extending file) loads that one first and merges the file's own tables over it, key by key
(lists, ``[[reported_areas]]`` and ``[[aircraft]]`` included, replace whole); the parent may extend
another in turn. A variant thus states only what differs; :func:`show` prints the resolved values.

The schema is in the project's design notes; the shipped scenarios (``SHIPPED``) sit in the
package ``tisearch.scenarios`` (the top-level ``scenarios/`` folder of a source checkout).
"""

from __future__ import annotations

import csv
import glob
import importlib.resources
import os
import sys
from dataclasses import MISSING, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from tisearch.config.hypotheses import Hypothesis
from tisearch.config.settings import (
    _HHMM,
    _aircraft_counts,
    _ascending_days,
    _Bad,
    _Bool,
    _calibration_file,
    _Choice,
    _Date,
    _DateTime,
    _delays,
    _diffusivity_schedule,
    _Float,
    _fmt_got,
    _Int,
    _int_at_least,
    _iso_date,
    _iso_utc,
    _List,
    _negative,
    _non_empty,
    _non_negative,
    _PathStr,
    _Polygon,
    _positive,
    _Section,
    _Source,
    _specs,
    _speeds,
    _Str,
    _strategy_list,
    _toml_str,
    _valid_name,
    _valid_polygon,
    setting,
)
from tisearch.errors import InputError
from tisearch.search.strategies import registry

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

SHIPPED = ("demo", "mh370-area-a", "mh370-area-b", "mh370-area-p", "mh370-area-a-leeway", "mh370-area-a-bases",
           "mh370-area-a-hycom", "yacht-perth", "demo-forcing")
STRATEGIES = registry.defaults()  # what a scenario naming none runs; validation reads the registry itself
METHODS = ("euler", "rk4", "rk45")
AGENT_STARTS = ("density", "uniform")
COVERAGE_UNITS = ("calibrated", "literal")

def default(key: str):
    """The schema's default of a dotted key (``"sensor.radius_m"``): the one place defaults live.

    Raises KeyError for an unknown key or a required setting (one without a default).
    """
    section, name = key.split(".")
    if section in STEERING_DEFAULTS and name in STEERING_DEFAULTS[section]:
        return STEERING_DEFAULTS[section][name]
    for f in _specs(_SECTIONS[section]):
        if f.name == name and f.default is not MISSING:
            return f.default
    raise KeyError(f"{key}: no such setting with a default")


@dataclass(frozen=True)
class CurrentsConfig(_Section):
    """Where the surface currents come from."""

    SECTION: ClassVar[str] = "currents"
    source: str | tuple[str, ...] = setting(
        "synthetic", _Source(), None, "-",
        "currents: 'synthetic' (embedded default ocean), a NetCDF path, a glob, or a list of paths",
    )
    time_shift_days: float = setting(
        0.0, _Float(), None, "d", "days added to the currents' time axis (relabels another year's data)"
    )
    synthetic_convergence: float = setting(
        1.0, _Float(), _non_negative, "1",
        "factor on the embedded ocean's divergent part (fronts, jet ridge): 0 none, 1 as built, 2 twice",
    )


def _leeway_classes() -> tuple[str, ...]:
    from tisearch.ocean.leeway import classes

    return tuple(classes())


def _fraction_of_wind(v):
    """in [0, 0.2]"""
    return None if 0.0 <= v <= 0.2 else "a fraction of the wind in 0 .. 0.2 (e.g. 0.03)"


@dataclass(frozen=True)
class WindConfig(_Section):
    """Where the 10 m wind comes from (leeway of the targets and tracers; none by default)."""

    SECTION: ClassVar[str] = "wind"
    source: str | tuple[str, ...] | None = setting(
        None, _Source(), None, "-",
        "10 m wind: 'synthetic' (embedded default wind), a NetCDF path, a glob, or a list; unset: no wind",
    )


@dataclass(frozen=True)
class SplashConfig(_Section):
    """The splash: when targets and tracers are seeded, and the polygon they are seeded in."""

    SECTION: ClassVar[str] = "splash"
    time: np.datetime64 = setting(
        MISSING, _DateTime(), None, "UTC", "splash time: targets and tracers are seeded then"
    )
    polygon: tuple[tuple[float, float], ...] = setting(
        MISSING, _Polygon(), _valid_polygon, "deg E, deg N", "splash polygon (uniform initial probability)"
    )
    polygon_csv: str | None = setting(
        None, _PathStr(), None, "file", "CSV (lat_deg, lon_deg) the polygon was read from, if any",
        compare=False,
    )


@dataclass(frozen=True)
class DriftConfig(_Section):
    """Lagrangian drift of the tracers (density p) and targets."""

    SECTION: ClassVar[str] = "drift"
    tracers: int = setting(100000, _Int(), _int_at_least(1), "tracers", "tracers (Halton) for the density p")
    method: str = setting("rk4", _Choice(METHODS), None, "-", "time integrator of the drift")
    dt_s: float = setting(3600.0, _Float(), _positive, "s", "drift time step (rk45: initial, maximum step)")
    tolerance_m: float = setting(1.0, _Float(), _positive, "m", "rk45 local error tolerance per step")
    margin_deg: float = setting(5.0, _Float(), _non_negative, "deg", "currents box margin around all areas")
    diffusivity_m2s: float = setting(0.0, _Float(), _non_negative, "m2/s", "horizontal diffusivity K (random walk)")
    diffusivity_schedule: tuple[tuple[float, float], ...] = setting(
        (), _List(_List(_Float(), "a pair [age_s, K_m2s]"), "a list of [age_s, K_m2s] pairs"), _diffusivity_schedule,
        "s, m2/s", "K by particle age (piecewise linear, in place of diffusivity_m2s; empty: none)",
    )
    diffusivity_from: str | None = setting(
        None, _PathStr(), _calibration_file, "file", "tisearch calibrate --out file whose K schedule the drift takes",
    )

    @property
    def diffusivity(self):
        """What the drift takes (``Drifter(diffusivity_m2s=...)``): the schedule of ``diffusivity_schedule`` or
        ``diffusivity_from`` (a :class:`tisearch.search.drift.DiffusivitySchedule`), else diffusivity_m2s (m2/s)."""
        from tisearch.search.containment import read_schedule
        from tisearch.search.drift import DiffusivitySchedule

        if self.diffusivity_schedule:
            return DiffusivitySchedule.from_points(self.diffusivity_schedule)
        if self.diffusivity_from is not None:
            return read_schedule(self.diffusivity_from)
        return self.diffusivity_m2s


@dataclass(frozen=True)
class SearchConfig(_Section):
    """Search days, fleet, daily window and the search plane."""

    SECTION: ClassVar[str] = "search"
    days: tuple[np.datetime64, ...] = setting(
        MISSING, _List(_Date(), "a list of TOML dates such as [2014-03-28, 2014-03-29]"), _ascending_days,
        "date (UTC)", "search days (00:00 UTC), strictly ascending",
    )
    aircraft: tuple[int, ...] = setting(
        MISSING, _List(_Int(), "a list of integers"), _aircraft_counts, "aircraft", "aircraft each search day"
    )
    window_start_utc: str = setting("14:00", _HHMM(), None, "HH:MM UTC", "daily search window opens")
    window_end_utc: str = setting("17:00", _HHMM(), None, "HH:MM UTC", "daily search window closes, same day")
    speed_kmh: float = setting(380.0, _Float(), _positive, "km/h", "constant speed of every aircraft")
    aircraft_speeds_kmh: tuple[float, ...] = setting(
        (), _List(_Float(), "a list of numbers"), _speeds, "km/h",
        "per-aircraft speeds by aircraft index (empty: all fly speed_kmh)",
    )
    step_s: float = setting(10.0, _Float(), _positive, "s", "search time step")
    target_keyframe_s: float = setting(
        600.0, _Float(), _non_negative, "s",
        "targets drift by one RK4 step per this interval in a window, linear in time between (0: every step)",
    )
    delays_days: tuple[int, ...] = setting(
        (0,), _List(_Int(), "a list of integers"), _delays, "d", "whole-search offsets: one run per delay"
    )
    grid_cells: int = setting(
        512, _Int(), _int_at_least(16), "cells", "grid cells along the longer side of the search domain"
    )
    domain_margin_km: float = setting(100.0, _Float(), _non_negative, "km", "search domain margin around p")
    strategies: tuple[str, ...] = setting(
        STRATEGIES, _List(_Choice(registry.names), lambda: "a list of strategies from: " + ", ".join(registry.names())),
        _strategy_list, "-", "search strategies compared",
    )
    agent_start: str = setting(
        "density", _Choice(AGENT_STARTS), None, "-", "agents start drawn from p ('density') or 'uniform'"
    )

    @property
    def speed_ms(self) -> float:
        """Aircraft speed in m/s."""
        return self.speed_kmh / 3.6

    @property
    def window_start_s(self) -> float:
        """Window opening, seconds after 00:00 UTC."""
        return _hhmm_s(self.window_start_utc)

    @property
    def window_end_s(self) -> float:
        """Window closing, seconds after 00:00 UTC."""
        return _hhmm_s(self.window_end_utc)

    @property
    def window_s(self) -> float:
        """Length of one daily window in seconds."""
        return self.window_end_s - self.window_start_s

    def windows(self, delay_days: int = 0) -> list[tuple[np.datetime64, np.datetime64, int]]:
        """The daily search windows, all days shifted by ``delay_days``.

        Parameters
        ----------
        delay_days : int
            Whole days added to every search day (d), e.g. one of ``delays_days``.

        Returns
        -------
        list of (start, end, aircraft)
            ``numpy.datetime64[ns]`` (UTC) and the number of aircraft that day (days with 0
            aircraft are kept, so the list lines up with ``days``).
        """
        shift = np.timedelta64(int(delay_days), "D")
        t0 = np.timedelta64(int(round(self.window_start_s)), "s")
        t1 = np.timedelta64(int(round(self.window_end_s)), "s")
        return [
            ((d + shift + t0).astype("datetime64[ns]"), (d + shift + t1).astype("datetime64[ns]"), int(n))
            for d, n in zip(self.days, self.aircraft, strict=True)
        ]


def _hhmm_s(s: str) -> float:
    h, m = s.split(":")
    return 3600.0 * int(h) + 60.0 * int(m)


@dataclass(frozen=True)
class SensorConfig(_Section):
    """Detection model: P = 1 - exp(-t_in / T) within radius r."""

    SECTION: ClassVar[str] = "sensor"
    radius_m: float = setting(1500.0, _Float(), _positive, "m", "detection radius r around an aircraft")
    detection_time_s: float = setting(2.0, _Float(), _positive, "s", "expected detection time T")


@dataclass(frozen=True)
class TargetsConfig(_Section):
    """Monte-Carlo targets."""

    SECTION: ClassVar[str] = "targets"
    count: int = setting(
        1000, _Int(), _int_at_least(1), "targets", "targets per realization, uniform in the splash polygon"
    )
    leeway_class: str | None = setting(
        None, _Choice(_leeway_classes), None, "-", "leeway class of the drifting object (needs [wind]); unset: none"
    )
    windage: float | None = setting(
        None, _Float(), _fraction_of_wind, "1", "or a simple windage: fraction of the 10 m wind, downwind"
    )


@dataclass(frozen=True)
class EnsembleConfig(_Section):
    """The Monte-Carlo ensemble."""

    SECTION: ClassVar[str] = "ensemble"
    realizations: int = setting(100, _Int(), _int_at_least(1), "runs", "realizations (targets, agent starts)")
    seed: int = setting(20140308, _Int(), _int_at_least(0), "-", "run seed; realization seeds derive from it")
    batch: int = setting(0, _Int(), _int_at_least(0), "runs", "realizations per batch (0 = all at once)")


@dataclass(frozen=True)
class SteeringConfig(_Section):
    """Spectral steering of mDSMC / DSMC agents (defaults are mDSMC's; see ``STEERING_DEFAULTS``)."""

    SECTION: ClassVar[str] = "mdsmc"
    beta: float = setting(-0.5, _Float(), _negative, "1", "Sobolev index of Lambda_k = (1 + |k|^2)^beta")
    wavenumber_length_m: float = setting(
        0.0, _Float(), _non_negative, "m", "length |k| is measured in (0 = domain units, integer k)"
    )
    sigma_m: float = setting(3000.0, _Float(), _positive, "m", "RBF scale of the coverage footprint")
    coverage_units: str = setting(
        "calibrated", _Choice(COVERAGE_UNITS), None, "-", "how coverage is scaled against ln p - alpha"
    )
    koopman_window_s: float = setting(
        3600.0, _Float(), _positive, "s", "Delta t of the Koopman balance, eq. 8 (mdsmc only)"
    )
    potential_update_s: float = setting(20.0, _Float(), _positive, "s", "interval between updates of u")
    potential_full_s: float = setting(
        0.0, _Float(), _non_negative, "s",
        "interval between full transforms of u, refreshes near each aircraft between (0: all full; the CPU only)"
    )
    potential_halo_cells: int = setting(
        16, _Int(), _int_at_least(1), "cells", "how far around an aircraft a refresh takes the mismatch's change in"
    )
    potential_full_on_change: bool = setting(
        True, _Bool(), None, "-",
        "a full transform also when the density or coverage grid is remade (false: the refreshes take it in)"
    )
    potential_cells: int = setting(
        0, _Int(), _non_negative, "cells",
        "cells along the long side of the grid the potential is solved on (0 = the search grid)"
    )

    @classmethod
    def defaults(cls, section: str) -> SteeringConfig:
        """The default settings of ``section`` ("mdsmc" or "dsmc")."""
        return cls(**STEERING_DEFAULTS.get(section, {}))


#: Per-section default overrides of SteeringConfig (the paper: beta = -3/2 for DSMC).
STEERING_DEFAULTS = {"mdsmc": {}, "dsmc": {"beta": -1.5, "wavenumber_length_m": 0.0}}


@dataclass(frozen=True)
class CoverageConfig(_Section):
    """The drifting coverage."""

    SECTION: ClassVar[str] = "coverage"
    remap_s: float = setting(3600.0, _Float(), _positive, "s", "interval of coverage drift and grid rebuild")
    night_dt_s: float = setting(
        0.0, _Float(), _non_negative, "s",
        "RK4 step of the coverage samples' night drift, the night at once (>= drift.dt_s; 0: the tracers' step)")


@dataclass(frozen=True)
class LawnmowerConfig(_Section):
    """Parallel-sweep plans."""

    SECTION: ClassVar[str] = "lawnmower"
    spacing_m: float = setting(
        0.0, _Float(), _non_negative, "m", "track spacing (0 = the window's flight time covers the polygon)"
    )
    move_with_current: bool = setting(False, _Bool(), None, "-", "whether the plan drifts with the current")
    matched_posterior: bool = setting(
        True, _Bool(), None, "-", "lawnmower-matched plans on p * exp(-coverage of its own earlier tracks)"
    )


@dataclass(frozen=True)
class ReportedArea(_Section):
    """One published (or reconstructed) search area of one day: lawnmower scenario 1."""

    SECTION: ClassVar[str] = "reported_areas"
    day: np.datetime64 = setting(MISSING, _Date(), None, "date (UTC)", "the search day (one of search.days)")
    polygon: tuple[tuple[float, float], ...] = setting(
        MISSING, _Polygon(), _valid_polygon, "deg E, deg N", "the area searched that day"
    )
    source: str = setting(MISSING, _Str(), _non_empty, "-", "citation of the area (grade, or 'assumption')")


def _longitude(v):
    """in [-180, 360]"""
    return None if -180.0 <= v <= 360.0 else "a longitude in [-180, 360] degrees east"


def _latitude(v):
    """in [-90, 90]"""
    return None if -90.0 <= v <= 90.0 else "a latitude in [-90, 90] degrees north"


def _bearing(v):
    """in [0, 360)"""
    return None if 0.0 <= v < 360.0 else "a bearing in [0, 360) degrees clockwise from north"


def _sensor_laws() -> tuple[str, ...]:
    from tisearch.search.sensors import LAWS

    return LAWS


def _object_classes() -> tuple[str, ...]:
    from tisearch.search.sensors import tables

    return tables.object_classes()


def _weathers() -> tuple[str, ...]:
    from tisearch.search.sensors import tables

    return tables.WEATHER


def _table_altitude(v):
    """within the IAMSAR visual table's altitudes (300 .. 3000 ft)"""
    from tisearch.search.sensors import tables

    alts = tables.sweep_table()[1]
    return None if alts[0] <= v <= alts[-1] else f"an altitude in the table's {alts[0]:g} .. {alts[-1]:g} ft"


def _table_visibility(v):
    """within the IAMSAR visual table's visibilities (1 .. 30 NM)"""
    from tisearch.search.sensors import tables

    vis = tables.sweep_table()[2]
    return None if vis[0] <= v <= vis[-1] else f"a visibility in the table's {vis[0]:g} .. {vis[-1]:g} NM"


@dataclass(frozen=True)
class AircraftGroup(_Section):
    """One group of like aircraft at one base (``[[aircraft]]``): the fleet as a coordinator knows it.

    Without groups the paper's fleet flies: ``search.aircraft`` aircraft at ``search.speed_kmh`` on
    station for the whole daily window. With groups, aircraft are numbered in the order the groups
    are declared, each day's ``search.aircraft`` first ones fly, and each is on station from the
    window's opening for its endurance less the out-and-back transit (:mod:`tisearch.config.fleet`),
    or over the group's own window when it gives one.
    """

    SECTION: ClassVar[str] = "aircraft"
    name: str = setting(MISSING, _Str(), _non_empty, "-", "the group (aircraft type, unit), e.g. 'P-8A'")
    base_lon_deg: float = setting(MISSING, _Float(), _longitude, "deg E", "base (airfield) longitude")
    base_lat_deg: float = setting(MISSING, _Float(), _latitude, "deg N", "base (airfield) latitude")
    cruise_speed_kmh: float = setting(MISSING, _Float(), _positive, "km/h", "transit speed, base to search area")
    search_speed_kmh: float = setting(MISSING, _Float(), _positive, "km/h", "speed on station (searching)")
    endurance_h: float = setting(MISSING, _Float(), _positive, "h", "flight time, take-off to landing")
    reserve_h: float = setting(0.0, _Float(), _non_negative, "h", "fuel reserve kept beyond the sortie")
    count: int = setting(1, _Int(), _int_at_least(1), "aircraft", "aircraft in the group")
    window_start_utc: str | None = setting(
        None, _HHMM(), None, "HH:MM UTC", "on station from (with window_end_utc; unset: from the transit)"
    )
    window_end_utc: str | None = setting(None, _HHMM(), None, "HH:MM UTC", "on station until, the same day")
    sensor: str = setting("paper-exposure", _Choice(_sensor_laws), None, "-",
                          "lateral range law of the group's sensor (tisearch.search.sensors)")
    sweep_width_m: float | None = setting(None, _Float(), _positive, "m",
                                          "sweep width of a 'definite-range' or 'inverse-cube' sensor")
    object_class: str | None = setting(None, _Choice(_object_classes), None, "-",
                                       "the searched object's class in the IAMSAR tables ('visual-table')")
    altitude_ft: float | None = setting(None, _Float(), _table_altitude, "ft", "search altitude ('visual-table')")
    visibility_nm: float | None = setting(None, _Float(), _table_visibility, "NM",
                                          "meteorological visibility ('visual-table')")
    weather: str = setting("light", _Choice(_weathers), None, "-",
                           "weather correction of the table's sweep width ('visual-table')")
    fatigue: bool = setting(False, _Bool(), None, "-", "the crew's fatigue correction, 0.9 ('visual-table')")
    pattern: str | None = setting(None, _Choice(("ps", "cs", "ss", "vs", "ts")), None, "-",
                                  "the group's pattern in 'patterns-mixed'; unset: the one its sub-area suits")
    csp_lon_deg: float | None = setting(None, _Float(), _longitude, "deg E",
                                        "commence search point of the group's patterns (with csp_lat_deg)")
    csp_lat_deg: float | None = setting(None, _Float(), _latitude, "deg N",
                                        "commence search point latitude (with csp_lon_deg)")
    spacing_nm: float | None = setting(None, _Float(), _positive, "NM",
                                       "track spacing of the group's patterns; unset: from its sub-area and flight")
    orientation_deg: float | None = setting(None, _Float(), _bearing, "deg",
                                            "bearing of the group's pattern: PS, TS legs, CS advance, SS, VS first leg")
    leg_nm: float | None = setting(None, _Float(), _positive, "NM",
                                   "leg of the group's PS, CS legs and TS track; unset: its sub-area's")


def _check_sensors(s) -> None:
    """InputError naming ``aircraft[i].<key>`` when a group's sensor keys give no sensor (a law without its
    sweep width, a table sensor without its object, altitude or visibility) or the groups' laws differ."""
    from tisearch.search.sensors import fleet_sensors

    fleet_sensors(s.aircraft, s.sensor.radius_m, s.sensor.detection_time_s, s.path)


def _existing_source(v):
    """'synthetic', or paths and globs that each name a file"""
    items = [v] if isinstance(v, str) else list(v)
    if items == ["synthetic"]:
        return None
    missing = [p for p in items if not glob.glob(p)]
    return ("an existing NetCDF file (or a glob matching one)", repr(missing[0])) if missing else None


def _east_north(v):
    """two numbers: [east, north]"""
    return None if len(v) == 2 else "[east, north] (two numbers)"


@dataclass(frozen=True)
class ForcingTable(_Section):
    """One member of a forcing ensemble (``[[forcing]]``): its currents, wind, weight and perturbation.

    With ``[[forcing]]`` the members replace ``currents.source`` and ``wind.source``; the other
    ``[currents]`` keys apply to every member. Tracers and targets are shared among the members by
    weight (:mod:`tisearch.search.forcing`).
    """

    SECTION: ClassVar[str] = "forcing"
    source: str | tuple[str, ...] = setting(
        MISSING, _Source(), _existing_source, "-",
        "the member's currents: 'synthetic', a NetCDF path, a glob, or a list of paths",
    )
    wind: str | tuple[str, ...] | None = setting(
        None, _Source(), _existing_source, "-", "the member's 10 m wind, the same forms; unset: no wind"
    )
    weight: float = setting(1.0, _Float(), _positive, "1", "the member's share of tracers and targets (normalised)")
    scale: float = setting(1.0, _Float(), _positive, "1", "factor on the member's current velocities")
    offset_ms: tuple[float, ...] = setting(
        (0.0, 0.0), _List(_Float(), "a list of numbers"), _east_north, "m/s",
        "[east, north] added to the member's current velocities (sea nodes)",
    )


_SECTIONS: dict[str, type] = {
    "currents": CurrentsConfig,
    "wind": WindConfig,
    "splash": SplashConfig,
    "drift": DriftConfig,
    "search": SearchConfig,
    "sensor": SensorConfig,
    "targets": TargetsConfig,
    "ensemble": EnsembleConfig,
    "mdsmc": SteeringConfig,
    "dsmc": SteeringConfig,
    "coverage": CoverageConfig,
    "lawnmower": LawnmowerConfig,
}
_REQUIRED_SECTIONS = ("splash", "search")
_TOP_KEYS = ("name", "description") + tuple(_SECTIONS) + ("reported_areas", "aircraft", "hypotheses", "forcing")
_TOP_DOCS = {
    "name": "scenario name (output names carry it)",
    "description": "one line about the scenario",
}


@dataclass(frozen=True)
class Scenario:
    """A fully resolved, validated scenario.

    ``path`` is the file it came from (used in error messages); it takes no part in equality,
    so a scenario equals itself loaded back from :func:`to_toml`.
    """

    name: str
    description: str
    path: str = field(compare=False)
    currents: CurrentsConfig
    wind: WindConfig
    splash: SplashConfig
    drift: DriftConfig
    search: SearchConfig
    sensor: SensorConfig
    targets: TargetsConfig
    ensemble: EnsembleConfig
    mdsmc: SteeringConfig
    dsmc: SteeringConfig
    coverage: CoverageConfig
    lawnmower: LawnmowerConfig
    reported_areas: tuple[ReportedArea, ...]
    aircraft: tuple[AircraftGroup, ...] = ()  # [[aircraft]]: bases and endurance; () the paper's fleet
    hypotheses: tuple[Hypothesis, ...] = ()  # [[hypotheses]]: the mixture prior; () the splash polygon
    forcing: tuple[ForcingTable, ...] = ()  # [[forcing]]: a forcing ensemble; () [currents] and [wind] alone

    def __post_init__(self):
        object.__setattr__(self, "path", str(self.path))
        for key in ("reported_areas", "aircraft", "hypotheses", "forcing"):
            if isinstance(getattr(self, key), (list, tuple)):
                object.__setattr__(self, key, tuple(getattr(self, key)))
        validate(self)

    def fleet(self) -> list:
        """One :class:`tisearch.config.fleet.Sortie` per aircraft of ``[[aircraft]]`` (empty without)."""
        from tisearch.config import fleet

        return fleet.sorties(self.aircraft, self.splash.polygon, self.search.window_start_utc)

    def windows(self, delay_days: int = 0) -> list[tuple[np.datetime64, np.datetime64, int]]:
        """The daily search windows the engine runs (as ``search.windows``); with ``[[aircraft]]`` each
        day's window holds every aircraft's time on station (:func:`tisearch.config.fleet.day_span`)."""
        wins = self.search.windows(delay_days)
        if not self.aircraft:
            return wins
        from tisearch.config import fleet

        t0, t1 = fleet.day_span(self.fleet())
        day = [np.datetime64(a, "D").astype("datetime64[ns]") for a, _, _ in wins]
        return [(d + np.timedelta64(int(round(t0)), "s"), d + np.timedelta64(int(round(t1)), "s"), n)
                for d, (_, _, n) in zip(day, wins, strict=True)]

    def all_polygons_lonlat(self) -> list[tuple[tuple[float, float], ...]]:
        """The splash polygon, then every reported area's polygon (for domain and currents boxes)."""
        return [self.splash.polygon] + [r.polygon for r in self.reported_areas]

    def reported_on(self, day) -> tuple[tuple[tuple[float, float], ...], ...]:
        """Polygons of the reported areas of one search day (a date or datetime64, time ignored)."""
        d = np.datetime64(day, "D")
        return tuple(r.polygon for r in self.reported_areas if r.day.astype("datetime64[D]") == d)


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------
def _check_fields(obj, prefix: str, file: str) -> None:
    for f in _specs(obj):
        check = f.metadata["check"]
        v = getattr(obj, f.name)
        if check is None or v is None:
            continue
        res = check(v)
        if res is None:
            continue
        expected, got = res if isinstance(res, tuple) else (res, _fmt_got(v))
        raise InputError(file, f"{prefix}.{f.name}", expected, got)


def validate(s: Scenario) -> None:
    """Check every bound and every rule that spans sections; raise InputError on the first fault.

    Called by ``Scenario.__post_init__``, so every Scenario that exists has passed it.
    """
    _validate_types(s)
    _validate_search_days(s)
    if s.aircraft:
        _validate_fleet(s)
    first_open = _validate_first_window(s)
    if s.currents.synthetic_convergence != 1.0 and s.currents.source != "synthetic":
        raise InputError(s.path, "currents.synthetic_convergence", "1 unless currents.source is 'synthetic'",
                         _fmt_got(s.currents.synthetic_convergence))
    _validate_hypotheses(s, first_open)
    _validate_drift(s)
    _validate_targets(s)
    _validate_reported_areas(s)


def _validate_types(s: Scenario) -> None:
    """Name and description are strings, the name a valid one; each section, reported area and aircraft
    group is of its class and its fields within their bounds."""
    file = s.path
    for key in ("name", "description"):
        if not isinstance(getattr(s, key), str):
            raise InputError(file, key, "a string", _fmt_got(getattr(s, key)))
    if _valid_name(s.name):
        raise InputError(file, "name", _valid_name(s.name), _fmt_got(s.name))
    for name, cls in _SECTIONS.items():
        sec = getattr(s, name)
        if not isinstance(sec, cls):
            raise InputError(file, name, f"a {cls.__name__}", type(sec).__name__)
        _check_fields(sec, name, file)
    for i, ra in enumerate(s.reported_areas):
        if not isinstance(ra, ReportedArea):
            raise InputError(file, f"reported_areas[{i}]", "a ReportedArea", type(ra).__name__)
        _check_fields(ra, f"reported_areas[{i}]", file)
    for i, g in enumerate(s.aircraft):
        if not isinstance(g, AircraftGroup):
            raise InputError(file, f"aircraft[{i}]", "an AircraftGroup", type(g).__name__)
        _check_fields(g, f"aircraft[{i}]", file)
    for i, f in enumerate(s.forcing):
        if not isinstance(f, ForcingTable):
            raise InputError(file, f"forcing[{i}]", "a ForcingTable", type(f).__name__)
        _check_fields(f, f"forcing[{i}]", file)


def _validate_search_days(s: Scenario) -> None:
    """The search's aircraft speeds (km/h) and counts per day, its daily window (UTC) and its first day
    on or after the splash date."""
    file = s.path
    se, sp = s.search, s.splash
    if se.aircraft_speeds_kmh and len(se.aircraft_speeds_kmh) < max(se.aircraft):
        raise InputError(
            file, "search.aircraft_speeds_kmh", f"one speed for each of the {max(se.aircraft)} aircraft (or none)",
            f"{len(se.aircraft_speeds_kmh)} speed(s)",
        )
    if len(se.aircraft) != len(se.days):
        raise InputError(
            file, "search.aircraft", f"one count per day in search.days ({len(se.days)} days)",
            f"{len(se.aircraft)} count(s)",
        )
    if sum(se.aircraft) == 0:
        raise InputError(
            file, "search.aircraft", "at least one day with aircraft >= 1", _fmt_got(se.aircraft)
        )
    if se.window_end_s <= se.window_start_s:
        raise InputError(
            file, "search.window_end_utc", f"a time after search.window_start_utc ({se.window_start_utc})",
            _fmt_got(se.window_end_utc),
        )
    splash_day = sp.time.astype("datetime64[D]")
    if se.days[0] < splash_day:
        raise InputError(
            file, "search.days", f"dates on or after the splash date {_iso_date(splash_day)}",
            _iso_date(se.days[0]),
        )


def _validate_first_window(s: Scenario):
    """The first search window (at the shortest delay, days) opens after the splash; returns its opening
    (datetime64)."""
    file, se, sp = s.path, s.search, s.splash
    first_open = s.windows(min(se.delays_days))[0][0]
    if first_open < sp.time:
        raise InputError(
            file, "search.window_start_utc",
            f"a first search window opening after splash.time {_iso_utc(sp.time)}",
            f"a first window at {_iso_utc(first_open)}",
        )
    return first_open


def _validate_hypotheses(s: Scenario, first_open) -> None:
    """Each hypothesis in itself, and its times against the splash and the first window's opening."""
    file, sp = s.path, s.splash
    from tisearch.config import hypotheses

    hypotheses.check_all(s.hypotheses, sp.time, file, s.wind.source)
    from tisearch.config.sightings import check_times

    check_times(s.hypotheses, hypotheses.window, sp.time, first_open, file)


def _validate_drift(s: Scenario) -> None:
    """One diffusivity: diffusivity_m2s, diffusivity_schedule or diffusivity_from, and a schedule's walk needs a
    fixed-step method."""
    d = s.drift
    given = [k for k, on in (("diffusivity_m2s", d.diffusivity_m2s > 0), ("diffusivity_schedule",
             bool(d.diffusivity_schedule)), ("diffusivity_from", d.diffusivity_from is not None)) if on]
    if len(given) > 1:
        raise InputError(s.path, f"drift.{given[1]}", f"one diffusivity: drift.{given[0]} is given", "both")
    if len(given) == 1 and d.method == "rk45" and given[0] != "diffusivity_m2s":
        raise InputError(s.path, "drift.method", f"euler or rk4 with drift.{given[0]} (a random walk)", "rk45")


def _validate_targets(s: Scenario) -> None:
    """Targets drift with a leeway class or a windage, not both, and either needs a [wind] source."""
    file = s.path
    tg = s.targets
    if tg.leeway_class is not None and tg.windage is not None:
        raise InputError(file, "targets.windage", "either targets.leeway_class or targets.windage, not both",
                         "both")
    if (tg.leeway_class is not None or tg.windage is not None) and s.wind.source is None:
        raise InputError(file, "wind.source", "a [wind] source for targets.leeway_class / targets.windage",
                         "none")


def _validate_reported_areas(s: Scenario) -> None:
    """Each reported area is on a search day; 'lawnmower-reported' needs one for every day with aircraft."""
    file, se = s.path, s.search
    days = set(se.days)
    for i, ra in enumerate(s.reported_areas):
        if ra.day not in days:
            raise InputError(
                file, f"reported_areas[{i}].day",
                "one of search.days (" + ", ".join(_iso_date(d) for d in se.days) + ")", _iso_date(ra.day),
            )
    if "lawnmower-reported" in se.strategies:
        have = {ra.day for ra in s.reported_areas}
        for d, n in zip(se.days, se.aircraft, strict=True):
            if n > 0 and d not in have:
                raise InputError(
                    file, "search.strategies",
                    "a [[reported_areas]] entry for every search day when 'lawnmower-reported' is used",
                    f"none for {_iso_date(d)}",
                )


def _validate_fleet(s: Scenario) -> None:
    from tisearch.config import fleet

    file, se = s.path, s.search
    if se.aircraft_speeds_kmh:
        raise InputError(file, "search.aircraft_speeds_kmh", "no per-aircraft speeds when [[aircraft]] gives "
                         "them (search_speed_kmh)", _fmt_got(se.aircraft_speeds_kmh))
    sorties = fleet.check_fleet(s.aircraft, s.splash.polygon, se.window_start_utc, file)
    _check_sensors(s)
    if max(se.aircraft) > len(sorties):
        raise InputError(file, "search.aircraft", f"at most the {len(sorties)} aircraft of the [[aircraft]] "
                         "groups each day", _fmt_got(se.aircraft))
    if s.currents.source == "synthetic":
        from tisearch.ocean.synth import DEFAULT_BOX

        lo0, lo1, la0, la1 = DEFAULT_BOX
        for i, g in enumerate(s.aircraft):
            if lo0 <= g.base_lon_deg % 360.0 <= lo1 and la0 <= g.base_lat_deg <= la1:
                raise InputError(file, f"aircraft[{i}].base_lon_deg", "a base on land (an airfield): the "
                                 f"embedded ocean is open water over lon {lo0:g}..{lo1:g}, lat {la0:g}..{la1:g}",
                                 f"({g.base_lon_deg:g}, {g.base_lat_deg:g})")
    t0, t1 = fleet.day_span(sorties)
    if len(se.days) > 1 and t1 - t0 > min(np.diff(np.asarray(se.days, "datetime64[s]")).astype(float)):
        raise InputError(file, "aircraft", "times on station that leave each day's window before the next "
                         "search day's", f"{(t1 - t0) / 3600:.2f} h")


# --------------------------------------------------------------------------------------------
# Building from a TOML-like dict
# --------------------------------------------------------------------------------------------
def _read_polygon_csv(path: str, file: str) -> tuple[tuple[float, float], ...]:
    if not os.path.isfile(path):
        raise InputError(
            file, "splash.polygon_csv", "an existing CSV file with columns lat_deg, lon_deg", path
        )
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            cols = reader.fieldnames or []
            if "lat_deg" not in cols or "lon_deg" not in cols:
                raise InputError(path, "columns", "columns lat_deg and lon_deg", ", ".join(cols) or "none")
            pts = []
            for i, row in enumerate(reader, start=2):
                try:
                    pts.append([float(row["lon_deg"]), float(row["lat_deg"])])
                except (TypeError, ValueError):
                    raise InputError(
                        path, f"line {i}", "numbers in lat_deg and lon_deg", _fmt_got(list(row.values()))
                    ) from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(path, "splash.polygon_csv", "a readable CSV file", str(e)) from None
    return tuple(pts)


def _coerce_field(f, value, file: str, key: str, base_dir: Path | None):
    try:
        return f.metadata["kind"].coerce(value, base_dir)
    except _Bad as e:  # an array of tables' item names its own key and value (config.sightings.ItemBad)
        got = e.got if hasattr(e, "got") else _fmt_got(value)
        raise InputError(file, key + getattr(e, "suffix", ""), e.expected, got) from None


def _section(cls, name: str, table, file: str, base_dir: Path | None, defaults: dict | None = None):
    if not isinstance(table, dict):
        raise InputError(file, name, f"a table [{name.split('[')[0]}]", _fmt_got(table))
    specs = {f.name: f for f in _specs(cls)}
    for key in table:
        if key not in specs:
            raise InputError(
                file, f"{name}.{key}", "one of the known keys: " + ", ".join(specs), _fmt_got(key)
            )
    kwargs = {}
    for key, f in specs.items():
        if key in table:
            kwargs[key] = _coerce_field(f, table[key], file, f"{name}.{key}", base_dir)
        elif defaults and key in defaults:
            kwargs[key] = defaults[key]
        elif f.default is MISSING:
            raise InputError(file, f"{name}.{key}", f.metadata["kind"].expected + " (required)", "nothing")
    return cls(**kwargs)


def _build(raw: dict, file: str, base_dir: Path | None) -> Scenario:
    for key in raw:
        if key not in _TOP_KEYS:
            raise InputError(file, key, "one of the known keys: " + ", ".join(_TOP_KEYS + ("extends",)),
                             _fmt_got(key))
    if "name" not in raw:
        raise InputError(file, "name", "a string (required)", "nothing")
    top = {}
    for key in ("name", "description"):
        v = raw.get(key, "")
        if not isinstance(v, str):
            raise InputError(file, key, "a string", _fmt_got(v))
        top[key] = v
    for name in _REQUIRED_SECTIONS:
        if name not in raw:
            raise InputError(file, name, f"a [{name}] table (required)", "nothing")

    hyps = _hypotheses(raw.get("hypotheses", []), file, base_dir)
    splash = raw["splash"]
    if isinstance(splash, dict) and hyps and "polygon" not in splash and "polygon_csv" not in splash:
        from tisearch.config import hypotheses

        t = _coerce_field(next(f for f in _specs(SplashConfig) if f.name == "time"), splash.get("time"), file,
                          "splash.time", base_dir) if "time" in splash else None
        if t is None:
            raise InputError(file, "splash.time", _DateTime.expected + " (required)", "nothing")
        splash = dict(splash, polygon=hypotheses.support_polygon(hyps, t))
    if isinstance(splash, dict) and "polygon_csv" in splash:
        if "polygon" in splash:
            raise InputError(
                file, "splash.polygon_csv", "exactly one of splash.polygon and splash.polygon_csv", "both"
            )
        csv_path = _coerce_field(
            next(f for f in _specs(SplashConfig) if f.name == "polygon_csv"),
            splash["polygon_csv"], file, "splash.polygon_csv", base_dir,
        )
        splash = dict(splash, polygon_csv=csv_path, polygon=_read_polygon_csv(csv_path, file))
    elif isinstance(splash, dict) and "polygon" not in splash:
        raise InputError(
            file, "splash.polygon", "a list of [lon, lat] pairs, or splash.polygon_csv (one is required)",
            "nothing",
        )

    sections = {}
    for name, cls in _SECTIONS.items():
        table = splash if name == "splash" else raw.get(name, {})
        sections[name] = _section(cls, name, table, file, base_dir, STEERING_DEFAULTS.get(name))

    areas = raw.get("reported_areas", [])
    if not isinstance(areas, (list, tuple)):
        raise InputError(file, "reported_areas", "an array of tables [[reported_areas]]", _fmt_got(areas))
    reported = []
    for i, t in enumerate(areas):
        if isinstance(t, ReportedArea):
            t = {f.name: getattr(t, f.name) for f in _specs(ReportedArea)}
        reported.append(_section(ReportedArea, f"reported_areas[{i}]", t, file, base_dir))
    groups = raw.get("aircraft", [])
    if not isinstance(groups, (list, tuple)):
        raise InputError(file, "aircraft", "an array of tables [[aircraft]]", _fmt_got(groups))
    fleet = []
    for i, t in enumerate(groups):
        if isinstance(t, AircraftGroup):
            t = {f.name: getattr(t, f.name) for f in _specs(AircraftGroup) if getattr(t, f.name) is not None}
        fleet.append(_section(AircraftGroup, f"aircraft[{i}]", t, file, base_dir))
    members = raw.get("forcing", [])
    if not isinstance(members, (list, tuple)):
        raise InputError(file, "forcing", "an array of tables [[forcing]]", _fmt_got(members))
    forcing = []
    for i, t in enumerate(members):
        if isinstance(t, ForcingTable):
            t = {f.name: getattr(t, f.name) for f in _specs(ForcingTable) if getattr(t, f.name) is not None}
        forcing.append(_section(ForcingTable, f"forcing[{i}]", t, file, base_dir))
    return Scenario(path=file, reported_areas=tuple(reported), aircraft=tuple(fleet), hypotheses=hyps, **top,
                    forcing=tuple(forcing), **sections)


def _hypotheses(tables, file: str, base_dir: Path | None) -> tuple[Hypothesis, ...]:
    """The ``[[hypotheses]]`` tables as Hypothesis sections, each checked on its own (kind, keys, bounds)."""
    from tisearch.config import hypotheses

    if not isinstance(tables, (list, tuple)):
        raise InputError(file, "hypotheses", "an array of tables [[hypotheses]]", _fmt_got(tables))
    out = []
    for i, t in enumerate(tables):
        if isinstance(t, Hypothesis):
            t = {f.name: getattr(t, f.name) for f in _specs(Hypothesis) if getattr(t, f.name) is not None}
        h = _section(Hypothesis, f"hypotheses[{i}]", t, file, base_dir)
        hypotheses.check_alone(h, i, file)
        out.append(h)
    return tuple(out)


def _parse(data: bytes, file: str) -> dict:
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise InputError(file, "toml", "valid TOML (UTF-8 text)", str(e)) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(file, "toml", "valid TOML", str(e)) from None


# --------------------------------------------------------------------------------------------
# Inheritance: ``extends = "<shipped name or path>"``
# --------------------------------------------------------------------------------------------
_EXTENDS_EXPECTED = ("a shipped scenario (" + ", ".join(SHIPPED) + ") or the path of a .toml file, relative to "
                     "the extending file")


def _identity(file: str) -> str:
    return os.path.realpath(file) if os.path.isfile(file) else file


def _parent_source(ref, file: str, base_dir: Path | None) -> tuple[bytes, str, Path | None]:
    """(data, file, base folder) of the scenario that ``extends = ref`` in ``file`` names."""
    if not isinstance(ref, str) or not ref.strip():
        raise InputError(file, "extends", _EXTENDS_EXPECTED, _fmt_got(ref))
    if ref in SHIPPED:
        res = _shipped_resource(ref)
        pfile = str(res)
        try:
            data = res.read_bytes()
        except OSError as e:
            raise InputError(file, "extends", "a readable shipped scenario file", f"{ref!r} ({e})") from None
        return data, pfile, Path(pfile).parent if os.path.isfile(pfile) else None
    p = Path(os.path.expanduser(ref))
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.is_file():
        raise InputError(file, "extends", _EXTENDS_EXPECTED, f"{ref!r} (no such file: {p})")
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(file, "extends", "a readable scenario file", f"{ref!r} ({e})") from None
    return data, str(p), p.resolve().parent


def _anchor_paths(raw: dict, file: str, base_dir: Path | None) -> dict:
    """``raw`` with its relative paths (currents, wind, polygon CSV) made absolute against ``base_dir``,
    so that a parent's paths keep meaning what they meant in the parent's own folder."""
    if base_dir is None:
        return raw
    out = dict(raw)
    for name, cls in _SECTIONS.items():
        table = raw.get(name)
        if not isinstance(table, dict):
            continue
        specs = {f.name: f for f in _specs(cls)}
        out[name] = {k: (_coerce_field(specs[k], v, file, f"{name}.{k}", base_dir)
                         if k in specs and isinstance(specs[k].metadata["kind"], (_Source, _PathStr)) else v)
                     for k, v in table.items()}
    return out


def _merge(parent: dict, child: dict) -> dict:
    """``child`` over ``parent``: tables merge key by key (deeply), every other value (lists included) replaces.

    A child's splash polygon, given either way (``polygon`` or ``polygon_csv``), replaces the parent's.
    """
    out = dict(parent)
    for key, value in child.items():
        base = out.get(key)
        if isinstance(value, dict) and isinstance(base, dict):
            if key == "splash" and ("polygon" in value or "polygon_csv" in value):
                base = {k: v for k, v in base.items() if k not in ("polygon", "polygon_csv")}
            out[key] = _merge(base, value)
        else:
            out[key] = value
    return out


def _resolve_extends(raw: dict, file: str, base_dir: Path | None, chain: tuple[str, ...]) -> dict:
    """``raw`` merged over the scenario it ``extends`` (and that one's own parent, and so on).

    ``chain`` holds the identities of the files already on the way (the extending ones), so that a cycle
    is an error naming the file whose ``extends`` closes it.
    """
    if "extends" not in raw:
        return raw
    data, pfile, pbase = _parent_source(raw["extends"], file, base_dir)
    if _identity(pfile) in chain:
        raise InputError(file, "extends", "a chain of scenarios without a cycle",
                         f"{raw['extends']!r}, which extends this file again")
    parent = _resolve_extends(_parse(data, pfile), pfile, pbase, chain + (_identity(pfile),))
    child = {k: v for k, v in raw.items() if k != "extends"}
    return _merge(_anchor_paths(parent, pfile, pbase), child)


def _loads(data: bytes, file: str, base_dir: Path | None) -> Scenario:
    raw = _parse(data, file)
    try:
        return _build(_resolve_extends(raw, file, base_dir, (_identity(file),)), file, base_dir)
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - a bad file must never surface as a traceback
        raise InputError(file, "toml", "a valid scenario", f"{type(e).__name__}: {e}") from e


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------
def _shipped_resource(name: str):
    return importlib.resources.files("tisearch.scenarios").joinpath(f"{name}.toml")


def load_scenario(name_or_path) -> Scenario:
    """Load a shipped scenario by name (see ``SHIPPED``) or a scenario file by path.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A name in ``SHIPPED`` or the path of a ``.toml`` file.

    Raises
    ------
    InputError
        For a missing or unreadable file, malformed TOML and every invalid setting.
    """
    if isinstance(name_or_path, str) and name_or_path in SHIPPED:
        res = _shipped_resource(name_or_path)
        file = str(res)
        try:
            data = res.read_bytes()
        except OSError as e:
            raise InputError(file, "scenario", "a readable shipped scenario file", str(e)) from None
        base = Path(file).parent if os.path.isfile(file) else None
        return _loads(data, file, base)
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise InputError("<scenario>", "scenario", "a scenario name or a path", _fmt_got(name_or_path))
    p = Path(name_or_path)
    if not p.is_file():
        raise InputError(
            str(p), "scenario", "an existing .toml file or a shipped scenario (" + ", ".join(SHIPPED) + ")",
            "no such file",
        )
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(str(p), "scenario", "a readable file", str(e)) from None
    return _loads(data, str(p), p.resolve().parent)


def list_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every shipped scenario."""
    return [(name, load_scenario(name).description) for name in SHIPPED]


def _to_raw(s: Scenario) -> dict:
    raw: dict[str, Any] = {"name": s.name, "description": s.description}
    for name in _SECTIONS:
        sec = getattr(s, name)
        raw[name] = {f.name: getattr(sec, f.name) for f in _specs(sec) if getattr(sec, f.name) is not None}
    raw["splash"].pop("polygon_csv", None)  # the polygon itself is carried
    raw["reported_areas"] = [{f.name: getattr(r, f.name) for f in _specs(r)} for r in s.reported_areas]
    raw["aircraft"] = [{f.name: getattr(g, f.name) for f in _specs(g) if getattr(g, f.name) is not None}
                       for g in s.aircraft]
    if s.hypotheses:
        raw["hypotheses"] = [{f.name: getattr(h, f.name) for f in _specs(h) if getattr(h, f.name) is not None}
                             for h in s.hypotheses]
    if s.forcing:
        raw["forcing"] = [{f.name: getattr(m, f.name) for f in _specs(m) if getattr(m, f.name) is not None}
                          for m in s.forcing]
    return raw


def with_overrides(scenario: Scenario, **changes) -> Scenario:
    """A copy of ``scenario`` with some settings changed, validated again.

    Parameters
    ----------
    scenario : Scenario
    **changes
        Dotted keys (``**{"ensemble.realizations": 4}``; ``ensemble__realizations=4`` also works)
        or top-level ``name``, ``description``, ``reported_areas``. Relative paths among the new
        values are taken relative to the current directory.

    Raises
    ------
    InputError
        Naming the scenario's file and the dotted key, for unknown keys and invalid values.
    """
    raw = _to_raw(scenario)
    for key, value in changes.items():
        dotted = key.replace("__", ".")
        parts = dotted.split(".")
        if len(parts) == 1:
            raw[dotted] = list(value) if dotted in ("reported_areas", "aircraft", "hypotheses", "forcing") else value
        elif len(parts) == 2:
            sec, k = parts
            if sec not in _SECTIONS:
                raise InputError(
                    scenario.path, dotted, "a key of one of the sections: " + ", ".join(_SECTIONS)
                )
            raw[sec] = dict(raw[sec])
            raw[sec][k] = value
            if sec == "splash" and k == "polygon_csv":
                raw[sec].pop("polygon", None)
        else:
            raise InputError(scenario.path, dotted, "a key 'section.name'", _fmt_got(key))
    return _build(raw, scenario.path, Path.cwd())


def to_toml(scenario: Scenario) -> str:
    """The resolved settings as TOML text; loading it gives back an equal Scenario."""
    out = [
        f"# Resolved settings of scenario {scenario.name!r} (from {scenario.path}).",
        f"name = {_toml_str(scenario.name)}",
        f"description = {_toml_str(scenario.description)}",
    ]
    for name in _SECTIONS:
        sec = getattr(scenario, name)
        out += ["", f"[{name}]"]
        for f in _specs(sec):
            v = getattr(sec, f.name)
            if f.name == "polygon_csv":
                if v is not None:
                    out.append(f"# polygon read from {v}")
                continue
            if v is None:  # TOML has no null: an unset optional setting is left out
                continue
            out.append(f"{f.name} = {f.metadata['kind'].toml(v)}")
    for r in scenario.reported_areas:
        out += ["", "[[reported_areas]]"]
        out += [f"{f.name} = {f.metadata['kind'].toml(getattr(r, f.name))}" for f in _specs(r)]
    for g in scenario.aircraft:
        out += ["", "[[aircraft]]"]
        out += [f"{f.name} = {f.metadata['kind'].toml(getattr(g, f.name))}" for f in _specs(g)
                if getattr(g, f.name) is not None]
    for h in scenario.hypotheses:
        out += ["", "[[hypotheses]]"]
        out += [f"{f.name} = {f.metadata['kind'].toml(getattr(h, f.name))}" for f in _specs(h)
                if getattr(h, f.name) is not None]
    for m in scenario.forcing:
        out += ["", "[[forcing]]"]
        out += [f"{f.name} = {f.metadata['kind'].toml(getattr(m, f.name))}" for f in _specs(m)
                if getattr(m, f.name) is not None]
    return "\n".join(out) + "\n"


def _show_line(key: str, value: str, unit: str, doc: str, indent: str = "  ") -> str:
    return f"{indent}{key:<20} = {value:<34} [{unit}]  {doc}"


def show(scenario: Scenario) -> str:
    """Every resolved value with its unit and a one-line description (polygons summarised)."""
    s = scenario
    lines = [
        f"scenario {s.name}  ({s.path})",
        _show_line("name", _toml_str(s.name), "-", _TOP_DOCS["name"]),
        _show_line("description", _toml_str(s.description), "-", _TOP_DOCS["description"]),
    ]
    for name in _SECTIONS:
        sec = getattr(s, name)
        lines += ["", f"[{name}]"]
        for f in _specs(sec):
            v = getattr(sec, f.name)
            text = "(none)" if v is None else f.metadata["kind"].text(v)
            lines.append(_show_line(f.name, text, f.metadata["unit"], f.metadata["doc"]))
        if name == "search":
            se = s.search
            lines.append(_show_line("speed_ms", f"{se.speed_ms:.3f}", "m/s", "(derived) aircraft speed"))
            for delay in se.delays_days:
                w = s.windows(delay)
                span = float((w[0][1] - w[0][0]) / np.timedelta64(1, "s"))
                lines.append(
                    _show_line(
                        f"windows +{delay} d", f"{_iso_utc(w[0][0])} .. {_iso_utc(w[-1][1])}", "UTC",
                        f"(derived) {len(w)} windows of {span / 3600:.2f} h, "
                        f"{sum(n for *_, n in w)} aircraft-windows",
                    )
                )
    lines += ["", f"[[reported_areas]]  ({len(s.reported_areas)})"]
    for i, r in enumerate(s.reported_areas):
        lines.append(f"  #{i}")
        for f in _specs(r):
            lines.append(
                _show_line(f.name, f.metadata["kind"].text(getattr(r, f.name)), f.metadata["unit"],
                           f.metadata["doc"], indent="    ")
            )
    lines += ["", f"[[aircraft]]  ({len(s.aircraft)} groups, {sum(g.count for g in s.aircraft)} aircraft)"
              if s.aircraft else "[[aircraft]]  (none: the paper's fleet, on station for the whole window)"]
    fleet = s.fleet()
    first = 0
    for i, g in enumerate(s.aircraft):
        lines.append(f"  #{i}")
        for f in _specs(g):
            v = getattr(g, f.name)
            text = "(none)" if v is None else f.metadata["kind"].text(v)
            lines.append(_show_line(f.name, text, f.metadata["unit"], f.metadata["doc"], indent="    "))
        so = fleet[first]
        first += g.count
        hm = "{:02d}:{:02d}".format
        lines += [
            _show_line("transit_km", f"{so.transit_m / 1e3:.1f}", "km", "(derived) great circle (WGS84), base to "
                       f"the splash area's nearest point ({so.entry[0]:.2f}, {so.entry[1]:.2f})", indent="    "),
            _show_line("transit_h", f"{so.transit_s / 3600:.2f}", "h", "(derived) one way, at cruise_speed_kmh",
                       indent="    "),
            _show_line("on_station_h", f"{so.on_station_s / 3600:.2f}", "h",
                       "(derived) " + ("the group's window" if so.own_window else "endurance - 2 x transit")
                       + f", {hm(*divmod(int(so.start_s // 60), 60))}..{hm(*divmod(int(so.end_s // 60), 60))} UTC",
                       indent="    "),
        ]
    return "\n".join(lines + _show_hypotheses(s) + _show_forcing(s)) + "\n"


def _show_forcing(s: Scenario) -> list[str]:
    """The ``[[forcing]]`` part of :func:`show` (nothing without): each member's keys and share of the particles."""
    if not s.forcing:
        return []
    from tisearch.search.prior import apportion

    w = [m.weight for m in s.forcing]
    n_tr, n_tg = apportion(w, s.drift.tracers), apportion(w, s.targets.count)
    lines = ["", f"[[forcing]]  ({len(s.forcing)} members, replacing currents.source and wind.source)"]
    for i, m in enumerate(s.forcing):
        lines.append(f"  #{i}")
        for f in _specs(m):
            v = getattr(m, f.name)
            text = "(none)" if v is None else f.metadata["kind"].text(v)
            lines.append(_show_line(f.name, text, f.metadata["unit"], f.metadata["doc"], indent="    "))
        lines.append(_show_line("share", f"{m.weight / sum(w):.4f}", "1", f"(derived) {n_tr[i]} of {s.drift.tracers} "
                                f"tracers, {n_tg[i]} of {s.targets.count} targets per realization", indent="    "))
    return lines


def _show_hypotheses(s: Scenario) -> list[str]:
    """The ``[[hypotheses]]`` part of :func:`show`: each hypothesis' keys, window and share of the particles."""
    from tisearch.config import hypotheses

    if not s.hypotheses:
        return ["", "[[hypotheses]]  (none: the splash polygon at splash.time, uniform)"]
    lines = ["", f"[[hypotheses]]  ({len(s.hypotheses)}: a mixture prior, every cloud drifted to splash.time "
             f"{_iso_utc(s.splash.time)})"]
    total = sum(h.weight for h in s.hypotheses)
    share = hypotheses.shares(s.hypotheses, s.drift.tracers, s.targets.count)
    weighed = hypotheses.sightings_weights(s)  # the sightings' origins, drifted to the finds as a run does
    for i, h in enumerate(s.hypotheses):
        lines.append(f"  #{i}  {h.label or h.kind}")
        for f in _specs(h):
            v = getattr(h, f.name)
            if v is not None:
                lines.append(_show_line(f.name, f.metadata["kind"].text(v), f.metadata["unit"], f.metadata["doc"],
                                        indent="    "))
        t0, t1 = hypotheses.window(h, s.splash.time)
        n_tr, n_tg = share[i]
        lines += [
            _show_line("window", f"{_iso_utc(t0)} .. {_iso_utc(t1)}", "UTC", "(derived) distress time, uniform",
                       indent="    "),
            _show_line("share", f"{h.weight / total:.4f}", "1", f"(derived) {n_tr} of {s.drift.tracers} tracers, "
                       f"{n_tg} of {s.targets.count} targets per realization", indent="    "),
        ]
        if i in weighed:
            wt = weighed[i]
            lines.append(_show_line("origins", wt["error"] if "error" in wt else (
                f"ESS {wt['ess']:.1f} of {wt['candidates']}, heaviest {wt['max_weight']:.4f}"), "1",
                "(derived) the finds' importance weights: effective sample size, heaviest origin", indent="    "))
    return lines
