"""Sightings over a forcing ensemble: the origins are weighed through every member, w_i proportional to
sum_k W_k prod_j L_ijk (one object in one ocean, the members standing for that ocean with their weights).

Oracle: two uniform currents in opposite directions, no leeway or random walk, so each member moves every
candidate exactly by u t; the weights are then the two Gaussian kernels' weighted sum computed by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid
from tisearch.search.drift import Drifter
from tisearch.search.sightings import origin_pool

DAY = 86400.0
SIGMA = 5e3


def _drifter(u):
    g = Grid(-800e3, -800e3, 1600e3 / 64, 64, 64)
    shape = (2, g.ny, g.nx)
    flow = FlowField.from_arrays(g, (-DAY, 3 * DAY), np.full(shape, float(u)), np.zeros(shape))
    return Drifter(flow, "rk4", 3600.0)


@pytest.mark.usefixtures("cpu_f64")
@pytest.mark.parametrize("weights", [(1.0, 1.0), (3.0, 1.0)])
def test_origins_weighed_through_every_member(weights):
    x0 = np.linspace(-60e3, 60e3, 121)
    xy = np.stack([x0, np.zeros_like(x0)], axis=1)
    t = np.zeros(x0.size)
    east, west = _drifter(0.2), _drifter(-0.2)
    finds = [(10e3, 0.0, DAY, SIGMA, None)]
    rng = np.random.default_rng(3)
    pool = origin_pool(xy, t, finds, east, 3600.0, rng, members=[(east, weights[0]), (west, weights[1])])
    d = 0.2 * DAY
    w = np.asarray(weights) / sum(weights)
    expect = (w[0] * np.exp(-0.5 * ((x0 + d - 10e3) / SIGMA) ** 2)
              + w[1] * np.exp(-0.5 * ((x0 - d - 10e3) / SIGMA) ** 2))
    expect /= expect.sum()
    assert np.allclose(pool.weights, expect, rtol=1e-9, atol=1e-15)
    # two modes, 17.28 km west (the eastward member's) and east of the find, in the members' proportion
    # (each holds all but its 3.5-sigma tail)
    assert pool.weights[x0 < 10e3].sum() == pytest.approx(w[0], abs=1e-3)


@pytest.mark.usefixtures("cpu_f64")
def test_one_member_is_the_plain_weighing():
    x0 = np.linspace(-60e3, 60e3, 41)
    xy = np.stack([x0, np.zeros_like(x0)], axis=1)
    east = _drifter(0.2)
    finds = [(10e3, 0.0, DAY, SIGMA, None), (12e3, 0.0, 1.5 * DAY, SIGMA, None)]
    a = origin_pool(xy, np.zeros(41), finds, east, 3600.0, np.random.default_rng(1))
    b = origin_pool(xy, np.zeros(41), finds, east, 3600.0, np.random.default_rng(1), members=[(east, 2.0)])
    assert np.array_equal(a.weights, b.weights)
