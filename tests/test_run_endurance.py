"""Every strategy of ``run`` flies sorties a crew can fly: checked on the flown tracks of a short run.

For each shipped scenario and every registered strategy, the aircraft's recorded track (every search
step) is judged independently of the planner's arithmetic: with bases, the transit out from the base to
the first position and back from the last one (pyproj.Geod, the group's cruise speed), the time between
them and the reserve stay within the endurance, and the time on station within its window; without
bases the window is the limit. The track is sampled at the steps' ends, so its ends are known to one
step: the tolerance is one step at each end (an aircraft flies ``v dt`` in it, and its transit from
there differs by at most ``v dt / cruise``).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from pyproj import Geod

from tisearch.config.assemble import build_setup
from tisearch.config.scenario import list_scenarios, load_scenario, with_overrides
from tisearch.errors import InputError
from tisearch.search import recorder
from tisearch.search.engine import Simulation
from tisearch.search.strategies import registry

GEOD = Geod(ellps="WGS84")
STEP_S = 600.0


def _short(sc):
    """The scenario's first day, small: few tracers, targets and cells, one realization."""
    d0 = sc.search.days[0]
    return with_overrides(sc, **{
        "search.days": [d0], "search.aircraft": [sc.search.aircraft[0]], "search.delays_days": [0],
        "reported_areas": [r for r in sc.reported_areas if r.day == d0], "drift.tracers": 3000,
        "targets.count": 20, "ensemble.realizations": 1, "search.grid_cells": 64, "search.step_s": STEP_S})


@functools.lru_cache(maxsize=None)
def _flown(name):
    sc = _short(load_scenario(name))
    try:
        # the table's strategies (an option set another test resolved, ``pattern-ts:leg_m=...``, is registered too)
        setup, _ = build_setup(sc, strategies=tuple(n for n in registry.names() if ":" not in n))
    except InputError as e:  # currents that are not shipped (files to fetch first)
        pytest.skip(f"{name}: {e}")
    old = recorder.TRACK_EVERY_S
    recorder.TRACK_EVERY_S = STEP_S / 2  # every step's end
    try:
        out = Simulation(setup).run()
    finally:
        recorder.TRACK_EVERY_S = old
    return sc, setup, out


def _ends(setup, out, strategy):
    """Per aircraft: (t_first, xy_first, t_last, xy_last) of its active samples (s from the window start), or None."""
    t = np.asarray(out["track_t"], float) - setup.windows[0].start_s
    tr = np.asarray(out["tracks"][strategy][0], float)  # (K, A, 2)
    res = []
    for a in range(setup.windows[0].aircraft):
        on = np.flatnonzero(np.isfinite(tr[:, a, 0]))
        res.append(None if on.size == 0 else (t[on[0]], tr[on[0], a], t[on[-1]], tr[on[-1], a]))
    return res


def _overruns(name, family):
    """The aircraft of ``family``'s strategies beyond their sortie: {strategy: [(aircraft, hours over)]}."""
    sc, setup, out = _flown(name)
    w, dt = setup.windows[0], setup.windows[0].duration_s / setup.windows[0].steps(setup.step_s)
    assert set(out["tracks"]) == set(setup.strategies) and len(setup.strategies) >= 10
    ons = setup.aircraft_on_station_s or [(0.0, w.duration_s)] * w.aircraft
    over = {}
    for strategy in (s for s in setup.strategies if registry.info(s).family == family):
        for a, ends in enumerate(_ends(setup, out, strategy)):
            if ends is None:
                continue
            t0, p0, t1, p1 = ends
            # on station within its window (the first sample ends the first step flown)
            assert t0 >= ons[a][0] - 1e-6 and t1 <= ons[a][1] + dt + 1e-6, (strategy, a, t0, t1, ons[a])
            if not setup.sorties:
                continue
            so = setup.sorties[a]
            lon, lat = setup.plane.inverse(np.array([p0[0], p1[0]]), np.array([p0[1], p1[1]]))
            _, _, d = GEOD.inv([so.base[0]] * 2, [so.base[1]] * 2, np.asarray(lon), np.asarray(lat))
            airborne = d[0] / so.cruise_ms + (t1 - t0) + d[1] / so.cruise_ms
            slack = 2 * dt * (1.0 + so.search_ms / so.cruise_ms)
            if airborne + so.reserve_s > so.endurance_s + slack:
                over.setdefault(strategy, []).append((a, round((airborne + so.reserve_s - so.endurance_s) / 3600, 2)))
    return over


SCENARIOS = [n for n, _ in list_scenarios()]
WITH_BASES = [n for n in SCENARIOS if load_scenario(n).aircraft]


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_planned_strategy_flies_within_its_sortie(name):
    assert not _overruns(name, "planned"), f"{name}: aircraft beyond their endurance (h over)"


@pytest.mark.slow
@pytest.mark.parametrize("name", WITH_BASES)
def test_every_steered_strategy_flies_within_its_sortie(name):
    assert not _overruns(name, "steered"), f"{name}: aircraft beyond their endurance (h over)"


def test_the_shipped_scenarios_include_one_with_bases():
    assert WITH_BASES and len(WITH_BASES) < len(SCENARIOS)
