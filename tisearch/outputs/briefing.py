"""One-page briefing sheets, one per aircraft: its route on a map, its waypoints, times, endurance, POS.

An A4 portrait page (PNG for a screen or a tablet, PDF for the printer): the header names the unit
and the window; the map shows the window's probability, the unit's route and search area, its CSP
and last waypoint, the other units' routes faint; below it the times, the track spacing, speed and
altitude, the endurance left and the expected POS; then the waypoint table (every waypoint when they
fit, else the first, the last and an evenly spaced subset: the full list is in waypoints.csv).
"""

from __future__ import annotations

import textwrap

import numpy as np

from tisearch.outputs.atomic import atomic_output
from tisearch.outputs.plan_export import degrees_minutes
from tisearch.outputs.style import format_lat, format_lon

PAGE_IN = (8.27, 11.69)  # A4 portrait (inches)
DPI = 100  # the PNG's pixels per inch: 827 x 1169
TABLE_ROWS = 24  # waypoint rows that fit below the map
FACTS_CHARS = 110  # characters a line of the facts holds at 8.5 pt across the page


def briefing_names(aircraft: list[dict]) -> list[str]:
    """The sheets' file names: ``briefing-<aircraft>.png`` and ``.pdf`` per aircraft."""
    return [f"briefing-{a['name']}.{ext}" for a in aircraft for ext in ("png", "pdf")]


def sample_indices(n: int, k: int = TABLE_ROWS) -> np.ndarray:
    """At most ``k`` increasing indices of ``n`` waypoints, the first and the last always, evenly spaced."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(int))


def _hhmmss(t) -> str:
    return str(np.datetime64(t, "s"))[11:19]


def _facts(u: dict, title: str) -> list[str]:
    """The lines under the map."""
    if not u["needed"]:
        return [title, "", "Not needed in this window: its route alone would expect almost nothing. "
                "Stays on the ground."]
    alt = f"{u['altitude_ft']:.0f} ft" if u["altitude_ft"] is not None else "____ ft (OSC)"
    lines = [title, "",
             f"CSP {degrees_minutes(*u['csp'])} at {_hhmmss(u['on'])}Z; off station at "
             f"{degrees_minutes(*u['end'])} at {_hhmmss(u['off'])}Z ({u['on_station_h']:.2f} h on station).",
             f"Track spacing {u['spacing_m']:.0f} m ({u['spacing_m'] / 1852:.2f} NM); search speed "
             f"{u['speed_kmh']:.0f} km/h ({u['speed_kmh'] / 1.852:.0f} kn); altitude {alt}; "
             f"{u['waypoints']} waypoints, {u['length_km']:.0f} km on station."]
    if u["depart"] is not None:
        lines.append(f"Departs base {_hhmmss(u['depart'])}Z, lands {_hhmmss(u['land'])}Z: airborne "
                     f"{u['airborne_h']:.2f} h, reserve {u['reserve_h']:.2f} h, endurance left "
                     f"{u['endurance_left_h']:+.2f} h.")
    else:
        lines.append("Endurance: on station for the whole window (no base given).")
    lines.append(f"Expected probability of success of this route: {u['expected_pos']:.4f}.")
    return lines


def write_briefing(png_path, pdf_path, u: dict, lon, lat, prior, route: dict, others=(), area=None,
                   colour: str = "#1f77b4", title: str = "") -> None:
    """Write one aircraft's sheet as PNG and PDF (each whole or not at all).

    Parameters
    ----------
    png_path, pdf_path : path
    u : dict
        The unit (:func:`tisearch.outputs.sap.units`).
    lon, lat : array_like (nx,), (ny,)
        The probability's regular grid (degrees).
    prior : array_like (ny, nx)
        Probability density (m-2) at the window start.
    route : dict
        The aircraft's route (``lon``, ``lat``, ``time``; :mod:`tisearch.outputs.plan_export`).
    others : sequence of dict
        The other aircraft's routes, drawn faint.
    area : array_like (4, 2), optional
        Its search area's corners (lon, lat degrees).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=PAGE_IN, dpi=DPI)
    fig.text(0.06, 0.965, f"Briefing: {u['name']}" + (f" ({u['group']})" if u["group"] else ""), fontsize=15,
             weight="bold")
    ax = fig.add_axes([0.1, 0.53, 0.82, 0.40])
    _draw_map(ax, lon, lat, prior, route, others, area, colour)
    # wrapped here, not by matplotlib (wrap=True measures the rendered text word by word: most of a sheet's time)
    facts = "\n".join(textwrap.fill(line, FACTS_CHARS) if line else "" for line in _facts(u, title))
    fig.text(0.06, 0.505, facts, fontsize=8.5, va="top")
    n = len(route["lon"])
    if n:
        idx = sample_indices(n)
        note = "every waypoint" if len(idx) == n else f"{len(idx)} of {n} waypoints (all of them in waypoints.csv)"
        fig.text(0.06, 0.385, f"Waypoints: {note}", fontsize=9)
        fig.text(0.06, 0.37, waypoint_table(route, idx), fontsize=8, family="DejaVu Sans Mono", va="top",
                 linespacing=1.25)
    for p, fmt in ((png_path, "png"), (pdf_path, "pdf")):
        with atomic_output(p, "." + fmt) as tmp:
            fig.savefig(tmp, format=fmt, dpi=DPI)
    plt.close(fig)


def waypoint_table(route: dict, idx) -> str:
    """The waypoint rows ``idx`` of ``route`` as fixed-width text: sequence number, time (UTC), position in
    degrees and decimal minutes, under a header and a rule (one text block: a grid of cells costs a sheet
    most of its time to lay out)."""
    head = f"{'seq':>4}  {'time (UTC)':<10}  position"
    rows = [f"{i:>4}  {_hhmmss(route['time'][i]):<10}  {degrees_minutes(route['lon'][i], route['lat'][i])}"
            for i in idx]
    return "\n".join([head, "-" * max(len(r) for r in [head, *rows])] + rows)


def _draw_map(ax, lon, lat, prior, route, others, area, colour) -> None:
    """The sheet's map: p (km-2, grey), the other routes faint, the area dashed, the route, CSP and end."""
    p = np.ma.masked_less_equal(np.asarray(prior, float), 0.0)
    # rasterized: a vector mesh of the whole grid makes each PDF page take minutes to write
    ax.pcolormesh(lon, lat, p * 1e6, cmap="Greys", shading="auto", alpha=0.55, rasterized=True)
    for o in others:
        ax.plot(o["lon"], o["lat"], lw=0.4, color="0.6")
    pts = [np.stack([route["lon"], route["lat"]], axis=1)] if len(route["lon"]) else []
    if area is not None:
        c = np.asarray(area, float)
        ax.plot(np.append(c[:, 0], c[0, 0]), np.append(c[:, 1], c[0, 1]), "k--", lw=0.8, label="search area")
        pts.append(c)
    if len(route["lon"]):
        ax.plot(route["lon"], route["lat"], lw=1.3, color=colour, label="route")
        ax.plot(route["lon"][0], route["lat"][0], "k^", ms=8, label="CSP")
        ax.plot(route["lon"][-1], route["lat"][-1], "ks", ms=6, label="last waypoint")
        ax.legend(fontsize=7, loc="upper right")
    if pts:
        allp = np.concatenate(pts)
        pad = 0.1 * max(np.ptp(allp[:, 0]), np.ptp(allp[:, 1]), 0.05)
        ax.set_xlim(allp[:, 0].min() - pad, allp[:, 0].max() + pad)
        ax.set_ylim(allp[:, 1].min() - pad, allp[:, 1].max() + pad)
    ax.set_aspect(1.0 / np.cos(np.radians(float(np.mean(ax.get_ylim())))), adjustable="box")
    ax.grid(True, lw=0.3, color="0.6")
    ax.xaxis.set_major_formatter(matplotlib_formatter(format_lon))
    ax.yaxis.set_major_formatter(matplotlib_formatter(format_lat))
    ax.tick_params(labelsize=7)


def matplotlib_formatter(fmt):
    """A matplotlib tick formatter from one of :mod:`tisearch.outputs.style`'s ``format_lon``/``format_lat``."""
    from matplotlib.ticker import FuncFormatter

    return FuncFormatter(lambda v, _pos: fmt(round(v, 3)))
