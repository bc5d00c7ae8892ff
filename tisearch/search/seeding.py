"""Seeding particles in polygons of the plane.

Tracers are quasi-random (Halton, as in the paper) so that 1e5 of them sample a splash
area evenly; targets are pseudo-random, one independent stream per realization, so a
realization is the same whether it runs alone or in a batch.
"""

from __future__ import annotations

import numpy as np
import shapely


def halton_in_polygon(polygon, n: int, seed: int | None = None) -> np.ndarray:
    """``n`` Halton points (an (n, 2) array, metres) inside ``polygon`` (plane metres).

    Points of the 2-D Halton sequence over the polygon's bounding box are kept when
    inside the polygon, in sequence order, until ``n`` are found. ``seed`` scrambles the
    sequence (None: the plain, unscrambled sequence).
    """
    if n <= 0:
        return np.zeros((0, 2))
    xmin, ymin, xmax, ymax = polygon.bounds
    frac = max(polygon.area / max((xmax - xmin) * (ymax - ymin), 1e-300), 1e-6)
    from scipy.stats import qmc  # here, not at the top: scipy.stats costs a second of every CLI start

    sampler = qmc.Halton(d=2, scramble=seed is not None, seed=seed)
    out, have = [], 0
    while have < n:
        m = int(np.ceil((n - have) / frac * 1.1)) + 16
        u = sampler.random(m)
        px, py = xmin + u[:, 0] * (xmax - xmin), ymin + u[:, 1] * (ymax - ymin)
        keep = shapely.contains_xy(polygon, px, py)
        out.append(np.stack([px[keep], py[keep]], axis=1))
        have += int(keep.sum())
    return np.concatenate(out)[:n]


def uniform_in_polygon(polygon, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` independent uniform points (n, 2) in ``polygon`` by rejection from its bounding box."""
    xmin, ymin, xmax, ymax = polygon.bounds
    out, have = [], 0
    while have < n:
        m = 2 * (n - have) + 16
        px = rng.uniform(xmin, xmax, m)
        py = rng.uniform(ymin, ymax, m)
        keep = shapely.contains_xy(polygon, px, py)
        out.append(np.stack([px[keep], py[keep]], axis=1))
        have += int(keep.sum())
    return np.concatenate(out)[:n]


def realization_rng(seed: int, realization: int, stream: int) -> np.random.Generator:
    """The random generator of one (seed, realization, stream): independent of batching."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(realization), int(stream)]))
