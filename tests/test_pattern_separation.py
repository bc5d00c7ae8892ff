"""Through the engine, on shipped scenarios' currents: no two aircraft of a pattern strategy fly within one track
spacing of each other at the same time (each has its own sub-area of the density)."""

import numpy as np
import pytest

from tisearch.config.assemble import build_setup
from tisearch.config.scenario import load_scenario, with_overrides
from tisearch.search import recorder
from tisearch.search.engine import Simulation
from tisearch.search.strategies import registry

S_M = 3000.0
NAMES = [f"{k}:spacing_m={S_M:g}" for k in ("patterns-mixed", "pattern-ps", "pattern-cs", "pattern-ts", "pattern-ss")]


@pytest.mark.parametrize("scenario", ["demo", "yacht-perth"])
def test_no_two_aircraft_within_one_track_spacing_at_the_same_time(cpu_f64, scenario, monkeypatch):
    sc = load_scenario(scenario)
    d0 = sc.search.days[-1]  # the day with the most aircraft of both
    reported = [r for r in sc.reported_areas if r.day == d0]
    sc = with_overrides(sc, **{"search.days": [d0], "search.aircraft": [max(sc.search.aircraft)],
                               "search.delays_days": [0], "reported_areas": reported, "drift.tracers": 5000,
                               "targets.count": 20, "ensemble.realizations": 1})
    for name in NAMES:
        registry.resolve(name)
    try:
        setup, _ = build_setup(sc, strategies=tuple(NAMES))
        monkeypatch.setattr(recorder, "TRACK_EVERY_S", setup.step_s)  # every step's end
        out = Simulation(setup).run()
    finally:
        for name in NAMES:
            registry.unregister(name)
    for name in NAMES:
        tr = np.asarray(out["tracks"][name][0], float)  # (K, A, 2), NaN where not flying
        n = tr.shape[1]
        assert n >= 3 and np.isfinite(tr[..., 0]).any(axis=0).sum() >= 3, name  # at least three aircraft flew
        for i in range(n):
            for j in range(i + 1, n):
                d = np.hypot(*(tr[:, i] - tr[:, j]).T)
                if np.isfinite(d).any():
                    assert np.nanmin(d) >= S_M, (name, i, j, np.nanmin(d))
