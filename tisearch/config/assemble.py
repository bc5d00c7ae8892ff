"""From a scenario to a simulation setup, and from a run to a results file.

This is where datetimes meet seconds, lon/lat meets plane metres, and the scenario's
settings meet the engine's arguments.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.ops import unary_union

from tisearch import backend
from tisearch.errors import InputError
from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid, Plane
from tisearch.search.drift import OUTSIDE, Drifter, Particles, leeway_streams
from tisearch.search.seeding import halton_in_polygon
from tisearch.search.setup import SimulationSetup, SteeringSettings, Window

STEERING_SECTIONS = ("mdsmc", "dsmc")  # scenario sections holding SteeringSettings, by strategy name

MAX_DRIFT_CELLS = 1500
PROBE_TRACERS = 20000  # the search grid's probe drift: at most this many of the tracers


def _seconds(t, t_ref) -> float:
    return float((np.datetime64(t, "ns") - np.datetime64(t_ref, "ns")) / np.timedelta64(1, "s"))


def currents_source(scenario, progress=None):
    """The currents the scenario names: a path/glob/list, or the embedded synthetic ocean."""
    src = scenario.currents.source
    if src == "synthetic":
        from tisearch.ocean import synth

        return str(synth.ensure_default(progress=progress, convergence=scenario.currents.synthetic_convergence))
    return src


def clipped_box(lon, lat, margin_deg: float, what_file, what_field: str):
    """A box function for :func:`open_currents`: the points plus a margin, clipped to the file's extent.

    It is called with the currents' extent once their coordinates are read (the file is
    opened once). Points outside the extent are the caller's error (``what_file``:
    ``what_field``), not the currents file's.
    """
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)

    def box(extent):
        lo0, lo1, la0, la1 = extent
        lo = np.mod(lon, 360.0) if lo1 > 180.0 else lon
        if lo.min() < lo0 or lo.max() > lo1 or lat.min() < la0 or lat.max() > la1:
            raise InputError(what_file, what_field,
                             f"positions inside the currents' extent lon {lo0:g}..{lo1:g}, lat {la0:g}..{la1:g}",
                             got=f"lon {lo.min():.2f}..{lo.max():.2f}, lat {lat.min():.2f}..{lat.max():.2f}")
        return (max(lo.min() - margin_deg, lo0), min(lo.max() + margin_deg, lo1),
                max(lat.min() - margin_deg, la0), min(lat.max() + margin_deg, la1))

    return box


def open_scenario_currents(scenario, t0, t1, progress=None):
    """Open the scenario's currents lazily (once) over the box around all its areas and [t0, t1]."""
    from tisearch.ocean.currents import open_currents, validate_currents

    allp = np.concatenate([np.asarray(p, float) for p in scenario.all_polygons_lonlat()])
    shift = None
    if scenario.currents.time_shift_days:
        shift = np.timedelta64(int(round(scenario.currents.time_shift_days * 86400)), "s")
    source = currents_source(scenario, progress)
    box = clipped_box(allp[:, 0], allp[:, 1], scenario.drift.margin_deg, scenario.path,
                      "splash.polygon / reported_areas")
    # the velocities themselves (an all-NaN file, wrong units): one snapshot, read here anyway
    return validate_currents(open_currents(source, box=box, time_range=(t0, t1), time_shift=shift))


def open_wind_for(source, currents, t0, t1, time_shift=None):
    """Open the 10 m wind (lazily, once) over the currents' box and [t0, t1]; InputError if it does not cover them."""
    from tisearch.ocean.wind import open_wind

    box = (float(currents.lon[0]), float(currents.lon[-1]), float(currents.lat[0]), float(currents.lat[-1]))
    return open_wind(source, box=box, time_range=(t0, t1), time_shift=time_shift)


def wind_source(scenario, progress=None):
    """The wind the scenario names (a path/glob/list, or the embedded synthetic wind), or None."""
    src = scenario.wind.source
    if src == "synthetic":
        from tisearch.ocean import synth_wind

        return str(synth_wind.ensure_default(progress=progress))
    return src


def leeway_drawer(leeway_class=None, windage=None, where="targets"):
    """How each particle's leeway is drawn: (draw(n, rng) -> (coef, sign), jibes per hour), or (None, 0).

    ``leeway_class``: a class of :mod:`tisearch.ocean.leeway` (each particle draws its own
    coefficients; jibes at its rate); ``windage``: a fraction of the wind, downwind.
    """
    from tisearch.ocean import leeway

    if leeway_class is not None and windage is not None:
        raise InputError(where, "leeway_class", "either a leeway class or a windage, not both", got="both")
    if leeway_class is not None:
        cls = leeway.leeway_class(leeway_class, where)
        return (lambda n, rng: leeway.draw_leeway(cls, n, rng)), leeway.JIBE_PER_HOUR
    if windage is not None:
        leeway.windage_coefficients(windage, 0, where)  # checks the range
        return (lambda n, rng: leeway.windage_coefficients(windage, n, where)), 0.0
    return None, 0.0


def drift_grid_for(currents, plane: Plane, max_cells: int = MAX_DRIFT_CELLS) -> Grid:
    """The plane rectangle inscribed in the currents' lon/lat box, at the file's spacing.

    The drift samples the currents on their own grid; this rectangle bounds the search
    domain and carries the search's land raster (nearest node of the file's mask).
    """
    lon, lat = currents.lon, currents.lat
    n = 64
    bl, bb = np.linspace(lon[0], lon[-1], n), np.linspace(lat[0], lat[-1], n)
    xl, _ = plane.forward(np.full(n, lon[0]), bb)
    xr_, _ = plane.forward(np.full(n, lon[-1]), bb)
    _, yb = plane.forward(bl, np.full(n, lat[0]))
    _, yt = plane.forward(bl, np.full(n, lat[-1]))
    xmin, xmax, ymin, ymax = xl.max(), xr_.min(), yb.max(), yt.min()
    if not (xmax > xmin and ymax > ymin):
        raise InputError(currents.files[0] if currents.files else "currents", "box",
                         "currents covering the scenario's areas")
    dlat = np.median(np.diff(lat)) * np.pi / 180.0 * 6371e3 if lat.size > 1 else 10e3
    dx = max(dlat, max(xmax - xmin, ymax - ymin) / max_cells)
    nx, ny = int((xmax - xmin) // dx), int((ymax - ymin) // dx)
    return Grid(xmin, ymin, dx, max(nx, 2), max(ny, 2))


def first_release(scenario) -> np.datetime64:
    """The earliest time any particle goes into the water: a hypothesis' window, or the splash time."""
    from tisearch.config.hypotheses import window

    t = np.datetime64(scenario.splash.time, "ns")
    return min([t] + [window(h, t)[0] for h in scenario.hypotheses])


def fetch_request(scenario, service: str, margin_deg: float | None = None):
    """What ``tisearch fetch SCENARIO`` downloads: a :class:`tisearch.ocean.fetch.Request`.

    Parameters
    ----------
    scenario : Scenario
    service : str
        One of :data:`tisearch.ocean.fetch.SERVICES`.
    margin_deg : float, optional
        Degrees added around the areas (default: the scenario's ``drift.margin_deg``).

    Returns
    -------
    Request
        The box of the areas plus the margin, and the times from the first release
        (:func:`first_release`) to the last window's end. Times are those of the data: for currents a
        scenario's ``currents.time_shift_days`` is taken off.
    """
    from tisearch.ocean.fetch import Request

    allp = np.concatenate([np.asarray(p, float) for p in scenario.all_polygons_lonlat()])
    m = scenario.drift.margin_deg if margin_deg is None else margin_deg
    box = (allp[:, 0].min() - m, max(allp[:, 1].min() - m, -90.0), allp[:, 0].max() + m,
           min(allp[:, 1].max() + m, 90.0))
    ends = [w[1] for d in scenario.search.delays_days for w in scenario.windows(d)]
    start, end = np.datetime64(first_release(scenario), "s"), np.datetime64(max(ends), "s")
    shift = np.timedelta64(int(round(scenario.currents.time_shift_days * 86400)), "s")
    if service in ("hycom", "cmems"):
        start, end = start - shift, end - shift
    return Request(service, tuple(float(v) for v in box), start, end)


def member_scenario(scenario, k: int):
    """The scenario with ``[[forcing]]`` member ``k``'s ``source`` and ``wind`` in ``[currents]`` and ``[wind]``,
    and no ``[[forcing]]``: how that member alone would be drifted (its ``scale`` and ``offset_ms`` not applied)."""
    from dataclasses import replace

    m = scenario.forcing[k]
    return replace(scenario, currents=replace(scenario.currents, source=m.source),
                   wind=replace(scenario.wind, source=m.wind), forcing=())


def heaviest_member(scenario) -> int:
    """The index of the scenario's heaviest ``[[forcing]]`` member (:func:`tisearch.search.forcing.heaviest`)."""
    from tisearch.search.forcing import heaviest

    return heaviest([m.weight for m in scenario.forcing])


def prepare_drift(scenario, t_end, progress=None, ensemble: bool = False):
    """Plane, flow field and splash polygon (plane) of a scenario, for drifting until ``t_end``.

    The currents cover the hypotheses' distress windows before the splash time too (the flow's
    times are seconds since the splash, negative before it). With ``[[forcing]]`` the currents are the
    heaviest member's (:func:`heaviest_member`, unperturbed): its file sets the plane rectangle every
    member's flow is put on (:func:`forcing_members`). ``ensemble`` False (a command that drifts one
    flow): a scenario with ``[[forcing]]`` is an InputError.
    """
    info = backend.current()
    sc = scenario
    if sc.forcing and not ensemble:  # a command that drifts one flow would leave the other members out unseen
        raise InputError(sc.path, "forcing", "no [[forcing]] here: this command drifts one flow",
                         got=f"{len(sc.forcing)} members")
    if sc.forcing:
        sc = member_scenario(sc, heaviest_member(sc))
    t_splash = np.datetime64(sc.splash.time, "ns")
    t_end = np.datetime64(t_end, "ns")
    if t_end <= t_splash:
        raise InputError(sc.path, "until", f"a time after the splash ({t_splash})", got=str(t_end))
    splash_ll = np.asarray(sc.splash.polygon, float)
    allp = np.concatenate([np.asarray(p, float) for p in sc.all_polygons_lonlat()])
    plane = Plane.around(allp[:, 0], allp[:, 1])
    currents = open_scenario_currents(sc, first_release(sc), t_end, progress=progress)  # [first release, t_end]
    fgrid = drift_grid_for(currents, plane)
    flow = FlowField.from_currents(currents, plane, fgrid, t_splash, dtype=info.dtype)
    splash = plane.polygon_to_plane(splash_ll)
    fbox = shapely.box(*fgrid.bounds())
    if not fbox.contains(splash):
        raise InputError(sc.path, "splash.polygon", "a splash polygon inside the currents' coverage",
                         got="a polygon reaching outside " + currents.describe())
    return plane, flow, splash, currents, t_splash


def scenario_wind(scenario, plane, flow, currents, t0, t1, progress=None, t_open=None):
    """The scenario's drift physics beyond the current: (wind FlowField or None, leeway drawer or None, jibes/h).

    The wind's times are seconds since ``t0``; it is read from ``t_open`` (default ``t0``) to ``t1``.
    """
    sc = scenario
    draw, jibe = leeway_drawer(sc.targets.leeway_class, sc.targets.windage, where=sc.path)
    src = wind_source(sc, progress)
    if src is None:
        return None, draw, jibe
    t_open = t0 if t_open is None else t_open
    w = open_wind_for(src, currents, np.datetime64(t_open, "ns"), np.datetime64(t1, "ns"))
    return FlowField.from_currents(w, plane, flow.grid, t0, dtype=flow.dtype), draw, jibe


def forcing_members(scenario, plane, flow, t_ref, t_end, progress=None) -> tuple:
    """A scenario's ``[[forcing]]`` as :class:`tisearch.search.forcing.Member` s, every flow on ``flow``'s plane
    rectangle and time base (seconds since ``t_ref``), read from the first release to ``t_end``.

    Each member is the scenario with its ``source`` and ``wind`` in ``[currents]`` and ``[wind]``, opened as
    :func:`prepare_drift` and :func:`scenario_wind` open the plain one, its current scaled and offset
    (:meth:`FlowField.perturbed`). Empty without ``[[forcing]]``.
    """
    from tisearch.search.forcing import Member

    members = []
    for k, m in enumerate(scenario.forcing):
        sc = member_scenario(scenario, k)
        t0 = first_release(sc)
        currents = open_scenario_currents(sc, t0, t_end, progress=progress)
        f = FlowField.from_currents(currents, plane, flow.grid, t_ref, dtype=flow.dtype)
        src = wind_source(sc, progress)
        wind = None if src is None else FlowField.from_currents(
            open_wind_for(src, currents, t0, np.datetime64(t_end, "ns")), plane, flow.grid, t_ref, dtype=flow.dtype)
        members.append(Member(f.perturbed(m.scale, m.offset_ms), wind, m.weight))
    return tuple(members)


def drift_forcing(scenario, plane, flow, currents, t_ref, t_end, progress=None, t_open=None):
    """What a scenario's particles drift with: (flow, wind, leeway drawer, jibes per hour, members).

    Without ``[[forcing]]``: ``flow`` itself, :func:`scenario_wind`'s wind (read from ``t_open``) and no
    members, (). With it: the members (:func:`forcing_members`, on ``flow``'s plane rectangle and time base,
    seconds since ``t_ref``), and the heaviest member's flow and wind (:func:`heaviest_member`) for what
    needs one flow.
    """
    sc = scenario
    if not sc.forcing:
        wind, draw, jibe = scenario_wind(sc, plane, flow, currents, t_ref, t_end, progress, t_open=t_open)
        return flow, wind, draw, jibe, ()
    draw, jibe = leeway_drawer(sc.targets.leeway_class, sc.targets.windage, where=sc.path)
    members = forcing_members(sc, plane, flow, t_ref, t_end, progress=progress)
    k = heaviest_member(sc)
    return members[k].flow, members[k].wind, draw, jibe, members


def mixture_seeding(sc, plane, flow, wind, draw, jibe, members=()):
    """A scenario's ``[[hypotheses]]`` as the engine takes them: (tracers (n, 2) at the splash time, their
    release times (n,) (s, <= 0), target sampler (``sampler(rng, n) -> (xy, release_s)``), leeway drawer,
    jibes per hour), every cloud drifted from its distress time to the splash time.

    ``members``: a forcing ensemble's (:func:`drift_forcing`): each particle drifts to the splash time through
    its member's flow, the members shared as the engine shares them (:func:`tisearch.search.forcing.member_of`
    on the tracers, and on each realization's targets); the sightings' origins are weighed through every member.
    """
    from tisearch.config.hypotheses import components
    from tisearch.ocean.leeway import JIBE_PER_HOUR
    from tisearch.search.engine import TRACER_LEEWAY_STREAM
    from tisearch.search.prior import MixturePrior, release_at_start
    from tisearch.search.seeding import realization_rng
    from tisearch.search.sightings import SIGHTINGS_STREAM, with_pools

    comps = components(sc.hypotheses, sc.splash.time, plane, draw)
    if any(h.object is not None for h in sc.hypotheses):
        jibe = JIBE_PER_HOUR
    step = sc.drift.dt_s
    drifter = Drifter(flow, sc.drift.method, step, sc.drift.tolerance_m, wind=wind,
                      diffusivity_m2s=sc.drift.diffusivity, jibe_per_hour=jibe)
    shares = []
    if members:
        from tisearch.search.forcing import member_of

        shares = [Drifter(m.flow, sc.drift.method, step, sc.drift.tolerance_m, wind=m.wind,
                          diffusivity_m2s=sc.drift.diffusivity, jibe_per_hour=jibe) for m in members]
    # sightings: the origins weighted by the finds (through every member, as show weighs them), before any
    # particle is drawn
    comps = with_pools(comps, plane, drifter, step, realization_rng(sc.ensemble.seed, 0, SIGHTINGS_STREAM),
                       members=[(d, m.weight) for d, m in zip(shares, members, strict=True)])
    prior = MixturePrior(comps, plane)

    def released(xy, t, rng):
        """(positions at the common start, release times): each cloud drifted from its own release (rounded to
        the step grid, as release_at_start does), so a diffusivity schedule counts its age from there."""
        rel = -np.maximum(np.rint(-np.asarray(t, float) / step), 0.0) * step
        if not prior.has_release_window:
            return xy, rel
        streams = leeway_streams(xy.shape[0], prior.leeway, rng)
        changes = prior.state_changes(streams["key"], xy.shape[0])
        if not shares:
            return release_at_start(xy, t, streams, drifter, step, changes), rel
        out = np.empty_like(np.asarray(xy, float))
        member = member_of([m.weight for m in members], xy.shape[0])
        for k, dr in enumerate(shares):
            idx = np.flatnonzero(member == k)
            out[idx] = release_at_start(xy[idx], t[idx], {key: v[idx] for key, v in streams.items()}, dr, step,
                                        None if changes is None else changes.take(idx))
        return out, rel

    xy, t, _ = prior.tracers(sc.drift.tracers)
    # the engine draws the tracers' leeway from this stream again: the same coefficients before and after
    tracers, tracers_release = released(xy, t, realization_rng(sc.ensemble.seed, 0, TRACER_LEEWAY_STREAM))

    def targets(rng, n):
        xy, t, _ = prior.targets(n, rng)
        return released(xy, t, rng)

    return tracers, tracers_release, targets, prior.leeway, jibe


def steering_settings(section) -> SteeringSettings:
    """The engine's steering settings from a scenario's [mdsmc] / [dsmc] section (a SteeringConfig)."""
    c = section
    return SteeringSettings(c.beta, c.wavenumber_length_m, c.sigma_m, c.coverage_units, c.koopman_window_s,
                            c.potential_update_s, c.potential_cells, c.potential_full_s, c.potential_halo_cells,
                            c.potential_full_on_change)


def fleet_settings(scenario, currents=None):
    """The engine's per-aircraft speeds (m/s) and times on station (s after the window start), or None.

    Without ``[[aircraft]]``: ``search.aircraft_speeds_kmh`` (or None) and None (the whole window).
    With it: each aircraft's search speed, and its time on station (:mod:`tisearch.config.fleet`)
    relative to the day's window, which opens at the earliest of them. ``currents``, when given,
    judges the bases: one in the currents' open water is an InputError.
    """
    sc = scenario
    if not sc.aircraft:
        return tuple(v / 3.6 for v in sc.search.aircraft_speeds_kmh) or None, None
    from tisearch.config import fleet

    if currents is not None:
        fleet.check_bases_on_land(sc.aircraft, sc.path, currents.land_mask(), currents.lon, currents.lat)
    sorties = sc.fleet()
    t0, _ = fleet.day_span(sorties)
    return tuple(s.search_ms for s in sorties), tuple((s.start_s - t0, s.end_s - t0) for s in sorties)


def fleet_detection_for(scenario, n_aircraft: int, dtype=np.float64):
    """Each aircraft's sensor and the detection kernel's law (:func:`tisearch.search.sensors.fleet_detection`).

    With ``[[aircraft]]`` groups: each group's sensor at its search speed, one per aircraft in the groups'
    order; without: the paper's exposure law of ``[sensor]`` at ``search.speed_kmh`` for ``n_aircraft``.
    """
    from tisearch.search import sensors

    sc = scenario
    if sc.aircraft:
        fleet = sensors.fleet_sensors(sc.aircraft, sc.sensor.radius_m, sc.sensor.detection_time_s, sc.path)
    else:
        fleet = [sensors.paper_sensor(sc.sensor.radius_m, sc.sensor.detection_time_s, sc.search.speed_ms)] * max(
            1, int(n_aircraft))
    return sensors.fleet_detection(fleet, sc.path, dtype)


def probe_indices(n_tracers: int, mixture: bool) -> np.ndarray:
    """Which of the ``n_tracers`` tracers the search grid's probe drift stands for (:func:`_search_grid`): the
    first ``PROBE_TRACERS`` of the splash polygon's Halton points, or as many spread over a mixture prior's."""
    n = min(int(n_tracers), PROBE_TRACERS)
    if not mixture:
        return np.arange(n)
    return np.unique(np.linspace(0, n_tracers - 1, n).astype(np.int64))


def _search_grid(sc, splash, flow, leeway, physics, windows, reported, pow2: bool, tracers=None,
                 members=()) -> Grid:
    """The search grid: the box of the drifted density of every window (and the reported areas), plus the
    scenario's margin, within the currents' grid. The search domain must hold the drifted density of every
    window: a first, cheap drift of the tracers finds it (the main run repeats it exactly). ``pow2``: a
    power-of-two grid (the Taichi DCT's). ``tracers``: the mixture prior's (n, 2), a spread subset of
    which is the probe (None: Halton points in the splash polygon). ``members``: a forcing ensemble's, the
    probe shared among them as the tracers it is taken from."""
    fgrid = flow.grid
    n = min(sc.drift.tracers, PROBE_TRACERS)
    if tracers is None:
        xy = halton_in_polygon(splash, n)
        streams = leeway_streams(xy.shape[0], leeway, np.random.default_rng(sc.ensemble.seed))
        pick = probe_indices(sc.drift.tracers, False)
        n_all = xy.shape[0]
    else:
        full = leeway_streams(tracers.shape[0], leeway, np.random.default_rng(sc.ensemble.seed))
        pick = probe_indices(tracers.shape[0], True)
        xy, streams = tracers[pick], {k: v[pick] for k, v in full.items()}
        n_all = tracers.shape[0]
    probe = Particles(xy[:, 0], xy[:, 1], **streams)
    if members:
        from tisearch.search.forcing import EnsembleDrifter, member_of

        ens = EnsembleDrifter(members, sc.drift.method, sc.drift.dt_s, sc.drift.tolerance_m,
                              diffusivity_m2s=physics["diffusivity_m2s"], jibe_per_hour=physics["jibe_per_hour"])
        member = member_of([m.weight for m in members], n_all)[pick]

        def advance(p, t0, t1):
            ens.advance(p, member, t0, t1)
    else:
        advance = Drifter(flow, sc.drift.method, sc.drift.dt_s, sc.drift.tolerance_m, **physics).advance
    t = 0.0
    boxes = [splash.bounds]
    for w in windows:
        for tt in (w.start_s, w.end_s):
            advance(probe, t, tt)
            t = tt
            keep = probe.state != OUTSIDE
            if keep.any():
                boxes.append((probe.x[keep].min(), probe.y[keep].min(), probe.x[keep].max(), probe.y[keep].max()))
    return grid_of_boxes(sc, boxes, reported, fgrid, pow2)


def grid_of_boxes(scenario, boxes, reported, flow_grid: Grid, pow2: bool) -> Grid:
    """The search grid holding ``boxes`` (each (xmin, ymin, xmax, ymax), plane metres: the splash's and the
    drifted density's) and the ``reported`` areas (shapely geometries or None, by window), plus the scenario's
    ``search.domain_margin_km``, within ``flow_grid`` (the currents'); ``pow2``: a power-of-two grid."""
    sc = scenario
    boxes = list(boxes)
    for g in reported.values():
        if g is not None:
            boxes.append(g.bounds)
    b = np.asarray(boxes)
    margin = sc.search.domain_margin_km * 1e3
    bounds = (b[:, 0].min() - margin, b[:, 1].min() - margin, b[:, 2].max() + margin, b[:, 3].max() + margin)
    fb = flow_grid.bounds()
    bounds = (max(bounds[0], fb[0]), max(bounds[1], fb[1]), min(bounds[2], fb[2]), min(bounds[3], fb[3]))
    return (Grid.covering_pow2 if pow2 else Grid.covering_fast)(bounds, sc.search.grid_cells)


def search_grid_for(scenario, setup: SimulationSetup) -> Grid:
    """The search grid :func:`build_setup` finds for ``scenario`` (its probe drift), for a ``setup`` it made
    with ``grid="provisional"``: the same grid, bit for bit."""
    physics = {"wind": setup.wind, "diffusivity_m2s": setup.diffusivity_m2s, "jibe_per_hour": setup.jibe_per_hour}
    tracers = None if setup.initial_tracers_xy is None else np.asarray(setup.initial_tracers_xy)
    return _search_grid(scenario, setup.splash, setup.flow, setup.leeway, physics, setup.windows, setup.reported,
                        setup.use_taichi_dct, tracers, setup.forcing or ())


def build_setup(scenario, delay_days: int = 0, strategies=None, realizations=None, progress=None,
                log=None, grid: Grid | str | None = None) -> tuple[SimulationSetup, dict]:
    """Resolve a scenario into the frozen :class:`SimulationSetup` (plane, flow, grid, windows) and metadata.

    The one translation of a scenario's settings into the engine's; the setup is not changed afterwards.
    ``grid``: the search grid that an earlier call on the same scenario and delay found (its ``setup.grid``):
    the domain's probe drift is then skipped (a run's workers take the client's; the same setup).
    ``"provisional"``: no probe either, and a grid of 2 x 2 currents cells at the currents' corner, for a
    caller that drifts the tracers itself and sizes the grid from them (:func:`grid_of_boxes`).
    """
    info = backend.current()
    sc = scenario
    wins = sc.windows(delay_days)  # with [[aircraft]]: each day's window holds every time on station
    plane, flow, splash, currents, t_splash = prepare_drift(sc, wins[-1][1], progress=progress, ensemble=True)
    speeds_ms, on_station = fleet_settings(sc, currents)
    flow, wind, leeway, jibe, members = drift_forcing(sc, plane, flow, currents, t_splash, wins[-1][1], progress,
                                                      t_open=first_release(sc))
    tracers_xy = tracers_release = target_sampler = None
    if sc.hypotheses:
        tracers_xy, tracers_release, target_sampler, leeway, jibe = mixture_seeding(sc, plane, flow, wind, leeway,
                                                                                   jibe, members)
    physics = {"wind": wind, "diffusivity_m2s": sc.drift.diffusivity, "jibe_per_hour": jibe}
    windows = tuple(Window(_seconds(a, t_splash), _seconds(b, t_splash), n, i) for i, (a, b, n) in enumerate(wins))
    if windows[0].start_s < 0:
        raise InputError(sc.path, "search.days", "search windows after the splash time")
    reported = {}
    for i, (a, _, _) in enumerate(wins):
        day = np.datetime64(a, "D") - np.timedelta64(int(delay_days), "D")
        polys = sc.reported_on(day)
        reported[i] = unary_union([plane.polygon_to_plane(p) for p in polys]) if polys else None

    use_ti_dct = info.is_gpu  # the Taichi DCT (on a GPU) takes a power-of-two grid
    if isinstance(grid, str):
        if grid != "provisional":
            raise ValueError(f"grid: a Grid, None or 'provisional', not {grid!r}")
        grid = Grid(flow.grid.x0, flow.grid.y0, flow.grid.dx, 2, 2)
    elif grid is None:
        grid = _search_grid(sc, splash, flow, leeway, physics, windows, reported, use_ti_dct, tracers_xy, members)

    strategies = tuple(strategies) if strategies else tuple(sc.search.strategies)
    if "lawnmower-reported" in strategies and not sc.reported_areas:
        strategies = tuple(x for x in strategies if x != "lawnmower-reported")
        if log:
            log("lawnmower-reported skipped: the scenario has no reported areas")
    steering = {name: steering_settings(getattr(sc, name)) for name in STEERING_SECTIONS}
    n_real = sc.ensemble.realizations
    setup = SimulationSetup(
        plane=plane, flow=flow, grid=grid, splash=splash, windows=windows, reported=reported,
        strategies=strategies, tracers=sc.drift.tracers, targets=sc.targets.count,
        realizations=tuple(range(n_real)) if realizations is None else tuple(realizations),
        seed=sc.ensemble.seed, speed_ms=sc.search.speed_ms, step_s=sc.search.step_s,
        target_keyframe_s=sc.search.target_keyframe_s,
        radius_m=sc.sensor.radius_m, t_detect_s=sc.sensor.detection_time_s,
        drift_method=sc.drift.method, drift_dt_s=sc.drift.dt_s, drift_tolerance_m=sc.drift.tolerance_m,
        steering=steering, coverage_remap_s=sc.coverage.remap_s, coverage_night_dt_s=sc.coverage.night_dt_s,
        lawnmower_spacing_m=sc.lawnmower.spacing_m,
        lawnmower_move=sc.lawnmower.move_with_current, agent_start=sc.search.agent_start,
        use_taichi_dct=use_ti_dct,
        aircraft_speeds_ms=speeds_ms, aircraft_on_station_s=on_station,
        matched_posterior=sc.lawnmower.matched_posterior, leeway=leeway,
        initial_tracers_xy=tracers_xy, initial_tracers_release_s=tracers_release, target_sampler=target_sampler,
        detection=fleet_detection_for(sc, max([w.aircraft for w in windows] + [1]), info.dtype),
        sorties=tuple(sc.fleet()) or None, forcing=members or None, **physics)
    described = currents.describe() if not members else "; ".join(
        f"{m.flow.description} (weight {m.weight:g})" for m in members)
    meta = {"t_splash": t_splash, "windows": wins, "currents": described, "delay_days": int(delay_days)}
    return setup, meta
