"""The density as the planner reads it: the effort's bound, sub-cell points, the ranking of cells."""

from __future__ import annotations

import numpy as np

SUPERSAMPLE = 3  # sub-points per cell side when binning mass into strips


def effort_area_m2(speeds_ms, durations_s, sweep_width_m: float) -> float:
    """The day's effort area Z = sum_i v_i D_i W (m^2): speeds (m/s), times on station (s), W (m)."""
    return float(np.sum(np.asarray(speeds_ms, float) * np.asarray(durations_s, float))) * float(sweep_width_m)


def effort_bound(density, cell_area_m2: float, area_m2: float) -> float:
    """The bound: probability mass in the densest region of area ``area_m2``.

    Cells are taken in order of decreasing density, the last one in part, so the bound is
    continuous in the area. No search of that effort can expect to find more (a sweep of area Z
    finds at most the mass it sweeps).

    Parameters
    ----------
    density : array_like
        Probability density (m-2) on cells of area ``cell_area_m2`` (m^2); its sum times the cell
        area is the mass inside the grid (at most 1).
    cell_area_m2 : float
    area_m2 : float
        Effort area Z (m^2).

    Returns
    -------
    float
        Mass (a probability).
    """
    p = np.asarray(density, dtype=np.float64).ravel()
    p = np.sort(p[np.isfinite(p) & (p > 0)])[::-1]
    if p.size == 0 or area_m2 <= 0:
        return 0.0
    k = area_m2 / cell_area_m2
    whole = min(int(k), p.size)
    mass = float(p[:whole].sum())
    if whole < p.size:
        mass += float(p[whole]) * (k - whole)
    return mass * cell_area_m2


def relative_area_m2(effort_m2: float, station_s: float, sweep_width_m: float, drift_ms: float) -> float:
    """The effort's area relative to the water: sum_i (v_i + |u|) D_i W (m^2).

    An aircraft at ground speed v over water drifting at u moves at most v + |u| relative to the
    targets, so the band it sweeps in the drifting frame is at most ``effort_m2`` (sum_i v_i D_i W)
    plus W |u| sum_i D_i: the factor (1 + |u| / v) on each aircraft's swept area.

    Parameters
    ----------
    effort_m2 : float
        The flown effort area sum_i v_i D_i W (m^2).
    station_s : float
        The aircraft's times on station summed, sum_i D_i (s).
    sweep_width_m : float
        W (m).
    drift_ms : float
        The fastest target's speed over ground |u| (m/s).
    """
    return float(effort_m2) + float(sweep_width_m) * abs(float(drift_ms)) * float(station_s)


def top_area_mass(x, y, weights, area_m2: float, cell_m: float) -> float:
    """Mass of point targets in the densest area ``area_m2`` of their histogram on square cells.

    The histogram has cells ``cell_m`` (m) on a side, on multiples of it from the plane's origin
    (about a sweep width: no search can sweep a region narrower than W, and no smoothing spreads the
    mass); cells are taken in order of
    decreasing mass, the last in part (:func:`effort_bound` on the histogram).

    Parameters
    ----------
    x, y : array_like
        Target positions (plane m).
    weights : float or array_like
        Each target's probability (the same for all, or one each).
    area_m2 : float
        Effort area (m^2).
    cell_m : float
        Cell side (m).

    Returns
    -------
    float
        Mass (a probability).
    """
    x, y = np.asarray(x, np.float64).ravel(), np.asarray(y, np.float64).ravel()
    w = np.broadcast_to(np.asarray(weights, np.float64), x.shape)
    ok = np.isfinite(x) & np.isfinite(y) & (w > 0)
    if not ok.any() or area_m2 <= 0:
        return 0.0
    x, y, w = x[ok], y[ok], w[ok]
    # cells on multiples of cell_m from the plane's origin: the same cells whatever the targets
    i = np.floor(x / cell_m).astype(np.int64)
    j = np.floor(y / cell_m).astype(np.int64)
    i, j = i - i.min(), j - j.min()
    _, inv = np.unique(j * (int(i.max()) + 1) + i, return_inverse=True)
    mass = np.bincount(inv.ravel(), weights=w)
    a = float(cell_m) ** 2
    return effort_bound(mass / a, a, area_m2)


def drifting_bound(start_xy, end_xy, weights, area_m2: float, cell_m: float) -> float:
    """The day's bound in the drifting frame: the larger of the targets' top-area masses at the
    window's start and at its end (:func:`top_area_mass`).

    A search sweeps a set of targets (labels), of area at most ``area_m2`` where it meets them
    (:func:`relative_area_m2`); the flow carries the set between the window's start and end, and where
    the targets converge in the window the end's histogram is the denser one, so the larger of the
    two is taken.

    Parameters
    ----------
    start_xy, end_xy : tuple of array_like
        (x, y) of the same targets (plane m) at the window's start and end.
    weights : float or array_like
        Each target's probability (not yet found).
    area_m2 : float
        Effort area relative to the water (m^2).
    cell_m : float
        Histogram cell side (m), about the sweep width.

    Returns
    -------
    float
        Mass (a probability).
    """
    return max(top_area_mass(*start_xy, weights, area_m2, cell_m), top_area_mass(*end_xy, weights, area_m2, cell_m))


def window_bound(start_xy, end_xy, weights, effort_m2: float, station_s: float, sweep_width_m: float,
                 duration_s: float) -> float:
    """The day's bound of a window from point samples of the target (a plan's tracers, a run's targets).

    The effort relative to the water (:func:`relative_area_m2`) with the samples' fastest mean speed
    over the window (their largest move from ``start_xy`` to ``end_xy`` over ``duration_s``), then the
    drifting frame's bound (:func:`drifting_bound`) at sweep-width cells.

    Parameters
    ----------
    start_xy, end_xy : tuple of array_like
        (x, y) of the same samples (plane m) at the window's start and end.
    weights : float or array_like
        Each sample's probability (a posterior's: the prior's times what the searches so far missed).
    effort_m2 : float
        sum_i v_i D_i W (m^2).
    station_s : float
        sum_i D_i (s).
    sweep_width_m : float
        W (m), also the histogram's cell side.
    duration_s : float
        The window's length (s).

    Returns
    -------
    float
        Mass (a probability).
    """
    move = np.hypot(np.asarray(end_xy[0], float) - np.asarray(start_xy[0], float),
                    np.asarray(end_xy[1], float) - np.asarray(start_xy[1], float))
    move = move[np.isfinite(move)]
    drift = float(move.max()) / float(duration_s) if move.size and duration_s > 0 else 0.0
    area = relative_area_m2(effort_m2, station_s, sweep_width_m, drift)
    return drifting_bound(start_xy, end_xy, weights, area, sweep_width_m)


def cell_points(density, x, y, sub: int):
    """Sub-cell points and their masses (piecewise-constant density): px, py, mass, cell area, cell index."""
    p = np.asarray(density, dtype=np.float64)
    x, y = np.asarray(x, float), np.asarray(y, float)
    dx, dy = abs(x[1] - x[0]), abs(y[1] - y[0])
    jj, ii = np.nonzero(np.isfinite(p) & (p > 0))
    m = p[jj, ii] * dx * dy / sub**2
    off = (np.arange(sub) + 0.5) / sub - 0.5
    ox, oy = np.meshgrid(off * dx, off * dy)
    px = (x[ii][:, None] + ox.ravel()[None]).ravel()
    py = (y[jj][:, None] + oy.ravel()[None]).ravel()
    cell = np.repeat(jj * p.shape[1] + ii, sub * sub)
    return px, py, np.repeat(m, sub * sub), dx * dy, cell


_SORTED: dict = {}


def sorted_desc(a: np.ndarray) -> np.ndarray:
    """``a`` sorted in decreasing order, remembered for the array last asked about (bisections ask often)."""
    key = (id(a), a.shape, float(a.sum()))
    if _SORTED.get("key") != key:
        _SORTED.clear()
        _SORTED.update(key=key, value=np.sort(a.ravel())[::-1], ref=a)
    return _SORTED["value"]
