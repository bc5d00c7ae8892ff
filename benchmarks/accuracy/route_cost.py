"""What capping each aircraft's route at N waypoints costs in expected POS (issue 35), scenario by scenario.

    python benchmarks/accuracy/route_cost.py [--scenarios A,B,...] [--waypoints 50,100,200]

Each scenario's first window is planned once as ``tisearch plan`` plans it; then for each budget N the
routes (`tisearch.jobs.plan.plan_routes`: waypoints chosen on the label path, fitted to the drifted one,
judged as flown) and, beside them, Douglas-Peucker cuts of the ground path judged on the label path at the
kept vertices. Figures per scenario and N: the dense paths' expected POS, the routes', the cost in POS
points, the largest distance (m) of a dense vertex from its route, the most waypoints of an aircraft, the
route step's time (s, cutting and judging), and the Douglas-Peucker cost and time (the step as it was,
timed under the same load). Goal: under 1 point at N = 100 on A, B and P.
"""

import argparse
import time

import _benchmarks  # noqa: F401
import numpy as np
from records import this_command, write_record

from tisearch import backend

SCENARIOS = "mh370-area-a,mh370-area-a-bases,mh370-area-b,mh370-area-p"


def douglas_peucker_pos(res, n: int) -> float:
    """The routes as top-down Douglas-Peucker cuts of the ground paths, each kept vertex's label point joined
    straight: their expected POS."""
    from tisearch.search import planner as pl
    from tisearch.search.planner.endurance import aligned_label
    from tisearch.search.strategies.planner import plan_sensors

    routes = []
    for a in res.plan.aircraft:
        if len(a.xy) == 0:
            routes.append(a)
            continue
        idx = pl.simplify_indices(a.xy, n)
        routes.append(pl.AircraftPlan(label_xy=aligned_label(a)[idx], xy=a.xy[idx], t_s=a.t_s[idx],
                                      speed_ms=a.speed_ms, duration_s=a.duration_s))
    g = res.setup.grid
    return pl.expected_pos(res.prior, g.x, g.y, routes, res.setup.radius_m, res.setup.t_detect_s, res.samples,
                           plan_sensors(res.setup, len(routes)))[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=SCENARIOS)
    ap.add_argument("--waypoints", default="50,100,200", help="route budgets, comma separated")
    args = ap.parse_args()
    budgets = [int(v) for v in args.waypoints.split(",")]
    backend.init("cpu", "f32")
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import plan_routes, plan_window
    from tisearch.search.planner.route import max_deviation_m

    figures, units = {}, {}
    for name in args.scenarios.split(","):
        res = plan_window(load_scenario(name), log=print, max_waypoints=budgets[0])
        key = name.replace("-", "_")
        dense = res.plan.expected_pos
        figures[f"{key}_dense_pos"] = dense
        figures[f"{key}_plan_s"] = res.runtime_s
        units[f"{key}_plan_s"] = "s"
        for n in budgets:
            t0 = time.perf_counter()
            routes, pos = plan_routes(res, n)
            dt = time.perf_counter() - t0
            dev = max((max_deviation_m(a.xy, r.xy) for a, r in zip(res.plan.aircraft, routes, strict=True)
                       if len(a.xy)), default=0.0)
            t0 = time.perf_counter()
            dp = douglas_peucker_pos(res, n)
            dp_s = time.perf_counter() - t0
            k = f"{key}_{n}"
            figures.update({f"{k}_route_pos": pos, f"{k}_cost_points": 100.0 * (dense - pos),
                            f"{k}_max_deviation_m": dev, f"{k}_waypoints": max(len(r.xy) for r in routes),
                            f"{k}_route_s": dt, f"{k}_douglas_peucker_cost_points": 100.0 * (dense - dp),
                            f"{k}_douglas_peucker_s": dp_s})
            units.update({f"{k}_cost_points": "POS points", f"{k}_max_deviation_m": "m", f"{k}_route_s": "s",
                          f"{k}_douglas_peucker_cost_points": "POS points", f"{k}_douglas_peucker_s": "s"})
            print(f"{name}: {n} waypoints: POS {dense:.4f} dense, {pos:.4f} routes ({100 * (dense - pos):.2f} "
                  f"points; Douglas-Peucker {100 * (dense - dp):.2f}), largest deviation {dev:.0f} m, "
                  f"{dt:.2f} s (Douglas-Peucker {dp_s:.2f} s)")
    goal = all(figures.get(f"{s.replace('-', '_')}_100_cost_points", np.inf) < 1.0 for s in args.scenarios.split(",")
               if s.startswith("mh370"))
    figures["goal_under_1_point_at_100"] = bool(goal) if 100 in budgets else None
    print(write_record("route_cost", "accuracy", this_command(), figures, units,
                       notes="first window of each scenario; routes of at most N waypoints per aircraft against "
                             "the dense planned paths, both judged by the planner's expected POS on the tracers"))


if __name__ == "__main__":
    main()
