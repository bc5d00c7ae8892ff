"""IAMSAR patterns and the hand method: the geometry of each pattern, the flight it fits, the drifting frame,
the hand method's numbers, and bad input."""

import math

import numpy as np
import pytest

from tisearch.errors import InputError
from tisearch.search import patterns as pt
from tisearch.search.strategies import patterns as sp
from tisearch.search.strategies import registry


def _legs(xy):
    d = np.diff(np.asarray(xy, float), axis=0)
    return d, np.hypot(*d.T)


def _turns_deg(xy):
    """Signed turn at each inner vertex, degrees, positive to the right (clockwise)."""
    d, _ = _legs(xy)
    h = np.degrees(np.arctan2(d[:, 0], d[:, 1]))  # bearings
    return (np.diff(h) + 180.0) % 360.0 - 180.0


def _shape(bearing=30.0, sx=20e3, sy=5e3):
    return pt.DensityShape((1000.0, -2000.0), bearing, sx, sy, 8e3)


def test_expanding_square_legs_s_s_2s_2s_and_right_angles():
    s = 1500.0
    xy = pt.expanding_square((10.0, 20.0), s, 45.0, legs=8)
    _, lengths = _legs(xy)
    np.testing.assert_allclose(lengths, s * np.array([1, 1, 2, 2, 3, 3, 4, 4]), rtol=1e-12)
    np.testing.assert_allclose(_turns_deg(xy), 90.0, atol=1e-9)
    np.testing.assert_allclose(xy[0], (10.0, 20.0))
    d, _ = _legs(xy)
    assert math.degrees(math.atan2(d[0, 0], d[0, 1])) == pytest.approx(45.0)
    # the square sweeps tracks S apart: parallel legs on either side of the datum differ by S
    assert np.hypot(*(xy[5] - xy[1])) == pytest.approx(s * math.sqrt(2.0), rel=1e-12)


def test_sector_search_120_degree_turns_and_legs_through_the_datum():
    r, datum = 4000.0, np.array([500.0, -700.0])
    xy = pt.sector(datum, r, 10.0, patterns=2)
    d, lengths = _legs(xy)
    np.testing.assert_allclose(lengths, r, rtol=1e-12)  # every leg R (the datum splits the inbound legs)
    assert pt.polyline_length(xy[:10]) == pytest.approx(9.0 * r)  # one pattern: 9 R
    at_datum = np.flatnonzero(np.hypot(*(xy - datum).T) < 1e-6)
    np.testing.assert_array_equal(at_datum, [0, 3, 6, 9, 12, 15, 18])
    turns = _turns_deg(xy)
    inner = np.arange(1, len(xy) - 1)
    through = np.isin(inner, at_datum)
    np.testing.assert_allclose(turns[~through], 120.0, atol=1e-9)  # 120 degrees to the right off the datum
    # through the datum the track goes straight on, except between patterns (turned 30 degrees right)
    np.testing.assert_allclose(turns[through], [0, 0, 30, 0, 0], atol=1e-9)
    # six spokes 60 degrees apart in a pattern
    ends = xy[[1, 2, 4, 5, 7, 8]] - datum
    spokes = np.degrees(np.arctan2(ends[:, 0], ends[:, 1]))
    np.testing.assert_allclose(np.sort((spokes - 10.0) % 360), [0, 60, 120, 180, 240, 300], atol=1e-9)


def test_creeping_line_legs_cross_the_major_axis_advancing_along_it():
    shape, s = _shape(bearing=30.0), 2000.0
    (xy,) = sp.layout(sp.Options("cs", legs=6), [1e9], shape, s)
    u, w = pt.bearing_vector(30.0), pt.bearing_vector(120.0)
    d, lengths = _legs(xy)
    long = d[0::2]  # the legs (odd segments are the S-long steps along the axis)
    np.testing.assert_allclose(long @ u, 0.0, atol=1e-6)  # perpendicular to the major axis
    np.testing.assert_allclose(np.abs(long @ w), lengths[0::2], rtol=1e-12)
    centres = 0.5 * (xy[0::2] + xy[1::2])
    np.testing.assert_allclose(np.diff(centres @ u), s, rtol=1e-9)  # advancing along the axis by S
    # the area is centred on the datum
    np.testing.assert_allclose(centres.mean(axis=0), shape.datum, atol=1e-6)


@pytest.mark.parametrize("kind", ["ps", "ts"])
def test_track_spacing_measured_from_the_path_is_s(kind):
    shape, s = _shape(bearing=75.0), 2984.9
    u, w = pt.bearing_vector(75.0), pt.bearing_vector(165.0)

    def offsets(paths):
        out = []
        for xy in paths:
            d, lengths = _legs(xy)
            legs = lengths > 1.5 * s
            np.testing.assert_allclose(np.abs(d[legs] @ u), lengths[legs], rtol=1e-9)  # legs along the axis
            out.append((0.5 * (xy[:-1] + xy[1:]))[legs] @ w)
        return out

    for o in offsets(sp.layout(sp.Options(kind), [300e3, 250e3, 200e3], shape, s)):
        np.testing.assert_allclose(np.diff(o), s, rtol=1e-9)  # S between an aircraft's legs
    # flights of whole legs: S between neighbours across the fleet too, and TS straddles the track
    leg = 40e3
    whole = [m * leg + (m - 1) * s for m in (5, 4, 3)]
    allo = np.sort(np.concatenate(offsets(sp.layout(sp.Options(kind, leg_m=leg), whole, shape, s))))
    assert allo.size == 12
    np.testing.assert_allclose(np.diff(allo), s, rtol=1e-9)
    assert allo.mean() == pytest.approx(np.asarray(shape.datum) @ w, abs=1e-6)


@pytest.mark.parametrize("kind", ["ps", "cs", "ss", "vs", "ts"])
def test_path_length_is_the_flight_on_station_never_more(kind):
    flights = np.array([380e3, 190e3, 95e3])
    paths = sp.layout(sp.Options(kind), flights, _shape(), 2500.0)
    got = np.array([pt.polyline_length(p) for p in paths])
    assert np.all(got <= flights * (1 + 1e-12))
    np.testing.assert_allclose(got, flights, rtol=1e-9)


def test_hand_layout_flies_at_most_its_effort():
    shape = _shape()
    hp = pt.hand_method(shape.probable_error_m, [105.0, 105.0], [3600.0, 1800.0], 2984.9)
    flights = [105.0 * 3600.0, 105.0 * 1800.0]
    paths = sp.hand_layout(hp, shape.datum, shape.major_bearing_deg, flights)
    got = [pt.polyline_length(p) for p in paths]
    assert all(g <= f * (1 + 1e-12) for g, f in zip(got, flights, strict=True))
    # legs 2R long fill each unit's rectangle: the flight is its effort / W less at most one leg and the turns
    assert all(g > f - 2 * hp.radius_m - 2 * hp.spacing_m for g, f in zip(got, flights, strict=True))


def test_pattern_in_a_uniform_current_moves_with_the_water_by_u_t():
    u = np.array([0.35, -0.2])  # m/s
    v = 105.0

    def flow_map(xy, t):
        return np.asarray(xy, float) + np.outer(np.asarray(t, float), u)

    label = pt.expanding_square((0.0, 0.0), 2000.0, 0.0, legs=10)
    flight = 0.9 * pt.polyline_length(label)
    (ground,) = sp.lay_in_flow([label], [v], [flight], flow_map)
    assert pt.polyline_length(ground) == pytest.approx(flight, rel=1e-12)  # cut at the flight, on the ground
    s = np.concatenate([[0.0], np.cumsum(_legs(ground)[1])])
    back = ground - np.outer(s / v, u)  # where the water at each vertex was at the window start
    seg = pt.cut_at_length(label, 2 * flight)
    # every drifted-back vertex lies on the label path: the pattern moved with the water by exactly u t
    a, b = seg[:-1], seg[1:]
    for p in back:
        t = np.clip(np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
        assert np.min(np.hypot(*(a + t[:, None] * (b - a) - p).T)) < 1e-6


@pytest.mark.usefixtures("cpu_f64")
def test_pattern_through_the_drifter_in_a_uniform_current_moves_by_u_t():
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import Drifter
    from tisearch.search.planner import flow_map_from_drifter

    n, dx = 120, 4000.0
    flow = FlowField.from_function(Grid(-n * dx / 2, -n * dx / 2, dx, n, n), [0.0], lambda x, y, t: (0.3 + 0 * x,
                                                                                                      -0.1 + 0 * y))
    fmap = flow_map_from_drifter(Drifter(flow, "rk4", 600.0), 0.0, 3600.0)
    label = pt.sector((0.0, 0.0), 10e3, 0.0, patterns=1)
    (ground,) = sp.lay_in_flow([label], [105.0], [105.0 * 3600.0], fmap)
    from tisearch.search.planner.flowmap import DENSIFY_M
    from tisearch.search.planner.paths import densify

    s = np.concatenate([[0.0], np.cumsum(_legs(ground)[1])])
    lab = densify(label, DENSIFY_M)[0]
    assert len(ground) == len(lab)
    # each vertex is where its label vertex's water is when the aircraft passes: label + u t
    np.testing.assert_allclose(ground - np.outer(s / 105.0, [0.3, -0.1]), lab, atol=1e-3)


def test_density_shape_of_a_gaussian():
    x = np.linspace(-150e3, 150e3, 301)
    y = np.linspace(-150e3, 150e3, 301)
    X, Y = np.meshgrid(x, y)
    sx, sy, b = 25e3, 10e3, math.radians(30.0)
    ua, ub = X * math.sin(b) + Y * math.cos(b), X * math.cos(b) - Y * math.sin(b)
    p = np.exp(-0.5 * ((ua / sx) ** 2 + (ub / sy) ** 2))
    sh = pt.density_shape(p, x + 5e3, y - 3e3)
    np.testing.assert_allclose(sh.datum, (5e3, -3e3), atol=1.0)
    assert sh.major_bearing_deg == pytest.approx(30.0, abs=0.01)
    assert sh.sigma_major_m == pytest.approx(sx, rel=1e-3)
    assert sh.sigma_minor_m == pytest.approx(sy, rel=1e-3)
    # circular: the 50 % radius is sigma sqrt(2 ln 2)
    pc = np.exp(-0.5 * (X * X + Y * Y) / 20e3 ** 2)
    assert pt.density_shape(pc, x, y).probable_error_m == pytest.approx(20e3 * math.sqrt(2 * math.log(2)),
                                                                        rel=0.02)


def test_hand_method_numbers_follow_the_iamsar_formulas():
    assert pt.total_probable_error(4.0, 3.0, 0.0) == pytest.approx(5.0)  # E = sqrt(X^2 + Y^2 + De^2)
    assert pt.total_probable_error(5.0, 0.0, 12.0) == pytest.approx(13.0)
    e, w = 9260.0, 3704.0  # 5 NM, 2 NM
    speeds, times = [77.2, 77.2], [4 * 3600.0, 2 * 3600.0]
    for cond in pt.CONDITIONS:
        hp = pt.hand_method(e, speeds, times, w, cond)
        z = sum(v * t for v, t in zip(speeds, times, strict=True)) * w
        assert hp.effort_m2 == pytest.approx(z)
        assert hp.relative_effort == pytest.approx(z / e ** 2)
        assert hp.radius_m == pytest.approx(hp.search_factor * e)
        assert hp.area_m2 == pytest.approx(4 * hp.radius_m ** 2)
        assert hp.coverage == pytest.approx(z / hp.area_m2)
        assert hp.spacing_m == pytest.approx(w / hp.coverage)
        np.testing.assert_allclose(hp.unit_areas_m2, [hp.area_m2 * 2 / 3, hp.area_m2 / 3])
        # the optimal search factor maximises POS: a dense grid finds nothing better
        grid = np.linspace(0.05, 5.0, 20001)
        best = max(pt.pos(f, hp.relative_effort, cond) for f in grid)
        assert hp.pos >= best - 1e-9
        assert abs(hp.search_factor - grid[np.argmax([pt.pos(f, hp.relative_effort, cond) for f in grid])]) < 1e-3
    # POD laws: ideal (inverse cube) above normal (exponential); C = 1: erf(sqrt(pi)/2), 1 - 1/e
    assert pt.pod(1.0, "ideal") == pytest.approx(0.78991, abs=1e-5)  # erf(0.886227)
    assert pt.pod(1.0, "normal") == pytest.approx(1 - math.exp(-1))
    # more effort: a larger optimal area and coverage
    f = [pt.optimal_search_factor(zr) for zr in (0.5, 2.0, 8.0)]
    assert f[0] < f[1] < f[2]


def test_registry_names_the_patterns_but_runs_them_only_when_asked():
    for name in ("pattern-ps", "pattern-cs", "pattern-ss", "pattern-vs", "pattern-ts", "iamsar-hand"):
        assert name in registry.names()
        assert name not in registry.defaults()
    assert registry.defaults() == ("mdsmc", "dsmc", "lawnmower-reported", "lawnmower-hull", "lawnmower-matched",
                                   "planner")
    e = registry.resolve("pattern-ss:spacing_m=2000:orientation_deg=45")
    try:
        assert e.impl.endswith("patterns:Pattern") and not e.default
        assert sp.parse(e.name) == sp.Options("ss", spacing_m=2000.0, orientation_deg=45.0)
    finally:
        registry.unregister(e.name)
    assert registry.info("pattern-vs:radius_m=3000").impl.endswith("patterns:Pattern")  # a worker's lookup


@pytest.mark.parametrize("name,field", [
    ("pattern-ss:spacing_m=0", "spacing_m"),
    ("pattern-ps:spacing_m=-5", "spacing_m"),
    ("pattern-vs:radius_m=nan", "radius_m"),
    ("pattern-ss:legs=0", "legs"),
    ("pattern-ss:width=3", "width"),
    ("pattern-cs:csp_lon=98", "csp_lat"),
    ("iamsar-hand:conditions=foggy", "conditions"),
    ("iamsar-hand:nav_error_m=-1", "nav_error_m"),
    ("pattern-ss:nav_error_m=100", "nav_error_m"),
    ("pattern-zz", "pattern-zz"),
])
def test_bad_options_name_the_option(name, field):
    with pytest.raises(InputError) as e:
        sp.parse(name)
    msg = str(e.value)
    assert msg.startswith("--strategies: ") and field in msg and "\n" not in msg


def test_a_pattern_that_does_not_fit_its_time_on_station_is_refused():
    o = sp.Options("ss", legs=40)
    paths = sp.layout(o, [100e3], _shape(), 3000.0)
    with pytest.raises(InputError, match=r"pattern-ss:legs=40: legs: expected a pattern aircraft 0 can fly"):
        sp.check_fit("pattern-ss:legs=40", o, paths, [100e3], [105.0])
    sp.check_fit("pattern-ss:legs=4", sp.Options("ss", legs=4), sp.layout(sp.Options("ss", legs=4), [100e3],
                                                                          _shape(), 3000.0), [100e3], [105.0])


def test_unknown_pattern_on_the_command_line_is_one_line_exit_2(capsys, tmp_path):
    from tisearch import cli

    rc = cli.main(["run", "demo", "--strategies", "pattern-zz", "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "search.strategies" in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "o").exists()
