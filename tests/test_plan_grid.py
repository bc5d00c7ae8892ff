"""The plan's search grid, sized from the tracers it drifts (`tisearch.jobs.plan._tracers_grid`)."""

from __future__ import annotations

import numpy as np
import pytest

from tisearch.search.drift import OUTSIDE

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_both(cpu_f32_module):
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs import plan as job

    sc = load_scenario("demo")
    out = {}
    for flag in (False, True):
        job.TRACERS_GRID = flag
        try:
            out[flag] = job.plan_window(sc, log=lambda *a: None)
        finally:
            job.TRACERS_GRID = True
    return out


def test_where_the_probe_is_the_tracers_the_grid_and_plan_are_build_setups(demo_both):
    """The demo's probe drift is its tracers themselves (fewer than the probe's size, no leeway): the grid from
    the plan's own tracers is the probe's, and the plan the same bit for bit."""
    probe, own = demo_both[False], demo_both[True]
    assert own.setup.grid == probe.setup.grid
    assert own.plan.expected_pos == probe.plan.expected_pos and own.route_pos == probe.route_pos
    assert np.array_equal(own.prior, probe.prior)


def test_the_grid_holds_every_tracer_at_the_window_start(demo_both):
    res = demo_both[True]
    g, margin = res.setup.grid, res.scenario.search.domain_margin_km * 1e3
    x0, y0, x1, y1 = g.bounds()
    from tisearch.search.engine import Simulation

    sim = Simulation(res.setup)
    tr = sim.drift_tracers(sim.initial_tracers(), 0.0, res.window.start_s)
    keep = tr.state != OUTSIDE
    assert keep.any()
    assert x0 <= tr.x[keep].min() - 0.99 * margin and tr.x[keep].max() + 0.99 * margin <= x1
    assert y0 <= tr.y[keep].min() - 0.99 * margin and tr.y[keep].max() + 0.99 * margin <= y1


def test_with_leeway_and_diffusion_the_grid_is_build_setups_probe(cpu_f32_module):
    """yacht-perth's raft drifts with leeway and diffusion, whose random numbers are each particle's own: the
    plan's grid is then build_setup's own probe drift's, found from the provisional setup."""
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs import plan as job

    sc1, _ = job._window_scenario(load_scenario("yacht-perth"), None)
    want, _ = build_setup(sc1, strategies=("planner",))
    res = job.plan_window(sc1, log=lambda *a: None)
    assert res.setup.grid == want.grid
