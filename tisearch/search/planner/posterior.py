"""Negative information: what tracks already flown would have found, as a factor on the density."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from tisearch.search.planner.detection import chunk_disc_pairs

WORKERS = -1  # the tree is asked on every core (each query alone: the counts do not depend on it)
# the currents carry one sample of a track in this many seconds of its flight (some 1.5 km at search speed), the
# samples between taking their neighbours' drift interpolated in time: the drift varies along a leg on the scale
# of the currents' eddies, tens of km, so the samples move by metres against the sensor's radius, while the drift
# costs a thirtieth and the drifted tracks are counted segment by segment (benchmarks/speed/bench_web.py: the
# re-plan after an upload; tests/test_plan_posterior.py: against every sample carried)
CARRY_EVERY_S = 15.0


def searched_survival(x, y, tracks, t0_s: float, radius_m: float, t_detect_s: float, drifter=None,
                      step_s: float = 0.5, chunk_s: float = 300.0, sub: int = 3,
                      carry_every_s: float = CARRY_EVERY_S) -> np.ndarray:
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
    carry_every_s : float
        The currents carry a track's samples this many seconds of flight apart, and its last (s); each
        sample between is moved by its two carried neighbours' drift, interpolated in its time. At most
        ``step_s``: every sample is carried.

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
    if drifter is None:
        # on a still ocean the samples stay on the tracks' segments: counted segment by segment
        return _survival_on_grid(out, x, y, pts, radius_m, t_detect_s, step_s, sub, tracks=tracks)
    every = int(carry_every_s // step_s)
    if every <= 1:
        pts = _carry(pts, ts, t0_s, drifter, chunk_s)
        return _survival_on_grid(out, x, y, pts, radius_m, t_detect_s, step_s, sub)
    # the carried samples lie on polylines (linear in time between the tracks' vertices and the carried
    # samples): counted segment by segment, as on a still ocean
    carried = _carry_tracks(tracks, pts, ts, step_s, t0_s, drifter, chunk_s, every)
    return carried_survival(x, y, carried, radius_m, t_detect_s, step_s, sub)


def carry_tracks(tracks, t0_s: float, drifter, step_s: float = 0.5, chunk_s: float = 300.0,
                 carry_every_s: float = CARRY_EVERY_S) -> list:
    """Flown tracks as the currents leave them at t0_s: the polylines `searched_survival` counts, (xy (K, 2) m,
    t (K,) s of flight) each; their vertices can be carried on (`carry_on`) and counted (`carried_survival`).
    ``carry_every_s`` must exceed ``step_s`` (polylines: a few samples carried, the rest interpolated)."""
    samples = _track_samples(tracks, step_s)
    if samples is None:
        return []
    every = int(carry_every_s // step_s)
    if every <= 1:
        raise ValueError(f"carry_every_s ({carry_every_s} s) must exceed step_s ({step_s} s)")
    return _carry_tracks(tracks, *samples, step_s, t0_s, drifter, chunk_s, every)


def carry_on(lines, t_from_s: float, t_to_s: float, drifter) -> list:
    """Polylines carried to ``t_from_s`` (`carry_tracks`) carried on to ``t_to_s``, every vertex a parcel of
    water (in one drift: a window's posterior costs what was flown since and one drift of the rest)."""
    from tisearch.search.drift import Particles

    if not lines or t_to_s <= t_from_s:
        return list(lines)
    xy = np.concatenate([c[0] for c in lines])
    p = Particles(xy[:, 0], xy[:, 1])
    drifter.advance(p, t_from_s, t_to_s)
    moved = np.stack([p.x, p.y], axis=1).astype(float)
    cuts = np.cumsum([len(c[0]) for c in lines])[:-1]
    return [(m, t) for m, (_, t) in zip(np.split(moved, cuts), lines, strict=True)]


def carried_survival(x, y, lines, radius_m: float, t_detect_s: float, step_s: float = 0.5, sub: int = 3) -> np.ndarray:
    """exp(-c) on the grid (cell centres ``x`` (W,), ``y`` (H,), m) of polylines already carried to the time wanted
    (`carry_tracks`, `carry_on`), their samples every ``step_s`` of flight counted segment by segment."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    out = np.ones((y.size, x.size))
    if not lines:
        return out
    return _survival_on_grid(out, x, y, np.concatenate([c[0] for c in lines]), radius_m, t_detect_s, step_s, sub,
                             tracks=lines)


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


def _carry_tracks(tracks, pts, ts, step_s: float, t0_s: float, drifter, chunk_s: float, every: int) -> list:
    """The tracks as the currents leave them at t0_s: (xy (K, 2), t (K,)) each, whose samples (every
    ``step_s`` from its start, `_track_samples`) are where the flown ones drifted to.

    Every ``every``-th sample of a track, the first and last it flew in each of `_carry`'s chunks and those
    either side of each of its vertices are carried (`_carry`, from `_track_samples`' ``pts``, ``ts``); a
    sample between moves by its carried neighbours' drift interpolated linearly in its time (the samples of
    a chunk start drifting together at its end: the drift jumps from one chunk to the next, and is smooth
    within one). The track's position and that drift are both linear in time between the track's vertices
    and the carried samples, so those times are the vertices of the drifted track.
    """
    flown = [(np.asarray(xy, float), np.asarray(t, float)) for xy, t in tracks if len(t) >= 2]
    n = [len(np.arange(t[0], t[-1], step_s)) for _, t in flown]
    starts = np.concatenate([[0], np.cumsum(n)]).astype(np.int64)
    chunk = np.searchsorted(_chunk_ends(ts, t0_s, chunk_s), ts, side="left")  # where each sample starts to drift
    pick = np.zeros(len(ts), bool)
    for (_, t), a, b in zip(flown, starts[:-1], starts[1:], strict=True):
        if b > a:
            pick[a:b:every] = True
            cut = np.flatnonzero(np.diff(chunk[a:b])) + a  # the last sample of a chunk; the next, the first
            pick[cut] = pick[cut + 1] = True
            # the samples either side of each vertex: the drift varies along a leg, not across a turn's chord
            j = (t[1:-1] - t[0]) / step_s
            pick[a + np.clip(np.floor(j), 0, b - a - 1).astype(np.int64)] = True
            pick[a + np.clip(np.ceil(j), 0, b - a - 1).astype(np.int64)] = True
            pick[b - 1] = True
    idx = np.flatnonzero(pick)
    drift = _carry(pts[idx], ts[idx], t0_s, drifter, chunk_s) - pts[idx]
    out = []
    for (xy, t), a, b in zip(flown, starts[:-1], starts[1:], strict=True):
        k = idx[(idx >= a) & (idx < b)]
        if k.size == 0:
            continue
        d = drift[np.searchsorted(idx, k)]
        tk = np.union1d(t, ts[k])
        out.append((np.stack([np.interp(tk, t, xy[:, c]) + np.interp(tk, ts[k], d[:, c]) for c in range(2)],
                             axis=1), tk))
    return out


def _chunk_ends(ts, t0_s: float, chunk_s: float) -> np.ndarray:
    """The ends of `_carry`'s chunks (s): from the first sample's time in steps of ``chunk_s`` to t0_s."""
    ends = []
    t = float(np.min(ts))
    while t < t0_s - 1e-9:
        t = min(t + chunk_s, t0_s)
        ends.append(t)
    return np.asarray(ends)


def _carry(pts, ts, t0_s: float, drifter, chunk_s: float) -> np.ndarray:
    """The samples carried by the currents to t0_s, in chunks of ``chunk_s`` (s) (`_chunk_ends`): a sample
    starts to drift at the end of the chunk it was flown in. In their own order.

    Where no sample starts at a chunk's end (the hours between windows) the drift runs on to the next end
    that adds some in one call: days of earlier searches cost a call per window, not one per chunk."""
    from tisearch.search.drift import Particles

    order = np.argsort(ts, kind="stable")
    pts, ts = pts[order], ts[order]
    moved = np.empty((0, 2))
    t = float(ts[0])
    i = 0
    ends = _chunk_ends(ts, t0_s, chunk_s)
    for k, b in enumerate(ends):
        j = int(np.searchsorted(ts, b, side="right"))
        if j == i and k < len(ends) - 1:
            continue
        if len(moved):
            p = Particles(moved[:, 0], moved[:, 1])
            drifter.advance(p, t, b)
            moved = np.stack([p.x, p.y], axis=1).astype(float)
        moved = np.concatenate([moved, pts[i:j]])
        i, t = j, b
    out = np.empty_like(pts)
    out[order] = np.concatenate([moved, pts[i:]])
    return out


def _survival_on_grid(out, x, y, pts, radius_m: float, t_detect_s: float, step_s: float, sub: int, tracks=None):
    """exp(-c) of the samples ``pts`` averaged over sub x sub points per cell, written into ``out``.
    ``tracks``: the still tracks the samples were taken on (`_track_counts` counts them per segment)."""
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
    if tracks is None:
        n = cKDTree(pts).query_ball_point(q, radius_m, return_length=True, workers=WORKERS)
    else:
        n = _track_counts(tracks, q, radius_m, step_s)
    surv = np.exp(-n * step_s / t_detect_s).reshape(cj.size, ci.size, sub * sub).mean(axis=2)
    out[np.ix_(cj, ci)] = surv
    return out


def _track_counts(tracks, q, radius_m: float, step_s: float) -> np.ndarray:
    """How many of `_track_samples`' samples (every ``step_s`` seconds of each track) lie within
    ``radius_m`` of each point ``q`` (M, 2), counted segment by segment.

    The samples of a track are t_j = t_0 + j step_s, placed on the segment whose times hold them; on
    a segment from a along d, flown from t_i to t_i+1, the samples within the radius of a point are
    the whole j whose times lie between the roots of |a + u d - q| = radius (u the segment's time
    fraction). Segments are cut into chunks of about the radius; a tree of the points gives each chunk
    the points within the radius plus half its length of its centre. The counts are those of the
    samples' own tree, with a small fraction of the pairs.
    """
    # q is a regular lattice: the unbalanced (sliding midpoint) tree is built and asked in about half the time of
    # the median-split one, with the same points found (benchmarks/speed/bench_plan.py: the posterior stage)
    tree = cKDTree(q, balanced_tree=False)
    counts = np.zeros(q.shape[0])
    for xy, t in tracks:
        xy, t = np.asarray(xy, float), np.asarray(t, float)
        if len(t) < 2:
            continue
        nj = len(np.arange(t[0], t[-1], step_s))  # the track's samples, as `_track_samples` takes them
        j_first = np.ceil((t[:-1] - t[0]) / step_s)  # each segment's first and last sample
        j_last = np.minimum(np.ceil((t[1:] - t[0]) / step_s) - 1, nj - 1)
        a, d, dt = xy[:-1], np.diff(xy, axis=0), np.diff(t)
        live = (dt > 0) & (j_last >= j_first)
        a, d, dt, t_i, j_first, j_last = a[live], d[live], dt[live], t[:-1][live], j_first[live], j_last[live]
        seg_len = np.hypot(d[:, 0], d[:, 1])
        # samples per chunk: about the radius of track
        per = np.maximum(1, np.floor(radius_m / np.maximum(seg_len / np.maximum(dt / step_s, 1.0), 1e-9)))
        nch = np.ceil((j_last - j_first + 1) / per).astype(np.int64)
        seg = np.repeat(np.arange(nch.size), nch)
        c = np.arange(seg.size) - np.repeat(np.cumsum(nch) - nch, nch)
        k0 = j_first[seg] + c * per[seg]
        k1 = np.minimum(k0 + per[seg] - 1, j_last[seg])
        u0 = (t[0] + k0 * step_s - t_i[seg]) / dt[seg]
        u1 = (t[0] + k1 * step_s - t_i[seg]) / dt[seg]
        centre = a[seg] + 0.5 * (u0 + u1)[:, None] * d[seg]
        half = 0.5 * (u1 - u0) * seg_len[seg]
        pairs = chunk_disc_pairs(tree, q, a, d, seg, centre, half, radius_m)
        if pairs is None:
            continue
        qi, ch, sg, b, sq, dd, ok, cc = pairs
        ddd = np.where(dd > 0, dd, 1.0)
        # the roots as sample indices: t = t_i + u dt = t_0 + j step
        lo = np.maximum(np.ceil((t_i[sg] + (-b - sq) / ddd * dt[sg] - t[0]) / step_s), k0[ch])
        hi = np.minimum(np.floor((t_i[sg] + (-b + sq) / ddd * dt[sg] - t[0]) / step_s), k1[ch])
        cnt = np.where(ok, np.maximum(hi - lo + 1, 0), 0)
        cnt = np.where(dd > 0, cnt, (cc <= 0) * (k1[ch] - k0[ch] + 1))  # a hold in place: on its start
        counts += np.bincount(qi, weights=cnt, minlength=q.shape[0])
    return counts
