"""The fleet as a coordinator knows it: bases, cruise and search speeds, endurance, time on station.

A scenario's ``[[aircraft]]`` groups (:class:`tisearch.config.scenario.AircraftGroup`) become one
:class:`Sortie` per aircraft, in the order the groups are declared (aircraft index 0, 1, ...): the
transit from the base to the search region's entry (the point of the splash polygon nearest the base,
on the WGS84 ellipsoid with :class:`pyproj.Geod`; the day-to-day drift of the search region, about
100 km, is small beside transits of 1500-2500 km), and the time on station that follows from it:

    on station = endurance - 2 transit,  transit = distance / cruise speed,

from the search window's opening (``search.window_start_utc``), unless the group gives its own window
(``window_start_utc`` .. ``window_end_utc``), which is then its time on station (as the paper's
fixed windows are). The checks (base within range, endurance against transit) are in
:func:`check_fleet`; the land check needs the currents and is in :func:`check_bases_on_land`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tisearch.errors import InputError

DAY_S = 86400.0
NM_M = 1852.0
# a group's keys of its search pattern (tisearch.search.strategies.patterns reads them from Sortie.pattern)
PATTERN_KEYS = ("pattern", "csp_lon_deg", "csp_lat_deg", "spacing_nm", "orientation_deg", "leg_nm")
_DENSIFY_DEG = 0.02  # polygon edges sampled every ~2 km when looking for the nearest point to a base
_OPEN_WATER_DEG = 0.25  # a base with no land node within this of it is in open water


def _geod():
    from pyproj import Geod

    return Geod(ellps="WGS84")


def nearest_on_polygon(lon: float, lat: float, polygon) -> tuple[float, float, float]:
    """Geodesic distance (m) from (lon, lat) to the nearest point of a lon/lat polygon, and that point.

    0 and the point itself when it lies inside. Edges are sampled every ``_DENSIFY_DEG`` degrees
    (straight in lon/lat; the error of the nearest point is a fraction of a kilometre).
    """
    import shapely

    poly = np.asarray(polygon, float)
    if shapely.Polygon(poly).contains(shapely.Point(lon, lat)):
        return 0.0, float(lon), float(lat)
    ring = np.vstack([poly, poly[:1]])
    pts = [ring[:1]]
    for a, b in zip(ring[:-1], ring[1:], strict=True):
        n = max(1, int(math.ceil(np.abs(b - a).max() / _DENSIFY_DEG)))
        f = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + f * (b - a))
    pts = np.concatenate(pts)
    _, _, d = _geod().inv(np.full(len(pts), lon), np.full(len(pts), lat), pts[:, 0], pts[:, 1])
    k = int(np.argmin(d))
    return float(d[k]), float(pts[k, 0]), float(pts[k, 1])


def great_circle(lon0: float, lat0: float, lon1: float, lat1: float, step_m: float = 20e3) -> np.ndarray:
    """The geodesic from (lon0, lat0) to (lon1, lat1) as (K, 2) lon/lat vertices about ``step_m`` apart."""
    g = _geod()
    _, _, d = g.inv(lon0, lat0, lon1, lat1)
    n = max(0, int(d // step_m))
    mid = np.asarray(g.npts(lon0, lat0, lon1, lat1, n), float).reshape(-1, 2) if n else np.empty((0, 2))
    return np.vstack([[lon0, lat0], mid, [lon1, lat1]])


def geodesic_m(lon0, lat0, lon1, lat1) -> float:
    """Geodesic distance (m) on WGS84."""
    return float(_geod().inv(lon0, lat0, lon1, lat1)[2])


@dataclass(frozen=True)
class Sortie:
    """One aircraft's day, as derived from its group (times in seconds after 00:00 UTC of the day).

    group: the group's name; index: the aircraft's index in the fleet; base: (lon, lat) degrees;
    entry: (lon, lat) of the search region's entry; transit_m: base to entry (m); transit_s: that at
    the cruise speed (s); search_ms, cruise_ms: speeds (m/s); endurance_s (s); start_s, end_s: its
    time on station; own_window: whether the group gave the window; reserve_s: the fuel reserve kept
    beyond the sortie (s): airborne time, transits included, plus the reserve is at most the endurance;
    pattern: the group's pattern keys given (``PATTERN_KEYS``), as (key, value) pairs.
    """

    group: str
    index: int
    base: tuple[float, float]
    entry: tuple[float, float]
    transit_m: float
    transit_s: float
    search_ms: float
    cruise_ms: float
    endurance_s: float
    start_s: float
    end_s: float
    own_window: bool
    reserve_s: float = 0.0
    pattern: tuple = ()

    @property
    def on_station_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def airborne_max_s(self) -> float:
        """The longest the aircraft may be airborne, transits included (s): its endurance less the reserve."""
        return self.endurance_s - self.reserve_s


def _hhmm(s: str) -> float:
    h, m = s.split(":")
    return 3600.0 * int(h) + 60.0 * int(m)


def sorties(groups, splash_polygon, window_start_utc: str) -> list[Sortie]:
    """One :class:`Sortie` per aircraft of the groups (in order); no checks (see :func:`check_fleet`)."""
    out = []
    for g in groups:
        dist, elon, elat = nearest_on_polygon(g.base_lon_deg, g.base_lat_deg, splash_polygon)
        cruise, endurance = g.cruise_speed_kmh / 3.6, g.endurance_h * 3600.0
        reserve = float(getattr(g, "reserve_h", 0.0) or 0.0) * 3600.0  # groups without the key keep none
        transit = dist / cruise
        own = g.window_start_utc is not None
        if own:
            t0, t1 = _hhmm(g.window_start_utc), _hhmm(g.window_end_utc)
        else:
            t0 = _hhmm(window_start_utc)
            t1 = t0 + endurance - reserve - 2.0 * transit
        keys = tuple((k, getattr(g, k)) for k in PATTERN_KEYS if getattr(g, k, None) is not None)
        for _ in range(g.count):
            out.append(Sortie(g.name, len(out), (g.base_lon_deg, g.base_lat_deg), (elon, elat), dist, transit,
                              g.search_speed_kmh / 3.6, cruise, endurance, t0, t1, own, reserve, keys))
    return out


def check_fleet(groups, splash_polygon, window_start_utc: str, file: str) -> list[Sortie]:
    """Check every group against its transit; returns the sorties. InputError naming the first bad key.

    A base beyond the aircraft's range (transit > endurance / 2: the out-and-back transit takes the
    whole endurance, nothing is left on station), a group window that the endurance cannot fly
    besides the transits, a window given by half, one that does not close after it opens, a time on
    station running past midnight.
    """
    for i, g in enumerate(groups):
        if (g.window_start_utc is None) != (g.window_end_utc is None):
            missing = "window_end_utc" if g.window_end_utc is None else "window_start_utc"
            raise InputError(file, f"aircraft[{i}].{missing}", "both window_start_utc and window_end_utc, or neither",
                             "only one")
    out = sorties(groups, splash_polygon, window_start_utc)
    first = 0
    for i, g in enumerate(groups):
        s = out[first]
        first += g.count
        key = f"aircraft[{i}]"
        trip = f"out-and-back transit 2 x {s.transit_m / 1e3:.0f} km at {g.cruise_speed_kmh:g} km/h = " \
               f"{2 * s.transit_s / 3600:.2f} h"
        if s.reserve_s >= s.endurance_s:
            raise InputError(file, f"{key}.reserve_h", f"a reserve shorter than the endurance ({g.endurance_h:g} h)",
                             f"{s.reserve_s / 3600:g} h")
        if s.reserve_s:
            trip += f" plus the {s.reserve_s / 3600:g} h reserve"
        if 2 * s.transit_s >= s.airborne_max_s:
            raise InputError(file, f"{key}.endurance_h", f"an endurance longer than the {trip}: the base "
                             f"({g.base_lon_deg:g}, {g.base_lat_deg:g}) is beyond the aircraft's range",
                             f"{g.endurance_h:g} h")
        if s.own_window:
            if s.end_s <= s.start_s:
                raise InputError(file, f"{key}.window_end_utc", f"a time after {key}.window_start_utc "
                                 f"({g.window_start_utc}), the same day", repr(g.window_end_utc))
            if 2 * s.transit_s + s.on_station_s > s.airborne_max_s + 1e-6:
                raise InputError(file, f"{key}.endurance_h", f"an endurance of at least the {trip} plus the "
                                 f"{s.on_station_s / 3600:.2f} h window", f"{g.endurance_h:g} h")
        elif s.end_s > DAY_S:
            raise InputError(file, f"{key}.endurance_h", f"a time on station ending by 24:00 UTC (from "
                             f"{window_start_utc}, {s.on_station_s / 3600:.2f} h)", f"{g.endurance_h:g} h")
        if (getattr(g, "csp_lon_deg", None) is None) != (getattr(g, "csp_lat_deg", None) is None):
            missing = "csp_lat_deg" if g.csp_lat_deg is None else "csp_lon_deg"
            raise InputError(file, f"{key}.{missing}", "csp_lon_deg and csp_lat_deg together, or neither", "only one")
        leg = getattr(g, "leg_nm", None)
        if leg is not None and leg * NM_M > s.search_ms * s.on_station_s * (1.0 + 1e-9):
            raise InputError(file, f"{key}.leg_nm", f"a leg the aircraft can fly on station: at most "
                             f"{s.search_ms * s.on_station_s / NM_M:.1f} NM ({s.on_station_s / 3600:.2f} h at "
                             f"{g.search_speed_kmh:g} km/h)", f"{leg:g} NM")
    return out


def day_span(fleet: list[Sortie]) -> tuple[float, float]:
    """The day's search window that holds every aircraft's time on station (s after 00:00 UTC)."""
    return min(s.start_s for s in fleet), max(s.end_s for s in fleet)


def check_bases_on_land(groups, file: str, land_mask, lon, lat) -> None:
    """A base is an airfield: one in open water of the currents (no land node within ``_OPEN_WATER_DEG``)
    is a mistake (a sign or a swapped coordinate). Bases outside the currents' extent are not judged.

    land_mask: (nlat, nlon) bool, True on land; lon, lat: the grid's coordinates (degrees, ascending).
    """
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)
    for i, g in enumerate(groups):
        blon = g.base_lon_deg % 360.0 if lon.max() > 180.0 else g.base_lon_deg
        if not (lon[0] <= blon <= lon[-1] and lat[0] <= g.base_lat_deg <= lat[-1]):
            continue
        ii = np.flatnonzero(np.abs(lon - blon) <= _OPEN_WATER_DEG)
        jj = np.flatnonzero(np.abs(lat - g.base_lat_deg) <= _OPEN_WATER_DEG)
        if ii.size == 0 or jj.size == 0:
            ii = [int(np.argmin(np.abs(lon - blon)))]
            jj = [int(np.argmin(np.abs(lat - g.base_lat_deg)))]
        if not np.asarray(land_mask)[np.ix_(jj, ii)].any():
            raise InputError(file, f"aircraft[{i}].base_lon_deg", "a base on land (an airfield), not in the "
                             "open water of the currents", f"({g.base_lon_deg:g}, {g.base_lat_deg:g})")
