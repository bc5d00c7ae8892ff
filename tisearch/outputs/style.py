"""What every figure and video shares: the strategy palette, the map symbols and the graticule.

The strategy colours and labels come from the one strategy table
(:mod:`tisearch.search.strategies.registry`); this module only converts them. The graticule is
computed once here, in plane metres, from the plane's PROJ string, and labelled in one style
("98°E", "30°S") by matplotlib figures and OpenCV video frames alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tisearch.search.strategies.registry import info

# Map symbols, as matplotlib colours; :func:`bgr` converts for OpenCV. Found targets are pure green:
# no strategy colour, density colour map or grey overlay comes near it, so tests can find them.
FOUND = "#00d000"
ADRIFT = "#8c8c8c"
SPLASH = "#8b2be2"
REPORTED = "#a0a0a0"
HULL = "#262626"
GRATICULE = "#737373"
ZOOM_MARGIN = 0.08  # each side of a zoomed map: this fraction of its span beyond what it shows
NICE_DEGREES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 2.5, 5.0, 10.0, 15.0, 20.0, 30.0)


def colour(name: str) -> str:
    """A strategy's ``#rrggbb`` colour (matplotlib)."""
    return info(str(name)).colour


def strategy_bgr(name: str) -> tuple[int, int, int]:
    """A strategy's colour in OpenCV's (blue, green, red) order."""
    return info(str(name)).bgr()


def label(name: str) -> str:
    """A strategy's label for people ("mDSMC", "lawnmower (convex hull)")."""
    return info(str(name)).label


def bgr(hex_colour: str) -> tuple[int, int, int]:
    """``#rrggbb`` as OpenCV's (blue, green, red)."""
    h = hex_colour.lstrip("#")
    r, g, b = (int(h[i:i + 2], 16) for i in (0, 2, 4))
    return (b, g, r)


def format_lon(v: float, decimals: int | None = None) -> str:
    """A longitude in the graticule's style: ``98°E``, ``97.5°E``, ``10°W``."""
    v = ((float(v) + 180.0) % 360.0) - 180.0
    text = f"{abs(v):g}" if decimals is None else f"{abs(v):.{decimals}f}"
    return f"{text}°{'E' if v >= 0 else 'W'}"


def format_lat(v: float, decimals: int | None = None) -> str:
    """A latitude in the graticule's style: ``30°S``, ``30.5°S``, ``10°N``."""
    text = f"{abs(v):g}" if decimals is None else f"{abs(v):.{decimals}f}"
    return f"{text}°{'N' if v >= 0 else 'S'}"


def nice_step(span: float, target: int = 5, steps=NICE_DEGREES) -> float:
    """The smallest step of ``steps`` giving at most ``target`` intervals over ``span``."""
    for s in steps:
        if span / s <= target:
            return s
    return steps[-1]


@dataclass(frozen=True)
class GraticuleLine:
    """One meridian or parallel on the plane.

    kind: ``"lon"`` or ``"lat"``; value: degrees; xy: (n, 2) plane metres; text: its label;
    anchor: where it crosses the map's top edge (meridians) or left edge (parallels), plane metres,
    or None when it does not.
    """

    kind: str
    value: float
    xy: np.ndarray
    text: str
    anchor: tuple[float, float] | None


def graticule(proj4: str, bounds, target: int = 5) -> list[GraticuleLine]:
    """Meridians and parallels through a map of the plane, at a round step in degrees.

    Parameters
    ----------
    proj4 : str
        The plane's PROJ string (``crs_proj4`` of a results file).
    bounds : (float, float, float, float)
        The map's xmin, ymin, xmax, ymax (plane metres).
    target : int
        At most this many intervals along each of lon and lat.

    Returns
    -------
    list of GraticuleLine
        Empty when the map's corners cannot be projected back to lon/lat.
    """
    from pyproj import Transformer

    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    inv = Transformer.from_crs(proj4, "EPSG:4326", always_xy=True)
    fwd = Transformer.from_crs("EPSG:4326", proj4, always_xy=True)
    u = np.linspace(0.0, 1.0, 41)
    bx = np.concatenate([xmin + u * (xmax - xmin), np.full_like(u, xmax), xmax - u * (xmax - xmin),
                         np.full_like(u, xmin)])
    by = np.concatenate([np.full_like(u, ymin), ymin + u * (ymax - ymin), np.full_like(u, ymax),
                         ymax - u * (ymax - ymin)])
    lon, lat = (np.asarray(a) for a in inv.transform(bx, by))
    if not (np.all(np.isfinite(lon)) and np.all(np.isfinite(lat))):
        return []
    lon_c, _ = inv.transform(0.5 * (xmin + xmax), 0.5 * (ymin + ymax))
    lon = (lon - lon_c + 180.0) % 360.0 - 180.0 + lon_c  # unwrap across the antimeridian
    lo0, lo1 = float(lon.min()), float(lon.max())
    la0, la1 = max(float(lat.min()), -89.9), min(float(lat.max()), 89.9)
    dlon, dlat = nice_step(lo1 - lo0, target), nice_step(la1 - la0, target)
    out = []
    for v in np.arange(math.ceil(lo0 / dlon) * dlon, lo1 + 1e-9, dlon):
        la = np.linspace(la0, la1, 80)
        xy = np.column_stack(fwd.transform(np.full_like(la, v), la))
        if np.all(np.isfinite(xy)):
            out.append(GraticuleLine("lon", float(v), xy, format_lon(v, _decimals(dlon)), _crossing(xy, 1, ymax)))
    for v in np.arange(math.ceil(la0 / dlat) * dlat, la1 + 1e-9, dlat):
        lo = np.linspace(lo0, lo1, 80)
        xy = np.column_stack(fwd.transform(lo, np.full_like(lo, v)))
        if np.all(np.isfinite(xy)):
            out.append(GraticuleLine("lat", float(v), xy, format_lat(v, _decimals(dlat)), _crossing(xy, 0, xmin)))
    return out


def _decimals(step: float) -> int:
    return max(0, -math.floor(math.log10(step) + 1e-9)) + (1 if step in (0.25, 2.5) else 0)


def _crossing(xy: np.ndarray, axis: int, level: float) -> tuple[float, float] | None:
    """Where a polyline crosses coordinate ``axis`` = ``level`` (linear between vertices)."""
    a = xy[:, axis] - level
    idx = np.nonzero(np.sign(a[:-1]) != np.sign(a[1:]))[0]
    if idx.size == 0:
        return None
    i = int(idx[0])
    w = a[i] / (a[i] - a[i + 1])
    p = xy[i] + w * (xy[i + 1] - xy[i])
    return float(p[0]), float(p[1])


def compressed_time(starts, ends, t0: float, t1: float, night_share: float = 0.06):
    """Knots (t, u) of a time axis whose nights are squeezed: ``u = np.interp(t, *knots)`` in [0, 1].

    Inside the search windows time runs uniformly (every window gets its duration's share of
    the axis); the lead-in before the first window, each gap between windows and the tail after
    the last get ``night_share`` of the axis each, whatever their length, so a 5-day search with
    2-3 h windows is not 90 % night. Times (``starts``, ``ends``, ``t0``, ``t1``) in any one
    float unit, ascending, windows not overlapping.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Strictly increasing knot times and their axis positions (0 to 1).
    """
    ws, we = np.asarray(starts, float), np.asarray(ends, float)
    t = [float(min(t0, ws[0]))]
    seg = []  # (t_end, is_window)
    for i in range(ws.size):
        if ws[i] > t[-1]:
            t.append(float(ws[i]))
            seg.append(False)
        t.append(float(we[i]))
        seg.append(True)
    if t1 > t[-1]:
        t.append(float(t1))
        seg.append(False)
    t = np.asarray(t)
    d = np.diff(t)
    n_night = sum(1 for w in seg if not w)
    win_total = sum(dd for dd, w in zip(d, seg, strict=True) if w)
    share = min(night_share, 0.5 / max(1, n_night)) if win_total > 0 else 1.0 / max(1, n_night)
    width = np.array([dd / win_total * (1.0 - share * n_night) if w else share
                      for dd, w in zip(d, seg, strict=True)]) if win_total > 0 else np.full(d.size, share)
    u = np.concatenate([[0.0], np.cumsum(width)])
    keep = np.concatenate([[True], d > 0])
    return t[keep], u[keep] / u[-1]


def map_extent(ds, decades: float = 4.0, margin: float = ZOOM_MARGIN) -> tuple[float, float, float, float]:
    """The box a map of a results file shows (xmin, ymin, xmax, ymax, plane metres).

    It holds the density at the window starts down to ``decades`` below its maximum (the colour
    scale's floor), every aircraft position and the stored targets, plus ``margin`` of its span
    on each side, within the grid; the whole grid when there is nothing to show."""
    x, y = np.asarray(ds["x"].values, float), np.asarray(ds["y"].values, float)
    dx = x[1] - x[0]
    xs, ys = [], []
    if "density_day" in ds:
        p = np.asarray(ds["density_day"].values, float)
        top = np.nanmax(p) if np.isfinite(p).any() else 0.0
        if top > 0:
            rows, cols = np.nonzero(np.nanmax(p, axis=0) >= top * 10.0**-decades)
            xs += [x[cols.min()] - dx, x[cols.max()] + dx]
            ys += [y[rows.min()] - dx, y[rows.max()] + dx]
    for vx, vy in (("agent_x", "agent_y"), ("target_x", "target_y")):
        if vx not in ds or vy not in ds:
            continue
        ax, ay = np.asarray(ds[vx].values, float), np.asarray(ds[vy].values, float)
        ok = np.isfinite(ax) & np.isfinite(ay)
        if ok.any():
            xs += [ax[ok].min(), ax[ok].max()]
            ys += [ay[ok].min(), ay[ok].max()]
    g = (x[0] - dx / 2, y[0] - dx / 2, x[-1] + dx / 2, y[-1] + dx / 2)
    if not xs:
        return g
    x0, x1, y0, y1 = max(min(xs), g[0]), min(max(xs), g[2]), max(min(ys), g[1]), min(max(ys), g[3])
    m = margin * max(x1 - x0, y1 - y0, 4 * dx)
    return x0 - m, y0 - m, x1 + m, y1 + m


def fit_aspect(box, aspect: float, bounds) -> tuple[float, float, float, float]:
    """``box`` widened (never narrowed) to width / height = ``aspect``, moved inside ``bounds``
    where it fits; what does not fit stays outside (drawn as empty map)."""
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    if w / h < aspect:
        w = h * aspect
    else:
        h = w / aspect
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    out = []
    for c, half, lo, hi in ((cx, w / 2, bounds[0], bounds[2]), (cy, h / 2, bounds[1], bounds[3])):
        if 2 * half <= hi - lo:
            c = min(max(c, lo + half), hi - half)
        out.append((c - half, c + half))
    return out[0][0], out[1][0], out[0][1], out[1][1]
