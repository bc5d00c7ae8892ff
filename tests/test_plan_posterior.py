"""What tracks flown leave on drifting water (`searched_survival` with a drifter): a few samples carried by the
currents, the rest moved by their drift interpolated, against every sample carried."""

from __future__ import annotations

import numpy as np
import pytest

from tisearch.search.planner import posterior as po

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_window(cpu_f64_module):
    """The demo's second window (its start state) and two tracks flown across the first day's density."""
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs import plan_state

    sc = load_scenario("demo")
    st = plan_state.build_state(sc, str(sc.search.days[1]))
    g, w = st.setup.grid, st.window
    cx, cy = g.x0 + 0.5 * g.nx * g.dx, g.y0 + 0.5 * g.ny * g.dx
    day1 = w.start_s - 86400.0
    tracks = [(np.array([[cx - 30e3, cy - 5e3], [cx + 30e3, cy - 5e3], [cx + 30e3, cy + 5e3], [cx - 30e3, cy + 5e3]]),
               day1 + np.array([0.0, 570.0, 665.0, 1235.0])),
              (np.array([[cx - 10e3, cy - 20e3], [cx + 10e3, cy + 20e3]]), day1 + np.array([2000.0, 2424.0]))]
    return st, tracks


def test_the_drifted_tracks_samples_are_the_interpolated_drift_of_the_carried_ones(demo_window):
    from scipy.spatial import cKDTree

    st, tracks = demo_window
    step, every = 0.5, int(po.CARRY_EVERY_S / 0.5)
    pts, ts = po._track_samples(tracks, step)
    carried = po._carry_tracks(tracks, pts, ts, step, st.window.start_s, st.drifter(), 300.0, every)
    moved, _ = po._track_samples(carried, step)
    assert moved.shape == pts.shape
    full = po._carry(pts, ts, st.window.start_s, st.drifter(), 300.0)
    # the carried samples (every few and each track's last among them) are where the currents took them
    n0 = len(np.arange(tracks[0][1][0], tracks[0][1][-1], step))
    anchors = np.r_[np.arange(0, n0, every), n0 - 1, n0 + np.arange(0, len(ts) - n0, every), len(ts) - 1]
    assert np.allclose(moved[anchors], full[anchors], atol=1e-6)
    assert np.hypot(*(full - pts).T).min() > 100.0  # the water moved in the day
    assert np.hypot(*(moved - full).T).max() < 30.0  # metres, 2 % of the 1.5 km radius
    # the drifted tracks are counted segment by segment: the count of their samples, one by one
    rng = np.random.default_rng(3)
    lo, hi = moved.min(axis=0) - 2e3, moved.max(axis=0) + 2e3
    q = rng.uniform(lo, hi, (20000, 2))
    ref = cKDTree(moved).query_ball_point(q, 1500.0, return_length=True)
    assert np.array_equal(po._track_counts(carried, q, 1500.0, step), ref) and ref.max() > 0


def test_the_posterior_from_a_few_carried_samples_is_that_of_all(demo_window):
    st, tracks = demo_window
    g, s = st.setup.grid, st.setup
    args = (g.x, g.y, tracks, st.window.start_s, s.radius_m, s.t_detect_s)
    every = po.searched_survival(*args, drifter=st.drifter(), carry_every_s=0.0)  # each sample carried
    few = po.searched_survival(*args, drifter=st.drifter())
    found_all, found_few = ((st.density * (1 - f)).sum() for f in (every, few))
    assert found_all > 0.01 * st.density.sum()  # the tracks crossed the density
    assert found_few == pytest.approx(found_all, rel=2e-3)
    assert np.abs(few - every).mean() < 1e-3


def test_tracks_carried_to_a_time_and_on_are_those_carried_at_once(demo_window):
    """The run's planner carries what it flew to each window's start and on from there (`carry_on`): the
    posterior is the one of carrying every track from its flight to the window at once (`searched_survival`)."""
    st, tracks = demo_window
    g, s, t0 = st.setup.grid, st.setup, st.window.start_s
    once = po.searched_survival(g.x, g.y, tracks, t0, s.radius_m, s.t_detect_s, drifter=st.drifter())
    mid = max(t[-1] for _, t in tracks) + 6 * 3600.0
    lines = po.carry_on(po.carry_tracks(tracks, mid, st.drifter()), mid, t0, st.drifter())
    on = po.carried_survival(g.x, g.y, lines, s.radius_m, s.t_detect_s)
    found_once, found_on = ((st.density * (1 - f)).sum() for f in (once, on))
    assert found_once > 0.01 * st.density.sum()
    assert found_on == pytest.approx(found_once, rel=2e-3)
    assert np.abs(on - once).mean() < 1e-3
    # not carried on at all, the tracks would lie where they were flown: a different posterior
    still = po.carried_survival(g.x, g.y, po.carry_tracks(tracks, mid, st.drifter()), s.radius_m, s.t_detect_s)
    assert np.abs(still - once).mean() > 10 * np.abs(on - once).mean()


def test_samples_flown_days_apart_drift_from_the_end_of_their_own_chunk(cpu_f64_module):
    """In a steady uniform current each sample moves by u (t0 - the end of the chunk it was flown in), however
    many empty chunks (the hours between windows) lie between its flight and t0."""
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import Drifter

    u = (0.3, -0.1)
    flow = FlowField.from_function(Grid(-500e3, -500e3, 10e3, 100, 100), [0.0],
                                   lambda x, y, t: (0 * x + u[0], 0 * y + u[1]), dtype=np.float64)
    ts = np.array([100.0, 250.0, 310.0, 86400.0 + 40.0, 86400.0 + 700.0])
    pts = np.stack([np.linspace(-20e3, 20e3, ts.size), np.zeros(ts.size)], axis=1)
    t0 = 2 * 86400.0 + 3600.0
    chunk = 300.0
    ends = po._chunk_ends(ts, t0, chunk)
    start = ends[np.searchsorted(ends, ts, side="left")]  # each sample starts to drift at its chunk's end
    got = po._carry(pts, ts, t0, Drifter(flow, "rk4", 600.0), chunk)
    assert np.allclose(got - pts, np.outer(t0 - start, u), atol=1e-6)
