"""What a plan is expected to find: the detection model's probability of success, and the swept mass."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from tisearch.search.planner.density import SUPERSAMPLE, cell_points
from tisearch.search.planner.paths import densify, in_box

PATH_STEP_M = 50.0  # the paths' sampling step in the expected POS
WORKERS = -1  # the trees are asked on every core (each query alone: the counts do not depend on it)


def expected_pos(density, x, y, planes, radius_m: float, t_detect_s: float, samples=None, sensors=None):
    """Eq. 6: expected probability of success P_d = sum p (1 - exp(-c)) of label-frame paths.

    A target at label point z is inside the sensor radius r of an aircraft flying a label path
    at speed v for (length of path within r) / v seconds; its detection probability is
    1 - exp(-t / T) with t summed over all passes and aircraft (kernels/search.py `detect`). The
    paths are sampled every 50 m, each sample standing for 50 m / v seconds.

    The targets are either the density's mass (piecewise constant on its cells) or, better,
    ``samples``: the tracers at the window start, ``(xy (N, 2), weight (N,))``, each weight the
    probability the tracer stands for (1 / tracers, times its posterior factor; 0 if beached).
    The tracers are drawn as the targets are, so they carry no smoothing of p: the estimate then
    differs from the simulated success only by the targets' sampling noise.

    ``sensors``: one :class:`tisearch.search.sensors.Sensor` per plane (None: the paper's law of
    ``radius_m`` and ``t_detect_s`` for each). Another law's exposure is the engine's
    (``kernels.search.detect_sensor``): definite range detects any target a path comes within W / 2 of;
    the truncated inverse cube accrues a / (2 rho^3) per metre flown at range rho < R, whose integral over a
    straight pass is :func:`tisearch.search.sensors.curves.inverse_cube_exposure`.

    Returns
    -------
    total : float
        Expected POS of the fleet (a probability).
    per_aircraft : list of float
        Each aircraft's share: the mass it would find alone (sums to more than the total where
        paths overlap).
    """
    if samples is not None:
        pxy, pm = np.asarray(samples[0], float), np.asarray(samples[1], float)
    else:
        px, py, pm, _, _ = cell_points(density, x, y, SUPERSAMPLE)
        pxy = np.stack([px, py], axis=1)
    expo = np.zeros(pm.size)
    per = []
    for i, a in enumerate(planes):
        if len(a.label_xy) < 2:
            per.append(0.0)
            continue
        sensor = None if sensors is None else sensors[i]
        if sensor is None or sensor.law == "paper-exposure":
            e = _exposure(pxy, a, radius_m if sensor is None else sensor.reach_m,
                          t_detect_s if sensor is None else sensor.scale)
        else:
            e = _law_exposure(pxy, a, sensor)
        per.append(float(np.sum(pm * (1.0 - np.exp(-e)))))
        expo += e
    return float(np.sum(pm * (1.0 - np.exp(-expo)))), per


def _exposure(pxy, a, radius_m: float, t_detect_s: float) -> np.ndarray:
    """Each target's exposure c (t / T) to one aircraft's label path."""
    step = PATH_STEP_M
    pts, _ = densify(np.asarray(a.label_xy, float), step)
    # each target's samples within r, counted in C: the tree of the path's samples asked at the
    # targets in the path's box grown by r (the others have none)
    near = np.flatnonzero(in_box(pxy[:, 0], pxy[:, 1], pts, radius_m))
    e = np.zeros(pxy.shape[0])
    e[near] = cKDTree(pts).query_ball_point(pxy[near], radius_m, return_length=True, workers=WORKERS) * (
        step / (a.speed_ms * t_detect_s))
    return e


def _law_exposure(pxy, a, sensor) -> np.ndarray:
    """Each target's exposure to one aircraft's label path under a definite-range or inverse-cube ``sensor``."""
    # the inverse cube reaches 12 sweep widths: samples a tenth of one apart resolve its 1 / rho^3 where p < 1
    step = PATH_STEP_M if sensor.law == "definite-range" else max(PATH_STEP_M, 0.1 * sensor.sweep_width_m)
    pts, _ = densify(np.asarray(a.label_xy, float), step)
    reach = sensor.reach_m
    near = np.flatnonzero(in_box(pxy[:, 0], pxy[:, 1], pts, reach))
    e = np.zeros(pxy.shape[0])
    if near.size == 0:
        return e
    if sensor.law == "definite-range":
        hit = cKDTree(pts).query_ball_point(pxy[near], reach, return_length=True, workers=WORKERS) > 0
        e[near[hit]] = np.inf
        return e
    d = cKDTree(pxy[near]).sparse_distance_matrix(cKDTree(pts), reach, output_type="coo_matrix")
    rho = np.maximum(d.data, 1e-3)  # a sample on the target: detected, whatever the cap
    e[near] = np.bincount(d.row, weights=step * sensor.scale / (2.0 * rho**3), minlength=near.size)
    return e


def tracer_samples(tracers, weight_grid=None, grid=None):
    """Tracers as targets for `expected_pos`: adrift ones, weight 1/N (times the cell's factor)."""
    from tisearch.search.drift import ADRIFT

    xy = np.stack([tracers.x, tracers.y], axis=1).astype(float)
    w = (tracers.state == ADRIFT).astype(float) / max(tracers.n, 1)
    if weight_grid is not None:
        i = np.clip(((xy[:, 0] - grid.x0) / grid.dx).astype(int), 0, grid.nx - 1)
        j = np.clip(((xy[:, 1] - grid.y0) / grid.dx).astype(int), 0, grid.ny - 1)
        w = w * np.asarray(weight_grid)[j, i]
    keep = w > 0
    return xy[keep], w[keep]


def band_mass(density, x, y, pieces, width: float) -> float:
    """Mass within W/2 of any path (label frame): what the paths sweep, overlaps counted once."""
    px, py, pm, _, _ = cell_points(density, x, y, SUPERSAMPLE)
    pts = [densify(np.asarray(p, float), width / 8)[0] for p in pieces if len(p) > 1]
    if not pts:
        return 0.0
    pts = np.concatenate(pts)
    # only points in the paths' box (grown by W/2) can be within W/2 of them: the tree is asked about those
    near = in_box(px, py, pts, 0.5 * width)
    dist, _ = cKDTree(pts).query(np.stack([px[near], py[near]], axis=1), distance_upper_bound=width,
                                  workers=WORKERS)
    return float(pm[near][dist <= 0.5 * width].sum())
