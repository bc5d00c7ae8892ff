"""Lawnmower planning: analytic geometry checks (areas, track counts, lengths, coverage)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from tisearch.errors import InputError
from tisearch.search.lawnmower import (
    join_tracks,
    matched_region,
    parallel_tracks,
    plan_lawnmower,
    plan_matched,
    polyline_length,
    position_along,
    split_equal_area,
    track_angle,
)


def rotated_rect(length, width, theta, centre=(3.0e5, -2.0e5)):
    """Rectangle length x width (m), long side at theta (rad), centred at centre."""
    r = box(-length / 2, -width / 2, length / 2, width / 2)
    return affinity.translate(affinity.rotate(r, theta, origin=(0, 0), use_radians=True), *centre)


def angle_diff(a, b):
    """Distance between two undirected line directions (rad)."""
    d = (a - b) % math.pi
    return min(d, math.pi - d)


L_SHAPE = Polygon([(0, 0), (40e3, 0), (40e3, 10e3), (10e3, 10e3), (10e3, 30e3), (0, 30e3)])


# --------------------------------------------------------------------------- track_angle


@pytest.mark.parametrize("theta", [0.0, 0.3, 1.2, 2.0, 2.9])
def test_track_angle_is_long_side_of_rotated_rectangle(theta):
    assert angle_diff(track_angle(rotated_rect(50e3, 12e3, theta)), theta) < 1e-9


def test_track_angle_in_half_turn():
    a = track_angle(rotated_rect(50e3, 12e3, -0.5))
    assert 0.0 <= a < math.pi
    assert angle_diff(a, -0.5) < 1e-9


# --------------------------------------------------------------------------- split_equal_area


def _check_partition(poly, strips, n):
    assert len(strips) == n
    areas = np.array([s.area for s in strips])
    np.testing.assert_allclose(areas, poly.area / n, rtol=1e-6)
    union = shapely.union_all(strips)
    assert union.symmetric_difference(poly).area < 1e-9 * poly.area
    # Strips share only cut lines: their areas add up to the polygon's.
    assert abs(areas.sum() - poly.area) < 1e-9 * poly.area


def test_split_rotated_rectangle_into_equal_bands_along_tracks():
    theta = 0.7
    poly = rotated_rect(60e3, 20e3, theta)
    strips = split_equal_area(poly, 5)
    _check_partition(poly, strips, 5)
    # Cuts parallel to the long side: each strip is a 60 km x 4 km rectangle.
    for s in strips:
        assert isinstance(s, Polygon)
        assert angle_diff(track_angle(s), theta) < 1e-6
        assert s.length == pytest.approx(2 * (60e3 + 4e3), rel=1e-6)


def test_split_triangle_cuts_at_analytic_positions():
    # Base on y = 0, apex at height h; area below y = c is A (1 - (1 - c/h)^2).
    h = 30e3
    tri = Polygon([(0, 0), (50e3, 0), (20e3, h)])
    n = 4
    strips = split_equal_area(tri, n, angle=0.0)
    _check_partition(tri, strips, n)
    lows = sorted(s.bounds[1] for s in strips)
    expected = [h * (1 - math.sqrt(1 - k / n)) for k in range(n)]
    np.testing.assert_allclose(lows, expected, rtol=0, atol=1e-6 * h)


def test_split_l_shape():
    strips = split_equal_area(L_SHAPE, 3, angle=0.0)
    _check_partition(L_SHAPE, strips, 3)
    # The lowest band (600 km^2 / 3 < 400 km^2 of the foot) is a rectangle across the foot.
    low = min(strips, key=lambda s: s.bounds[1])
    assert low.bounds == pytest.approx((0, 0, 40e3, L_SHAPE.area / 3 / 40e3))


def test_split_multipolygon_and_trivial_counts():
    mp = MultiPolygon([box(0, 0, 10e3, 10e3), box(20e3, 30e3, 25e3, 50e3)])
    _check_partition(mp, split_equal_area(mp, 4, angle=0.0), 4)
    assert split_equal_area(mp, 0) == []
    assert split_equal_area(mp, 1)[0].equals(mp)


# --------------------------------------------------------------------------- parallel_tracks


def test_parallel_tracks_over_axis_aligned_rectangle():
    w, h, s = 40e3, 12e3, 1.5e3
    tracks = parallel_tracks(box(1e3, 2e3, 1e3 + w, 2e3 + h), s, 0.0)
    assert len(tracks) == round(h / s)
    lengths = np.array([polyline_length(t) for t in tracks])
    np.testing.assert_allclose(lengths, w, rtol=1e-12)
    assert lengths.sum() == pytest.approx(w * h / s, rel=1e-12)
    ys = np.array([t[0, 1] for t in tracks])
    np.testing.assert_allclose(ys, 2e3 + s * (0.5 + np.arange(len(tracks))), rtol=1e-12)
    # Snake order: directions alternate, and each track starts where the previous one ended (in x).
    dirs = np.sign([t[1, 0] - t[0, 0] for t in tracks])
    assert np.all(dirs[1:] == -dirs[:-1])
    for a, b in zip(tracks[:-1], tracks[1:], strict=True):
        assert a[1, 0] == pytest.approx(b[0, 0])
    # h / S not whole: ceil(h / S) tracks, centred, margins under half a spacing.
    tracks = parallel_tracks(box(0, 0, w, h), 5e3, 0.0)
    ys = np.array([t[0, 1] for t in tracks])
    np.testing.assert_allclose(ys, [1e3, 6e3, 11e3], rtol=1e-12)
    tracks = parallel_tracks(box(1e3, 2e3, 1e3 + w, 2e3 + h), s, 0.0)
    # Joined path: tracks plus (n - 1) transit legs of one spacing each.
    path = join_tracks(tracks)
    assert polyline_length(path) == pytest.approx(len(tracks) * w + (len(tracks) - 1) * s, rel=1e-12)


def test_parallel_tracks_rotated_rectangle_and_multipolygon():
    theta = 2.2
    poly = rotated_rect(30e3, 9e3, theta)
    tracks = parallel_tracks(poly, 1e3, theta)
    assert len(tracks) == 9
    total = sum(polyline_length(t) for t in tracks)
    assert total == pytest.approx(poly.area / 1e3, rel=1e-9)
    for t in tracks:
        assert angle_diff(math.atan2(*(t[1] - t[0])[::-1]), theta) < 1e-9
    mp = MultiPolygon([box(0, 0, 10e3, 4e3), box(30e3, 10e3, 50e3, 16e3)])
    tracks = parallel_tracks(mp, 2e3, 0.0)
    assert sum(polyline_length(t) for t in tracks) == pytest.approx(mp.area / 2e3, rel=1e-12)
    # The L-shape: lines through the leg are shorter; total track length is still area / S.
    tracks = parallel_tracks(L_SHAPE, 1e3, 0.0)
    assert sum(polyline_length(t) for t in tracks) == pytest.approx(L_SHAPE.area / 1e3, rel=1e-12)


# --------------------------------------------------------------------------- spacing / plans


@pytest.mark.parametrize(
    "poly, angle",
    [
        (box(0, 0, 100e3, 50e3), 0.0),
        (Polygon([(0, 0), (80e3, -10e3), (120e3, 30e3), (60e3, 70e3), (-10e3, 40e3)]), None),
    ],
)
def test_one_aircraft_spacing_fills_the_flight(poly, angle):
    speed, duration = 100.0, 5.0e5  # 50 000 km of flight: spacing near 100 m
    (path,), s = plan_lawnmower(poly, 1, speed, duration, angle=angle)
    angle = track_angle(poly) if angle is None else angle
    length = polyline_length(join_tracks(parallel_tracks(poly, s, angle)))
    assert polyline_length(path) == pytest.approx(length, rel=1e-9)
    target = speed * duration
    assert length <= target
    assert length == pytest.approx(target, rel=5e-3)
    assert s == pytest.approx(poly.area / target, rel=0.05)


def test_too_short_flight_raises():
    with pytest.raises(ValueError, match="duration_s"):
        plan_lawnmower(box(0, 0, 10e3, 10e3), 1, 100.0, 10.0, angle=0.0)


def test_plan_lawnmower_rectangle_balanced_and_within_duration():
    poly = rotated_rect(200e3, 60e3, 0.4)
    n, speed, duration = 4, 105.0, 3 * 3600.0
    paths, spacing = plan_lawnmower(poly, n, speed, duration)
    assert len(paths) == n
    lengths = np.array([polyline_length(p) for p in paths])
    assert lengths.max() <= speed * duration
    assert lengths.max() - lengths.min() <= 0.01 * lengths.max()
    # Each strip is 200 km x 15 km; with spacing S it holds round(15 km / S) tracks of 200 km.
    assert lengths.max() >= speed * duration - 200e3 - spacing
    # Same spacing in every strip: the buffered tracks cover the whole polygon.
    swept = shapely.union_all([LineString(p).buffer(spacing / 2, cap_style="flat") for p in paths])
    assert poly.difference(swept).area < 0.02 * poly.area
    # A given spacing is used as is.
    paths2, s2 = plan_lawnmower(poly, n, speed, duration, spacing_m=5e3)
    assert s2 == 5e3
    assert all(polyline_length(p) == pytest.approx(3 * 200e3 + 2 * 5e3, rel=1e-9) for p in paths2)


def test_plan_lawnmower_multipolygon_sweeps_every_part():
    mp = MultiPolygon([box(0, 0, 40e3, 20e3), box(60e3, 5e3, 100e3, 25e3)])
    paths, spacing = plan_lawnmower(mp, 2, 100.0, 4 * 3600.0, angle=0.0)
    lengths = np.array([polyline_length(p) for p in paths])
    assert lengths.max() <= 100.0 * 4 * 3600.0
    swept = shapely.union_all([LineString(p).buffer(spacing / 2, cap_style="flat") for p in paths])
    assert mp.difference(swept).area < 0.01 * mp.area


def test_plan_lawnmower_zero_agents_and_errors():
    poly = box(0, 0, 10e3, 10e3)
    assert plan_lawnmower(poly, 0, 100.0, 3600.0)[0] == []
    with pytest.raises(ValueError, match="n_agents"):
        plan_lawnmower(poly, -1, 100.0, 3600.0)
    with pytest.raises(ValueError, match="spacing_m"):
        plan_lawnmower(poly, 2, 100.0, 3600.0, spacing_m=-1.0)
    with pytest.raises(ValueError, match="empty"):
        plan_lawnmower(Polygon(), 2, 100.0, 3600.0)
    with pytest.raises(ValueError, match="n"):
        split_equal_area(poly, -2)
    with pytest.raises(ValueError, match="spacing_m"):
        parallel_tracks(poly, -5.0, 0.0)
    with pytest.raises(InputError):  # the library's own error type too
        parallel_tracks(Polygon(), 1.0, 0.0)


# --------------------------------------------------------------------------- matched baseline


def gaussian_grid(n=200, cell=1e3, sigma=(40e3, 25e3), centre=(0.0, 0.0)):
    x = (np.arange(n) - n / 2 + 0.5) * cell
    y = (np.arange(n) - n / 2 + 0.5) * cell
    xx, yy = np.meshgrid(x, y)
    p = np.exp(-0.5 * (((xx - centre[0]) / sigma[0]) ** 2 + ((yy - centre[1]) / sigma[1]) ** 2))
    return p, x, y


def test_matched_region_takes_the_highest_cells():
    # Off-centre, so no two cells tie in density (ties are broken in grid order).
    p, x, y = gaussian_grid(centre=(1234.0, -567.0))
    cell = 1e6
    area = 1234.5 * cell
    region = matched_region(p, x, y, area)
    assert area <= region.area <= area + cell
    xx, yy = np.meshgrid(x, y)
    inside = shapely.contains_xy(region, xx, yy)
    assert inside.sum() == math.ceil(area / cell)
    assert p[inside].min() >= p[~inside].max()
    # y descending (north-up rasters) gives the same region.
    region_flipped = matched_region(p[::-1], x, y[::-1], area)
    assert region_flipped.symmetric_difference(region).area < 1e-6 * cell
    region_flipped = matched_region(p[:, ::-1], x[::-1], y, area)
    assert region_flipped.symmetric_difference(region).area < 1e-6 * cell
    assert matched_region(p, x, y, 0.0).is_empty
    with pytest.raises(ValueError, match="density"):
        matched_region(p[:, :-1], x, y, area)


def test_matched_region_on_a_ragged_512_grid():
    """A ragged density (holes and islands) on a 512 x 512 grid: the region has the effort's area exactly and is
    one valid polygon set (its speed: benchmarks, not here)."""
    rng = np.random.default_rng(1)
    p, x, y = gaussian_grid(n=512, cell=500.0, sigma=(30e3, 15e3))
    p = p * rng.uniform(0.5, 1.0, p.shape)  # ragged edge, holes and islands
    area = 1e4 * 500.0**2
    region = matched_region(p, x, y, area)
    assert region.area == pytest.approx(area, rel=1e-9)
    assert region.is_valid


def test_plan_matched_equal_pieces_fit_and_cover():
    p, x, y = gaussian_grid()
    n, speed, duration, width = 3, 100.0, 3 * 3600.0, 3e3
    paths, region = plan_matched(p, x, y, n, speed, duration, width)
    fleet = n * speed * duration
    lengths = np.array([polyline_length(q) for q in paths])
    assert len(paths) == n
    assert lengths.max() - lengths.min() <= 0.01 * lengths.max()
    assert lengths.sum() <= fleet * (1 + 1e-9)
    assert lengths.sum() >= 0.9 * fleet
    # Consecutive pieces of one path: each starts where the previous ended.
    for a, b in zip(paths[:-1], paths[1:], strict=True):
        np.testing.assert_allclose(a[-1], b[0], atol=1e-6)
    swept = shapely.union_all([LineString(q).buffer(width / 2) for q in paths])
    assert swept.intersection(region).area >= 0.95 * region.area
    # The region was shrunk for the turns: less than the effort area, more than 80 % of it.
    assert 0.8 * fleet * width <= region.area <= fleet * width + 1e6


def test_plan_matched_fragmented_density_shrinks_to_fit():
    p1, x, y = gaussian_grid(sigma=(10e3, 10e3), centre=(-50e3, -40e3))
    p2, _, _ = gaussian_grid(sigma=(12e3, 8e3), centre=(55e3, 45e3))
    p = p1 + p2
    n, speed, duration, width = 2, 100.0, 2 * 3600.0, 2e3
    paths, region = plan_matched(p, x, y, n, speed, duration, width, angle=0.3)
    lengths = np.array([polyline_length(q) for q in paths])
    assert isinstance(region, MultiPolygon)
    assert lengths.sum() <= n * speed * duration * (1 + 1e-9)
    assert lengths.max() - lengths.min() <= 0.01 * lengths.max()
    swept = shapely.union_all([LineString(q).buffer(width / 2) for q in paths])
    assert swept.intersection(region).area >= 0.95 * region.area
    assert plan_matched(p, x, y, 0, speed, duration, width)[0] == []


# --------------------------------------------------------------------------- position_along


def test_position_along_ends_and_interior():
    w = np.array([[0.0, 0.0], [3e3, 4e3], [3e3, 4e3], [10e3, 4e3], [10e3, -1e3]])
    total = polyline_length(w)
    assert total == pytest.approx(5e3 + 7e3 + 5e3)
    ends = position_along(w, [0.0, total, total + 50.0, -10.0])
    np.testing.assert_allclose(ends, [w[0], w[-1], w[-1], w[0]])
    line = LineString(w)
    s = np.linspace(0, total, 37)
    pos = position_along(w, s)
    assert pos.shape == (37, 2)
    ref = np.array([line.interpolate(si).coords[0] for si in s])
    np.testing.assert_allclose(pos, ref, atol=1e-6)
    # On the polyline, at the right distance from the start along it.
    assert np.all(shapely.distance(shapely.points(pos), line) < 1e-6)
    np.testing.assert_allclose(shapely.line_locate_point(line, shapely.points(pos)), s, atol=1e-6)
    assert position_along(w, 2.5e3) == pytest.approx(np.array([[1.5e3, 2e3]]))
