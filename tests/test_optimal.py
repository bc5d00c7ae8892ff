"""The optimal search: Stone's allocation against closed forms, Brown's forward-and-backward algorithm
against Stone's on chains whose optimum is known, and the bound against feasible allocations."""

import numpy as np
import pytest
from scipy import sparse

from tisearch.search import optimal as op


def _gaussian_mass(n, dx, sigma):
    x = (np.arange(n) - n / 2 + 0.5) * dx
    X, Y = np.meshgrid(x, x)
    return np.exp(-(X**2 + Y**2) / (2 * sigma**2)) / (2 * np.pi * sigma**2) * dx * dx


@pytest.mark.parametrize("ratio", [0.1, 1.0, 3.0])
def test_stone_uniform_is_one_minus_exp(ratio):
    cells, a = 400, 4.0e6
    A = cells * a
    phi, pod = op.stone_allocation(np.full(cells, 1.0 / cells), a, ratio * A)
    assert pod == pytest.approx(op.uniform_pod(ratio * A, A), rel=1e-12)
    assert pod == pytest.approx(1 - np.exp(-ratio), rel=1e-12)
    assert np.allclose(phi, ratio)  # a uniform density is covered uniformly
    assert phi.sum() * a == pytest.approx(ratio * A)


@pytest.mark.parametrize("u", [0.5, 2.0, 5.0])
def test_stone_gaussian_closed_form(u):
    sigma, dx = 10e3, 250.0
    m = _gaussian_mass(400, dx, sigma)
    E = np.pi * sigma**2 * u**2
    phi, pod = op.stone_allocation(m, dx * dx, E)
    assert phi.sum() * dx * dx == pytest.approx(E, rel=1e-12)  # all the effort, none more
    assert pod == pytest.approx(op.gaussian_pod(E, sigma), abs=2e-4)
    assert pod == pytest.approx(1 - (1 + u) * np.exp(-u), abs=2e-4)


def test_stone_is_best_of_random_allocations():
    rng = np.random.default_rng(3)
    m = rng.random(200)
    m /= m.sum()
    a, E = 1.0, 80.0
    _, best = op.stone_allocation(m, a, E)
    for _ in range(50):
        phi = rng.random(200)
        phi *= E / (phi.sum() * a)
        assert np.sum(m * -np.expm1(-phi)) <= best + 1e-12


def test_definite_law_is_the_effort_bound():
    from tisearch.search.planner import effort_bound

    rng = np.random.default_rng(5)
    p = rng.random((30, 40))
    a = 4e6
    p /= p.sum() * a
    for E in (0.0, 3.3 * a, 250.5 * a, 2000 * a):
        _, pod = op.stone_allocation(p * a, a, E, law="definite")
        assert pod == pytest.approx(effort_bound(p, a, E), abs=1e-12)


def _line_density(n, rng):
    p = rng.random(n) ** 3
    return p / p.sum()


def test_forward_backward_static_target_is_stone_of_the_total():
    rng = np.random.default_rng(1)
    n, a = 60, 1.0
    p0 = _line_density(n, rng)
    E = np.array([4.0, 0.0, 7.0, 2.5, 6.0])
    res = op.forward_backward(p0, sparse.identity(n, format="csr"), E, a, tol=1e-12, max_iter=500)
    _, stone = op.stone_allocation(p0, a, E.sum())
    assert res.pos == pytest.approx(stone, abs=1e-8)
    assert np.allclose(res.phi.sum(axis=0), op.stone_allocation(p0, a, E.sum())[0], atol=1e-4)


def test_forward_backward_on_a_shift_is_the_static_optimum():
    rng = np.random.default_rng(2)
    n, a = 50, 2.0
    p0 = _line_density(n, rng)
    shift = sparse.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) + 1) % n)), shape=(n, n))
    E = np.array([10.0, 3.0, 6.0, 1.0])
    res = op.forward_backward(p0, shift, E, a, tol=1e-12, max_iter=500)
    _, stone = op.stone_allocation(p0, a, E.sum())
    assert res.pos == pytest.approx(stone, abs=1e-8)
    # the coverage follows the mass: step t's field is the static one shifted by t cells
    total = sum(np.roll(res.phi[t], -t) for t in range(E.size))
    assert np.allclose(total, op.stone_allocation(p0, a, E.sum())[0], atol=1e-4)


def test_shift_off_the_grid_loses_the_mass():
    n = 10
    p0 = np.zeros(n)
    p0[-1] = 1.0  # moves off the grid after the first step
    shift = sparse.csr_matrix((np.ones(n - 1), (np.arange(n - 1), np.arange(1, n))), shape=(n, n))
    res = op.forward_backward(p0, shift, [1.0, 5.0], 1.0)
    assert res.pos == pytest.approx(1 - np.exp(-1.0), abs=1e-12)  # only the first step can find it
    assert res.pos_steps[1] == pytest.approx(0.0, abs=1e-15)


def _diffusing_chain(n, stay=0.6):
    i = np.arange(n)
    rows = np.concatenate([i, i[1:], i[:-1]])
    cols = np.concatenate([i, i[1:] - 1, i[:-1] + 1])
    vals = np.concatenate([np.full(n, stay), np.full(n - 1, (1 - stay) / 2), np.full(n - 1, (1 - stay) / 2)])
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))  # the ends leak: mass leaves the grid


def test_pos_never_decreases_with_effort():
    rng = np.random.default_rng(4)
    n = 40
    p0, P = _line_density(n, rng), _diffusing_chain(n)
    last = 0.0
    for E in (0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0):
        pos = op.forward_backward(p0, P, np.full(6, E), 1.0, tol=1e-11).pos
        assert pos >= last - 1e-10
        last = pos
    assert last < p0.sum()


def test_optimum_is_above_feasible_searches():
    """A lawnmower-like search (uniform coverage of the densest band, every step) and Stone's static
    allocation repeated each step are feasible: the optimum finds at least as much, and each sweep of the
    algorithm finds at least as much as the one before."""
    rng = np.random.default_rng(6)
    n, T, E = 40, 5, 3.0
    p0, P = _line_density(n, rng), _diffusing_chain(n, 0.5)
    best = op.forward_backward(p0, P, np.full(T, E), 1.0, tol=1e-12)
    assert best.converged
    band = np.argsort(-p0)[:6]
    mower = np.zeros((T, n))
    mower[:, band] = E / band.size
    myopic = np.stack([op.stone_allocation(p0, 1.0, E)[0]] * T)
    for phi in (mower, myopic):
        assert op.allocation_pos(p0, P, phi).sum() <= best.pos + 1e-12
    assert op.allocation_pos(p0, P, best.phi).sum() == pytest.approx(best.pos)
    sweeps = [op.forward_backward(p0, P, np.full(T, E), 1.0, max_iter=k, tol=0).pos for k in (1, 2, 4, 8)]
    assert all(b >= a - 1e-13 for a, b in zip(sweeps[:-1], sweeps[1:], strict=True))


def test_transition_from_cells_rows():
    c0 = np.array([0, 0, 0, 0, 1, 1, 2, -1])
    c1 = np.array([0, 1, 1, -1, 2, 2, 0, 3])
    P = op.transition_from_cells(c0, c1, 4).toarray()
    assert np.allclose(P[0], [0.25, 0.5, 0, 0])  # one of four left the grid
    assert np.allclose(P[1], [0, 0, 1, 0])
    assert np.allclose(P[2], [1, 0, 0, 0])
    assert np.allclose(P[3], [0, 0, 0, 1])  # no tracer: it keeps its (zero) mass


def test_bad_law():
    with pytest.raises(ValueError, match="law"):
        op.stone_allocation([1.0], 1.0, 1.0, law="cookie")


def _path_value(cells, mass, z):
    """sum_k m_k min(1, sum_t z_t(c_t(k))): what coverage z finds of the paths under the definite-range law."""
    T = cells.shape[0]
    cover = sum(np.where(cells[t] >= 0, z[t][np.maximum(cells[t], 0)], 0.0) for t in range(T))
    return float(np.sum(mass * np.minimum(cover, 1.0)))


def test_path_bound_static_is_the_top_area_of_the_total():
    """A static target under the definite-range law: the bound is the densest area of the total effort
    (Stone's allocation with that law, the effort bound), however the effort is cut in steps."""
    from tisearch.search.planner import effort_bound

    rng = np.random.default_rng(7)
    n, K = 60, 3000
    c = rng.choice(n, K, p=_line_density(n, rng))
    cells = np.stack([c] * 4)
    mass = np.full(K, 1.0 / K)
    E = np.array([4.5, 0.0, 7.25, 2.5])
    hist = np.bincount(c, minlength=n) / K
    res = op.path_bound(cells, mass, E, 1.0)
    assert res.pos == pytest.approx(effort_bound(hist, 1.0, E.sum()), abs=1e-9)
    assert res.pos == pytest.approx(op.stone_allocation(hist, 1.0, E.sum(), law="definite")[1], abs=1e-9)
    assert res.pos == pytest.approx(_path_value(cells, mass, res.z), abs=1e-9)  # its coverage reaches it


def _lattice(n, E, q):
    """(N, n) every allocation of E cells' worth over n cells in steps of 1/q, none above 1 a cell."""
    g = np.stack(np.meshgrid(*[np.arange(q + 1)] * n, indexing="ij"), -1).reshape(-1, n)
    return g[g.sum(axis=1) == int(round(E * q))] / q


@pytest.mark.parametrize("seed", range(4))
def test_path_bound_two_steps_is_the_enumerated_optimum(seed):
    """Two steps: every allocation of a lattice of spacing 1/q finds at most the bound, and the best of them
    is within the lattice's reach of it (the value moves by at most a cell's mass per unit of coverage
    moved); the bound's own coverage reaches it. The forward-and-backward allocation under the
    definite-range law (a feasible search of the cell chain) stays below it."""
    rng = np.random.default_rng(seed)
    n, K, q = 4, 400, 12
    c0 = rng.choice(n, K, p=_line_density(n, rng))
    move = rng.integers(-1, 2, K)
    c1 = np.where((c0 + move >= 0) & (c0 + move < n), c0 + move, -1)  # some leave the grid
    cells, mass = np.stack([c0, c1]), np.full(K, 1.0 / K)
    E = (1.5, 1.25)
    res = op.path_bound(cells, mass, E, 1.0)
    A, B = _lattice(n, E[0], q), _lattice(n, E[1], q)
    B1 = np.concatenate([B, np.zeros((B.shape[0], 1))], axis=1)  # the off-grid cell -1: never covered
    pairs, count = np.unique(np.stack([c0, c1], 1), axis=0, return_counts=True)
    values = sum(k / K * np.minimum(1.0, A[:, i, None] + B1[None, :, j])
                 for (i, j), k in zip(pairs, count, strict=True))
    best = float(values.max())
    assert best <= res.pos + 1e-9
    reach = max(np.bincount(c0, minlength=n).max(), np.bincount(c1[c1 >= 0], minlength=n).max()) / K
    assert res.pos - best <= 2 * n / q * reach
    assert _path_value(cells, mass, res.z) == pytest.approx(res.pos, abs=1e-9)
    P = op.transition_from_cells(c0, c1, n)
    fab = op.forward_backward(np.bincount(c0, minlength=n) / K, P, E, 1.0, tol=1e-14, law="definite")
    assert fab.pos <= res.pos + 1e-9


def test_path_bound_by_day_is_cumulative_and_above_the_exponential_optimum():
    rng = np.random.default_rng(8)
    n, K, T = 40, 2000, 6
    c = [rng.choice(n, K, p=_line_density(n, rng))]
    for _ in range(T - 1):
        nxt = c[-1] + rng.integers(-1, 2, K)
        c.append(np.where((c[-1] >= 0) & (nxt >= 0) & (nxt < n), nxt, -1))
    cells, mass = np.stack(c), np.full(K, 1.0 / K)
    E, day = np.full(T, 3.0), np.repeat([0, 1, 2], 2)
    res = op.path_bound(cells, mass, E, 1.0, day=day)
    assert np.all(np.diff(res.pos_by_day) >= -1e-12) and res.pos == res.pos_by_day[-1]
    P = [op.transition_from_cells(a, b, n) for a, b in zip(c[:-1], c[1:], strict=True)]
    phi = op.forward_backward(np.bincount(c[0], minlength=n) / K, P, E, 1.0, tol=1e-12).phi
    # any allocation, judged on the paths, finds at most the bound: by the definite law, and by the
    # exponential one (1 - exp(-z) <= min(z, 1))
    cover = sum(phi[t][np.maximum(c[t], 0)] * (c[t] >= 0) for t in range(T))
    assert np.sum(mass * -np.expm1(-cover)) <= _path_value(cells, mass, phi) <= res.pos + 1e-9


def test_path_bound_at_sweep_width_cells_of_a_dense_static_disc_is_the_area_share():
    """A static disc of tracers, 64 in every whole sweep-width cell, two steps of a tenth of the whole cells'
    area each: the programme finds the mass of a fifth of those cells (the densest), far below 1."""
    W, s = 3000.0, 3000.0 / 8
    k = np.arange(-60, 60) + 0.5
    x, y = np.meshgrid(k * s, k * s)
    inside = np.hypot(x, y) <= 20e3
    x, y = x[inside], y[inside]
    c = (np.floor(x / W).astype(np.int64) + 100) * 1000 + np.floor(y / W).astype(np.int64) + 100
    _, c = np.unique(c, return_inverse=True)
    cells = np.stack([c.ravel(), c.ravel()])
    n_cells = int(c.max()) + 1
    full = np.bincount(c.ravel(), minlength=n_cells) == 64
    effort = np.array([0.1, 0.1]) * full.sum() * W**2
    got = op.path_bound(cells, np.full(x.size, 1.0 / x.size), effort, W**2).pos
    assert got == pytest.approx(0.2 * full.sum() * 64 / x.size, rel=1e-6)
