"""``tisearch mixing``: the mesochronic map of a scenario's flow (the paper's Fig. 11)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tisearch import backend
from tisearch.ocean.plane import Grid
from tisearch.search.drift import OUTSIDE, Drifter, Particles
from tisearch.search.seeding import halton_in_polygon


def flow_map(flow, x0, y0, t1_s: float, t2_s: float, method="rk4", dt_s=3600.0):
    """Positions at t2 of the grid points (x0[j], y0[i]) started at t1; NaN where they left the currents."""
    xx, yy = np.meshgrid(x0, y0)
    p = Particles(xx.ravel(), yy.ravel())
    Drifter(flow, method, dt_s).advance(p, t1_s, t2_s)
    xT = np.where(p.state == OUTSIDE, np.nan, p.x).reshape(xx.shape).astype(np.float64)
    yT = np.where(p.state == OUTSIDE, np.nan, p.y).reshape(xx.shape).astype(np.float64)
    return xT, yT


def mixing_map(scenario, t_from, days: float, out_dir, points: int = 200, margin_km: float = 300.0,
               log=print) -> dict:
    """Write mixing.nc and mixing.png for the flow from ``t_from`` over ``days`` around the splash area."""
    from tisearch.config.assemble import prepare_drift
    from tisearch.errors import InputError
    from tisearch.ocean import mixing
    from tisearch.outputs.cf import write_netcdf

    t1 = np.datetime64(t_from, "ns")
    t2 = t1 + np.timedelta64(int(round(days * 86400)), "s")
    if days <= 0:
        raise InputError("--days", "days", "a positive number of days", got=days)
    plane, flow, splash, currents, t_splash = prepare_drift(scenario, t2)
    if t1 < t_splash:
        raise InputError("--from", "from", f"a time at or after the splash ({t_splash})", got=str(t1))
    s1 = float((t1 - t_splash) / np.timedelta64(1, "s"))
    s2 = float((t2 - t_splash) / np.timedelta64(1, "s"))
    b = splash.bounds
    m = margin_km * 1e3
    fb = flow.grid.bounds()
    bounds = (max(b[0] - m, fb[0]), max(b[1] - m, fb[1]), min(b[2] + m, fb[2]), min(b[3] + m, fb[3]))
    g = Grid.covering(bounds, points)
    xT, yT = flow_map(flow, g.x, g.y, s1, s2, scenario.drift.method, scenario.drift.dt_s)
    lon, lat = plane.lonlat_grid(g)
    ds = mixing.mixing_dataset(g.x, g.y, xT, yT, t1, t2, lon=lon, lat=lat,
                               attrs={"scenario": scenario.name, "crs_proj4": plane.proj4,
                                      "currents": currents.describe(),
                                      "backend": backend.current().label,
                                      "precision": backend.current().precision})
    # tracers from the splash, drifted to the end of the interval, drawn over the map
    xy = halton_in_polygon(splash, min(scenario.drift.tracers, 20000))
    tr = Particles(xy[:, 0], xy[:, 1])
    Drifter(flow, scenario.drift.method, scenario.drift.dt_s).advance(tr, 0.0, s2)
    keep = tr.state != OUTSIDE
    out_dir = Path(out_dir)
    nc = write_netcdf(ds, out_dir / "mixing.nc",
                      history=f"tisearch mixing {scenario.name} --from {t_from} --days {days:g}")
    png = out_dir / "mixing.png"
    mixing.plot_mixing(ds, png, tracers_xy=np.stack([tr.x[keep], tr.y[keep]], axis=1), polygons=[splash],
                       title=f"{scenario.name}: mesochronic map {str(t1)[:16]} + {days:g} d", lonlat=(lon, lat))
    cls = ds.mixing_class.values
    frac = {name: float(np.mean(cls == code)) for name, code in
            (("hyperbolic", mixing.HYPERBOLIC), ("elliptic", mixing.ELLIPTIC),
             ("reflecting", mixing.HYPERBOLIC_REFLECT))}
    log(f"mixing map {g.nx}x{g.ny}: {frac}; wrote {nc} and {png}")
    return {"nc": nc, "png": png, "fractions": frac}
