"""``tisearch plan``'s products: the Search Action Plan, the briefing sheets and the GeoTIFF.

One plan of the demo's first window is made and written once for the module; the tests read
what it wrote and check it against the plan object.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

pytestmark = pytest.mark.slow

_DM = r"\d{2}°\d{2}\.\d{3}'[NS] \d{3}°\d{2}\.\d{3}'[EW]"


@pytest.fixture(scope="module")
def written(tmp_path_factory, cpu_f32_module):
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import plan_window, write_plan

    res = plan_window(load_scenario("demo"), log=lambda *a: None)
    out = tmp_path_factory.mktemp("plan")
    paths = write_plan(res, out)
    from tisearch.jobs.plan import _aircraft_dicts

    return res, out, paths, _aircraft_dicts(res)


def _table(md: str, heading: str) -> list[list[str]]:
    """The rows (cells) of the first table after a ``## heading`` line."""
    part = md.split(heading, 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in part.splitlines() if ln.startswith("|")]
    return [[c.strip() for c in r.strip("|").split("|")] for r in rows[2:]]


def test_sap_has_every_unit_with_its_csp_the_route_start(written):
    from tisearch.outputs.plan_export import degrees_minutes

    res, out, _, aircraft = written
    md = (out / "sap.md").read_text()
    for part in ("(a) Situation", "(b) Search areas", "(c) Execution", "(d) Co-ordination", "(e) Communications",
                 "(f) Reports"):
        assert f"## {part}" in md
    rows = {r[0]: r for r in _table(md, "## (c) Execution")}
    assert set(rows) == {d["name"] for d in aircraft}
    for d, route in zip(aircraft, res.routes, strict=True):
        csp = rows[d["name"]][4]
        assert csp == degrees_minutes(d["lon"][0], d["lat"][0])
        # and it is the plane route's first vertex, within the minutes' rounding (0.001' < 2 m)
        from tisearch.outputs.plan_export import parse_degrees_minutes

        x, y = res.setup.plane.forward(*parse_degrees_minutes(csp))
        assert np.hypot(x - route.xy[0, 0], y - route.xy[0, 1]) < 3.0
        assert rows[d["name"]][6].startswith(f"{res.plan.sweep_width_m:.0f},")


def test_sap_corner_points_are_the_area_polygons_and_hold_the_routes(written):
    import shapely

    from tisearch.outputs.plan_export import degrees_minutes, parse_degrees_minutes
    from tisearch.outputs.sap import search_areas

    res, out, _, aircraft = written
    rows = _table((out / "sap.md").read_text(), "## (b) Search areas")
    areas = search_areas(res, aircraft)
    assert [r[0] for r in rows] == [a["name"] for a in areas] and len(areas) == len(res.routes)
    plane = res.setup.plane
    for r, a, route in zip(rows, areas, res.routes, strict=True):
        corners = re.findall(_DM, r[4])
        assert corners == [degrees_minutes(lo, la) for lo, la in a["corners"]]
        # the corners read back are the plane polygon's (a rectangle: its area as printed)
        xy = np.array([plane.forward(*parse_degrees_minutes(c)) for c in corners])
        poly = np.asarray(a["polygon"].exterior.coords)[:4]
        assert np.abs(xy - poly).max() < 3.0
        assert shapely.Polygon(xy).area / 1e6 == pytest.approx(float(r[2]), abs=1.0)
        # every waypoint lies inside its area, at least half the track spacing from its edge
        inner = a["polygon"].buffer(-0.5 * res.plan.sweep_width_m + 1.0)
        assert shapely.contains_xy(inner, route.xy[:, 0], route.xy[:, 1]).all()


def test_briefing_sheet_per_aircraft_is_an_a4_page(written):
    from PIL import Image

    from tisearch.outputs.briefing import DPI, PAGE_IN

    res, out, paths, aircraft = written
    names = {p.name for p in paths}
    for d in aircraft:
        png, pdf = out / f"briefing-{d['name']}.png", out / f"briefing-{d['name']}.pdf"
        assert png.name in names and pdf.name in names
        with Image.open(png) as im:
            assert im.size == (round(PAGE_IN[0] * DPI), round(PAGE_IN[1] * DPI))
            assert im.size[1] / im.size[0] == pytest.approx(2 ** 0.5, rel=0.01)  # A-series page
            px = np.asarray(im.convert("L"))
        assert (px < 128).mean() > 0.01  # something is drawn on it
        head = pdf.read_bytes()
        assert head.startswith(b"%PDF")
        box = re.search(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", head)
        assert box is not None
        assert (float(box[1]), float(box[2])) == pytest.approx((595.0, 842.0), abs=1.5)  # A4 in points


def test_briefing_waypoint_table_reads_back_as_the_route():
    """The sheet's waypoint rows give each sampled waypoint's number, time and position (to the 0.001' the
    text holds), in aligned columns, the first and the last always."""
    from tisearch.outputs.briefing import sample_indices, waypoint_table
    from tisearch.outputs.plan_export import parse_degrees_minutes

    rng = np.random.default_rng(3)
    n = 57
    route = {"lon": rng.uniform(-179.0, 179.0, n), "lat": rng.uniform(-60.0, 60.0, n),
             "time": np.datetime64("2014-03-28T14:00:00") + np.sort(rng.integers(0, 20000, n)).astype("timedelta64[s]")}
    idx = sample_indices(n)
    head, rule, *rows = waypoint_table(route, idx).splitlines()
    assert head.split()[:3] == ["seq", "time", "(UTC)"] and set(rule) == {"-"}
    assert [int(r.split()[0]) for r in rows] == list(idx) and idx[0] == 0 and idx[-1] == n - 1
    assert len({len(r) for r in rows}) == 1  # one width: the columns line up in a fixed-width font
    for i, r in zip(idx, rows, strict=True):
        seq, hms, lat, lon = r.split()
        assert hms == str(route["time"][i])[11:19]
        got_lon, got_lat = parse_degrees_minutes(f"{lat} {lon}")
        assert got_lat == pytest.approx(route["lat"][i], abs=0.001 / 60 + 1e-9)
        assert got_lon == pytest.approx(route["lon"][i], abs=0.001 / 60 + 1e-9)


def test_geotiff_is_the_plan_grid_georeferenced_north_up(written):
    import pyproj
    import rasterio

    res, out, _, _ = written
    g, plane = res.setup.grid, res.setup.plane
    with rasterio.open(out / "probability.tif") as r:
        assert r.crs is not None and r.count == 1 and r.dtypes[0] == "float32"
        assert (r.width, r.height) == (g.nx, g.ny)
        band = r.read(1)
        nodata = r.nodata
        to_ll = pyproj.Transformer.from_crs(pyproj.CRS.from_wkt(r.crs.to_wkt()), "EPSG:4326", always_xy=True)
        for j, i in ((0, 0), (g.ny - 1, g.nx - 1), (g.ny // 3, 2 * g.nx // 3)):
            row = g.ny - 1 - j  # north up: the plane grid's last row is the file's first
            x, y = r.xy(row, i)  # the pixel's centre
            assert (x, y) == pytest.approx((g.x[i], g.y[j]), abs=1e-6)
            lon, lat = to_ll.transform(x, y)
            want = plane.inverse(g.x[i], g.y[j])
            assert (lon, lat) == pytest.approx((float(want[0]), float(want[1])), abs=1e-7)
    land = np.flipud(np.asarray(res.land, bool))
    assert np.array_equal(band == nodata, land)
    mass = res.prior * g.cell_area
    assert band[~land].astype(float).sum() == pytest.approx(float(mass.sum()), rel=1e-5)
    # orientation: the mass of the grid's northern half is in the file's top rows
    north = float(mass[g.ny // 2:].sum())
    top = band[: g.ny - g.ny // 2]
    assert float(top[top != nodata].sum()) == pytest.approx(north, rel=1e-5, abs=1e-9)


def test_geotiff_writer_puts_northern_mass_in_the_top_rows(tmp_path):
    import rasterio

    from tisearch.outputs.geotiff import write_probability_tif

    ny, nx = 6, 4
    mass = np.zeros((ny, nx))
    mass[-1, 1] = 0.75  # the northernmost row of the plane grid (largest y)
    mass[0, 2] = 0.25
    land = np.zeros((ny, nx), bool)
    land[2, 3] = True
    write_probability_tif(tmp_path / "p.tif", 1000.0, -3000.0, 500.0, mass, "EPSG:3857", land=land)
    with rasterio.open(tmp_path / "p.tif") as r:
        b = r.read(1)
        assert r.crs.to_epsg() == 3857
        assert b[0, 1] == pytest.approx(0.75) and b[-1, 2] == pytest.approx(0.25)
        assert b[ny - 1 - 2, 3] == r.nodata
        assert r.xy(0, 0) == pytest.approx((1250.0, -3000.0 + ny * 500.0 - 250.0))
        assert r.bounds.bottom == pytest.approx(-3000.0) and r.bounds.top == pytest.approx(0.0)


def test_plan_md_lists_the_products(written):
    _, out, paths, _ = written
    md = (out / "plan.md").read_text()
    for p in paths:
        assert p.exists()
        assert f"- `{p.name}`" in md


@pytest.mark.parametrize("xy", [[[0.0, 0.0], [40e3, 0.0]], [[0.0, 0.0], [20e3, 1e-3], [40e3, 0.0]],
                                [[0.0, 0.0], [10e3, 10e3], [20e3, 20e3], [30e3, 30e3]]])
def test_a_straight_routes_search_area_is_its_swept_rectangle(xy):
    """A straight route's smallest rectangle is a segment: its search area is the segment grown by W/2 on every
    side, a rectangle of (length + W) x W."""
    from types import SimpleNamespace

    from tisearch.ocean.plane import Plane
    from tisearch.outputs.sap import search_areas

    W = 3000.0
    xy = np.asarray(xy, float)
    res = SimpleNamespace(setup=SimpleNamespace(plane=Plane(98.0, -30.0)), plan=SimpleNamespace(sweep_width_m=W),
                          routes=[SimpleNamespace(xy=xy)])
    (a,) = search_areas(res, [{"name": "aircraft-1"}])
    length = float(np.hypot(*(xy[-1] - xy[0])))
    assert a["corners"].shape == (4, 2)
    assert a["area_km2"] == pytest.approx((length + W) * W / 1e6, rel=1e-6)
