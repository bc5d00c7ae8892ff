"""A commence search point given in a strategy's name: every aircraft has its own CSP (SS and VS side by side about
it, PS, CS and TS in blocks side by side), a group's own CSP is its aircraft's, and no two aircraft start at one
point or fly within one track spacing of each other."""

import numpy as np
import pytest

from tisearch.search import patterns as pt
from tisearch.search.strategies import patterns as sp

S = 2500.0


def _shape():
    return pt.DensityShape((1000.0, -2000.0), 30.0, 20e3, 5e3, 8e3)


def _dense(path, step=100.0):
    """Points every ``step`` metres along a polyline."""
    path = np.asarray(path, float)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
        out.append(a + np.outer(np.arange(1, k + 1) / k, b - a))
    return np.vstack(out)


def _min_gap(p, q):
    a, b = _dense(p), _dense(q)
    return min(float(np.hypot(*(a - v).T).min()) for v in b)


@pytest.mark.parametrize("kind", ["ss", "vs", "ps", "cs", "ts"])
def test_no_two_aircraft_start_at_one_point_or_fly_within_one_spacing(kind):
    csp = np.array([4000.0, 3000.0])
    flights = [120e3, 90e3, 60e3]
    paths = sp.layout(sp.Options(kind), flights, _shape(), S, csp=csp)
    starts = np.array([p[0] for p in paths])
    # the first aircraft starts at the CSP (SS, VS) or at the first leg S/2 inside its block (PS, CS, TS)
    assert np.hypot(*(starts[0] - csp)) <= 0.5 * S + 1e-6
    for i in range(len(paths)):
        for j in range(i + 1, len(paths)):
            assert np.hypot(*(starts[i] - starts[j])) >= S, (kind, i, j)
            assert _min_gap(paths[i], paths[j]) >= S * (1 - 1e-9), (kind, i, j)
    np.testing.assert_allclose([pt.polyline_length(p) for p in paths], flights, rtol=1e-9)


@pytest.mark.parametrize("kind", ["ss", "vs"])
def test_squares_and_sectors_lie_side_by_side_along_the_orientation(kind):
    csp = np.array([0.0, 0.0])
    paths = sp.layout(sp.Options(kind, orientation_deg=90.0), [80e3] * 3, _shape(), S, csp=csp)
    centres = np.array([p[0] for p in paths])  # an expanding square and a sector start at their datum
    np.testing.assert_allclose(centres[:, 1], 0.0, atol=1e-6)  # along the bearing 90: east
    assert centres[1, 0] > 0 > centres[2, 0]  # one ahead, one behind the CSP


def test_a_groups_own_csp_is_its_aircraft_start_and_the_others_share_the_fleet_csp():
    own = [None, np.array([50e3, 40e3]), None]
    for kind in ("ss", "ps"):
        paths = sp.layout(sp.Options(kind), [60e3] * 3, _shape(), S, csp=np.array([0.0, 0.0]), own_csps=own)
        np.testing.assert_allclose(paths[1][0], own[1], atol=1e-9)
        assert np.hypot(*(paths[0][0] - paths[2][0])) >= S


def test_given_legs_are_laid_side_by_side_too():
    paths = sp.layout(sp.Options("ss", legs=8), [1e9, 1e9], _shape(), S, csp=np.array([0.0, 0.0]))
    assert all(len(p) == 9 for p in paths)  # exactly the legs given
    assert _min_gap(paths[0], paths[1]) >= S * (1 - 1e-9)


def test_through_the_engine_a_named_csp_gives_each_aircraft_its_own_start(cpu_f64, monkeypatch):
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario, with_overrides
    from tisearch.search import recorder
    from tisearch.search.engine import Simulation
    from tisearch.search.strategies import registry

    sc = load_scenario("yacht-perth")
    d0 = sc.search.days[-1]
    sc = with_overrides(sc, **{"search.days": [d0], "search.aircraft": [max(sc.search.aircraft)],
                               "search.delays_days": [0], "drift.tracers": 5000, "targets.count": 20,
                               "ensemble.realizations": 1})
    names = [f"pattern-{k}:csp_lon=106.45:csp_lat=-31.05:spacing_m={S:g}" for k in ("ss", "ps", "ts")]
    names.append("pattern-vs:csp_lon=106.45:csp_lat=-31.05:radius_m=6000")
    for name in names:
        registry.resolve(name)
    try:
        setup, _ = build_setup(sc, strategies=tuple(names))
        monkeypatch.setattr(recorder, "TRACK_EVERY_S", setup.step_s)
        out = Simulation(setup).run()
    finally:
        for name in names:
            registry.unregister(name)
    for name in names:
        tr = np.asarray(out["tracks"][name][0], float)  # (K, A, 2), NaN where not flying
        flew = np.isfinite(tr[..., 0])
        assert flew.any(axis=0).sum() >= 3, name
        first = np.array([tr[np.flatnonzero(flew[:, a])[0], a] for a in range(tr.shape[1]) if flew[:, a].any()])
        for i in range(len(first)):
            for j in range(i + 1, len(first)):
                assert np.hypot(*(first[i] - first[j])) >= S, (name, i, j)
