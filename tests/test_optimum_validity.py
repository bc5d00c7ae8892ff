"""The optimum's relaxation is valid: no flown strategy beats its upper estimate beyond its Monte-Carlo error.

The paths' programme takes cells of one sweep width and one step a window (jobs.run.optimal_pos); a flown
search is not held to either, so whether the relaxation bounds it is checked end to end: demo with one
aircraft a day (its optimum well below certainty), the strategies' success by each day's end against the
bracket of 2 sets of 20,000 tracers. The bracket's upper estimate falls toward the optimum as the sets grow.
"""

import math

import numpy as np
import pytest

from tisearch import backend


@pytest.fixture(scope="module")
def demo_one_aircraft(tmp_path_factory):
    backend.init("cpu", "f32")
    from tisearch.config.scenario import load_scenario, with_overrides
    from tisearch.jobs.run import run_one

    sc = with_overrides(load_scenario("demo"), **{"ensemble.realizations": 4, "search.aircraft": [1, 1]})
    ds, _ = run_one(sc, tmp_path_factory.mktemp("run"), 0, ("planner", "lawnmower-matched"), log=lambda *a: None,
                    show_progress=False)
    return sc, ds.load()


def _bracket(sc, ds, tracers):
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import with_overrides
    from tisearch.jobs.run import optimal_pos

    setup, _ = build_setup(with_overrides(sc, **{"drift.tracers": tracers}), strategies=("planner",))
    return optimal_pos(setup, np.asarray(ds["relative_effort"].values, np.float64), float(ds.attrs["sweep_width_m"]),
                       sets=2)


def test_no_strategy_beats_the_upper_estimate_on_demo(demo_one_aircraft):
    from tisearch.outputs.report import window_success

    sc, ds = demo_one_aircraft
    b = _bracket(sc, ds, 40000)
    assert b.tracers_per_set == 20000
    assert np.all(b.upper < 0.9)  # one aircraft a day leaves much unfound: the check has teeth
    assert np.all(b.lower <= b.upper)
    for name in ds["strategy"].values:
        w = window_success(ds, str(name))  # (realization, day) success by each day's end
        se = w.std(axis=0, ddof=1) / math.sqrt(w.shape[0])
        assert np.all(w.mean(axis=0) <= b.upper + 2 * np.hypot(se, b.upper_se)), str(name)


def test_the_upper_estimate_falls_as_the_sets_grow(demo_one_aircraft):
    sc, ds = demo_one_aircraft
    small, large = _bracket(sc, ds, 5000), _bracket(sc, ds, 40000)
    assert np.all(large.upper < small.upper)  # the smaller sample fits its tracers better
    assert np.all(large.upper - large.lower < small.upper - small.lower)
