"""The drifting frame: the flow map X(t; x) of the currents, and label-frame paths flown through it.

Targets drift; the density at the window start read in the labels x of the flow map is the
density of where each target *will* be. A path planned in that label frame is flown with each
vertex, planned for time t, at X(t; x), so a track lands on its targets when the aircraft passes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tisearch.search.planner.paths import densify

DENSIFY_M = 250.0  # vertex spacing of the drifted (ground) paths


def drift_path(label_xy: np.ndarray, speed_ms: float, flow_map: Callable | None, iterations: int = 3):
    """Fly a label-frame path in the drifting frame: ground vertices and their times.

    The aircraft flies at constant ground speed v along the ground path X_k = X(t_k; xi_k), xi_k
    the label vertices; t_k = s_k / v with s_k the ground arc length. The times depend on the
    ground path and the ground path on the times, so the fixed point is iterated (the ground
    path differs from the label path by the drift, a fraction of a percent of the flight, so
    three rounds settle it to well under a metre).

    Returns
    -------
    xy : (K, 2) ground vertices (m); t_s : (K,) seconds since the window start.
    """
    return drift_paths([label_xy], [speed_ms], flow_map, iterations=iterations)[0]


def drift_paths(label_paths, speeds_ms, flow_map: Callable | None, starts_s=None, iterations: int = 3) -> list:
    """`drift_path` for a fleet at once: one flow-map call per round for every aircraft's vertices.

    Aircraft ``k`` comes on station ``starts_s[k]`` seconds after the window start (its path's times
    count from then; the flow map is asked at those times plus the start). A point's drift does not
    depend on the others drifted with it, so the result is `drift_path`'s for each aircraft, bit
    for bit; the flow map's fixed costs (a launch per chunk) are paid once instead of per aircraft.

    Returns
    -------
    list of (xy (K, 2), t_s (K,)): ground vertices (m) and seconds since the aircraft came on station.
    """
    speeds = np.asarray(speeds_ms, float)
    starts = np.zeros(speeds.size) if starts_s is None else np.asarray(starts_s, float)
    dens = [densify(np.asarray(p, float), DENSIFY_M) if len(p) else (np.empty((0, 2)), np.empty(0))
            for p in label_paths]
    pts = [d[0] for d in dens]
    ts = [d[1] / v for d, v in zip(dens, speeds, strict=True)]
    if flow_map is None or not any(len(p) for p in pts):
        return list(zip(pts, ts, strict=True))
    cuts = np.cumsum([len(p) for p in pts])[:-1]
    xys = pts
    for _ in range(iterations):
        moved = np.asarray(flow_map(np.concatenate(pts), np.concatenate(
            [t + t0 for t, t0 in zip(ts, starts, strict=True)])), float)
        xys = np.split(moved, cuts)
        ts = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]) / v
              for xy, v in zip(xys, speeds, strict=True)]
    return list(zip(xys, ts, strict=True))


def flow_map_from_drifter(drifter, t0_s: float, horizon_s: float, chunk_s: float = 600.0) -> Callable:
    """A flow map ``(xy, t) -> positions`` for `plan_search`, by drifting the points in chunks.

    Points are advanced together from t0_s in steps of ``chunk_s``; each point's position at its
    own time is interpolated linearly between the two chunk ends around it (the flow is smooth on
    10-minute scales: the error is far below the sweep width).

    Parameters
    ----------
    drifter : tisearch.search.drift.Drifter
    t0_s : float
        The window start in the flow's time base (s).
    horizon_s : float
        Longest time after t0_s asked for (s).
    """
    return _ChunkedFlowMap(drifter, t0_s, horizon_s, chunk_s)


class _ChunkedFlowMap:
    """`flow_map_from_drifter`'s flow map: the points drifted together, chunk by chunk.

    `drift_paths` asks about the same points several times (each round of its fixed point, at
    slightly different times), so the positions at the chunk ends are kept for the points last
    asked about, and a later call drifts only the points whose time now lies past what is kept.
    Each point drifts alone, so the kept positions are those a fresh drift would give, bit for bit.
    """

    def __init__(self, drifter, t0_s: float, horizon_s: float, chunk_s: float):
        self.drifter, self.t0_s, self.horizon_s, self.chunk_s = drifter, t0_s, horizon_s, chunk_s
        self._xy = None

    def _start(self, xy):
        """Keep nothing but ``xy``: the points now asked about, at the window start."""
        self._xy = xy.copy()
        self._ends = [xy.copy()]  # positions at chunk end c (c = 0: the start), NaN where not drifted yet
        self._reached = np.zeros(xy.shape[0], np.int64)  # the last chunk end each point was drifted to
        self._state = None
        self._steps = {0: 0}  # the drift's step counter at each chunk end

    def _chunk(self, c: int):
        """Chunk ``c``'s span (s after t0_s), (a, b), b <= a past the horizon."""
        return c * self.chunk_s, min((c + 1) * self.chunk_s, self.horizon_s)

    def _extend(self, need):
        """Drift every point to chunk end ``need`` (per point) where it is not there yet."""
        from tisearch.search.drift import Particles

        todo = need > self._reached
        while todo.any():
            c = int(self._reached[todo].min())
            a, b = self._chunk(c)
            sel = np.flatnonzero(todo & (self._reached == c))
            if len(self._ends) <= c + 1:
                self._ends.append(np.full_like(self._xy, np.nan))
            pos = self._ends[c][sel]
            state = None if self._state is None else self._state[sel]
            p = Particles(pos[:, 0], pos[:, 1], state=state, steps=self._steps[c])
            self.drifter.advance(p, self.t0_s + a, self.t0_s + b)
            self._ends[c + 1][sel] = np.stack([p.x, p.y], axis=1).astype(float)
            if self._state is None:
                self._state = np.zeros(self._xy.shape[0], dtype=np.asarray(p.state).dtype)
            self._state[sel] = p.state
            self._steps[c + 1] = int(p.steps)
            self._reached[sel] = c + 1
            todo = need > self._reached

    def __call__(self, xy, t):
        xy = np.asarray(xy, float)
        t = np.clip(np.asarray(t, float), 0.0, self.horizon_s)
        if self._xy is None or self._xy.shape != xy.shape or not np.array_equal(self._xy, xy):
            self._start(xy)
        # the chunk holding each time: the first whose end reaches it (t = 0: the first chunk)
        c = np.maximum(np.ceil(t / self.chunk_s).astype(np.int64) - 1, 0)
        self._extend(c + 1)
        a = c * self.chunk_s
        b = np.minimum((c + 1) * self.chunk_s, self.horizon_s)
        out = xy.copy()
        live = b > a
        idx = np.flatnonzero(live)
        ends = np.stack(self._ends)  # (chunk ends, points, 2)
        prev, cur = ends[c[idx], idx], ends[c[idx] + 1, idx]
        w = ((t[idx] - a[idx]) / (b[idx] - a[idx]))[:, None]
        out[idx] = prev + w * (cur - prev)
        return out
