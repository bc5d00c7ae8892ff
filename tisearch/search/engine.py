"""The search simulation: drift, steer, cover, detect, for every strategy at once.

One time loop serves all strategies and all realizations of a batch: the tracers (and
so the density p) and the drifting targets are shared, so every strategy meets the
same targets with the same detection thresholds (a paired comparison), and drifting
them once is cheaper than once per strategy. Per strategy the state is its agents,
its coverage grid and its Lagrangian coverage samples.

Timeline (seconds since the splash): drift to a window's start, rebuild coverage from
its drifted samples, plan the lawnmowers, spawn the agents; then search steps of
``step_s`` until the window's end; the night's drift follows.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPoint, Polygon

from tisearch import backend
from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid, Plane
from tisearch.search.drift import ADRIFT, OUTSIDE, Drifter, Particles, density
from tisearch.search.koopman import KoopmanBalance
from tisearch.search.potential import SobolevPotential, sobolev_weights
from tisearch.search.seeding import halton_in_polygon, realization_rng, uniform_in_polygon
from tisearch.search.sensor import RBF_SUPPORT, coverage_rate, sweep_width_detection

STEERED = ("mdsmc", "dsmc")
LAWNMOWERS = ("lawnmower-reported", "lawnmower-hull", "lawnmower-matched")

TRACK_EVERY_S = 60.0  # agent track samples inside windows
FRAME_IN_WINDOW_S = 600.0  # target/density frames inside windows
FRAME_OUTSIDE_S = 3 * 3600.0  # ... and between them
DENSITY_UPDATE_S = 600.0  # tracers advance and p is recomputed this often inside windows
DENSITY_SMOOTH_CELLS = 1.0  # kernel density bandwidth (cells)


@dataclass
class Window:
    """One daily search window, in seconds since the splash."""

    start_s: float
    end_s: float
    aircraft: int
    day: int


@dataclass
class SteeringSettings:
    beta: float
    wavenumber_length_m: float
    sigma_m: float
    coverage_units: str
    koopman_window_s: float
    potential_update_s: float


@dataclass
class SimulationSetup:
    """Everything the time loop needs, already on the plane (metres, seconds)."""

    plane: Plane
    flow: FlowField
    grid: Grid
    splash: Polygon
    windows: list
    reported: dict  # day index -> shapely geometry (plane) or None
    strategies: tuple
    tracers: int
    targets: int
    realizations: np.ndarray
    seed: int
    speed_ms: float
    step_s: float
    radius_m: float
    t_detect_s: float
    drift_method: str
    drift_dt_s: float
    drift_tolerance_m: float
    steering: dict  # name -> SteeringSettings
    coverage_remap_s: float
    lawnmower_spacing_m: float
    lawnmower_move: bool
    agent_start: str
    tracked: int = 1
    use_taichi_dct: bool = False
    # idealised experiments may give their own initial tracers (N, 2) and a target sampler
    # ``sampler(rng, n) -> (n, 2)``; by default both come from the splash polygon
    initial_tracers_xy: np.ndarray | None = None
    target_sampler: object = None
    # per-aircraft speeds (m/s) by aircraft index; None: every aircraft flies speed_ms
    aircraft_speeds_ms: tuple | None = None
    # lawnmower-matched plans each day on the posterior p * exp(-c) (c: its own drifted coverage)
    matched_posterior: bool = True
    # keep the grids (coverage, mismatch, potential, ln p) in Taichi device arrays, so that no grid
    # crosses between host and device in a search step (the GPU layout); None: on a GPU only
    device_arrays: bool | None = None


@dataclass
class _Steered:
    name: str
    settings: SteeringSettings
    rate: float  # coverage rate per aircraft (m^2/s)
    cov: np.ndarray
    s: np.ndarray
    u: np.ndarray
    deposited: np.ndarray
    potential: SobolevPotential
    samples: Particles  # segment starts (flattened R x capacity)
    samples_b: Particles  # segment ends
    sample_w: np.ndarray  # (R, capacity)
    sample_n: np.ndarray  # (R,) int32
    capacity: int
    last_potential_s: float = -1e300


@dataclass
class _Agents:
    px: np.ndarray
    py: np.ndarray
    hx: np.ndarray
    hy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    speed: np.ndarray
    active: np.ndarray
    exposure: np.ndarray
    det_rel: np.ndarray  # window-relative detection time (s), -1 = not yet
    det_abs: np.ndarray  # seconds since splash, NaN = not detected
    plans: list = field(default_factory=list)  # lawnmower: per agent waypoints for the current window

    def first(self) -> _Agents:
        """A view of realization 0 (lawnmower plans are the same in every realization)."""
        return _Agents(px=self.px[:1], py=self.py[:1], hx=self.hx[:1], hy=self.hy[:1], ax=self.ax[:1],
                       ay=self.ay[:1], speed=self.speed[:1], active=self.active[:1], exposure=self.exposure[:1],
                       det_rel=self.det_rel[:1], det_abs=self.det_abs[:1], plans=self.plans)


class Simulation:
    """Run every strategy of a setup over its windows for a batch of realizations."""

    def __init__(self, setup: SimulationSetup):
        self.s = setup
        self.info = backend.current()
        self.dtype = self.info.dtype
        from tisearch.kernels import search as ks

        self.ks = ks
        self.w_sweep = sweep_width_detection(setup.radius_m, setup.speed_ms, setup.t_detect_s)
        self.max_aircraft = max([w.aircraft for w in setup.windows] + [1])
        self.timings: dict[str, float] = {}
        self.device = self.info.is_gpu if setup.device_arrays is None else bool(setup.device_arrays)

    # ------------------------------------------------------------------ helpers
    def _tick(self, key, t0):
        self.timings[key] = self.timings.get(key, 0.0) + (_time.perf_counter() - t0)

    def _zeros(self, shape, dtype=None):
        return np.zeros(shape, dtype=dtype or self.dtype)

    def _grid(self, shape, dtype=None):
        """A zeroed grid: a Taichi device array in the device layout, else numpy."""
        if not self.device:
            return self._zeros(shape, dtype)
        import taichi as ti

        a = ti.ndarray(ti.f32 if (dtype or self.dtype) == np.float32 else ti.f64, shape)
        a.fill(0)
        return a

    def _to_kernel(self, a: np.ndarray):
        """A host grid handed to kernels: uploaded once when grids live on the device."""
        if not self.device:
            return np.ascontiguousarray(a)
        import taichi as ti

        dt = {np.dtype(np.float32): ti.f32, np.dtype(np.float64): ti.f64, np.dtype(np.uint8): ti.u8}[a.dtype]
        d = ti.ndarray(dt, a.shape)
        d.from_numpy(np.ascontiguousarray(a))
        return d

    @staticmethod
    def _host(a) -> np.ndarray:
        return a if isinstance(a, np.ndarray) else a.to_numpy()

    def initial_tracers(self) -> Particles:
        if self.s.initial_tracers_xy is not None:
            xy = np.asarray(self.s.initial_tracers_xy)
        else:
            xy = halton_in_polygon(self.s.splash, self.s.tracers)
        return Particles(xy[:, 0], xy[:, 1])

    def initial_targets(self, realizations) -> tuple[Particles, np.ndarray]:
        xs, thr = [], []
        for r in realizations:
            rng = realization_rng(self.s.seed, r, 1)
            if self.s.target_sampler is not None:
                xs.append(np.asarray(self.s.target_sampler(rng, self.s.targets)))
            else:
                xs.append(uniform_in_polygon(self.s.splash, self.s.targets, rng))
            thr.append(realization_rng(self.s.seed, r, 2).exponential(1.0, self.s.targets))
        xy = np.concatenate(xs)
        return Particles(xy[:, 0], xy[:, 1]), np.ascontiguousarray(np.stack(thr), dtype=self.dtype)

    # ------------------------------------------------------------------ run
    def run(self, realizations=None, progress=None) -> dict:
        """Simulate a batch; returns arrays keyed as in the results file (see tisearch.outputs.results)."""
        s = self.s
        R = np.asarray(s.realizations if realizations is None else realizations)
        nR, M, A = R.size, s.targets, self.max_aircraft
        g = s.grid
        dA = g.cell_area
        drift = Drifter(s.flow, s.drift_method, s.drift_dt_s, s.drift_tolerance_m)
        step_drift = Drifter(s.flow, "rk4", s.step_s)
        tracers = self.initial_tracers()
        targets, thresholds = self.initial_targets(R)
        land = self._to_kernel(self._search_land())  # static: uploaded once

        # strategy state
        agents = {name: self._new_agents(nR, A, M) for name in s.strategies}
        steered = {}
        total_steps = sum(int(np.ceil((w.end_s - w.start_s) / s.step_s - 1e-9)) for w in s.windows)
        for name in s.strategies:
            if name in STEERED:
                steered[name] = self._coverage_state(name, s.steering[name], nR, A * total_steps + 1, True)
        # lawnmower-matched's planner knows where it has searched: the coverage of its own tracks,
        # the same in every realization (the plan is shared), kept for one realization
        trackers = {}
        if "lawnmower-matched" in s.strategies and s.matched_posterior:
            mset = s.steering["mdsmc"]
            cal = SteeringSettings(mset.beta, mset.wavenumber_length_m, mset.sigma_m, "calibrated",
                                   mset.koopman_window_s, mset.potential_update_s)
            trackers["lawnmower-matched"] = self._coverage_state("lawnmower-matched", cal, 1, A * total_steps + 1,
                                                                 False)
        covered = list(steered.values()) + list(trackers.values())

        rec = _Recorder(s, nR, M, A, tracked=min(s.tracked, nR))
        t_now = 0.0
        first_frame_s = max(0.0, s.windows[0].start_s - FRAME_OUTSIDE_S)
        # drift to the first recorded frame without recording
        drift.advance(tracers, t_now, first_frame_s)
        drift.advance(targets, t_now, first_frame_s)
        t_now = first_frame_s

        for w in s.windows:
            # -------- night / transit: drift in FRAME_OUTSIDE_S chunks, recording frames
            t0 = _time.perf_counter()
            while t_now < w.start_s - 1e-6:
                t_next = min(w.start_s, t_now + FRAME_OUTSIDE_S)
                if rec.wants_frame(t_now):
                    rec.frame(t_now, tracers, targets, g)
                drift.advance(tracers, t_now, t_next)
                drift.advance(targets, t_now, t_next)
                for st in covered:
                    drift.advance(st.samples, t_now, t_next)
                    drift.advance(st.samples_b, t_now, t_next)
                t_now = t_next
            self._tick("drift", t0)
            # -------- window start
            p = density(tracers, g, tracers.n, DENSITY_SMOOTH_CELLS)
            lnp, mask, balance = self._log_density(p, dA)
            rec.day(w, p, tracers, s.reported.get(w.day))
            hull = self._hull(tracers)
            rec.hull[w.day] = hull.wkt if hull is not None else ""
            for st in covered:
                self._rebuild_coverage(st)
            self._spawn(agents, steered, trackers, w, R, tracers, hull, p, rec)
            tracer_ref = (float(np.mean(tracers.x)), float(np.mean(tracers.y)))
            next_density = w.start_s + DENSITY_UPDATE_S
            next_remap = w.start_s + s.coverage_remap_s
            nsteps = int(np.ceil((w.end_s - w.start_s) / s.step_s - 1e-9))
            dt = (w.end_s - w.start_s) / nsteps
            for k in range(nsteps):
                t_step = w.start_s + k * dt
                t_rel = k * dt
                if rec.wants_frame(t_step):
                    rec.frame(t_step, tracers, targets, g, p)
                if t_step >= next_density - 1e-6:
                    t0 = _time.perf_counter()
                    drift.advance(tracers, next_density - DENSITY_UPDATE_S, next_density)
                    p = density(tracers, g, tracers.n, DENSITY_SMOOTH_CELLS)
                    lnp, mask, balance = self._log_density(p, dA)
                    next_density += DENSITY_UPDATE_S
                    self._tick("density", t0)
                if t_step >= next_remap - 1e-6:
                    t0 = _time.perf_counter()
                    for st in covered:
                        drift.advance(st.samples, next_remap - s.coverage_remap_s, next_remap)
                        drift.advance(st.samples_b, next_remap - s.coverage_remap_s, next_remap)
                        self._rebuild_coverage(st)
                    next_remap += s.coverage_remap_s
                    self._tick("coverage_remap", t0)
                # targets move over the step: keep their start positions for exact detection
                t0 = _time.perf_counter()
                tx0, ty0 = targets.x.copy(), targets.y.copy()
                step_drift.advance(targets, t_step, t_step + dt)
                self._tick("targets", t0)
                record_track = rec.wants_track(t_step + dt, w)
                for name in s.strategies:
                    ag = agents[name]
                    if name in steered:
                        st = steered[name]
                        if t_step - st.last_potential_s >= st.settings.potential_update_s - 1e-6:
                            self._update_potential(st, ag, p, lnp, mask, balance)
                            st.last_potential_s = t_step
                        t0 = _time.perf_counter()
                        self.ks.steer_agents(st.u, land, ag.px, ag.py, ag.hx, ag.hy, ag.speed, ag.active,
                                             ag.ax, ag.ay, dt, *g.params())
                        self._tick("agents", t0)
                        t0 = _time.perf_counter()
                        self._splat_step(st, ag, dt)
                        self._tick("splat", t0)
                    else:
                        t0 = _time.perf_counter()
                        offset = (0.0, 0.0)
                        if s.lawnmower_move:
                            offset = (float(np.mean(tracers.x)) - tracer_ref[0],
                                      float(np.mean(tracers.y)) - tracer_ref[1])
                        self._follow_plans(ag, t_rel + dt, offset)
                        if name in trackers:
                            self._splat_step(trackers[name], ag.first(), dt)
                        self._tick("agents", t0)
                    t0 = _time.perf_counter()
                    self.ks.detect(tx0.reshape(nR, M), ty0.reshape(nR, M), targets.x.reshape(nR, M),
                                   targets.y.reshape(nR, M), ag.ax, ag.ay, ag.px, ag.py, ag.active,
                                   ag.exposure, thresholds, ag.det_rel, t_rel, dt, s.radius_m, s.t_detect_s)
                    self._tick("detection", t0)
                    if record_track:
                        rec.track(name, t_step + dt, ag)
                if progress is not None:
                    progress(1, w)
            # -------- window end
            for name in s.strategies:
                ag = agents[name]
                new = (ag.det_rel >= 0) & np.isnan(ag.det_abs)
                ag.det_abs[new] = w.start_s + ag.det_rel[new]
                ag.active[:] = 0
            # drift the tracers the rest of the way (they advanced in DENSITY_UPDATE_S chunks)
            t_tr = next_density - DENSITY_UPDATE_S
            drift.advance(tracers, t_tr, w.end_s)
            t_cov = next_remap - s.coverage_remap_s
            for st in covered:
                drift.advance(st.samples, t_cov, w.end_s)
                drift.advance(st.samples_b, t_cov, w.end_s)
            t_now = w.end_s
        # a last frame after the search
        rec.frame(t_now, tracers, targets, g)
        return rec.finish({name: agents[name].det_abs for name in s.strategies}, tracers)

    # ------------------------------------------------------------------ pieces
    def _search_land(self) -> np.ndarray:
        """Land on the search grid: nearest drift-grid cell."""
        s, g, fg = self.s, self.s.grid, self.s.flow.grid
        i = np.clip(((g.x - fg.x0) / fg.dx).astype(int), 0, fg.nx - 1)
        j = np.clip(((g.y - fg.y0) / fg.dx).astype(int), 0, fg.ny - 1)
        return np.ascontiguousarray(s.flow.land[np.ix_(j, i)].astype(np.uint8))

    def _new_agents(self, nR, A, M) -> _Agents:
        z = lambda: self._zeros((nR, A))  # noqa: E731
        speed = np.full((nR, A), self.s.speed_ms, self.dtype)
        if self.s.aircraft_speeds_ms:
            speed[:, :] = np.asarray(self.s.aircraft_speeds_ms, self.dtype)[:A]
        return _Agents(px=z(), py=z(), hx=z(), hy=z(), ax=z(), ay=z(), speed=speed,
                       active=np.zeros((nR, A), np.int32), exposure=self._zeros((nR, M)),
                       det_rel=np.full((nR, M), -1.0, self.dtype), det_abs=np.full((nR, M), np.nan))

    def _log_density(self, p, dA):
        mask = (p > 0).astype(np.uint8)
        with np.errstate(divide="ignore"):
            lnp = np.where(mask == 1, np.log(np.where(mask == 1, p, 1.0)), 0.0)
        balance = KoopmanBalance(lnp[mask == 1], dA) if mask.any() else None
        # p, ln p and the mask change every DENSITY_UPDATE_S: uploaded then, read by every step
        self._p_kernel = self._to_kernel(np.asarray(p, self.dtype))
        return self._to_kernel(np.asarray(lnp, self.dtype)), self._to_kernel(mask), balance

    def _hull(self, tracers: Particles):
        keep = tracers.state != OUTSIDE
        if keep.sum() < 3:
            return None
        pts = np.stack([tracers.x[keep], tracers.y[keep]], axis=1).astype(np.float64)
        hull = MultiPoint(pts).convex_hull
        box = shapely.box(*self.s.grid.bounds())
        hull = hull.intersection(box)
        return hull if hull.area > 0 else None

    def _coverage_state(self, name, settings: SteeringSettings, nR: int, cap: int, potential: bool) -> _Steered:
        """Coverage grid and Lagrangian samples (and, for steered strategies, the potential)."""
        s, g = self.s, self.s.grid
        rate = coverage_rate(settings.coverage_units, s.radius_m, s.speed_ms, s.t_detect_s, settings.sigma_m)
        pot = None
        if potential:
            weights = sobolev_weights(g.ny, g.nx, g.width, g.height, settings.beta, settings.wavenumber_length_m,
                                      dtype=self.dtype)
            pot = SobolevPotential(weights, use_taichi=s.use_taichi_dct or self.device, batch=nR)

        def buf():
            return Particles(np.zeros(nR * cap), np.zeros(nR * cap), np.full(nR * cap, OUTSIDE, np.int8))

        return _Steered(name=name, settings=settings, rate=rate, cov=self._grid((nR, g.ny, g.nx)),
                        s=self._grid((nR, g.ny, g.nx)) if potential else None,
                        u=self._grid((nR, g.ny, g.nx)) if potential else None,
                        deposited=np.zeros(nR, self.dtype), potential=pot, samples=buf(), samples_b=buf(),
                        sample_w=np.zeros((nR, cap), self.dtype), sample_n=np.zeros(nR, np.int32), capacity=cap)

    def _spawn(self, agents, steered, trackers, w: Window, R, tracers, hull, p, rec):
        """Aircraft enter at the window start: steered ones at seeded random positions."""
        from tisearch.search import lawnmower as lm

        s, g = self.s, self.s.grid
        n = w.aircraft
        duration = w.end_s - w.start_s
        adrift = np.flatnonzero((tracers.state == ADRIFT) & (tracers.x > g.x0) & (tracers.x < g.x0 + g.width)
                                & (tracers.y > g.y0) & (tracers.y < g.y0 + g.height))
        for name in s.strategies:
            ag = agents[name]
            ag.active[:] = 0
            ag.active[:, :n] = 1
            if name in steered:
                for i, r in enumerate(R):
                    rng = realization_rng(s.seed, int(r), 100 + w.day)
                    if s.agent_start == "uniform" or adrift.size == 0:
                        ag.px[i, :] = rng.uniform(g.x0, g.x0 + g.width, ag.px.shape[1])
                        ag.py[i, :] = rng.uniform(g.y0, g.y0 + g.height, ag.px.shape[1])
                    else:
                        pick = adrift[rng.integers(0, adrift.size, ag.px.shape[1])]
                        ag.px[i, :] = tracers.x[pick]
                        ag.py[i, :] = tracers.y[pick]
                    ang = rng.uniform(0.0, 2.0 * np.pi, ag.px.shape[1])
                    ag.hx[i, :], ag.hy[i, :] = np.cos(ang), np.sin(ang)
                ag.ax[:], ag.ay[:] = ag.px, ag.py
                continue
            # lawnmowers: one plan per day, the same for every realization
            plans, region = [], None
            if n > 0:
                if name == "lawnmower-reported":
                    region = s.reported.get(w.day)
                elif name == "lawnmower-hull":
                    region = hull
                if name == "lawnmower-matched":
                    # the planner's posterior: what has been searched is less likely to hold the target
                    dens = p * np.exp(-self._host(trackers[name].cov)[0]) if name in trackers else p
                    plans, region = lm.plan_matched(dens, g.x, g.y, n, s.speed_ms, duration, self.w_sweep)
                    rec.matched[w.day] = region.wkt if region is not None else ""
                elif region is not None and region.area > 0:
                    plans, _ = lm.plan_lawnmower(region, n, s.speed_ms, duration, s.lawnmower_spacing_m)
            ag.plans = [np.asarray(pl, dtype=np.float64) for pl in plans]
            ag.active[:] = 0
            for a, pl in enumerate(ag.plans[: ag.px.shape[1]]):
                if pl.shape[0] >= 1:
                    ag.active[:, a] = 1
                    ag.px[:, a], ag.py[:, a] = pl[0, 0], pl[0, 1]
            ag.ax[:], ag.ay[:] = ag.px, ag.py

    def _follow_plans(self, ag: _Agents, t_rel: float, offset):
        """Lawnmower agents: the point of their planned track reached after t_rel seconds."""
        from tisearch.search.lawnmower import polyline_length, position_along

        ag.ax[:], ag.ay[:] = ag.px, ag.py
        for a, pl in enumerate(ag.plans[: ag.px.shape[1]]):
            if ag.active[0, a] == 0:
                continue
            dist = float(ag.speed[0, a]) * t_rel
            pos = position_along(pl, np.array([dist]))[0]
            ag.px[:, a] = pos[0] + offset[0]
            ag.py[:, a] = pos[1] + offset[1]
            if dist > polyline_length(pl) + float(ag.speed[0, a]) * self.s.step_s:
                ag.active[:, a] = 0

    def _update_potential(self, st: _Steered, ag: _Agents, p, lnp, mask, balance):
        t0 = _time.perf_counter()
        nR = st.sample_w.shape[0]
        if st.name == "mdsmc":
            if balance is None:
                alpha = np.zeros(nR)
            else:
                # the rate scales with each aircraft's speed: the same exposure per metre of track
                fleet = ((ag.active != 0) * ag.speed).sum(axis=1).astype(np.float64) / self.s.speed_ms
                effort = st.deposited.astype(np.float64) + fleet * st.rate * st.settings.koopman_window_s
                alpha = balance.alpha(effort)
            self._tick("alpha", t0)
            t0 = _time.perf_counter()
            self.ks.mdsmc_mismatch(lnp, mask, np.ascontiguousarray(alpha, self.dtype), st.cov, st.s)
        else:
            tot = st.deposited.astype(np.float64)
            inv = np.where(tot > 0, 1.0 / np.where(tot > 0, tot, 1.0), 0.0)
            self.ks.dsmc_mismatch(self._p_kernel, st.cov, np.ascontiguousarray(inv, self.dtype), st.s)
        self._tick("mismatch", t0)
        t0 = _time.perf_counter()
        if self.device:
            st.potential(st.s, out=st.u)  # device to device
        else:
            st.u = st.potential(st.s)  # a fresh array: no copy into the old one
        self._tick("dct", t0)

    def _splat_step(self, st: _Steered, ag: _Agents, dt: float):
        g = self.s.grid
        w = np.where(ag.active != 0, st.rate / self.s.speed_ms * ag.speed * dt, 0.0).astype(self.dtype)
        count = np.full(ag.active.shape[0], ag.active.shape[1], np.int32)
        self.ks.splat_samples(st.cov, ag.ax, ag.ay, ag.px, ag.py, w, count, st.deposited, *g.params(),
                              st.settings.sigma_m, RBF_SUPPORT)
        # keep the segments as Lagrangian samples: they drift, and the grid is rebuilt from them
        nR, A = ag.active.shape
        cap = st.capacity
        sx, sy = st.samples.x.reshape(nR, cap), st.samples.y.reshape(nR, cap)
        bx, by = st.samples_b.x.reshape(nR, cap), st.samples_b.y.reshape(nR, cap)
        ss, sb = st.samples.state.reshape(nR, cap), st.samples_b.state.reshape(nR, cap)
        if nR == 1 or (np.all(ag.active == ag.active[:1]) and np.all(st.sample_n == st.sample_n[0])):
            # the usual case: the same aircraft fly in every realization, so all rows append alike
            act = np.flatnonzero(ag.active[0] != 0)
            n0 = int(st.sample_n[0])
            sl = slice(n0, n0 + act.size)
            sx[:, sl], sy[:, sl] = ag.ax[:, act], ag.ay[:, act]
            bx[:, sl], by[:, sl] = ag.px[:, act], ag.py[:, act]
            ss[:, sl] = ADRIFT
            sb[:, sl] = ADRIFT
            st.sample_w[:, sl] = w[:, act]
            st.sample_n[:] = n0 + act.size
            return
        for i in range(nR):
            act = np.flatnonzero(ag.active[i] != 0)
            n0 = int(st.sample_n[i])
            sl = slice(n0, n0 + act.size)
            sx[i, sl], sy[i, sl] = ag.ax[i, act], ag.ay[i, act]
            bx[i, sl], by[i, sl] = ag.px[i, act], ag.py[i, act]
            ss[i, sl] = ADRIFT
            sb[i, sl] = ADRIFT
            st.sample_w[i, sl] = w[i, act]
            st.sample_n[i] = n0 + act.size

    def _rebuild_coverage(self, st: _Steered):
        g = self.s.grid
        nR, cap = st.sample_w.shape
        st.cov.fill(0.0)
        st.deposited[:] = 0.0
        self.ks.splat_samples(st.cov, st.samples.x.reshape(nR, cap), st.samples.y.reshape(nR, cap),
                              st.samples_b.x.reshape(nR, cap), st.samples_b.y.reshape(nR, cap), st.sample_w,
                              st.sample_n, st.deposited, *g.params(), st.settings.sigma_m, RBF_SUPPORT)


class _Recorder:
    """Collects the time series the results file holds."""

    def __init__(self, s: SimulationSetup, nR, M, A, tracked):
        self.s, self.nR, self.M, self.A, self.tracked = s, nR, M, A, tracked
        self.track_t: list[float] = []
        self.tracks: dict[str, list] = {name: [] for name in s.strategies}
        self.frame_t: list[float] = []
        self.frames_tx: list = []
        self.frames_ty: list = []
        self.frames_p: list = []
        self.day_p: dict[int, np.ndarray] = {}
        self.hull: dict[int, str] = {}
        self.matched: dict[int, str] = {}
        self.reported: dict[int, str] = {}
        self._last_frame = -1e300
        self._last_track = -1e300

    def wants_frame(self, t):
        inside = any(w.start_s - 1e-6 <= t <= w.end_s + 1e-6 for w in self.s.windows)
        every = FRAME_IN_WINDOW_S if inside else FRAME_OUTSIDE_S
        return t - self._last_frame >= every - 1e-6

    def frame(self, t, tracers, targets, grid, p=None):
        if self.frame_t and abs(self.frame_t[-1] - t) < 1e-6:
            return
        self._last_frame = t
        self.frame_t.append(t)
        k = self.tracked * self.M
        self.frames_tx.append(np.asarray(targets.x[:k], np.float32).reshape(self.tracked, self.M).copy())
        self.frames_ty.append(np.asarray(targets.y[:k], np.float32).reshape(self.tracked, self.M).copy())
        if p is None:
            p = density(tracers, grid, tracers.n, DENSITY_SMOOTH_CELLS)
        self.frames_p.append(np.asarray(p, np.float32))

    def day(self, w, p, tracers, reported):
        self.day_p[w.day] = np.asarray(p, np.float32)
        self.reported[w.day] = reported.wkt if reported is not None else ""

    def wants_track(self, t, w):
        if t - self._last_track >= TRACK_EVERY_S - 1e-6 or abs(t - w.end_s) < 1e-6:
            return True
        return False

    def track(self, name, t, ag):
        if not self.track_t or abs(self.track_t[-1] - t) > 1e-6:
            self.track_t.append(t)
            self._last_track = t
            for other in self.tracks:
                self.tracks[other].append(None)
        xy = np.stack([ag.px, ag.py], axis=-1).astype(np.float32)
        xy[ag.active == 0] = np.nan
        self.tracks[name][-1] = xy

    def finish(self, det_abs: dict, tracers) -> dict:
        K = len(self.track_t)
        out_tracks = {}
        for name, lst in self.tracks.items():
            arr = np.full((self.nR, K, self.A, 2), np.nan, np.float32)
            for k, xy in enumerate(lst):
                if xy is not None:
                    arr[:, k] = xy
            out_tracks[name] = arr
        return {
            "track_t": np.asarray(self.track_t), "tracks": out_tracks,
            "frame_t": np.asarray(self.frame_t),
            "target_x": np.stack(self.frames_tx, axis=1), "target_y": np.stack(self.frames_ty, axis=1),
            "density": np.stack(self.frames_p), "day_density": self.day_p,
            "hull": self.hull, "matched": self.matched, "reported": self.reported,
            "det_abs": det_abs, "tracer_counts": tracers.counts(),
        }
