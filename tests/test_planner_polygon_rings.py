"""Straight-sided rings (`tisearch.search.planner.rings.polygon_rings`) and the rings' choice by the route's cut.

Analytic: a square's rings are squares W apart; offsets keep the bands touching; a route of at most the
budget's waypoints flies the chosen rings without losing mass to the cut.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from tisearch.search import planner as pl
from tisearch.search.planner.route import _corners
from tisearch.search.sensor import sweep_width_detection

V = 380 / 3.6
W = sweep_width_detection(1500.0, V, 2.0)


def test_rings_of_a_square_are_squares_a_sweep_width_apart():
    side = 20 * W
    sq = shapely.box(-side / 2, -side / 2, side / 2, side / 2)
    rings = pl.rings.polygon_rings([sq], W, 0.25 * W)
    # rings inset by 0, W, 2W, ...: side - 2 k W, while longer than 2 W (k = 0 .. 9; the last, of side 2 W, is
    # a ring 8 W long)
    assert len(rings) == 10
    for k, r in enumerate(rings):
        assert np.allclose(r[0], r[-1])
        assert len(r) == 5  # four straight legs
        half = side / 2 - k * W
        assert np.allclose(np.abs(r), half, atol=1e-6 * side)


def test_inner_rings_of_a_disk_lie_a_sweep_width_inside_the_outer_within_the_tolerance():
    # a disk's outline as a polygon within tol; each inner ring is a mitred offset (every side exactly W in from
    # the one before) simplified within SIDE_INNER tol, so each vertex lies W from the ring outside it, +- tol
    R, tol = 30 * W, 0.5 * W
    disk = shapely.Polygon(pl.paths.densify(np.asarray(shapely.Point(0, 0).buffer(R, 256).exterior.coords),
                                            200.0)[0])
    rings = pl.rings.polygon_rings([disk], W, tol)
    assert len(rings) >= 25
    assert len(rings[0]) < 60  # few straight sides, where the circle had hundreds of vertices
    for outer, inner in zip(rings[:-1], rings[1:], strict=False):
        d = shapely.distance(shapely.points(inner[:-1]), shapely.LinearRing(outer))
        assert np.all(np.abs(d - W) <= tol + 1e-6)
        assert len(inner) <= len(outer)


def _gaussian(sigma=30e3, half=200e3, n=128):
    x = -half + (np.arange(n) + 0.5) * 2 * half / n
    X, Y = np.meshgrid(x, x)
    return np.exp(-(X**2 + Y**2) / (2 * sigma**2)) / (2 * np.pi * sigma**2), x, x.copy()


@pytest.mark.parametrize("max_points", [100, 150])
def test_plan_rings_routes_of_the_budget_fly_the_rings_as_planned(max_points):
    # every aircraft's rings have at most max_points corners, so the route cut to max_points waypoints sweeps
    # the mass the dense rings do; the contour rings, cut alike, sweep less
    p, x, y = _gaussian()
    flights = np.array([V * 7200, V * 7200, 0.8 * V * 7200, V * 5400]) * 0.995
    pieces, _ = pl.rings.plan_rings(p, x, y, flights, W, 500.0, max_points=max_points)
    assert max(len(_corners(np.asarray(q, float))) for q in pieces) <= max_points
    dense = pl.detection.band_mass(p, x, y, pieces, W)
    cut = pl.route_swept_mass(p, x, y, pieces, W, max_points)
    assert cut == pytest.approx(dense, rel=1e-9)
    pf, xf, yf = pl.rings.fine_density(p, x, y, pl.rings.FINE)
    contour = pl.rings._plan_rings_at(p, x, y, pf, xf, yf, flights, W, 500.0, 0.0)[0]
    assert cut > pl.route_swept_mass(p, x, y, contour, W, max_points)


@pytest.mark.parametrize("off", [0.9, 0.99, 1.0, 1.01, 1.1])
def test_fit_near_finds_the_whole_brackets_area_from_a_guess_off_either_side(off, monkeypatch):
    # the largest area whose rings fit, bracketed to 1 %: searched from a guess near it (below, at or above
    # it), the same area within the two brackets' 1 % each, and in no more trials where the guess is close
    p, x, y = _gaussian()
    pf, xf, yf = pl.rings.fine_density(p, x, y, pl.rings.FINE)
    flights = np.array([V * 7200, V * 5400]) * 0.995
    lo, hi = 0.7 * flights.sum() * W, 1.1 * flights.sum() * W
    trials = []
    trace = pl.rings.trace_rings
    monkeypatch.setattr(pl.rings, "trace_rings", lambda *a, **k: trials.append(a[3]) or trace(*a, **k))
    _, whole = pl.rings.fit_rings(pf, xf, yf, flights, W, 500.0, lo, hi, 0.5 * W)
    n_whole = len(trials)
    trials.clear()
    _, near = pl.rings.fit_near(pf, xf, yf, flights, W, 500.0, lo, hi, 0.5 * W, off * whole)
    assert near == pytest.approx(whole, rel=0.021)
    if abs(off - 1.0) < pl.rings.NEAR:
        assert len(trials) <= n_whole
