"""The web application's long jobs: the drift over time and the plan, each in its own process.

Taichi holds one runtime per process, so every job gets a spawned process of its own: a
``concurrent.futures.ProcessPoolExecutor`` of one worker per job (`JobRunner`), at most
``slots`` of them at once (a case's plan may take the process of the case's last plan, which keeps
the window's start states); the request that starts a job returns at once. The worker writes
its progress to ``progress.json`` in the job's folder (atomically), which the server reads when
polled. Cancelling a running job ends its process: the job's files are written whole or not at
all (`tisearch.web.store.write_atomic`, the plan's own atomic folder), so nothing half-written
is left.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from tisearch.web.store import CaseStore, write_atomic

JOB_KINDS = ("drift", "plan", "compare", "video", "fetch")
CURVE_POINTS = 200  # samples of each success-over-time curve sent to the page
MAX_FRAMES = 40  # time slider steps of a drift: enough to play, few enough to load at once
RASTER_PX = 256  # width and height of each density image (px)
STATE_DIR = "state"  # a case's window start states (tisearch.jobs.plan_state), beside its scenario
KEPT_PROCESSES = 2  # cases whose last plan's process is kept for their next plan (each holds Taichi and states)
CONTAINMENT = (0.5, 0.9)  # the probability the containment contours enclose
#: what a spare worker imports before its job: the kernels first (Taichi's decorators scan the modules loaded)
WARM_MODULES = ("tisearch.kernels.drift", "tisearch.kernels.search", "tisearch.config.assemble", "tisearch.jobs.plan",
                "tisearch.search.engine", "tisearch.jobs.run", "tisearch.outputs.plan_export",
                "tisearch.outputs.products", "tisearch.outputs.briefing", "matplotlib.pyplot", "cv2", "contourpy")


# --------------------------------------------------------------------------------------------
# In the worker process
# --------------------------------------------------------------------------------------------
def _progress(job_dir: Path):
    state = {"fraction": 0.0, "message": "starting", "pid": os.getpid()}

    def report(fraction=None, message=None):
        if fraction is not None:
            state["fraction"] = float(min(max(fraction, 0.0), 1.0))
        if message is not None:
            state["message"] = str(message)
        state["time"] = time.time()
        write_atomic(job_dir / "progress.json", json.dumps(state))

    return report


def run_job(kind: str, scenario_path: str, job_dir: str, params: dict, reuse: bool = True) -> dict:
    """Run one job in this (worker) process; returns ``{"ok": bool, "error": str}``, never raises.

    The error is the library's one-line message (`tisearch.errors.TisearchError`), or the
    exception's type and text; the traceback goes to ``job.log`` in the job's folder. ``reuse``: a plan
    starts from the window's state kept for the case (`plan_case`).
    """
    from tisearch.errors import TisearchError

    job_dir = Path(job_dir)
    report = _progress(job_dir)
    report(0.0, "starting the compute backend")
    try:
        from tisearch import backend

        backend.init(os.environ.get("TISEARCH_BACKEND") or "cpu")
        if kind == "drift":
            drift_frames(scenario_path, job_dir, report)
        elif kind == "plan":
            plan_case(scenario_path, job_dir, params, report, reuse=reuse)
        elif kind == "compare":
            compare_case(scenario_path, job_dir, params, report)
        elif kind == "video":
            video_case(job_dir, params, report)
        elif kind == "fetch":
            fetch_case(scenario_path, job_dir, params, report)
        else:
            raise ValueError(f"unknown job kind {kind!r}")
        report(1.0, "done")
        return {"ok": True, "error": None}
    except TisearchError as e:
        return {"ok": False, "error": str(e)}
    except Exception as e:  # noqa: BLE001 - a job's failure is reported to the page, never raised in the server
        (job_dir / "job.log").write_text(traceback.format_exc())
        return {"ok": False, "error": f"{type(e).__name__}: {e}"}


def frame_times(t_end_s: float, dt_s: float, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Times of the drift's frames (s since the splash): 0, then every multiple of ``dt_s`` that keeps at
    most ``max_frames`` frames, and ``t_end_s`` last."""
    step = dt_s * max(1, math.ceil(t_end_s / dt_s / (max_frames - 1)))
    t = np.arange(0.0, t_end_s, step)
    return np.append(t, t_end_s)


def mercator_raster(plane, grid, px: int = RASTER_PX):
    """A lon/lat raster over ``grid`` whose rows are equally spaced in Web Mercator, so that a map's
    image overlay (stretched linearly between its bounds) puts each pixel where it belongs.

    Returns lon (px,), lat (px,) north first, and the plane points (x, y) of every pixel, (px, px) each.
    """
    xx, yy = np.meshgrid(np.linspace(grid.x0, grid.x0 + grid.nx * grid.dx, 9),
                         np.linspace(grid.y0, grid.y0 + grid.ny * grid.dx, 9))
    lon_c, lat_c = plane.inverse(xx.ravel(), yy.ravel())
    lon = np.linspace(lon_c.min(), lon_c.max(), px)
    m0, m1 = (np.log(np.tan(np.pi / 4 + np.radians(v) / 2)) for v in (lat_c.min(), lat_c.max()))
    lat = np.degrees(2 * np.arctan(np.exp(np.linspace(m1, m0, px))) - np.pi / 2)
    LON, LAT = np.meshgrid(lon, lat)
    x, y = plane.forward(LON, LAT)
    return lon, lat, x, y


def containment_level(p: np.ndarray, q: float) -> float:
    """The density above which the equal-area cells hold the fraction ``q`` of the probability."""
    srt = np.sort(np.asarray(p, float).ravel())[::-1]
    mass = np.cumsum(srt)
    if mass[-1] <= 0:
        return math.inf
    return float(srt[min(int(np.searchsorted(mass, q * mass[-1])), len(srt) - 1)])


def contour_lines(lon, lat, field, level: float) -> list[list[list[float]]]:
    """The lines where ``field`` (on lon, lat north first) crosses ``level``, as GeoJSON coordinates."""
    import contourpy

    if not np.isfinite(level):
        return []
    gen = contourpy.contour_generator(x=lon, y=lat[::-1], z=field[::-1])
    return [np.round(seg, 5).tolist() for seg in gen.lines(level) if len(seg) >= 2]


def density_png(v: np.ndarray) -> bytes:
    """An RGBA PNG of ``v`` in [0, 1] (north up): transparent where there is nothing, opaquer where more."""
    import cv2
    from matplotlib import colormaps

    rgba = colormaps["inferno_r"](np.clip(v, 0, 1))
    rgba[..., 3] = np.where(v > 0.01, np.clip(0.25 + 0.7 * v, 0, 0.9), 0.0)
    img = (rgba * 255).round().astype(np.uint8)
    ok, buf = cv2.imencode(".png", img[..., [2, 1, 0, 3]])  # OpenCV writes BGRA
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def drift_frames(scenario_path, job_dir: Path, report=None) -> dict:
    """Drift a case's tracers from the splash to the end of its last search window, as the search does
    (`tisearch.search.engine.Simulation`), and write each frame's density image and containment contours.

    Writes ``frames/NNN.png`` and ``frames.json`` (times, image bounds, contours per frame, the
    search windows) in ``job_dir``; returns what ``frames.json`` holds.
    """
    from scipy.interpolate import RegularGridInterpolator

    from tisearch.config import scenario as scn
    from tisearch.config.assemble import build_setup
    from tisearch.search.engine import Simulation

    report = report or (lambda *a, **k: None)
    sc = scn.load_scenario(scenario_path)
    report(0.02, "preparing the drift: currents, wind and the search domain")
    setup, meta = build_setup(sc, strategies=("planner",))
    t_splash = np.datetime64(meta["t_splash"], "s")
    sim = Simulation(setup)
    tracers = sim.initial_tracers()
    g = setup.grid
    times = frame_times(setup.windows[-1].end_s, setup.drift_dt_s)
    lon, lat, X, Y = mercator_raster(setup.plane, g)
    frames = []
    for k, t in enumerate(times):
        if k:
            sim.drift_tracers(tracers, float(times[k - 1]), float(t))  # a forcing ensemble's members too
        p = sim._density(tracers).p
        f = RegularGridInterpolator((g.y, g.x), np.asarray(p, float), bounds_error=False, fill_value=0.0)
        r = f(np.stack([Y.ravel(), X.ravel()], axis=1)).reshape(X.shape)
        peak = float(r.max())
        name = f"frames/{k:03d}.png"
        write_atomic(job_dir / name, density_png(r / peak if peak > 0 else r))
        cont = {}
        for q in CONTAINMENT:
            level = containment_level(p, q)
            area = float((p >= level).sum() * g.cell_area / 1e6)
            cont[f"{q:g}"] = {"area_km2": round(area, 1), "lines": contour_lines(lon, lat, r, level)}
        frames.append({"time": str(t_splash + np.timedelta64(int(round(t)), "s")) + "Z", "image": name,
                       "peak_per_km2": peak * 1e6, "containment": cont})
        report(0.05 + 0.93 * (k + 1) / len(times), f"drifted to {frames[-1]['time']} ({k + 1}/{len(times)})")
    out = {"scenario": sc.name, "splash_time": str(t_splash) + "Z",
           "bounds": [[float(lat.min()), float(lon.min())], [float(lat.max()), float(lon.max())]],
           "windows": [{"start": str(t_splash + np.timedelta64(int(w.start_s), "s")) + "Z",
                        "end": str(t_splash + np.timedelta64(int(w.end_s), "s")) + "Z", "aircraft": w.aircraft}
                       for w in setup.windows],
           "frames": frames}
    write_atomic(job_dir / "frames.json", json.dumps(out))
    return out


def plan_case(scenario_path, job_dir: Path, params: dict, report=None, reuse: bool = True) -> dict:
    """Plan one window of a case (`tisearch.jobs.plan.run_plan`) into ``job_dir/plan/``, and write
    ``summary.json``: each aircraft's timing, expected POS and (with ``[[aircraft]]``) endurance left.

    With ``reuse`` the plan starts from the window's start state (the setup, the tracers drifted to the
    window, their density, the flow map: `tisearch.jobs.plan_state.cached_state`) that this process keeps
    or the case's ``STATE_DIR`` holds for the same scenario, forcing and day, else built and kept there; the
    plan is the same as without, bit for bit. Tracks flown only weigh that state, so a re-plan after an
    upload costs the posterior, the planner and the routes.
    """
    from tisearch.config import scenario as scn
    from tisearch.jobs import plan_state
    from tisearch.jobs.plan import run_plan

    report = report or (lambda *a, **k: None)
    sc = scn.load_scenario(scenario_path)
    state = None
    if reuse:
        report(0.05, "the window's start state: the density drifted to the window")
        state = plan_state.cached_state(sc, params.get("day"), folder=Path(scenario_path).parent / STATE_DIR,
                                        log=lambda m: report(None, m))
    report(0.2, "planning" if reuse else "drifting the density to the window and planning")
    res = run_plan(sc, job_dir / "plan", day=params.get("day"), searched=params.get("searched", []),
                   log=lambda m: report(None, m), max_waypoints=int(params.get("max_waypoints", 100)),
                   command="tisearch serve: plan" + (f" --day {params['day']}" if params.get("day") else ""),
                   state=state)
    report(0.95, "writing the summary")
    summary = plan_summary(json.loads((job_dir / "plan" / "plan.geojson").read_text()), res.sorties)
    summary["day"] = str(res.window_start)[:10]
    write_atomic(job_dir / "summary.json", json.dumps(summary))
    return summary


def plan_summary(geo: dict, sorties) -> dict:
    """Per aircraft of a plan.geojson: times on station, length, expected POS, airborne and endurance left (h).

    ``sorties``: the scenario's `tisearch.config.fleet.Sortie` per aircraft (empty without ``[[aircraft]]``:
    then no endurance is known).
    """
    legs = {}
    for f in geo["features"]:
        pr = f["properties"]
        if pr.get("transit"):
            legs[(pr["aircraft"], pr["leg"])] = pr["duration_h"]
    rows = []
    n = 0
    for f in geo["features"]:
        pr = f["properties"]
        if pr.get("transit"):
            continue
        row = {"aircraft": pr["aircraft"], "start": pr.get("start_time"), "end": pr.get("end_time"),
               "length_km": pr.get("length_km"), "waypoints": pr.get("waypoints"),
               "expected_pos": pr.get("expected_pos"), "status": pr.get("status", "planned")}
        if n < len(sorties) and row["start"]:
            so = sorties[n]
            on = (np.datetime64(row["end"].rstrip("Z")) - np.datetime64(row["start"].rstrip("Z"))) / np.timedelta64(
                1, "s") / 3600
            air = legs.get((row["aircraft"], "out"), 0.0) + on + legs.get((row["aircraft"], "back"), 0.0)
            row.update(airborne_h=round(float(air), 2), endurance_h=round(so.endurance_s / 3600, 2),
                       reserve_h=round(so.reserve_s / 3600, 2),
                       endurance_left_h=round(float((so.endurance_s - so.reserve_s) / 3600 - air), 2))
        rows.append(row)
        n += 1
    return {"expected_pos": geo.get("properties", {}).get("expected_pos"),
            "window_start": geo.get("properties", {}).get("window_start"),
            "window_end": geo.get("properties", {}).get("window_end"), "aircraft": rows}


def compare_case(scenario_path, job_dir: Path, params: dict, report=None) -> dict:
    """Judge strategies on a case as ``python -m tisearch run`` does (`tisearch.jobs.run.run_scenario`) into
    ``job_dir/run/``, and write ``comparison.json``: report.md's success table and each strategy's mean
    success over time.

    ``params``: ``strategies`` (names as ``run --strategies`` takes them, ``tracks:PATH`` included),
    ``realizations``.
    """
    from tisearch.config import scenario as scn
    from tisearch.jobs import run
    from tisearch.search.strategies import registry, tracks

    report = report or (lambda *a, **k: None)
    names = tuple(params["strategies"])
    for name in names:
        if name.startswith(tracks.PREFIX) and name not in registry.REGISTRY:
            registry.register(tracks.entry(name))
        else:
            registry.resolve(name)
    sc = scn.with_overrides(scn.load_scenario(scenario_path), **{"ensemble.realizations": int(params["realizations"]),
                                                                  "search.strategies": names})
    report(0.05, f"judging {len(names)} strategies over {params['realizations']} realizations")
    # run_scenario counts its steps on a progress bar only: in this job's own process the bar is the page's
    run._progress_bar = lambda total, desc: _StepCounter(total, report, 0.05, 0.9)
    results = run.run_scenario(sc, job_dir / "run", log=lambda m: report(None, m), show_progress=True,
                               command="tisearch serve: compare " + ",".join(params.get("labels", names)))
    report(0.95, "writing the comparison")
    out = comparison(next(iter(results.values())), params.get("labels"))
    write_atomic(job_dir / "comparison.json", json.dumps(out))
    return out


class _StepCounter:
    """A progress bar's interface (``update``, ``set_postfix_str``, ``close``) that reports the fraction of
    ``total`` steps done as the job's progress, mapped onto [lo, hi], at most once every ``interval_s``
    (a run makes thousands of steps; each report is a file written)."""

    def __init__(self, total: int, report, lo: float, hi: float, interval_s: float = 0.5):
        self.total, self.report, self.lo, self.hi, self.n = max(int(total), 1), report, lo, hi, 0
        self.interval_s, self.last, self.postfix = interval_s, -math.inf, ""

    def update(self, n: int) -> None:
        self.n += int(n)
        now = time.monotonic()
        if now - self.last >= self.interval_s or self.n >= self.total:
            self.last = now
            self.report(self.lo + (self.hi - self.lo) * min(self.n / self.total, 1.0),
                        f"{min(self.n, self.total)}/{self.total} steps" + (f": {self.postfix}" if self.postfix else ""))

    def set_postfix_str(self, s: str, refresh: bool = False) -> None:
        self.postfix = s

    def close(self) -> None:
        pass


def comparison(ds, labels=None) -> dict:
    """report.md's success table (`tisearch.outputs.report.summary_table`) and each strategy's mean success
    over time (h since the first sample), at most `CURVE_POINTS` samples; ``labels`` replace the strategy
    names (a ``tracks:`` strategy's server path) in order."""
    from tisearch.outputs.report import summary_table

    rows = summary_table(ds)
    t = np.asarray(ds["time"].values)
    t_h = ((t - t[0]) / np.timedelta64(1, "s") if np.issubdtype(t.dtype, np.datetime64) else t - t[0]) / 3600.0
    idx = np.unique(np.linspace(0, len(t_h) - 1, min(CURVE_POINTS, len(t_h))).round().astype(int))
    mean = np.asarray(ds["success"].values, np.float64).mean(axis=1)  # (S, T)
    labels = list(labels or [])
    for i, r in enumerate(rows):
        r["label"] = labels[i] if i < len(labels) else r["strategy"]
        r["curve"] = [round(float(v), 5) for v in mean[i, idx]]
        r.pop("strategy")
        for k, v in list(r.items()):  # NaN (one realization) is not JSON
            if isinstance(v, float) and not math.isfinite(v):
                r[k] = None
    return {"time_h": [round(float(v), 3) for v in t_h[idx]], "strategies": rows}


def video_case(job_dir: Path, params: dict, report=None) -> dict:
    """Render the search video of a compare job's run (`tisearch.outputs.render.render_video`, as
    ``python -m tisearch render``) to ``job_dir/search.mp4``. ``params``: ``results`` (its results.nc)."""
    from tisearch.outputs.render.video import render_video

    report = report or (lambda *a, **k: None)
    report(0.05, "rendering the search video")
    return render_video(params["results"], job_dir / "search.mp4", log=lambda m: report(None, m))


def fetch_case(scenario_path, job_dir: Path, params: dict, report=None) -> Path:
    """Download a case's currents or wind (`tisearch.ocean.fetch.fetch`, as ``python -m tisearch fetch SERVICE
    scenario.toml``: the box and times of `tisearch.config.assemble.fetch_request`) to ``job_dir/WHICH.nc``.
    ``params``: ``which`` (currents, wind) and ``service``."""
    from tisearch.config import scenario as scn
    from tisearch.config.assemble import fetch_request
    from tisearch.ocean import fetch

    report = report or (lambda *a, **k: None)
    req = fetch_request(scn.load_scenario(scenario_path), params["service"])
    report(0.05, f"fetching {params['which']} from {params['service']}: box {req.box}, {req.start} .. {req.end}")
    fetch.fetch(req, job_dir / f"{params['which']}.nc", log=lambda m: report(None, m))
    return job_dir / f"{params['which']}.nc"


# --------------------------------------------------------------------------------------------
# In the server process
# --------------------------------------------------------------------------------------------
def warm_worker() -> int:
    """A spare worker's first task: start the backend and import what every job imports (the kernels first:
    Taichi's decorators scan the modules loaded before them), so that the job given to it starts at once."""
    import importlib

    from tisearch import backend

    backend.init(os.environ.get("TISEARCH_BACKEND") or "cpu")
    for name in WARM_MODULES:  # in this order
        importlib.import_module(name)
    return os.getpid()


class JobRunner:
    """Runs a case's jobs outside the requests: one spawned process each, ``slots`` at once.

    Parameters
    ----------
    store : CaseStore
    slots : int
        Jobs running at once (more wait, queued); two coordinators planning at once each get one.
    spare : bool
        Keep one worker process started ahead (`warm_worker`: the interpreter, Taichi and the jobs' modules),
        which the next job takes; a new spare starts when a job ends. A cancel ends a job's process.
    reuse : bool
        A case's plans start from the window's start state kept for it (`plan_case`), and the process of a
        case's plan that ended well is kept for the case's next plan (its kernels compiled, the states in its
        memory), for the `KEPT_PROCESSES` cases planned last. Only the keyed states pass from one plan to
        the next (benchmarks/speed/bench_web.py times a re-plan with and without).
    """

    def __init__(self, store: CaseStore, slots: int = 2, spare: bool = True, reuse: bool = True):
        self.store = store
        self.slots = int(slots)
        self._sem = threading.BoundedSemaphore(self.slots)
        self._running: dict[str, ProcessPoolExecutor] = {}
        self._lock = threading.Lock()
        self._threads: dict[str, threading.Thread] = {}
        self.spare = bool(spare)
        self.reuse = bool(reuse)
        self._spare: ProcessPoolExecutor | None = None
        self._kept: OrderedDict[str, ProcessPoolExecutor] = OrderedDict()  # case -> its last plan's process
        self._closed = False
        if self.spare:
            self._spare = self._executor()

    def _executor(self) -> ProcessPoolExecutor:
        ex = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
        if self.spare:
            ex.submit(warm_worker)  # runs before the job the executor is later given (one worker, in order)
        return ex

    def _take_executor(self, case_id: str | None = None) -> ProcessPoolExecutor:
        """The process kept for ``case_id``'s plans, else the spare, else a fresh executor."""
        with self._lock:
            ex = self._kept.pop(case_id, None) if case_id is not None else None
            if ex is None:
                ex, self._spare = self._spare, None
        return ex if ex is not None else self._executor()

    def _keep(self, case_id: str, ex: ProcessPoolExecutor) -> None:
        """Keep ``ex`` (whose plan of ``case_id`` ended well) for the case's next plan; the case planned
        longest ago beyond `KEPT_PROCESSES` loses its process."""
        with self._lock:
            if self._closed:
                drop = [ex]
            else:
                self._kept[case_id] = ex
                drop = []
                while len(self._kept) > KEPT_PROCESSES:
                    drop.append(self._kept.popitem(last=False)[1])
        for old in drop:
            self._kill(old)
            old.shutdown(wait=False, cancel_futures=True)

    def _refill(self) -> None:
        """Start a new spare once a job has ended: started beside a running job, its warm-up would take the
        job's CPU on a small machine."""
        if not self.spare:
            return
        with self._lock:
            if self._spare is not None or self._closed:
                return
            self._spare = self._executor()

    @staticmethod
    def _kill(ex: ProcessPoolExecutor | None) -> None:
        # the pool's own record of its worker processes: the job's process is known from its start,
        # before it has written a progress file
        for pid in list(getattr(ex, "_processes", {}) or {}) if ex is not None else []:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def submit(self, case_id: str, kind: str, params: dict) -> dict:
        if kind not in JOB_KINDS:
            raise ValueError(kind)
        job = self.store.create_job(case_id, kind, params)
        t = threading.Thread(target=self._run, args=(job,), name=f"job-{job['id']}", daemon=True)
        self._threads[job["id"]] = t
        t.start()
        return job

    def _run(self, job: dict) -> None:
        jid, cid = job["id"], job["case_id"]
        with self._sem:
            if not self.store.set_state(jid, "running", only_from=("queued",)):
                return  # cancelled while it waited
            plan = job["kind"] == "plan" and self.reuse
            ex = self._take_executor(cid if plan else None)
            with self._lock:
                self._running[jid] = ex
            kept = False
            try:
                fut = ex.submit(run_job, job["kind"], str(self.store.scenario_path(cid)),
                                str(self.store.job_dir(cid, jid)), job["params"], self.reuse)
                out = fut.result()
                kept = plan and out["ok"]
                if out["ok"]:
                    self.store.set_state(jid, "done", only_from=("running",))
                else:
                    self.store.set_state(jid, "failed", out["error"], only_from=("running",))
            except BrokenProcessPool:  # ended by cancel (then already 'cancelled') or killed from outside
                self.store.set_state(jid, "failed", "the job's process ended before it finished",
                                     only_from=("running",))
            except Exception as e:  # noqa: BLE001 - the job fails, the server goes on
                self.store.set_state(jid, "failed", f"{type(e).__name__}: {e}", only_from=("running",))
            finally:
                with self._lock:
                    self._running.pop(jid, None)
                if kept:
                    self._keep(cid, ex)
                else:
                    ex.shutdown(wait=False, cancel_futures=True)
        self._refill()  # after the slot is free: a queued job starts first

    def cancel(self, job_id: str) -> bool:
        """Cancel a queued or running job; False when it had already ended."""
        if self.store.set_state(job_id, "cancelled", "cancelled", only_from=("queued",)):
            return True
        if not self.store.set_state(job_id, "cancelled", "cancelled", only_from=("running",)):
            return False
        with self._lock:
            ex = self._running.get(job_id)
        self._kill(ex)
        return True

    def wait(self, job_id: str, timeout: float | None = None) -> dict:
        """Block until the job has ended (for tests and scripts); returns the job."""
        t = self._threads.get(job_id)
        if t is not None:
            t.join(timeout)
        return self.store.get_job(job_id)

    def release_kept(self) -> None:
        """End the processes kept for the cases' next plans (their states stay in the cases' folders)."""
        with self._lock:
            kept = list(self._kept.values())
            self._kept.clear()
        for ex in kept:
            self._kill(ex)
            ex.shutdown(wait=False, cancel_futures=True)

    def shutdown(self) -> None:
        """End every running job's process (they are marked interrupted at the next start)."""
        with self._lock:
            jobs = list(self._running)
            spare, self._spare, self._closed = self._spare, None, True
        for jid in jobs:
            self.cancel(jid)
        self.release_kept()
        if spare is not None:
            self._kill(spare)
            spare.shutdown(wait=False, cancel_futures=True)

    def progress(self, case_id: str, job_id: str) -> dict:
        p = self.store.job_dir(case_id, job_id) / "progress.json"
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError):
            d = {"fraction": 0.0, "message": "waiting for a worker"}
        d.pop("pid", None)
        return d
