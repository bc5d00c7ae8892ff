"""``tisearch mixing``: the mesochronic map of a scenario's flow (the paper's Fig. 11).

With a forcing ensemble (``[[forcing]]``) every member's flow is mapped: mixing.nc keeps the heaviest member's
map as its main variables (what a reader of a one-flow map reads) and adds each member's class and the
members' weighted agreement on where the flow is hyperbolic, where the members' mixing can be trusted alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tisearch import backend
from tisearch.ocean.plane import Grid
from tisearch.search.drift import OUTSIDE, Drifter, Particles
from tisearch.search.forcing import heaviest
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
    plane, flow, splash, currents, t_splash = prepare_drift(scenario, t2, ensemble=True)
    if t1 < t_splash:
        raise InputError("--from", "from", f"a time at or after the splash ({t_splash})", got=str(t1))
    s1 = float((t1 - t_splash) / np.timedelta64(1, "s"))
    s2 = float((t2 - t_splash) / np.timedelta64(1, "s"))
    b = splash.bounds
    m = margin_km * 1e3
    fb = flow.grid.bounds()
    bounds = (max(b[0] - m, fb[0]), max(b[1] - m, fb[1]), min(b[2] + m, fb[2]), min(b[3] + m, fb[3]))
    g = Grid.covering(bounds, points)
    lon, lat = plane.lonlat_grid(g)
    attrs = {"scenario": scenario.name, "crs_proj4": plane.proj4, "currents": currents.describe(),
             "backend": backend.current().label, "precision": backend.current().precision}
    members = _member_flows(scenario, plane, flow, t_splash, t2)
    maps = [mixing.mixing_dataset(g.x, g.y, *flow_map(f, g.x, g.y, s1, s2, scenario.drift.method,
                                                      scenario.drift.dt_s), t1, t2, lon=lon, lat=lat, attrs=attrs)
            for f, _ in members]
    heavy = heaviest([w for _, w in members])  # the flow the search takes where it needs one
    flow = members[heavy][0]
    ds = maps[heavy] if len(maps) == 1 else with_members(maps, [w for _, w in members], heavy)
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
    if len(maps) > 1:
        log(f"mixing maps of {len(maps)} forcing members; hyperbolic agreement (weighted) "
            f"{float(np.nanmean(ds.hyperbolic_agreement.values)):.3f} on average, the map drawn is member {heavy}'s")
    log(f"mixing map {g.nx}x{g.ny}: {frac}; wrote {nc} and {png}")
    return {"nc": nc, "png": png, "fractions": frac}


def _member_flows(scenario, plane, flow, t_ref, t_end) -> list:
    """(flow, weight) of each flow the map is made of: the scenario's own, or each ``[[forcing]]`` member's
    current (scaled and offset as the search drifts it) on ``flow``'s plane rectangle and time base."""
    from tisearch.config.assemble import forcing_members

    if not scenario.forcing:
        return [(flow, 1.0)]
    return [(m.flow, float(m.weight)) for m in forcing_members(scenario, plane, flow, t_ref, t_end)]


def with_members(maps, weights, heavy: int):
    """The heaviest member's map ``maps[heavy]`` with every member's class (member, y, x) and the members'
    weighted agreement that a point is hyperbolic (y, x; 0 to 1, NaN where no member defines it).

    Parameters
    ----------
    maps : sequence of xarray.Dataset
        Each member's :func:`tisearch.ocean.mixing.mixing_dataset`, on one grid.
    weights : sequence of float
        The members' weights (> 0).
    heavy : int
        The member whose map is the main one.
    """
    from tisearch.ocean import mixing

    w = np.asarray(weights, np.float64)
    cls = np.stack([m.mixing_class.values for m in maps])
    defined = cls != mixing.UNDEFINED
    hyper = (cls == mixing.HYPERBOLIC) | (cls == mixing.HYPERBOLIC_REFLECT)
    wd = np.tensordot(w, defined, axes=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        agree = np.where(wd > 0, np.tensordot(w, hyper, axes=1) / wd, np.nan)
    cls_attrs = {k: v for k, v in maps[heavy].mixing_class.attrs.items()}
    cls_attrs["long_name"] = "mesochronic class of each forcing member's flow"
    ds = maps[heavy].assign(
        member_weight=(("member",), w, {"long_name": "weight of each forcing member", "units": "1"}),
        member_mixing_class=(("member", "y", "x"), cls, cls_attrs),
        hyperbolic_agreement=(("y", "x"), agree, {
            "long_name": "weighted fraction of the forcing members whose flow is mesohyperbolic there, "
                         "of those defined there", "units": "1", "valid_min": 0.0, "valid_max": 1.0}))
    ds = ds.assign_coords(member=("member", np.arange(w.size, dtype=np.int32), {"long_name": "forcing member"}))
    ds.attrs["heaviest_member"] = int(heavy)
    return ds
