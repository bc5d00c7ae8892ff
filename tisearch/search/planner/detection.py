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
    pm, exposures = fleet_exposures(density, x, y, planes, radius_m, t_detect_s, samples, sensors)
    return fleet_pos(pm, exposures)


def fleet_exposures(density, x, y, planes, radius_m: float, t_detect_s: float, samples=None, sensors=None):
    """Each target's exposure c to each plane's path, as `expected_pos` counts it (same arguments).

    Returns
    -------
    weight : numpy.ndarray (N,)
        The targets' probabilities.
    exposures : list
        Per plane, the (N,) exposure c (dimensionless) of every target, or None for a path of fewer
        than two points: what `fleet_pos` turns into the expected POS, with any plane left out.
    """
    if samples is not None:
        pxy, pm = np.asarray(samples[0], float), np.asarray(samples[1], float)
    else:
        px, py, pm, _, _ = cell_points(density, x, y, SUPERSAMPLE)
        pxy = np.stack([px, py], axis=1)
    out = []
    tree = cKDTree(pxy) if pm.size else None  # the targets' tree, asked about every path's samples
    for i, a in enumerate(planes):
        if len(a.label_xy) < 2 or tree is None:
            out.append(None)
            continue
        sensor = None if sensors is None else sensors[i]
        if sensor is None or sensor.law == "paper-exposure":
            out.append(_exposure(tree, pxy, a, radius_m if sensor is None else sensor.reach_m,
                                 t_detect_s if sensor is None else sensor.scale))
        else:
            out.append(_law_exposure(tree, pxy, a, sensor))
    return pm, out


def fleet_pos(weight, exposures) -> tuple[float, list]:
    """Eq. 6 on `fleet_exposures`' exposures: (expected POS of the fleet, each plane's share alone); a
    plane whose exposure is None (no path, or grounded) adds nothing and its share is 0."""
    expo = np.zeros(weight.size)
    per = []
    for e in exposures:
        if e is None:
            per.append(0.0)
            continue
        per.append(float(np.sum(weight * (1.0 - np.exp(-e)))))
        expo += e
    return float(np.sum(weight * (1.0 - np.exp(-expo)))), per


def _exposure(tree, pxy, a, radius_m: float, t_detect_s: float) -> np.ndarray:
    """Each target's exposure c (t / T) to one aircraft's label path: its samples within r, each
    standing for PATH_STEP_M / v seconds."""
    step = PATH_STEP_M
    return sample_counts(tree, pxy, np.asarray(a.label_xy, float), step, radius_m) * (step / (a.speed_ms * t_detect_s))


def sample_counts(tree, pxy, poly, step: float, radius: float) -> np.ndarray:
    """How many of the samples ``densify(poly, step)`` lie within ``radius`` (m) of each target ``pxy``.

    Counted segment by segment rather than sample by sample: the samples of a segment from a along d
    are a + (k / n) d, k = 1..n, and those within the radius of a target z are the whole k between the
    roots of |a + (k / n) d - z| = radius. The segments are cut into chunks of about the radius, and
    ``tree`` (a cKDTree of ``pxy``) gives each chunk's targets, those within the radius plus half the
    chunk's length of its centre; the counts are the tree-of-samples' counts, with a small fraction of
    the pairs (benchmarks/speed/bench_plan.py: the scoring stage).
    """
    poly = np.asarray(poly, float)
    a, d = poly[:-1], np.diff(poly, axis=0)
    seg_len = np.hypot(d[:, 0], d[:, 1])
    n = np.maximum(1, np.ceil(seg_len / step)).astype(np.int64)  # densify's samples per segment
    spacing = seg_len / n
    m = np.clip(np.where(spacing > 0, np.floor(radius / np.where(spacing > 0, spacing, 1.0)), n), 1, n)
    m = m.astype(np.int64)  # samples per chunk
    nch = -(-n // m)
    seg = np.repeat(np.arange(n.size), nch)
    j = np.arange(seg.size) - np.repeat(np.cumsum(nch) - nch, nch)
    k0, k1 = j * m[seg] + 1, np.minimum((j + 1) * m[seg], n[seg])  # the chunk's samples, k0..k1
    t0, t1 = k0 / n[seg], k1 / n[seg]
    centre = a[seg] + 0.5 * (t0 + t1)[:, None] * d[seg]
    half = 0.5 * (t1 - t0) * seg_len[seg]
    counts = np.zeros(pxy.shape[0])
    pairs = chunk_disc_pairs(tree, pxy, a, d, seg, centre, half, radius)
    if pairs is not None:
        tg, ch, s, b, sq, dd, ok, c = pairs
        scale = n[s] / np.where(dd > 0, dd, 1.0)
        lo = np.maximum(np.ceil((-b - sq) * scale), k0[ch])
        hi = np.minimum(np.floor((-b + sq) * scale), k1[ch])
        cnt = np.where(ok, np.maximum(hi - lo + 1, 0), 0)
        cnt = np.where(dd > 0, cnt, (c <= 0) * (k1[ch] - k0[ch] + 1))  # a segment of no length: on its start
        counts += np.bincount(tg, weights=cnt, minlength=pxy.shape[0])
    counts[np.asarray(tree.query_ball_point(poly[0], radius), np.int64)] += 1  # the path's first vertex
    return counts


def chunk_disc_pairs(tree, pts, a, d, seg, centre, half, radius: float):
    """The (chunk, point) pairs near enough to meet, and each pair's circle-line quadratic.

    Chunk i lies on segment ``seg[i]`` (from ``a`` along ``d``) about ``centre[i]``, ``half[i]`` long each
    side; ``tree`` (a cKDTree of ``pts``) gives the points within ``radius`` plus that of its centre. With
    the segment's points a + u d, |a + u d - z| = radius has the roots u = (-b -+ sqrt(disc)) / dd.

    Returns
    -------
    tuple or None
        (point index, chunk index, segment index, b, sqrt(disc) (0 where none), dd, ok: real roots on a
        segment of some length, c = |a - z|^2 - radius^2), each per pair; None without pairs.
    """
    hits = tree.query_ball_point(centre, radius + half + 1e-6, workers=WORKERS)
    lens = np.fromiter((len(h) for h in hits), np.int64, len(hits))
    if not lens.sum():
        return None
    pi = np.concatenate([np.asarray(h, np.int64) for h in hits if len(h)])
    ch = np.repeat(np.arange(len(hits)), lens)
    s = seg[ch]
    ax, ay = a[s, 0] - pts[pi, 0], a[s, 1] - pts[pi, 1]
    dd = d[s, 0] ** 2 + d[s, 1] ** 2
    b = ax * d[s, 0] + ay * d[s, 1]
    c = ax * ax + ay * ay - radius * radius
    disc = b * b - dd * c
    ok = (disc >= 0) & (dd > 0)
    return pi, ch, s, b, np.sqrt(np.where(ok, disc, 0.0)), dd, ok, c


def _law_exposure(tree, pxy, a, sensor) -> np.ndarray:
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
        e[sample_counts(tree, pxy, np.asarray(a.label_xy, float), step, reach) > 0] = np.inf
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
    """Mass within W/2 of any path (label frame): what the paths sweep, overlaps counted once.

    The mass is the density's sub-cell points' (`cell_points` at ``SUPERSAMPLE``, the targets of a
    piecewise-constant density) within W/2 of the paths' vertices densified every W/8. The sub-cell points
    form a lattice, so each vertex marks the lattice points of its disc directly: no tree is built or asked
    (benchmarks/speed/bench_plan.py: the candidates stage), and a point is counted once however many discs
    hold it.

    Parameters
    ----------
    density : array_like (H, W)
        Probability density (m-2).
    x, y : array_like (W,), (H,)
        Cell-centre coordinates (m), uniformly spaced.
    pieces : sequence of array_like (K, 2)
        Label paths (m).
    width : float
        Sweep width W (m).

    Returns
    -------
    float
        The swept mass (a probability).
    """
    pts = [densify(np.asarray(p, float), width / 8)[0] for p in pieces if len(p) > 1]
    if not pts:
        return 0.0
    pts = np.concatenate(pts)
    p = np.asarray(density, dtype=np.float64)
    p = np.where(np.isfinite(p) & (p > 0), p, 0.0)
    x, y = np.asarray(x, float), np.asarray(y, float)
    dx, dy = abs(x[1] - x[0]), abs(y[1] - y[0])
    sub = SUPERSAMPLE
    off = (np.arange(sub) + 0.5) / sub - 0.5
    # the sub-cell points' coordinates, as cell_points makes them: column c * sub + a at x[c] + off[a] dx
    lx, ly = (x[:, None] + (off * dx)[None]).ravel(), (y[:, None] + (off * dy)[None]).ravel()
    # sorted along each axis (a decreasing axis has increasing points within each cell)
    ox, oy = np.argsort(lx, kind="stable"), np.argsort(ly, kind="stable")
    lx, ly = lx[ox], ly[oy]
    nxl, nyl = lx.size, ly.size
    r = 0.5 * width
    ix0, nx = _lattice_span(lx, pts[:, 0], r)
    iy0, ny = _lattice_span(ly, pts[:, 1], r)
    kx, ky = int(nx.max(initial=0)), int(ny.max(initial=0))
    # one spare row and column at infinity: a vertex's box narrower than the widest points there, out of reach
    lx, ly = np.append(lx, np.inf), np.append(ly, np.inf)
    hit = np.zeros((nyl + 1) * (nxl + 1), bool)
    if kx and ky:
        chunk = max(1, (1 << 21) // (kx * ky))  # vertices per pass: a few million candidate points at most
        ax, ay = np.arange(kx), np.arange(ky)
        for s0 in range(0, len(pts), chunk):
            sl = slice(s0, s0 + chunk)
            cx = np.where(ax[None] < nx[sl, None], ix0[sl, None] + ax[None], nxl)  # (n, kx): each box's columns
            cy = np.where(ay[None] < ny[sl, None], iy0[sl, None] + ay[None], nyl)  # (n, ky): its rows
            sx, sy = (lx[cx] - pts[sl, 0, None]) ** 2, (ly[cy] - pts[sl, 1, None]) ** 2
            ok = np.sqrt(sy[:, :, None] + sx[:, None, :]) <= r
            hit[(cy[:, :, None] * (nxl + 1) + cx[:, None, :])[ok]] = True
    hit = hit.reshape(nyl + 1, nxl + 1)[:nyl, :nxl]
    if np.any(np.diff(ox) != 1) or np.any(np.diff(oy) != 1):
        hit = hit[np.argsort(oy)][:, np.argsort(ox)]  # back in cell_points' order
    count = hit.reshape(p.shape[0], sub, p.shape[1], sub).sum(axis=(1, 3))
    return float(np.sum(p * count) * (dx * dy / sub**2))


def _lattice_span(coords, q, reach: float):
    """For each query ``q``, the run of the increasing ``coords`` within ``reach`` of it: (first index, count)."""
    lo = np.searchsorted(coords, q - reach, side="left")
    return lo, np.searchsorted(coords, q + reach, side="right") - lo
