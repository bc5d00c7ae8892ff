"""A diffusivity that depends on a particle's age: the variance a schedule's walk adds, and the scalar K's bits.

The oracle: in a uniform flow every particle is carried alike, so its offset from the carried start is its
random walk alone, whose variance per axis after an age t is 2 * integral_0^t K(a) da. For a piecewise-linear
K that integral is a sum of trapezoids, written out by hand below. Sample variances of N draws are judged
within 4 standard deviations, sigma^2 * sqrt(2 / N).
"""

from __future__ import annotations

import numpy as np
import pytest

DAY = 86400.0
N = 20000
# K rising from 200 to 1000 m2/s over the first day, then to 1600 at day 3, constant after
POINTS = ((0.0, 200.0), (DAY, 1000.0), (3 * DAY, 1600.0))


def _integral(t):
    """integral_0^t K(a) da (m^2) of POINTS, by hand: the trapezoids of the segments up to t."""
    if t <= DAY:
        return t * (200.0 + (200.0 + 800.0 * t / DAY)) / 2
    first = DAY * (200.0 + 1000.0) / 2
    if t <= 3 * DAY:
        return first + (t - DAY) * (1000.0 + (1000.0 + 600.0 * (t - DAY) / (2 * DAY))) / 2
    return first + 2 * DAY * (1000.0 + 1600.0) / 2 + (t - 3 * DAY) * 1600.0


def _uniform_flow(u=0.3, v=-0.1):
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid

    g = Grid(-3e6, -3e6, 50e3, 120, 120)
    return FlowField.from_arrays(g, [0.0, 8 * DAY], np.full((2, 120, 120), u), np.full((2, 120, 120), v)), (u, v)


def _walk_variance(p, t0, t1, uv):
    """Per-axis variance (m^2) of the particles' offsets from where the flow alone carries them from t0 to t1."""
    dx = p.x.astype(np.float64) - uv[0] * (t1 - t0)
    dy = p.y.astype(np.float64) - uv[1] * (t1 - t0)
    return np.var(dx), np.var(dy)


def test_schedule_variance_is_its_integral_by_hand():
    """variance_m2 is 2 * the hand integral at ages inside, on and beyond the points."""
    from tisearch.search.drift import DiffusivitySchedule

    s = DiffusivitySchedule.from_points(POINTS)
    for t in (0.0, 0.3 * DAY, DAY, 1.7 * DAY, 3 * DAY, 5.5 * DAY):
        assert s.variance_m2(t) == pytest.approx(2 * _integral(t), rel=1e-12)


@pytest.mark.parametrize("dt", [3600.0, 5000.0])  # 5000 s: steps cross the schedule's points
def test_walk_adds_twice_the_integral_of_k_over_the_age(cpu_f64, dt):
    """From a common release, the walk's variance after 1, 2, 4 and 6 days is 2 * integral_0^t K(a) da, on
    each axis."""
    from tisearch.search.drift import Drifter, Particles

    flow, uv = _uniform_flow()
    p = Particles(np.zeros(N), np.zeros(N), key=np.arange(N, dtype=np.uint32) * 3 + 1)
    dr = Drifter(flow, "rk4", dt, diffusivity_m2s=POINTS)
    t = 0.0
    for days in (1, 2, 4, 6):
        dr.advance(p, t, days * DAY)
        t = days * DAY
        want = 2 * _integral(t)
        for got in _walk_variance(p, 0.0, t, uv):
            assert abs(got / want - 1) < 4 * np.sqrt(2 / N), (days, got, want)
    assert np.all(p.release_s == 0.0)  # released at the start of their first advance


def test_each_particle_counts_its_own_age(cpu_f64):
    """Particles released at 0 and at 1.5 days, drifted together to day 4: each group's variance is that of
    its own age (4 and 2.5 days), with the younger group placed at its release and drifted from there."""
    from tisearch.search.drift import Drifter, Particles

    flow, uv = _uniform_flow()
    dr = Drifter(flow, "euler", 3600.0, diffusivity_m2s=POINTS)
    old = Particles(np.zeros(N), np.zeros(N), key=np.arange(N, dtype=np.uint32), release_s=0.0)
    dr.advance(old, 0.0, 1.5 * DAY)
    # the young are released at 1.5 d where the flow has carried the old cloud's centre
    x0, y0 = uv[0] * 1.5 * DAY, uv[1] * 1.5 * DAY
    both = Particles(np.concatenate([old.x, np.full(N, x0)]), np.concatenate([old.y, np.full(N, y0)]),
                     key=np.arange(2 * N, dtype=np.uint32) + 7 * N,
                     release_s=np.concatenate([np.zeros(N), np.full(N, 1.5 * DAY)]))
    dr.advance(both, 1.5 * DAY, 4 * DAY)
    for sl, age in ((slice(0, N), 4 * DAY), (slice(N, 2 * N), 2.5 * DAY)):
        sub = Particles(both.x[sl], both.y[sl])
        want = 2 * _integral(age)
        for got in _walk_variance(sub, 4 * DAY - age, 4 * DAY, uv):
            assert abs(got / want - 1) < 4 * np.sqrt(2 / N), (age, got, want)
    # the old group's last 2.5 days used the older ages' larger K
    assert 2 * _integral(4 * DAY) - 2 * _integral(1.5 * DAY) > 1.2 * 2 * _integral(2.5 * DAY)


def test_backward_drift_ages_count_back_from_the_start(cpu_f64):
    """Backward from day 5 to day 2 the walk adds 2 * integral_0^(3 d) K, as a forward one would."""
    from tisearch.search.drift import Drifter, Particles

    flow, uv = _uniform_flow()
    p = Particles(np.zeros(N), np.zeros(N), key=np.arange(N, dtype=np.uint32) + 11)
    Drifter(flow, "rk4", 3600.0, diffusivity_m2s=POINTS).advance(p, 5 * DAY, 2 * DAY)
    want = 2 * _integral(3 * DAY)
    for got in _walk_variance(p, 5 * DAY, 2 * DAY, uv):
        assert abs(got / want - 1) < 4 * np.sqrt(2 / N), (got, want)


def _sheared_flow():
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid

    g = Grid(-1e6, -1e6, 10e3, 200, 200)
    return FlowField.from_function(g, [0.0, DAY, 2 * DAY],
                                   lambda x, y, t: (0.2 + 2e-7 * y + 1e-7 * t / DAY * x, -0.1 + 1e-7 * x))


@pytest.mark.parametrize("precision", ["f64", "f32"])
@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_constant_schedule_is_the_scalar_k_bit_for_bit(precision, method):
    """A schedule of one K (one point, or several points of the same K) walks the scalar K's walk bit for bit,
    in a sheared, time-varying flow, through several advances and snapshot intervals."""
    from tisearch import backend
    from tisearch.search.drift import DiffusivitySchedule, Drifter, Particles

    backend.init("cpu", precision)
    flow = _sheared_flow()
    rng = np.random.default_rng(4)
    xy = rng.uniform(-2e5, 2e5, (501, 2))
    runs = []
    for k in (650.0, [[0.0, 650.0]], DiffusivitySchedule((0.0, 3600.0, 9 * 3600.0), (650.0, 650.0, 650.0))):
        p = Particles(xy[:, 0], xy[:, 1], key=np.arange(501, dtype=np.uint32) * 5)
        dr = Drifter(flow, method, 1800.0, diffusivity_m2s=k)
        for t0, t1 in ((0.0, 7000.0), (7000.0, 0.9 * DAY), (0.9 * DAY, 1.6 * DAY)):
            dr.advance(p, t0, t1)
        runs.append(p)
    assert runs[0].x.std() > 1e4  # the flow and the walk did move them
    for p in runs[1:]:
        np.testing.assert_array_equal(p.x, runs[0].x)
        np.testing.assert_array_equal(p.y, runs[0].y)
    assert Drifter(flow, "rk4", 1800.0, diffusivity_m2s=[[0.0, 650.0], [DAY, 650.0]]).schedule is not None


def test_schedule_rows_leave_out_points_that_change_nothing():
    """Rows: the integral of K from age 0 at each kept point; a point inside a constant run is left out."""
    from tisearch.search.drift import DiffusivitySchedule

    rows = DiffusivitySchedule((0.0, 100.0, 200.0, 300.0), (5.0, 5.0, 5.0, 9.0)).rows()
    np.testing.assert_array_equal(rows[:, 0], [200.0, 300.0])
    np.testing.assert_allclose(rows[:, 2], [1000.0, 1000.0 + 100.0 * 7.0])


@pytest.mark.parametrize("points,match", [
    (((0.0, 10.0), (0.0, 20.0)), "strictly increasing"),
    (((DAY, 10.0), (0.0, 20.0)), "strictly increasing"),
    (((-1.0, 10.0),), ">= 0 s"),
    (((0.0, -5.0), (DAY, 20.0)), "K must be >= 0"),
    ((), "at least one point"),
])
def test_bad_schedules_are_refused(points, match):
    """Ages not strictly increasing, a negative age or K, no point: ValueError naming the rule."""
    from tisearch.search.drift import DiffusivitySchedule

    with pytest.raises(ValueError, match=match):
        DiffusivitySchedule(tuple(a for a, _ in points), tuple(k for _, k in points))
