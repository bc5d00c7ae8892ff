"""Patterns laid from the density: sub-areas sized to each aircraft's effort, one aircraft per sub-area (no two
within one track spacing at the same time), PS coverage over a rectangle, SS legs about the mode, and the
suited pattern of patterns-mixed."""

import math

import numpy as np
import pytest

from tisearch.search import patterns as pt
from tisearch.search.strategies import patterns as sp

W = 3000.0  # sweep width (m)
V = 105.0  # search speed (m/s)


def _grid(half=150e3, n=151):
    x = np.linspace(-half, half, n)
    return x, x.copy()


def _gaussian(x, y, sx=40e3, sy=8e3, bearing=30.0, centre=(5e3, -3e3)):
    X, Y = np.meshgrid(x, y)
    b = math.radians(bearing)
    dx, dy = X - centre[0], Y - centre[1]
    ua, ub = dx * math.sin(b) + dy * math.cos(b), dx * math.cos(b) - dy * math.sin(b)
    return np.exp(-0.5 * ((ua / sx) ** 2 + (ub / sy) ** 2))


def _arc(x, y, radius=90e3, width=5e3):
    """A thin half ring: a long curved density, like a drifted arc."""
    X, Y = np.meshgrid(x, y)
    r = np.hypot(X, Y)
    return np.exp(-0.5 * ((r - radius) / width) ** 2) * (Y > 0)


def _positions(path, t, speed=V):
    """Where an aircraft flying ``path`` from its first vertex at ``speed`` is at times ``t`` (s); NaN once landed."""
    if len(path) < 2:
        return np.full((len(t), 2), np.nan)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    d = np.asarray(t) * speed
    out = np.column_stack([np.interp(d, s, path[:, 0]), np.interp(d, s, path[:, 1])])
    out[d > s[-1]] = np.nan
    return out


@pytest.mark.parametrize("efforts", [[1.0, 1.0, 1.0], [3.0, 2.0, 1.0, 1.0], [5.0]])
def test_sub_areas_hold_the_region_in_proportion_to_the_efforts(efforts):
    x, y = _grid()
    p = _gaussian(x, y)
    subs = pt.sub_areas(p, x, y, efforts, containment=0.9)
    cell = (x[1] - x[0]) ** 2
    mask = pt.region_mask(p, cell, containment=0.9)
    areas = np.array([s.area_m2 for s in subs])
    assert areas.sum() == pytest.approx(mask.sum() * cell)  # every cell of the region in one sub-area
    np.testing.assert_allclose(areas / areas.sum(), np.asarray(efforts) / sum(efforts), atol=1.0 / mask.sum() + 1e-12)
    assert sum(s.mass for s in subs) == pytest.approx(p[mask].sum() / p.sum())
    # each region cell lies in exactly one sub-area's cell of the plane
    X, Y = np.meshgrid(x, y)
    pts = np.column_stack([X[mask], Y[mask]])
    inside = np.array([s.inside(pts, 1e-3) | s.inside(pts, -1e-3) for s in subs])
    strict = np.array([s.inside(pts, 1e-3) for s in subs])
    assert np.all(inside.sum(axis=0) >= 1) and np.all(strict.sum(axis=0) <= 1)


def test_a_long_arc_becomes_a_chain_of_boxes_along_it():
    x, y = _grid()
    p = _arc(x, y)
    subs = pt.sub_areas(p, x, y, [1.0] * 6, containment=0.95)
    # each sub-area's box is a short piece of the arc: far smaller than the arc's own box (180 km x 90 km)
    assert all(s.box_m2 < 0.15 * 180e3 * 95e3 for s in subs)
    # and its long axis follows the arc: across the radius through its centroid
    for s in subs:
        radial = math.degrees(math.atan2(*s.centroid)) % 180.0
        assert abs(((s.axis_deg - radial) + 90.0) % 180.0 - 90.0) > 55.0


@pytest.mark.parametrize("kind", ["ps", "cs", "ts", "ss", "vs", "mixed"])
@pytest.mark.parametrize("density", ["gaussian", "arc"])
def test_no_two_aircraft_fly_within_one_spacing_at_the_same_time(kind, density):
    x, y = _grid()
    p = _gaussian(x, y) if density == "gaussian" else _arc(x, y)
    flights = np.array([2.0, 1.5, 1.5, 1.0]) * 3600.0 * V
    kinds = (lambda i, sub: pt.suited_pattern(sub, flights[i], W)) if kind == "mixed" else kind
    labels, subs = sp.sub_layout(kinds, p, x, y, flights, W, spacing_m=W)
    assert len(labels) == 4 and all(pt.polyline_length(q) <= L * (1 + 1e-9) for q, L in zip(labels, flights,
                                                                                               strict=True))
    assert all(pt.polyline_length(q) > 0.5 * L for q, L in zip(labels, flights, strict=True))

    u = np.array([0.3, -0.15])  # a uniform current: the patterns drift with the water

    def flow_map(xy, t):
        return np.asarray(xy, float) + np.outer(np.asarray(t, float), u)

    ground = sp.lay_in_flow(labels, [V] * 4, flights, flow_map)
    t = np.arange(0.0, flights.max() / V, 5.0)
    pos = [_positions(g, t) for g in ground]
    for i in range(4):
        for j in range(i + 1, 4):
            d = np.hypot(*(pos[i] - pos[j]).T)
            assert np.nanmin(d) >= W * (1 - 1e-6), (i, j, np.nanmin(d))


def test_parallel_track_over_a_uniform_rectangle_has_coverage_one():
    x = np.arange(-60e3, 60e3 + 1, 1000.0) + 500.0
    y = x.copy()
    X, Y = np.meshgrid(x, y)
    p = ((np.abs(X) < 20e3) & (np.abs(Y) < 7e3)).astype(float)  # 40 km x 14 km, cells whole
    flight = 400e3
    (path,), (sub,) = sp.sub_layout("ps", p, x, y, [flight], W, spacing_m=W)
    assert sub.box_m2 == pytest.approx(40e3 * 14e3, rel=1e-9)
    lengths = np.hypot(*np.diff(path, axis=0).T)
    legs = lengths > 2 * W
    assert legs.sum() == 5  # 14 km / S, whole legs
    np.testing.assert_allclose(lengths[legs], 40e3, rtol=1e-9)  # legs along the long side, the box's length
    # every point of the rectangle lies within W/2 of exactly one leg: coverage 1, no overlap
    rng = np.random.default_rng(3)
    q = rng.uniform([-20e3, -7e3], [20e3, 7e3], (4000, 2))
    a, b = path[:-1][legs], path[1:][legs]
    ab = b - a
    tt = np.clip(np.einsum("kij,ij->ki", q[:, None, :] - a[None], ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    dist = np.hypot(*(a[None] + tt[..., None] * ab[None] - q[:, None, :]).transpose(2, 0, 1))
    near = dist <= 0.5 * W + 1e-6
    assert np.all(near.sum(axis=1) >= 1) and np.mean(near.sum(axis=1) > 1) < 0.01


@pytest.mark.slow
def test_engine_finds_the_definite_range_answer_of_a_ps_over_a_uniform_rectangle(cpu_f64):
    """A still ocean, targets uniform in a 40 km x 14 km rectangle, one aircraft flying pattern-ps at S = W with
    a definite-range sensor: coverage 1 over the rectangle, so the engine finds POD min(C, 1) = 1 within 1 point."""
    import dataclasses

    from tisearch.config.idealized import static_setup, success
    from tisearch.search.engine import Simulation
    from tisearch.search.sensors import curves, fleet_detection, law_sensor
    from tisearch.search.strategies import registry

    def sample(rng, n):
        return rng.uniform([-20e3, -7e3], [20e3, 7e3], (n, 2))

    name = f"pattern-ps:spacing_m={W:g}"
    registry.resolve(name)
    try:
        s = static_setup(strategies=(name,), realizations=8, aircraft=1, window_h=1.0, half_width_m=40e3,
                         targets=500, tracers=20000, grid_cells=80)
        s = dataclasses.replace(s, initial_tracers_xy=sample(np.random.default_rng(11), 20000), target_sampler=sample,
                                detection=fleet_detection([law_sensor("definite-range", W)], "t"))
        pod = success(Simulation(s).run())[name]
    finally:
        registry.unregister(name)
    assert abs(float(pod.mean()) - float(curves.parallel_sweep_pod("definite-range", 1.0))) < 0.01, pod


def test_expanding_square_about_the_mode_grows_one_spacing_every_two_legs():
    x, y = _grid()
    p = _gaussian(x, y, sx=12e3, sy=10e3, centre=(20e3, 10e3))
    flight = 250e3
    (path,), (sub,) = sp.sub_layout("ss", p, x, y, [flight], W, spacing_m=W)
    np.testing.assert_allclose(path[0], sub.mode, atol=1e-6)  # from the mode (no box edge near it)
    assert np.hypot(*(np.asarray(sub.mode) - (20e3, 10e3))) <= 2.0 * (x[1] - x[0])
    lengths = np.hypot(*np.diff(path, axis=0).T)[:-1]  # the last leg is cut at the flight
    k = np.arange(lengths.size)
    np.testing.assert_allclose(lengths, W * (k // 2 + 1), rtol=1e-9)
    assert pt.polyline_length(path) == pytest.approx(flight, rel=1e-9)


def test_the_suited_pattern_of_a_sub_area_follows_its_shape():
    def sub(length, width):
        return pt.SubArea(0.0, 0.0, length, 0.0, width, (0.0, 0.0), (0.0, 0.0), 1.0, np.zeros((2, 2)), 1.0,
                          length * width)

    assert pt.suited_pattern(sub(200e3, 20e3), 1e6, W) == "ts"  # long and thin
    assert pt.suited_pattern(sub(30e3, 25e3), 1e6, W) == "ss"  # compact and within the flight's sweep
    assert pt.suited_pattern(sub(300e3, 250e3), 1e6, W) == "ps"  # compact but wider than the flight sweeps
    assert pt.suited_pattern(sub(60e3, 25e3), 1e6, W) == "ps"


def test_spacing_sweeps_the_box_with_the_flight_within_w_and_w_over_4():
    s = pt.SubArea(0.0, 0.0, 60e3, 0.0, 20e3, (0.0, 0.0), (0.0, 0.0), 1.0, np.zeros((2, 2)), 1.0, 1.2e9)
    assert pt.sub_spacing(s, 1.2e9 / 2000.0, W) == pytest.approx(2000.0)  # box / flight
    assert pt.sub_spacing(s, 1e3, W) == W  # short flight: coverage 1 over part of the box
    assert pt.sub_spacing(s, 1e9, W) == pytest.approx(pt.SPACING_MIN * W)
