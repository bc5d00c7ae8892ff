"""The planner (tisearch/search/planner/) and its strategy: geometry, the bound, the drifting frame.

Analytic checks first (the bound on a uniform patch, Dubins lengths, rings of a disk, a uniform
current), then the planner in the engine on still and drifting idealised oceans.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tisearch.search import planner as pl
from tisearch.search.sensor import sweep_width_detection

V = 380 / 3.6
W = sweep_width_detection(1500.0, V, 2.0)


def _grid(half=100e3, n=200):
    x = -half + (np.arange(n) + 0.5) * 2 * half / n
    return x, x.copy()


# --------------------------------------------------------------------------- the bound


def test_effort_bound_on_a_uniform_patch_is_area_over_patch_area():
    # 100 cells of 1 km2 holding mass 1 uniformly: any area a <= 100 km2 holds a / 100 (a partial cell counts in part)
    p = np.zeros((20, 20))
    p[5:15, 5:15] = 1.0 / (100 * 1e6)
    assert pl.effort_bound(p, 1e6, 25.5e6) == pytest.approx(0.255, rel=1e-12)
    assert pl.effort_bound(p, 1e6, 500e6) == pytest.approx(1.0, rel=1e-12)
    assert pl.effort_bound(p, 1e6, 0.0) == 0.0


def test_effort_bound_of_a_gaussian_is_the_disk_mass():
    # the densest area Z of a round normal is a disk: mass 1 - exp(-Z / (2 pi sigma^2))
    x, y = _grid(200e3, 400)
    s = 30e3
    X, Y = np.meshgrid(x, y)
    p = np.exp(-(X**2 + Y**2) / (2 * s * s)) / (2 * np.pi * s * s)
    Z = 9e9
    assert pl.effort_bound(p, 1e6, Z) == pytest.approx(1 - math.exp(-Z / (2 * math.pi * s * s)), abs=2e-3)


# --------------------------------------------------------------------------- Dubins turns


@pytest.mark.parametrize("offset_r", [2.0, 3.0, 5.0])
def test_dubins_reversal_wide_enough_is_a_half_circle_plus_the_gap(offset_r):
    # from heading +x to heading -x, offset d >= 2R to the left: half a circle and a straight d - 2R
    R = 1000.0
    d = offset_r * R
    L = pl.dubins_length((0, 0, 0), (0, d, math.pi), R)
    assert L == pytest.approx(math.pi * R + d - 2 * R, rel=1e-9)


def test_dubins_path_lands_on_the_pose_and_has_the_closed_form_length():
    R = 1968.0
    q0, q1 = (0.0, 0.0, 0.3), (5000.0, 2985.0, math.pi)
    pts = pl.dubins_path(q0, q1, R, step_rad=math.radians(1.0))
    assert np.allclose(pts[0], q0[:2]) and np.allclose(pts[-1], q1[:2], atol=1e-6)
    chord = float(np.hypot(*np.diff(pts, axis=0).T).sum())
    L = pl.dubins_length(q0, q1, R)
    # sampled arcs are chords: shorter than the arc by at most 1 - sinc(step/2) ~ 1.3e-5
    assert L * (1 - 2e-5) <= chord <= L * (1 + 1e-9)
    # a reversal onto the next track (offset W < 2R) costs more than the corner a turnless model flies
    assert pl.dubins_length((0, 0, 0), (0, W, math.pi), R) > math.pi * R > W


def test_dubins_straight_ahead_is_the_distance():
    assert pl.dubins_length((0, 0, 0.7), (1e4 * math.cos(0.7), 1e4 * math.sin(0.7), 0.7), 2000.0) == pytest.approx(1e4)


# --------------------------------------------------------------------------- rings and plans


def test_rings_of_a_disk_are_circles_a_sweep_width_apart():
    # uniform density on a disk of radius 30 km: ring k is the circle of radius 30 km - (k + 1/2) W
    x, y = _grid(60e3, 240)
    X, Y = np.meshgrid(x, y)
    a = 30e3
    p = np.where(X**2 + Y**2 <= a * a, 1.0, 0.0) * (1 + 1e-9 * np.hypot(X, Y))  # ties broken outward
    pf, xf, yf = pl.rings.fine_density(p, x, y, 2)
    rings = pl.rings.trace_rings(pf, xf, yf, math.pi * a * a, W, 0.0)
    radii = sorted((float(np.mean(np.hypot(r[:, 0], r[:, 1]))) for r in rings), reverse=True)
    want = [a - (k + 0.5) * W for k in range(len(radii))]
    assert len(radii) == int(a / W + 0.5)
    assert np.allclose(radii, want, atol=600.0)  # the disk's edge on a 500 m grid
    assert np.all(-np.diff(radii) == pytest.approx(W, abs=150.0))


def _circle(cx, cy, r, n=400):
    t = np.linspace(0.0, 2 * np.pi, n)
    t[-1] = 0.0  # closed: last vertex on the first
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1)


def _transit(items):
    return sum(pl.paths.length(q) for kind, q in items if kind == "jump")


def test_next_area_aims_just_past_where_a_straight_length_meets_the_flight():
    """On a route length that is a straight line in the area (rings W apart), one trial gives the proportional
    estimate and two give the line's root, aimed 0.4 % past it on the side the bracket lacks; no estimate
    (no trial, a falling length, or one outside the bracket) gives the bracket's middle."""
    flight, W, transit = 1.0e6, 3.0e3, 5.0e4  # m; length(a) = a / W + transit

    def need(a):
        return a / W + transit - flight

    lo, hi = 0.5 * flight * W, 1.5 * flight * W
    assert pl.rings.next_area([], flight, lo, hi) == 0.5 * (lo + hi)
    root = (flight - transit) * W
    a1 = 1.2 * flight * W  # infeasible: the bracket lacks its upper side near the root
    one = pl.rings.next_area([(a1, need(a1))], flight, lo, a1)
    assert one == pytest.approx(a1 * flight / (a1 / W + transit) * 0.996)  # proportional, aimed below
    a2 = one  # the proportional estimate ignores the transit: a2 lies above the root, still too large
    assert need(a2) > 0
    two = pl.rings.next_area([(a1, need(a1)), (a2, need(a2))], flight, lo, a2)
    assert two == pytest.approx(root * 0.996, rel=1e-9)  # the line's root, aimed below the infeasible a2
    assert pl.rings.next_area([(a1, 1.0), (a2, 2.0)], flight, lo, hi) == 0.5 * (lo + hi)  # length falling: no line
    assert pl.rings.next_area([(a1, need(a1))], flight, 0.99 * root, 1.001 * root) == 0.5 * (0.99 + 1.001) * root


def test_fit_rings_brackets_the_largest_area_that_fits_in_fewer_trials_than_bisection(monkeypatch):
    """The aimed search ends, as the bisection did, with an area that fits within 1 % of one that does not, on a
    disk's rings; it traces the rings fewer times than halving the same bracket to 1 % would."""
    x = (np.arange(200) + 0.5) * 1000.0
    X, Y = np.meshgrid(x, x)
    p = np.exp(-((X - 1e5) ** 2 + (Y - 1e5) ** 2) / (2 * 30e3**2))
    W, flights = 3000.0, np.array([400e3, 400e3])
    traced = []
    rings = pl.rings.trace_rings

    def counted(*a, **k):
        traced.append(a[3])
        return rings(*a, **k)

    monkeypatch.setattr(pl.rings, "trace_rings", counted)
    lo, hi = 0.3 * flights.sum() * W, 1.5 * flights.sum() * W
    pieces, area = pl.rings.fit_rings(p, x, x, flights, W, 1000.0, lo, hi)
    assert sum(pl.paths.length(q) for q in pieces) <= flights.sum() * (1 + 1e-9)
    bigger = [a for a in traced if a > area]
    assert bigger and min(bigger) / area < 1.01  # a traced area just above did not fit
    assert pl.ring_route.pack(pl.ring_route.ring_route(rings(p, x, x, min(bigger), W, 1000.0),
                                   pl.rings.ring_values(rings(p, x, x, min(bigger), W, 1000.0), p, x, x),
                                   pl.rings.edge_density(p, x, x, min(bigger)), W), flights) is None
    assert len(traced) < math.ceil(math.log2(math.log(hi / lo) / math.log(1.01)))  # 4 here, bisection 8


def test_ring_route_of_two_nested_disks_in_any_order_transits_one_sweep_width_per_ring_and_the_gap():
    # two disks 100 km apart (centres), 5 concentric rings W apart each, given in a shuffled order: the
    # route can step inward W per ring and cross once, so its transit is at most 2 x 4 W plus the
    # centre distance (less: it leaves one disk from a ring's edge); a route going back and forth
    # between the disks would pay 100 km a crossing
    rings = [_circle(cx, 0.0, 20e3 - k * W) for cx in (0.0, 100e3) for k in range(5)]
    order = np.random.default_rng(3).permutation(len(rings))
    items = pl.ring_route.ring_route([rings[i] for i in order])
    loops = [q for kind, q in items if kind == "loop"]
    assert len(loops) == len(rings)
    assert sum(pl.paths.length(q) for q in loops) == pytest.approx(sum(pl.paths.length(r) for r in rings))
    assert _transit(items) <= 2 * 4 * W * 1.02 + 100e3


def test_ring_route_flies_a_ring_beside_another_as_a_detour_from_it():
    # a 50 km ring, a small ring 3 km outside it and a far ring 100 km away: a closed ring is left where
    # it is entered, so in the insertion order one ring's place costs a long transit; flown out and back
    # from the nearest vertex of another ring instead (`_splice`), it costs twice the gap. Every ring is
    # still flown whole, the route is unbroken and its transit is shorter than the order's own
    from scipy.spatial import cKDTree

    rr = pl.ring_route
    rings = [_circle(0.0, 0.0, 50e3), _circle(100e3, 0.0, 5e3), _circle(0.0, 55e3, 2e3)]
    items = rr.ring_route(rings)
    loops = [q for kind, q in items if kind == "loop"]
    assert sum(pl.paths.length(q) for q in loops) == pytest.approx(sum(pl.paths.length(r) for r in rings),
                                                                    rel=1e-9)
    for (_, a), (_, b) in zip(items[:-1], items[1:], strict=True):
        assert np.allclose(a[-1], b[0])
    closed, trees = [True] * 3, [cKDTree(r) for r in rings]
    seq = rr._insertion_order(rings, closed, trees, np.array([pl.paths.length(r) for r in rings]))
    plain = _transit(rr._ring_walk(rings, closed, trees, seq)[0])
    assert _transit(items) < 0.9 * plain


@pytest.mark.parametrize("dense", [False, True])
def test_ring_route_drops_a_far_ring_that_does_not_pay_for_its_transit(dense):
    # a disk's 5 rings above the region's edge density lam, and a small ring 60 km away (length 2 pi 3 km,
    # about 19 km; reaching it from the disk's edge costs about 37 km): at density lam it sweeps less
    # than its length plus transit would at the edge (dropped); at 10 lam it pays (kept)
    lam = 1e-9
    rings = [_circle(0.0, 0.0, 20e3 - k * W) for k in range(5)] + [_circle(60e3, 0.0, 3e3)]
    values = [lam * 1.2] * 5 + [lam * (10.0 if dense else 1.0)]
    items = pl.ring_route.ring_route(rings, values, lam, W)
    far = [q for kind, q in items if kind == "loop" and np.hypot(*q.mean(axis=0) - (60e3, 0.0)) < 5e3]
    assert len(far) == (1 if dense else 0)
    # the disk's rings, which cost one sweep width each to reach, are all kept
    assert sum(1 for kind, _ in items if kind == "loop") == (6 if dense else 5)


def _gaussian(sigma=30e3):
    x, y = _grid(200e3, 128)
    X, Y = np.meshgrid(x, y)
    return np.exp(-(X**2 + Y**2) / (2 * sigma**2)) / (2 * np.pi * sigma**2), x, y


def test_plan_on_a_gaussian_sweeps_nearly_the_bound_with_balanced_flights():
    p, x, y = _gaussian()
    speeds = [V, V, 0.8 * V, V]
    durs = [7200.0, 7200.0, 7200.0, 5400.0]
    plan = pl.plan_search(p, x, y, speeds, durs, W)
    assert plan.effort_area_m2 == pytest.approx(sum(v * d for v, d in zip(speeds, durs, strict=True)) * W)
    assert plan.expected_pos >= 0.96 * plan.bound
    for a, v, d in zip(plan.aircraft, speeds, durs, strict=True):
        # each aircraft flies within its flight, and uses at least 90 % of it
        assert 0.9 * v * d <= a.length_m <= v * d * (1 + 1e-9)
        assert a.t_s[-1] == pytest.approx(a.length_m / v)


def test_plan_on_the_posterior_moves_away_from_what_was_searched():
    p, x, y = _gaussian()
    first = pl.plan_search(p, x, y, [V] * 2, [3600.0] * 2, W)
    # the posterior after a perfect search of the first plan's band: exp(-c) with c large there
    px, py = np.meshgrid(x, y)
    pts = np.concatenate([pl.paths.densify(a.label_xy, 200.0)[0] for a in first.aircraft])
    from scipy.spatial import cKDTree

    d, _ = cKDTree(pts).query(np.stack([px.ravel(), py.ravel()], axis=1))
    post = p * np.exp(-np.where(d.reshape(p.shape) < W / 2, 20.0, 0.0))
    second = pl.plan_search(post, x, y, [V] * 2, [3600.0] * 2, W)
    searched = p * (d.reshape(p.shape) < W / 2)
    swept_again = pl.band_mass(searched, x, y, [a.label_xy for a in second.aircraft], W)
    # (the band's edge cells, 3 km on this grid, are half in and half out: a little overlap remains)
    assert swept_again < 0.2 * pl.band_mass(searched, x, y, [a.label_xy for a in first.aircraft], W)
    # and it sweeps fresh ground: a good part of what the posterior's densest area holds (the annulus
    # around the searched disk, whose inner edge the 3 km cells blur)
    assert second.expected_pos > 0.6 * second.bound


def test_drift_path_in_a_uniform_current_flies_each_vertex_where_its_water_is():
    U = np.array([0.4, -0.3])  # m/s
    label = np.array([[0.0, 0.0], [30e3, 0.0], [30e3, 3e3], [0.0, 3e3]])

    def fmap(xy, t):
        return xy + np.asarray(t)[:, None] * U

    xy, t = pl.drift_path(label, V, fmap)
    sg = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    # times are ground arc length over the speed, and each vertex is its label moved U t
    assert np.allclose(t * V, sg, atol=0.5)
    lab_dense, _ = pl.paths.densify(label, pl.flowmap.DENSIFY_M)
    assert np.allclose(xy, lab_dense + t[:, None] * U, atol=1e-6)


def test_bad_fleet_is_an_input_error():
    p, x, y = _gaussian()
    with pytest.raises(pl.PlannerInputError, match="durations_s"):
        pl.plan_search(p, x, y, [V], [-1.0], W)
    with pytest.raises(pl.PlannerInputError, match="speeds_ms"):
        pl.plan_search(p, x, y, [V, V], [3600.0], W)


# --------------------------------------------------------------------------- in the engine


def _run(setup):
    from tisearch.search.engine import Simulation

    out = Simulation(setup).run()
    return {k: np.mean(~np.isnan(v), axis=1) for k, v in out["det_abs"].items()}, out


def _judged_plans(setup):
    """`_run` of ``setup`` with the planner judging each plan by the detection model on the tracers (as the
    ``plan`` command does): (its result, every plan made, in window order)."""
    from tisearch.search.strategies import planner as sp

    made = []
    orig = sp.Planner.plan

    def spy(self, window, view):
        r = orig(self, window, view)
        made.append(self.last_plan)
        return r

    sp.Planner.plan = spy
    sp.Planner.judged = True
    try:
        return _run(setup), made
    finally:
        sp.Planner.plan = orig
        sp.Planner.judged = False


def _bound(setup, out):
    w = setup.windows[0]
    Z = w.aircraft * setup.speed_ms * w.duration_s * W
    return pl.effort_bound(out["day_density"][0].astype(float), setup.grid.cell_area, Z)


def test_planner_in_the_engine_reaches_the_bound_and_its_expected_pos_on_a_still_gaussian():
    from tisearch.config.idealized import static_setup

    setup = static_setup("gaussian", strategies=("planner",), realizations=8)
    (succ, out), made = _judged_plans(setup)
    s = succ["planner"]
    se = s.std(ddof=1) / math.sqrt(s.size)
    assert s.mean() >= 0.95 * _bound(setup, out)
    # the plan's own expectation agrees with the simulated detections of drifting targets
    assert abs(s.mean() - made[0].expected_pos) <= 2 * se + 0.005


def test_the_second_days_plan_expects_what_the_engine_then_finds():
    """The planner's posterior after a day flown is what its tracks left by the detection model: its second
    plan's expected POS (the mass it expects to find on that posterior) is the success the engine's targets
    gain on the second day. A smoothed coverage's exp(-c) keeps 1/e of the mass inside a lane swept whole,
    which the second plan would then expect to find there."""
    from tisearch.config.idealized import static_setup

    setup = static_setup("gaussian", strategies=("planner",), realizations=8, days=2, aircraft=2)
    (_, out), made = _judged_plans(setup)
    det = out["det_abs"]["planner"]
    first = np.mean(det <= setup.windows[0].end_s, axis=1)
    gain = np.mean(~np.isnan(det), axis=1) - first
    se = gain.std(ddof=1) / math.sqrt(gain.size)
    assert len(made) == 2 and gain.mean() > 0.05
    assert abs(gain.mean() - made[1].expected_pos) <= 2 * se + 0.01, (gain.mean(), made[1].expected_pos, se)


def test_planning_in_the_drifting_frame_keeps_the_bound_in_a_current():
    """In a uniform 0.5 m/s current the targets move 3.6 km (more than a sweep width) over the
    2 h window: tracks laid where the density was at the window's start miss, tracks flown in the
    drifting frame do not."""
    from tisearch.config.idealized import static_setup
    from tisearch.ocean.flow import FlowField
    from tisearch.search.strategies import planner as sp
    from tisearch.search.strategies import registry

    class Fixed(sp.Planner):
        drifting_frame = False

    sp.FixedForTest = Fixed
    entry = registry.StrategyInfo("planner-fixed", "planner, fixed on the ground", "#777777",
                                  "tisearch.search.strategies.planner:FixedForTest", "planned")
    setup = static_setup("gaussian", strategies=("planner", "planner-fixed"), realizations=4)
    fg = setup.flow.grid
    flow = FlowField.from_function(fg, [0.0], lambda x, y, t: (0 * x + 0.5, 0 * y), dtype=setup.flow.dtype)
    setup = dataclasses.replace(setup, flow=flow)
    try:
        with registry.registered(entry):
            succ, out = _run(setup)
    finally:
        del sp.FixedForTest
    b = _bound(setup, out)
    assert succ["planner"].mean() >= 0.95 * b
    assert succ["planner"].mean() - succ["planner-fixed"].mean() >= 0.05


# --------------------------------------------------------------------------- the fleet's flow map


def _plain_flow_map(drifter, t0_s, horizon_s, xy, t, chunk_s=600.0):
    """The flow map the planner had: every point drifted to the last time asked, in chunks, interpolated."""
    from tisearch.search.drift import Particles

    t = np.clip(np.asarray(t, float), 0.0, horizon_s)
    p, out, prev = Particles(xy[:, 0], xy[:, 1]), xy.copy(), xy.copy()
    for i in range(max(1, math.ceil(t.max() / chunk_s))):
        a, b = i * chunk_s, min((i + 1) * chunk_s, horizon_s)
        drifter.advance(p, t0_s + a, t0_s + b)
        cur = np.stack([p.x, p.y], axis=1).astype(float)
        m = (t >= a) & (t <= b)
        out[m] = prev[m] + ((t[m] - a) / (b - a))[:, None] * (cur[m] - prev[m])
        prev = cur
    return out


def test_fleet_flow_map_matches_each_aircraft_drifted_alone_bit_for_bit():
    # drift_paths drifts every aircraft's vertices in one call and stops each point at its own
    # time; a point's drift does not depend on the others, so each path must equal the plain
    # algorithm's for that aircraft alone (the per-aircraft drift_path with the old flow map)
    from tisearch import backend
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.search.drift import Drifter

    backend.init("cpu", "f32")
    setup, _ = build_setup(load_scenario("demo"))
    w = setup.windows[0]
    g = setup.grid
    cx, cy = g.x[g.nx // 2], g.y[g.ny // 2]
    rng = np.random.default_rng(3)
    paths = [np.array([[cx, cy], [cx + 40e3, cy + 5e3 * k], [cx + 40e3, cy + 20e3], [cx - 10e3 * k, cy]])
             + rng.normal(0, 2e3, 2) for k in range(3)]
    speeds, starts = np.array([V, 0.8 * V, 1.1 * V]), np.array([0.0, 600.0, 1750.0])
    fmap = pl.flow_map_from_drifter(Drifter(setup.flow, "rk4", 600.0), w.start_s, w.duration_s)
    fleet = pl.drift_paths(paths, speeds, fmap, starts)
    for path, v, t0, (xy, t) in zip(paths, speeds, starts, fleet, strict=True):
        def plain(pts, tt, t0=t0):
            return _plain_flow_map(Drifter(setup.flow, "rk4", 600.0), w.start_s, w.duration_s, pts, tt + t0)

        ref_xy, ref_t = pl.drift_path(path, v, plain)
        assert np.array_equal(xy, ref_xy) and np.array_equal(t, ref_t)
    # and the drift is real: the ground path left the label path by the current's displacement
    lab = pl.paths.densify(paths[0], pl.flowmap.DENSIFY_M)[0]
    assert np.abs(fleet[0][0] - lab).max() > 50.0


def test_flow_map_asked_again_at_other_times_matches_a_fresh_one_bit_for_bit():
    # the flow map keeps the chunk ends of the points last asked about: asked again about them at
    # later (and earlier) times it must give what a fresh flow map gives, and a new set of points
    # must not reuse the old one's drift
    from tisearch import backend
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.search.drift import Drifter

    backend.init("cpu", "f32")
    setup, _ = build_setup(load_scenario("demo"))
    w = setup.windows[0]
    g = setup.grid
    rng = np.random.default_rng(4)
    xy = np.stack([rng.uniform(g.x[g.nx // 4], g.x[3 * g.nx // 4], 300),
                   rng.uniform(g.y[g.ny // 4], g.y[3 * g.ny // 4], 300)], axis=1)
    t = rng.uniform(0.0, 0.6 * w.duration_s, 300)

    def fresh():
        return pl.flow_map_from_drifter(Drifter(setup.flow, "rk4", 600.0), w.start_s, w.duration_s)

    kept = fresh()
    first = kept(xy, t)
    for tt in (1.5 * t, 0.5 * t, np.full_like(t, w.duration_s)):
        assert np.array_equal(kept(xy, tt), fresh()(xy, tt))
    other = xy + 3e3
    assert np.array_equal(kept(other, t), fresh()(other, t))
    assert np.array_equal(kept(xy, t), first)
    assert np.abs(first - xy).max() > 10.0  # the points did drift


def test_sample_counts_match_the_samples_counted_one_by_one():
    # segment by segment (chunks, roots of the distance) against every sample of densify counted:
    # a long straight, a repeated vertex (a segment of no length), short turns and a path leaving the targets
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(8)
    xy = rng.uniform(-30e3, 30e3, (5000, 2))
    poly = np.array([[-28e3, -25e3], [25e3, -20e3], [25e3, -20e3], [25.3e3, -19.7e3], [25.4e3, -19.2e3],
                     [-10e3, 12e3], [-40e3, 40e3]])
    for step, radius in ((50.0, 1500.0), (300.0, 800.0)):
        pts, _ = pl.paths.densify(poly, step)
        brute = (np.hypot(xy[:, None, 0] - pts[None, :, 0], xy[:, None, 1] - pts[None, :, 1]) <= radius).sum(axis=1)
        got = pl.detection.sample_counts(cKDTree(xy), xy, poly, step, radius)
        assert np.array_equal(got, brute)
        assert got.max() > 0


def test_searched_survival_counts_match_the_samples_counted_one_by_one():
    # a still track's samples (every step_s seconds) within r of each grid point: counted per segment
    # (`_track_counts`) and by the tree of the samples themselves must agree, holds and uneven legs included
    from scipy.spatial import cKDTree

    from tisearch.search.planner import posterior as po

    rng = np.random.default_rng(9)
    xy = np.array([[-20e3, -18e3], [15e3, -16e3], [15e3, -16e3], [16e3, -14e3], [-5e3, 10e3], [-25e3, 22e3]])
    t = np.array([0.0, 331.7, 400.0, 421.3, 700.9, 905.5])
    q = rng.uniform(-30e3, 30e3, (20000, 2))
    for step in (0.5, 7.3):
        pts, _ = po._track_samples([(xy, t)], step)
        ref = cKDTree(pts).query_ball_point(q, 1500.0, return_length=True)
        got = po._track_counts([(xy, t)], q, 1500.0, step)
        assert np.array_equal(got, ref)
        assert got.max() > 0


def test_expected_pos_and_band_mass_match_a_brute_force_count():
    # the tree is asked only about points in each path's box; the counts must be every point's
    rng = np.random.default_rng(5)
    x, y = _grid(half=30e3, n=60)
    p = rng.random((60, 60)) / (60e3 * 60e3)
    paths = [np.array([[-20e3, -20e3], [20e3, -15e3], [10e3, 10e3]]), np.array([[-25e3, 20e3], [-5e3, 25e3]])]
    planes = [pl.AircraftPlan(label_xy=q, xy=q, t_s=np.zeros(len(q)), speed_ms=V, duration_s=3600.0)
              for q in paths]
    xy = rng.uniform(-30e3, 30e3, (4000, 2))
    wt = rng.random(4000) / 4000
    total, per = pl.expected_pos(p, x, y, planes, 1500.0, 2.0, samples=(xy, wt))
    expo = []
    for q in paths:
        pts, _ = pl.paths.densify(q, 50.0)
        d = np.hypot(xy[:, None, 0] - pts[None, :, 0], xy[:, None, 1] - pts[None, :, 1])
        expo.append((d <= 1500.0).sum(axis=1) * 50.0 / (V * 2.0))
    assert per == pytest.approx([float(np.sum(wt * (1 - np.exp(-e)))) for e in expo], rel=1e-12)
    assert total == pytest.approx(float(np.sum(wt * (1 - np.exp(-sum(expo))))), rel=1e-12)
    px, py, pm, _, _ = pl.density.cell_points(p, x, y, pl.density.SUPERSAMPLE)
    pts = np.concatenate([pl.paths.densify(q, W / 8)[0] for q in paths])
    near = np.zeros(px.size, bool)
    for k in range(0, px.size, 5000):
        d = np.hypot(px[k:k + 5000, None] - pts[None, :, 0], py[k:k + 5000, None] - pts[None, :, 1])
        near[k:k + 5000] = d.min(axis=1) <= 0.5 * W
    assert pl.band_mass(p, x, y, paths, W) == pytest.approx(float(pm[near].sum()), rel=1e-12)
