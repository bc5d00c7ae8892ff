"""A forcing ensemble's spread: the containment area of its drifted tracers against each member's alone.

    python benchmarks/accuracy/forcing_spread.py [SCENARIO] [--days 1,3] [--levels 0.5,0.9] [--precision f64]

Drifts the scenario's splash tracers (Halton points, its leeway and diffusivity, as ``tisearch drift``
does) from the splash time for each of ``--days``: through the ensemble of its ``[[forcing]]`` (each
member's share through its own flow, :class:`tisearch.search.forcing.EnsembleDrifter`) and through
each member alone (every tracer). Prints and records, per horizon and level, the area (km2) of the
highest-density region (:class:`tisearch.search.containment.Cloud`) of each cloud, and the distance (km)
between the members' mean positions.
"""

import argparse

import _benchmarks  # noqa: F401
import numpy as np
from records import this_command, write_record

from tisearch import backend


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="demo-forcing")
    ap.add_argument("--days", default="1,3")
    ap.add_argument("--levels", default="0.5,0.9")
    ap.add_argument("--precision", default="f64")
    a = ap.parse_args()
    backend.init("cpu", a.precision)
    from tisearch.config.assemble import drift_forcing, prepare_drift
    from tisearch.config.scenario import load_scenario
    from tisearch.search.containment import Cloud
    from tisearch.search.drift import OUTSIDE, Particles, leeway_streams
    from tisearch.search.forcing import EnsembleDrifter
    from tisearch.search.seeding import halton_in_polygon

    sc = load_scenario(a.scenario)
    if not sc.forcing:
        raise SystemExit(f"{a.scenario}: no [[forcing]] to compare")
    days = [float(v) for v in a.days.split(",")]
    levels = [float(v) for v in a.levels.split(",")]
    t_splash = np.datetime64(sc.splash.time, "ns")
    until = t_splash + np.timedelta64(int(round(max(days) * 86400)), "s")
    plane, flow, splash, currents, _ = prepare_drift(sc, until, ensemble=True)
    _, _, leeway, jibe, members = drift_forcing(sc, plane, flow, currents, t_splash, until)
    xy = halton_in_polygon(splash, sc.drift.tracers)
    streams = leeway_streams(xy.shape[0], leeway, np.random.default_rng(sc.ensemble.seed))
    kw = {"diffusivity_m2s": sc.drift.diffusivity_m2s, "jibe_per_hour": jibe}
    clouds = {"ensemble": EnsembleDrifter(members, sc.drift.method, sc.drift.dt_s, sc.drift.tolerance_m, **kw)}
    for k, m in enumerate(members):  # a member alone: every tracer through its flow
        clouds[f"member{k}"] = EnsembleDrifter([m], sc.drift.method, sc.drift.dt_s, sc.drift.tolerance_m, **kw)
    figures, units = {}, {}
    print(f"{a.scenario}: {xy.shape[0]} tracers, {len(members)} members (weights "
          f"{', '.join(f'{m.weight:g}' for m in members)}), K = {sc.drift.diffusivity_m2s:g} m2/s, {a.precision}")
    for name, ens in clouds.items():
        p = Particles(xy[:, 0], xy[:, 1], **streams)
        member = ens.member_of(p.n)
        t = 0.0
        for d in days:
            ens.advance(p, member, t, d * 86400.0)
            t = d * 86400.0
            keep = p.state != OUTSIDE
            cloud = Cloud(np.stack([p.x[keep], p.y[keep]], axis=1).astype(np.float64))
            areas = [cloud.area_m2(q) / 1e6 for q in levels]
            for q, ar in zip(levels, areas, strict=True):
                key = f"{name}_day{d:g}_area{int(round(q * 100))}"
                figures[key], units[key] = ar, "km2"
            if name == "ensemble":
                means = [np.array([p.x[member == k].mean(), p.y[member == k].mean()]) for k in range(len(members))]
                sep = float(np.hypot(*(means[-1] - means[0]))) / 1e3
                figures[f"member_separation_day{d:g}"], units[f"member_separation_day{d:g}"] = sep, "km"
                extra = f", members' means {sep:.1f} km apart"
            else:
                extra = ""
            print(f"  {name:9s} day {d:g}: " + ", ".join(f"{int(round(q * 100))} % area {ar:9.0f} km2"
                                                       for q, ar in zip(levels, areas, strict=True)) + extra)
    write_record("forcing_spread", "accuracy", this_command(), figures, units,
                 notes=f"{a.scenario}: {xy.shape[0]} splash tracers drifted from the splash time, the ensemble of "
                       f"its {len(members)} [[forcing]] members and each member alone; HDR areas of the kernel "
                       f"density (tisearch.search.containment.Cloud), {a.precision}")


if __name__ == "__main__":
    main()
