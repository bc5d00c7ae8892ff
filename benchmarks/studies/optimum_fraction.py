"""Strategies' fraction of the optimum over the whole search and of each day's own bound (issue 35).

    python benchmarks/studies/optimum_fraction.py SCENARIO [REALIZATIONS] [STRATEGIES]
    python benchmarks/studies/optimum_fraction.py demo 4 planner,lawnmower-matched,mdsmc

The strategies run through `tisearch run` (`jobs.run.run_one`, paired: the same targets) with the optimum
stored (`--optimum`). The optimum is the definite-range upper bound of the whole search: the linear
programme of the tracers' paths (`search.optimal.path_bound`) over each window's effort relative to the
water, placed anywhere. Each strategy's fraction of it is its final success over it; day by day, its
success gained in the window over its own day bound (`day_bound`: the share of its targets not found by
the window's start times `day_bound_posterior`, the most the day's effort can find of its posterior, the
tracers weighted by what its tracks missed, at sweep-width cells, in the drifting frame). A strategy name
`tracks:FILE` flies a plan's tracks.
"""

import argparse
import math
import tempfile
import time
from pathlib import Path

import _benchmarks  # noqa: F401
import numpy as np
from records import this_command, write_record

from tisearch import backend


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="demo")
    ap.add_argument("realizations", nargs="?", type=int, default=4)
    ap.add_argument("strategies", nargs="?", default="planner,lawnmower-matched,mdsmc", help="comma list")
    args = ap.parse_args()
    backend.init("cpu", "f32")
    from tisearch.config.scenario import load_scenario, with_overrides
    from tisearch.jobs.run import run_one
    from tisearch.outputs.report import bound_fractions, optimum_fractions, window_success

    sc = with_overrides(load_scenario(args.scenario), **{"ensemble.realizations": args.realizations})
    strategies = tuple(args.strategies.split(","))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        ds, _ = run_one(sc, Path(tmp), 0, strategies, log=lambda *a: None, show_progress=False, optimum=True)
        ds = ds.load()
    t_run = time.perf_counter() - t0
    opt = np.asarray(ds["optimal_pos"].values, np.float64)
    figures = {"run_with_bounds_s": t_run, "optimum_pos": float(opt[-1]),
               "tracers": int(ds["day_bound"].attrs.get("tracers", 0)),
               "steps_per_window": int(ds["optimal_pos"].attrs["steps_per_window"])}
    units = {"run_with_bounds_s": "s"}
    for d, v in enumerate(opt):
        figures[f"day{d}_optimum_cumulative"] = float(v)
        figures[f"day{d}_prior_effort_bound"] = float(ds["effort_bound"].values[d])
        figures[f"day{d}_target_drift_ms"] = float(ds["target_drift_speed"].values[d])
        units[f"day{d}_target_drift_ms"] = "m/s"
    print(f"{args.scenario}: optimum {opt[-1]:.4f} (by day {np.round(opt, 4).tolist()}), run with bounds "
          f"{t_run:.0f} s")
    whole = {r["strategy"]: r for r in optimum_fractions(ds)["rows"]}
    for r in bound_fractions(ds):
        k = r["strategy"]
        key = k.split(":")[0].replace("-", "_")
        w = window_success(ds, k)[:, -1]
        figures[f"{key}_success"], figures[f"{key}_success_se"] = float(w.mean()), float(w.std(ddof=1) / math.sqrt(
            w.size))
        figures[f"{key}_fraction_of_optimum"] = whole[k]["search_mean"]
        figures[f"{key}_fraction_of_optimum_se"] = whole[k]["search_sem"]
        for d, (m, e, b) in enumerate(zip(r["mean"], r["sem"], r["bound"], strict=True)):
            figures[f"{key}_day{d}_fraction_of_bound"] = float(m)
            figures[f"{key}_day{d}_fraction_of_bound_se"] = float(e)
            figures[f"{key}_day{d}_bound"] = float(b)
            figures[f"{key}_day{d}_posterior_bound"] = float(ds["day_bound_posterior"].values[
                [str(v) for v in ds["strategy"].values].index(k), d])
        days = ", ".join(f"{m:.3f} ({e:.3f}) of {b:.3f}" for m, e, b in zip(r["mean"], r["sem"], r["bound"],
                                                                             strict=True))
        print(f"  {k:20s} success {w.mean():.4f}, fraction of the optimum {whole[k]['search_mean']:.3f} "
              f"({whole[k]['search_sem']:.3f}); of the day's bound by day: {days}", flush=True)
    write_record("optimum_fraction", "studies", this_command(), figures, units,
                 notes=f"{args.scenario}, {args.realizations} paired realizations, every search day; optimum: the "
                       "definite-range upper bound of the whole search (linear programme of the tracers' paths, "
                       "effort relative to the water, placed anywhere); dayN_bound: the strategy's own day bound "
                       "(its share not yet found times dayN_posterior_bound, the tracers' posterior at sweep-width "
                       "cells, drifting frame); run_with_bounds_s: the "
                       "whole run_one, bounds and optimum included")


if __name__ == "__main__":
    main()
