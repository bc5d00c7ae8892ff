"""A search plan in the forms its users open: GeoJSON, KML, GPX, CSV, CF NetCDF, a map, a summary.

Plain data in (lon/lat degrees WGS84, numpy datetime64 times, numbers), files out, each written
whole or not at all (:mod:`tisearch.outputs.atomic`). They are read back by
:func:`tisearch.search.trackfile.read_tracks` (``plan --searched``, ``run --strategies tracks:FILE``).

An aircraft's plan is a dict: ``name``, ``lon``, ``lat`` (K,), ``time`` (K,) datetime64, and
``properties`` (speed, spacing, expected POS, ...) copied into the GeoJSON feature.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from tisearch.outputs.atomic import atomic_output, publish

COORD_DECIMALS = 7  # 1e-7 degree is about 1 cm: vertices round-trip to the plane well within 10 m
MINUTE_DECIMALS = 3  # 0.001 minute of arc is under 2 m: what an FMS waypoint entry takes
_DM = re.compile(r"^\s*(\d{2})°(\d{2}\.\d+)'([NS])\s+(\d{3})°(\d{2}\.\d+)'([EW])\s*$")


@contextmanager
def atomic_folder(path, names):
    """Yield a temporary folder beside ``path``; once the block succeeds it becomes ``path``, whole.

    ``names``: the files the block writes. A ``path`` that holds only such files (an earlier plan) is
    swapped for the new folder by two renames; one holding other files too keeps them, and each new
    file is renamed over its old one, all of them written first. On any error the temporary folder
    is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-" + path.name + "-", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's folder is private; outputs are shared like others
    try:
        yield tmp
        if not path.exists():
            os.replace(tmp, path)
        elif path.is_dir() and set(os.listdir(path)) <= set(names):
            old = Path(tempfile.mkdtemp(prefix=".old-" + path.name + "-", dir=path.parent))
            os.replace(path, old / path.name)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            for f in sorted(os.listdir(tmp)):
                publish(tmp / f, path / f)
            tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def _eta(t) -> np.datetime64:
    """A time to the nearest second: what every export carries (an ETA a crew reads to the second)."""
    return (np.datetime64(t, "ms") + np.timedelta64(500, "ms")).astype("datetime64[s]")


def _iso(t) -> str:
    return str(_eta(t)) + "Z"


def _dm(value: float, width: int, hemis: str) -> str:
    thousandths = int(round(abs(float(value)) * 60.0 * 10**MINUTE_DECIMALS))  # rounded once: 59.9996' carries
    deg, rest = divmod(thousandths, 60 * 10**MINUTE_DECIMALS)
    hemi = hemis[1] if value < 0 and thousandths else hemis[0]
    return f"{deg:0{width}d}°{rest / 10**MINUTE_DECIMALS:0{3 + MINUTE_DECIMALS}.{MINUTE_DECIMALS}f}'{hemi}"


def degrees_minutes(lon: float, lat: float) -> str:
    """A waypoint in degrees and decimal minutes, latitude first: ``35°12.345'S 095°06.789'E``."""
    lon = (float(lon) + 180.0) % 360.0 - 180.0
    return f"{_dm(lat, 2, 'NS')} {_dm(lon, 3, 'EW')}"


def parse_degrees_minutes(text: str) -> tuple[float, float]:
    """(lon, lat) degrees of a :func:`degrees_minutes` waypoint; ValueError if it is not one."""
    m = _DM.match(text)
    if m is None:
        raise ValueError(f"not a waypoint like 35°12.345'S 095°06.789'E: {text!r}")
    lat = (int(m[1]) + float(m[2]) / 60.0) * (-1.0 if m[3] == "S" else 1.0)
    lon = (int(m[4]) + float(m[5]) / 60.0) * (-1.0 if m[6] == "W" else 1.0)
    return lon, lat


def write_geojson(path, aircraft: list[dict], properties: dict | None = None, transits=()) -> None:
    """One LineString feature per aircraft (RFC 7946: lon, lat), a time for every vertex; transit legs
    (base to station and back) as further features whose properties say ``"transit": true``."""
    feats = []
    for a in list(aircraft) + list(transits):
        coords = [[round(float(lo), COORD_DECIMALS), round(float(la), COORD_DECIMALS)]
                  for lo, la in zip(a["lon"], a["lat"], strict=True)]
        times = [_iso(t) for t in a["time"]]
        props = {"aircraft": a["name"], **a.get("properties", {}),
                 "start_time": times[0] if times else None, "end_time": times[-1] if times else None,
                 "times": times}
        if not a.get("properties", {}).get("transit"):  # a route's waypoints as crews read them out
            props["positions"] = [degrees_minutes(lo, la) for lo, la in zip(a["lon"], a["lat"], strict=True)]
        # an aircraft not needed has no route: a feature without a location (RFC 7946 3.2)
        geom = {"type": "LineString", "coordinates": coords} if len(coords) >= 2 else None
        feats.append({"type": "Feature", "geometry": geom, "properties": props})
    doc = {"type": "FeatureCollection", "features": feats, "properties": properties or {}}
    with atomic_output(path) as tmp:
        Path(tmp).write_text(json.dumps(doc))


def write_kml(path, aircraft: list[dict], colours: list[str] | None = None, transits=()) -> None:
    """Google Earth: a line and a start placemark per aircraft (simplekml), and a folder of its waypoints,
    each a placemark named by its number with its time (``TimeStamp``, the ETA) and its position in degrees
    and decimal minutes (the description); transit legs as thin grey lines in a folder of their own."""
    import simplekml

    kml = simplekml.Kml(name="tisearch plan")
    if transits:
        folder = kml.newfolder(name="transits")
        for t in transits:
            ls = folder.newlinestring(name=t["name"], coords=list(zip(np.round(t["lon"], COORD_DECIMALS),
                                                                      np.round(t["lat"], COORD_DECIMALS), strict=True)))
            ls.description = "; ".join(f"{k}: {v}" for k, v in t.get("properties", {}).items())
            ls.style.linestyle.width = 1
            ls.style.linestyle.color = simplekml.Color.rgb(120, 120, 120)
    for i, a in enumerate(aircraft):
        if len(a["lon"]) == 0:
            continue
        ls = kml.newlinestring(name=a["name"], coords=list(zip(np.round(a["lon"], COORD_DECIMALS),
                                                               np.round(a["lat"], COORD_DECIMALS), strict=True)))
        ls.description = "; ".join(f"{k}: {v}" for k, v in a.get("properties", {}).items())
        ls.style.linestyle.width = 2
        if colours:
            h = colours[i % len(colours)].lstrip("#")
            ls.style.linestyle.color = simplekml.Color.rgb(int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16))
        pt = kml.newpoint(name=f"{a['name']} start {_iso(a['time'][0])}", coords=[(a["lon"][0], a["lat"][0])])
        pt.timestamp.when = _iso(a["time"][0])
        wps = kml.newfolder(name=f"{a['name']} waypoints")
        for k, (lo, la, t) in enumerate(zip(a["lon"], a["lat"], a["time"], strict=True)):
            wp = wps.newpoint(name=f"{k:03d}", coords=[(round(float(lo), COORD_DECIMALS),
                                                         round(float(la), COORD_DECIMALS))])
            wp.timestamp.when = _iso(t)
            wp.description = degrees_minutes(lo, la)
    with atomic_output(path) as tmp:
        kml.save(tmp)


def write_gpx(path, aircraft: list[dict], transits=()) -> None:
    """Flight systems: one route per aircraft, every waypoint with its time (gpxpy), its number as its name
    and its position in degrees and decimal minutes as its comment; transit legs as further routes of
    ``<type>transit</type>``."""
    import datetime as dt

    import gpxpy.gpx

    g = gpxpy.gpx.GPX()
    g.creator = "tisearch plan"
    for a in list(aircraft) + list(transits):
        if len(a["lon"]) == 0:  # not needed: no route
            continue
        r = gpxpy.gpx.GPXRoute(name=a["name"])
        if a.get("properties", {}).get("transit"):
            r.type = "transit"
        transit = bool(a.get("properties", {}).get("transit"))
        for k, (lo, la, t) in enumerate(zip(a["lon"], a["lat"], a["time"], strict=True)):
            when = dt.datetime.fromisoformat(str(_eta(t))).replace(tzinfo=dt.timezone.utc)
            pt = gpxpy.gpx.GPXRoutePoint(latitude=round(float(la), COORD_DECIMALS),
                                         longitude=round(float(lo), COORD_DECIMALS), time=when)
            if not transit:
                pt.name, pt.comment = f"{k:03d}", degrees_minutes(lo, la)
            r.points.append(pt)
        g.routes.append(r)
    with atomic_output(path) as tmp:
        Path(tmp).write_text(g.to_xml())


def write_waypoints_csv(path, aircraft: list[dict]) -> None:
    """``aircraft, seq, lon, lat, time_utc, position``: one row a waypoint; ``position`` in degrees and
    decimal minutes (:func:`degrees_minutes`)."""
    with atomic_output(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["aircraft", "seq", "lon", "lat", "time_utc", "position"])
            for a in aircraft:
                for i, (lo, la, t) in enumerate(zip(a["lon"], a["lat"], a["time"], strict=True)):
                    w.writerow([a["name"], i, f"{lo:.{COORD_DECIMALS}f}", f"{la:.{COORD_DECIMALS}f}", _iso(t),
                                degrees_minutes(lo, la)])


def write_containment(path, regions: dict) -> None:
    """Probability regions (shapely geometries in lon/lat) keyed by the mass they hold (0.5, 0.9, 0.99)."""
    import shapely
    from shapely.geometry.polygon import orient

    def rfc7946(g):  # exterior rings counterclockwise, holes clockwise (RFC 7946 3.1.6)
        if g.geom_type == "Polygon":
            return orient(g, 1.0)
        if g.geom_type in ("MultiPolygon", "GeometryCollection"):
            return type(g)([rfc7946(p) for p in g.geoms])
        return g

    feats = [{"type": "Feature", "geometry": json.loads(shapely.to_geojson(rfc7946(g), indent=None)),
              "properties": {"probability": float(q), "area_km2": round(float(a), 1)}}
             for q, (g, a) in sorted(regions.items())]
    with atomic_output(path) as tmp:
        Path(tmp).write_text(json.dumps({"type": "FeatureCollection", "features": feats}))


def write_probability(path, lon, lat, prior, posterior, time, attrs: dict | None = None) -> None:
    """CF-1.8 NetCDF on a regular lat/lon grid: the prior p for the window and the posterior if
    the plan finds nothing, both probability densities (m-2, equal-area: p dA is a probability)."""
    import xarray as xr

    ds = xr.Dataset(
        {"prior": (("lat", "lon"), np.asarray(prior, np.float32),
                   {"long_name": "probability density of the target at the window start",
                    "units": "m-2"}),
         "posterior": (("lat", "lon"), np.asarray(posterior, np.float32),
                       {"long_name": "probability density if the plan finds nothing (not renormalised)",
                        "units": "m-2"})},
        coords={"lon": ("lon", np.asarray(lon, float), {"standard_name": "longitude", "units": "degrees_east"}),
                "lat": ("lat", np.asarray(lat, float), {"standard_name": "latitude", "units": "degrees_north"}),
                "time": ((), np.datetime64(time, "s"), {"standard_name": "time"})},
        attrs={"Conventions": "CF-1.8", "title": "tisearch plan: target probability", **(attrs or {})})
    from tisearch.outputs.cf import write_netcdf  # the one CF writer (char strings, time encoding, history)

    write_netcdf(ds, path, history="tisearch plan")


def write_map(path, lon, lat, prior, aircraft: list[dict], bases=(), colours=None, title: str = "",
              transits=()) -> None:
    """plan.png: p, the tracks, a graticule and a scale bar; with bases (lon, lat, name) a second panel,
    the overview: the bases, the transit legs (dashed) and the search area's box."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if bases:
        fig, (ax, ov) = plt.subplots(1, 2, figsize=(14, 7), dpi=110, gridspec_kw={"width_ratios": [3, 2]})
    else:
        fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    box = _draw_plan(fig, ax, lon, lat, prior, aircraft, colours, title, transits)
    if bases:
        _draw_overview(ov, box, aircraft, bases, colours, transits)
    with atomic_output(path, ".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def _draw_plan(fig, ax, lon, lat, prior, aircraft, colours, title: str, transits) -> tuple:
    """The plan's panel: p (km-2), the tracks, the transits' ends, a graticule and a 100 km scale bar; returns
    its box (x0, x1, y0, y1 in degrees) as it was before the scale bar."""
    p = np.ma.masked_less_equal(np.asarray(prior, float), 0.0)
    m = ax.pcolormesh(lon, lat, p * 1e6, cmap="Greys", shading="auto")
    fig.colorbar(m, ax=ax, label="probability density (km$^{-2}$)", shrink=0.8)
    for i, a in enumerate(aircraft):
        c = colours[i % len(colours)] if colours else None
        ax.plot(a["lon"], a["lat"], lw=0.7, color=c, label=a["name"])
    for t in transits:  # their first and last kilometres, toward the base
        ax.plot(t["lon"], t["lat"], lw=0.5, ls="--", color="0.45")
    sel = np.argwhere(np.asarray(prior) > 0)
    if sel.size:
        ax.set_xlim(lon[sel[:, 1].min()] - 0.5, lon[sel[:, 1].max()] + 0.5)
        ax.set_ylim(lat[sel[:, 0].min()] - 0.5, lat[sel[:, 0].max()] + 0.5)
    lat_c = float(np.mean(ax.get_ylim()))
    ax.set_aspect(1.0 / np.cos(np.radians(lat_c)))
    ax.grid(True, lw=0.3, color="0.6")  # the graticule
    # a 100 km scale bar at the lower left
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    dlon = 100.0 / (111.32 * np.cos(np.radians(lat_c)))
    bx, by = x0 + 0.05 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    ax.plot([bx, bx + dlon], [by, by], "k-", lw=3)
    ax.text(bx + dlon / 2, by + 0.015 * (y1 - y0), "100 km", ha="center")
    ax.set_xlabel("longitude (degrees east)")
    ax.set_ylabel("latitude (degrees north)")
    ax.set_title(title, fontsize=9)
    if aircraft:
        ax.legend(fontsize=6, loc="upper right")
    return x0, x1, y0, y1


def _draw_overview(ov, box, aircraft, bases, colours, transits) -> None:
    """The overview panel: the bases, the transit legs (dashed), the tracks and the plan panel's ``box``."""
    x0, x1, y0, y1 = box
    for t in transits:
        ov.plot(t["lon"], t["lat"], lw=0.6, ls="--", color="0.45")
    for i, a in enumerate(aircraft):
        ov.plot(a["lon"], a["lat"], lw=0.8, color=colours[i % len(colours)] if colours else None)
    ov.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], "k-", lw=0.6)  # the left panel's box
    for b in bases:
        ov.plot(b[0], b[1], "k^", ms=8)
        ov.annotate(b[2] if len(b) > 2 else "base", (b[0], b[1]), textcoords="offset points", xytext=(4, 4),
                    fontsize=8)
    xs = [x0, x1] + [b[0] for b in bases]
    ys = [y0, y1] + [b[1] for b in bases]
    pad = 0.08 * max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    ov.set_xlim(min(xs) - pad, max(xs) + pad)
    ov.set_ylim(min(ys) - pad, max(ys) + pad)
    ov.set_aspect(1.0 / np.cos(np.radians(float(np.mean(ov.get_ylim())))))
    ov.grid(True, lw=0.3, color="0.6")
    ov.set_xlabel("longitude (degrees east)")
    ov.set_title("bases and transits (great circles, dashed)", fontsize=9)


def write_text(path, text: str) -> None:
    with atomic_output(path) as tmp:
        Path(tmp).write_text(text)
