"""``tisearch run``: a scenario's ensemble, its results file, figures, report and video.

The batches of realizations run here or on a Dask cluster (:mod:`tisearch.jobs.ensemble`) and
each is kept as it finishes (:mod:`tisearch.jobs.checkpoint`), so a run that was killed or
interrupted resumes where it stopped when started again with the same command.
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import numpy as np

from tisearch import __version__, backend
from tisearch.config.assemble import build_setup
from tisearch.config.checks import check_against_currents
from tisearch.jobs import checkpoint as ckpt
from tisearch.jobs.ensemble import close, connect, plan_tasks, run_tasks, warm_workers
from tisearch.jobs.guard import GuardedSimulation, check_results
from tisearch.outputs.results import build_dataset, write_atomic
from tisearch.outputs.trajectories import write_run_trajectories
from tisearch.search.sensor import sweep_width_detection

# steps per window of the whole search's optimum: each window's relative effort placed on the tracers at its
# middle; more steps give the programme more to fit its sample with and widen the bracket, for a relaxation
# no strategy beats either way (benchmarks/studies/optimum_fraction.py --steps, tests/test_optimum_validity.py)
OPTIMUM_STEPS_PER_WINDOW = 1
# the optimum's bracket: disjoint tracer sets, the most tracers a set, and sets pooled in the upper estimate's
# programmes (benchmarks/studies/optimum_fraction.py records the bracket's width against N)
OPTIMUM_SETS = 4
OPTIMUM_TRACERS_PER_SET = 25000
OPTIMUM_POOL = 2


def _versions() -> dict:
    import taichi
    import xarray

    return {"tisearch_version": __version__, "taichi_version": ".".join(map(str, taichi.__version__)),
            "numpy_version": np.__version__, "xarray_version": xarray.__version__,
            "python_version": platform.python_version()}


def run_one(scenario, out_dir: Path, delay_days: int = 0, strategies=None, log=print, show_progress=True,
            label: str = "", checkpoint=None, client=None, job=None, optimum: bool = False) -> tuple:
    """Run one scenario (one delay) into ``out_dir``; returns (Dataset, runtime_s).

    ``checkpoint`` (a :class:`tisearch.jobs.checkpoint.Checkpoint`) keeps each finished batch and
    gives back those of an interrupted run; ``client`` (a dask.distributed Client) runs the batches
    on a cluster, with ``job`` the arguments its workers need. ``optimum``: also store the whole
    search's optimum, ``optimal_pos`` (:func:`optimal_pos`).
    """
    return start_one(scenario, out_dir, delay_days, strategies, log, show_progress, label, checkpoint, client,
                     job, optimum=optimum)()


def start_one(scenario, out_dir: Path, delay_days: int = 0, strategies=None, log=print, show_progress=True,
              label: str = "", checkpoint=None, client=None, job=None, workers: int = 1, delays: int = 1,
              split: str = "realizations", optimum: bool = False):
    """:func:`run_one` in two halves: builds the setup and starts the tasks (on a client, without
    waiting), and returns ``finish() -> (Dataset, runtime_s)``, which waits and writes the results.

    ``workers``: how many workers share the tasks of the run's ``delays`` delays, cut by ``split``
    (:func:`tisearch.jobs.ensemble.plan_tasks`).
    """
    t_start = time.perf_counter()
    info = backend.current()
    setup, meta = build_setup(scenario, delay_days=delay_days, strategies=strategies, log=log,
                              progress=lambda *a, **k: None)
    check_against_currents(setup, scenario)
    if checkpoint is not None:
        checkpoint.start()  # only now: a scenario refused above leaves nothing behind
    n_real = scenario.ensemble.realizations
    tasks = plan_tasks(setup.strategies, n_real, scenario.ensemble.batch, workers if client is not None else 1,
                       delays, split)
    steps_per_batch = sum(int(np.ceil((w.end_s - w.start_s) / setup.step_s - 1e-9)) for w in setup.windows)
    bar = _progress_bar(steps_per_batch * len(tasks), label or scenario.name) if show_progress else None
    sims = []

    def make_sim():
        sims.append(GuardedSimulation(setup, t_ref=meta["t_splash"]))
        return sims[-1]

    def progress(n, w):
        if bar is not None:
            bar.update(n)
            bar.set_postfix_str(f"{','.join(setup.strategies)} | day {w.day + 1}/{len(setup.windows)}",
                                refresh=False)

    def on_task(t):
        if bar is not None and client is not None:
            bar.update(steps_per_batch)

    try:
        # the workers take this setup's grid: their setups skip the domain's probe drift (the same setup)
        job_here = None if job is None else {**job, "grid": setup.grid}
        pending = run_tasks(make_sim, tasks, delay_days=delay_days, strategies=setup.strategies,
                            checkpoint=checkpoint, client=client, job=job_here, on_task=on_task, progress=progress,
                            log=log, wait=False)
    except BaseException:
        if bar is not None:
            bar.close()
        raise

    def finish() -> tuple:
        try:
            run = pending()
        finally:
            if bar is not None:
                bar.close()
        runtime = time.perf_counter() - t_start
        attrs = _run_attrs(scenario, setup, meta, info, delay_days, runtime)
        ds = build_dataset(setup, meta, [run], setup.strategies, np.arange(n_real), attrs)
        _add_bounds(ds, setup, optimum, log, label or scenario.name)
        ds = _with_hypothesis_targets(ds, scenario)
        check_results(ds)  # never written with an infinity, or NaN where a number must be
        out_dir.mkdir(parents=True, exist_ok=True)
        write_atomic(ds, out_dir / "results.nc")
        write_run_trajectories(ds, out_dir)  # targets.nc, aircraft.nc: CF trajectories in lon/lat
        timings = {k: round(v, 2) for k, v in sims[0].timings.items()} if sims else {}
        where = (f" on {len(client.scheduler_info().get('workers', {}))} dask workers ({len(tasks)} tasks)"
                 if client is not None else "")
        log(f"{label or scenario.name}: {n_real} realizations in {runtime:.1f} s{where}; stage seconds {timings}")
        return ds, runtime

    return finish


def _progress_bar(total_steps: int, desc: str):
    """A tqdm bar on stderr counting the run's simulation steps."""
    from tqdm import tqdm

    return tqdm(total=total_steps, unit="step", file=sys.stderr, dynamic_ncols=True, desc=desc, mininterval=0.5)


def _run_attrs(scenario, setup, meta: dict, info, delay_days: int, runtime_s: float) -> dict:
    """The attributes of a run's results: the scenario and its TOML, backend, delay (days), currents,
    wall time (s), history, versions and the sweep width (m)."""
    from tisearch.config import scenario as scn

    return {"scenario": scenario.name, "scenario_toml": scn.to_toml(scenario),
            "backend": info.label,
            "precision": info.precision, "delay_days": int(delay_days), "currents": meta["currents"],
            "runtime_s": round(runtime_s, 1), "history": f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} "
            f"tisearch run {scenario.name}", **_versions(),
            # stored so the report needs no physics (effort per window = sweep width x track flown)
            "sweep_width_m": sweep_width_detection(setup.radius_m, setup.speed_ms, setup.t_detect_s)}


def _add_bounds(ds, setup, optimum: bool, log, name: str) -> None:
    """Add to ``ds`` what report.md compares the strategies with: the prior's effort bound and, with
    ``optimum``, each strategy's day bound on its own posterior (``day_bound``) and the whole search's
    optimum."""
    from tisearch.outputs.results import _station_s
    from tisearch.search.planner.density import relative_area_m2

    ds["effort_bound"] = (("day",), _effort_bounds(ds), {
        "long_name": "effort bound of the prior: probability in the densest area of the window's effort in the "
                     "smoothed density at its start (planner.effort_bound)", "units": "1"})
    effort, station = np.asarray(ds["effort"].values, np.float64), _station_s(setup)
    width = float(ds.attrs.get("sweep_width_m", np.nan))
    targets = day_targets(setup, ds)
    drift = np.asarray([t.drift_ms for t in targets], np.float64)
    relative = np.asarray([relative_area_m2(e, d, width, u) for e, d, u in zip(effort, station, drift, strict=True)])
    ds["target_drift_speed"] = (("day",), drift, {
        "long_name": "fastest target's speed over ground in the window", "units": "m s-1"})
    ds["relative_effort"] = (("day",), relative, {
        "long_name": "effort area relative to the water: sum over aircraft of (speed + target_drift_speed) x time "
                     "on station x sweep width", "units": "m2"})
    from tisearch.search.optimal import step_times

    if not optimum:  # the posteriors pass every tracer along every realization's tracks: minutes on area A
        return
    marks = step_times(setup, OPTIMUM_STEPS_PER_WINDOW)
    bound, posterior, n_tracers, post = day_bound(setup, ds, targets, relative, marks)
    ds["day_bound"] = (("strategy", "day"), bound, {
        "long_name": "day bound on the strategy's own posterior: share of its targets not yet found at the "
                     "window's start times day_bound_posterior, mean over realizations", "units": "1",
                     "tracers": n_tracers})
    ds["day_bound_posterior"] = (("strategy", "day"), posterior, {
        "long_name": "of the strategy's posterior at the window's start (the tracers weighted by what its tracks "
                     "missed, normalised), the mass in the densest relative_effort area of their histogram at "
                     "sweep-width cells, the larger at the window's start and end (search.optimal."
                     "posterior_day_bounds), mean over realizations", "units": "1", "tracers": n_tracers})
    if optimum:
        t_opt = time.perf_counter()
        b = optimal_pos(setup, relative, width, positions=post.marks)
        common = {"units": "1", "steps_per_window": OPTIMUM_STEPS_PER_WINDOW, "law": "definite",
                  "sets": b.sets, "tracers_per_set": b.tracers_per_set}
        ds["optimal_pos"] = (("day",), b.upper, {
            "long_name": "optimal probability of success of the whole search by each window's end, upper "
                         "estimate: the mean over disjoint tracer sets of their paths' linear programme of "
                         "relative_effort, definite-range detection law (search.optimal.path_bracket)",
            "estimate": "upper", **common})
        ds["optimal_pos_se"] = (("day",), b.upper_se, {
            "long_name": "standard error of optimal_pos over the tracer sets", **common})
        ds["optimal_pos_lower"] = (("day",), b.lower, {
            "long_name": "optimal probability of success of the whole search by each window's end, lower "
                         "estimate: each tracer set's programme coverage judged on the other tracers, mean over "
                         "sets (search.optimal.path_bracket)", "estimate": "lower", **common})
        ds["optimal_pos_lower_se"] = (("day",), b.lower_se, {
            "long_name": "standard error of optimal_pos_lower", **common})
        log(f"{name}: optimum of the whole search in {time.perf_counter() - t_opt:.1f} s")


def _effort_bounds(ds) -> np.ndarray:
    """Each window's bound: the mass in the densest ``effort`` m2 of the window-start density as saved."""
    from tisearch.search.planner import effort_bound

    dA = float(ds.attrs["dx_m"]) ** 2
    return np.asarray([effort_bound(ds["density_day"].values[d], dA, float(z)) if np.isfinite(z) else np.nan
                       for d, z in enumerate(ds["effort"].values)], np.float64)


def day_targets(setup, ds) -> list:
    """The run's targets at every window's start and end (:func:`tisearch.search.optimal.window_targets`)."""
    from tisearch.search.optimal import window_targets

    return window_targets(setup, np.asarray(ds["realization"].values))


def detection_seconds(ds) -> dict:
    """Per strategy, (realization, target) detection times in seconds since the splash (NaN: never found)."""
    t = np.asarray(ds["detection_time"].values).astype("datetime64[ns]")
    t0 = np.datetime64(str(ds.attrs["splash_time"]), "ns")
    sec = np.where(np.isnat(t), np.nan, (t - t0) / np.timedelta64(1, "s"))
    return {str(n): sec[k] for k, n in enumerate(ds["strategy"].values)}


DAY_BOUND_REALIZATIONS = 8  # realizations whose posteriors estimate a strategy's day bound


def day_bound(setup, ds, targets, relative_m2, marks_s=()) -> tuple:
    """(strategy, day) each strategy's day bound on its own posterior, from the setup's tracers.

    The tracers weighted by what the strategy's recorded tracks missed before each window
    (:func:`tisearch.search.optimal.tracer_posterior`: the paper's exposure law, or the definite range of
    half the fleet's sweep width) give the normalised posterior; its bound ``q``
    (:func:`tisearch.search.optimal.posterior_day_bounds`, histograms of sweep-width cells,
    ``ds.attrs['sweep_width_m']``) is the most the window's effort ``relative_m2`` (m2) can find of what is
    left. The day bound is the mean over realizations of q times the share of the realization's targets not
    found by the window's start, each realization's q from its own tracks (the first
    ``DAY_BOUND_REALIZATIONS`` realizations). ``targets`` is unused (kept for
    callers of the sample bound).

    Returns
    -------
    bound, posterior : ndarray
        (strategy, day): the unconditional bound (a probability) and the realizations' mean q.
    tracers : int
        Tracers the posteriors take.
    posterior : TracerPosterior or None
        The tracers' drift, with their positions at ``marks_s`` (s since the splash) for the optimum.
    """
    from tisearch.search.optimal import posterior_day_bounds, tracer_posterior

    S, D = ds.sizes["strategy"], ds.sizes["day"]
    width = float(ds.attrs.get("sweep_width_m", np.nan))
    if not np.isfinite(width):
        return np.full((S, D), np.nan), np.full((S, D), np.nan), 0, None
    if setup.paper_detection:
        radius, rate = float(setup.radius_m), 1.0 / float(setup.t_detect_s)
    else:
        radius, rate = 0.5 * width, np.inf
    t = np.asarray(ds["track_time"].values).astype("datetime64[ns]")
    t_s = (t - np.datetime64(str(ds.attrs["splash_time"]), "ns")) / np.timedelta64(1, "s")
    xy = np.stack([np.asarray(ds["agent_x"].values, np.float64), np.asarray(ds["agent_y"].values, np.float64)],
                  axis=-1)  # (strategy, realization, track_time, agent, 2)
    # each realization's posterior costs a pass of every tracer along its tracks: the bound is estimated on the
    # first DAY_BOUND_REALIZATIONS (the same expectation, a wider Monte-Carlo error on a long run)
    R = min(xy.shape[1], DAY_BOUND_REALIZATIONS)
    keys, tracks = np.zeros((S, R), np.int64), {}
    for s in range(S):
        for r in range(R):
            same = [k for k, v in tracks.items() if v.shape == xy[s, r].shape and np.array_equal(v, xy[s, r],
                                                                                                  equal_nan=True)]
            if same:
                keys[s, r] = same[0]
            else:
                keys[s, r] = len(tracks)
                tracks[len(tracks)] = xy[s, r]
    post = tracer_posterior(setup, tracks, t_s, radius, rate, marks_s=marks_s)
    q = {k: posterior_day_bounds(post, k, relative_m2, width) for k in tracks}
    det = detection_seconds(ds)
    bound, mean_q = np.full((S, D), np.nan), np.full((S, D), np.nan)
    for s, name in enumerate(ds["strategy"].values):
        d_s = np.asarray(det[str(name)], np.float64)
        left = np.stack([np.mean(~(d_s[:R] <= w.start_s), axis=1) for w in setup.windows], axis=1)  # (R, D)
        qs = np.stack([q[k] for k in keys[s]])  # (R, D)
        bound[s] = np.mean(np.where(left > 0, left * np.nan_to_num(qs, nan=1.0), 0.0), axis=0)
        mean_q[s] = np.mean(qs, axis=0)
    bound[:, ~np.isfinite(np.asarray(relative_m2, np.float64))] = np.nan
    return np.minimum(bound, 1.0), mean_q, int(post.x0.shape[1]), post


def optimal_pos(setup, effort_m2, cell_m: float, steps_per_window: int = OPTIMUM_STEPS_PER_WINDOW,
                positions=None, sets: int | None = None, max_per_set: int | None = None, pool: int | None = None):
    """The whole search's optimum under the definite-range law, bracketed, cumulative by each window's end.

    The linear programme of the tracers' paths (:func:`tisearch.search.optimal.path_bracket`): the tracers
    on a lattice of ``cell_m`` cells at each step (:func:`tisearch.search.optimal.lattice_paths`), each
    window's effort cut in ``steps_per_window`` steps, placed anywhere, each target found at most with
    probability min(1, its summed coverage). The tracers are cut into ``sets`` disjoint sets of at most
    ``max_per_set``: the programmes of ``pool`` sets together give an upper estimate of the optimum, each
    set's judged on the others a lower one (defaults ``OPTIMUM_SETS``, ``OPTIMUM_TRACERS_PER_SET``,
    ``OPTIMUM_POOL``, read at the call).

    Parameters
    ----------
    setup : SimulationSetup
    effort_m2 : array_like
        (windows,) effort area of each window (m2): the results' ``relative_effort``.
    cell_m : float
        Lattice cell side (m): the sweep width.
    steps_per_window : int
    positions : ndarray, optional
        (T, 2, K) the tracers at the steps' middles, from the day bound's drift; None: drifted here.
    sets, max_per_set, pool : int, optional
        M, the most N, and the sets one upper programme takes.

    Returns
    -------
    PathBracket
        (windows,) estimates; NaN throughout where an effort is not a number.
    """
    from tisearch.search.optimal import PathBracket, lattice_paths, path_bracket

    sets = OPTIMUM_SETS if sets is None else int(sets)
    effort = np.asarray(effort_m2, np.float64)
    if not np.all(np.isfinite(effort)) or not np.isfinite(cell_m):
        nan = np.full(effort.size, np.nan)
        return PathBracket(nan, nan, nan, nan, int(sets), 0)
    cells, step_effort, day = lattice_paths(setup, effort, cell_m, steps_per_window, positions)
    b = path_bracket(cells, step_effort, cell_m**2, day, sets=sets,
                     max_per_set=OPTIMUM_TRACERS_PER_SET if max_per_set is None else max_per_set,
                     pool=OPTIMUM_POOL if pool is None else pool)

    def pad(v):
        return np.pad(v, (0, max(0, effort.size - v.size)), mode="edge")[:effort.size]

    return PathBracket(pad(b.upper), pad(b.upper_se), pad(b.lower), pad(b.lower_se), b.sets, b.tracers_per_set)


def _with_hypothesis_targets(ds, scenario):
    """``ds`` with ``hypothesis_targets`` (hypothesis,): the targets of each ``[[hypotheses]]`` entry.

    The targets of every realization are drawn in blocks, hypothesis by hypothesis, in this order
    (:meth:`tisearch.search.prior.MixturePrior.targets`); a scenario without hypotheses adds nothing.
    """
    from tisearch.search.prior import apportion

    hyps = list(scenario.hypotheses)
    if not hyps or "target" not in ds.dims:
        return ds
    counts = apportion([float(h.weight) for h in hyps], int(ds.sizes["target"]))  # as MixturePrior.counts
    ds = ds.assign_coords(hypothesis=("hypothesis", [str(h.label or h.kind) for h in hyps],
                                      {"long_name": "hypothesis of the mixture prior ([[hypotheses]] label)"}))
    ds["hypothesis_weight"] = (("hypothesis",), np.asarray([float(h.weight) for h in hyps], np.float64), {
        "long_name": "weight of the hypothesis in the scenario", "units": "1"})
    ds["hypothesis_targets"] = (("hypothesis",), np.asarray(counts, np.int32), {
        "long_name": "targets of each realization drawn from the hypothesis, in target order", "units": "1"})
    return ds


def settings_digest(scenario, strategies=None) -> str:
    """The hash that decides whether an output folder's unfinished run is this one (to resume it)."""
    from tisearch.config import scenario as scn

    info = backend.current()
    return ckpt.settings_hash(scn.to_toml(scenario), strategies=list(strategies or ()), backend=info.label,
                              precision=info.precision, tisearch=__version__)


def run_scenario(scenario, out_dir, strategies=None, video=False, log=print, show_progress=True,
                 command: str | None = None, overwrite: bool = False, scheduler: str | None = None,
                 workers: int | None = None, split: str = "realizations", optimum: bool = False) -> dict:
    """Run every delay of a scenario, write results, figures and report.md (and a video).

    Parameters
    ----------
    overwrite : bool
        Replace a finished run (or an unfinished one of other settings) in ``out_dir``;
        without it such a folder is an :class:`InputError` and is left untouched. An
        unfinished run of the same settings is always resumed.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a dask.distributed scheduler to run the batches on.
    workers : int, optional
        Start a local Dask cluster of this many worker processes for the batches.
    split : str
        How tasks on workers are cut: ``"realizations"`` or ``"strategies"``
        (:func:`tisearch.jobs.ensemble.plan_tasks`).
    optimum : bool
        Also store the whole search's optimum (``optimal_pos``, :func:`optimal_pos`). Off by default: the
        forward-and-backward sweeps cost about as much as a small run
        (benchmarks/studies/optimum_fraction.py).
    """
    from tisearch.outputs import figures, report

    out_dir = Path(out_dir)
    digest = settings_digest(scenario, strategies)
    checkpoint = ckpt.prepare(out_dir, digest, overwrite=overwrite)
    client = job = None
    n_workers = 1
    if scheduler or workers:
        client = connect(scheduler, workers)
        n_workers = max(1, len(client.scheduler_info().get("workers", {}))) if scheduler else int(workers)
        info = backend.current()
        job = {"scenario": scenario, "strategies": tuple(strategies) if strategies else None,
               "backend": info.requested, "precision": info.precision, "digest": digest}
        # the workers start their backends while this process builds its setup (the futures are kept:
        # a released one is cancelled)
        _warm = warm_workers(client, info.requested, info.precision)
    delays = list(scenario.search.delays_days) or [0]
    results = {}
    t0 = time.perf_counter()

    def where(d):
        return (out_dir if len(delays) == 1 else out_dir / f"delay-{d:02d}d",
                scenario.name if len(delays) == 1 else f"{scenario.name} +{d}d")

    try:
        def start(d):
            sub, label = where(d)
            return start_one(scenario, sub, d, strategies, log, show_progress, label, checkpoint=checkpoint,
                             client=client, job=job, workers=n_workers, delays=len(delays), split=split,
                             optimum=optimum)

        # on workers every delay's tasks are started before any is waited for: the workers take
        # them in turn, so the delays' runs fill the workers together; here each runs in turn
        started = {d: start(d) for d in delays} if client is not None else {}
        for i, d in enumerate(delays):
            sub, _ = where(d)
            finish = started.pop(d) if d in started else start(d)
            ds, rt = finish()
            results[f"{d} days"] = ds
            if client is not None and i == len(delays) - 1:
                # every task is in: the local cluster goes before the last figures. Its scheduler runs in
                # this process, and left open while the figures held the interpreter, a worker's heartbeat
                # could fail and print a traceback at the close
                close(client)
                client = None
            figures.make_all(ds, sub)
            report.write_report(ds, sub / "report.md", runtime_s=rt, command=command)
            if video:
                from tisearch.outputs.render import render_video

                info = render_video(ds, sub / "search.mp4", log=log)
                log(f"video: {info['path']} ({info['frames']} frames, {info['codec']})")
    finally:
        if client is not None:
            close(client)
    if len(delays) > 1:
        strategy = "mdsmc" if "mdsmc" in results[next(iter(results))].strategy.values else None
        if strategy:
            figures.plot_delayed(results, out_dir / "delayed_search.png", strategy=strategy)
        first = next(iter(results.values()))
        report.write_report(first, out_dir / "report.md", runtime_s=time.perf_counter() - t0, command=command,
                            delayed=results)
    checkpoint.finish({"scenario": scenario.name, "delays_days": delays, "command": command,
                       "runtime_s": round(time.perf_counter() - t0, 1)})
    return results
