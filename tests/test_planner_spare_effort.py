"""The planner when the effort far exceeds what a compact density needs: the spare flight goes on the tails.

One round Gaussian blob known only through 5000 tracers (a density that is zero past the outermost
ones, as a drifted tracer density is), two aircraft whose flight sweeps five times the blob's 99 %
area. The plans are judged on fresh draws of the blob itself, tails included, by the detection
model (`expected_pos`), against the matched lawnmower (`plan_matched`) of the same density.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tisearch.search import lawnmower as lm
from tisearch.search import planner as pl
from tisearch.search.planner.window import with_tails
from tisearch.search.sensor import sweep_width_detection

V = 380 / 3.6
R, T = 1500.0, 2.0
W = sweep_width_detection(R, V, T)
SIGMA = 10e3
N, HALF = 128, 80e3
AREA_99 = math.pi * SIGMA**2 * 2.0 * math.log(100.0)  # the disc holding 99 % of a round normal (m2)


def _blob(factor: float, tracers: int = 5000):
    """The tracer density of the blob on the grid, its cell centres, each aircraft's time on station (s) for
    an effort of ``factor`` times the 99 % area, and fresh draws of the blob as judged targets."""
    dx = 2 * HALF / N
    x = -HALF + (np.arange(N) + 0.5) * dx
    edges = np.append(x - dx / 2, x[-1] + dx / 2)
    s = np.random.default_rng(1).normal(0.0, SIGMA, (tracers, 2))
    h, _, _ = np.histogram2d(s[:, 1], s[:, 0], bins=[edges, edges])
    p = h / (tracers * dx * dx)
    dur = factor * AREA_99 / W / 2 / V
    targets = np.random.default_rng(2).normal(0.0, SIGMA, (40000, 2))
    return p, x, dur, (targets, np.full(len(targets), 1.0 / len(targets)))


def _still(paths):
    """Paths flown on a still ocean as plans (label and ground alike), timed at the search speed."""
    out = []
    for xy in paths:
        xy = np.asarray(xy, float).reshape(-1, 2)
        t = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]) / V if len(xy) else np.empty(0)
        out.append(pl.AircraftPlan(label_xy=xy, xy=xy, t_s=t, speed_ms=V, duration_s=float(t[-1]) if len(t) else 0))
    return out


def _pos(p, x, planes, targets):
    return pl.expected_pos(p, x, x, planes, R, T, targets)


def test_the_tails_rank_only_the_cells_outside_the_support():
    p, x, dur, _ = _blob(5.0)
    area = 2 * V * dur * W
    tailed = with_tails(p, x, x, area, W)
    inside = p > 0
    assert np.all(tailed[inside] >= p[inside])
    # the tails reach at least the effort's area and stay under a thousandth of the least positive p
    assert (tailed > 0).sum() * (x[1] - x[0]) ** 2 >= area
    assert tailed[~inside].max() <= 1e-3 * p[inside].min() * (1 + 1e-12)
    # an effort within the support: the density itself
    assert with_tails(p, x, x, 0.2 * AREA_99, W) is p


@pytest.mark.parametrize("factor", [5.0, 1.0])
def test_spare_flight_is_flown_and_beats_the_matched_lawnmower(factor):
    p, x, dur, targets = _blob(factor)
    plan = pl.plan_search(p, x, x, [V, V], [dur, dur], W)
    planner_pos, per = _pos(p, x, plan.aircraft, targets)
    mower, _ = lm.plan_matched(p, x, x, 2, V, dur, W)
    mower_pos, _ = _pos(p, x, _still(mower), targets)
    assert planner_pos >= mower_pos
    flight = 2 * V * dur
    assert sum(a.length_m for a in plan.aircraft) >= 0.9 * flight
    # each aircraft flies, or leaving it on the ground costs under 0.1 point
    for i, a in enumerate(plan.aircraft):
        if a.length_m < 0.5 * V * dur:
            rest = [b for k, b in enumerate(plan.aircraft) if k != i]
            assert planner_pos - _pos(p, x, rest, targets)[0] < 1e-3


def test_the_tails_find_what_stopping_at_the_support_leaves(monkeypatch):
    # the same fleet planned on the tracers' support alone (no tails) stops near its edge (straight-sided rings
    # round its outline out a little) and expects less
    from tisearch.search.planner import window

    p, x, dur, targets = _blob(5.0)
    tailed = pl.plan_search(p, x, x, [V, V], [dur, dur], W)
    monkeypatch.setattr(window, "TAIL_ROOM", 0.0)
    bare = pl.plan_search(p, x, x, [V, V], [dur, dur], W)
    assert sum(a.length_m for a in bare.aircraft) < 0.7 * sum(a.length_m for a in tailed.aircraft)
    assert _pos(p, x, tailed.aircraft, targets)[0] > _pos(p, x, bare.aircraft, targets)[0] + 0.005
