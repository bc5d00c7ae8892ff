"""Headless search videos (the paper's supplementary Videos 1 and 2) from a results file.

A frame shows every strategy side by side on the same map, zoomed to where the density and the
aircraft are: the drifting target density (log colour scale, shared colour bar), the reported
and hull areas in grey, targets still adrift as small dots and found ones as small hollow green
rings, and above them the aircraft (white dots) with their last hour of track in the
strategy's colour; a km scale bar and a lon/lat graticule ("98°E", "30°S", as in the figures).
A key of the symbols fills the empty panel slot when there is one. A header gives the UTC time,
the day of the search and each strategy's success rate; a strip below draws the success curves
up to the current time, its axis labelled with dates.

Everything is drawn with OpenCV into numpy arrays (no display, no GUI toolkit). The video is
H.264 (yuv420p, index at the front so browsers play it while it loads) through imageio-ffmpeg's
ffmpeg; only when no ffmpeg can be found is it MPEG-4 Part 2 from ``cv2.VideoWriter`` (logged).
Frames come only from ``results.nc``, so a video can be made again at another size or speed
without rerunning the search.

Times inside this module are float seconds since the first success sample (``ds.time[0]``);
``numpy.datetime64`` appears only at the public edges.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import xarray as xr

from tisearch.errors import InputError
from tisearch.outputs import style
from tisearch.outputs.atomic import atomic_output
from tisearch.outputs.results import ns as _ns
from tisearch.outputs.results import open_results as _open_results
from tisearch.outputs.results import source as _source

# --- colours (BGR) ------------------------------------------------------------------------
# The density colour map (plasma) never produces pure green or pure white, and the frame chrome
# is grey, so a found-target ring and an aircraft are the only pixels of exactly these colours:
# tests (and a reviewer's eye) can find them unambiguously. Strategy colours come from the
# strategy table (tisearch.outputs.style).
FOUND_COLOUR = (0, 255, 0)
AGENT_COLOUR = (255, 255, 255)
AGENT_OUTLINE = (20, 20, 20)
TARGET_COLOUR = (235, 235, 235)
REPORTED_COLOUR = (205, 205, 205)
HULL_COLOUR = (150, 150, 150)
MATCHED_COLOUR = (120, 120, 120)
GRATICULE_COLOUR = (115, 115, 115)
BACKGROUND = (22, 22, 22)
MAP_EMPTY = (45, 38, 34)  # cells below the colour scale: dark slate, not the map's lowest colour
TEXT_COLOUR = (235, 235, 235)
DIM_TEXT = (160, 160, 160)
WINDOW_SHADE = (48, 48, 48)
COLORMAP = cv2.COLORMAP_PLASMA

TRAIL_SECONDS = 3600.0  # the agents' trail: their last hour of flight
LOG_DECADES = 4.0  # the density colour scale spans this many decades below the global maximum
FONT = cv2.FONT_HERSHEY_SIMPLEX

_NICE_KM = [0.5, 1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000, 2000]

_REQUIRED = (
    "strategy", "time", "day", "window_end", "x", "y", "tracked", "realization", "track_time",
    "target_time", "density_time", "success", "detection_time", "agent_x", "agent_y",
    "target_x", "target_y", "density",
)


# --- public API -------------------------------------------------------------------------------


def frame_times(ds: xr.Dataset, fps: float, speed: float, night_seconds: float = 3.0) -> np.ndarray:
    """Simulation time of every video frame.

    Inside the search windows the video runs at ``speed`` simulated seconds per video second;
    each gap between windows, and the lead-in from the first success sample to the first
    window, is shown in ``night_seconds`` of video whatever its length. The last frame is the
    end of the last window.

    Parameters
    ----------
    ds : xarray.Dataset
        Results (``day``, ``window_end`` and ``time`` are used).
    fps : float
        Video frames per second (1/s), > 0.
    speed : float
        Simulated seconds per video second inside the windows (s/s), > 0.
    night_seconds : float
        Video seconds (s) given to each gap and to the lead-in; 0 skips them.

    Returns
    -------
    numpy.ndarray of datetime64[ns]
        Non-decreasing frame times.
    """
    src = _source(ds)
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(src, "fps", "a positive number of frames per second", fps)
    if not (np.isfinite(speed) and speed > 0):
        raise InputError(src, "speed", "positive simulated seconds per video second", speed)
    if not (np.isfinite(night_seconds) and night_seconds >= 0):
        raise InputError(src, "night_seconds", "a non-negative number of video seconds", night_seconds)
    for name in ("time", "day", "window_end"):
        if name not in ds.variables:
            raise InputError(src, name, "a variable of the results.nc schema", "missing")
    ws, we = _windows_ns(ds, src)
    t0 = int(np.asarray(ds["time"].values, "datetime64[ns]").astype(np.int64)[0])
    step = max(1, round(speed / fps * 1e9))  # ns of simulated time per frame in a window
    n_fast = round(night_seconds * fps)

    def fast(a: int, b: int) -> list[np.ndarray]:
        # A gap of any length gets the same number of evenly spaced frames.
        if b <= a or n_fast == 0:
            return []
        return [a + (np.arange(n_fast, dtype=np.int64) * (b - a)) // n_fast]

    parts = fast(t0, int(ws[0]))
    for i in range(len(ws)):
        a, b = int(ws[i]), int(we[i])
        n = -(-(b - a) // step)  # ceil: every frame strictly before the window end
        parts.append(a + np.arange(n, dtype=np.int64) * step)
        if i + 1 < len(ws):
            parts += fast(b, int(ws[i + 1]))
    parts.append(np.array([int(we[-1])], np.int64))
    return np.concatenate(parts).astype("datetime64[ns]")


def render_frame(ds: xr.Dataset, t, realization: int, size, layout_cache: dict | None = None) -> np.ndarray:
    """Draw the frame at simulation time ``t``.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset (the results.nc schema).
    t : numpy.datetime64 or str
        Simulation time (UTC).
    realization : int
        Realization number; must be one of ``ds.tracked``.
    size : (int, int) or str
        Frame width and height in pixels, or ``"WxH"``.
    layout_cache : dict, optional
        Pass the same dict for every frame of a video: the layout, the static chrome and the
        realization's arrays are built once and kept there.

    Returns
    -------
    numpy.ndarray
        BGR uint8 image of shape (height, width, 3).
    """
    scene = _scene(ds, realization, _check_size(size, _source(ds)), layout_cache)
    return scene.render(scene.seconds(t))


def panel_transform(ds: xr.Dataset, size, strategy, layout_cache: dict | None = None):
    """Map plane metres to frame pixel coordinates in one strategy's panel.

    Parameters
    ----------
    ds : xarray.Dataset
        Results dataset.
    size : (int, int) or str
        Frame width and height in pixels.
    strategy : int or str
        Panel index (order of ``ds.strategy``) or strategy name.
    layout_cache : dict, optional
        As for `render_frame`.

    Returns
    -------
    callable
        ``f(x_m, y_m) -> (col, row)``: float pixel coordinates (column, row) of plane points
        (metres); ``np.rint`` gives the pixel a marker at that point is centred on.
    """
    layout = _layout(ds, _check_size(size, _source(ds)), layout_cache)
    names = layout.strategies
    if isinstance(strategy, str):
        if strategy not in names:
            raise InputError(_source(ds), "strategy", f"one of {names}", strategy)
        k = names.index(strategy)
    else:
        k = int(strategy)
        if not 0 <= k < len(names):
            raise InputError(_source(ds), "strategy", f"a panel index 0..{len(names) - 1}", strategy)
    ox, oy = layout.panel_origin[k]

    def to_pixels(x_m, y_m):
        col, row = layout.to_map(np.asarray(x_m, float), np.asarray(y_m, float))
        return col + ox, row + oy

    return to_pixels


def render_video(
    results,
    out_path,
    realization: int = 0,
    fps: float = 25,
    speed: float = 600.0,
    size=(1280, 720),
    frames_dir=None,
    log=print,
    *,
    night_seconds: float = 3.0,
    transcode_h264: bool = False,
) -> dict:
    """Render a search video from a results file.

    Parameters
    ----------
    results : str, Path or xarray.Dataset
        A results directory (holding results.nc), a results.nc path, or an open dataset.
    out_path : str or Path
        The ``.mp4`` to write; written to a temporary file in the same directory and moved
        into place only when complete, so a failed render leaves no (or the old) file.
    realization : int
        Realization to show; its targets must be stored (one of ``ds.tracked``).
    fps : float
        Frames per second of video (1/s).
    speed : float
        Simulated seconds per video second inside the search windows (s/s).
    size : (int, int) or str
        Frame width and height in pixels (even, at least 240 x 180), or ``"WxH"``.
    frames_dir : str or Path, optional
        Also write every frame there as ``frame_NNNNNN.png``.
    log : callable
        Receives one-line progress and codec messages.
    night_seconds : float
        Video seconds (s) for each gap between windows and for the lead-in.
    transcode_h264 : bool
        Kept for the ``--h264`` flag; H.264 is now the default whenever ffmpeg is found.

    Returns
    -------
    dict
        ``{"frames": n, "codec": "avc1" | "mp4v", "size": (w, h), "fps": fps, "path": out_path}``.
    """
    ds, src, opened = _open_results(results)
    try:
        wh = _check_size(size, src)
        out = Path(out_path)
        if out.suffix.lower() != ".mp4":
            raise InputError(str(out), "--out", "a file name ending in .mp4", out.suffix or "no suffix")
        cache: dict = {}
        scene = _scene(ds, realization, wh, cache)  # validates the realization before any file exists
        times = frame_times(ds, fps, speed, night_seconds)
        out.parent.mkdir(parents=True, exist_ok=True)
        if frames_dir is not None:
            frames_dir = Path(frames_dir)
            frames_dir.mkdir(parents=True, exist_ok=True)
        log(f"render: {len(times)} frames ({len(times) / fps:.1f} s of video) at {wh[0]}x{wh[1]}, "
            f"{fps:g} fps, {speed:g} sim-s per video-s, realization {realization}")
        secs = scene.seconds(times)
        with atomic_output(out, ".mp4") as tmp:
            enc = _Encoder(tmp, fps, wh, log)
            try:
                for k, ts in enumerate(secs):
                    img = scene.render(float(ts))
                    enc.write(img)
                    if frames_dir is not None:
                        png = frames_dir / f"frame_{k:06d}.png"
                        if not cv2.imwrite(str(png), img):
                            raise InputError(str(png), "--frames", "a writable directory", "write failed")
            finally:
                enc.close()
            if os.path.getsize(tmp) == 0:
                raise InputError(str(out), "video", "a non-empty mp4", "0 bytes written")
        out_codec = enc.codec
        log(f"render: wrote {out} ({len(times)} frames, codec {out_codec})")
        return {"frames": int(len(times)), "codec": out_codec, "size": wh, "fps": fps, "path": out}
    finally:
        if opened:
            ds.close()


# --- input ------------------------------------------------------------------------------------


def _check_size(size, src: str) -> tuple[int, int]:
    try:
        if isinstance(size, str):
            w, h = (int(v) for v in size.lower().split("x"))
        else:
            w, h = size
            if int(w) != w or int(h) != h:
                raise ValueError
            w, h = int(w), int(h)
    except (TypeError, ValueError):
        raise InputError(src, "size", "WIDTHxHEIGHT in whole pixels", size) from None
    # H.264 and MPEG-4 want even frame sides; below 240 x 180 nothing is legible.
    if w < 240 or h < 180 or w % 2 or h % 2 or w > 7680 or h > 4320:
        raise InputError(src, "size", "even width >= 240 and height >= 180 (at most 7680x4320)", f"{w}x{h}")
    return w, h


def _check_schema(ds: xr.Dataset, src: str) -> None:
    for name in _REQUIRED:
        if name not in ds.variables:
            raise InputError(src, name, "a variable of the results.nc schema", "missing")
    if "crs_proj4" not in ds.attrs:
        raise InputError(src, "crs_proj4", "a global attribute with the plane's PROJ string", "missing")
    x, y = np.asarray(ds["x"].values, float), np.asarray(ds["y"].values, float)
    if x.size < 2 or y.size < 2 or np.any(np.diff(x) <= 0) or np.any(np.diff(y) <= 0):
        raise InputError(src, "x, y", "ascending cell centres, at least 2 each")


def _windows_ns(ds: xr.Dataset, src: str) -> tuple[np.ndarray, np.ndarray]:
    ws, we = _ns(ds["day"].values), _ns(ds["window_end"].values)
    if ws.size == 0:
        raise InputError(src, "day", "at least one search window")
    order = np.argsort(ws)
    ws, we = ws[order], we[order]
    if np.any(we <= ws) or np.any(ws[1:] < we[:-1]):
        raise InputError(src, "window_end", "each window ending after it starts, windows not overlapping")
    return ws, we


# --- layout -----------------------------------------------------------------------------------


def _grid_shape(n: int) -> tuple[int, int]:
    """Columns and rows of panels: side by side up to three, then two rows (2 x 2, 3 x 2)."""
    if n <= 3:
        return n, 1
    if n == 4:
        return 2, 2
    cols = math.ceil(n / 2) if n <= 6 else math.ceil(math.sqrt(n * 16 / 9))
    return cols, math.ceil(n / cols)


def _text_size(text: str, scale: float, thick: int) -> tuple[int, int]:
    (w, h), base = cv2.getTextSize(text, FONT, scale, thick)
    return w, h + base


def _deg_text_size(text: str, scale: float, thick: int) -> tuple[int, int]:
    """Size of a label whose degree signs :func:`_put_text` draws as small rings (Hershey fonts lack one)."""
    parts = text.split("°")
    w = sum(_text_size(p, scale, thick)[0] for p in parts) + (len(parts) - 1) * _deg_width(scale)
    return w, _text_size("Ag", scale, thick)[1]


def _deg_width(scale: float) -> int:
    return max(3, int(round(9 * scale)))


def _put_text(img, text: str, org, scale: float, colour, thick: int) -> None:
    """cv2.putText, with each "°" drawn as a small ring raised to the cap height."""
    x, y = int(org[0]), int(org[1])
    parts = text.split("°")
    cap = cv2.getTextSize("0", FONT, scale, thick)[0][1]
    for i, part in enumerate(parts):
        if part:
            cv2.putText(img, part, (x, y), FONT, scale, colour, thick, cv2.LINE_AA)
            x += _text_size(part, scale, thick)[0]
        if i < len(parts) - 1:
            r = max(1, int(round(2.2 * scale)))
            cv2.circle(img, (x + r + 1, y - cap + r), r, colour, 1, cv2.LINE_AA)
            x += _deg_width(scale)


@dataclass
class _Layout:
    """Where everything goes for one frame size; all panels share one map geometry."""

    size: tuple[int, int]
    strategies: list[str]
    colours: list[tuple[int, int, int]]
    xmin: float
    xmax: float
    ymin: float
    ymax: float
    map_w: int
    map_h: int
    panel_origin: list[tuple[int, int]]
    title_pos: list[tuple[int, int]]
    cell_w: int
    header_h: int
    strip: tuple[int, int, int, int]  # plot rectangle x0, y0, x1, y1
    cbar: tuple[int, int, int, int]
    fs: float  # font scale of small labels
    thick: int
    crop: tuple[int, int, int, int] = (0, 0, 0, 0)  # grid rows r0:r1, columns c0:c1 the map shows
    key_rect: tuple[int, int, int, int] | None = None  # the empty panel slot: x0, y0, x1, y1
    graticule: list[np.ndarray] = field(default_factory=list)
    graticule_labels: list[tuple[str, tuple[int, int]]] = field(default_factory=list)
    scalebar: tuple = ()

    @property
    def sx(self) -> float:
        return self.map_w / (self.xmax - self.xmin)

    @property
    def sy(self) -> float:
        return self.map_h / (self.ymax - self.ymin)

    def to_map(self, x, y):
        """Plane metres -> map-local float pixel (col, row); north up; pixel i spans [i, i+1)."""
        return (x - self.xmin) * self.sx - 0.5, (self.ymax - y) * self.sy - 0.5


def _layout(ds: xr.Dataset, size: tuple[int, int], cache: dict | None) -> _Layout:
    key = ("layout", id(ds), size)
    if cache is not None and key in cache and cache[key][0] is ds:
        return cache[key][1]
    src = _source(ds)
    _check_schema(ds, src)
    lay = _build_layout(ds, size)
    if cache is not None:
        cache[key] = (ds, lay)
    return lay


def _build_layout(ds: xr.Dataset, size: tuple[int, int]) -> _Layout:
    w, h = size
    names = [str(s) for s in ds["strategy"].values]
    colours = [style.strategy_bgr(s) for s in names]
    x, y = np.asarray(ds["x"].values, float), np.asarray(ds["y"].values, float)
    dx = x[1] - x[0]
    gx0, gy0 = x[0] - dx / 2, y[0] - dx / 2

    base = h / 720.0
    fs = max(0.3, 0.42 * base)
    thick = 1 if h < 1000 else 2
    line_h = _text_size("Ag", fs * 1.35, thick)[1]
    header_h = int(2 * line_h + 14 * base)
    strip_h = int(0.18 * h)
    cbar_w = max(40, int(0.065 * w))
    area = (0, header_h, w - cbar_w, h - strip_h)

    cols, rows = _grid_shape(len(names))
    cell_w = (area[2] - area[0]) // cols
    cell_h = (area[3] - area[1]) // rows
    title_h = _text_size("Ag", fs * 1.15, thick)[1] + int(6 * base)
    pad = max(2, int(6 * base))
    avail_w, avail_h = cell_w - 2 * pad, cell_h - title_h - pad
    # Zoomed to the density and the tracks, widened to the panel's shape, snapped to grid cells.
    grid_box = (gx0, gy0, x[-1] + dx / 2, y[-1] + dx / 2)
    zx0, zy0, zx1, zy1 = style.fit_aspect(style.map_extent(ds, LOG_DECADES), avail_w / avail_h, grid_box)
    c0, c1 = int(np.floor((zx0 - gx0) / dx + 1e-6)), int(np.ceil((zx1 - gx0) / dx - 1e-6))
    r0, r1 = int(np.floor((zy0 - gy0) / dx + 1e-6)), int(np.ceil((zy1 - gy0) / dx - 1e-6))
    xmin, xmax, ymin, ymax = gx0 + c0 * dx, gx0 + c1 * dx, gy0 + r0 * dx, gy0 + r1 * dx
    s = min(avail_w / (xmax - xmin), avail_h / (ymax - ymin))
    map_w, map_h = max(8, int((xmax - xmin) * s)), max(8, int((ymax - ymin) * s))
    origins, titles = [], []
    for k in range(len(names)):
        c, r = k % cols, k // cols
        cx, cy = area[0] + c * cell_w, area[1] + r * cell_h
        ox = cx + (cell_w - map_w) // 2
        oy = cy + title_h + (avail_h - map_h) // 2
        origins.append((ox, oy))
        titles.append((ox, oy - int(5 * base)))

    # The strip: time axis with room for y labels on the left and the legend on the right.
    sy0 = h - strip_h
    lab_w = _text_size("100%", fs, thick)[0] + int(10 * base)
    leg_w = max(_text_size(n, fs, thick)[0] for n in names) + int(40 * base)
    tick_h = _text_size("00-00", fs, thick)[1] + int(8 * base)
    strip = (lab_w, sy0 + int(8 * base), w - leg_w - int(8 * base), h - tick_h)
    cb_top = header_h + int(0.12 * (area[3] - header_h))
    cbar = (area[2] + int(8 * base), cb_top, area[2] + int(8 * base) + max(6, int(14 * base)),
            area[3] - int(0.08 * (area[3] - header_h)))
    key_rect = None
    if cols * rows > len(names):
        c, r = len(names) % cols, len(names) // cols
        key_rect = (area[0] + c * cell_w + pad, area[1] + r * cell_h + title_h,
                    area[0] + (c + 1) * cell_w - pad, area[1] + (r + 1) * cell_h - pad)
    lay = _Layout(size, names, colours, xmin, xmax, ymin, ymax, map_w, map_h, origins, titles,
                  cell_w, header_h, strip, cbar, fs, thick, crop=(r0, r1, c0, c1), key_rect=key_rect)
    _add_graticule(lay, ds.attrs["crs_proj4"])
    _add_scalebar(lay)
    return lay


def _add_graticule(lay: _Layout, crs_proj4: str) -> None:
    """The shared graticule (tisearch.outputs.style) in map pixels, labelled at the top and left edges."""
    fs, th = lay.fs * 0.9, lay.thick
    lines, labels = [], []
    for g in style.graticule(crs_proj4, (lay.xmin, lay.ymin, lay.xmax, lay.ymax)):
        px, py = lay.to_map(g.xy[:, 0], g.xy[:, 1])
        lines.append(np.rint(np.column_stack([px, py])).astype(np.int32))
        if g.anchor is None:
            continue
        col, row = (float(v) for v in lay.to_map(*g.anchor))
        tw, tht = _deg_text_size(g.text, fs, th)
        if g.kind == "lon" and 0 <= col - tw / 2 and col + tw / 2 < lay.map_w:
            labels.append((g.text, (int(col - tw / 2), tht + 1)))
        elif g.kind == "lat" and tht * 2 < row < lay.map_h - tht:
            labels.append((g.text, (3, int(row - 3))))
    lay.graticule, lay.graticule_labels = lines, labels


def _add_scalebar(lay: _Layout) -> None:
    width_km = (lay.xmax - lay.xmin) / 1000.0
    km = _NICE_KM[0]
    for v in _NICE_KM:
        if v <= 0.3 * width_km:
            km = v
    n_px = int(round(km * 1000.0 * lay.sx))
    text = f"{km:g} km"
    tw, tht = _text_size(text, lay.fs * 0.9, lay.thick)
    margin = max(4, lay.map_w // 40)
    x1 = lay.map_w - margin
    x0 = x1 - n_px
    yb = lay.map_h - margin
    lay.scalebar = (x0, x1, yb, text, (int((x0 + x1 - tw) / 2), yb - 4))


# --- scene: the realization's data, the chrome, and per-frame drawing ---------------------------


def _to_seconds(ns: np.ndarray, ref: int) -> np.ndarray:
    ns = np.asarray(ns).astype("datetime64[ns]")
    out = (ns.astype(np.int64) - ref) / 1e9
    return np.where(np.isnat(ns), np.nan, out)


def _stamp_offsets(draw) -> tuple[np.ndarray, np.ndarray]:
    """Pixel offsets of a small cv2 drawing, so thousands of copies are placed with one numpy write."""
    canvas = np.zeros((41, 41), np.uint8)
    draw(canvas, (20, 20))
    r, c = np.nonzero(canvas)
    return (r - 20).astype(np.int32), (c - 20).astype(np.int32)


def _stamp(img: np.ndarray, col: np.ndarray, row: np.ndarray, offs, colour) -> None:
    if col.size == 0:
        return
    rr = row[:, None] + offs[0][None, :]
    cc = col[:, None] + offs[1][None, :]
    ok = (rr >= 0) & (rr < img.shape[0]) & (cc >= 0) & (cc < img.shape[1])
    img[rr[ok], cc[ok]] = colour


def _interp_rows(times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray:
    """Linear interpolation along axis 0 of ``values`` at ``t`` (clamped at the ends)."""
    n = times.size
    if n == 1 or t <= times[0]:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    i = int(np.searchsorted(times, t, side="right")) - 1
    w = (t - times[i]) / (times[i + 1] - times[i])
    return (1.0 - w) * values[i] + w * values[i + 1]


def _wkt_rings(wkt: str) -> list[np.ndarray]:
    """Exterior and interior rings (plane metres) of every polygon in a WKT string."""
    if not isinstance(wkt, str) or not wkt.strip():
        return []
    from shapely import wkt as swkt
    from shapely.geometry import LinearRing, LineString, Polygon

    try:
        geom = swkt.loads(wkt)
    except Exception:  # noqa: BLE001 - a bad polygon should not stop a video; it is just not drawn
        return []
    rings = []
    stack = [geom]
    while stack:
        g = stack.pop()
        if isinstance(g, Polygon):
            rings.append(np.asarray(g.exterior.coords))
            rings.extend(np.asarray(i.coords) for i in g.interiors)
        elif isinstance(g, (LineString, LinearRing)):
            rings.append(np.asarray(g.coords))
        elif hasattr(g, "geoms"):
            stack.extend(g.geoms)
    return [r[:, :2] for r in rings if len(r) >= 2]


def _scene(ds, realization, size, cache):
    if cache is None:
        cache = {}
    key = ("scene", id(ds), int(realization), size)
    if key in cache and cache[key][0] is ds:
        return cache[key][1]
    lay = _layout(ds, size, cache)
    sc = _Scene(ds, int(realization), lay)
    cache[key] = (ds, sc)
    return sc


class _Scene:
    """One realization's arrays in map pixels and float seconds, plus the static chrome."""

    def __init__(self, ds: xr.Dataset, realization: int, lay: _Layout):
        src = _source(ds)
        self.lay = lay
        tracked = np.asarray(ds["tracked"].values).astype(int)
        reals = np.asarray(ds["realization"].values).astype(int)
        if realization not in tracked or realization not in reals:
            raise InputError(src, "realization", f"one of the tracked realizations {tracked.tolist()}",
                             realization)
        self.realization = realization
        self.scenario = str(ds.attrs.get("scenario", ""))
        self.ref = int(_ns(ds["time"].values)[0])
        ref = self.ref
        ws, we = _windows_ns(ds, src)
        self.ws, self.we = _to_seconds(ws, ref), _to_seconds(we, ref)
        self.n_days = ws.size
        self.day_polys = self._day_polygons(ds)
        self.splash = None
        if ds.attrs.get("splash_time"):
            with contextlib.suppress(ValueError):
                self.splash = float(_to_seconds(np.array([np.datetime64(
                    str(ds.attrs["splash_time"]).replace("Z", ""), "ns")]), ref)[0])

        rsel = {"realization": realization}
        self.ts = _to_seconds(ds["time"].values, ref)
        self.success = np.asarray(
            ds["success"].sel(rsel).transpose("strategy", "time").values, float)
        det = ds["detection_time"].sel(rsel).transpose("strategy", "target").values
        self.detect = _to_seconds(det, ref)  # (S, N), NaN = never found
        self.tt = _to_seconds(ds["track_time"].values, ref)
        ax = ds["agent_x"].sel(rsel).transpose("strategy", "track_time", "agent").values
        ay = ds["agent_y"].sel(rsel).transpose("strategy", "track_time", "agent").values
        self.acol, self.arow = lay.to_map(np.asarray(ax, float), np.asarray(ay, float))  # (S, T, A)
        steps = np.diff(self.tt)
        self.track_dt = float(np.median(steps)) if steps.size else 60.0
        tsel = {"tracked": int(np.nonzero(tracked == realization)[0][0])}
        self.gt = _to_seconds(ds["target_time"].values, ref)
        tx = ds["target_x"].isel(tsel).transpose("target_time", "target").values
        ty = ds["target_y"].isel(tsel).transpose("target_time", "target").values
        self.gcol, self.grow = lay.to_map(np.asarray(tx, float), np.asarray(ty, float))  # (Tt, N)

        self.dt_dens = _to_seconds(ds["density_time"].values, ref)
        self.density = ds["density"].transpose("density_time", "y", "x")
        self.log_lo, self.log_hi = self._log_range()
        self._dens_cache: OrderedDict[int, np.ndarray] = OrderedDict()

        base = lay.size[1] / 720.0
        self.agent_r = max(3, int(round(5 * base)))
        self.trail_th = max(2, int(round(2.0 * base)))
        r_dot = max(1, int(round(1.5 * base)))
        self.dot = _stamp_offsets(lambda c, p: cv2.circle(c, p, r_dot, 255, -1, cv2.LINE_8))
        r_ring = max(3, int(round(3.5 * base)))
        self.ring = _stamp_offsets(lambda c, p: cv2.circle(c, p, r_ring, 255, 1, cv2.LINE_8))
        self.chrome = self._draw_chrome()

    # -- data access --

    def seconds(self, t) -> np.ndarray | float:
        arr = np.asarray(t).astype("datetime64[ns]")
        out = (arr.astype(np.int64) - self.ref) / 1e9
        return float(out) if out.ndim == 0 else out

    def _day_polygons(self, ds) -> list[dict]:
        lay = self.lay
        order = np.argsort(_ns(ds["day"].values))
        out = []
        for i in order:
            entry = {}
            for name in ("reported_polygon", "hull_polygon", "matched_polygon"):
                rings = []
                if name in ds.variables:
                    wkt = ds[name].values[i]
                    wkt = wkt.decode() if isinstance(wkt, bytes) else str(wkt)
                    for ring in _wkt_rings(wkt):
                        c, r = lay.to_map(ring[:, 0], ring[:, 1])
                        rings.append(np.rint(np.column_stack([c, r])).astype(np.int32))
                entry[name] = rings
            out.append(entry)
        return out

    def _log_range(self) -> tuple[float, float]:
        """Fixed log10 colour range (km-2) for the whole video, so frames compare.

        Only densities the video can show count: one stored from the splash, far more
        concentrated, would otherwise leave every search day near the bottom of the scale.
        """
        d = self.dt_dens
        i0 = max(0, int(np.searchsorted(d, min(self.ts[0], self.ws[0]), side="right")) - 1)
        i1 = int(np.searchsorted(d, self.we[-1], side="left")) + 1
        vmax = 0.0
        for i in range(i0, min(i1, d.size), 16):  # in slices: a run's densities need not fit in memory
            blk = np.asarray(self.density[i:min(i + 16, i1)].values, float)
            if blk.size:
                vmax = max(vmax, float(np.nanmax(np.where(np.isfinite(blk), blk, 0.0))))
        if vmax <= 0:
            return -1.0, 0.0
        hi = math.log10(vmax * 1e6)
        return hi - LOG_DECADES, hi

    def _density_image(self, i: int) -> np.ndarray:
        """Density slice i in km-2, north up, resampled to the map size (cached, a few slices)."""
        if i in self._dens_cache:
            self._dens_cache.move_to_end(i)
            return self._dens_cache[i]
        lay = self.lay
        p = np.asarray(self.density[i].values, np.float32) * np.float32(1e6)
        p = np.where(np.isfinite(p), p, 0.0).astype(np.float32)
        r0, r1, c0, c1 = lay.crop  # may reach past the grid: padded with zeros (shown empty)
        pad = ((max(0, -r0), max(0, r1 - p.shape[0])), (max(0, -c0), max(0, c1 - p.shape[1])))
        p = np.pad(p, pad)[r0 + pad[0][0]:r1 + pad[0][0], c0 + pad[1][0]:c1 + pad[1][0]][::-1]
        # Area-averaging keeps mean density when shrinking; nearest keeps cells honest when growing.
        shrink = lay.map_w < p.shape[1] or lay.map_h < p.shape[0]
        img = cv2.resize(p, (lay.map_w, lay.map_h),
                         interpolation=cv2.INTER_AREA if shrink else cv2.INTER_NEAREST)
        self._dens_cache[i] = img
        while len(self._dens_cache) > 4:
            self._dens_cache.popitem(last=False)
        return img

    def _density_at(self, t: float) -> np.ndarray:
        d = self.dt_dens
        if d.size == 1 or t <= d[0]:
            return self._density_image(0)
        if t >= d[-1]:
            return self._density_image(d.size - 1)
        i = int(np.searchsorted(d, t, side="right")) - 1
        w = np.float32((t - d[i]) / (d[i + 1] - d[i]))
        a = self._density_image(i)
        if w == 0:
            return a
        return cv2.addWeighted(a, 1.0 - float(w), self._density_image(i + 1), float(w), 0.0)

    def _window_index(self, t: float) -> int:
        """Index of the window containing t, or -1."""
        i = int(np.searchsorted(self.ws, t, side="right")) - 1
        return i if i >= 0 and t <= self.we[i] else -1

    def _agents_at(self, t: float, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Agent map pixels at t for strategy k (NaN where not flying)."""
        tt, cols, rows = self.tt, self.acol[k], self.arow[k]
        na = cols.shape[1]
        if tt.size == 0 or t < tt[0] or t > tt[-1]:
            return np.full(na, np.nan), np.full(na, np.nan)
        i = int(np.searchsorted(tt, t, side="right")) - 1
        if i >= tt.size - 1 or t == tt[i]:
            return cols[i].copy(), rows[i].copy()
        gap = tt[i + 1] - tt[i]
        if gap > 1.5 * self.track_dt:
            # Between windows the samples are hours apart: hold the last sample only briefly.
            ok = t - tt[i] <= self.track_dt
            return (cols[i].copy(), rows[i].copy()) if ok else (np.full(na, np.nan), np.full(na, np.nan))
        w = (t - tt[i]) / gap
        c = (1 - w) * cols[i] + w * cols[i + 1]
        r = (1 - w) * rows[i] + w * rows[i + 1]
        # An agent that lands or takes off between samples: show it at its finite end.
        near_c, near_r = (cols[i], rows[i]) if w < 0.5 else (cols[i + 1], rows[i + 1])
        bad = ~np.isfinite(c)
        c[bad], r[bad] = near_c[bad], near_r[bad]
        return c, r

    # -- drawing --

    def _text(self, img, text, org, scale, colour, thick=None):
        _put_text(img, text, org, scale, colour, thick or self.lay.thick)

    def _strip_x(self, t):
        """Strip pixel column of time t: nights squeezed (tisearch.outputs.style.compressed_time)."""
        x0, _, x1, _ = self.lay.strip
        return x0 + np.interp(np.asarray(t, float), *self.t_knots) * (x1 - x0)

    def _strip_y(self, s):
        _, y0, _, y1 = self.lay.strip
        return y1 - np.asarray(s) / self.s_max * (y1 - y0)

    def _draw_chrome(self) -> np.ndarray:
        lay = self.lay
        w, h = lay.size
        img = np.empty((h, w, 3), np.uint8)
        img[:] = BACKGROUND
        fs, th = lay.fs, lay.thick
        self.title_w = [_text_size(name, fs * 1.15, th)[0] for name in lay.strategies]
        for k, name in enumerate(lay.strategies):
            ox, oy = lay.panel_origin[k]
            cv2.rectangle(img, (ox - 1, oy - 1), (ox + lay.map_w, oy + lay.map_h), (90, 90, 90), 1)
            self._text(img, name, lay.title_pos[k], fs * 1.15, lay.colours[k])

        # Colour bar: the log10 density scale in km-2.
        x0, y0, x1, y1 = lay.cbar
        ramp = np.linspace(255, 0, max(2, y1 - y0)).astype(np.uint8).reshape(-1, 1)
        bar = cv2.applyColorMap(np.repeat(ramp, max(1, x1 - x0), axis=1), COLORMAP)
        img[y0:y0 + bar.shape[0], x0:x0 + bar.shape[1]] = bar
        cv2.rectangle(img, (x0 - 1, y0 - 1), (x1, y0 + bar.shape[0]), (120, 120, 120), 1)
        lo, hi = self.log_lo, self.log_hi
        for e in range(math.ceil(lo - 1e-9), math.floor(hi + 1e-9) + 1):
            yy = int(round(y0 + (hi - e) / (hi - lo) * (bar.shape[0] - 1)))
            cv2.line(img, (x1, yy), (x1 + 4, yy), TEXT_COLOUR, 1)
            self._text(img, f"1e{e}", (x1 + 6, yy + 4), fs * 0.85, TEXT_COLOUR)
        self._text(img, "p, km-2", (x0 - 2, y0 - int(8 * h / 720)), fs * 0.85, TEXT_COLOUR)

        # Success strip: windows shaded, axes, legend.
        sx0, sy0, sx1, sy1 = lay.strip
        self.t_axis0 = float(min(self.ts[0], self.ws[0]))
        self.t_axis1 = float(max(self.ts[-1], self.we[-1]))
        if self.t_axis1 <= self.t_axis0:
            self.t_axis1 = self.t_axis0 + 1.0
        self.t_knots = style.compressed_time(self.ws, self.we, self.t_axis0, self.t_axis1)
        top = float(np.nanmax(self.success)) if np.isfinite(self.success).any() else 0.0
        self.s_max = max(0.1, math.ceil(top * 10 - 1e-9) / 10)
        for a, b in zip(self.ws, self.we, strict=True):
            xa, xb = self._strip_x([a, b])
            cv2.rectangle(img, (int(xa), sy0), (int(xb), sy1), WINDOW_SHADE, -1)
        cv2.rectangle(img, (sx0, sy0), (sx1, sy1), (110, 110, 110), 1)
        for frac in (0.0, 0.5, 1.0):
            s = frac * self.s_max
            yy = int(round(self._strip_y(s)))
            cv2.line(img, (sx0 - 4, yy), (sx0, yy), TEXT_COLOUR, 1)
            tw, _ = _text_size(f"{100 * s:.0f}%", fs, th)
            self._text(img, f"{100 * s:.0f}%", (sx0 - 6 - tw, yy + 4), fs, TEXT_COLOUR)
        # Window starts labelled with their date and time (UTC), as many as fit without overlapping.
        labels = [str(np.datetime64(int(self.ref + a * 1e9), "ns").astype("datetime64[m]")).replace("T", " ")[5:]
                  for a in self.ws]
        room = max(_text_size(lb, fs, th)[0] for lb in labels) + int(12 * h / 720)
        span_px = max(1.0, float(self._strip_x(self.ws[-1]) - self._strip_x(self.ws[0])))
        step = max(1, math.ceil(room * max(1, self.n_days - 1) / span_px)) if self.n_days > 1 else 1
        for i in range(0, self.n_days, step):
            xx = int(round(float(self._strip_x(self.ws[i]))))
            cv2.line(img, (xx, sy1), (xx, sy1 + 4), TEXT_COLOUR, 1)
            tw = _text_size(labels[i], fs, th)[0]
            self._text(img, labels[i], (min(max(0, xx - tw // 2), w - tw), h - 4), fs, TEXT_COLOUR)
        lx = sx1 + int(10 * h / 720)
        lh = _text_size("Ag", fs, th)[1] + 2
        for k, name in enumerate(lay.strategies):
            yy = sy0 + (k + 1) * lh
            cv2.line(img, (lx, yy - lh // 3), (lx + int(16 * h / 720), yy - lh // 3), lay.colours[k], 2)
            self._text(img, name, (lx + int(20 * h / 720), yy), fs, lay.colours[k])
        self.curves = [np.column_stack([self._strip_x(self.ts), self._strip_y(np.nan_to_num(s))])
                       for s in self.success]
        if lay.key_rect is not None:
            self._draw_key(img, lay.key_rect)
        return img

    def _draw_key(self, img, rect) -> None:
        """The map symbols, drawn as the panels draw them, in the empty panel slot."""
        lay = self.lay
        x0, y0, x1, y1 = rect
        fs, th = lay.fs * 1.05, lay.thick
        lh = int(_text_size("Ag", fs, th)[1] * 1.7)
        self._text(img, "key", (x0, y0 + lh // 2), fs * 1.1, TEXT_COLOUR)
        sym_w = int(30 * lay.size[1] / 720)
        rows = [("aircraft", "agent"), ("its last hour of track (strategy colour)", "trail"),
                ("target adrift", "dot"), ("target found", "ring"), ("reported search area", "reported"),
                ("convex hull of the density", "hull"), ("lawnmower-matched region", "matched"),
                ("target density p (colour bar)", "density")]
        for i, (text, kind) in enumerate(rows):
            yy = y0 + (i + 1) * lh + lh // 2
            if yy + lh // 2 > y1:
                break
            cx, cy = x0 + sym_w // 2, yy - lh // 4
            if kind == "agent":
                cv2.circle(img, (cx, cy), self.agent_r, AGENT_COLOUR, -1, cv2.LINE_8)
                cv2.circle(img, (cx, cy), self.agent_r + 1, AGENT_OUTLINE, 1, cv2.LINE_AA)
            elif kind == "trail":
                for k, c in enumerate(lay.colours[:4]):
                    yk = cy - 4 + 3 * k
                    cv2.line(img, (x0, yk), (x0 + sym_w, yk), c, self.trail_th, cv2.LINE_AA)
            elif kind == "dot":
                _stamp(img, np.array([cx]), np.array([cy]), self.dot, TARGET_COLOUR)
            elif kind == "ring":
                _stamp(img, np.array([cx]), np.array([cy]), self.ring, FOUND_COLOUR)
            elif kind in ("reported", "hull", "matched"):
                colour = {"reported": REPORTED_COLOUR, "hull": HULL_COLOUR, "matched": MATCHED_COLOUR}[kind]
                cv2.rectangle(img, (x0 + 2, cy - 6), (x0 + sym_w - 2, cy + 6), colour,
                              max(1, lay.thick + 1) if kind == "reported" else 1, cv2.LINE_AA)
            else:
                ramp = np.linspace(0, 255, sym_w).astype(np.uint8)[None, :].repeat(12, axis=0)
                img[cy - 6:cy + 6, x0:x0 + sym_w] = cv2.applyColorMap(ramp, COLORMAP)
            self._text(img, text, (x0 + sym_w + int(10 * lay.size[1] / 720), yy), fs, TEXT_COLOUR)

    def _draw_base(self, t: float, day: int) -> np.ndarray:
        """What every panel shares: density, graticule, areas of the day, scale bar."""
        lay = self.lay
        p = self._density_at(t)
        lo, hi = self.log_lo, self.log_hi
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (np.log10(p) - lo) * (255.0 / (hi - lo))
        empty = ~(u >= 0)  # below the scale, zero or NaN
        idx = np.clip(np.nan_to_num(u, nan=0.0, neginf=0.0), 0, 255).astype(np.uint8)
        img = cv2.applyColorMap(idx, COLORMAP)
        img[empty] = MAP_EMPTY
        if lay.graticule:
            cv2.polylines(img, lay.graticule, False, GRATICULE_COLOUR, 1, cv2.LINE_AA)
        for text, org in lay.graticule_labels:
            self._text(img, text, org, lay.fs * 0.9, DIM_TEXT)
        polys = self.day_polys[day] if self.day_polys else {}
        if polys.get("hull_polygon"):
            cv2.polylines(img, polys["hull_polygon"], True, HULL_COLOUR, 1, cv2.LINE_AA)
        if polys.get("reported_polygon"):
            cv2.polylines(img, polys["reported_polygon"], True, REPORTED_COLOUR, max(1, lay.thick + 1),
                          cv2.LINE_AA)
        x0, x1, yb, text, org = lay.scalebar
        cv2.line(img, (x0, yb), (x1, yb), TEXT_COLOUR, max(2, lay.thick + 1))
        for xx in (x0, x1):
            cv2.line(img, (xx, yb - 4), (xx, yb + 2), TEXT_COLOUR, 1)
        self._text(img, text, org, lay.fs * 0.9, TEXT_COLOUR)
        return img

    def _day_label(self, t: float) -> tuple[str, int]:
        """Header text for the day of the search, and the day whose areas are drawn."""
        n = self.n_days
        i = int(np.searchsorted(self.ws, t, side="right")) - 1
        if i < 0:
            return f"transit before search day 1 of {n}", 0
        if t <= self.we[i]:
            return f"search day {i + 1} of {n}", i
        if i + 1 < n:
            return f"night: drift before search day {i + 2} of {n}", i + 1
        return f"search over (day {n} of {n} done)", i

    def render(self, t: float) -> np.ndarray:
        lay = self.lay
        img = self.chrome.copy()
        fs, th = lay.fs, lay.thick
        label, day = self._day_label(t)
        base = self._draw_base(t, day)
        win = self._window_index(t)

        gc = np.rint(_interp_rows(self.gt, self.gcol, t))
        gr = np.rint(_interp_rows(self.gt, self.grow, t))
        gok = np.isfinite(gc) & np.isfinite(gr)
        n_targets = gc.size
        for k in range(len(lay.strategies)):
            # The last panel may draw on the shared base itself.
            panel = base if k == len(lay.strategies) - 1 else base.copy()
            polys = self.day_polys[day] if self.day_polys else {}
            if lay.strategies[k] == "lawnmower-matched" and polys.get("matched_polygon"):
                cv2.polylines(panel, polys["matched_polygon"], True, MATCHED_COLOUR, 1, cv2.LINE_AA)
            # Targets first, the aircraft and their tracks above them: a panel where most targets
            # are found must still show where the aircraft flew.
            found = self.detect[k] <= t  # NaN (never) compares False
            lost = gok & ~found
            _stamp(panel, gc[lost].astype(np.int32), gr[lost].astype(np.int32), self.dot, TARGET_COLOUR)
            hit = gok & found
            _stamp(panel, gc[hit].astype(np.int32), gr[hit].astype(np.int32), self.ring, FOUND_COLOUR)
            if win >= 0:
                self._draw_trails(panel, t, k, self.ws[win])
                ac, ar = self._agents_at(t, k)
                for c, r in zip(ac, ar, strict=True):
                    if np.isfinite(c) and np.isfinite(r) and abs(c) < 1e6 and abs(r) < 1e6:
                        cv2.circle(panel, (int(np.rint(c)), int(np.rint(r))), self.agent_r, AGENT_COLOUR,
                                   -1, cv2.LINE_8)
                        cv2.circle(panel, (int(np.rint(c)), int(np.rint(r))), self.agent_r + 1,
                                   AGENT_OUTLINE, 1, cv2.LINE_AA)
            ox, oy = lay.panel_origin[k]
            img[oy:oy + lay.map_h, ox:ox + lay.map_w] = panel
            n_found = int(np.count_nonzero(found))
            room = lay.map_w - self.title_w[k] - int(8 * lay.size[1] / 720)
            for txt in (f"{n_found}/{n_targets} found", f"{n_found}/{n_targets}", f"{n_found}"):
                tw, _ = _text_size(txt, fs, th)
                if tw <= room:
                    self._text(img, txt, (ox + lay.map_w - tw, lay.title_pos[k][1]), fs, DIM_TEXT)
                    break

        self._draw_header(img, t, label)
        self._draw_strip(img, t)
        return img

    def _draw_trails(self, panel, t: float, k: int, window_start: float) -> None:
        tt = self.tt
        i0 = int(np.searchsorted(tt, max(t - TRAIL_SECONDS, window_start), side="left"))
        i1 = int(np.searchsorted(tt, t, side="right"))
        if i1 <= i0:
            return
        cols = self.acol[k, i0:i1]
        rows = self.arow[k, i0:i1]
        cc, rc = self._agents_at(t, k)
        cols = np.vstack([cols, cc[None, :]])
        rows = np.vstack([rows, rc[None, :]])
        lines = []
        for a in range(cols.shape[1]):
            ok = np.isfinite(cols[:, a]) & np.isfinite(rows[:, a])
            if not ok.any():
                continue
            # Split at gaps (an agent off the grid of samples) so no line jumps across them.
            idx = np.nonzero(ok)[0]
            for seg in np.split(idx, np.nonzero(np.diff(idx) > 1)[0] + 1):
                if seg.size >= 2:
                    pts = np.column_stack([cols[seg, a], rows[seg, a]])
                    lines.append(np.clip(np.rint(pts * 16), -2**26, 2**26).astype(np.int32))
        if lines:
            cv2.polylines(panel, lines, False, self.lay.colours[k], self.trail_th, cv2.LINE_AA, 4)

    def _draw_header(self, img, t: float, label: str) -> None:
        lay = self.lay
        w, _ = lay.size
        fs, th = lay.fs * 1.35, lay.thick
        stamp = np.datetime64(int(round(self.ref + t * 1e9)), "ns").astype("datetime64[s]")
        when = str(stamp).replace("T", " ") + " UTC"
        line1 = f"{when}    {label}"
        if self.splash is not None and t >= self.splash:
            d = (t - self.splash) / 86400.0
            line1 += f"    splash + {d:.1f} d"
        y1 = _text_size("Ag", fs, th)[1] + int(4 * lay.size[1] / 720)
        lw, _ = _text_size(line1, fs, th)
        s1 = fs * min(1.0, (w - 16) / max(1, lw))
        self._text(img, line1, (8, y1), s1, TEXT_COLOUR)
        right = f"{self.scenario}  realization {self.realization}".strip()
        rw, _ = _text_size(right, fs * 0.8, th)
        if lw + rw + 32 <= w:  # only where it does not run into the time and day
            self._text(img, right, (w - rw - 8, y1), fs * 0.8, DIM_TEXT)
        # Success of every strategy at t, in its legend colour, shrunk to fit the width.
        parts = [f"{name} {100 * np.interp(t, self.ts, s):.1f}%"
                 for name, s in zip(lay.strategies, np.nan_to_num(self.success), strict=True)]
        sep = "   "
        total = _text_size(sep.join(["success:"] + parts), fs, th)[0]
        scale = fs * min(1.0, (w - 16) / max(1, total))
        y2 = lay.header_h - int(6 * lay.size[1] / 720)
        x = 8
        self._text(img, "success:", (x, y2), scale, DIM_TEXT)
        x += _text_size("success:" + sep, scale, th)[0]
        for k, part in enumerate(parts):
            self._text(img, part, (x, y2), scale, lay.colours[k])
            x += _text_size(part + sep, scale, th)[0]

    def _draw_strip(self, img, t: float) -> None:
        lay = self.lay
        k = int(np.searchsorted(self.ts, t, side="right"))
        xt = float(self._strip_x(t))
        for s, (curve, succ) in enumerate(zip(self.curves, np.nan_to_num(self.success), strict=True)):
            pts = curve[:k]
            if k < self.ts.size and t > self.ts[0]:
                now = np.array([[xt, float(self._strip_y(np.interp(t, self.ts, succ)))]])
                pts = np.vstack([pts, now])
            if len(pts) >= 2:
                cv2.polylines(img, [np.rint(pts * 16).astype(np.int32)], False, lay.colours[s],
                              max(1, lay.thick), cv2.LINE_AA, 4)
        _, y0, _, y1 = lay.strip
        cv2.line(img, (int(round(xt)), y0), (int(round(xt)), y1), TEXT_COLOUR, 1)


# --- encoding ---------------------------------------------------------------------------------

def ffmpeg_exe() -> str | None:
    """imageio-ffmpeg's ffmpeg (its wheel carries one with libx264), or None when there is none."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError):
        return None


class _Encoder:
    """BGR frames into an mp4: H.264 through ffmpeg, or mp4v through OpenCV when ffmpeg is missing."""

    def __init__(self, path, fps: float, size: tuple[int, int], log):
        self.size = size
        self._gen = self._cv = None
        if ffmpeg_exe() is not None:
            import imageio_ffmpeg

            # yuv420p: the chroma layout every browser decodes; +faststart: the index (moov atom)
            # goes before the frames, so playback starts before the file is fully loaded.
            self._gen = imageio_ffmpeg.write_frames(
                str(path), size, pix_fmt_in="bgr24", pix_fmt_out="yuv420p", fps=float(fps), codec="libx264",
                quality=None, macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-crf", "20", "-preset", "medium", "-movflags", "+faststart"])
            self._gen.send(None)
            self.codec = "avc1"
            log("render: codec H.264 (libx264, yuv420p, faststart) through imageio-ffmpeg")
        else:
            with _quiet_stderr():
                self._cv = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
            if not self._cv.isOpened():
                raise InputError(str(path), "codec", "a writable mp4v stream", "VideoWriter failed")
            self.codec = "mp4v"
            log("render: no ffmpeg found (imageio-ffmpeg missing): codec mp4v (MPEG-4 Part 2), "
                "which browsers do not play")

    def write(self, img: np.ndarray) -> None:
        if self._gen is not None:
            self._gen.send(np.ascontiguousarray(img))
        else:
            self._cv.write(img)

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
            self._gen = None
        if self._cv is not None:
            self._cv.release()
            self._cv = None


@contextlib.contextmanager
def _quiet_stderr():
    """Silence fd 2 while probing codecs: FFmpeg prints errors for every encoder it cannot open."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
