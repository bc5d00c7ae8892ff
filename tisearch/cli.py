"""The command line: ``python -m tisearch COMMAND``.

Thin by design: parse, call the library, and turn its typed errors into one line on
stderr with exit status 2 (no traceback).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path

from tisearch.errors import InputError, NumericalError, TisearchError

DEFAULT_SCENARIO = "mh370-area-a"
DEFAULT_REALIZATIONS = 4  # finishes in a few minutes on a 2-core laptop; the paper ran 100


class _UsageError(TisearchError):
    """A command line argparse refuses, as one line naming the option."""


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of printing usage and exiting (the CLI prints one line)."""

    def error(self, message):
        m = re.match(r"argument ([^:]+): (.*)", message)
        if m:
            option, what = m.group(1).split("/")[-1], m.group(2)
            c = re.match(r"invalid choice: (.*) \(choose from (.*)\)$", what)
            if c:
                raise InputError("command line", option, "one of " + c.group(2).replace("'", ""), got=c.group(1))
            c = re.match(r"invalid (\w+) value: (.*)$", what)
            if c:
                raise InputError("command line", option, f"a value of type {c.group(1)}", got=c.group(2))
            raise InputError("command line", option, "a valid value (see --help)", got=what)
        raise InputError("command line", "arguments", "valid arguments (see --help)", got=message)


def _log(msg):
    print(msg, file=sys.stderr if os.environ.get("TISEARCH_QUIET") else sys.stdout, flush=True)


def _add_ensemble(p, what: str, default_out: str) -> None:
    """The options `run` and `sweep` share: realizations, seed, batches, output folder, dask, backend."""
    p.add_argument("--realizations", type=int, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--batch", type=int, default=None, help="realizations per batch (0 = all)")
    p.add_argument("--out", default=None, help=f"output folder (default {default_out})")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--overwrite", action="store_true",
                   help=f"replace a finished {what} (or an unfinished one of other settings) in --out")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", default=None, help="run the batches on the dask scheduler at tcp://HOST:PORT")
    g.add_argument("--workers", type=int, default=None,
                   help="run the batches on a local dask cluster of N processes (1: in this process; default for "
                        "run: one per core on the CPU, at most one per 25 realizations)")
    _add_backend(p)
    p.add_argument("--no-guard", action="store_true",
                   help="run even when the memory or disk estimate exceeds what the machine has (TISEARCH_GUARD=0)")


def _add_backend(p):
    p.add_argument("--backend", choices=("cpu", "gpu", "auto"), default=None,
                   help="compute backend (default: $TISEARCH_BACKEND or cpu)")
    p.add_argument("--precision", choices=("f32", "f64"), default="f32", help="float precision of kernels")


def _start_backend(args):
    from tisearch import backend

    env = os.environ.get("TISEARCH_BACKEND")
    if args.backend is None and env and env.lower() not in backend.BACKENDS:
        raise InputError("TISEARCH_BACKEND", "backend", "one of " + ", ".join(backend.BACKENDS), got=repr(env))
    info = backend.init(args.backend, args.precision)
    if info.requested == "auto":
        _log(f"backend auto: took {backend.current().label}" + ("" if info.is_gpu else " (no GPU found)"))
    elif info.requested == "gpu":
        _log(f"backend gpu: {backend.current().label}")
    return info


def _datetime(s: str, what: str):
    import numpy as np

    try:
        return np.datetime64(s.rstrip("Z"), "s")
    except ValueError:
        raise InputError(what, what.lstrip("-"), "an ISO date-time like 2014-03-28T14:00", got=s) from None


def _out_path(path, option: str = "--out", kind: str = "folder") -> Path:
    """Check, before anything is computed, that ``path`` can be written as a ``kind`` ("folder" or "file").

    Its nearest existing ancestor must be a folder we can create files in (a probe file is made
    and removed); a folder where a file is asked for, or a file where a folder is, is refused.
    """
    p = Path(path).expanduser().absolute()
    if kind == "file" and p.is_dir():
        raise InputError(p, option, "a file name (this is an existing folder)")
    if kind == "folder" and p.exists() and not p.is_dir():
        raise InputError(p, option, "a folder (this is an existing file)")
    anc = p.parent if kind == "file" else p
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(anc, option, f"a path inside a folder ({anc.name} is a file)", got=str(path))
    try:
        fd, probe = tempfile.mkstemp(prefix=".tisearch-probe-", dir=anc)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise InputError(anc, option, "a writable folder", got=e.strerror or type(e).__name__) from None
    return p


def parser() -> argparse.ArgumentParser:
    """The command line: one subcommand per ``_add_*`` function, in the order ``--help`` lists them."""
    ap = _Parser(prog="tisearch", description="Plan and judge searches for objects adrift at sea.")
    sub = ap.add_subparsers(dest="command")
    _add_run(sub)
    _add_drift(sub)
    _add_scenarios_show(sub)
    _add_ocean(sub)
    _add_mixing(sub)
    _add_plan(sub)
    _add_sweep(sub)
    _add_render(sub)
    _add_fetch(sub)
    _add_calibrate(sub)
    _add_serve(sub)
    _add_case(sub)
    return ap


def _add_run(sub) -> None:
    """``run``: a scenario's search ensemble; strategies, video, optimum, ensemble and split options."""
    p = sub.add_parser("run", help="run a scenario's search ensemble (default: mh370-area-a)")
    p.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO)
    p.add_argument("--strategies", default=None,
                   help="comma list of mdsmc,dsmc,lawnmower-reported,lawnmower-hull,lawnmower-matched")
    p.add_argument("--video", action="store_true", help="also render search.mp4")
    p.add_argument("--optimum", action="store_true",
                   help="also store each strategy's day bound on its own posterior (day_bound) and the whole "
                        "search's optimum (optimal_pos and optimal_pos_lower: its upper and lower estimates, the "
                        "definite-range linear programme of the tracers' paths over disjoint tracer sets); minutes "
                        "on the MH370 areas")
    _add_ensemble(p, "run", "results/SCENARIO")
    p.add_argument("--split", choices=("realizations", "strategies"), default="realizations",
                   help="on workers, cut the tasks by realizations (every strategy in each; the default) or by "
                        "strategy too")


def _add_drift(sub) -> None:
    """``drift``: a splash area or CSV points through the currents; step and output interval (s),
    integrator, wind (windage fraction or leeway class), diffusivity (m2/s), seed, direction, backend."""
    p = sub.add_parser("drift", help="drift a scenario's splash area, or points from a CSV")
    p.add_argument("scenario", nargs="?")
    p.add_argument("--until", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--currents")
    p.add_argument("--points")
    p.add_argument("--start")
    p.add_argument("--dt", type=float, default=3600.0, help="integration step (s)")
    p.add_argument("--output-every", type=float, default=None,
                   help="output interval of --points trajectories (s, a multiple of --dt; default 3600, or the first "
                        "multiple of --dt above it; the end is always written)")
    p.add_argument("--method", choices=("euler", "rk4", "rk45"), default="rk4")
    p.add_argument("--wind", help="10 m wind NetCDF (ERA5 u10/v10 or CF) for --windage / --leeway-class")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--windage", type=float, help="fraction of the 10 m wind, downwind (e.g. 0.03)")
    g.add_argument("--leeway-class", help="leeway class (e.g. person-in-water, aircraft-debris, or OpenDrift's key)")
    p.add_argument("--diffusivity", type=float, default=0.0, help="horizontal diffusivity K (m2/s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the leeway draws and the random walk")
    p.add_argument("--backward", action="store_true",
                   help="backward in time: --points from --start back to an earlier --until; a SCENARIO's "
                        "sightings and debris finds back to --until (where they came from)")
    _add_backend(p)


def _add_scenarios_show(sub) -> None:
    """``scenarios`` (the shipped list) and ``show`` (a scenario's resolved settings)."""
    sub.add_parser("scenarios", help="list the shipped scenarios")
    p = sub.add_parser("show", help="print a scenario's resolved settings with units")
    p.add_argument("scenario")


def _add_ocean(sub) -> None:
    """``ocean synth``: the synthetic ocean's box (degrees), times, step (h), resolution (degrees),
    seed and optional wind file."""
    p = sub.add_parser("ocean", help="the embedded synthetic ocean")
    osub = p.add_subparsers(dest="ocean_command")
    q = osub.add_parser("synth", help="write the synthetic ocean (HYCOM layout)")
    q.add_argument("--out", required=True)
    q.add_argument("--box", default=None, help="lon_min,lon_max,lat_min,lat_max (default 85,110,-42,-18)")
    q.add_argument("--start", default="2014-03-08T00:00")
    q.add_argument("--end", default="2014-04-30T00:00")
    q.add_argument("--step-h", type=float, default=3.0)
    q.add_argument("--res-deg", type=float, default=1 / 12)
    q.add_argument("--seed", type=int, default=None)
    q.add_argument("--wind-out", default=None, help="also write the synthetic 10 m wind there (ERA5 layout)")


def _add_mixing(sub) -> None:
    """``mixing``: the mesochronic map from a time over a number of days, with its point count."""
    p = sub.add_parser("mixing", help="mesochronic (hypergraph) map of the flow")
    p.add_argument("scenario")
    p.add_argument("--from", dest="t_from", required=True)
    p.add_argument("--days", type=float, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--points", type=int, default=200, help="starting points along the longer side")
    _add_backend(p)


def _add_plan(sub) -> None:
    """``plan``: one search day's windows for every aircraft, given the tracks already flown."""
    p = sub.add_parser("plan", help="plan a search window for every aircraft, exported for the crews")
    p.add_argument("scenario")
    p.add_argument("--day", default=None, help="the search day planned (YYYY-MM-DD; default the first)")
    p.add_argument("--strategy", default="planner")
    p.add_argument("--searched", nargs="+", action="extend", default=[], help="tracks flown (GPX, GeoJSON, CSV)")
    p.add_argument("--max-waypoints", dest="max_waypoints", type=int, default=100,
                   help="most waypoints of each aircraft's exported route (at least 2)")
    p.add_argument("--out", required=True)
    p.add_argument("--state", default=None, metavar="DIR",
                   help="keep the window's start state (the density drifted to the window) in DIR: a plan of "
                        "the same scenario, forcing and day reads it there instead of drifting again")
    _add_backend(p)


def _add_sweep(sub) -> None:
    """``sweep``: a scenario over a grid of ``--set KEY=V1,V2,...`` values, with ensemble options."""
    p = sub.add_parser("sweep", help="run a scenario over a grid of settings: sweep.nc, sweep.png, sweep.md")
    p.add_argument("scenario")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a scenario key in dotted form and its values (repeat for more keys)")
    p.add_argument("--strategies", default=None, help="comma list of strategies (default: the scenario's)")
    _add_ensemble(p, "sweep", "results/SCENARIO-sweep")


def _add_render(sub) -> None:
    """``render``: a results folder's video; realization, frame rate, speed (simulated s per video s),
    size, frames folder, H.264 re-encoding."""
    p = sub.add_parser("render", help="render a search video from a results folder")
    p.add_argument("results")
    p.add_argument("--out", required=True)
    p.add_argument("--realization", type=int, default=0)
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--speed", type=float, default=600.0, help="simulated seconds per video second in windows")
    p.add_argument("--size", default="1280x720")
    p.add_argument("--frames", default=None, help="also write PNG frames into this folder")
    p.add_argument("--h264", action="store_true",
                   help="re-encode to H.264 with imageio-ffmpeg when OpenCV cannot write it (browsers need it)")
    p.add_argument("--no-guard", action="store_true",
                   help="render even when the memory or disk estimate exceeds what the machine has (TISEARCH_GUARD=0)")


def _add_fetch(sub) -> None:
    """``fetch``: currents or 10 m winds from a service for a box (degrees) and times."""
    p = sub.add_parser("fetch", help="download currents (hycom, cmems) or 10 m winds (era5, gfs) for a box and times")
    p.add_argument("service", choices=("hycom", "cmems", "era5", "gfs"))
    p.add_argument("scenario", nargs="?", help="take the box and times from this scenario")
    p.add_argument("--box", default=None, help="lon0,lat0,lon1,lat1 (degrees)")
    p.add_argument("--start", default=None)
    p.add_argument("--end", default=None)
    p.add_argument("--out", required=True, help="the NetCDF file written")
    p.add_argument("--url", default=None, help="(hycom, gfs) an OPeNDAP dataset instead of the service's")
    p.add_argument("--dataset-id", default=None, help="(cmems) a Copernicus Marine dataset instead of GLORYS12")
    p.add_argument("--chunk", type=int, default=None,
                   help="snapshots a chunk (hycom 8, gfs 24) or days a request (cmems, era5 10)")


def _add_calibrate(sub) -> None:
    """``calibrate``: the twin experiment's currents, start points and times, tracers, horizons
    (days) and diffusivities (m2/s)."""
    p = sub.add_parser("calibrate", help="twin experiment: containment rates of the forecast's areas, and the "
                                         "diffusivity that makes them honest")
    p.add_argument("--truth", required=True, help="currents the truth (the drifter) drifts through")
    p.add_argument("--forecast", required=True, help="currents the forecast's tracers drift through")
    p.add_argument("--forecast-shift-days", type=float, default=None,
                   help="added to the forecast's times (default: its first snapshot on the truth's first)")
    p.add_argument("--box", default="60,-45,120,-15", help="lon0,lat0,lon1,lat1 of the start points (degrees)")
    p.add_argument("--points", type=int, default=60, help="start points")
    p.add_argument("--starts", type=int, default=4, help="start times per point")
    p.add_argument("--tracers", type=int, default=1000, help="forecast tracers per case")
    p.add_argument("--horizons", default="1,3,7", help="days after the start at which containment is judged")
    p.add_argument("--k", default=None, help="diffusivities scanned (m2/s, comma-separated)")
    p.add_argument("--before-k", type=float, default=10.0, help="the diffusivity judged before the fit (m2/s)")
    p.add_argument("--truth-diffusivity", type=float, default=0.0, help="the truth's own random walk (m2/s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the fit as TOML ([drift] diffusivity_schedule, which a "
                                                "scenario's [drift] diffusivity_from reads) to this file")
    _add_backend(p)


def _add_serve(sub) -> None:
    """``serve``: the web application's address, port, case store and jobs at once."""
    p = sub.add_parser("serve", help="the web application for the coordinator (cases, drift, plan on a map)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (not loopback: a token is required)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--cases", default=None, help="case store folder (default $TISEARCH_CASES or "
                                                  "~/.local/share/tisearch/cases)")
    p.add_argument("--jobs", type=int, default=2, help="jobs (drift, plan) running at once, one process each")


def _add_case(sub) -> None:
    """``case new``: a datum case's scenario from a few flags (tisearch.jobs.case)."""
    p = sub.add_parser("case", help="write a new case (a scenario TOML) from a few flags")
    csub = p.add_subparsers(dest="case_command")
    q = csub.add_parser("new", help="a datum case: position and error, distress window, objects, fleet, days")
    q.add_argument("--out", required=True, help="the scenario file written (.toml)")
    q.add_argument("--name", default=None, help="the case's name (default: the file's stem)")
    q.add_argument("--datum", required=True, help="last known position LON,LAT (degrees)")
    q.add_argument("--error-nm", dest="error_nm", type=float, default=None, help="its 1-sigma error (NM)")
    q.add_argument("--error-km", dest="error_km", type=float, default=None, help="its 1-sigma error (km)")
    q.add_argument("--from", dest="t_from", required=True, help="distress window opens (ISO UTC)")
    q.add_argument("--to", dest="t_to", required=True, help="distress window closes (ISO UTC; the common start)")
    q.add_argument("--object", default="person-in-water", help="leeway classes with fractions, "
                   "e.g. 'life-raft-4-14:0.6,person-in-water:0.4'")
    q.add_argument("--aircraft", action="append", default=[], help="'N x TYPE from LON,LAT' (repeatable; "
                   "TYPE P-8A or P-3), or a count N with --base, --speed-kn and --endurance-h")
    q.add_argument("--base", default=None, help="(simple form) the airfield LON,LAT (degrees)")
    q.add_argument("--speed-kn", dest="speed_kn", type=float, default=None, help="cruise and search speed (kn)")
    q.add_argument("--endurance-h", dest="endurance_h", type=float, default=None, help="take-off to landing (h)")
    q.add_argument("--search-start", dest="search_start", required=True, help="first search opens (ISO UTC)")
    q.add_argument("--days", type=int, default=1, help="consecutive search days")
    q.add_argument("--on-station-h", dest="on_station_h", type=float, default=None,
                   help="each aircraft's time on station (h; default: its endurance less the transits)")
    q.add_argument("--currents", default=None, help="currents NetCDF (default: the embedded synthetic ocean)")
    q.add_argument("--wind", default=None, help="10 m wind NetCDF (default: the embedded synthetic wind)")
    q.add_argument("--tracers", type=int, default=None, help="drift tracers (default: yacht-perth's)")
    q.add_argument("--cases", nargs="?", const="", default=None, metavar="FOLDER",
                   help="also add the case to serve's case store (FOLDER; bare: serve's default store)")


def _size(s: str):
    try:
        w, h = (int(v) for v in s.lower().split("x"))
        if w < 64 or h < 64:
            raise ValueError
        return w, h
    except ValueError:
        raise InputError("--size", "size", "WIDTHxHEIGHT, each at least 64, like 1280x720", got=s) from None


def _guard(args, estimate, out, n_real: int | None = None) -> None:
    """Refuse a job that would not fit the machine (:mod:`tisearch.jobs.sizes`) unless ``--no-guard``.

    ``estimate(sizes, workers)`` gives the job's :class:`~tisearch.jobs.sizes.Estimate` for ``workers`` local
    processes: those asked for, else as many as ``run`` would start (at most one per CPU thread).
    """
    if getattr(args, "no_guard", False):
        return
    from tisearch.jobs import sizes

    if not sizes.enabled():
        return
    workers = getattr(args, "workers", None)
    if workers is None and getattr(args, "scheduler", None) is None and n_real is not None:
        from tisearch.backend import cpu_threads
        from tisearch.jobs.ensemble import auto_workers

        workers = auto_workers(n_real, cpu_threads(), args.backend == "gpu")
    backend = getattr(args, "backend", None) or os.environ.get("TISEARCH_BACKEND")
    sizes.check(estimate(sizes, workers or 1), out, backend=backend)  # gpu/auto: the device's memory too


def cmd_run(args):
    from tisearch.config import scenario as scn

    s = scn.load_scenario(args.scenario)
    changes = {}
    n = args.realizations
    if n is None and args.scenario == DEFAULT_SCENARIO and s.ensemble.realizations > DEFAULT_REALIZATIONS:
        n = DEFAULT_REALIZATIONS
        _log(f"{s.name}: running {n} realizations (a few minutes); the paper's full study is "
             f"`python -m tisearch run {s.name} --realizations {s.ensemble.realizations}`")
    if n is not None:
        changes["ensemble.realizations"] = n
    if args.seed is not None:
        changes["ensemble.seed"] = args.seed
    if args.batch is not None:
        changes["ensemble.batch"] = args.batch
    if args.strategies:
        changes["search.strategies"] = tuple(x.strip() for x in args.strategies.split(",") if x.strip())
        from tisearch.search.strategies import registry, tracks  # tracks:FILE judges an exported plan

        for name in changes["search.strategies"]:
            if name.startswith(tracks.PREFIX) and name not in registry.REGISTRY:
                registry.register(tracks.entry(name))
            else:  # a strategy with options (pattern-ss:spacing_m=2000) is registered under its full name
                registry.resolve(name)
    if changes:
        s = scn.with_overrides(s, **changes)
    if any(":" in name for name in s.search.strategies):  # a pattern's given leg against the fleet, before any file
        from tisearch.search.strategies import patterns as strategy_patterns

        strategy_patterns.check_scenario(s)
    if args.workers is not None and args.workers < 1:
        raise InputError("command line", "--workers", "a number of worker processes >= 1", got=args.workers)
    if args.scheduler is not None and not re.match(r"^(tcp|tls|inproc|ucx|ws|wss)://\S+$", args.scheduler):
        raise InputError("command line", "--scheduler", "a dask scheduler address like tcp://HOST:8786",
                         got=args.scheduler)
    out = _out_path(args.out or Path("results") / s.name)
    # the guard before the backend starts: a job that cannot fit is refused in a fraction of a second
    _guard(args, lambda sizes, workers: sizes.estimate_run(s, workers=workers, precision=args.precision), out,
           s.ensemble.realizations)
    _start_backend(args)
    from tisearch.jobs.run import run_scenario

    workers = args.workers
    if workers is None and args.scheduler is None:  # local workers when they pay (ensemble.auto_workers)
        from tisearch import backend
        from tisearch.jobs.ensemble import auto_workers

        info = backend.current()
        workers = auto_workers(s.ensemble.realizations, info.threads, info.is_gpu)
    command = "python -m tisearch " + " ".join(sys.argv[1:]) if sys.argv[1:] else "python -m tisearch run"
    try:
        run_scenario(s, out, video=args.video, log=_log, show_progress=not args.no_progress, command=command,
                     overwrite=args.overwrite, scheduler=args.scheduler, workers=workers if workers != 1 else None,
                     split=args.split, optimum=args.optimum)
    except KeyboardInterrupt:
        print(f"tisearch: interrupted; the finished batches are kept in {out}/.partial: run the same command "
              "again to resume", file=sys.stderr)
        return 130
    _log(f"results in {out}/ (results.nc, report.md, figures)")
    return 0


def cmd_drift(args):
    if args.points or args.currents:
        if not (args.points and args.currents and args.start):
            raise InputError("command line", "drift", "--currents FILE --points CSV --start T --until T together")
        t_start, t_until = _datetime(args.start, "--start"), _datetime(args.until, "--until")

        def points_estimate(sizes, workers):
            z = sizes.points_sizes(args.points, t_start, t_until, args.dt, args.output_every)
            return sizes.estimate_points(*z) if z else sizes.Estimate("drift --points", 0, 0, "", "")

        _guard(args, points_estimate, Path(args.out).parent)
        # Taichi first, then the job's imports: Taichi's decorators scan sys.modules (inspect.getmodule),
        # which costs seconds once xarray, pandas and scipy are loaded
        _start_backend(args)
        import tisearch.kernels.drift  # noqa: F401
        from tisearch.jobs import drift as driftjob

        _out_path(args.out, kind="file")
        driftjob.drift_points(args.currents, args.points, _datetime(args.start, "--start"),
                              _datetime(args.until, "--until"), args.out, dt_s=args.dt, method=args.method, log=_log,
                              wind_path=args.wind, windage=args.windage, leeway_class=args.leeway_class,
                              diffusivity_m2s=args.diffusivity, seed=args.seed,
                              output_every_s=args.output_every, backward=args.backward)
        return 0
    if not args.scenario:
        raise InputError("command line", "drift", "a SCENARIO, or --currents/--points/--start")
    from tisearch.config import scenario as scn

    s = scn.load_scenario(args.scenario)
    _guard(args, lambda sizes, workers: sizes.estimate_drift(s), _out_path(args.out))
    _start_backend(args)
    from tisearch.jobs import drift as driftjob

    job = driftjob.drift_scenario_backward if args.backward else driftjob.drift_scenario
    job(s, _datetime(args.until, "--until"), args.out, log=_log)
    return 0


def cmd_scenarios(args):
    from tisearch.config import scenario as scn

    for name, desc in scn.list_scenarios():
        print(f"{name:16s} {desc}")
    return 0


def cmd_show(args):
    from tisearch.config import scenario as scn

    print(scn.show(scn.load_scenario(args.scenario)))
    return 0


def cmd_ocean(args):
    from tisearch.ocean import synth

    if args.ocean_command != "synth":
        raise InputError("command line", "ocean", "the subcommand synth")
    kw = {}
    if args.box:
        try:
            kw["box"] = tuple(float(v) for v in args.box.split(","))
            assert len(kw["box"]) == 4
        except (ValueError, AssertionError):
            raise InputError("--box", "box", "lon_min,lon_max,lat_min,lat_max", got=args.box) from None
    if args.seed is not None:
        kw["seed"] = args.seed
    _out_path(args.out, kind="file")
    path = synth.synthesize(args.out, start=args.start, end=args.end, step_h=args.step_h, res_deg=args.res_deg, **kw)
    _log(f"wrote {path}")
    if args.wind_out:
        from tisearch.ocean import synth_wind

        _out_path(args.wind_out, kind="file")
        box = kw.get("box")
        wkw = {"box": (box[0] - 1, box[1] + 1, box[2] - 1, box[3] + 1)} if box else {}
        if args.seed is not None:
            wkw["seed"] = args.seed
        _log(f"wrote {synth_wind.synthesize(args.wind_out, start=args.start, end=args.end, **wkw)}")
    return 0


def cmd_mixing(args):
    from tisearch.config import scenario as scn
    from tisearch.jobs.mixing import mixing_map

    _start_backend(args)
    s = scn.load_scenario(args.scenario)
    _out_path(args.out)
    mixing_map(s, _datetime(args.t_from, "--from"), args.days, args.out, points=args.points, log=_log)
    return 0


def cmd_plan(args):
    from tisearch.config import scenario as scn
    from tisearch.jobs.plan import check_plan_options, run_plan

    s = scn.load_scenario(args.scenario)
    _guard(args, lambda sizes, workers: sizes.estimate_plan(s), Path(args.out))
    check_plan_options(s, args.day, args.strategy, args.max_waypoints)
    if args.state is not None and Path(args.state).exists() and not Path(args.state).is_dir():
        raise InputError("command line", "--state", "a folder for the window's start states", args.state)
    _start_backend(args)
    out = _out_path(args.out)
    state = None
    if args.state is not None:
        from tisearch.jobs import plan_state

        state = plan_state.cached_state(s, args.day, folder=Path(args.state), log=_log)
    run_plan(s, out, day=args.day, strategy=args.strategy, searched=args.searched, log=_log,
             command="python -m tisearch " + " ".join(sys.argv[1:]), max_waypoints=args.max_waypoints, state=state)
    return 0


def cmd_sweep(args):
    from tisearch.config import scenario as scn
    from tisearch.jobs.sweep import run_sweep

    if not args.sets:
        raise InputError("command line", "--set", "at least one --set KEY=V1,V2,...")
    s = scn.load_scenario(args.scenario)
    changes = {k: v for k, v in (("ensemble.realizations", args.realizations), ("ensemble.seed", args.seed),
                                 ("ensemble.batch", args.batch)) if v is not None}
    if args.strategies:
        changes["search.strategies"] = tuple(x.strip() for x in args.strategies.split(",") if x.strip())
    if changes:
        s = scn.with_overrides(s, **changes)
    if args.workers is not None and args.workers < 1:
        raise InputError("command line", "--workers", "a number of worker processes >= 1", got=args.workers)
    if args.scheduler is not None and not re.match(r"^(tcp|tls|inproc|ucx|ws|wss)://\S+$", args.scheduler):
        raise InputError("command line", "--scheduler", "a dask scheduler address like tcp://HOST:8786",
                         got=args.scheduler)
    out = _out_path(args.out or Path("results") / f"{s.name}-sweep")
    _guard(args, lambda sizes, workers: sizes.estimate_sweep(s, args.sets, workers, args.precision), out)
    _start_backend(args)
    try:
        run_sweep(s, args.sets, out, log=_log, show_progress=not args.no_progress,
                  command="python -m tisearch " + " ".join(sys.argv[1:]), overwrite=args.overwrite,
                  scheduler=args.scheduler, workers=args.workers)
    except KeyboardInterrupt:
        print(f"tisearch: interrupted; the finished cells and batches are kept in {out}: run the same command "
              "again to resume", file=sys.stderr)
        return 130
    _log(f"sweep in {out}/ (sweep.nc, sweep.png, sweep.md, cells/)")
    return 0


def cmd_render(args):
    from tisearch.outputs.render import render_video

    def render_estimate(sizes, workers):
        n = sizes.render_frames(args.results, args.fps, args.speed)
        w, h = _size(args.size)
        return sizes.estimate_render(n or 0, w, h, bool(args.frames))

    _guard(args, render_estimate, Path(args.out).parent)
    _out_path(args.out, kind="file")
    if args.frames:
        _out_path(args.frames, "--frames")
    info = render_video(args.results, args.out, realization=args.realization, fps=args.fps, speed=args.speed,
                        size=_size(args.size), frames_dir=args.frames, log=_log,
                        transcode_h264=args.h264)
    _log(f"wrote {info['path']}: {info['frames']} frames at {info['fps']} fps, {info['size']}, {info['codec']}")
    return 0


def cmd_fetch(args):
    from tisearch.ocean import fetch

    if args.scenario:
        from tisearch.config import scenario as scn
        from tisearch.config.assemble import fetch_request

        req = fetch_request(scn.load_scenario(args.scenario), args.service)
        box, start, end = req.box, req.start, req.end
    elif not (args.box and args.start and args.end):
        raise InputError("command line", "fetch", "a SCENARIO, or --box, --start and --end")
    if args.box:
        box = fetch.parse_box(args.box)
    start = _datetime(args.start, "--start") if args.start else start
    end = _datetime(args.end, "--end") if args.end else end
    if args.chunk is not None and args.chunk < 1:
        raise InputError("command line", "--chunk", "a number of snapshots or days >= 1", got=args.chunk)
    out = _out_path(args.out, kind="file")
    req = fetch.Request(args.service, box, start, end)
    try:
        fetch.fetch(req, out, url=args.url, chunk=args.chunk, dataset_id=args.dataset_id, log=_log)
    except KeyboardInterrupt:
        print(f"tisearch: interrupted; the finished chunks are kept beside {out}: run the same command again to "
              "resume", file=sys.stderr)
        return 130
    return 0


def cmd_calibrate(args):
    from tisearch.jobs import calibrate as cal
    from tisearch.ocean.fetch import parse_box

    def numbers(text, option, lo):
        try:
            vals = [float(v) for v in text.split(",")]
        except ValueError:
            vals = []
        if not vals or not all(v > lo for v in vals) or sorted(vals) != vals:
            raise InputError("command line", option, f"ascending numbers above {lo:g}, comma-separated", got=text)
        return vals

    box = parse_box(args.box)
    if not (box[2] > box[0] and -90 <= box[1] < box[3] <= 90):
        raise InputError("--box", "box", "lon0 < lon1 and -90 <= lat0 < lat1 <= 90", got=args.box)
    for name in ("points", "starts", "tracers"):
        if getattr(args, name) < (3 if name == "tracers" else 1):
            raise InputError("command line", f"--{name}", "a positive count (tracers: 3 or more)",
                             got=getattr(args, name))
    horizons = numbers(args.horizons, "--horizons", 0.0)
    ks = numbers(args.k, "--k", 0.0) if args.k else cal.K_SCAN_M2S
    out = _out_path(args.out, kind="file") if args.out else None
    _start_backend(args)
    res = cal.calibrate_files(args.truth, args.forecast, box, points=args.points, starts=args.starts,
                              tracers=args.tracers, horizons_days=horizons, k_values=ks, before_k_m2s=args.before_k,
                              forecast_shift_days=args.forecast_shift_days,
                              truth_diffusivity_m2s=args.truth_diffusivity, seed=args.seed, log=_log)
    _log(cal.report(res))
    if out is not None:
        _log(f"wrote {cal.write_calibration(res, out)}")
    return 0


def cmd_serve(args):
    from tisearch.web.server import serve

    if args.jobs < 1:
        raise InputError("command line", "--jobs", "a number of jobs >= 1", got=args.jobs)
    return serve(args.host, args.port, cases=args.cases, slots=args.jobs, log=_log)


# the case store belongs to the web application, above jobs: `case new --cases` reaches it from here
def _check_store_name(name: str) -> None:
    """:class:`InputError` naming ``--name`` unless the case store takes ``name``."""
    from tisearch.web.store import NAME_RE

    if not NAME_RE.match(name):
        raise InputError("command line", "--name", "a case name of letters, digits, '.', '_' or '-' (at most 100)",
                         got=repr(name))


def _add_to_store(path, name: str, cases=None) -> str:
    """Add the written case at ``path`` to the web application's case store; returns the case id.

    Parameters
    ----------
    cases : str or None
        The store folder (``serve --cases``); None: ``$TISEARCH_CASES``, else the user's default.
    """
    from pathlib import Path

    from tisearch.web.store import CaseStore

    _check_store_name(name)
    return CaseStore(cases).create_case(name, f"case new ({Path(path).name})", Path(path).read_text())["id"]


def cmd_case(args):
    from tisearch.jobs import case

    if args.case_command != "new":
        raise InputError("command line", "case", "a subcommand: new")
    out = _out_path(args.out, kind="file")
    text = case.case_toml(name=args.name or out.stem, datum=args.datum, error_nm=args.error_nm,
                          error_km=args.error_km, t_from=args.t_from, t_to=args.t_to, objects=args.object,
                          aircraft=args.aircraft, base=args.base, speed_kn=args.speed_kn,
                          endurance_h=args.endurance_h, search_start=args.search_start, days=args.days,
                          on_station_h=args.on_station_h, currents=args.currents, wind=args.wind, tracers=args.tracers)
    if args.cases is not None:
        _check_store_name(args.name or out.stem)
    _log(f"wrote {case.write_case(text, out)}")
    if args.cases is not None:
        cid = _add_to_store(out, args.name or out.stem, args.cases or None)
        _log(f"added case {cid} to the case store: python -m tisearch serve" + (f" --cases {args.cases}"
                                                                                  if args.cases else ""))
    return 0


COMMANDS = {"run": cmd_run, "drift": cmd_drift, "scenarios": cmd_scenarios, "show": cmd_show,
            "ocean": cmd_ocean, "mixing": cmd_mixing, "render": cmd_render, "plan": cmd_plan,
            "sweep": cmd_sweep, "fetch": cmd_fetch, "calibrate": cmd_calibrate, "serve": cmd_serve,
            "case": cmd_case}


def main(argv=None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input, 3 NaN/inf in the simulation, 130 interrupted)."""
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    try:
        args = parser().parse_args(argv)
        if not args.command:
            args = parser().parse_args(["run"] + (argv or []))
        return COMMANDS[args.command](args)
    except NumericalError as e:
        print(f"tisearch: error: {e}", file=sys.stderr)
        return 3
    except TisearchError as e:
        print(f"tisearch: error: {e}", file=sys.stderr)
        return 2
    except FileNotFoundError as e:
        print(f"tisearch: error: {e.filename}: file: expected an existing file", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tisearch: interrupted; nothing half-written was kept", file=sys.stderr)
        return 130


def entry():
    sys.exit(main())
