"""First-day success of strategies as a fraction of the bound (issue 10).

    python benchmarks/studies/first_day_bound.py SCENARIO [REALIZATIONS] [STRATEGIES] [DELAY_DAYS]
    python benchmarks/studies/first_day_bound.py mh370-area-a 4 mdsmc,lawnmower-matched,planner

The scenario is cut to its first search day; the engine runs the strategies (paired: the same
targets) and prints each one's success at the end of the window, its standard error over the
realizations, and that divided by the bound: the probability in the densest region of the day's
effort area (aircraft x speed x window x sweep width) of the density at the window's start. The
planner's plan time, expected POS, fraction and transit (share of the flight) are printed as it plans.

    python benchmarks/studies/first_day_bound.py mh370-area-b 2 planner 0 --tracers 25000,100000,400000

``--tracers``: the bound of the window-start tracers at sweep-width cells for those tracer counts, bracketed
(``search.optimal.top_area_bracket``: the sample's densest cells err high, cells chosen on one half judged on
the other err low), and each strategy's success over both: how far the sampled bound is from converged.
"""

import argparse
import time

import _benchmarks  # noqa: F401
import numpy as np
from records import this_command, write_record

from tisearch import backend


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="mh370-area-a")
    ap.add_argument("realizations", nargs="?", type=int, default=4)
    ap.add_argument("strategies", nargs="?", default="mdsmc,lawnmower-matched,planner", help="comma list")
    ap.add_argument("delay_days", nargs="?", type=int, default=0)
    ap.add_argument("--tracers", default="", help="comma list of tracer counts for the bracketed tracer bound")
    args = ap.parse_args()
    backend.init("cpu", "f32")
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario, with_overrides
    from tisearch.search import planner as pl
    from tisearch.search.engine import Simulation
    from tisearch.search.sensor import sweep_width_detection
    from tisearch.search.strategies import planner as sp

    name, n_real, delay = args.scenario, args.realizations, args.delay_days
    strategies = tuple(args.strategies.split(","))
    figures, units = {}, {}
    plans = []

    orig = sp.Planner.plan

    def plan(self, window, view):
        t0 = time.perf_counter()
        out = orig(self, window, view)
        p = self.last_plan
        # transit: label-path legs longer than 1.2 sweep widths (a ring's vertices are far closer), of the flight
        legs = [np.hypot(*np.diff(a.label_xy, axis=0).T) for a in p.aircraft if len(a.label_xy) > 1]
        transit = sum(float(s[s > 1.2 * p.sweep_width_m].sum()) for s in legs) / p.info["flight_m"]
        print(f"  planner: plan {time.perf_counter() - t0:.1f} s, expected POS {p.expected_pos:.4f}, bound "
              f"{p.bound:.4f}, fraction {p.fraction_of_bound:.3f} ({p.info['method']}), transit {transit:.3f} "
              "of the flight", flush=True)
        plans.append((time.perf_counter() - t0, p, transit))
        return out

    sp.Planner.plan = plan
    sp.Planner.judged = True  # expected POS by the detection model, as the plan command gives it
    sc = load_scenario(name)
    d0 = sc.search.days[0]
    sc = with_overrides(sc, **{"search.days": [d0], "search.aircraft": [sc.search.aircraft[0]],
                               "ensemble.realizations": n_real, "search.delays_days": [delay],
                               "reported_areas": [r for r in sc.reported_areas if r.day == d0]})
    setup, _ = build_setup(sc, delay_days=delay, strategies=strategies)
    t0 = time.perf_counter()
    out = Simulation(setup).run()
    w = setup.windows[0]
    W = sweep_width_detection(setup.radius_m, setup.speed_ms, setup.t_detect_s)
    bound = pl.effort_bound(out["day_density"][0].astype(float), setup.grid.cell_area,
                            w.aircraft * setup.speed_ms * w.duration_s * W)
    print(f"{name} (delay {delay} d) first day, {n_real} realizations, bound {bound:.4f}, "
          f"{time.perf_counter() - t0:.0f} s")
    figures["bound"] = bound
    for k, det in out["det_abs"].items():
        s = np.mean(det <= w.end_s + 1e-6, axis=1)
        f = s / bound
        n = np.sqrt(s.size)
        print(f"  {k:20s} success {s.mean():.4f} ({s.std(ddof=1) / n:.4f})  fraction of the bound "
              f"{f.mean():.3f} ({f.std(ddof=1) / n:.3f})", flush=True)
        key = k.replace("-", "_")
        figures[f"{key}_success"], figures[f"{key}_success_se"] = s.mean(), s.std(ddof=1) / n
        figures[f"{key}_fraction_of_bound"], figures[f"{key}_fraction_of_bound_se"] = f.mean(), f.std(ddof=1) / n
    for n in (int(v) for v in args.tracers.split(",") if v):
        from tisearch.search.optimal import top_area_bracket

        sim = Simulation(build_setup(with_overrides(sc, **{"drift.tracers": n}), delay_days=delay,
                                     strategies=strategies)[0])
        tr = sim.initial_tracers()
        sim.drift_tracers(tr, 0.0, w.start_s)
        area = w.aircraft * setup.speed_ms * w.duration_s * W
        up, low = top_area_bracket(np.asarray(tr.x, np.float64), np.asarray(tr.y, np.float64), area, W)
        figures[f"tracers{n}_bound_upper"], figures[f"tracers{n}_bound_lower"] = up, low
        text = []
        for k, det in out["det_abs"].items():
            s = float(np.mean(det <= w.end_s + 1e-6))
            key = k.replace("-", "_")
            figures[f"{key}_tracers{n}_fraction_upper"], figures[f"{key}_tracers{n}_fraction_lower"] = s / up, s / low
            text.append(f"{k} {s / up:.3f}-{s / low:.3f}")
        print(f"  {n} tracers at sweep-width cells: bound {low:.4f} to {up:.4f}; fraction {', '.join(text)}",
              flush=True)
    if plans:
        figures["planner_plans"] = len(plans)
        figures["planner_plan_s"], units["planner_plan_s"] = sum(t for t, _, _ in plans), "s"
        _, p, transit = plans[-1]
        figures["planner_expected_pos"], figures["planner_plan_fraction"] = p.expected_pos, p.fraction_of_bound
        figures["planner_method"], figures["planner_transit"] = p.info["method"], transit
    write_record("first_day_bound", "studies", this_command(), figures, units,
                 notes=f"{name} (delay {delay} d) first search day, {n_real} paired realizations; success at the "
                       "window's end (fraction), bound: the mass of the densest effort area at the window's start; "
                       "planner_*: its plans' total time and the last plan's figures; tracersN_*: the window-start "
                       "tracers' densest effort area at sweep-width cells, N tracers, upper (their own densest "
                       "cells) and lower (cells of one half judged on the other) estimates")


if __name__ == "__main__":
    main()
