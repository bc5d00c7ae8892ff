"""Negative information: what tracks already flown would have found, as a factor on the density."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

WORKERS = -1  # the tree is asked on every core (each query alone: the counts do not depend on it)


def searched_survival(x, y, tracks, t0_s: float, radius_m: float, t_detect_s: float, drifter=None,
                      step_s: float = 0.5, chunk_s: float = 300.0, sub: int = 3) -> np.ndarray:
    """Survival factor exp(-c) on the grid at t0_s of what flown tracks would have found.

    The detection model (kernels/search.py `detect`): a target within ``radius_m`` of an aircraft
    accrues exposure at 1 / ``t_detect_s`` per second and is found with probability 1 - exp(-c).
    Each track is resampled every ``step_s`` seconds; each sample, where the aircraft was at its
    time, is carried by the currents to t0_s (the target it could have seen drifts there), and a
    point's exposure is the number of samples within the radius times step_s / T. The factor is
    averaged over sub x sub points per cell (the band of a track is narrower than a cell).

    Parameters
    ----------
    x, y : array (W,), (H,)
        Cell centres (m).
    tracks : sequence of (xy (K, 2) m, t_s (K,) s in the flow's time base)
        Flown tracks, times ascending and at most t0_s.
    t0_s : float
        The time the posterior is wanted at.
    drifter : tisearch.search.drift.Drifter, optional
        Carries the samples; None: a still ocean.
    step_s, chunk_s : float
        Sampling step of the tracks (s); samples are carried in chunks of chunk_s (s), each starting
        from the end of the chunk it was flown in (an error of at most chunk_s x the current speed).

    Returns
    -------
    numpy.ndarray (H, W)
        exp(-c), averaged over each cell: multiply p by it for the posterior.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    out = np.ones((y.size, x.size))
    samples = _track_samples(tracks, step_s)
    if samples is None:
        return out
    pts, ts = samples
    if drifter is not None:
        pts = _carry(pts, ts, t0_s, drifter, chunk_s)
    return _survival_on_grid(out, x, y, pts, radius_m, t_detect_s, step_s, sub)


def _track_samples(tracks, step_s: float):
    """Every track resampled every ``step_s`` seconds: (points (M, 2), times (M,)), or None when none."""
    pts, ts = [], []
    for xy, t in tracks:
        xy, t = np.asarray(xy, float), np.asarray(t, float)
        if len(t) < 2:
            continue
        tq = np.arange(t[0], t[-1], step_s)
        pts.append(np.stack([np.interp(tq, t, xy[:, 0]), np.interp(tq, t, xy[:, 1])], axis=1))
        ts.append(tq)
    if not pts:
        return None
    return np.concatenate(pts), np.concatenate(ts)


def _carry(pts, ts, t0_s: float, drifter, chunk_s: float) -> np.ndarray:
    """The samples carried by the currents to t0_s, in chunks of ``chunk_s`` (s); in time order."""
    from tisearch.search.drift import Particles

    order = np.argsort(ts, kind="stable")
    pts, ts = pts[order], ts[order]
    moved = np.empty((0, 2))
    t = float(ts[0])
    i = 0
    while t < t0_s - 1e-9:
        b = min(t + chunk_s, t0_s)
        if len(moved):
            p = Particles(moved[:, 0], moved[:, 1])
            drifter.advance(p, t, b)
            moved = np.stack([p.x, p.y], axis=1).astype(float)
        j = int(np.searchsorted(ts, b, side="right"))
        moved = np.concatenate([moved, pts[i:j]])
        i, t = j, b
    return np.concatenate([moved, pts[i:]])


def _survival_on_grid(out, x, y, pts, radius_m: float, t_detect_s: float, step_s: float, sub: int):
    """exp(-c) of the samples ``pts`` averaged over sub x sub points per cell, written into ``out``."""
    dx, dy = abs(x[1] - x[0]), abs(y[1] - y[0])
    lo, hi = pts.min(axis=0) - radius_m - max(dx, dy), pts.max(axis=0) + radius_m + max(dx, dy)
    ci = np.flatnonzero((x >= lo[0]) & (x <= hi[0]))
    cj = np.flatnonzero((y >= lo[1]) & (y <= hi[1]))
    if ci.size == 0 or cj.size == 0:
        return out
    off = (np.arange(sub) + 0.5) / sub - 0.5
    X, Y = np.meshgrid(x[ci], y[cj])
    q = np.stack([(X[..., None, None] + off[None, :] * dx + 0 * off[:, None]).ravel(),
                  (Y[..., None, None] + off[:, None] * dy + 0 * off[None, :]).ravel()], axis=1)
    n = cKDTree(pts).query_ball_point(q, radius_m, return_length=True, workers=WORKERS)
    surv = np.exp(-n * step_s / t_detect_s).reshape(cj.size, ci.size, sub * sub).mean(axis=2)
    out[np.ix_(cj, ci)] = surv
    return out
