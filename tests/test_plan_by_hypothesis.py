"""A plan's expected POS by hypothesis (tisearch.search.prior.plan_pos_by_hypothesis): the analytic exposure of a
straight pass, and the parts adding up to the plan's expected POS (Eq. 6 on all the tracers at once)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tisearch.search import planner as pl
from tisearch.search.planner.plan import AircraftPlan
from tisearch.search.prior import hypothesis_lines, plan_pos_by_hypothesis, tracer_hypothesis


def _hyp(label, weight):
    return SimpleNamespace(label=label, kind="datum", weight=weight)


def _pass(y=0.0, speed=60.0):
    xy = np.array([[-50e3, y], [50e3, y]])
    return AircraftPlan(label_xy=xy, xy=xy, t_s=np.array([0.0, 100e3 / speed]), speed_ms=speed,
                        duration_s=100e3 / speed)


def test_a_straight_pass_finds_one_minus_exp_of_chord_over_v_t_of_the_near_hypothesis():
    n, r, T, v, d = 1000, 5e3, 100.0, 60.0, 3e3
    hyps = [_hyp("near", 0.6), _hyp("far", 0.4)]
    h_of = tracer_hypothesis([0.6, 0.4], n)
    x = np.zeros(n)
    y = np.where(h_of == 0, d, 1e6)
    state = np.zeros(n, np.int8)
    state[-1] = 1  # a beached tracer of the far hypothesis: no share
    tracers = SimpleNamespace(x=x, y=y, state=state, n=n)
    rows = plan_pos_by_hypothesis(hyps, tracers, None, None, (None, None, None), [_pass(speed=v)], r, T)
    want = -np.expm1(-2 * np.sqrt(r**2 - d**2) / (v * T))  # the chord inside the sensor's radius, flown at v
    assert rows[0]["share"] == pytest.approx(0.6) and rows[1]["share"] == pytest.approx(399 / n)
    assert rows[0]["pos"] == pytest.approx(want, abs=2 * pl.detection.PATH_STEP_M / (v * T))
    assert rows[1]["pos"] == 0.0 and rows[1]["contribution"] == 0.0
    assert rows[0]["contribution"] == pytest.approx(rows[0]["share"] * rows[0]["pos"])


def test_the_parts_add_up_to_the_plans_expected_pos():
    rng = np.random.default_rng(2)
    n = 3000
    hyps = [_hyp("a", 0.5), _hyp("b", 0.3), _hyp("c", 0.2)]
    h_of = tracer_hypothesis([0.5, 0.3, 0.2], n)
    x = rng.normal(0.0, 20e3, n) + 10e3 * h_of
    y = rng.normal(0.0, 8e3, n) - 5e3 * h_of
    tracers = SimpleNamespace(x=x, y=y, state=(rng.random(n) < 0.05).astype(np.int8), n=n)
    from tisearch.ocean.plane import Grid

    grid = Grid(-100e3, -100e3, 2e3, 100, 100)
    surv = np.where(np.arange(100)[None, :] < 50, 0.5, 1.0) * np.ones((100, 1))  # half the grid searched before
    routes = [_pass(0.0), _pass(6e3, 70.0)]
    rows = plan_pos_by_hypothesis(hyps, tracers, surv, grid, (None, None, None), routes, 4e3, 150.0)
    total = pl.expected_pos(None, None, None, routes, 4e3, 150.0, pl.tracer_samples(tracers, surv, grid))[0]
    assert 0.05 < total < 0.9
    assert sum(r["contribution"] for r in rows) == pytest.approx(total, rel=1e-12)
    assert sum(r["share"] for r in rows) == pytest.approx(pl.tracer_samples(tracers, surv, grid)[1].sum())
    lines = hypothesis_lines(rows)
    assert lines[0] == "## Expected success by hypothesis" and f"**{total:.4f}**" in lines[-2]


@pytest.mark.usefixtures("cpu_f64")
def test_plan_md_reports_success_by_hypothesis_adding_up_to_the_routes_pos():
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import _aircraft_dicts, _summary, plan_window

    res = plan_window(load_scenario("yacht-perth"), log=lambda m: None)
    rows = res.by_hypothesis
    assert [r["label"] for r in rows] == ["last reported position", "planned route, sailed on"]
    assert sum(r["contribution"] for r in rows) == pytest.approx(res.route_pos, rel=1e-9)
    assert sum(r["share"] for r in rows) <= 1.0 + 1e-12
    text = _summary(res, _aircraft_dicts(res), "plan yacht-perth")
    assert "## Expected success by hypothesis" in text and f"**{res.route_pos:.4f}** |" in text
