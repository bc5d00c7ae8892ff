"""The search simulation: drift, density, each strategy's step, detection, recording.

One time loop serves all strategies and all realizations of a batch: the tracers (and
so the density p) and the drifting targets are shared, so every strategy meets the
same targets with the same detection thresholds (a paired comparison), and drifting
them once is cheaper than once per strategy. Per strategy the state is its aircraft and
its drifting coverage (:mod:`tisearch.search.strategies.base` gives the protocol).

Timeline (seconds since the splash): drift to a window's start, rebuild coverage from
its drifted samples, spawn each strategy's aircraft; then search steps of at most
``step_s`` until the window's end; the night's drift follows. Three populations drift,
each on its own clock: the tracers (every ``DENSITY_UPDATE_S`` in a window), the targets
(from one keyframe to the next in a window, :mod:`tisearch.search.targets`) and the coverage
samples (every ``coverage_remap_s``);
:meth:`Simulation._drift` is the one place any of them moves. With a forcing ensemble
(``setup.forcing``) the tracers and each realization's targets are shared among its members by weight
and drift through their own member's flow (:mod:`tisearch.search.forcing`); the coverage samples drift
through ``setup.flow``, the heaviest member's.
"""

from __future__ import annotations

import time as _time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPoint

from tisearch import backend
from tisearch.search import transitions
from tisearch.search.arrays import ArrayLayout
from tisearch.search.drift import OUTSIDE, Drifter, Particles, density, leeway_streams
from tisearch.search.koopman import KoopmanBalance
from tisearch.search.launch import bound, forget_all
from tisearch.search.recorder import DENSITY_SMOOTH_CELLS, FRAME_OUTSIDE_S, Recorder
from tisearch.search.seeding import halton_in_polygon, realization_rng, uniform_in_polygon
from tisearch.search.sensor import DetectionBins
from tisearch.search.setup import SimulationSetup, SteeringSettings, Window
from tisearch.search.strategies import registry
from tisearch.search.strategies.base import Context, Density, Step, StepView, Strategy, WindowView
from tisearch.search.targets import TargetPath, steps_per_keyframe

__all__ = ["Simulation", "SimulationSetup", "SteeringSettings", "Window", "DENSITY_UPDATE_S"]

DENSITY_UPDATE_S = 600.0  # tracers advance and p is recomputed this often inside windows
TARGET_STREAM, THRESHOLD_STREAM = 1, 2  # realization_rng streams of the targets and their thresholds
LEEWAY_STREAM, TRACER_LEEWAY_STREAM = 3, 4  # the targets' leeway and random walks; the (shared) tracers' ones


@dataclass
class _Clocked:
    """Particles and the time (s since the splash) they have drifted to; with a forcing ensemble, each
    set's member of every particle (``members``, one (n,) int array a set; () without one)."""

    particles: tuple[Particles, ...]
    t_s: float = 0.0
    members: tuple = ()


@dataclass
class _Detections:
    """Detection state of one strategy's batch: exposure and detection times (R, M)."""

    exposure: np.ndarray
    det_rel: np.ndarray  # window-relative detection time (s), -1 = not yet
    det_abs: np.ndarray  # seconds since splash, NaN = not detected


@dataclass
class _SortieClock:
    """One strategy's aircraft against their sorties in the open window, arrays (R, A).

    start_s: when each went on station (s from the window start, NaN = not yet); out_s: its transit out
    from the base to there (s); left: it has left station for its base.
    """

    start_s: np.ndarray
    out_s: np.ndarray
    left: np.ndarray
    transits: list


class _Batch:
    """The state of one :meth:`Simulation.run`: particles, strategies, density, recorder, clocks."""

    def __init__(self, sim: Simulation, R: np.ndarray, tracked: int):
        s, lay = sim.setup, sim.layout
        nR, M = R.size, s.targets
        self.R = R
        tracers = sim.initial_tracers()
        self.tracers = _Clocked((tracers,), members=sim.members(tracers.n))
        targets, self.thresholds = sim.initial_targets(R)
        self.targets = _Clocked((targets,), members=sim.members(s.targets, nR))
        ctx = Context(setup=s, realizations=R, layout=lay, land=sim.land, capacity=s.max_aircraft * s.total_steps + 1,
                      sweep_width_m=sim.sweep_width_m, timer=sim.stage)
        self.strategies: dict[str, Strategy] = {name: registry.info(name).load()(name, ctx) for name in s.strategies}
        # every strategy's drifting coverage (a Coverage keeps its own clock, t_s)
        self.coverage = [c for st in self.strategies.values() for c in st.coverages]
        # on the host every strategy detects in one launch (detect_all): their detection state is stacked (S, R, M),
        # each strategy's a layer, and the bins have a layer each; on a device each detects in turn on shared bins
        S = len(self.strategies)
        self.stacked = not lay.device and S > 1 and s.paper_detection  # detect_all: the paper law's kernel
        self.bins = DetectionBins(s.grid, nR, s.max_aircraft, layers=S if self.stacked else 1)
        if self.stacked:
            exposure, det_rel = lay.zeros((S, nR, M)), np.full((S, nR, M), -1.0, lay.dtype)
            self.detection_layers = (exposure, det_rel)
            self.detections = {name: _Detections(exposure=exposure[k], det_rel=det_rel[k],
                                                 det_abs=np.full((nR, M), np.nan))
                               for k, name in enumerate(s.strategies)}
        else:
            self.detections = {name: _Detections(exposure=lay.zeros((nR, M)), det_rel=np.full((nR, M), -1.0, lay.dtype),
                                                 det_abs=np.full((nR, M), np.nan)) for name in s.strategies}
        self.rec = Recorder(s.windows, s.strategies, nR, M, s.max_aircraft, tracked=min(tracked, nR),
                            land=sim._search_land())
        self.density: Density | None = None
        self.path: TargetPath | None = None  # the targets' path in the open window
        self.next_density_s = 0.0
        self.next_remap_s = 0.0
        self.sortie_clock: dict[str, _SortieClock] = {}  # per strategy, the open window's (Simulation.return_to_base)

    @property
    def tracer_particles(self) -> Particles:
        return self.tracers.particles[0]

    @property
    def target_particles(self) -> Particles:
        return self.targets.particles[0]

    @property
    def targets_now(self) -> Particles:
        """The targets where they are now: in a window on their path between keyframes."""
        return self.path.now if self.path is not None else self.target_particles


class Simulation:
    """Run every strategy of a setup over its windows for batches of realizations.

    ``timings``: seconds spent per stage (drift, density, coverage_remap, targets, agents, splat,
    mismatch, dct, detection), summed over the runs.
    """

    def __init__(self, setup: SimulationSetup):
        self.setup = setup
        info = backend.current()
        device = info.is_gpu if setup.device_arrays is None else bool(setup.device_arrays)
        self.layout = ArrayLayout(device=device, dtype=info.dtype)
        from tisearch.kernels import search as ks  # Taichi: imported when a simulation is built

        self.ks = bound(ks)  # launched on bound arguments (tisearch.search.launch)
        self.sweep_width_m = setup.sweep_width_m  # what the strategies' models believe: the sensors' W
        self.timings: dict[str, float] = {}
        physics = {"wind": setup.wind, "diffusivity_m2s": setup.diffusivity_m2s, "jibe_per_hour": setup.jibe_per_hour}
        self.drifter = Drifter(setup.flow, setup.drift_method, setup.drift_dt_s, setup.drift_tolerance_m, **physics)
        # targets move inside a window from keyframe to keyframe (one RK4 step each), detection reading
        # their path linearly in time between (tisearch.search.targets)
        self.key_drifter = Drifter(setup.flow, "rk4", max(setup.target_keyframe_s, setup.step_s), **physics)
        # the coverage samples' night: one advance of longer fixed steps (setup.coverage_night_dt_s), or None: with
        # the tracers, chunk by chunk, at the drift's step
        self.night_drifter = None
        if setup.drift_method != "rk45" and setup.coverage_night_dt_s > 0:
            self.night_drifter = Drifter(setup.flow, setup.drift_method,
                                         max(setup.coverage_night_dt_s, setup.drift_dt_s), **physics)
        # a forcing ensemble: the tracers and targets that a drifter above moves drift through its ensemble twin
        self._ensembles: dict = {}
        if setup.forcing:
            from tisearch.search.forcing import EnsembleDrifter

            walk = {"diffusivity_m2s": setup.diffusivity_m2s, "jibe_per_hour": setup.jibe_per_hour}
            self._ensembles[self.drifter] = EnsembleDrifter(setup.forcing, setup.drift_method, setup.drift_dt_s,
                                                            setup.drift_tolerance_m, **walk)
            self._ensembles[self.key_drifter] = EnsembleDrifter(setup.forcing, "rk4", self.key_drifter.dt_s, **walk)
        self.land = self.layout.to_kernel(self._search_land())  # static: uploaded once

    # ------------------------------------------------------------------ the time loop
    def run(self, realizations=None, progress=None, tracked: int = 1) -> dict:
        """Simulate a batch; returns arrays keyed as in the results file (see tisearch.outputs.results).

        Parameters
        ----------
        realizations : array of int, optional
            Realization numbers (default: the setup's).
        progress : callable, optional
            ``progress(1, window)`` after every search step.
        tracked : int
            How many of the batch's first realizations store their target positions in the frames.
        """
        s = self.setup
        b = _Batch(self, np.asarray(s.realizations if realizations is None else realizations), tracked)
        # drift to the first recorded frame without recording
        self._drift(self.drifter, max(0.0, s.windows[0].start_s - FRAME_OUTSIDE_S), b.tracers, b.targets,
                    *b.coverage)
        for w in s.windows:
            self.night(b, w)
            self.open_window(b, w)
            n = w.steps(s.step_s)
            dt = w.duration_s / n
            for k in range(n):
                now = Step(t_s=w.start_s + k * dt, t_rel_s=k * dt, dt_s=dt)
                self.record_frame(b, now)
                self.update_density(b, now)
                self.remap_coverage(b, now)
                move = self.drift_targets(b, now)
                held = {}
                for name, strategy in b.strategies.items():
                    held[name] = self.hold_off_station(strategy.agents, now)
                    self.return_to_base(b, name, strategy.agents, now)
                    strategy.step(now, StepView(b.density, b.tracer_particles))
                    if not b.stacked:
                        self.detect(b, name, move, now)
                if b.stacked:
                    self.detect_all(b, move, now)
                for name, strategy in b.strategies.items():
                    self.record_track(b, name, now, w)
                    for a, act in held[name]:
                        strategy.agents.active[:, a] = act
                if progress is not None:
                    progress(1, w)
            self.close_window(b, w)
        b.rec.frame(s.windows[-1].end_s, b.tracer_particles, b.target_particles, s.grid)  # one after the search
        out = b.rec.finish({name: d.det_abs for name, d in b.detections.items()}, b.tracer_particles)
        forget_all()  # the bound launches' contexts hold this batch's arrays: let them go with it
        return out

    # ------------------------------------------------------------------ the processes
    def _drift(self, drifter: Drifter, t_s: float, *groups) -> None:
        """The one place particles drift: every group from the time it reached to ``t_s``.

        A group keeps ``t_s``, the time it has reached: the tracers and the targets (:class:`_Clocked`,
        drifted here; with a forcing ensemble through the ensemble twin of ``drifter``, each particle in
        its member's flow) and each :class:`Coverage`, which drifts itself with ``advance(drifter, t_s)``
        (its samples laid since its last drift drift from the time they were laid).
        """
        # the clocked groups (tracers, targets) that start together drift together, interval by interval
        # (Drifter.advance_many: each interval read once, not once per group; the same bits)
        together: dict[float, list] = {}
        for g in groups:
            if isinstance(g, _Clocked):
                together.setdefault(g.t_s, []).append(g)
        ensemble = self._ensembles.get(drifter)
        for t0, gs in together.items():
            # state changes (tisearch.search.transitions) cut the drift at their switch times; else one piece
            for a, b in transitions.pieces([p for g in gs for p in g.particles], t0, t_s, self.setup.drift_dt_s):
                if b != a and ensemble is not None:
                    for g in gs:
                        for p, member in zip(g.particles, g.members, strict=True):
                            ensemble.advance(p, member, a, b)
                elif b != a:
                    drifter.advance_many([p for g in gs for p in g.particles], a, b)
            for g in gs:
                g.t_s = t_s
        for g in groups:
            if not isinstance(g, _Clocked):
                g.advance(drifter, t_s)

    def night(self, b: _Batch, w: Window) -> None:
        """Between windows: everything drifts to the window's start in FRAME_OUTSIDE_S chunks, with frames.

        With a ``night_drifter`` the coverage samples are not in the frames' chunks: they drift the whole night
        in one advance of its longer steps (what the search reads of them is the rebuilt grid at the window's
        start; benchmarks/accuracy/coverage_night.py measures the longer steps' error after a night).
        """
        with self.stage("drift"):
            chunked = b.coverage if self.night_drifter is None else ()
            t = b.tracers.t_s
            while t < w.start_s - 1e-6:
                if b.rec.wants_frame(t):
                    b.rec.frame(t, b.tracer_particles, b.target_particles, self.setup.grid)
                t = min(w.start_s, t + FRAME_OUTSIDE_S)
                self._drift(self.drifter, t, b.tracers, b.targets, *chunked)
            if self.night_drifter is not None:
                self._drift(self.night_drifter, w.start_s, *b.coverage)

    def open_window(self, b: _Batch, w: Window) -> None:
        """The window's start: density, the day's records, coverage rebuilt, aircraft spawned."""
        s, tracers = self.setup, b.tracer_particles
        b.density = self._density(tracers)
        b.rec.day(w, b.density.p)
        b.rec.polygon("reported", w.day, s.reported.get(w.day))
        hull = self._hull(tracers)
        b.rec.polygon("hull", w.day, hull)
        for c in b.coverage:
            c.rebuild()
        view = WindowView(b.density, tracers, hull, s.reported.get(w.day))
        for strategy in b.strategies.values():
            for key, geom in strategy.spawn(w, view).items():
                b.rec.polygon(key, w.day, geom)
        b.sortie_clock = {}
        b.next_density_s = w.start_s + DENSITY_UPDATE_S
        b.next_remap_s = w.start_s + s.coverage_remap_s
        dt = w.duration_s / w.steps(s.step_s)
        b.path = TargetPath(b.target_particles, w.start_s, w.end_s, steps_per_keyframe(s.target_keyframe_s, dt) * dt,
                            lambda t: self._drift(self.key_drifter, t, b.targets))

    def record_frame(self, b: _Batch, now: Step) -> None:
        if b.rec.wants_frame(now.t_s):
            b.rec.frame(now.t_s, b.tracer_particles, b.targets_now, self.setup.grid, b.density.p)

    def update_density(self, b: _Batch, now: Step) -> None:
        """Every DENSITY_UPDATE_S: the tracers drift on and p is recomputed."""
        if now.t_s < b.next_density_s - 1e-6:
            return
        with self.stage("density"):
            self._drift(self.drifter, b.next_density_s, b.tracers)
            b.density = self._density(b.tracer_particles)
            b.next_density_s += DENSITY_UPDATE_S

    def remap_coverage(self, b: _Batch, now: Step) -> None:
        """Every coverage_remap_s: the coverage samples drift on and the grids are rebuilt from them."""
        if now.t_s < b.next_remap_s - 1e-6:
            return
        with self.stage("coverage_remap"):
            self._drift(self.drifter, b.next_remap_s, *b.coverage)
            for c in b.coverage:
                c.rebuild()
            b.next_remap_s += self.setup.coverage_remap_s

    def drift_targets(self, b: _Batch, now: Step) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The targets move over the step along their path; returns (x0, y0, x1, y1), their positions at
        the step's start and end (m; detection is exact on the pair)."""
        with self.stage("targets"):
            return b.path.move(now.t_s + now.dt_s)

    def detect(self, b: _Batch, name: str, move, now: Step) -> None:
        """Exposure of every undetected target to the strategy's segments over the step (``move``: the
        targets' (x0, y0, x1, y1) from :meth:`drift_targets`)."""
        with self.stage("detection"):
            s, ag, d = self.setup, b.strategies[name].agents, b.detections[name]
            nR, M = b.R.size, s.targets
            tx0, ty0, tx1, ty1 = move
            if not s.paper_detection:  # the fleet's own law, compiled in; per-aircraft reach and scale
                det, A = s.detection, ag.ax.shape[1]
                self.ks.detect_sensor(tx0.reshape(nR, M), ty0.reshape(nR, M), tx1.reshape(nR, M),
                                      ty1.reshape(nR, M), ag.ax, ag.ay, ag.px, ag.py, ag.active, d.exposure,
                                      b.thresholds, d.det_rel, now.t_rel_s, now.dt_s, det.reach[:A], det.scale[:A],
                                      det.law)
                return
            self.ks.detect(tx0.reshape(nR, M), ty0.reshape(nR, M), tx1.reshape(nR, M), ty1.reshape(nR, M),
                           ag.ax, ag.ay, ag.px, ag.py, ag.active, d.exposure, b.thresholds, d.det_rel, now.t_rel_s,
                           now.dt_s, s.radius_m, s.t_detect_s, *b.bins.args_for(ag.ax.shape[1]))

    def detect_all(self, b: _Batch, move, now: Step) -> None:
        """:meth:`detect` for every strategy in one launch (``detect_all``): the targets read once a step, each
        strategy's aircraft stacked (S, R, A: every fleet is ``setup.max_aircraft`` wide, Agents.grounded); the
        same exposures and times as strategy by strategy."""
        with self.stage("detection"):
            s, nR, M = self.setup, b.R.size, self.setup.targets
            ags = [st.agents for st in b.strategies.values()]
            S, A = len(ags), ags[0].ax.shape[1]
            # the kernel takes flat arrays (C order) and their sizes: (S, R, A) aircraft, (S, R, M) states
            stack = [np.stack([getattr(ag, k) for ag in ags]).ravel() for k in ("ax", "ay", "px", "py", "active")]
            exposure, det_rel = b.detection_layers
            bins, *tail = b.bins.args_for_all(A)
            self.ks.detect_all(*move, *stack, exposure.ravel(), b.thresholds.ravel(), det_rel.ravel(), now.t_rel_s,
                               now.dt_s, s.radius_m, s.t_detect_s, bins.ravel(), *tail, S, nR, A, M, *bins.shape[2:])

    def hold_off_station(self, agents, now: Step) -> list:
        """Per-aircraft times on station (``setup.aircraft_on_station_s``): an aircraft past its end lands;
        one before its start waits, inactive over the step (it neither moves nor detects). Returns the
        waiting aircraft and their activity, given back after the step. Nothing without such times."""
        ons = self.setup.aircraft_on_station_s
        waiting = []
        if ons is None:
            return waiting
        for a, (t0, t1) in enumerate(ons[: agents.active.shape[1]]):
            if now.t_rel_s >= t1 - 1e-6:
                agents.active[:, a] = 0
            elif now.t_rel_s < t0 - 1e-6:
                waiting.append((a, agents.active[:, a].copy()))
                agents.active[:, a] = 0
        return waiting

    def return_to_base(self, b: _Batch, name: str, agents, now: Step) -> None:
        """With bases (``setup.sorties``): an aircraft leaves station for good once its sortie would not fit.

        It leaves at the step's start when the transit out from its base to where it went on station, its time
        on station to the step's end, the transit home from where it is, one step's change of that transit
        (``v dt`` at the cruise speed) and the reserve exceed its endurance; inactive after (it neither moves
        nor detects). The transits are :func:`tisearch.search.planner.transit_fn`'s. Planned strategies are
        skipped: their paths already end where the sortie fits (``planner.fit_path``). Nothing without bases.
        """
        s = self.setup
        if not s.sorties or agents.plans:
            return
        nR, A = agents.active.shape[0], min(agents.active.shape[1], len(s.sorties))
        clock = b.sortie_clock.get(name)
        if clock is None:
            from tisearch.search.planner import transit_fn

            clock = b.sortie_clock[name] = _SortieClock(
                start_s=np.full((nR, A), np.nan), out_s=np.zeros((nR, A)), left=np.zeros((nR, A), bool),
                transits=[transit_fn(s.plane, so) for so in s.sorties[:A]])
        for a in range(A):
            left = clock.left[:, a]
            if left.any():
                agents.active[left, a] = 0
            fly = (np.asarray(agents.active[:, a]) != 0) & ~left
            if not fly.any():
                continue
            so = s.sorties[a]
            xy = np.stack([np.asarray(agents.px[:, a], float), np.asarray(agents.py[:, a], float)], axis=1)
            home = clock.transits[a](xy)
            new = fly & np.isnan(clock.start_s[:, a])
            clock.start_s[new, a] = now.t_rel_s
            clock.out_s[new, a] = home[new]
            step_s = now.dt_s * (1.0 + np.asarray(agents.speed[:, a], float) / so.cruise_ms)
            airborne = clock.out_s[:, a] + (now.t_rel_s - clock.start_s[:, a]) + step_s + home
            go = fly & (airborne + so.reserve_s > so.endurance_s)
            if go.any():
                clock.left[go, a] = True
                agents.active[go, a] = 0

    def record_track(self, b: _Batch, name: str, now: Step, w: Window) -> None:
        t = now.t_s + now.dt_s
        if b.rec.wants_track(t, w):
            b.rec.track(name, t, b.strategies[name].agents)

    def close_window(self, b: _Batch, w: Window) -> None:
        """The window's end: detection times fixed, aircraft grounded, tracers and coverage drift to the end."""
        for name, d in b.detections.items():
            new = (d.det_rel >= 0) & np.isnan(d.det_abs)
            d.det_abs[new] = w.start_s + d.det_rel[new]
            b.strategies[name].agents.active[:] = 0
        # the targets reached the last keyframe, the window's end up to rounding: the night starts there
        b.targets.t_s = w.end_s
        b.path = None
        for c in b.coverage:  # the vertices no rebuild reads again sit out the night's drift
            c.retire_grouped()
        self._drift(self.drifter, w.end_s, b.tracers, *b.coverage)

    # ------------------------------------------------------------------ pieces
    @contextmanager
    def stage(self, key: str) -> Iterator[None]:
        """Add the time spent in the block to ``timings[key]``."""
        t0 = _time.perf_counter()
        try:
            yield
        finally:
            self.timings[key] = self.timings.get(key, 0.0) + (_time.perf_counter() - t0)

    def members(self, n: int, sets: int = 1) -> tuple:
        """With a forcing ensemble, the member of each particle of a population: ``sets`` runs of ``n`` (a
        batch's realizations of ``n`` targets each, shared alike), as a 1-tuple of one (sets * n,) int array;
        () without one."""
        if not self.setup.forcing:
            return ()
        from tisearch.search.forcing import member_of

        return (np.tile(member_of([m.weight for m in self.setup.forcing], n), sets),)

    def drift_tracers(self, tracers: Particles, t0_s: float, t1_s: float) -> Particles:
        """Drift a whole set of tracers (:meth:`initial_tracers`' order) from t0_s to t1_s as the run drifts
        them: through ``drifter``, or each through its member's flow with a forcing ensemble."""
        return self._drift_alone(tracers, t0_s, t1_s, 1)

    def drift_realizations(self, targets: Particles, t0_s: float, t1_s: float) -> Particles:
        """Drift the targets of whole realizations (:meth:`initial_targets`' order) from t0_s to t1_s as the
        run drifts them (each realization's targets shared among a forcing ensemble's members alike)."""
        return self._drift_alone(targets, t0_s, t1_s, max(1, targets.n // max(1, self.setup.targets)))

    def _drift_alone(self, particles: Particles, t0_s: float, t1_s: float, sets: int) -> Particles:
        ensemble = self._ensembles.get(self.drifter)
        for a, b in transitions.pieces([particles], t0_s, t1_s, self.setup.drift_dt_s):
            if ensemble is None:
                self.drifter.advance(particles, a, b)
            else:
                ensemble.advance(particles, self.members(particles.n // sets, sets)[0], a, b)
        return particles

    def initial_tracers(self) -> Particles:
        s = self.setup
        xy = s.initial_tracers_xy if s.initial_tracers_xy is not None else halton_in_polygon(s.splash, s.tracers)
        p = Particles(xy[:, 0], xy[:, 1], release_s=s.initial_tracers_release_s,
                      **leeway_streams(xy.shape[0], s.leeway, realization_rng(s.seed, 0, TRACER_LEEWAY_STREAM)))
        return transitions.attach_for(p, s.leeway, xy.shape[0])

    def initial_targets(self, realizations) -> tuple[Particles, np.ndarray]:
        s = self.setup
        xs, rel, thr, lw = [], [], [], []
        for r in realizations:
            rng = realization_rng(s.seed, r, TARGET_STREAM)
            drawn = s.target_sampler(rng, s.targets) if s.target_sampler is not None else None
            if isinstance(drawn, tuple):  # (positions, release times)
                xs.append(np.asarray(drawn[0]))
                rel.append(np.asarray(drawn[1], float))
            elif drawn is not None:
                xs.append(np.asarray(drawn))
            else:
                xs.append(uniform_in_polygon(s.splash, s.targets, rng))
            thr.append(realization_rng(s.seed, r, THRESHOLD_STREAM).exponential(1.0, s.targets))
            lw.append(leeway_streams(s.targets, s.leeway, realization_rng(s.seed, r, LEEWAY_STREAM)))
        xy = np.concatenate(xs)
        streams = {k: np.concatenate([d[k] for d in lw]) for k in ("coef", "sign", "key")}
        release = np.concatenate(rel) if len(rel) == len(xs) and rel else None
        return (transitions.attach_for(Particles(xy[:, 0], xy[:, 1], release_s=release, **streams), s.leeway,
                                       s.targets),
                np.ascontiguousarray(np.stack(thr), dtype=self.layout.dtype))

    def _search_land(self) -> np.ndarray:
        """Land on the search grid (computed once): every cell any part of which the drift calls land.

        On the currents' own nodes that is :meth:`FlowField.land_covering` (no aircraft, target or
        density on a point whose nearest node is land); on a plane flow grid, its nearest cell.
        """
        if getattr(self, "_land_np", None) is None:
            s, g, fg = self.setup, self.setup.grid, self.setup.flow.grid
            if s.flow.nodes.geo:
                land = s.flow.land_covering(s.plane, g)
            else:
                i = np.clip(((g.x - fg.x0) / fg.dx).astype(int), 0, fg.nx - 1)
                j = np.clip(((g.y - fg.y0) / fg.dx).astype(int), 0, fg.ny - 1)
                land = s.flow.land[np.ix_(j, i)]
            self._land_np = np.ascontiguousarray(np.asarray(land, np.uint8))
        return self._land_np

    def _density(self, tracers: Particles) -> Density:
        """p of the tracers, with ln p, its mask and Koopman's balance, in the kernels' form."""
        g, lay = self.setup.grid, self.layout
        p = density(tracers, g, tracers.n, DENSITY_SMOOTH_CELLS, land=self._search_land())  # zero on land
        mask = (p > 0).astype(np.uint8)
        with np.errstate(divide="ignore"):
            lnp = np.where(mask == 1, np.log(np.where(mask == 1, p, 1.0)), 0.0)
        balance = KoopmanBalance(lnp[mask == 1], g.cell_area) if mask.any() else None
        # p, ln p and the mask change every DENSITY_UPDATE_S: uploaded then, read by every step
        return Density(p=p, p_kernel=lay.to_kernel(np.asarray(p, lay.dtype)),
                       lnp=lay.to_kernel(np.asarray(lnp, lay.dtype)), mask=lay.to_kernel(mask), balance=balance)

    def _hull(self, tracers: Particles):
        keep = tracers.state != OUTSIDE
        if keep.sum() < 3:
            return None
        pts = np.stack([tracers.x[keep], tracers.y[keep]], axis=1).astype(np.float64)
        hull = MultiPoint(pts).convex_hull
        hull = hull.intersection(shapely.box(*self.setup.grid.bounds()))
        return hull if hull.area > 0 else None
