"""`band_mass`: the mass of the density's sub-cell points within W/2 of the paths, against a brute-force count."""

from __future__ import annotations

import numpy as np
import pytest

from tisearch.search.planner.density import SUPERSAMPLE, cell_points
from tisearch.search.planner.detection import band_mass
from tisearch.search.planner.paths import densify

W = 3000.0


def _brute(p, x, y, paths, width):
    """Every sub-cell point's distance to every densified vertex: the mass of those within W/2."""
    px, py, pm, _, _ = cell_points(p, x, y, SUPERSAMPLE)
    pts = np.concatenate([densify(np.asarray(q, float), width / 8)[0] for q in paths])
    near = np.zeros(px.size, bool)
    for k in range(0, px.size, 4000):
        d = np.hypot(px[k:k + 4000, None] - pts[None, :, 0], py[k:k + 4000, None] - pts[None, :, 1])
        near[k:k + 4000] = d.min(axis=1) <= 0.5 * width
    return float(pm[near].sum())


def _case(seed: int, n: int = 48, dx: float = 1300.0):
    rng = np.random.default_rng(seed)
    x = (np.arange(n) - n / 2 + 0.5) * dx
    y = (np.arange(n) - n / 2 + 0.5) * dx * 1.1
    p = rng.random((n, n)) / (n * dx) ** 2
    p[rng.random((n, n)) < 0.2] = 0.0  # cells without mass, and one not a number
    p[3, 4] = np.nan
    paths = [rng.uniform(-0.6, 0.6, (5, 2)) * n * dx for _ in range(3)]
    paths.append(np.array([[x[0] - 5e3, 0.0], [x[-1] + 5e3, 1e3]]))  # across the whole grid and past its edges
    return p, x, y, paths


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_band_mass_is_the_brute_force_count(seed):
    p, x, y, paths = _case(seed)
    assert band_mass(p, x, y, paths, W) == pytest.approx(_brute(p, x, y, paths, W), rel=1e-12)


def test_band_mass_on_decreasing_axes_is_the_same():
    # the grid's rows from north to south, its columns from east to west: the same cells, the same mass
    p, x, y, paths = _case(3)
    ref = _brute(p, x, y, paths, W)
    assert band_mass(p[::-1], x, y[::-1], paths, W) == pytest.approx(ref, rel=1e-12)
    assert band_mass(p[:, ::-1], x[::-1], y, paths, W) == pytest.approx(ref, rel=1e-12)
    assert ref > 0.1


def test_band_mass_of_a_path_off_the_grid_or_too_short_is_zero():
    p, x, y, _ = _case(4)
    assert band_mass(p, x, y, [np.array([[1e7, 1e7], [1.1e7, 1e7]])], W) == 0.0
    assert band_mass(p, x, y, [np.array([[0.0, 0.0]])], W) == 0.0


def test_band_mass_of_a_width_wider_than_the_grid_is_all_its_mass():
    p, x, y, _ = _case(5)
    clean = np.where(np.isfinite(p) & (p > 0), p, 0.0)
    total = float(clean.sum()) * (x[1] - x[0]) * (y[1] - y[0])
    assert band_mass(p, x, y, [np.array([[0.0, 0.0], [10.0, 0.0]])], 1e6) == pytest.approx(total, rel=1e-12)
