"""The rings' search: what it leaves out must be what could not win, and its shortcuts must keep the answers.

Each shortcut is checked against the full computation it replaces (a sort of every cell, a walk of the
whole route, every vertex asked about) or against a case built to trigger it.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tisearch.search.planner import ring_route as rr
from tisearch.search.planner import rings as rg
from tisearch.search.sensor import sweep_width_detection

V = 380 / 3.6
W = sweep_width_detection(1500.0, V, 2.0)


def _grid(half=200e3, n=128):
    x = -half + (np.arange(n) + 0.5) * 2 * half / n
    return x, x.copy()


def _blobs(centres, sigma, x, y):
    X, Y = np.meshgrid(x, y)
    p = sum(np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * sigma**2)) for cx, cy in centres)
    return p / (p.sum() * (x[1] - x[0]) * (y[1] - y[0]))


def test_ranked_levels_are_those_of_a_sort_of_every_cell():
    rng = np.random.default_rng(0)
    pf = np.where(rng.random((90, 70)) < 0.6, 0.0, rng.random((90, 70)))
    full = np.sort(pf.ravel())[::-1]
    s = rg.ranked(pf)
    assert s.size == np.count_nonzero(pf > 0)
    assert np.array_equal(s, full[: s.size])
    assert rg.ranked(pf) is s  # remembered
    x = np.arange(70) * 100.0
    y = np.arange(90) * 100.0
    # the region's edge density: the full sort's, past the positive cells too
    for area in (5e4, 1e6, 1e9):
        k = max(min(int(area / 1e4), int((full > 0).sum()) - 1), 0)
        assert rg.edge_density(pf, x, y, area) == full[k]


def test_walk_keeps_the_entries_of_a_whole_walk_as_rings_leave():
    rng = np.random.default_rng(1)
    rings = []
    for _ in range(14):
        c, r = rng.uniform(-50e3, 50e3, 2), rng.uniform(3e3, 20e3)
        t = np.linspace(0, 2 * np.pi, int(rng.integers(8, 90)))
        ring = np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], axis=1)
        ring[-1] = ring[0]
        rings.append(ring)
    rings.append(np.array([[0.0, 0.0], [5e3, 1e3], [9e3, -2e3]]))  # an open one
    closed = [bool(np.allclose(r[0], r[-1])) for r in rings]
    trees = [cKDTree(r) for r in rings]
    seq = list(rng.permutation(len(rings)))
    walk = rr._Walk(rings, closed, trees, seq)
    while len(seq) > 1:
        _, entries = rr._ring_walk(rings, closed, trees, seq)
        for k, (e_in, e_out) in enumerate(entries):
            assert np.array_equal(walk.entry(k), e_in) and np.array_equal(walk.exit(k), e_out)
        k = int(rng.integers(len(seq)))
        del seq[k]
        walk.remove(k)


@pytest.mark.parametrize("n", [40, 700, 3000])
def test_nearest_vertex_of_a_ring_beside_another_is_the_nearest_within_a_vertex_spacing(n):
    # an ellipse inside a circle: the gap varies along the ring, so the nearest vertex is one place
    t = np.linspace(0.0, 2 * np.pi, n)
    inner = np.stack([20e3 * np.cos(t), 12e3 * np.sin(t)], axis=1)
    s = np.linspace(0.0, 2 * np.pi, 500)
    outer = np.stack([25e3 * np.cos(s) + 2e3, 25e3 * np.sin(s)], axis=1)
    tree = cKDTree(outer)
    idx = np.arange(n)
    exact = tree.query(inner)[0].min()
    d, pv, ci = rr._nearest_vertex(tree, inner, idx, np.inf)
    spacing = np.hypot(*np.diff(inner, axis=0).T).max()
    assert exact <= d <= exact + spacing
    assert d == pytest.approx(np.hypot(*(inner[ci] - outer[pv])))
    assert rr._nearest_vertex(tree, inner, idx, 0.5 * exact)[0] == np.inf  # nothing within the bound


def test_a_region_scattered_into_specks_is_given_up_and_a_compact_one_is_not():
    x, y = _grid()
    rng = np.random.default_rng(2)
    specks = _blobs(rng.uniform(-180e3, 180e3, (60, 2)), 2e3, x, y)
    compact = _blobs([(0.0, 0.0)], 40e3, x, y)
    flights = np.full(3, 1.5e6)
    pf, xf, yf = rg.fine_density(specks, x, y, rg.FINE)
    lo, hi = 0.7 * flights.sum() * W, 1.1 * flights.sum() * W
    with pytest.raises(rg.Scattered):
        rg.fit_rings(pf, xf, yf, flights, W, 1000.0, lo, hi, 0.5 * W, max_transit=rg.MAX_TRANSIT)
    assert rg.straight_rings(specks, x, y, flights, W, 1000.0).best is None
    pf, xf, yf = rg.fine_density(compact, x, y, rg.FINE)
    assert rg.fit_rings(pf, xf, yf, flights, W, 1000.0, lo, hi, 0.5 * W, max_transit=rg.MAX_TRANSIT) is not None
    assert rg.straight_rings(specks, x, y, flights, W, 1000.0, select_m=20e3).best is not None


def test_level_sets_are_not_tried_where_the_finest_straight_sides_do_not_fit(monkeypatch):
    x, y = _grid()
    p = _blobs([(0.0, 0.0)], 40e3, x, y)
    flights = np.full(2, 2e6)
    sides = []
    real = rg._plan_rings_at

    def counted(*a, **k):
        sides.append(a[9])
        return real(*a, **k)

    monkeypatch.setattr(rg, "_plan_rings_at", counted)
    st = rg.straight_rings(p, x, y, flights, W, 1000.0, max_points=1000)
    assert st.fitted and sides == [0.5 * W]
    rg.with_level_sets(st)
    assert sides[-1] == 0.0  # fitted: the level sets are tried
    sides.clear()
    st = rg.straight_rings(p, x, y, flights, W, 1000.0, max_points=8)  # far too few waypoints for any ring
    assert not st.fitted and st.best is not None
    assert rg.with_level_sets(st) is st.best
    assert 0.0 not in sides


def test_groups_are_not_planned_when_one_group_takes_every_aircraft():
    x, y = _grid()
    # a large lobe and a speck as dense far from it: the speck is too small for a ring, and needs no flight
    X, Y = np.meshgrid(x, y)
    p = np.exp(-((X + 60e3) ** 2 + Y**2) / (2 * 30e3**2))
    p += np.exp(-((X - 150e3) ** 2 + (Y - 150e3) ** 2) / (2 * 2e3**2))
    p /= p.sum() * (x[1] - x[0]) * (y[1] - y[0])
    pf, xf, yf = rg.fine_density(p, x, y, rg.FINE)
    flights = np.full(3, 1.5e6)
    area = 0.9 * flights.sum() * W
    groups = rg._groups(pf, xf, area, W)
    assert groups is not None and groups[2] >= 2
    assert rg._plan_groups(pf, xf, yf, flights, W, 1000.0, *groups, side_m=0.5 * W) is None
