"""Resource guard: a job that would not fit the machine's memory or disk is refused before it starts.

Each job kind has an estimator built from the scenario's resolved sizes (realizations, targets,
strategies, aircraft, search steps, grid cells, tracers): the bytes of its host arrays and device
fields at the peak of one process (this one, or each Dask worker), and the bytes of the files it
writes. :func:`check` compares them with the memory available (``/proc/meminfo`` MemAvailable, or
psutil, and the cgroup limit ``/sys/fs/cgroup/memory.max`` when lower) and the free disk of the
output folder, and raises :class:`ResourceError` with the estimate.

Environment: ``TISEARCH_GUARD=0`` turns the check off (the CLI's ``--no-guard``);
``TISEARCH_MEMORY_LIMIT_BYTES`` and ``TISEARCH_DISK_LIMIT_BYTES`` stand for the memory available and
the free disk (tests force a refusal with them without allocating anything).

The estimate is an upper bound of the peak resident memory a job adds (``tests/test_guard_sizes.py``
compares it with the measured peak of real small and medium jobs, run, plan, render and drift --points: at
least 0.8 and at most 3 times it).

With ``--backend gpu`` (or ``auto``) the fields a job allocates on the device (``Estimate.device_bytes``) are
compared with the device's free memory too (``nvidia-smi``, or ``TISEARCH_DEVICE_MEMORY_LIMIT_BYTES``).
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from tisearch.errors import TisearchError

#: the bytes a run's process adds besides its arrays: the modules a run imports (xarray, scipy, matplotlib),
#: the compiled kernels, the currents and the figures; ``tests/test_guard_sizes.py`` measures it
RUN_FIXED_BYTES = 320 * 2**20
#: a Dask worker process before its task: the interpreter, Taichi and the modules (its own, apart from the client)
WORKER_PROCESS_BYTES = 400 * 2**20
#: a drift job's fixed bytes (the currents and the figure), measured as RUN_FIXED_BYTES
DRIFT_FIXED_BYTES = 250 * 2**20
#: the files a run writes besides those sized here (figures, report, targets.nc)
RUN_FILES_FIXED_BYTES = 20 * 2**20
#: copies of the aircraft tracks at the peak: the recorder's lists and its (R, K, A, 2) array, the merged and
#: stacked results, and the lon/lat copies of aircraft.nc
TRACK_COPIES = 5
#: (R, ny, nx) grids each realization of a steered strategy holds besides its coverage: the mismatch, the
#: coefficients Lambda_k s_k, the potential u and the refreshes' s0
STEERED_GRIDS = 4
#: tisearch.outputs.results.SUCCESS_EVERY_S (its module imports xarray, seconds the guard does not spend)
SUCCESS_EVERY_S = 300.0
#: a tracer's fields: x, y (f64), its state (i8), its leeway streams and the integrator's stages (f64)
TRACER_BYTES = 2 * 8 + 1 + 4 * 8 + 6 * 8
#: (ny, nx) fields the density of the tracers takes on the device: p, its kernel estimate's work and the mask
DENSITY_GRIDS = 3


class ResourceError(TisearchError):
    """A job would not fit the machine; the message gives the estimate and what to lower."""


@dataclass(frozen=True)
class Estimate:
    """What a job needs, in bytes.

    Attributes
    ----------
    job : str
        ``"run demo"``, ``"drift demo"``...
    memory_bytes : int
        Peak resident memory the job adds on this machine: this process's plus each local worker's (B).
    disk_bytes : int
        Bytes of the files the job writes into its output folder (B).
    count : str
        The size that drives it, in words (``"1000000000 realizations"``).
    advice : str
        What to lower, for the refusal's message.
    parts : dict
        The estimate's terms (B), for the curious.
    device_bytes : int
        Bytes of the fields the job allocates on the compute device at once (B): with a GPU backend they
        must fit its memory besides the host's.
    """

    job: str
    memory_bytes: int
    disk_bytes: int
    count: str
    advice: str
    parts: dict = field(default_factory=dict)
    device_bytes: int = 0


def human(n: float) -> str:
    """Bytes in decimal units, three digits (``4.1 TB``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 999.5 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover


def _env_bytes(name: str) -> int | None:
    v = os.environ.get(name)
    if v is None or not v.strip():
        return None
    try:
        n = int(float(v))
        if n < 0:
            raise ValueError
        return n
    except ValueError:
        from tisearch.errors import InputError

        raise InputError(name, "environment variable", "a whole number of bytes >= 0", got=repr(v)) from None


def memory_available() -> int | None:
    """Bytes of memory this process may still take (B): ``TISEARCH_MEMORY_LIMIT_BYTES``, else the lower of
    MemAvailable (``/proc/meminfo``, or psutil) and what the cgroup's ``memory.max`` leaves; None if unknown."""
    forced = _env_bytes("TISEARCH_MEMORY_LIMIT_BYTES")
    if forced is not None:
        return forced
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            import psutil

            avail = int(psutil.virtual_memory().available)
        except ImportError:
            pass
    cg = Path("/sys/fs/cgroup")
    try:
        limit = (cg / "memory.max").read_text().strip()
        if limit != "max":
            left = int(limit) - int((cg / "memory.current").read_text().strip())
            avail = left if avail is None else min(avail, left)
    except (OSError, ValueError):
        pass
    return avail


def disk_free(path) -> int | None:
    """Free bytes where ``path`` (or its nearest existing parent) lies (B): ``TISEARCH_DISK_LIMIT_BYTES`` or
    :func:`shutil.disk_usage`; None if unknown."""
    forced = _env_bytes("TISEARCH_DISK_LIMIT_BYTES")
    if forced is not None:
        return forced
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return int(shutil.disk_usage(p).free)
    except OSError:
        return None


def device_memory_available() -> int | None:
    """Free bytes of the GPU a job would take (B): ``TISEARCH_DEVICE_MEMORY_LIMIT_BYTES``, else the first visible
    CUDA device's free memory as ``nvidia-smi`` reports it; None without either (no device, or not CUDA)."""
    import subprocess

    forced = _env_bytes("TISEARCH_DEVICE_MEMORY_LIMIT_BYTES")
    if forced is not None:
        return forced
    nvsmi = shutil.which("nvidia-smi")
    if nvsmi is None:
        return None
    dev = (os.environ.get("CUDA_VISIBLE_DEVICES") or "0").split(",")[0].strip() or "0"
    try:
        out = subprocess.run([nvsmi, "--query-gpu=memory.free", "--format=csv,noheader,nounits", "-i", dev],
                             capture_output=True, text=True, timeout=10)
        return int(float(out.stdout.strip().splitlines()[0])) * 2**20 if out.returncode == 0 else None
    except (OSError, ValueError, IndexError, subprocess.SubprocessError):
        return None


def enabled() -> bool:
    """False when ``TISEARCH_GUARD`` is 0/off/false/no (the expert's override)."""
    return os.environ.get("TISEARCH_GUARD", "1").strip().lower() not in ("0", "off", "false", "no")


def check(est: Estimate, out_dir, backend: str | None = None) -> None:
    """Raise :class:`ResourceError` if ``est`` needs more memory than is available or more disk than is free
    at ``out_dir``, or, with ``backend`` ``"gpu"`` or ``"auto"``, more device memory than the GPU has free
    (:func:`device_memory_available`); nothing when the guard is off (:func:`enabled`) or the machine's
    figures are unknown."""
    if not enabled():
        return
    mem = memory_available()
    if mem is not None and est.memory_bytes > mem:
        raise ResourceError(f"{est.job}: {est.count} need about {human(est.memory_bytes)} of memory (the machine "
                            f"has {human(mem)} available); {est.advice} (or TISEARCH_GUARD=0 to run anyway)")
    dev = device_memory_available() if backend in ("gpu", "auto") and est.device_bytes else None
    if dev is not None and est.device_bytes > dev:
        raise ResourceError(f"{est.job}: {est.count} need about {human(est.device_bytes)} of GPU memory (the "
                            f"device has {human(dev)} free); {est.advice}, or --backend cpu (or TISEARCH_GUARD=0 "
                            "to run anyway)")
    disk = disk_free(out_dir)
    if disk is not None and est.disk_bytes > disk:
        raise ResourceError(f"{est.job}: {est.count} need about {human(est.disk_bytes)} of disk in {out_dir} (it has "
                            f"{human(disk)} free); {est.advice} (or TISEARCH_GUARD=0 to run anyway)")


def _windows_s(scenario, delay_days: int) -> list[tuple[float, float, int]]:
    """(start, end) seconds since the splash and the aircraft of each search window."""
    import numpy as np

    t0 = np.datetime64(scenario.splash.time, "ns")
    return [(float((a - t0) / np.timedelta64(1, "s")), float((b - t0) / np.timedelta64(1, "s")), int(n))
            for a, b, n in scenario.windows(delay_days)]


def run_sizes(scenario) -> dict:
    """The resolved sizes a run's arrays are made of (the largest delay's), without building its setup.

    Returns
    -------
    dict
        ``cells`` (grid cells, an upper bound: ``grid_cells`` squared), ``targets``, ``strategies``,
        ``steered`` (of them), ``aircraft`` (the largest fleet), ``steps`` (search steps of all windows),
        ``track_samples``, ``frames`` (density and target frames) and ``success_times``.
    """
    from tisearch.search.recorder import FRAME_IN_WINDOW_S, FRAME_OUTSIDE_S, TRACK_EVERY_S
    from tisearch.search.strategies.registry import REGISTRY

    s = scenario.search
    best = None
    for d in list(s.delays_days) or [0]:
        wins = _windows_s(scenario, d)
        steps = sum(math.ceil((b - a) / s.step_s - 1e-9) for a, b, _ in wins)
        tracks = sum(math.ceil((b - a) / TRACK_EVERY_S) + 1 for a, b, _ in wins)
        frames = sum(math.ceil((b - a) / FRAME_IN_WINDOW_S) + 1 for a, b, _ in wins)
        frames += math.ceil(max(wins[-1][1], 0.0) / FRAME_OUTSIDE_S) + 1
        success = math.ceil((wins[-1][1] - wins[0][0] + 7200.0) / SUCCESS_EVERY_S) + 1
        if best is None or steps > best[0]:
            best = (steps, tracks, frames, success, wins)
    steps, tracks, frames, success, wins = best
    strategies = tuple(s.strategies)
    return {"cells": int(s.grid_cells) ** 2, "targets": int(scenario.targets.count), "strategies": len(strategies),
            "steered": sum(1 for n in strategies if n in REGISTRY and REGISTRY[n].family == "steered"),
            "aircraft": max([n for *_, n in wins] + [1]), "steps": steps, "track_samples": tracks,
            "frames": frames, "success_times": success, "delays": len(list(s.delays_days) or [0])}


def _task_realizations(n_real: int, batch: int, workers: int, delays: int) -> int:
    """The most realizations one process holds at once (:func:`tisearch.jobs.ensemble.plan_tasks`)."""
    if workers <= 1:
        return min(n_real, batch or n_real)
    k = workers // math.gcd(workers, max(1, delays))
    return min(n_real, batch or -(-n_real // k))


def estimate_run(scenario, workers: int = 1, precision: str = "f32", job: str | None = None) -> Estimate:
    """The peak memory and the files of ``tisearch run`` (:func:`tisearch.jobs.run.run_scenario`).

    Parameters
    ----------
    scenario : tisearch.config.scenario.Scenario
        The resolved scenario (realizations and batch as the run takes them).
    workers : int
        Local Dask worker processes (1: the batches run in this process).
    precision : str
        ``"f32"`` or ``"f64"``: the bytes of a grid cell and of a coverage weight.
    job : str, optional
        The job's name in the message (default ``"run SCENARIO"``).

    Returns
    -------
    Estimate
        ``memory_bytes``: this process's fixed bytes, one batch's state (every strategy's coverage grid
        and segments, the steered strategies' grids, detections, tracks), every realization's results
        (detection times, tracks and their copies, success curves) and each worker's process and batch;
        ``disk_bytes``: results.nc, aircraft.nc and the batches' checkpoint files.
    """
    z = run_sizes(scenario)
    f = 8 if precision == "f64" else 4
    n = int(scenario.ensemble.realizations)
    batch = int(scenario.ensemble.batch)
    G, M, S, A = z["cells"], z["targets"], z["strategies"], z["aircraft"]
    K, F, T = z["track_samples"], z["frames"], z["success_times"]
    cap = A * z["steps"] + 1  # a coverage's segments (Context.capacity)
    # one realization's state while its batch runs: per strategy the coverage grid, its segments (first, last,
    # weight, grouped flag), their vertices (x, y f64, state i8, two a segment) and the recorder's tracks;
    # per steered strategy its grids; the targets (positions, thresholds, keyframes) and detections
    per_strategy = G * f + cap * (9 + f) + 2 * cap * 17 + K * A * 2 * 4 * 2
    task_one = S * per_strategy + z["steered"] * STEERED_GRIDS * G * f + M * 64 + S * M * (2 * f + 8)
    # one realization's results, kept for every realization by the process that writes them: detection times
    # (seconds, datetime64, the mask), tracks and their copies, success curves
    result_one = S * M * (8 + 8 + 8) + S * K * A * 2 * 4 * TRACK_COPIES + S * T * 4
    frames = F * G * 4 * 3  # the density frames: the recorder's list, the stacked array, the Dataset's copy
    here = _task_realizations(n, batch, workers, z["delays"])
    parts = {"fixed": RUN_FIXED_BYTES, "frames": frames, "results": n * result_one}
    if workers <= 1:
        parts["batch"] = here * task_one
    else:
        parts["workers"] = workers * (WORKER_PROCESS_BYTES + RUN_FIXED_BYTES + frames + here * (task_one
                                                                                                + result_one))
    disk_one = S * M * 8 + S * K * A * 2 * (4 + 8) + S * T * 4  # results.nc, aircraft.nc (lon/lat)
    disk = z["delays"] * (RUN_FILES_FIXED_BYTES + F * G * 4 + 2 * n * disk_one)  # + the .partial batches
    job = job or f"run {scenario.name}"
    # on the device: a batch's state (the realizations it holds), the tracers and the density grid
    device = here * task_one + int(scenario.drift.tracers) * TRACER_BYTES + G * f * DENSITY_GRIDS
    return Estimate(job, int(sum(parts.values())), int(disk), f"{n} realizations",
                    "lower --realizations, or --batch (realizations a batch), or --workers", parts, int(device))


def estimate_drift(scenario, grid_cells: int = 400) -> Estimate:
    """The peak memory and files of ``tisearch drift SCENARIO`` (:func:`tisearch.jobs.drift.drift_scenario`):
    the tracers' positions, states, leeway streams and the drift's stages, and the density grid."""
    n = int(scenario.drift.tracers)
    grid = grid_cells * grid_cells * (4 + 8 * 3)  # density f32, lon, lat and the kernel density's f64 work
    return Estimate(f"drift {scenario.name}", DRIFT_FIXED_BYTES + n * TRACER_BYTES + grid,
                    RUN_FILES_FIXED_BYTES + grid_cells * grid_cells * 20, f"{n} tracers",
                    "lower drift.tracers in the scenario", device_bytes=n * TRACER_BYTES)


def estimate_points(n_points: int, n_times: int) -> Estimate:
    """``tisearch drift --points``: trajectories (lon, lat f32 and a state) of ``n_points`` at ``n_times``
    output times, written block by block (a block of ``TIME_BLOCK`` times held at once)."""
    from tisearch.jobs.drift import TIME_BLOCK

    per_point = 2 * 8 + 1 + 6 * 8 + 2 * TIME_BLOCK * (4 + 4 + 1)
    return Estimate("drift --points", DRIFT_FIXED_BYTES + n_points * per_point, n_points * n_times * 9,
                    f"{n_points} points at {n_times} output times", "lower the points or raise --output-every",
                    device_bytes=n_points * TRACER_BYTES)


def estimate_sweep(scenario, sets: list[str], workers: int = 1, precision: str = "f32") -> Estimate:
    """``tisearch sweep``: its cells run one after another, so the peak memory is the largest cell's run
    (:func:`estimate_run`) and the disk is every cell's files together."""
    from tisearch.jobs.sweep import build_axes, cell_scenario, cells

    axes, fixed = build_axes(scenario, sets)
    runs = [estimate_run(cell_scenario(scenario, axes, idx, fixed), workers, precision) for idx in cells(axes)]
    big = max(runs, key=lambda e: e.memory_bytes)
    return Estimate(f"sweep {scenario.name}", big.memory_bytes, sum(e.disk_bytes for e in runs),
                    f"{len(runs)} cells (the largest of {big.count})",
                    "lower --realizations, or --batch, or the swept values", {"largest cell": big.memory_bytes})


#: a plan's process besides its arrays: RUN_FIXED_BYTES' modules and kernels, and the exports' (matplotlib's
#: briefing sheets and PDF, the GeoTIFF writer); ``tests/test_guard_sizes.py`` measures it
PLAN_FIXED_BYTES = 420 * 2**20
#: a plan's bytes per tracer (its drift's state, the copies its search-grid sizing and its sub-sampled detection
#: samples keep, the planner's KD-trees over them); ``tests/test_guard_sizes.py`` measures it at 10^6 tracers
PLAN_TRACER_BYTES = 700
#: a plan's fixed files besides those sized here: tracks (GPX, GeoJSON, KML), plan.png, plan.md, sap.md
PLAN_FILES_FIXED_BYTES = 10 * 2**20
#: one aircraft's briefing sheet, its PNG and its PDF (a page with a map each)
BRIEFING_BYTES = 2 * 2**20
#: (ny, nx) grids the planner holds at once: the raw and searched density, their survival, the prior and
#: the posterior of the allocation, and the planner's coverage
PLAN_GRIDS = 6
#: the bytes of a rendered frame on disk over its raw w x h x 3 bytes: PNG (a map with flat colours) and video
PNG_FACTOR = 0.25
VIDEO_FACTOR = 0.02
#: raw (h, w, 3) frames the renderer holds at once: the figure's canvas, its RGB copy and the encoder's BGR one
RENDER_FRAME_COPIES = 4
#: the render's fixed bytes: matplotlib, the results file's arrays a scene reads, the cached backgrounds;
#: ``tests/test_guard_sizes.py`` measures it
RENDER_FIXED_BYTES = 180 * 2**20


def estimate_plan(scenario) -> Estimate:
    """``tisearch plan``: one search window (:func:`tisearch.jobs.plan.plan_window`).

    Returns
    -------
    Estimate
        ``memory_bytes``: the fixed bytes, the tracers (`PLAN_TRACER_BYTES` each), the
        planner's grids (``PLAN_GRIDS`` grids of ``search.grid_cells`` squared cells, f64) times the windows,
        the flow map (x, y end points of every cell, f64) and each aircraft's route samples;
        ``disk_bytes``: the exports, probability.tif (f32 cells) and a briefing sheet per aircraft.
    """
    z = run_sizes(scenario)
    n = int(scenario.drift.tracers)
    G, A = z["cells"], z["aircraft"]
    windows = max(1, len(list(scenario.search.days)))  # an upper bound: plan holds the one window planned
    parts = {"fixed": PLAN_FIXED_BYTES, "tracers": n * PLAN_TRACER_BYTES, "grids": windows * PLAN_GRIDS * G * 8,
             "flow map": G * 2 * 8, "routes": A * z["steps"] * 2 * 8 * 4}
    disk = PLAN_FILES_FIXED_BYTES + G * 4 + A * BRIEFING_BYTES
    device = n * TRACER_BYTES + G * 8 * DENSITY_GRIDS + parts["flow map"]
    return Estimate(f"plan {scenario.name}", int(sum(parts.values())), int(disk),
                    f"{G} grid cells, {n} tracers and {A} aircraft",
                    "lower search.grid_cells or drift.tracers in the scenario", parts, int(device))


def estimate_render(n_frames: int, width: int, height: int, png_frames: bool) -> Estimate:
    """``tisearch render``: ``n_frames`` frames of ``width`` x ``height`` pixels (px).

    Returns
    -------
    Estimate
        ``memory_bytes``: the fixed bytes and ``RENDER_FRAME_COPIES`` raw frames (3 bytes a pixel);
        ``disk_bytes``: the video (``VIDEO_FACTOR`` of the raw frames) and, with ``--frames``, the PNGs
        (``PNG_FACTOR`` of them).
    """
    raw = int(width) * int(height) * 3
    disk = n_frames * raw * (VIDEO_FACTOR + (PNG_FACTOR if png_frames else 0.0))
    return Estimate("render", RENDER_FIXED_BYTES + RENDER_FRAME_COPIES * raw, int(disk),
                    f"{n_frames} frames of {width}x{height}" + (" (and their PNGs)" if png_frames else ""),
                    "lower --size, --fps, or raise --speed" + ("; or leave out --frames" if png_frames else ""),
                    {"frames": RENDER_FRAME_COPIES * raw})


def render_frames(results, fps: float, speed: float) -> int | None:
    """Frames ``tisearch render`` would write for a results folder or file
    (:func:`tisearch.outputs.render.frames.frame_times`); None where the file is not there to read (the render
    itself names the problem)."""
    p = Path(results)
    p = p / "results.nc" if p.is_dir() else p
    if not p.is_file():
        return None
    import xarray as xr

    from tisearch.outputs.render.frames import frame_times

    try:
        with xr.open_dataset(p) as ds:
            return int(len(frame_times(ds, fps, speed)))
    except (OSError, ValueError, KeyError, TisearchError):
        return None


def points_sizes(points_csv, start, until, dt_s: float, output_every_s: float | None) -> tuple[int, int] | None:
    """(points, output times) of ``tisearch drift --points``: the CSV's data lines and the output times from
    ``start`` to ``until`` (datetime64) every ``output_every_s`` (s; default the first multiple of ``dt_s`` at
    least 3600 s), the end included; None where the CSV cannot be read (the drift names the problem)."""
    import numpy as np

    try:
        with open(points_csv, "rb") as f:
            n = max(0, sum(1 for line in f if line.strip()) - 1)  # less the header
    except OSError:
        return None
    if not (math.isfinite(dt_s) and dt_s > 0):
        return None
    every = dt_s * math.ceil(3600.0 / dt_s - 1e-9) if output_every_s is None else float(output_every_s)
    if not (math.isfinite(every) and every > 0):  # the drift refuses such an interval itself
        return None
    span = abs(float((np.datetime64(until, "s") - np.datetime64(start, "s")) / np.timedelta64(1, "s")))
    return n, int(math.ceil(span / max(every, dt_s) - 1e-9)) + 1
