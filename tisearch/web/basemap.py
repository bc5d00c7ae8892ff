"""The offline coastline: Natural Earth's land polygons (public domain), shipped as TopoJSON.

``static/basemap/land-50m.json`` is ``land-50m.json`` of the npm package ``world-atlas`` 2.0.2
(Natural Earth 4.1.0 land, 1:50m, quantized TopoJSON; the package's ISC licence is beside it).
The page asks for GeoJSON, decoded here once (`topology_to_geojson`), so no script of the page
needs a TopoJSON client.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

LAND_FILE = Path(__file__).parent / "static" / "basemap" / "land-50m.json"


def _arcs(topo: dict) -> list[list[tuple[float, float]]]:
    """The topology's arcs in degrees: delta-decoded and transformed when the topology is quantized."""
    tr = topo.get("transform")
    out = []
    for arc in topo["arcs"]:
        if tr is None:
            out.append([(float(p[0]), float(p[1])) for p in arc])
            continue
        (sx, sy), (tx, ty) = tr["scale"], tr["translate"]
        x = y = 0
        pts = []
        for p in arc:
            x += p[0]
            y += p[1]
            pts.append((x * sx + tx, y * sy + ty))
        out.append(pts)
    return out


def _ring(arcs, indices) -> list[list[float]]:
    """One ring from arc indices (``~i``: arc ``i`` reversed); each arc after the first drops its first point,
    which is the previous arc's last."""
    ring: list = []
    for i in indices:
        pts = arcs[i] if i >= 0 else arcs[~i][::-1]
        ring.extend(pts if not ring else pts[1:])
    return [[round(x, 5), round(y, 5)] for x, y in ring]


def _geometry(arcs, g: dict) -> dict | None:
    t = g["type"]
    if t == "Polygon":
        return {"type": "Polygon", "coordinates": [_ring(arcs, r) for r in g["arcs"]]}
    if t == "MultiPolygon":
        return {"type": "MultiPolygon", "coordinates": [[_ring(arcs, r) for r in p] for p in g["arcs"]]}
    if t == "LineString":
        return {"type": "LineString", "coordinates": _ring(arcs, g["arcs"])}
    if t == "MultiLineString":
        return {"type": "MultiLineString", "coordinates": [_ring(arcs, r) for r in g["arcs"]]}
    return None


def topology_to_geojson(topo: dict, name: str) -> dict:
    """The object ``name`` of a TopoJSON topology as a GeoJSON FeatureCollection (polygons and lines)."""
    arcs = _arcs(topo)
    obj = topo["objects"][name]
    geoms = obj["geometries"] if obj["type"] == "GeometryCollection" else [obj]
    feats = []
    for g in geoms:
        geom = _geometry(arcs, g)
        if geom is not None:
            feats.append({"type": "Feature", "properties": g.get("properties", {}), "geometry": geom})
    return {"type": "FeatureCollection", "features": feats}


@functools.lru_cache(maxsize=1)
def land_geojson_bytes() -> bytes:
    """The shipped land polygons as GeoJSON text (decoded once per process)."""
    topo = json.loads(LAND_FILE.read_text())
    return json.dumps(topology_to_geojson(topo, "land"), separators=(",", ":")).encode()


#: the first view's coastline: vertices within about a pixel of the map's opening zoom (0.05 degrees, some
#: 5 km), islands smaller than two of them left out (benchmarks/speed/bench_web.py times the page)
LOW_TOLERANCE_DEG = 0.05
LOW_DECIMALS = 3  # about 100 m: far below the simplification


@functools.lru_cache(maxsize=1)
def land_low_geojson_bytes() -> bytes:
    """The shipped land polygons simplified for a view of the whole search region (Douglas-Peucker within
    `LOW_TOLERANCE_DEG`, topology kept, polygons under (2 x tolerance)^2 dropped), as GeoJSON text; the
    page loads the full polygons (`land_geojson_bytes`) once the map is zoomed in."""
    from shapely.geometry import MultiPolygon, Polygon, shape

    tol = LOW_TOLERANCE_DEG
    feats = []
    for f in json.loads(land_geojson_bytes())["features"]:
        geom = shape(f["geometry"]).simplify(tol, preserve_topology=True)
        parts = [p for p in (geom.geoms if isinstance(geom, MultiPolygon) else [geom])
                 if isinstance(p, Polygon) and p.area > (2 * tol) ** 2]
        if not parts:
            continue

        def ring(r):
            return [[round(x, LOW_DECIMALS), round(y, LOW_DECIMALS)] for x, y in r.coords]

        coords = [[ring(p.exterior)] + [ring(r) for r in p.interiors] for p in parts]
        feats.append({"type": "Feature", "properties": f.get("properties", {}),
                      "geometry": {"type": "MultiPolygon", "coordinates": coords}})
    return json.dumps({"type": "FeatureCollection", "features": feats}, separators=(",", ":")).encode()
