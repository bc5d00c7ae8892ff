"""What a search run keeps: target and density frames, aircraft tracks, the day's polygons.

The arrays :meth:`Recorder.finish` returns are the ones :func:`tisearch.outputs.results.build_dataset`
stores.
"""

from __future__ import annotations

import numpy as np

from tisearch.search.drift import density

TRACK_EVERY_S = 60.0  # agent track samples inside windows
FRAME_IN_WINDOW_S = 600.0  # target/density frames inside windows
FRAME_OUTSIDE_S = 3 * 3600.0  # ... and between them
DENSITY_SMOOTH_CELLS = 1.0  # kernel density bandwidth (cells)

POLYGON_KEYS = ("hull", "matched", "reported")  # the day polygons the results file stores (WKT)


class Recorder:
    """Collects the time series of one batch.

    Parameters
    ----------
    windows : tuple of Window
    strategies : tuple of str
    n_realizations, n_targets, n_aircraft : int
    tracked : int
        Realizations (the batch's first) whose target positions are stored in the frames.
    land : array (ny, nx), optional
        Land on the search grid: the densities the recorder computes are zero there.
    """

    def __init__(self, windows, strategies, n_realizations, n_targets, n_aircraft, tracked, land=None):
        self.land = land
        self.windows = windows
        self.nR, self.M, self.A, self.tracked = n_realizations, n_targets, n_aircraft, tracked
        self.track_t: list[float] = []
        self.tracks: dict[str, list] = {name: [] for name in strategies}
        self.frame_t: list[float] = []
        self.frames_tx: list = []
        self.frames_ty: list = []
        self.frames_p: list = []
        self.day_p: dict[int, np.ndarray] = {}
        self.polygons: dict[str, dict[int, str]] = {k: {} for k in POLYGON_KEYS}
        self._last_frame = -1e300
        self._last_track = -1e300

    def wants_frame(self, t) -> bool:
        inside = any(w.start_s - 1e-6 <= t <= w.end_s + 1e-6 for w in self.windows)
        every = FRAME_IN_WINDOW_S if inside else FRAME_OUTSIDE_S
        return t - self._last_frame >= every - 1e-6

    def frame(self, t, tracers, targets, grid, p=None) -> None:
        if self.frame_t and abs(self.frame_t[-1] - t) < 1e-6:
            return
        self._last_frame = t
        self.frame_t.append(t)
        k = self.tracked * self.M
        self.frames_tx.append(np.asarray(targets.x[:k], np.float32).reshape(self.tracked, self.M).copy())
        self.frames_ty.append(np.asarray(targets.y[:k], np.float32).reshape(self.tracked, self.M).copy())
        if p is None:
            p = density(tracers, grid, tracers.n, DENSITY_SMOOTH_CELLS, land=self.land)
        self.frames_p.append(np.asarray(p, np.float32))

    def day(self, w, p) -> None:
        self.day_p[w.day] = np.asarray(p, np.float32)

    def polygon(self, key: str, day: int, geom) -> None:
        """A day's polygon (plane geometry or None) under ``key``; keys outside POLYGON_KEYS are not stored."""
        if key in self.polygons:
            self.polygons[key][day] = geom.wkt if geom is not None else ""

    def wants_track(self, t, w) -> bool:
        # every strategy asks at the same t: the first one's call must not stop the others'
        due = t - self._last_track >= TRACK_EVERY_S - 1e-6 or abs(t - self._last_track) < 1e-6
        return due or abs(t - w.end_s) < 1e-6

    def track(self, name, t, ag) -> None:
        if not self.track_t or abs(self.track_t[-1] - t) > 1e-6:
            self.track_t.append(t)
            self._last_track = t
            for other in self.tracks:
                self.tracks[other].append(None)
        xy = np.stack([ag.px, ag.py], axis=-1).astype(np.float32)
        xy[ag.active == 0] = np.nan
        self.tracks[name][-1] = xy

    def finish(self, det_abs: dict, tracers) -> dict:
        K = len(self.track_t)
        out_tracks = {}
        for name, lst in self.tracks.items():
            arr = np.full((self.nR, K, self.A, 2), np.nan, np.float32)
            for k, xy in enumerate(lst):
                if xy is not None:
                    arr[:, k] = xy
            out_tracks[name] = arr
        return {
            "track_t": np.asarray(self.track_t), "tracks": out_tracks,
            "frame_t": np.asarray(self.frame_t),
            "target_x": np.stack(self.frames_tx, axis=1), "target_y": np.stack(self.frames_ty, axis=1),
            "density": np.stack(self.frames_p), "day_density": self.day_p,
            **self.polygons,
            "det_abs": det_abs, "tracer_counts": tracers.counts(),
        }
