"""What the page loads first: the coastline simplified for the opening view, and answers gzip-compressed."""

from __future__ import annotations

import gzip
import json

import pytest

pytest.importorskip("flask")

from tisearch.web import basemap  # noqa: E402
from tisearch.web.app import GZIP_MIN_BYTES, create_app  # noqa: E402


class _NoJobs:
    def shutdown(self):
        pass


@pytest.fixture()
def client(tmp_path):
    return create_app(tmp_path / "cases", runner=_NoJobs()).test_client()


def _largest(geojson: bytes):
    from shapely.geometry import shape

    land = shape(json.loads(geojson)["features"][0]["geometry"])
    return max(land.geoms, key=lambda p: p.area)


def test_the_first_views_coastline_lies_within_its_tolerance_of_the_full_one():
    full, low = _largest(basemap.land_geojson_bytes()), _largest(basemap.land_low_geojson_bytes())
    tol = basemap.LOW_TOLERANCE_DEG
    assert len(low.exterior.coords) < 0.5 * len(full.exterior.coords)
    # Douglas-Peucker keeps every point of the full ring within the tolerance of the simplified one, and the
    # simplified ring's vertices are the full ring's (rounded to LOW_DECIMALS)
    assert full.exterior.hausdorff_distance(low.exterior) <= tol + 10.0 ** -basemap.LOW_DECIMALS
    assert abs(low.area - full.area) / full.area < 0.01
    assert len(basemap.land_low_geojson_bytes()) < 0.4 * len(basemap.land_geojson_bytes())


def test_the_first_views_coastline_keeps_the_coasts_the_page_opens_on():
    from shapely.geometry import Point, shape

    land = shape(json.loads(basemap.land_low_geojson_bytes())["features"][0]["geometry"])
    assert land.contains(Point(116.0, -31.9)) and not land.contains(Point(100.0, -30.0))  # Perth; the ocean
    assert land.contains(Point(2.35, 48.85))  # Paris


@pytest.mark.parametrize("path", ["/api/basemap/land-low.geojson", "/api/basemap/land.geojson", "/",
                                  "/static/app.js", "/static/vendor/leaflet/leaflet.js", "/api/scenarios"])
def test_answers_go_gzip_compressed_to_a_client_that_takes_it(client, path):
    plain = client.get(path)
    assert plain.status_code == 200 and "Content-Encoding" not in plain.headers
    packed = client.get(path, headers={"Accept-Encoding": "gzip, deflate"})
    assert packed.status_code == 200 and packed.mimetype == plain.mimetype
    if len(plain.data) < GZIP_MIN_BYTES:
        assert "Content-Encoding" not in packed.headers
        return
    assert packed.headers["Content-Encoding"] == "gzip" and "Accept-Encoding" in packed.headers["Vary"]
    assert gzip.decompress(packed.data) == plain.data
    assert len(packed.data) < len(plain.data)


def test_images_and_errors_are_not_compressed(client):
    r = client.get("/static/vendor/leaflet/images/layers.png", headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200 and "Content-Encoding" not in r.headers and r.data[:4] == b"\x89PNG"
    r = client.get("/api/cases/nope", headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 404 and "Content-Encoding" not in r.headers and "error" in r.json
