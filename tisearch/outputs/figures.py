"""Static figures of a results file: the paper's Figs. 3-8 and 10, as PNG files.

Every figure is built on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, never
through ``pyplot``: no window is opened, no global figure list keeps it alive, and the figure is
released as soon as it has been saved. Each public function writes one PNG and returns its path.

Maps are drawn in the search plane, in kilometres (the results store metres), zoomed to where
the density and the aircraft are, with the shared lon/lat graticule ("98°E", "30°S";
:mod:`tisearch.outputs.style`). Densities are shown in km^-2 on a log scale spanning
:data:`LOG_DECADES` decades below the maximum; cells below that (zeros included) are left
transparent. Strategy colours come from the strategy table. Aircraft tracks are drawn above the
targets; found targets are small hollow rings, so a panel where most are found still shows the
tracks. Time axes carry dates; success.png squeezes the nights between search windows.
Every PNG is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.dates as mdates
import numpy as np
import shapely
import shapely.wkt
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FixedLocator, MaxNLocator

from tisearch.errors import InputError
from tisearch.outputs import style
from tisearch.outputs.atomic import atomic_output
from tisearch.outputs.report import order_delays, window_success
from tisearch.outputs.results import ns as _ns
from tisearch.outputs.results import source as _source
from tisearch.outputs.results import text as _str

FOUND_COLOUR = style.FOUND
UNFOUND_COLOUR = style.ADRIFT
SPLASH_COLOUR = style.SPLASH
REPORTED_COLOUR = style.REPORTED
HULL_COLOUR = style.HULL
WINDOW_SHADE = "0.92"
NIGHT_SHADE = "0.80"
LOG_DECADES = 4.0
DPI = 100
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
    _map_axes(ax, ds, _map_box(ds))
    _graticule(ax, ds)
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
    n = len(strategies)
    nrows, ncols = _panel_grid(n)
    key_slot = nrows * ncols > n
    box = _map_box(ds)
    panel_w = 4.6
    panel_h = float(np.clip(panel_w * (box[3] - box[1]) / (box[2] - box[0]), 2.4, 6.5))
    height = round(((panel_h + 0.5) * nrows + 0.4 + (0.0 if key_slot else 0.5)) * DPI) / DPI  # whole pixels
    fig = Figure(figsize=(panel_w * ncols, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    p0 = np.asarray(ds["density_day"].values[0], np.float64) if "density_day" in ds else None
    norm = _log_norm(p0) if p0 is not None else None
    targets = _tracked_targets(ds, realization)
    in_span = (track_ns >= t_lo) & (track_ns <= t_hi)
    for si, (ax, name) in enumerate(zip(axes, strategies, strict=False)):
        if p0 is not None:
            _draw_density(ax, ds, p0, norm, cmap="Blues", alpha=0.4)
        _draw_strategy_area(ax, ds, name, day)
        colour = style.colour(name)
        if targets is not None and t_end is not None:
            tt_ns, tx, ty = targets
            det = _ns(ds["detection_time"].values[si, r])
            detected = det != np.iinfo(np.int64).min  # NaT
            # Rings: found within the shown span; dots: still adrift at its end (found earlier: neither).
            found = detected & (det >= t_lo) & (det <= t_hi)
            missed = ~(detected & (det <= t_hi))
            fx, fy = _interp_positions(tt_ns, tx, ty, det, found)
            ux, uy = _interp_positions(tt_ns, tx, ty, np.full(det.shape, t_end), missed)
            ax.plot(ux / 1e3, uy / 1e3, ls="none", marker="o", ms=1.6, mew=0, color=UNFOUND_COLOUR, zorder=3)
            ax.plot(fx / 1e3, fy / 1e3, ls="none", marker="o", ms=4.0, mew=0.8, mfc="none", mec=FOUND_COLOUR,
                    zorder=3.5)
        ax_x = np.asarray(ds["agent_x"].values[si, r], np.float64)[in_span] / 1e3
        ax_y = np.asarray(ds["agent_y"].values[si, r], np.float64)[in_span] / 1e3
        # Above the targets. NaN rows (no flight) break each line, so nights and idle aircraft leave
        # no connecting stroke.
        for a in range(ax_x.shape[1]):
            ax.plot(ax_x[:, a], ax_y[:, a], color=colour, lw=0.9, alpha=0.95, zorder=4)
        _map_axes(ax, ds, box)
        _graticule(ax, ds, fontsize=6)
        ax.set_title(f"{style.label(name)}: success {100.0 * success_end[si]:.1f} %", fontsize=10, color=colour)
    handles = [Line2D([], [], color=style.colour(s), lw=1.5, label=f"aircraft tracks, {style.label(s)}")
               for s in strategies]
    handles += [Line2D([], [], ls="none", marker="o", ms=5, mew=1.0, mfc="none", mec=FOUND_COLOUR,
                       label="target found"),
                Line2D([], [], ls="none", marker="o", ms=3, mew=0, color=UNFOUND_COLOUR,
                       label="target still adrift at the end"),
                Line2D([], [], color=REPORTED_COLOUR, ls="--", lw=0.8, label="area a lawnmower was given"),
                Patch(facecolor="#6baed6", alpha=0.6, label="target density, first search day (log)")]
    if key_slot:
        key = axes[n]
        key.set_visible(True)
        key.axis("off")
        key.legend(handles=handles, loc="center", fontsize=8, title="key", frameon=False)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)), fontsize=7)
    note = "" if targets is not None else " (targets not stored for this realization)"
    fig.suptitle(f"{ds.attrs.get('scenario', 'tisearch')}: aircraft tracks, realization {realization}, "
                 f"{when}{note}", fontsize=11)
    return fig


def _success_figure(ds: xr.Dataset) -> Figure:
    src = _source(ds)
    _require(ds, ("strategy", "success", "time", "day", "window_end"), src)
    fig = Figure(figsize=(9.0, 4.8), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    time = np.asarray(ds["time"].values).astype("datetime64[ns]")
    _squeeze_nights(ax, ds, time)
    top = 0.0
    for si, name in enumerate(str(s) for s in ds["strategy"].values):
        s = 100.0 * np.asarray(ds["success"].values[si], np.float64)
        lo, hi = np.percentile(s, [5.0, 95.0], axis=0)
        c = style.colour(name)
        ax.fill_between(time, lo, hi, color=c, alpha=0.18, lw=0, zorder=2)
        ax.plot(time, s.mean(axis=0), color=c, lw=2.0, label=style.label(name), zorder=3)
        top = max(top, float(hi.max()))
    ax.set_xlim(time[0], time[-1])
    ax.set_ylim(0.0, min(100.0, top + 5.0))
    ax.set_ylabel("success (% of targets detected)")
    ax.set_title(f"{ds.attrs.get('scenario', 'tisearch')}: success rate, mean over "
                 f"{ds.sizes['realization']} realizations (band: 5-95 %)", fontsize=10)
    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(color=WINDOW_SHADE, label="search window"),
                Patch(facecolor="white", edgecolor=NIGHT_SHADE, hatch="///", label="night, squeezed")]
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return fig


def _histogram_figure(ds: xr.Dataset) -> Figure:
    """One row per strategy on a shared axis, so overlapping distributions stay readable."""
    src = _source(ds)
    _require(ds, ("strategy", "success"), src)
    final = 100.0 * np.asarray(ds["success"].values[:, :, -1], np.float64)
    lo, hi = float(final.min()), float(final.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 1.0, hi + 1.0
    pad = 0.02 * (hi - lo)
    bins = np.linspace(lo - pad, hi + pad, 26)
    names = [str(s) for s in ds["strategy"].values]
    fig = Figure(figsize=(7.5, 1.0 + 0.95 * len(names)), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for si, (ax, name) in enumerate(zip(axes, names, strict=True)):
        c = style.colour(name)
        ax.hist(final[si], bins=bins, color=c, alpha=0.85, edgecolor="white", linewidth=0.5)
        ax.axvline(final[si].mean(), color="0.2", lw=1.0, ls="--")
        ax.text(0.01, 0.92, f"{style.label(name)}: mean {final[si].mean():.1f} %", transform=ax.transAxes,
                ha="left", va="top", fontsize=8, color=c, fontweight="bold")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=3))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, axis="x")
    axes[-1].set_xlabel("final success (% of targets detected); dashed: the mean")
    fig.supylabel("realizations", fontsize=9)
    fig.suptitle(f"{ds.attrs.get('scenario', 'tisearch')}: final success over {final.shape[1]} realizations",
                 fontsize=10)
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


# --- the drift analyst's density map ---------------------------------------------------------


def kde_density(p: np.ndarray, dx_m: float, n_tracers: int) -> tuple[np.ndarray, float]:
    """A kernel density estimate from a histogram density at a bandwidth suited to the tracer count.

    With n tracers in cells much smaller than their spacing, a histogram is mostly noise (cells of
    0-3 tracers). Scott's rule for two dimensions gives the bandwidth
    h = n^(-1/6) sqrt((var_x + var_y) / 2) (the variances of the tracer cloud); the histogram is
    convolved with a Gaussian of that width (a binned KDE; mass that spreads past the grid's edge
    is lost, as for any estimate drawn on a finite map).

    Parameters
    ----------
    p : numpy.ndarray, shape (ny, nx)
        Density on square cells (m-2), as in density.nc.
    dx_m : float
        Cell size (m).
    n_tracers : int
        How many tracers made it (the effective sample size).

    Returns
    -------
    (numpy.ndarray, float)
        The estimate (m-2, same grid) and the bandwidth h (m).
    """
    from scipy.ndimage import gaussian_filter

    p = np.where(np.isfinite(p), np.asarray(p, np.float64), 0.0)
    mass = p.sum()
    if mass <= 0 or n_tracers < 2:
        return p, 0.0
    yy, xx = np.indices(p.shape, dtype=np.float64)
    w = p / mass
    mx, my = (w * xx).sum(), (w * yy).sum()
    var = 0.5 * ((w * (xx - mx) ** 2).sum() + (w * (yy - my) ** 2).sum()) * dx_m**2
    h = float(n_tracers ** (-1.0 / 6.0) * np.sqrt(var))
    if h < 0.5 * dx_m:  # the cells are coarse enough already
        return p, h
    return gaussian_filter(p, sigma=h / dx_m, mode="constant", truncate=4.0), h


def plot_drift_density(ds: xr.Dataset, path) -> Path:
    """density.png of ``tisearch drift SCENARIO``: the drifted density, as a KDE, with the splash area.

    Parameters
    ----------
    ds : xarray.Dataset
        A density.nc Dataset (``density`` on ``y``, ``x``, optionally with a length-1 ``time``;
        attributes ``tracers_adrift`` or ``tracers``, ``splash_polygon``, ``crs_proj4``, ``title``).
    path : str or Path
        PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    src = _source(ds)
    _require(ds, ("density", "x", "y"), src)
    da = ds["density"]
    if "time" in da.dims:
        da = da.isel(time=0)
    x = np.asarray(ds["x"].values, np.float64)
    dx = float(x[1] - x[0]) if x.size > 1 else float(ds.attrs.get("dx_m", 1.0))
    n = int(ds.attrs.get("tracers_adrift", ds.attrs.get("tracers", 0)))
    est, h = kde_density(np.asarray(da.values, np.float64), dx, n)
    fig = Figure(figsize=(7.5, 6.5), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # Linear, from 1 % of the peak: the estimate is smooth, and a log scale would paint its
    # Gaussian flanks as broadly as its core.
    peak = float(np.nanmax(est)) * 1e6 if est.size else 0.0
    norm = Normalize(vmin=0.01 * peak, vmax=peak) if peak > 0 else None
    im = _draw_density(ax, ds, est, norm, cmap="viridis", alpha=1.0)
    if im is not None:
        fig.colorbar(im, ax=ax, shrink=0.85, label="target density p (km$^{-2}$)")
    handles = []
    if _draw_wkt(ax, ds.attrs.get("splash_polygon", ""), edge=SPLASH_COLOUR, lw=2.0):
        handles.append(Line2D([], [], color=SPLASH_COLOUR, lw=2.0, label="splash area"))
    box = _density_box(ds, est, norm)
    _map_axes(ax, ds, box)
    _graticule(ax, ds)
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.85)
    when = ""
    if "time" in ds.coords:
        when = np.datetime_as_string(np.datetime64(np.asarray(ds["time"].values).ravel()[0], "m"), unit="m")
    ax.set_title(f"{ds.attrs.get('title', 'drifted density')} at {when or ds.attrs.get('time', '?')} UTC\n"
                 f"kernel density estimate of {n} tracers, Gaussian bandwidth {h / 1e3:.1f} km (Scott's rule)",
                 fontsize=9)
    return _save(fig, path)


# --- helpers ------------------------------------------------------------------------------------


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    # Saved at the figure's own dpi and without a tight bbox, so display coordinates are PNG pixels.
    with atomic_output(path, ".png") as tmp:
        fig.savefig(tmp, dpi=fig.dpi, format="png")
    fig.clear()
    return path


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


def _map_box(ds: xr.Dataset) -> tuple[float, float, float, float]:
    """The plane box (m) a results map shows: the density, the tracks and the searched areas."""
    x0, y0, x1, y1 = style.map_extent(ds, LOG_DECADES)
    for var in ("reported_polygon", "hull_polygon", "matched_polygon"):
        if var in ds:
            for wkt in np.asarray(ds[var].values).ravel():
                for ring in _rings(_str(wkt)):
                    x0, y0 = min(x0, ring[:, 0].min()), min(y0, ring[:, 1].min())
                    x1, y1 = max(x1, ring[:, 0].max()), max(y1, ring[:, 1].max())
    g = _extent_km(ds)
    return max(x0, g[0] * 1e3), max(y0, g[2] * 1e3), min(x1, g[1] * 1e3), min(y1, g[3] * 1e3)


def _density_box(ds: xr.Dataset, p: np.ndarray, norm) -> tuple[float, float, float, float]:
    """The plane box (m) of the density above the colour scale's floor and the splash area, plus a margin."""
    x, y = np.asarray(ds["x"].values, np.float64), np.asarray(ds["y"].values, np.float64)
    g = _extent_km(ds)
    if norm is None:
        return g[0] * 1e3, g[2] * 1e3, g[1] * 1e3, g[3] * 1e3
    rows, cols = np.nonzero(p * 1e6 >= norm.vmin)
    xs, ys = [x[cols.min()], x[cols.max()]], [y[rows.min()], y[rows.max()]]
    for ring in _rings(ds.attrs.get("splash_polygon", "")):
        xs += [ring[:, 0].min(), ring[:, 0].max()]
        ys += [ring[:, 1].min(), ring[:, 1].max()]
    m = style.ZOOM_MARGIN * max(max(xs) - min(xs), max(ys) - min(ys))
    return (max(min(xs) - m, g[0] * 1e3), max(min(ys) - m, g[2] * 1e3), min(max(xs) + m, g[1] * 1e3),
            min(max(ys) + m, g[3] * 1e3))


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


def _graticule(ax, ds: xr.Dataset, fontsize: float = 7) -> None:
    """The shared graticule (tisearch.outputs.style) over the axes' current limits, labelled at the edges."""
    proj4 = ds.attrs.get("crs_proj4")
    if not proj4:
        return
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    box = dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.7)
    for g in style.graticule(str(proj4), (x0 * 1e3, y0 * 1e3, x1 * 1e3, y1 * 1e3)):
        ax.plot(g.xy[:, 0] / 1e3, g.xy[:, 1] / 1e3, color=style.GRATICULE, lw=0.5, ls=":", zorder=2.2)
        if g.anchor is None:
            continue
        if g.kind == "lon":
            ax.annotate(g.text, (g.anchor[0] / 1e3, y1), xytext=(0, -2), textcoords="offset points", ha="center",
                        va="top", fontsize=fontsize, color="0.25", bbox=box, zorder=6, annotation_clip=True)
        else:
            ax.annotate(g.text, (x0, g.anchor[1] / 1e3), xytext=(2, 0), textcoords="offset points", ha="left",
                        va="center", fontsize=fontsize, color="0.25", bbox=box, zorder=6, annotation_clip=True)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


def _map_axes(ax, ds: xr.Dataset, box_m=None) -> None:
    """Equal-scale plane axes in km over ``box_m`` (xmin, ymin, xmax, ymax, m; default the grid)."""
    if box_m is None:
        x0, x1, y0, y1 = _extent_km(ds)
    else:
        x0, y0, x1, y1 = (v / 1e3 for v in box_m)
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


def _squeeze_nights(ax, ds: xr.Dataset, time: np.ndarray) -> None:
    """A date axis on which the search windows take the width and each night a sliver.

    The axis scale is piecewise linear in time (:func:`tisearch.outputs.style.compressed_time`);
    ticks sit at every window's start, labelled with its date and time (UTC); windows are shaded,
    nights hatched.
    """
    ws = mdates.date2num(np.asarray(ds["day"].values).astype("datetime64[ns]"))
    we = mdates.date2num(np.asarray(ds["window_end"].values).astype("datetime64[ns]"))
    order = np.argsort(ws)
    ws, we = ws[order], we[order]
    t = mdates.date2num(time)
    kt, ku = style.compressed_time(ws, we, float(t[0]), float(t[-1]))

    def fwd(v):
        return _interp_linear(v, kt, ku)

    def inv(u):
        return _interp_linear(u, ku, kt)

    ax.set_xscale("function", functions=(fwd, inv))
    for i, (a, b) in enumerate(zip(ws, we, strict=True)):
        ax.axvspan(a, b, color=WINDOW_SHADE, lw=0, zorder=0)
        nxt = ws[i + 1] if i + 1 < ws.size else None
        if nxt is not None and nxt > b:
            ax.axvspan(b, nxt, facecolor="white", edgecolor=NIGHT_SHADE, hatch="///", lw=0, zorder=0)
    step = max(1, int(np.ceil(ws.size / 10)))
    ax.xaxis.set_major_locator(FixedLocator(ws[::step]))
    ax.xaxis.set_major_formatter(mdates.DateFormatter("%d %b\n%H:%M"))
    ax.xaxis.set_minor_locator(FixedLocator(we))
    ax.tick_params(axis="x", labelsize=8)
    ax.set_xlabel("time (UTC); nights between search windows squeezed")


def _interp_linear(v, xp, fp):
    """np.interp, extended linearly past both ends (a scale must be invertible everywhere)."""
    v = np.asarray(v, np.float64)
    out = np.interp(v, xp, fp)
    lo = (fp[1] - fp[0]) / (xp[1] - xp[0])
    hi = (fp[-1] - fp[-2]) / (xp[-1] - xp[-2])
    out = np.where(v < xp[0], fp[0] + (v - xp[0]) * lo, out)
    return np.where(v > xp[-1], fp[-1] + (v - xp[-1]) * hi, out)
