"""Static figures of a results file: the paper's Figs. 3-8 and 10, as PNG files.

Every figure is built on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, never
through ``pyplot``: no window is opened, no global figure list keeps it alive, and the figure is
released as soon as it has been saved. Each public function writes one PNG and returns its path.

Maps are drawn in the search plane, in kilometres (the results store metres), with a labelled
lon/lat graticule from the file's ``lon``/``lat`` auxiliary coordinates. Densities are shown in
km^-2 on a log scale spanning :data:`LOG_DECADES` decades below the maximum; cells below that
(zeros included) are left transparent.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.dates as mdates
import numpy as np
import shapely
import shapely.wkt
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from tisearch.errors import InputError
from tisearch.outputs.report import order_delays, window_success

# The same strategy colours as the videos (tisearch.outputs.render, there in BGR), so a reader can match them.
STRATEGY_COLOURS = {
    "mdsmc": "#eb4646",
    "dsmc": "#ff9628",
    "lawnmower-reported": "#3c96eb",
    "lawnmower-hull": "#c864d2",
    "lawnmower-matched": "#3cbe96",
}
_SPARE_COLOURS = ["#7f7f7f", "#8c564b", "#17becf", "#bcbd22"]
# Pure green: no strategy colour, density colour map or grey overlay comes near it, so a found
# target is unambiguous (tests look for these pixels).
FOUND_COLOUR = "#00d000"
UNFOUND_COLOUR = "0.45"
SPLASH_COLOUR = "#8b2be2"
REPORTED_COLOUR = "0.55"
HULL_COLOUR = "0.15"
WINDOW_SHADE = "0.92"
LOG_DECADES = 4.0
DPI = 100
_NICE_DEGREES = [0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 2.5, 5.0, 10.0, 15.0, 20.0, 30.0]
_DAY_NS = 86400 * 10**9


# --- public API -------------------------------------------------------------------------------


def plot_density(ds: xr.Dataset, path, day: int = 0, title: str | None = None) -> Path:
    """The drifted target density at the start of one search day (the paper's Figs. 3 and 4).

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset (layout: ``results.nc``).
    path : str or Path
        PNG to write.
    day : int
        Index of the search day (0 = first window), not a date.
    title : str, optional
        Figure title; by default the scenario and the window's date.

    Returns
    -------
    Path
        ``path``.
    """
    return _save(_density_figure(ds, day, title), path)


def plot_paths(ds: xr.Dataset, path, realization: int = 0, day: int | None = None) -> Path:
    """Agent paths and detected targets, one panel per strategy (the paper's Figs. 5 and 6).

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    path : str or Path
        PNG to write.
    realization : int
        Realization number (a value of the ``realization`` coordinate). Targets are drawn only if
        it is one of the ``tracked`` realizations.
    day : int, optional
        Index of one search day: only that window's tracks and detections are drawn, and the
        success shown is the one at its end. By default all days.

    Returns
    -------
    Path
        ``path``.
    """
    return _save(_paths_figure(ds, realization, day), path)


def plot_success(ds: xr.Dataset, path) -> Path:
    """Success against time for each strategy (the paper's Figs. 7A and 8A).

    The line is the mean over realizations, the band the 5-95 % percentile range; search
    windows are shaded.

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    path : str or Path
        PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    return _save(_success_figure(ds), path)


def plot_histogram(ds: xr.Dataset, path) -> Path:
    """Histogram over realizations of the final success, per strategy (Figs. 7B and 8B).

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    path : str or Path
        PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    return _save(_histogram_figure(ds), path)


def plot_delayed(results: dict[str, xr.Dataset], path, strategy: str = "mdsmc") -> Path:
    """Effect of a delayed start on area P (the paper's Fig. 10).

    (A) mean success of ``strategy`` with 5-95 % bands against days since the search start, one
    curve per delay; (B) the mean success gained on each search day, bars grouped by day.

    Parameters
    ----------
    results : dict of str to xarray.Dataset
        Delay label (e.g. ``"0 days"``, ``"5 days"``) to the results of that run. Labels with a
        number are ordered by it.
    path : str or Path
        PNG to write.
    strategy : str
        Strategy to compare (must be in every Dataset).

    Returns
    -------
    Path
        ``path``.
    """
    return _save(_delayed_figure(results, strategy), path)


def make_all(ds: xr.Dataset, out_dir) -> list[Path]:
    """The standard figures of one results file, written into ``out_dir``.

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    out_dir : str or Path
        Folder (created if needed).

    Returns
    -------
    list of Path
        ``density_day0.png``, ``paths.png`` (the first tracked realization), ``success.png`` and
        ``histogram.png``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tracked = np.asarray(ds["tracked"].values) if "tracked" in ds.coords else np.array([])
    r = int(tracked[0]) if tracked.size else int(ds["realization"].values[0])
    return [
        plot_density(ds, out / "density_day0.png", day=0),
        plot_paths(ds, out / "paths.png", realization=r),
        plot_success(ds, out / "success.png"),
        plot_histogram(ds, out / "histogram.png"),
    ]


# --- figure builders (kept apart from saving so tests can read the axes' transforms) ------------


def _density_figure(ds: xr.Dataset, day: int, title: str | None) -> Figure:
    src = _source(ds)
    _require(ds, ("density_day", "x", "y", "day"), src)
    d = _day_index(ds, day, src)
    fig = Figure(figsize=(7.5, 6.5), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    p = np.asarray(ds["density_day"].values[d], np.float64)
    im = _draw_density(ax, ds, p, _log_norm(p), cmap="viridis", alpha=1.0)
    if im is not None:
        fig.colorbar(im, ax=ax, shrink=0.85, label="target density p (km$^{-2}$)")
    handles = []
    if _draw_wkt(ax, ds.attrs.get("splash_polygon", ""), edge=SPLASH_COLOUR, lw=2.0):
        handles.append(Line2D([], [], color=SPLASH_COLOUR, lw=2.0, label="splash area"))
    reported = _str(ds["reported_polygon"].values[d]) if "reported_polygon" in ds else ""
    if _draw_wkt(ax, reported, edge=REPORTED_COLOUR, face=REPORTED_COLOUR, alpha=0.25, lw=1.0):
        handles.append(Patch(facecolor=REPORTED_COLOUR, edgecolor=REPORTED_COLOUR, alpha=0.5,
                             label="reported search area"))
    hull = _str(ds["hull_polygon"].values[d]) if "hull_polygon" in ds else ""
    if _draw_wkt(ax, hull, edge=HULL_COLOUR, ls="--", lw=1.2):
        handles.append(Line2D([], [], color=HULL_COLOUR, ls="--", lw=1.2, label="convex hull of the density"))
    _graticule(ax, ds)
    _map_axes(ax, ds)
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.85)
    if title is None:
        when = np.datetime_as_string(np.datetime64(ds["day"].values[d], "m"), unit="m")
        title = f"{ds.attrs.get('scenario', 'tisearch')}: target density at {when} UTC (search day {d + 1})"
    ax.set_title(title, fontsize=10)
    return fig


def _paths_figure(ds: xr.Dataset, realization: int, day: int | None) -> Figure:
    src = _source(ds)
    _require(ds, ("strategy", "realization", "success", "agent_x", "agent_y", "track_time", "day",
                  "window_end", "x", "y"), src)
    strategies = [str(s) for s in ds["strategy"].values]
    reals = np.asarray(ds["realization"].values)
    hit = np.nonzero(reals == realization)[0]
    if hit.size == 0:
        raise InputError(src, "realization", f"one of {reals.tolist()}", realization)
    r = int(hit[0])
    track_ns = _ns(ds["track_time"].values)
    if day is None:
        t_lo, t_hi = -np.inf, np.inf
        t_end = _ns(ds["target_time"].values)[-1] if "target_time" in ds.coords else None
        when = "all search days"
        success_end = np.asarray(ds["success"].values[:, r, -1], np.float64)
    else:
        d = _day_index(ds, day, src)
        t_lo, t_hi = _ns(ds["day"].values)[d], _ns(ds["window_end"].values)[d]
        t_end = t_hi
        when = f"search day {d + 1}"
        success_end = np.stack([window_success(ds, s)[r, d] for s in strategies])
    nrows, ncols = _panel_grid(len(strategies))
    fig = Figure(figsize=(4.6 * ncols, 4.1 * nrows + 0.4), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[len(strategies):]:
        ax.set_visible(False)
    p0 = np.asarray(ds["density_day"].values[0], np.float64) if "density_day" in ds else None
    norm = _log_norm(p0) if p0 is not None else None
    targets = _tracked_targets(ds, realization)
    in_span = (track_ns >= t_lo) & (track_ns <= t_hi)
    for si, (ax, name) in enumerate(zip(axes, strategies, strict=False)):
        if p0 is not None:
            _draw_density(ax, ds, p0, norm, cmap="Blues", alpha=0.4)
        _draw_strategy_area(ax, ds, name, day)
        colour = _colour(name, si)
        ax_x = np.asarray(ds["agent_x"].values[si, r], np.float64)[in_span] / 1e3
        ax_y = np.asarray(ds["agent_y"].values[si, r], np.float64)[in_span] / 1e3
        # NaN rows (no flight) break each line, so nights and idle aircraft leave no connecting stroke.
        for a in range(ax_x.shape[1]):
            ax.plot(ax_x[:, a], ax_y[:, a], color=colour, lw=0.7, alpha=0.9, zorder=3)
        if targets is not None and t_end is not None:
            tt_ns, tx, ty = targets
            det = _ns(ds["detection_time"].values[si, r])
            detected = det != np.iinfo(np.int64).min  # NaT
            # Crosses: found within the shown span; dots: still adrift at its end (found earlier: neither).
            found = detected & (det >= t_lo) & (det <= t_hi)
            missed = ~(detected & (det <= t_hi))
            fx, fy = _interp_positions(tt_ns, tx, ty, det, found)
            ux, uy = _interp_positions(tt_ns, tx, ty, np.full(det.shape, t_end), missed)
            ax.plot(ux / 1e3, uy / 1e3, ls="none", marker="o", ms=2.0, color=UNFOUND_COLOUR, zorder=4)
            ax.plot(fx / 1e3, fy / 1e3, ls="none", marker="x", ms=7.0, mew=2.0, color=FOUND_COLOUR, zorder=5)
        _graticule(ax, ds, fontsize=6)
        _map_axes(ax, ds)
        ax.set_title(f"{name}: success {100.0 * success_end[si]:.1f} %", fontsize=10)
    note = "" if targets is not None else " (targets not stored for this realization)"
    fig.suptitle(f"{ds.attrs.get('scenario', 'tisearch')}: agent paths, realization {realization}, "
                 f"{when}{note}", fontsize=11)
    return fig


def _success_figure(ds: xr.Dataset) -> Figure:
    src = _source(ds)
    _require(ds, ("strategy", "success", "time", "day", "window_end"), src)
    fig = Figure(figsize=(9.0, 4.8), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    time = np.asarray(ds["time"].values).astype("datetime64[ns]")
    _shade_windows(ax, ds)
    top = 0.0
    for si, name in enumerate(str(s) for s in ds["strategy"].values):
        s = 100.0 * np.asarray(ds["success"].values[si], np.float64)
        lo, hi = np.percentile(s, [5.0, 95.0], axis=0)
        c = _colour(name, si)
        ax.fill_between(time, lo, hi, color=c, alpha=0.18, lw=0, zorder=2)
        ax.plot(time, s.mean(axis=0), color=c, lw=2.0, label=name, zorder=3)
        top = max(top, float(hi.max()))
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(0.0, min(100.0, top + 5.0))
    _date_axis(ax)
    ax.set_ylabel("success (% of targets detected)")
    ax.set_title(f"{ds.attrs.get('scenario', 'tisearch')}: success rate, mean over "
                 f"{ds.sizes['realization']} realizations (band: 5-95 %); search windows shaded", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _histogram_figure(ds: xr.Dataset) -> Figure:
    src = _source(ds)
    _require(ds, ("strategy", "success"), src)
    final = 100.0 * np.asarray(ds["success"].values[:, :, -1], np.float64)
    lo, hi = float(final.min()), float(final.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 1.0, hi + 1.0
    pad = 0.02 * (hi - lo)
    bins = np.linspace(lo - pad, hi + pad, 26)
    fig = Figure(figsize=(7.5, 4.6), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for si, name in enumerate(str(s) for s in ds["strategy"].values):
        c = _colour(name, si)
        ax.hist(final[si], bins=bins, color=c, alpha=0.5, label=f"{name} (mean {final[si].mean():.1f} %)")
        ax.axvline(final[si].mean(), color=c, lw=1.2, ls="--")
    ax.set_xlabel("final success (% of targets detected)")
    ax.set_ylabel("realizations")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{ds.attrs.get('scenario', 'tisearch')}: final success over {final.shape[1]} realizations",
                 fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _delayed_figure(results: dict[str, xr.Dataset], strategy: str) -> Figure:
    if not results:
        raise InputError("delayed results", "results", "at least one delay label with its Dataset", "{}")
    labels = order_delays(results)
    fig = Figure(figsize=(12.0, 4.8), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax_a, ax_b = fig.subplots(1, 2)
    gains = {}
    palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
    for li, label in enumerate(labels):
        ds = results[label]
        src = _source(ds)
        _require(ds, ("strategy", "success", "time", "day", "window_end"), src)
        si = _strategy_index(ds, strategy, src)
        start = _ns(ds["day"].values)[0]
        days = (_ns(ds["time"].values) - start) / _DAY_NS
        s = 100.0 * np.asarray(ds["success"].values[si], np.float64)
        lo, hi = np.percentile(s, [5.0, 95.0], axis=0)
        c = palette[li % len(palette)]
        ax_a.fill_between(days, lo, hi, color=c, alpha=0.18, lw=0)
        ax_a.plot(days, s.mean(axis=0), color=c, lw=2.0, label=label)
        ends = 100.0 * window_success(ds, strategy)  # (R, D)
        gains[label] = np.diff(ends, axis=1, prepend=0.0).mean(axis=0)
    ax_a.set_xlabel("days since the search start")
    ax_a.set_ylabel("success (% of targets detected)")
    ax_a.set_ylim(bottom=0.0)
    ax_a.set_title(f"(A) {strategy}: mean success, band 5-95 %", fontsize=10)
    ax_a.legend(title="delay", fontsize=8)
    ax_a.grid(alpha=0.3)
    n_days = max(g.size for g in gains.values())
    width = 0.8 / len(labels)
    for li, label in enumerate(labels):
        g = gains[label]
        x = np.arange(1, g.size + 1) + (li - (len(labels) - 1) / 2.0) * width
        ax_b.bar(x, g, width=width, color=palette[li % len(palette)], label=label)
    ax_b.set_xticks(np.arange(1, n_days + 1))
    ax_b.set_xlabel("search day")
    ax_b.set_ylabel("mean success gained that day (% of targets)")
    ax_b.set_title(f"(B) {strategy}: daily success increments", fontsize=10)
    ax_b.legend(title="delay", fontsize=8)
    ax_b.grid(alpha=0.3, axis="y")
    fig.suptitle("Effect of a delayed search start", fontsize=11)
    return fig


# --- helpers ------------------------------------------------------------------------------------


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Saved at the figure's own dpi and without a tight bbox, so display coordinates are PNG pixels.
    fig.savefig(path, dpi=fig.dpi, format="png")
    fig.clear()
    return path


def _source(ds: xr.Dataset) -> str:
    return str(ds.encoding.get("source", "results"))


def _require(ds: xr.Dataset, names, src: str) -> None:
    missing = [n for n in names if n not in ds.variables]
    if missing:
        raise InputError(src, missing[0], "a results Dataset as written by `tisearch run`", "absent")


def _day_index(ds: xr.Dataset, day, src: str) -> int:
    n = ds.sizes["day"]
    if isinstance(day, bool) or not isinstance(day, (int, np.integer)) or not 0 <= int(day) < n:
        raise InputError(src, "day", f"a search-day index 0..{n - 1}", day)
    return int(day)


def _strategy_index(ds: xr.Dataset, strategy: str, src: str) -> int:
    names = [str(s) for s in ds["strategy"].values]
    if strategy not in names:
        raise InputError(src, "strategy", f"one of {names}", strategy)
    return names.index(strategy)


def _ns(values) -> np.ndarray:
    return np.asarray(values).astype("datetime64[ns]").astype(np.int64)


def _str(v) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    return v.decode() if isinstance(v, bytes) else str(v)


def _colour(name: str, index: int) -> str:
    return STRATEGY_COLOURS.get(name, _SPARE_COLOURS[index % len(_SPARE_COLOURS)])


def _panel_grid(n: int) -> tuple[int, int]:
    """(rows, columns): 1 x n up to three panels, 2 x 2 for four, then rows of three."""
    if n <= 3:
        return 1, max(n, 1)
    if n == 4:
        return 2, 2
    return int(np.ceil(n / 3)), 3


def _extent_km(ds: xr.Dataset) -> tuple[float, float, float, float]:
    x = np.asarray(ds["x"].values, np.float64)
    y = np.asarray(ds["y"].values, np.float64)
    hx = 0.5 * (x[1] - x[0]) if x.size > 1 else float(ds.attrs.get("dx_m", 1.0)) / 2
    hy = 0.5 * (y[1] - y[0]) if y.size > 1 else hx
    return (x[0] - hx) / 1e3, (x[-1] + hx) / 1e3, (y[0] - hy) / 1e3, (y[-1] + hy) / 1e3


def _log_norm(p: np.ndarray) -> LogNorm | None:
    vmax = float(np.nanmax(p)) * 1e6 if p.size else 0.0
    if not vmax > 0.0:
        return None
    return LogNorm(vmin=vmax * 10.0**-LOG_DECADES, vmax=vmax)


def _draw_density(ax, ds: xr.Dataset, p: np.ndarray, norm, cmap: str, alpha: float):
    if norm is None:
        return None
    km2 = p * 1e6  # m^-2 to km^-2, to match the km axes
    shown = np.ma.masked_where(~(km2 >= norm.vmin), km2)  # zeros and NaN too: left transparent
    return ax.imshow(shown, origin="lower", extent=_extent_km(ds), norm=norm, cmap=cmap, alpha=alpha,
                     interpolation="nearest", zorder=1)


def _rings(wkt: str) -> list[np.ndarray]:
    """The rings (exteriors and holes) of every polygon in a WKT string, as (n, 2) arrays in m."""
    if not wkt or not wkt.strip():
        return []
    try:
        geom = shapely.wkt.loads(wkt)
    except shapely.errors.ShapelyError as exc:
        raise InputError("results", "polygon", "a WKT polygon in plane metres", wkt[:60]) from exc
    rings = []
    for g in getattr(geom, "geoms", [geom]):
        if isinstance(g, shapely.Polygon):
            rings.append(np.asarray(g.exterior.coords))
            rings.extend(np.asarray(h.coords) for h in g.interiors)
        elif isinstance(g, (shapely.LineString, shapely.LinearRing)):
            rings.append(np.asarray(g.coords))
        elif hasattr(g, "geoms"):
            rings.extend(_rings(g.wkt))
    return rings


def _draw_wkt(ax, wkt: str, edge, face=None, alpha: float = 1.0, ls: str = "-", lw: float = 1.0) -> bool:
    rings = _rings(wkt)
    for ring in rings:
        if face is not None:
            ax.fill(ring[:, 0] / 1e3, ring[:, 1] / 1e3, color=face, alpha=alpha, lw=0, zorder=2)
        ax.plot(ring[:, 0] / 1e3, ring[:, 1] / 1e3, color=edge, ls=ls, lw=lw, zorder=2.5)
    return bool(rings)


def _draw_strategy_area(ax, ds: xr.Dataset, name: str, day: int | None) -> None:
    """The region a lawnmower strategy was given (reported, hull or matched), thin and grey."""
    var = {"lawnmower-reported": "reported_polygon", "lawnmower-hull": "hull_polygon",
           "lawnmower-matched": "matched_polygon"}.get(name)
    if var is None or var not in ds:
        return
    days = range(ds.sizes["day"]) if day is None else [day]
    for d in days:
        _draw_wkt(ax, _str(ds[var].values[d]), edge=REPORTED_COLOUR, ls="--", lw=0.6)


def _nice_step(span: float, target: int = 5) -> float:
    for s in _NICE_DEGREES:
        if span / s <= target:
            return s
    return _NICE_DEGREES[-1]


def _graticule(ax, ds: xr.Dataset, fontsize: float = 7) -> None:
    if "lon" not in ds.variables or "lat" not in ds.variables:
        return
    xk = np.asarray(ds["x"].values, np.float64) / 1e3
    yk = np.asarray(ds["y"].values, np.float64) / 1e3
    if xk.size < 2 or yk.size < 2:
        return
    for var, fmt in (("lon", _fmt_lon), ("lat", _fmt_lat)):
        v = np.asarray(ds[var].values, np.float64)
        if not np.isfinite(v).all():
            continue
        lo, hi = float(v.min()), float(v.max())
        step = _nice_step(hi - lo)
        levels = np.arange(np.ceil(lo / step) * step, hi, step)
        if levels.size == 0:
            continue
        cs = ax.contour(xk, yk, v, levels=levels, colors="0.4", linewidths=0.5, linestyles=":", zorder=2.2)
        ax.clabel(cs, fmt=fmt, fontsize=fontsize, inline=True)


def _fmt_lon(v: float) -> str:
    return f"{abs(v):g}°{'E' if v >= 0 else 'W'}"


def _fmt_lat(v: float) -> str:
    return f"{abs(v):g}°{'N' if v >= 0 else 'S'}"


def _map_axes(ax, ds: xr.Dataset) -> None:
    x0, x1, y0, y1 = _extent_km(ds)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.tick_params(labelsize=7)


def _tracked_targets(ds: xr.Dataset, realization: int):
    """(target_time ns, x, y) of a tracked realization, or None when its targets were not stored."""
    needed = ("tracked", "target_x", "target_y", "target_time", "detection_time")
    if not all(n in ds.variables for n in needed):
        return None
    k = np.nonzero(np.asarray(ds["tracked"].values) == realization)[0]
    if k.size == 0:
        return None
    return (_ns(ds["target_time"].values), np.asarray(ds["target_x"].values[k[0]], np.float64),
            np.asarray(ds["target_y"].values[k[0]], np.float64))


def _interp_positions(tt_ns, tx, ty, when_ns, mask) -> tuple[np.ndarray, np.ndarray]:
    """Target positions at their own times (linear in time between stored samples)."""
    idx = np.nonzero(mask)[0]
    t = (tt_ns - tt_ns[0]).astype(np.float64)
    w = (np.asarray(when_ns)[idx] - tt_ns[0]).astype(np.float64)
    px = np.array([np.interp(w[i], t, tx[:, j]) for i, j in enumerate(idx)])
    py = np.array([np.interp(w[i], t, ty[:, j]) for i, j in enumerate(idx)])
    return px, py


def _shade_windows(ax, ds: xr.Dataset) -> None:
    for a, b in zip(np.asarray(ds["day"].values).astype("datetime64[ns]"),
                    np.asarray(ds["window_end"].values).astype("datetime64[ns]"), strict=True):
        ax.axvspan(a, b, color=WINDOW_SHADE, lw=0, zorder=0)


def _date_axis(ax) -> None:
    loc = mdates.AutoDateLocator(minticks=3, maxticks=10)
    ax.xaxis.set_major_locator(loc)
    ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))
    ax.set_xlabel("time (UTC)")
