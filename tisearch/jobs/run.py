"""``tisearch run``: a scenario's ensemble, its results file, figures, report and video."""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import numpy as np

from tisearch import __version__, backend
from tisearch.config.assemble import build_setup
from tisearch.outputs.results import build_dataset, write_atomic
from tisearch.search.engine import Simulation


def _versions() -> dict:
    import taichi
    import xarray

    return {"tisearch_version": __version__, "taichi_version": ".".join(map(str, taichi.__version__)),
            "numpy_version": np.__version__, "xarray_version": xarray.__version__,
            "python_version": platform.python_version()}


def run_one(scenario, out_dir: Path, delay_days: int = 0, strategies=None, log=print, show_progress=True,
            label: str = "") -> tuple:
    """Run one scenario (one delay) into ``out_dir``; returns (Dataset, runtime_s)."""
    from tisearch.config import scenario as scn

    t_start = time.perf_counter()
    info = backend.current()
    setup, meta = build_setup(scenario, delay_days=delay_days, strategies=strategies, log=log,
                              progress=lambda *a, **k: None)
    n_real = scenario.ensemble.realizations
    bsize = scenario.ensemble.batch or n_real
    batches = [np.arange(i, min(i + bsize, n_real)) for i in range(0, n_real, bsize)]
    sim = Simulation(setup)
    steps_per_batch = sum(int(np.ceil((w.end_s - w.start_s) / setup.step_s - 1e-9)) for w in setup.windows)
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(total=steps_per_batch * len(batches), unit="step", file=sys.stderr, dynamic_ncols=True,
                   desc=label or scenario.name, mininterval=0.5)
    runs = []
    for bi, reals in enumerate(batches):
        def progress(n, w, bi=bi):
            if bar is not None:
                bar.update(n)
                bar.set_postfix_str(f"{','.join(setup.strategies)} | batch {bi + 1}/{len(batches)} | "
                                    f"day {w.day + 1}/{len(setup.windows)}", refresh=False)
        sim.s.tracked = 1 if bi == 0 else 0
        out = sim.run(reals, progress=progress)
        if bi > 0:  # only the first batch stores target frames
            out["target_x"] = runs[0]["target_x"]
            out["target_y"] = runs[0]["target_y"]
        runs.append(out)
    if bar is not None:
        bar.close()
    runtime = time.perf_counter() - t_start
    attrs = {"scenario": scenario.name, "scenario_toml": scn.to_toml(scenario),
             "backend": info.label,
             "precision": info.precision, "delay_days": int(delay_days), "currents": meta["currents"],
             "runtime_s": round(runtime, 1), "history": f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} "
             f"tisearch run {scenario.name}", **_versions()}
    ds = build_dataset(setup, meta, runs, setup.strategies, np.arange(n_real), attrs)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(ds, out_dir / "results.nc")
    timings = {k: round(v, 2) for k, v in sim.timings.items()}
    log(f"{label or scenario.name}: {n_real} realizations in {runtime:.1f} s; stage seconds {timings}")
    return ds, runtime


def run_scenario(scenario, out_dir, strategies=None, video=False, log=print, show_progress=True,
                 command: str | None = None) -> dict:
    """Run every delay of a scenario, write results, figures and report.md (and a video)."""
    from tisearch.outputs import figures, report

    out_dir = Path(out_dir)
    delays = list(scenario.search.delays_days) or [0]
    results, runtimes = {}, {}
    for d in delays:
        sub = out_dir if len(delays) == 1 else out_dir / f"delay-{d:02d}d"
        label = scenario.name if len(delays) == 1 else f"{scenario.name} +{d}d"
        ds, rt = run_one(scenario, sub, d, strategies, log, show_progress, label)
        results[f"{d} days"] = ds
        runtimes[f"{d} days"] = rt
        figures.make_all(ds, sub)
        report.write_report(ds, sub / "report.md", runtime_s=rt, command=command)
        if video:
            from tisearch.outputs.render import render_video

            info = render_video(ds, sub / "search.mp4", log=log)
            log(f"video: {info['path']} ({info['frames']} frames, {info['codec']})")
    if len(delays) > 1:
        strategy = "mdsmc" if "mdsmc" in results[next(iter(results))].strategy.values else None
        if strategy:
            figures.plot_delayed(results, out_dir / "delayed_search.png", strategy=strategy)
        first = next(iter(results.values()))
        report.write_report(first, out_dir / "report.md", runtime_s=sum(runtimes.values()), command=command,
                            delayed=results)
    return results
