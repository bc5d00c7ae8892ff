"""The sample-average-approximation bracket of the definite-range optimum (search.optimal.path_bracket).

Analytic: a uniform disc (the optimum is the effort's share of the disc's area) and a circular normal
density (the mass of the densest cells, exact from the cells' integrals, within a point of the closed
form 1 - exp(-E / (2 pi sigma^2))), static and drifting a cell a step. The upper estimate holds the
optimum, the lower one stays under it, and the bracket narrows as the sets grow.
"""

import math

import numpy as np
import pytest
from scipy.special import erf

from tisearch.search import optimal as op

CELL = 1.0


def _cells(x, y, shift):
    """(T, K) lattice cells of the tracers at (x + shift_t, y): one number per (i, j) lattice cell."""
    out = []
    for s in shift:
        i = np.floor((x + s) / CELL).astype(np.int64) + 1000
        j = np.floor(y / CELL).astype(np.int64) + 1000
        out.append(i * 4000 + j)
    flat = np.stack(out)
    _, num = np.unique(flat, return_inverse=True)
    return num.reshape(flat.shape)


def _gaussian_cell_optimum(sigma, effort_cells):
    """The densest effort_cells cells' mass of a circular normal centred on a lattice corner (exact)."""
    edges = np.arange(-12 * sigma, 12 * sigma + CELL, CELL)
    p = np.diff(0.5 * (1 + erf(edges / (sigma * math.sqrt(2)))))
    m = np.sort(np.outer(p, p).ravel())[::-1]
    full = int(effort_cells)
    return float(m[:full].sum() + (effort_cells - full) * m[full])


@pytest.mark.parametrize("shift", [(0.0,), (0.0, 1.0, 2.0)])
def test_bracket_holds_the_uniform_discs_area_share_and_narrows(shift):
    """Uniform disc of radius 12 cells, effort 0.3 of its area (spread over the steps): the optimum is 0.3,
    static or drifting a whole cell a step (the drifting frame is the static one)."""
    R, share = 12.0, 0.3
    rng = np.random.default_rng(5)
    K = 64000
    r, a = R * np.sqrt(rng.random(K)), 2 * np.pi * rng.random(K)
    cells = _cells(r * np.cos(a), r * np.sin(a), shift)
    T = len(shift)
    E = np.full(T, share * math.pi * R**2 / T)
    gaps = []
    for n in (1000, 16000):
        b = op.path_bracket(cells, E, CELL**2, sets=4, max_per_set=n, seed=1)
        assert b.tracers_per_set == n
        assert b.lower[-1] - 3 * b.lower_se[-1] <= share <= b.upper[-1] + 3 * b.upper_se[-1]
        assert b.lower[-1] <= b.upper[-1]
        gaps.append(b.upper[-1] - b.lower[-1])
    # the bracket narrows as N grows: a flat density is the sample's worst case (every cell as good as the
    # next, the programme picks the luckiest), so the upper estimate falls slowly
    assert gaps[1] < 0.5 * gaps[0]
    assert gaps[1] < 0.07


def test_bracket_holds_the_gaussians_optimum():
    """Circular normal, sigma 6 cells, effort the area of the disc of radius sigma: the densest cells hold
    the exact lattice optimum, within a point of 1 - exp(-1/2); two days, the second drifting a cell."""
    sigma = 6.0
    rng = np.random.default_rng(11)
    K = 80000
    x, y = rng.normal(0, sigma, K), rng.normal(0, sigma, K)
    cells = _cells(x, y, (0.0, 0.0, 1.0, 1.0))
    e_cells = math.pi * sigma**2
    E = np.full(4, e_cells / 4)
    day = np.array([0, 0, 1, 1])
    exact = [_gaussian_cell_optimum(sigma, e_cells / 2), _gaussian_cell_optimum(sigma, e_cells)]
    assert exact[1] == pytest.approx(1 - math.exp(-0.5), abs=0.01)
    b = op.path_bracket(cells, E, CELL**2, day=day, sets=4, seed=2)
    for d in range(2):
        assert b.lower[d] - 3 * b.lower_se[d] <= exact[d] <= b.upper[d] + 3 * b.upper_se[d]
        assert b.upper[d] - b.lower[d] < 0.03
    assert np.all(np.diff(b.upper) >= 0) and np.all(np.diff(b.lower) >= 0)  # cumulative by day


def test_one_set_of_path_bound_is_its_programme():
    """Each set's value is path_bound's on that set, and its coverage judged on itself gives it back."""
    rng = np.random.default_rng(3)
    K = 4000
    c = rng.integers(0, 30, (3, K))
    E = np.array([2.0, 3.0, 1.5])
    b = op.path_bracket(c, E, 1.0, sets=2, seed=0)
    perm = np.random.default_rng(0).permutation(K)
    vals = [op.path_bound(c[:, perm[j * 2000:(j + 1) * 2000]], np.full(2000, 1 / 2000), E, 1.0) for j in range(2)]
    assert b.upper[-1] == pytest.approx(np.mean([v.pos for v in vals]), abs=1e-7)
    own = op.path_value(c[:, perm[:2000]], np.full(2000, 1 / 2000), vals[0].z).sum()
    assert own == pytest.approx(vals[0].pos, abs=1e-6)


def test_pooled_upper_is_the_programme_of_the_pooled_sets_and_the_lower_is_judged_apart():
    """pool=2: the upper estimate is the programme of two sets' tracers together, lower than the sets' mean
    (a larger sample fits it less); the lower estimate is the other sets' mean coverage judged on each set."""
    rng = np.random.default_rng(4)
    K, N = 6000, 1500
    c = rng.integers(0, 40, (2, K))
    E = np.array([3.0, 2.0])
    one, two = op.path_bracket(c, E, 1.0, sets=4, seed=0), op.path_bracket(c, E, 1.0, sets=4, seed=0, pool=2)
    perm = np.random.default_rng(0).permutation(K)
    g = [perm[j * N:(j + 1) * N] for j in range(4)]
    pooled = [op.path_bound(c[:, np.concatenate(g[2 * h:2 * h + 2])], np.full(2 * N, 1 / (2 * N)), E, 1.0)
              for h in range(2)]
    assert two.upper[-1] == pytest.approx(np.mean([v.pos for v in pooled]), abs=1e-7)
    assert two.upper[-1] < one.upper[-1]
    assert two.lower[-1] == one.lower[-1]
    z = [op.path_bound(c[:, gj], np.full(N, 1 / N), E, 1.0).z for gj in g]
    width = max(v.shape[1] for v in z)
    z = [np.pad(v, ((0, 0), (0, width - v.shape[1]))) for v in z]
    judged = [op.path_value(c[:, g[j]], np.full(N, 1 / N), sum(z[i] for i in range(4) if i != j) / 3).sum()
              for j in range(4)]
    assert one.lower[-1] == pytest.approx(np.mean(judged), abs=1e-6)
    assert one.lower[-1] <= two.upper[-1]


def test_bad_sets():
    with pytest.raises(ValueError, match="sets"):
        op.path_bracket(np.zeros((1, 10), np.int64), [1.0], 1.0, sets=1)


def test_top_area_bracket_holds_the_gaussians_densest_cells():
    """One step: the sample's densest cells err high, cells chosen on one half judged on the other err low,
    and the exact densest cells' mass of the circular normal lies between them."""
    sigma = 6.0
    rng = np.random.default_rng(9)
    e_cells = math.pi * sigma**2
    exact = _gaussian_cell_optimum(sigma, e_cells)
    widths = []
    for n in (4000, 200000):
        x, y = rng.normal(0, sigma, n), rng.normal(0, sigma, n)
        upper, lower = op.top_area_bracket(x, y, e_cells * CELL**2, CELL, seed=1)
        assert lower - 3 / math.sqrt(n) <= exact <= upper + 3 / math.sqrt(n)
        widths.append(upper - lower)
    assert widths[1] < 0.5 * widths[0] and widths[1] < 0.02


def test_a_set_found_whole_by_the_first_day_keeps_that_days_coverage():
    """Effort enough for every cell on day 0: the later days stay at certainty, their lower estimates too."""
    rng = np.random.default_rng(6)
    c = rng.integers(0, 10, (4, 2000))
    b = op.path_bracket(c, np.array([6.0, 6.0, 1.0, 1.0]), 1.0, day=np.array([0, 0, 1, 2]), sets=4)
    assert np.allclose(b.upper, 1.0) and np.allclose(b.lower, 1.0)
