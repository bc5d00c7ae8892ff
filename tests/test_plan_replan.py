"""When ``plan`` plans a window again for the aircraft's endurance (`tisearch.jobs.plan._plan_within_endurance`)."""

from types import SimpleNamespace

import numpy as np
import pytest

from tisearch.jobs import plan as job
from tisearch.search import planner as pl


@pytest.fixture
def fleet(monkeypatch):
    """Two sorties whose plans overrun by ``over`` (s, set by the test); the estimate is ``expect`` (s)."""
    state = SimpleNamespace(over=np.zeros(2), expect=0.0, asked=[])
    monkeypatch.setattr(pl, "transit_fn", lambda plane, so: so)
    monkeypatch.setattr(pl, "airborne_s", lambda a, f: 0.0)
    monkeypatch.setattr(pl, "overrun_s", lambda planes, transits, limits: state.over)
    monkeypatch.setattr(pl, "fit_endurance", lambda a, f, lim, end: a)
    monkeypatch.setattr(pl, "overrun_estimate_s", lambda p, x, y, f, entry: state.expect)

    def plan_for(durations):
        state.asked.append(np.array(durations, float))
        return SimpleNamespace(aircraft=[object(), object()])

    sorties = [SimpleNamespace(airborne_max_s=1e5, transit_s=0.0)] * 2
    return state, plan_for, sorties


def _plan(fleet, density=None):
    state, plan_for, sorties = fleet
    return job._plan_within_endurance(plan_for, np.array([10000.0, 20000.0]), np.array([1e4, 2e4]), sorties,
                                      None, density)


def test_an_overrun_within_the_tolerance_is_not_planned_again(fleet):
    state = fleet[0]
    state.over = np.array([0.5 * job.REPLAN_TOLERANCE * 10000.0, 0.0])
    _plan(fleet)
    assert len(state.asked) == 1


def test_an_overrun_beyond_it_is_planned_again_shorter_by_the_margin(fleet):
    state = fleet[0]
    state.over = np.array([0.0, 2.0 * job.REPLAN_TOLERANCE * 20000.0])
    _plan(fleet)
    assert len(state.asked) == 2
    assert np.allclose(state.asked[1], [10000.0, 20000.0 - job.REPLAN_MARGIN * state.over[1]])


def test_the_first_plan_allows_for_the_estimated_overrun(fleet):
    state = fleet[0]
    state.expect = 1500.0
    _plan(fleet, density=(None, None, None))
    assert np.allclose(state.asked[0], [8500.0, 18500.0])
    state.expect = 1e6  # never below the shortest time on station
    _plan(fleet, density=(None, None, None))
    assert np.allclose(state.asked[-1], job.MIN_ON_STATION_S)
