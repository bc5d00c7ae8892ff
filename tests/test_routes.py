"""Flyable routes: waypoint counts, the kept strips, degrees-and-minutes, RFC 7946 rings, empty routes,
and plan folders written whole or not at all."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from tisearch.outputs import plan_export as pe
from tisearch.search import planner as pl
from tisearch.search.planner.paths import densify
from tisearch.search.planner.route import max_deviation_m
from tisearch.search.trackfile import read_tracks


def test_a_densified_zigzag_keeps_exactly_its_corners():
    corners = np.array([[0, 0], [10e3, 0], [10e3, 3e3], [0, 3e3], [0, 6e3], [10e3, 6e3]], float)
    dense, _ = densify(corners, 250.0)
    idx = pl.simplify_indices(dense, 100)
    np.testing.assert_allclose(dense[idx], corners, atol=1e-6)


def test_the_count_is_capped_and_a_circle_deviates_by_its_sagitta():
    R, n = 20e3, 4000
    th = np.linspace(0.0, 2 * np.pi, n)
    circle = np.stack([R * np.cos(th), R * np.sin(th)], 1)
    for cap in (10, 40, 100):
        idx = pl.simplify_indices(circle, cap)
        assert len(idx) <= cap and idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    idx = pl.simplify_indices(circle, 100)
    # top-down splits of a circle: legs of 2 pi / 2^k, so the deviation is at most the sagitta of the
    # longest leg, R (1 - cos(dtheta / 2))
    dth = np.max(np.diff(th[idx]))
    assert max_deviation_m(circle, circle[idx]) <= R * (1 - np.cos(dth / 2)) + 1.0
    assert max_deviation_m(circle, circle[idx]) < 0.01 * R


def test_simplify_plan_keeps_the_times_and_flies_the_label_path_it_was_cut_from():
    xy, s = densify(np.array([[0, 0], [50e3, 0], [50e3, 3e3], [0, 3e3]], float), 250.0)
    a = pl.AircraftPlan(label_xy=xy - [100.0, 0.0], xy=xy, t_s=s / 100.0, speed_ms=100.0, duration_s=s[-1] / 100)
    r = pl.simplify_plan(a, 10)
    np.testing.assert_allclose(r.xy, [[0, 0], [50e3, 0], [50e3, 3e3], [0, 3e3]], atol=1e-6)
    np.testing.assert_allclose(r.t_s, [0.0, 500.0, 530.0, 1030.0])
    # the legs are the dense path itself: the label path flown is the dense one, vertex for vertex
    np.testing.assert_allclose(r.label_xy, xy - [100.0, 0.0], atol=1e-6)


def _circle(R=20e3, n=4000, turns=1.0):
    th = np.linspace(0.0, 2 * np.pi * turns, n)
    return R * np.stack([np.cos(th), np.sin(th)], 1), th


def test_forward_cuts_keep_the_sagitta_of_equal_legs_where_douglas_peucker_keeps_more():
    R = 20e3
    circle, _ = _circle(R)
    for cap in (20, 60):
        idx = pl.waypoint_indices(circle, cap)
        assert len(idx) <= cap and idx[0] == 0 and idx[-1] == len(circle) - 1 and np.all(np.diff(idx) > 0)
        # the fewest legs of a circle within a deviation are equal: cap - 1 of them, the sagitta of each
        equal = R * (1 - np.cos(np.pi / (cap - 1)))
        dev = max_deviation_m(circle, circle[idx])
        assert dev <= 1.15 * equal
        assert dev < max_deviation_m(circle, circle[pl.simplify_indices(circle, cap)])


def test_fitted_waypoints_cross_the_curve_and_reproduce_a_polyline_exactly():
    from tisearch.search.planner.route import fit_waypoints

    R = 20e3
    arc, _ = _circle(R, 2000, 0.5)
    idx = pl.waypoint_indices(arc, 12)
    V = fit_waypoints(arc, idx)
    def rms(route):
        return float(np.sqrt(np.mean(shapely.distance(shapely.points(arc), shapely.LineString(route)) ** 2)))

    # least squares: the chords cross the arc instead of cutting inside it; on a parabolic sagitta profile the
    # RMS deviation falls from sqrt(8/15) to sqrt(8/15 - 4/9) of the sagitta, 0.41 of the inscribed chords'
    assert rms(V) < 0.6 * rms(arc[idx])
    r = np.hypot(*V[1:-1].T)
    assert np.all(r > R) and np.allclose(V[[0, -1]], arc[[0, -1]])
    corners = np.array([[0, 0], [10e3, 0], [10e3, 3e3], [0, 3e3]], float)
    dense, _ = densify(corners, 250.0)
    np.testing.assert_allclose(fit_waypoints(dense, pl.waypoint_indices(dense, 10)), corners, atol=1e-6)


def test_the_flown_label_path_in_a_uniform_current_is_the_ground_path_less_the_drift():
    from tisearch.search.planner.route import flown_label

    u = np.array([0.3, -0.2])  # m/s: X(t; x) = x + u t, inverted exactly by the first-order correction
    lab, s = densify(np.array([[0, 0], [30e3, 5e3], [35e3, 20e3]], float), 250.0)
    t = s / 80.0
    a = pl.AircraftPlan(label_xy=lab, xy=lab + u * t[:, None], t_s=t, speed_ms=80.0, duration_s=t[-1])
    idx = np.array([0, len(lab) // 3, len(lab) - 1])
    V = a.xy[idx] + [[0, 0], [400.0, -300.0], [0, 0]]  # a waypoint moved off the path
    tw = t[idx] + [0.0, 30.0, 0.0]  # and its time
    got = flown_label(a, V, tw)
    m = np.clip(np.searchsorted(tw, t, side="right") - 1, 0, 1)
    f = ((t - tw[m]) / (tw[m + 1] - tw[m]))[:, None]
    ground = V[m] + f * (V[m + 1] - V[m])  # straight legs at constant speed between the waypoints' times
    np.testing.assert_allclose(got, ground - u * t[:, None], atol=1e-6)


def test_rings_w_apart_are_cut_at_the_same_bearings():
    W = 3e3
    outer, _ = _circle(30e3, 3000)
    inner, _ = _circle(30e3 - W, 3000)
    t = np.arange(3000) * 10.0
    planes = [pl.AircraftPlan(label_xy=p, xy=p, t_s=t, speed_ms=100.0, duration_s=t[-1]) for p in (outer, inner)]
    routes = pl.simplify_fleet(planes, 30, W)
    a0 = np.sort(np.arctan2(routes[0].xy[:, 1], routes[0].xy[:, 0]))
    a1 = np.arctan2(routes[1].xy[:, 1], routes[1].xy[:, 0])
    # each inner waypoint but the ends lies on the bearing of an outer one, within a tenth of a leg
    gap = np.abs(np.angle(np.exp(1j * (a1[1:-1, None] - a0[None, :])))).min(axis=1)
    assert np.all(gap < 0.1 * 2 * np.pi / 29)


@pytest.mark.parametrize("lon, lat, text", [(95.11315, -35.20575, "35°12.345'S 095°06.789'E"),
                                             (-120.5, 45.25, "45°15.000'N 120°30.000'W"),
                                             (359.5, 0.99999999, "01°00.000'N 000°30.000'W")])
def test_degrees_and_minutes_format(lon, lat, text):
    assert pe.degrees_minutes(lon, lat) == text


def test_degrees_and_minutes_round_trip_within_a_thousandth_of_a_minute():
    rng = np.random.default_rng(3)
    for lon, lat in zip(rng.uniform(-180, 180, 500), rng.uniform(-89.9, 89.9, 500), strict=True):
        lo, la = pe.parse_degrees_minutes(pe.degrees_minutes(lon, lat))
        assert abs(la - lat) * 60 <= 0.0005 + 1e-9
        assert abs(((lo - lon + 180) % 360) - 180) * 60 <= 0.0005 + 1e-9
    with pytest.raises(ValueError):
        pe.parse_degrees_minutes("35.2S 95.1E")


def test_containment_rings_follow_rfc_7946(tmp_path):
    outer = [(100, -30), (101, -30), (101, -31), (100, -31)]  # clockwise
    hole = [(100.2, -30.2), (100.2, -30.8), (100.8, -30.8), (100.8, -30.2)]  # counterclockwise
    poly = shapely.Polygon(outer, [hole])
    assert not poly.exterior.is_ccw and poly.interiors[0].is_ccw
    pe.write_containment(tmp_path / "c.geojson", {0.5: (poly, 1.0), 0.9: (shapely.MultiPolygon([poly]), 2.0)})
    for f in json.loads((tmp_path / "c.geojson").read_text())["features"]:
        g = shapely.geometry.shape(f["geometry"])
        for p in getattr(g, "geoms", [g]):
            assert p.exterior.is_ccw and not p.interiors[0].is_ccw


def _aircraft():
    t = np.datetime64("2014-03-28T14:00:00") + np.arange(3) * np.timedelta64(600, "s")
    flown = {"name": "aircraft-1", "lon": np.array([95.0, 95.1, 95.2]), "lat": np.array([-35.0, -35.0, -35.1]),
             "time": t, "properties": {"waypoints": 3}}
    idle = {"name": "aircraft-2", "lon": np.empty(0), "lat": np.empty(0), "time": t[:0],
            "properties": {"status": "not needed"}}
    return [flown, idle]


def test_an_aircraft_not_needed_is_exported_without_a_route(tmp_path):
    ac = _aircraft()
    pe.write_geojson(tmp_path / "p.geojson", ac)
    pe.write_gpx(tmp_path / "p.gpx", ac)
    pe.write_kml(tmp_path / "p.kml", ac)
    pe.write_waypoints_csv(tmp_path / "p.csv", ac)
    feats = json.loads((tmp_path / "p.geojson").read_text())["features"]
    assert feats[1]["geometry"] is None and feats[1]["properties"]["status"] == "not needed"
    for f in ("p.geojson", "p.gpx", "p.csv"):
        assert [a["name"] for a in read_tracks(tmp_path / f)] == ["aircraft-1"]
    rows = (tmp_path / "p.csv").read_text(encoding="utf-8").splitlines()
    assert rows[0].endswith(",position") and rows[1].endswith("35°00.000'S 095°00.000'E")


def test_a_plan_folder_is_written_whole_or_not_at_all(tmp_path):
    out = tmp_path / "plan"
    out.mkdir()
    (out / "plan.md").write_text("old")
    with pytest.raises(RuntimeError):
        with pe.atomic_folder(out, ("plan.md", "plan.gpx")) as tmp:
            (tmp / "plan.md").write_text("new")
            raise RuntimeError("a writer failed")
    assert (out / "plan.md").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["plan"]
    with pe.atomic_folder(out, ("plan.md", "plan.gpx")) as tmp:
        (tmp / "plan.md").write_text("new")
        (tmp / "plan.gpx").write_text("gpx")
    assert (out / "plan.md").read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["plan"]
    (out / "notes.txt").write_text("mine")  # a folder holding other files keeps them
    with pe.atomic_folder(out, ("plan.md", "plan.gpx")) as tmp:
        (tmp / "plan.md").write_text("newer")
    assert (out / "notes.txt").read_text() == "mine" and (out / "plan.md").read_text() == "newer"


@pytest.fixture(scope="module")
def demo_plan(tmp_path_factory):
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import plan_window, write_plan

    res = plan_window(load_scenario("demo"), log=lambda *a: None, max_waypoints=60)
    out = tmp_path_factory.mktemp("plan") / "demo"
    write_plan(res, out)
    return res, out


@pytest.mark.slow
def test_every_export_carries_the_same_capped_route(demo_plan):
    res, out = demo_plan
    want = {f"aircraft-{i + 1}": r for i, r in enumerate(res.routes)}
    for f in ("plan.geojson", "plan.gpx", "waypoints.csv"):
        tracks = {a["name"]: a for a in read_tracks(out / f)}
        for name, r in want.items():
            if len(r.xy) == 0:
                assert name not in tracks
                continue
            a = tracks[name]
            assert len(a["lon"]) == len(r.xy) <= 60
            x, y = res.setup.plane.forward(a["lon"], a["lat"])
            assert np.max(np.hypot(x - r.xy[:, 0], y - r.xy[:, 1])) < 10.0
    kml = (out / "plan.kml").read_text()
    for name, r in want.items():
        if len(r.xy):
            block = kml.split(f"<name>{name}</name>", 1)[1].split("</coordinates>", 1)[0]
            assert len(block.split("<coordinates>", 1)[1].split()) == len(r.xy)
            folder = kml.split(f"<name>{name} waypoints</name>", 1)[1].split("</Folder>", 1)[0]
            assert folder.count("<when>") == len(r.xy)  # a timed placemark per waypoint
    md = (out / "plan.md").read_text(encoding="utf-8")
    assert f"**{res.route_pos:.4f}**" in md and f"{res.plan.expected_pos:.4f}" in md
    # the routes cost little against the dense paths, judged by the planner's own expected POS
    assert res.route_pos <= res.plan.expected_pos + 0.002
    assert res.plan.expected_pos - res.route_pos < 0.02
    # waypoints.csv's degrees and minutes are its lon, lat
    import csv

    with open(out / "waypoints.csv", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            lo, la = pe.parse_degrees_minutes(row["position"])
            assert abs(lo - float(row["lon"])) < 1e-4 and abs(la - float(row["lat"])) < 1e-4


def test_the_route_score_of_straight_strips_is_their_swept_mass_and_a_cut_ring_sweeps_less():
    from tisearch.search.planner.detection import band_mass
    from tisearch.search.planner.route import route_swept_mass

    x = y = np.arange(-40e3, 40e3, 500.0) + 250.0
    p = np.full((y.size, x.size), 1.0 / (80e3 * 80e3))  # uniform: the swept mass is the swept area's
    W = 3e3
    strips = [np.array([[-30e3, v], [30e3, v]]) for v in np.arange(-9e3, 10e3, W)]
    # straight strips lose nothing to the cut; a ring cut to 6 waypoints (a regular pentagon) sweeps its
    # shorter perimeter, 5 sin(pi / 5) / pi of the circle's
    assert route_swept_mass(p, x, y, strips, W, 4) == pytest.approx(band_mass(p, x, y, strips, W), abs=1e-12)
    ring, _ = _circle(20e3, 2000)
    ratio = route_swept_mass(p, x, y, [ring], W, 6) / band_mass(p, x, y, [ring], W)
    assert ratio == pytest.approx(5 * np.sin(np.pi / 5) / np.pi, abs=0.02)


def test_the_route_is_flown_at_one_speed_no_faster_than_the_search_speed_in_the_dense_time():

    # hairpins and right angles: a least-squares corner lies outside the path and lengthens its legs
    corners = np.array([[0, 0], [20e3, 0], [20e3, 1e3], [0, 1e3], [0, 2e3], [20e3, 2e3], [20e3, 12e3]], float)
    xy, s = densify(corners, 250.0)
    rng = np.random.default_rng(1)
    xy = xy + rng.normal(0.0, 30.0, xy.shape)  # a wobbly drifted path
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    a = pl.AircraftPlan(label_xy=xy, xy=xy, t_s=s / 100.0, speed_ms=100.0, duration_s=s[-1] / 100.0)
    for cap in (5, 8, 12, 30):
        r = pl.simplify_plan(a, cap)
        legs = np.hypot(*np.diff(r.xy, axis=0).T)
        speed = legs / np.diff(r.t_s)
        assert np.all(speed <= 100.0 + 1e-6) and np.ptp(speed) < 1e-6  # one speed, at most the search speed
        np.testing.assert_allclose(r.xy[[0, -1]], xy[[0, -1]])
        np.testing.assert_allclose(r.t_s[[0, -1]], a.t_s[[0, -1]])  # on station as long as planned


def test_a_route_too_long_for_its_time_is_drawn_back_to_the_search_speed():
    from tisearch.search.planner.route import timed_waypoints

    # a route a little too long for its time is drawn back until the search speed flies it exactly
    kept = np.array([[0.0, 0.0], [10e3, 0.0], [20e3, 0.0]])
    V = kept + [[0.0, 0.0], [0.0, 2e3], [0.0, 0.0]]
    W, t = timed_waypoints(V, kept, 100.0, 100.0 + 20e3 / 100.0 * 1.01, 100.0)
    legs = np.hypot(*np.diff(W, axis=0).T)
    assert legs.sum() == pytest.approx(100.0 * (t[-1] - t[0]), rel=1e-6)
    assert 0.0 < W[1, 1] < 2e3 and t[0] == 100.0
    # one that fits keeps its waypoints and is flown at one speed
    W, t = timed_waypoints(V, kept, 0.0, 300.0, 100.0)
    np.testing.assert_allclose(W, V)
    np.testing.assert_allclose(np.hypot(*np.diff(W, axis=0).T) / np.diff(t), np.hypot(10e3, 2e3) / 150.0)


def test_a_path_over_empty_water_keeps_its_shape():
    """Density weights of zero (a track laid over the tails, where the density is nil) must not let one chord
    skip the whole path: the cut of a lawnmower over empty water stays within a fraction of its spacing."""
    from tisearch.search.planner.route import _cut, _density_weights, waypoint_indices

    legs = [[0.0, 3e3 * k] if k % 4 in (0, 3) else [40e3, 3e3 * k] for k in range(40)]
    dense, _ = densify(np.asarray(legs, float), 200.0)
    x = y = np.linspace(-10e3, 150e3, 81)
    p = np.zeros((81, 81))
    p[-1, -1] = 1.0  # all the mass far from the path
    w = _density_weights(dense, p, x, y)
    idx, _ = _cut(dense, 100, 25.0, None, 0.0, 0.0, w)
    assert len(idx) > 20  # the path's 40 corners and more, not its two ends
    assert max_deviation_m(dense, dense[idx]) < 0.5 * 3e3
    # no tolerance fits a budget smaller than the corners: the farthest-point cut, within the budget
    idx = waypoint_indices(dense, 12)
    assert 2 < len(idx) <= 12
