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


DEMO_SIGHTINGS_FORCING = """
[[forcing]]
source = "synthetic"
weight = 2

[[forcing]]
source = "synthetic"
weight = 1
scale = 1.2
offset_ms = [0.05, 0.0]
"""


def test_run_weighs_the_origins_as_show_does(tmp_path, monkeypatch):
    """The pools run and plan seed from (mixture_seeding) are those show reports: through both members, so
    unlike the heaviest member's alone."""
    from conftest import demo_sightings

    from tisearch.config import hypotheses
    from tisearch.config.assemble import drift_forcing, first_release, mixture_seeding, prepare_drift
    from tisearch.config.scenario import load_scenario
    from tisearch.search import sightings

    path = tmp_path / "case.toml"
    path.write_text(demo_sightings(candidates=400) + DEMO_SIGHTINGS_FORCING)
    sc = load_scenario(str(path))
    pools = []
    plain = sightings.with_pools

    def kept(*a, **k):
        out = plain(*a, **k)
        pools.append(([c.pool.weights for c in out if c.kind == "sightings"], len(k.get("members", ()))))
        return out

    monkeypatch.setattr(sightings, "with_pools", kept)
    shown = hypotheses._sightings_weights(sc)
    t_end = sc.windows(0)[-1][1]
    plane, flow, _, currents, t_splash = prepare_drift(sc, t_end, ensemble=True)
    flow, wind, draw, jibe, members = drift_forcing(sc, plane, flow, currents, t_splash, t_end,
                                                    t_open=first_release(sc))
    mixture_seeding(sc, plane, flow, wind, draw, jibe, members)
    (show_w, show_m), (run_w, run_m) = pools
    assert show_m == run_m == 2 and len(show_w) == len(run_w) == 1
    assert np.allclose(show_w[0], run_w[0], rtol=1e-9, atol=1e-15)
    assert shown[next(iter(shown))]["ess"] == pytest.approx(1.0 / np.sum(run_w[0] ** 2), rel=1e-9)
