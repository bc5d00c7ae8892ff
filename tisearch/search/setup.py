"""The frozen setup the engine runs: a scenario translated once onto the plane (metres, seconds).

:func:`tisearch.config.assemble.build_setup` makes one from a scenario and
:mod:`tisearch.config.idealized` from the scenario schema's defaults; nothing changes it
afterwards (per-run choices such as how many realizations store their target frames are
arguments of :meth:`tisearch.search.engine.Simulation.run`). Every default lives in the scenario
schema (:mod:`tisearch.config.scenario`), none here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid, Plane
from tisearch.search.sensors import FleetDetection


@dataclass(frozen=True)
class Window:
    """One daily search window, in seconds since the splash; ``day`` is its index."""

    start_s: float
    end_s: float
    aircraft: int
    day: int

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def steps(self, step_s: float) -> int:
        """Search steps in the window: the window divided into equal steps of at most ``step_s``."""
        import math

        return int(math.ceil((self.end_s - self.start_s) / step_s - 1e-9))


@dataclass(frozen=True)
class SteeringSettings:
    """Spectral steering of one steered strategy (scenario sections [mdsmc], [dsmc]).

    beta: Sobolev index of Lambda_k = (1 + |k|^2)^beta (eq. 12); wavenumber_length_m: the length
    |k| is measured in (0: integer mode indices); sigma_m: RBF footprint scale (m); coverage_units:
    "calibrated" or "literal"; koopman_window_s: Delta t of eq. 8 (s); potential_update_s: interval
    between potential updates (s); potential_cells: cells along the long side of the grid the
    potential is solved on, a whole fraction of the search grid (0: the search grid itself);
    potential_full_s: interval between full transforms of u, the updates between them refreshing u
    near each aircraft (0: every update a full transform; :mod:`tisearch.search.potential_refresh`);
    potential_halo_cells: how far (cells) around an aircraft's patch a refresh takes the change in;
    potential_full_on_change: whether a new density or coverage grid forces a full transform (False: the
    refreshes take its change in near each aircraft, the next scheduled full transform everywhere).
    """

    beta: float
    wavenumber_length_m: float
    sigma_m: float
    coverage_units: str
    koopman_window_s: float
    potential_update_s: float
    potential_cells: int = 0
    potential_full_s: float = 0.0
    potential_halo_cells: int = 16
    potential_full_on_change: bool = True


@dataclass(frozen=True)
class SimulationSetup:
    """Everything the time loop needs, already on the plane (metres, seconds). Frozen.

    Parameters
    ----------
    plane, flow, grid : Plane, FlowField, Grid
        The projection, the currents on the plane and the search grid.
    splash : Polygon
        Splash polygon (plane metres): tracers and targets are seeded in it.
    windows : tuple of Window
    reported : Mapping
        Day index -> reported area (plane geometry) or None.
    strategies : tuple of str
        Registered strategy names (:mod:`tisearch.search.strategies.registry`), in run order.
    tracers, targets : int
        Tracers for the density p; targets per realization.
    realizations : tuple of int
        Realization numbers :meth:`Simulation.run` runs when given none.
    seed : int
    speed_ms : float
        Nominal aircraft speed (m/s); coverage rates are per aircraft at this speed.
    step_s : float
        Search step (s), at most.
    target_keyframe_s : float
        Targets inside a window: one RK4 step per this many seconds (whole search steps), positions
        linear in time between (``tisearch.search.targets``); 0: one RK4 step per search step.
    radius_m, t_detect_s : float
        Sensor radius (m) and expected detection time (s).
    drift_method, drift_dt_s, drift_tolerance_m
        Drift integrator, its step (s) and RK45 tolerance (m).
    steering : Mapping
        Strategy name -> :class:`SteeringSettings` ("mdsmc", "dsmc").
    coverage_remap_s : float
        Interval (s) at which drifting coverage is rebuilt from its Lagrangian samples.
    coverage_night_dt_s : float
        The coverage samples' drift between windows: over the whole night in one advance of fixed steps of this
        (s; at least ``drift_dt_s``), or with 0 in the night's frame chunks as the tracers, at ``drift_dt_s``.
    lawnmower_spacing_m : float
        Track spacing (m); 0: the window's flight time covers the polygon.
    lawnmower_move : bool
        Whether planned tracks move with the tracers' mean drift.
    agent_start : str
        "density" or "uniform": where steered aircraft enter.
    use_taichi_dct : bool
        The potential's transforms in Taichi (the GPU path) rather than scipy.
    initial_tracers_xy : array (N, 2) or None
        Idealised experiments: the tracers (m); None: Halton points in the splash polygon.
    initial_tracers_release_s : array (N,) or None
        The tracers' release times (s since the splash, <= 0), from which a diffusivity schedule counts their
        age; None: the splash.
    target_sampler : callable or None
        ``sampler(rng, n) -> (n, 2)`` or ``-> ((n, 2), (n,) release times)``; None: uniform in the splash.
    aircraft_speeds_ms : tuple or None
        Per-aircraft speeds (m/s) by aircraft index; None: every aircraft flies ``speed_ms``.
    matched_posterior : bool
        lawnmower-matched plans each day on p * exp(-c), c its own drifted coverage.
    device_arrays : bool or None
        Grids in Taichi device arrays (the GPU layout); None: on a GPU only.
    wind, diffusivity_m2s, leeway, jibe_per_hour
        Drift = current + leeway + diffusion (``search.drift.Drifter``): the 10 m wind field (or
        None), K (m^2/s), ``draw(n, rng) -> (coef, sign)`` of each target's and tracer's leeway
        (or None), jibes per hour.
    aircraft_on_station_s : tuple or None
        Per-aircraft time on station, (start, end) in seconds after each window's start, by aircraft
        index (a scenario's ``[[aircraft]]``: transits from the bases); None: every aircraft is on
        station for the whole window.
    sorties : tuple or None
        Each aircraft's sortie (:class:`tisearch.config.fleet.Sortie`: base, cruise speed, endurance, reserve), by
        aircraft index, with ``aircraft_on_station_s``: the planned strategies end their paths where the flight
        home fits (:func:`tisearch.search.planner.fit_path`); None: no bases, the window is the limit.
    detection : FleetDetection or None
        Each aircraft's sensor and the detection kernel's law (:func:`tisearch.search.sensors.fleet_detection`,
        one sensor per aircraft index, at least ``max_aircraft``); None: the paper's exposure law of
        ``radius_m`` and ``t_detect_s`` for every aircraft.
    forcing : tuple of tisearch.search.forcing.Member or None
        A forcing ensemble (a scenario's ``[[forcing]]``): the tracers and each realization's targets are shared
        among the members by weight (:func:`tisearch.search.forcing.member_of`) and drift through their own
        member's flow and wind; ``flow`` and ``wind`` are then the heaviest member's, for what needs one flow
        (the coverage samples, flow maps, the land raster). None: every particle drifts through ``flow``.
    """

    plane: Plane
    flow: FlowField
    grid: Grid
    splash: Polygon
    windows: tuple[Window, ...]
    reported: Mapping[int, BaseGeometry | None]
    strategies: tuple[str, ...]
    tracers: int
    targets: int
    realizations: tuple[int, ...]
    seed: int
    speed_ms: float
    step_s: float
    radius_m: float
    t_detect_s: float
    drift_method: str
    drift_dt_s: float
    drift_tolerance_m: float
    steering: Mapping[str, SteeringSettings]
    coverage_remap_s: float
    lawnmower_spacing_m: float
    lawnmower_move: bool
    agent_start: str
    use_taichi_dct: bool = False
    initial_tracers_xy: object = field(default=None, compare=False)
    initial_tracers_release_s: object = field(default=None, compare=False)
    target_sampler: Callable | None = field(default=None, compare=False)
    aircraft_speeds_ms: tuple[float, ...] | None = None
    matched_posterior: bool = True
    device_arrays: bool | None = None
    wind: FlowField | None = field(default=None, compare=False)
    diffusivity_m2s: float = 0.0
    leeway: Callable | None = field(default=None, compare=False)
    jibe_per_hour: float = 0.0
    aircraft_on_station_s: tuple[tuple[float, float], ...] | None = None
    target_keyframe_s: float = 600.0
    coverage_night_dt_s: float = 0.0
    detection: FleetDetection | None = None
    sorties: tuple | None = field(default=None, compare=False)
    forcing: tuple | None = field(default=None, compare=False)

    def __post_init__(self):
        # lists and dicts become tuples and read-only mappings: nothing can change a setup in place
        set_ = object.__setattr__
        set_(self, "windows", tuple(self.windows))
        set_(self, "strategies", tuple(self.strategies))
        set_(self, "realizations", tuple(int(r) for r in self.realizations))
        set_(self, "reported", MappingProxyType(dict(self.reported)))
        set_(self, "steering", MappingProxyType(dict(self.steering)))
        if self.aircraft_speeds_ms is not None:
            set_(self, "aircraft_speeds_ms", tuple(float(v) for v in self.aircraft_speeds_ms) or None)
        if self.aircraft_on_station_s is not None:
            set_(self, "aircraft_on_station_s", tuple((float(a), float(b)) for a, b in self.aircraft_on_station_s))
        if self.sorties is not None:
            set_(self, "sorties", tuple(self.sorties) or None)
        if self.forcing is not None:
            set_(self, "forcing", tuple(self.forcing) or None)
        if self.initial_tracers_xy is not None:
            import numpy as np

            xy = np.array(self.initial_tracers_xy, dtype=np.float64)
            xy.setflags(write=False)
            set_(self, "initial_tracers_xy", xy)

    @property
    def total_steps(self) -> int:
        """Search steps over all windows."""
        return sum(w.steps(self.step_s) for w in self.windows)

    @property
    def max_aircraft(self) -> int:
        """The largest fleet of any window (at least 1)."""
        return max([w.aircraft for w in self.windows] + [1])

    @property
    def paper_detection(self) -> bool:
        """Whether every aircraft detects under the paper's exposure law (the kernels ``detect``/``detect_all``)."""
        return self.detection is None or self.detection.paper

    @property
    def sweep_width_m(self) -> float:
        """The sweep width (m) the strategies' models take: the paper law's at ``speed_ms``, or the fleet's
        sensors' (:attr:`FleetDetection.sweep_width_m`)."""
        if self.paper_detection:
            from tisearch.search.sensor import sweep_width_detection

            return sweep_width_detection(self.radius_m, self.speed_ms, self.t_detect_s)
        return self.detection.sweep_width_m
