"""``tisearch plan``: the next sortie of every aircraft of a search window, exported for the crews.

The density is drifted from the splash to the window's start exactly as ``run`` drifts it; tracks
already flown (``--searched``) make it the posterior p exp(-c); the planner
(:func:`tisearch.search.planner.plan_search`) lays the tracks in the drifting frame; the outputs
(:mod:`tisearch.outputs.plan_export`) are plan.geojson, plan.kml, plan.gpx, waypoints.csv,
probability.nc, containment.geojson, plan.png and plan.md, and for the coordinator and the crews
(:mod:`tisearch.outputs.products`) sap.md, a briefing sheet per aircraft and probability.tif. Every
input is checked before the first file is written, and each file is written whole or not at all.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tisearch import backend
from tisearch.errors import InputError

PLAN_STRATEGIES = ("planner",)
CONTAINMENT = (0.5, 0.9, 0.99)
LATLON_STEP_DEG = 0.02  # probability.nc grid (about 2 km, the search grid's scale)
PLAN_FILES = ("plan.geojson", "plan.kml", "plan.gpx", "waypoints.csv", "probability.nc", "containment.geojson",
              "plan.png", "plan.md")
MAX_WAYPOINTS = 100  # each aircraft's exported route at most (tisearch.search.planner.route)
NOT_NEEDED_POS = 5e-4  # an aircraft whose route alone expects less is not needed (stays on the ground)
REPLAN_MARGIN = 1.25  # the second plan shortens a sortie by this times its first overrun (the ends move too)
ENDURANCE_ESTIMATE = True  # the first plan's times on station allow for the overrun where the mass lies
# a first plan overrunning by at most this fraction of a time on station is ended in time, not planned again: the
# second plan costs as much as the first (benchmarks/speed/bench_plan.py, area A with bases)
REPLAN_TOLERANCE = 0.06
MIN_ON_STATION_S = 600.0  # the shortest time on station planned (s)
TRACERS_GRID = True  # the search grid sized from the tracers the plan drifts where that is build_setup's grid


@dataclass
class PlanResult:
    """What ``plan`` computed, before anything is written (plane metres, seconds since the splash)."""

    scenario: object
    setup: object
    window: object
    t_splash: np.datetime64
    prior: np.ndarray  # (ny, nx) p at the window start, posterior of --searched (m-2)
    prior_raw: np.ndarray  # p before --searched
    after: np.ndarray  # posterior if the plan finds nothing
    plan: object  # tisearch.search.planner.Plan
    searched: list = field(default_factory=list)
    runtime_s: float = 0.0
    routes: list = field(default_factory=list)  # each aircraft's flyable route (AircraftPlan, few waypoints)
    route_pos: float = float("nan")  # expected POS of the routes (the plan's own is of the dense paths)
    max_waypoints: int = 0
    sorties: list = field(default_factory=list)  # tisearch.config.fleet.Sortie per aircraft ([[aircraft]])
    first_airborne_s: list = field(default_factory=list)  # the first plan's time airborne per aircraft (s)
    not_needed: list = field(default_factory=list)  # aircraft indices with nothing worth flying
    optimum: float = float("nan")  # Stone's optimum of the window's effort on ``prior`` (exponential law)
    land: np.ndarray | None = None  # land on the search grid (bool, (ny, nx)): the GeoTIFF's nodata
    samples: tuple | None = None  # the targets the expected POS counts (tisearch.search.planner.tracer_samples)
    route_s: float = 0.0  # time spent cutting the routes and judging them (s)
    by_hypothesis: list = field(default_factory=list)  # tisearch.search.prior.plan_pos_by_hypothesis's rows

    @property
    def fraction_of_optimum(self) -> float:
        """The routes' expected POS over the optimum (above 1 where parallel tracks beat the random-search law)."""
        return self.route_pos / self.optimum if self.optimum > 0 else float("nan")

    @property
    def window_start(self) -> np.datetime64:
        return self.t_splash + np.timedelta64(int(round(self.window.start_s)), "s")


def day_index(sc, day) -> int:
    """The index in ``search.days`` of the day planned (a date string or None: the first); `InputError` for
    a day that is not one of them."""
    days = [np.datetime64(d, "D") for d in sc.search.days]
    if day is None:
        return 0
    try:
        want = np.datetime64(str(day), "D")
    except ValueError:
        raise InputError("command line", "--day", "a date YYYY-MM-DD", day) from None
    if want not in days:
        raise InputError("command line", "--day", "one of the scenario's search days " +
                         ", ".join(str(d) for d in days), day)
    return days.index(want)


def _window_scenario(sc, day):
    """The scenario cut down to the one window planned (day: a date string or None: the first)."""
    from tisearch.config import scenario as scn

    k = day_index(sc, day)
    d0 = sc.search.days[k]
    changes = {"search.days": [d0], "search.aircraft": [sc.search.aircraft[k]], "search.delays_days": [0],
               "reported_areas": [r for r in sc.reported_areas if r.day == d0]}
    return scn.with_overrides(sc, **changes), k


def check_plan_options(sc, day=None, strategy: str = "planner", max_waypoints: int = MAX_WAYPOINTS) -> None:
    """`InputError` for a ``day`` not among the scenario's search days, an unknown ``strategy`` or fewer than 2
    waypoints a route: checked before anything is drifted or written."""
    if not (isinstance(max_waypoints, (int, np.integer)) and max_waypoints >= 2):
        raise InputError("command line", "--max-waypoints", "a whole number of waypoints, at least 2", max_waypoints)
    if strategy not in PLAN_STRATEGIES:
        raise InputError("command line", "--strategy", "one of " + ", ".join(PLAN_STRATEGIES), strategy)
    day_index(sc, day)


def plan_window(sc, day=None, strategy: str = "planner", searched=(), log=print,
                max_waypoints: int = MAX_WAYPOINTS, state=None) -> PlanResult:
    """Plan one window of a scenario; nothing is written.

    Parameters
    ----------
    sc : Scenario
    day : str, optional
        The search day planned (YYYY-MM-DD, one of ``search.days``); default the first.
    strategy : str
        ``planner`` (the default and, for now, the only one the command exports).
    searched : sequence of path
        Track files already flown (GPX, GeoJSON, CSV): the plan is made on what they left unfound.
    max_waypoints : int
        Most waypoints of each aircraft's exported route (`tisearch.search.planner.route`).
    state : tisearch.jobs.plan_state.WindowState, optional
        The window's start state (setup, tracers at the window start, their density, the flow map) built for
        ``sc`` and ``day`` (`tisearch.jobs.plan_state.state_key`); None: built here
        (`tisearch.jobs.plan_state.build_state`). The plan is the same either way, bit for bit.
    """
    from tisearch.jobs import plan_state
    from tisearch.search import planner as pl
    from tisearch.search.optimal import stone_allocation
    from tisearch.search.strategies.planner import plan_sensors
    from tisearch.search.trackfile import read_tracks

    check_plan_options(sc, day, strategy, max_waypoints)
    t_start = _time.perf_counter()
    tracks = [(Path(f), read_tracks(f)) for f in searched]
    st = plan_state.build_state(sc, day) if state is None else state
    sc1, setup, w, t_splash, tracers, p_raw = st.scenario, st.setup, st.window, st.t_splash, st.tracers, st.density
    flown = _flown(tracks, setup.plane, t_splash, w)
    g = setup.grid
    surv = pl.searched_survival(g.x, g.y, flown, w.start_s, setup.radius_m, setup.t_detect_s,
                                drifter=st.drifter()) if flown else np.ones_like(p_raw)
    prior = p_raw * surv
    speeds, starts, ends = _fleet_on_station(setup, w)
    fmap = st.flow_map()
    samples = pl.tracer_samples(tracers, surv, g)

    def plan_for(durations):
        # unjudged: the paths are judged once, ended within the sorties (_drop_not_needed)
        return pl.plan_search(prior, g.x, g.y, speeds, durations, setup.sweep_width_m, flow_map=fmap,
                              starts_s=starts)

    sorties = sc1.fleet()[: w.aircraft]
    plan, first_air = _plan_within_endurance(plan_for, ends - starts, ends, sorties, setup.plane,
                                             (prior, g.x, g.y) if ENDURANCE_ESTIMATE else None)
    judge = (prior, g.x, g.y)
    not_needed = _drop_not_needed(plan, judge, setup, samples)
    res = PlanResult(scenario=sc1, setup=setup, window=w, t_splash=t_splash, prior=prior, prior_raw=p_raw,
                     after=prior, plan=plan, searched=[str(f) for f, _ in tracks], sorties=sorties,
                     first_airborne_s=first_air, not_needed=not_needed, samples=samples,
                     optimum=stone_allocation(prior * g.cell_area, g.cell_area, plan.effort_area_m2)[1])
    t_route = _time.perf_counter()
    res.routes, res.route_pos = plan_routes(res, max_waypoints)
    res.route_s = _time.perf_counter() - t_route
    res.max_waypoints = max_waypoints
    res.after = prior * _plan_survival(res.routes, setup, w)
    res.land = st.land
    if sc1.hypotheses:  # the routes' expected POS by hypothesis, from the tracers' shares
        from tisearch.search.prior import plan_pos_by_hypothesis

        res.by_hypothesis = plan_pos_by_hypothesis(sc1.hypotheses, tracers, surv, g, judge, res.routes,
                                                   setup.radius_m, setup.t_detect_s,
                                                   plan_sensors(setup, len(res.routes)))
    res.runtime_s = _time.perf_counter() - t_start
    log(f"{sc.name}: planned {w.aircraft} aircraft for {res.window_start}Z in {res.runtime_s:.1f} s: expected POS "
        f"{plan.expected_pos:.3f}, bound {plan.bound:.3f} ({plan.fraction_of_bound:.2f} of it); routes of at most "
        f"{max_waypoints} waypoints: {res.route_pos:.3f}, {res.fraction_of_optimum:.2f} of the random-search "
        f"optimum {res.optimum:.3f}")
    return res


def _drift_as_probe(setup, tracers) -> bool:
    """Whether ``build_setup``'s probe drift moves its share of the tracers exactly as they move: no leeway (now
    or by a state change) and no diffusion, whose random numbers are the particles' own."""
    from tisearch.search import transitions

    k = setup.diffusivity_m2s
    still = isinstance(k, (int, float, np.floating)) and float(k) == 0.0
    return still and not np.any(tracers.coef) and transitions.schedule_of(tracers) is None


def _tracers_grid(scenario, sim, tracers):
    """The setup of ``sim`` on the search grid sized from its ``tracers`` at its window's start.

    ``build_setup`` sizes the search grid from a probe drift of a share of the tracers
    (`tisearch.config.assemble.probe_indices`); the plan drifts the tracers anyway, so the same share, at the
    window's start and drifted on to its end, sizes it here (`tisearch.config.assemble.grid_of_boxes`). Where that
    share drifts as the probe does (`_drift_as_probe`), the grid is ``build_setup``'s, bit for bit.
    """
    from dataclasses import replace

    from tisearch.config.assemble import grid_of_boxes, probe_indices
    from tisearch.search import transitions
    from tisearch.search.drift import OUTSIDE

    s = sim.setup
    w = s.windows[0]
    pick = probe_indices(tracers.n, s.initial_tracers_xy is not None)
    end = tracers.copy()
    sched = transitions.schedule_of(tracers)
    if sched is not None:  # the copy's own state changes (a schedule records which rows switched)
        transitions.attach(end, sched.take(np.arange(tracers.n)), w.start_s)
    boxes = [s.splash.bounds]
    for p in (tracers, sim.drift_tracers(end, w.start_s, w.end_s)):
        x, y, keep = p.x[pick], p.y[pick], p.state[pick] != OUTSIDE
        if keep.any():
            boxes.append((x[keep].min(), y[keep].min(), x[keep].max(), y[keep].max()))
    return replace(s, grid=grid_of_boxes(scenario, boxes, s.reported, s.flow.grid, s.use_taichi_dct))


def plan_routes(res: PlanResult, max_waypoints: int = MAX_WAYPOINTS) -> tuple[list, float]:
    """Each aircraft's flyable route of at most ``max_waypoints`` (`tisearch.search.planner.simplify_fleet`),
    judged as flown by the detection model on the plan's targets: (routes, their expected POS). Each route's
    ``expected_pos`` is its own share."""
    from tisearch.search import planner as pl
    from tisearch.search.strategies.planner import plan_sensors

    if not (isinstance(max_waypoints, (int, np.integer)) and max_waypoints >= 2):
        raise InputError("command line", "--max-waypoints", "a whole number of waypoints, at least 2", max_waypoints)
    setup, g = res.setup, res.setup.grid
    routes = pl.simplify_fleet(res.plan.aircraft, max_waypoints, res.plan.sweep_width_m,
                               density=(res.prior, g.x, g.y))
    total, per = pl.expected_pos(res.prior, g.x, g.y, routes, setup.radius_m, setup.t_detect_s, res.samples,
                                 plan_sensors(setup, len(routes)))
    for r, e in zip(routes, per, strict=True):
        r.expected_pos = e
    return routes, total


def _plan_within_endurance(plan_for, durations, ends, sorties, plane, density=None):
    """The plan, each aircraft within its endurance less its reserve: (plan, the first plan's airborne s).

    The time on station of a sortie assumes the transit to the splash area's nearest point; the plan's
    first and last vertices lie farther in. So the first plan shortens each time on station by the
    overrun expected from where the mass lies (`tisearch.search.planner.overrun_estimate_s` on
    ``density``: (p (H, W), x (W,), y (H,)); None: not shortened); where it still overruns by more than
    ``REPLAN_TOLERANCE`` of a time on station, the window is planned again with each time on station
    shortened by that overrun too (the planner then shares the effort among the rest), and what still
    overruns is ended where the flight home fits (`tisearch.search.planner.fit_endurance`). Without
    ``[[aircraft]]`` (no bases) the plan is the first one.
    """
    from tisearch.search import planner as pl

    if not sorties:
        return plan_for(durations), []
    transits = [pl.transit_fn(plane, so) for so in sorties]
    limits = [so.airborne_max_s for so in sorties]
    if density is not None:
        expect = np.array([pl.overrun_estimate_s(*density, f, so.transit_s) for f, so in
                           zip(transits, sorties, strict=True)])
        durations = np.maximum(durations - expect, MIN_ON_STATION_S)
    plan = plan_for(durations)
    first = [pl.airborne_s(a, f) for a, f in zip(plan.aircraft, transits, strict=True)]
    over = pl.overrun_s(plan.aircraft, transits, limits)
    if np.any(over > REPLAN_TOLERANCE * durations):
        plan = plan_for(np.maximum(durations - REPLAN_MARGIN * over, MIN_ON_STATION_S))
    plan.aircraft = [pl.fit_endurance(a, f, lim, end) for a, f, lim, end in
                     zip(plan.aircraft, transits, limits, ends, strict=True)]
    return plan, first


def _drop_not_needed(plan, judge, setup, samples) -> list[int]:
    """Ground the aircraft whose route expects less than ``NOT_NEEDED_POS`` alone; the plan's expected POS is
    then that of the others' exposures. Returns their indices."""
    from tisearch.search import planner as pl
    from tisearch.search.planner.plan import AircraftPlan
    from tisearch.search.strategies.planner import plan_sensors

    sensors = plan_sensors(setup, len(plan.aircraft))
    # the exposures are counted once: grounding an aircraft takes its exposure out of the sum
    weight, exposures = pl.fleet_exposures(*judge, plan.aircraft, setup.radius_m, setup.t_detect_s, samples, sensors)
    _, per = pl.fleet_pos(weight, exposures)
    idle = [i for i, (a, e) in enumerate(zip(plan.aircraft, per, strict=True)) if len(a.xy) == 0 or e < NOT_NEEDED_POS]
    for i in idle:
        a = plan.aircraft[i]
        plan.aircraft[i] = AircraftPlan(label_xy=np.empty((0, 2)), xy=np.empty((0, 2)), t_s=np.empty(0),
                                        speed_ms=a.speed_ms, duration_s=0.0, expected_pos=0.0)
        exposures[i] = None
    total, per = pl.fleet_pos(weight, exposures)
    plan.expected_pos = total
    for a, e in zip(plan.aircraft, per, strict=True):
        a.expected_pos = e
    return idle


def _flown(tracks, plane, t_splash, w) -> list:
    """The ``--searched`` tracks in plane metres and seconds since the splash; `InputError` for a track
    flown before the splash or after the planned window's start."""
    def seconds(t):
        return (np.asarray(t).astype("datetime64[ms]") - t_splash).astype(np.int64) / 1000.0

    flown = []
    for f, trs in tracks:
        for a in trs:
            ts = seconds(a["time"])
            if ts.min() < 0 or ts.max() > w.start_s + 1e-6:
                raise InputError(f, f"{a['name']}: time", f"times between the splash ({t_splash}Z) and the "
                                 f"planned window's start ({t_splash + np.timedelta64(int(w.start_s), 's')}Z)",
                                 f"{a['time'][0]} .. {a['time'][-1]}")
            x, y = plane.forward(a["lon"], a["lat"])
            flown.append((np.stack([x, y], axis=1), ts))
    return flown


def _fleet_on_station(setup, w):
    """Each aircraft's search speed (m/s) and its time on station (s after the window start): speeds, starts, ends."""
    n = w.aircraft
    speeds = np.full(n, setup.speed_ms)
    if setup.aircraft_speeds_ms:
        speeds[:] = np.asarray(setup.aircraft_speeds_ms, float)[:n]
    starts, ends = np.zeros(n), np.full(n, w.duration_s)
    if setup.aircraft_on_station_s:  # [[aircraft]]: each aircraft's time on station after its transit
        starts, ends = np.asarray(setup.aircraft_on_station_s[:n], float).T
    return speeds, starts, ends


def _plan_survival(routes, setup, w) -> np.ndarray:
    """What the routes leave if they find nothing: exp(-c) of their exposure, in the window-start (label) frame."""
    from tisearch.search import planner as pl

    g = setup.grid
    label = []
    for a in routes:
        if len(a.label_xy) >= 2:
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(a.label_xy, axis=0).T))])
            label.append((a.label_xy, a.t_s[0] + arc / a.speed_ms))
    return pl.searched_survival(g.x, g.y, label, w.start_s, setup.radius_m, setup.t_detect_s)


def _aircraft_dicts(res: PlanResult) -> list[dict]:
    """Each aircraft's route (its few waypoints, `PlanResult.routes`) in lon/lat with times."""
    plane, w, plan = res.setup.plane, res.window, res.plan
    out = []
    for i, (a, dense) in enumerate(zip(res.routes, plan.aircraft, strict=True)):
        lon, lat = plane.inverse(a.xy[:, 0], a.xy[:, 1]) if len(a.xy) else (np.empty(0), np.empty(0))
        t = res.t_splash + np.round((w.start_s + a.t_s) * 1000).astype("timedelta64[ms]")
        props = {"speed_kmh": round(a.speed_ms * 3.6, 3), "track_spacing_m": round(plan.sweep_width_m, 1),
                 "length_km": round(a.length_m / 1e3, 3), "waypoints": len(a.xy),
                 "expected_pos": round(float(a.expected_pos), 5),
                 "expected_pos_dense": round(float(dense.expected_pos), 5)}
        if len(a.xy) == 0:
            props["status"] = "not needed"
        out.append({"name": f"aircraft-{i + 1}", "lon": np.asarray(lon), "lat": np.asarray(lat), "time": t,
                    "properties": props})
    return out


def _transits(res: PlanResult, aircraft: list[dict]) -> list[dict]:
    """The transit legs of a fleet with bases (``[[aircraft]]``): base to the first vertex of the aircraft's
    plan and its last vertex back to base, along the great circle (WGS84) at the cruise speed, timed to
    arrive on station at the plan's start and leaving at its end. Track-like dicts flagged transit."""
    from tisearch.config import fleet

    sorties = res.scenario.fleet()
    out = []
    for d, so in zip(aircraft, sorties, strict=False):
        if len(d["lon"]) == 0:
            continue
        legs = (("out", so.base, (d["lon"][0], d["lat"][0]), d["time"][0], -1.0),
                ("back", (d["lon"][-1], d["lat"][-1]), so.base, d["time"][-1], 1.0))
        for leg, a, b, t_station, sign in legs:
            ll = fleet.great_circle(float(a[0]), float(a[1]), float(b[0]), float(b[1]))
            seg = np.array([fleet.geodesic_m(*ll[k], *ll[k + 1]) for k in range(len(ll) - 1)])
            arc = np.concatenate([[0.0], np.cumsum(seg)]) / so.cruise_ms
            rel = arc - arc[-1] if sign < 0 else arc  # the out leg ends at the station time, back starts there
            t = t_station + np.round(rel * 1000).astype("timedelta64[ms]")
            out.append({"name": f"{d['name']} transit {leg}", "lon": ll[:, 0], "lat": ll[:, 1], "time": t,
                        "properties": {"aircraft": d["name"], "transit": True, "leg": leg, "group": so.group,
                                       "base_lon": so.base[0], "base_lat": so.base[1],
                                       "distance_km": round(float(seg.sum()) / 1e3, 2),
                                       "duration_h": round(float(arc[-1]) / 3600, 3),
                                       "cruise_speed_kmh": round(so.cruise_ms * 3.6, 3)}})
    return out


def _containment(res: PlanResult) -> dict:
    from tisearch.search.lawnmower import matched_region

    g = res.setup.grid
    p = np.asarray(res.prior, float)
    srt = np.sort(p.ravel())[::-1]
    mass = np.cumsum(srt) * g.cell_area
    out = {}
    for q in CONTAINMENT:
        k = int(np.searchsorted(mass, q * mass[-1])) + 1
        reg = matched_region(p, g.x, g.y, k * g.cell_area)
        out[q] = (res.setup.plane.geometry_to_lonlat(reg), k * g.cell_area / 1e6)
    return out


def _latlon(res: PlanResult, field_: np.ndarray):
    """A plane-grid density on a regular lat/lon grid (bilinear; densities per m2 are unchanged by the
    equal-area projection)."""
    from scipy.interpolate import RegularGridInterpolator

    g, plane = res.setup.grid, res.setup.plane
    xx, yy = np.meshgrid([g.x[0], g.x[-1]], [g.y[0], g.y[-1]])
    lon_c, lat_c = plane.inverse(xx.ravel(), yy.ravel())
    step = LATLON_STEP_DEG
    lon = np.arange(np.floor(lon_c.min() / step), np.ceil(lon_c.max() / step) + 1) * step
    lat = np.arange(np.floor(lat_c.min() / step), np.ceil(lat_c.max() / step) + 1) * step
    LON, LAT = np.meshgrid(lon, lat)
    x, y = plane.forward(LON, LAT)
    f = RegularGridInterpolator((g.y, g.x), np.asarray(field_, float), bounds_error=False, fill_value=0.0)
    return lon, lat, f(np.stack([y.ravel(), x.ravel()], axis=1)).reshape(LON.shape)


def _transit_table(res: PlanResult, aircraft: list[dict], transits: list[dict]) -> list[str]:
    if not transits and not res.sorties:
        return ["Transits: none (the paper's fleet: every aircraft on station for the whole window).", ""]
    legs = {(t["properties"]["aircraft"], t["properties"]["leg"]): t for t in transits}
    lines = ["Transits (great circle on WGS84 at the cruise speed; the time on station follows from them unless "
             "the group gives a window):", "",
             "| aircraft | group | base (lon, lat) | transit out (km, h) | on station (UTC) | time on station (h) | "
             "transit back (km, h) | airborne (h) | reserve (h) | endurance (h) | left (h) |", "|---" * 11 + "|"]
    for d, so in zip(aircraft, res.sorties, strict=False):
        o, b = legs.get((d["name"], "out")), legs.get((d["name"], "back"))
        head = f"| {d['name']} | {so.group} | {so.base[0]:.3f}, {so.base[1]:.3f} |"
        if o is None or b is None:
            lines.append(f"{head} not needed | | | | 0.00 | {so.reserve_s / 3600:.2f} | {so.endurance_s / 3600:.2f} "
                         f"| {so.endurance_s / 3600:+.2f} |")
            continue
        op, bp = o["properties"], b["properties"]
        on = float((d["time"][-1] - d["time"][0]) / np.timedelta64(1, "s")) / 3600
        air = op["duration_h"] + on + bp["duration_h"]
        left = (so.endurance_s - so.reserve_s) / 3600 - air
        lines.append(f"{head} {op['distance_km']:.0f}, {op['duration_h']:.2f} | "
                     f"{str(d['time'][0])[11:16]}..{str(d['time'][-1])[11:16]} | {on:.2f} | "
                     f"{bp['distance_km']:.0f}, {bp['duration_h']:.2f} | {air:.2f} | {so.reserve_s / 3600:.2f} | "
                     f"{so.endurance_s / 3600:.2f} | {left:+.2f} |")
    first = ", ".join(f"{(so.airborne_max_s - a) / 3600:+.2f}" for so, a in zip(res.sorties, res.first_airborne_s,
                                                                                 strict=False))
    return lines + ["", "Left: endurance less the reserve less the time airborne, never negative: the time on station "
                    "was set from the transit to the splash area's nearest point, but a plan's first and last "
                    "waypoints lie farther in, so the window is planned again with each sortie shortened by what it "
                    "overran, and a sortie still too long ends where the flight home fits. Left by the first plan "
                    f"(h): {first}. An aircraft not needed has no route worth flying (its route alone would expect "
                    f"under {NOT_NEEDED_POS:g}).", ""]


def _route_lines(res: PlanResult, aircraft: list[dict]) -> list[str]:
    """plan.md's waypoints: what the routes cost against the dense paths, and every waypoint."""
    from tisearch.outputs.plan_export import degrees_minutes

    dense = sum(len(a.xy) for a in res.plan.aircraft)
    n = [len(r.xy) for r in res.routes]
    lines = [f"Routes: at most {res.max_waypoints} waypoints per aircraft ({sum(n)} in all, {max(n, default=0)} "
             f"at most; the dense paths have {dense} vertices), the legs straight on the ground and "
             f"drift-corrected, flown at one speed in the dense paths' time (each waypoint with its ETA). Expected "
             f"POS of the routes as flown **{res.route_pos:.4f}**, of the dense paths "
             f"{res.plan.expected_pos:.4f} (cost {100 * (res.plan.expected_pos - res.route_pos):.2f} points).", ""]
    for d in aircraft:
        if len(d["lon"]) == 0:
            lines += [f"{d['name']}: not needed.", ""]
            continue
        lines += [f"{d['name']} ({len(d['lon'])} waypoints):", "", "| seq | time (UTC) | position |", "|---|---|---|"]
        lines += [f"| {i} | {str(np.datetime64(t, 's'))[11:]} | {degrees_minutes(lo, la)} |"
                  for i, (lo, la, t) in enumerate(zip(d["lon"], d["lat"], d["time"], strict=True))]
        lines.append("")
    return lines


def _summary(res: PlanResult, aircraft: list[dict], command: str, transits=()) -> str:
    from tisearch.outputs import products
    from tisearch.search.prior import hypothesis_lines as prior_lines

    plan, w = res.plan, res.window
    W = plan.sweep_width_m
    lines = [f"# Search plan: {res.scenario.name}, window {res.window_start}Z, {w.duration_s / 3600:.2f} h", "",
             f"Command: `{command}`" if command else "", "",
             f"Planner: {plan.info.get('method', '')} tracks {W:.0f} m apart (the sweep width), laid in the "
             "drifting frame (each vertex where its water is when the aircraft passes), turn radius "
             f"{plan.turn_radius_m:.0f} m." + (f" Posterior of {len(res.searched)} searched track file(s): "
                                               + ", ".join(res.searched) + "." if res.searched else ""), "",
             "| aircraft | speed (km/h) | track length on station (km) | effort (km2) | coverage factor | "
             "expected POS | POC of the region it sweeps |", "|---|---|---|---|---|---|---|"]
    from tisearch.search import planner as pl

    g = res.setup.grid
    tot_len = 0.0
    for a, d in zip(res.routes, aircraft, strict=True):
        if len(a.xy) == 0:
            lines.append(f"| {d['name']} | {a.speed_ms * 3.6:.0f} | not needed | 0 | | 0 | 0 |")
            continue
        L = a.length_m
        tot_len += L
        poc = pl.band_mass(res.prior, g.x, g.y, [a.label_xy], W)
        area = L * W
        cf = area / max(area, 1.0)  # own band: swept once
        lines.append(f"| {d['name']} | {a.speed_ms * 3.6:.0f} | {L / 1e3:.1f} | {area / 1e6:.0f} | {cf:.2f} | "
                     f"{a.expected_pos:.4f} | {poc:.4f} |")
    poc_all = pl.band_mass(res.prior, g.x, g.y, [a.label_xy for a in res.routes], W)
    swept_area = tot_len * W
    lines += [f"| **total** | | {tot_len / 1e3:.1f} | {swept_area / 1e6:.0f} | "
              f"{swept_area / max(plan.effort_area_m2, 1):.2f} | **{res.route_pos:.4f}** | {poc_all:.4f} |", "",
              "Expected POS and POC of the routes as exported (the waypoints below).", "",
              f"Effort of the window Z = sum of speed x time on station x sweep width = "
              f"{plan.effort_area_m2 / 1e6:.0f} km2. The bound, the probability in the densest "
              f"{plan.effort_area_m2 / 1e6:.0f} km2: "
              f"**{plan.bound:.4f}**; the plan expects **{plan.fraction_of_bound:.3f}** of it (its routes "
              f"{res.route_pos / plan.bound if plan.bound else 0:.3f}).", "",
              f"The optimum of the same effort with the random-search detection law b = 1 - exp(-coverage) "
              f"(Stone's allocation to this density, the effort placed anywhere, aircraft kinematics ignored; "
              f"`tisearch.search.optimal`): **{res.optimum:.4f}**; the routes expect **{res.fraction_of_optimum:.3f}** "
              "of it (above 1: tracks laid side by side at the sweep width find more than that law says).", "",
              "Coverage factor: area swept (track length x sweep width) over the area searched; per aircraft it is "
              "1 (its own tracks do not overlap), in total it is the fraction of the window's effort that is "
              "flown on station (the rest: transits).", "",
              *prior_lines(res.by_hypothesis),
              *_transit_table(res, aircraft, list(transits)),
              *_route_lines(res, aircraft),
              *products.file_lines(PLAN_FILES + products.product_names(aircraft)),
              f"Planned in {res.runtime_s:.1f} s ({backend.current().label})."]
    return "\n".join(lines) + "\n"


def write_plan(res: PlanResult, out_dir, command: str = "") -> list[Path]:
    """Write every output of a plan into out_dir; returns the paths."""
    from tisearch.outputs import plan_export as pe
    from tisearch.outputs import products
    from tisearch.search.strategies import registry

    out = Path(out_dir)
    aircraft = _aircraft_dicts(res)
    transits = _transits(res, aircraft)
    at: dict = {}  # groups at one base share its label
    for g in res.scenario.aircraft:
        at.setdefault((g.base_lon_deg, g.base_lat_deg), []).append(g.name)
    bases = [(lo, la, ", ".join(names)) for (lo, la), names in at.items()]
    colours = [registry.info(n).colour for n in registry.names()]
    props = {"scenario": res.scenario.name, "window_start": str(res.window_start) + "Z",
             "window_end": str(res.t_splash + np.timedelta64(int(round(res.window.end_s)), "s")) + "Z",
             "expected_pos": round(res.route_pos, 5), "expected_pos_dense": round(res.plan.expected_pos, 5),
             "max_waypoints": res.max_waypoints, "bound": round(res.plan.bound, 5),
             "fraction_of_bound": round(res.plan.fraction_of_bound, 4), "optimum": round(res.optimum, 5),
             "fraction_of_optimum": round(res.fraction_of_optimum, 4),
             "effort_km2": round(res.plan.effort_area_m2 / 1e6, 1),
             "sweep_width_m": round(res.plan.sweep_width_m, 1), "searched": res.searched}
    names = PLAN_FILES + products.product_names(aircraft)  # sap.md, probability.tif, the briefing sheets
    with pe.atomic_folder(out, names) as tmp:
        _write_files(res, {n: Path(tmp) / n for n in PLAN_FILES}, aircraft, transits, bases, colours, props,
                     command)
        products.write_products(res, tmp, aircraft, transits, *_latlon(res, res.prior), colours, command)
    return [out / n for n in names]


def _write_files(res: PlanResult, paths: dict, aircraft, transits, bases, colours, props, command: str) -> None:
    """Every output file of a plan, at ``paths`` (name -> path)."""
    from tisearch.outputs import plan_export as pe

    lon, lat, prior = _latlon(res, res.prior)
    _, _, after = _latlon(res, res.after)
    pe.write_geojson(paths["plan.geojson"], aircraft, props, transits)
    pe.write_kml(paths["plan.kml"], aircraft, colours, transits)
    pe.write_gpx(paths["plan.gpx"], aircraft, transits)
    pe.write_waypoints_csv(paths["waypoints.csv"], aircraft)
    pe.write_probability(paths["probability.nc"], lon, lat, prior, after, res.window_start,
                         {"scenario": res.scenario.name, "source": "tisearch plan"})
    pe.write_containment(paths["containment.geojson"], _containment(res))
    pe.write_map(paths["plan.png"], lon, lat, prior, aircraft, bases=bases, colours=colours, transits=transits,
                 title=f"{res.scenario.name}: plan for {res.window_start}Z (expected POS {res.route_pos:.3f}, "
                       f"{res.plan.fraction_of_bound:.2f} of the bound)")
    pe.write_text(paths["plan.md"], _summary(res, aircraft, command, transits))


def run_plan(sc, out_dir, day=None, strategy: str = "planner", searched=(), log=print, command: str = "",
             max_waypoints: int = MAX_WAYPOINTS, state=None) -> PlanResult:
    """``tisearch plan``: plan (from the window's start ``state`` where given: `plan_window`), then write
    (nothing is written when an input is bad)."""
    res = plan_window(sc, day, strategy, searched, log, max_waypoints, state=state)
    write_plan(res, out_dir, command)
    log(f"plan in {out_dir}/ (plan.geojson, plan.kml, plan.gpx, waypoints.csv, probability.nc, "
        "containment.geojson, plan.png, plan.md, sap.md, probability.tif, briefing-*.png/.pdf)")
    return res
