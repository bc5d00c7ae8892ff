"""Strategies' fraction of the optimum over the whole search and of each day's own bound (issue 35).

    python benchmarks/studies/optimum_fraction.py SCENARIO [REALIZATIONS] [STRATEGIES]
    python benchmarks/studies/optimum_fraction.py demo 4 planner,lawnmower-matched,mdsmc

    python benchmarks/studies/optimum_fraction.py mh370-area-b 2 planner --sizes 12500,25000 --steps 1,6

The strategies run through `tisearch run` (`jobs.run.run_one`, paired: the same targets) with the optimum
stored (`--optimum`). The optimum is the definite-range optimum of the whole search: the linear programme of
the tracers' paths over each window's effort relative to the water, placed anywhere, bracketed over disjoint
tracer sets (`search.optimal.path_bracket`): the upper estimate (the sets' mean value) and the lower one (each
set's coverage judged on the other tracers). Each strategy's fraction of each is its success by a day's end
over it; `--sizes` also records the bracket at those tracers a set (its convergence in N), for each of
`--steps` steps a window. Day by day, its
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
    ap.add_argument("--sizes", default="", help="comma list of tracers a set for the bracket's convergence")
    ap.add_argument("--steps", default="", help="comma list of steps a window for --sizes (default: the run's)")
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
    res = optimum_fractions(ds)
    opt, low = res["search_optimum"], res["search_optimum_lower"]
    attrs = ds["optimal_pos"].attrs
    figures = {"run_with_bounds_s": t_run, "optimum_upper": float(opt[-1]),
               "optimum_upper_se": float(res["search_optimum_se"][-1]), "optimum_lower": float(low[-1]),
               "optimum_lower_se": float(res["search_optimum_lower_se"][-1]),
               "tracers": int(ds["day_bound"].attrs.get("tracers", 0)), "optimum_sets": int(attrs["sets"]),
               "optimum_tracers_per_set": int(attrs["tracers_per_set"]),
               "steps_per_window": int(attrs["steps_per_window"])}
    units = {"run_with_bounds_s": "s"}
    for d, v in enumerate(opt):
        figures[f"day{d}_optimum_upper_cumulative"] = float(v)
        figures[f"day{d}_optimum_upper_se"] = float(res["search_optimum_se"][d])
        figures[f"day{d}_optimum_lower_cumulative"] = float(low[d])
        figures[f"day{d}_optimum_lower_se"] = float(res["search_optimum_lower_se"][d])
        figures[f"day{d}_prior_effort_bound"] = float(ds["effort_bound"].values[d])
        figures[f"day{d}_target_drift_ms"] = float(ds["target_drift_speed"].values[d])
        units[f"day{d}_target_drift_ms"] = "m/s"
    print(f"{args.scenario}: optimum between {low[-1]:.4f} and {opt[-1]:.4f} (by day: lower "
          f"{np.round(low, 4).tolist()}, upper {np.round(opt, 4).tolist()}; {attrs['sets']} sets of "
          f"{attrs['tracers_per_set']} tracers), run with bounds {t_run:.0f} s")
    whole = {r["strategy"]: r for r in res["rows"]}
    for r in bound_fractions(ds):
        k = r["strategy"]
        key = k.split(":")[0].replace("-", "_")
        w = window_success(ds, k)[:, -1]
        figures[f"{key}_success"], figures[f"{key}_success_se"] = float(w.mean()), float(w.std(ddof=1) / math.sqrt(
            w.size))
        figures[f"{key}_fraction_of_optimum_upper"] = whole[k]["search_mean"]
        figures[f"{key}_fraction_of_optimum_upper_se"] = whole[k]["search_sem"]
        figures[f"{key}_fraction_of_optimum_lower"] = whole[k]["lower_mean"]
        figures[f"{key}_fraction_of_optimum_lower_se"] = whole[k]["lower_sem"]
        for d, (a, b) in enumerate(zip(whole[k]["day_mean"], whole[k]["day_lower_mean"], strict=True)):
            figures[f"{key}_day{d}_cumulative_success"] = float(window_success(ds, k)[:, d].mean())
            figures[f"{key}_day{d}_fraction_of_optimum_upper"] = float(a)
            figures[f"{key}_day{d}_fraction_of_optimum_lower"] = float(b)
        for d, (m, e, b) in enumerate(zip(r["mean"], r["sem"], r["bound"], strict=True)):
            figures[f"{key}_day{d}_fraction_of_bound"] = float(m)
            figures[f"{key}_day{d}_fraction_of_bound_se"] = float(e)
            figures[f"{key}_day{d}_bound"] = float(b)
            figures[f"{key}_day{d}_posterior_bound"] = float(ds["day_bound_posterior"].values[
                [str(v) for v in ds["strategy"].values].index(k), d])
        days = ", ".join(f"{m:.3f} ({e:.3f}) of {b:.3f}" for m, e, b in zip(r["mean"], r["sem"], r["bound"],
                                                                             strict=True))
        by_day = ", ".join(f"{a:.3f}-{b:.3f}" for a, b in zip(whole[k]["day_mean"], whole[k]["day_lower_mean"],
                                                               strict=True))
        print(f"  {k:20s} success {w.mean():.4f}, fraction of the optimum {whole[k]['search_mean']:.3f} "
              f"({whole[k]['search_sem']:.3f}) of the upper estimate, {whole[k]['lower_mean']:.3f} of the lower "
              f"(by day: {by_day}); of the day's bound by day: {days}", flush=True)
    if args.sizes:
        from tisearch.config.assemble import build_setup
        from tisearch.jobs.run import optimal_pos

        setup, _ = build_setup(sc, strategies=strategies)
        relative = np.asarray(ds["relative_effort"].values, np.float64)
        steps = [int(v) for v in args.steps.split(",")] if args.steps else [figures["steps_per_window"]]
        for n, k in ((int(v), k) for v in args.sizes.split(",") for k in steps):
            t0 = time.perf_counter()
            b = optimal_pos(setup, relative, float(ds.attrs["sweep_width_m"]), steps_per_window=k, max_per_set=n)
            key = f"n{n}_steps{k}"
            figures[f"{key}_optimum_upper"], figures[f"{key}_optimum_upper_se"] = float(b.upper[-1]), float(
                b.upper_se[-1])
            figures[f"{key}_optimum_lower"], figures[f"{key}_optimum_lower_se"] = float(b.lower[-1]), float(
                b.lower_se[-1])
            figures[f"{key}_day0_optimum_upper"], figures[f"{key}_day0_optimum_lower"] = float(b.upper[0]), float(
                b.lower[0])
            figures[f"{key}_bracket_s"] = time.perf_counter() - t0
            units[f"{key}_bracket_s"] = "s"
            print(f"  {b.sets} sets of {b.tracers_per_set}, {k} steps a window: optimum between {b.lower[-1]:.4f} "
                  f"({b.lower_se[-1]:.4f}) and {b.upper[-1]:.4f} ({b.upper_se[-1]:.4f}); day 0 {b.lower[0]:.4f} to "
                  f"{b.upper[0]:.4f}; {time.perf_counter() - t0:.0f} s", flush=True)
    write_record("optimum_fraction", "studies", this_command(), figures, units,
                 notes=f"{args.scenario}, {args.realizations} paired realizations, every search day; optimum: the "
                       "definite-range optimum of the whole search (linear programme of the tracers' paths, "
                       "effort relative to the water, placed anywhere) bracketed over disjoint tracer sets: "
                       "upper = pooled sets' programme value, lower = the other sets' mean coverage judged on "
                       "each set; nN_stepsS_*: the bracket at N tracers a set, S steps a window; dayN_bound: the "
                       "strategy's own day bound "
                       "(its share not yet found times dayN_posterior_bound, the tracers' posterior at sweep-width "
                       "cells, drifting frame); run_with_bounds_s: the "
                       "whole run_one, bounds and optimum included")


if __name__ == "__main__":
    main()
