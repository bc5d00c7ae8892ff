"""Checks of a scenario against the currents it meets: faults only visible once both are known.

The schema (:mod:`tisearch.config.scenario`) checks each value alone; these need the plane,
the land mask and the search domain built by :func:`tisearch.config.assemble.build_setup`.
"""

from __future__ import annotations

import numpy as np
import shapely

from tisearch.errors import InputError


def water_fraction(flow, geom) -> float:
    """Fraction of ``geom`` (plane metres) over water cells of the flow's land mask, in [0, 1].

    Measured on the flow grid's cell centres inside the polygon (its representative point when
    it is smaller than a cell); a centre outside the grid counts as land.
    """
    g = flow.grid
    x0, y0, x1, y1 = geom.bounds
    i0, i1 = int(np.floor((x0 - g.x0) / g.dx)), int(np.ceil((x1 - g.x0) / g.dx))
    j0, j1 = int(np.floor((y0 - g.y0) / g.dx)), int(np.ceil((y1 - g.y0) / g.dx))
    xs = g.x0 + (np.arange(i0, i1 + 1) + 0.5) * g.dx
    ys = g.y0 + (np.arange(j0, j1 + 1) + 0.5) * g.dx
    X, Y = np.meshgrid(xs, ys)
    inside = shapely.contains_xy(geom, X, Y)
    if not inside.any():
        p = geom.representative_point()
        X, Y, inside = np.array([[p.x]]), np.array([[p.y]]), np.array([[True]])
    i = np.floor((X[inside] - g.x0) / g.dx).astype(int)
    j = np.floor((Y[inside] - g.y0) / g.dx).astype(int)
    ok = (i >= 0) & (i < g.nx) & (j >= 0) & (j < g.ny)
    land = np.asarray(flow.land)
    wet = np.zeros(i.size, bool)
    wet[ok] = land[j[ok], i[ok]] == 0
    return float(wet.mean())


def check_against_currents(setup, scenario) -> None:
    """Raise :class:`InputError` for a scenario the currents make impossible.

    A splash polygon (or a day's reported area) wholly on land or off the currents; a sensor
    radius that does not fit the search domain.
    """
    file = scenario.path
    if water_fraction(setup.flow, setup.splash) == 0.0:
        raise InputError(file, "splash.polygon", "a splash polygon at least partly over water",
                         got="a polygon wholly on the currents' land (or fill) cells")
    for day, geom in sorted(setup.reported.items()):
        if geom is not None and not geom.is_empty and water_fraction(setup.flow, geom) == 0.0:
            raise InputError(file, "reported_areas", "reported areas at least partly over water",
                             got=f"the area of search day {day + 1} wholly on land")
    side = min(setup.grid.width, setup.grid.height)
    if 2.0 * setup.radius_m >= side:
        raise InputError(file, "sensor.radius_m", f"a detection radius well inside the search domain "
                         f"({setup.grid.width / 1e3:.0f} km x {setup.grid.height / 1e3:.0f} km)",
                         got=f"{setup.radius_m:g} m")
