"""IAMSAR standard patterns (PS, CS, SS, VS, TS), the IAMSAR hand method and patterns by sub-area as planned
strategies.

Names: ``pattern-ps``, ``pattern-cs``, ``pattern-ss``, ``pattern-vs``, ``pattern-ts``, ``iamsar-hand`` and
``patterns-mixed``, each optionally followed by ``:key=value`` options, ``:``-separated
(``pattern-ss:spacing_m=2000:orientation_deg=45``).

By default each aircraft flies its pattern in its own sub-area of the density (:func:`sub_layout`): the densest
region the fleet's effort sweeps, cut into one convex cell per aircraft sized to its flight, the pattern clipped
S/2 inside its cell, so no two aircraft fly within one track spacing of each other. There:

- ``spacing_m``: track spacing S (m); default the sub-area's box over the flight, at most the sweep width W.
- ``orientation_deg``: bearing (deg clockwise from north) of the PS and TS legs, the CS advance, the SS and VS
  first leg (the sub-area's box turned to it); default the long axis of the sub-area's minimum-area box.
- ``leg_m``: leg length (PS, CS; the TS track; m); default the sub-area's box.

A group's ``[[aircraft]]`` keys (``spacing_nm``, ``orientation_deg``, ``leg_nm``, the CSP; ``pattern`` for
``patterns-mixed``) set these for its aircraft (:func:`own_keys`). The options below instead lay the pattern
from a given CSP or count (:func:`layout`; each aircraft has its own CSP beside the given one, or its group's):

- ``csp_lon``, ``csp_lat``: the commence search point (deg); the first aircraft's SS or VS starts there, the
  others' beside it (:func:`side_by_side`); PS, CS, TS blocks start there, side by side.
- ``legs`` (SS, PS, CS, TS) or ``patterns`` (VS): how many; default as many as the time on station allows.
- ``radius_m``: the sector search's radius R (m); default the flight / 18: two patterns (9 R each) fill it.
- ``conditions``: ``ideal`` or ``normal`` (``iamsar-hand`` only, the POD law of the optimal search factor).
- ``nav_error_m``: the search craft's navigational error Y (m; ``iamsar-hand`` only, in the datum's total probable
  error; default :data:`tisearch.search.patterns.NAV_ERROR_M`).

Each aircraft's pattern is laid at the window's start in the label (drifting) frame and flown through the
currents' flow map (:mod:`tisearch.search.planner.flowmap`), so it stays on its water; the ground path is ended
where the aircraft's time on station at its search speed ends, never later. A pattern whose given legs or leg do
not fit that time is refused (InputError naming the option).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tisearch.errors import InputError
from tisearch.search import patterns as pt
from tisearch.search import planner as pl
from tisearch.search.drift import Drifter
from tisearch.search.strategies.base import Context
from tisearch.search.strategies.lawnmowers import Planned
from tisearch.search.strategies.planner import FLOW_MAP_DT_S
from tisearch.search.strategies.registry import StrategyInfo

SOURCE = "--strategies"
KINDS = {"pattern-ps": "ps", "pattern-cs": "cs", "pattern-ss": "ss", "pattern-vs": "vs", "pattern-ts": "ts",
         "iamsar-hand": "hand", "patterns-mixed": "mixed"}
LABELS = {"ps": "parallel track (PS)", "cs": "creeping line (CS)", "ss": "expanding square (SS)",
          "vs": "sector (VS)", "ts": "track line (TS)", "hand": "IAMSAR hand method",
          "mixed": "patterns by sub-area"}
COLOURS = {"ps": "#2ca02c", "cs": "#9467bd", "ss": "#d62728", "vs": "#e377c2", "ts": "#bcbd22", "hand": "#17becf",
           "mixed": "#8c564b"}
IMPLS = {"hand": "Hand", "mixed": "Mixed"}
_FLOAT_KEYS = ("spacing_m", "orientation_deg", "csp_lon", "csp_lat", "leg_m", "radius_m", "nav_error_m")
_INT_KEYS = ("legs", "patterns")
_KEYS = {"ps": {"spacing_m", "orientation_deg", "csp_lon", "csp_lat", "leg_m", "legs"},
         "cs": {"spacing_m", "orientation_deg", "csp_lon", "csp_lat", "leg_m", "legs"},
         "ts": {"spacing_m", "orientation_deg", "csp_lon", "csp_lat", "leg_m", "legs"},
         "ss": {"spacing_m", "orientation_deg", "csp_lon", "csp_lat", "legs"},
         "vs": {"orientation_deg", "csp_lon", "csp_lat", "radius_m", "patterns"},
         "hand": {"orientation_deg", "conditions", "nav_error_m"},
         "mixed": {"spacing_m"}}
# options that lay the pattern from a given CSP or count (:func:`layout`); without them each aircraft flies its
# pattern in its own sub-area of the density (:func:`sub_layout`), on a given orientation and leg if any
_GEOMETRY_KEYS = ("csp_lon", "legs", "radius_m", "patterns")
# the label path is built this much longer than the flight: the ground path (drifted) is cut to the flight
BUILD_MARGIN = 0.05
ASPECT_MAX = 4.0  # PS/CS areas: the density's axis ratio, at most this (a very thin density: a strip, not a line)
TS_SIGMAS = 4.0  # the default track of TS: +-2 standard deviations along the major axis
FIT_TOL = 1e-9  # relative: a given pattern is refused when longer than the flight by more than this


@dataclass(frozen=True)
class Options:
    """A pattern strategy's name parsed: its kind and the options given (None: derived from the scenario)."""

    kind: str
    spacing_m: float | None = None
    orientation_deg: float | None = None
    csp_lon: float | None = None
    csp_lat: float | None = None
    leg_m: float | None = None
    legs: int | None = None
    radius_m: float | None = None
    patterns: int | None = None
    conditions: str = "ideal"
    nav_error_m: float | None = None


def is_pattern(name: str) -> bool:
    """Whether ``name`` is a pattern strategy's (with or without options)."""
    return name.split(":", 1)[0] in KINDS


def parse(name: str) -> Options:
    """The :class:`Options` of a strategy name; InputError naming ``--strategies`` and the option at fault."""
    base, *parts = name.split(":")
    if base not in KINDS:
        raise InputError(SOURCE, name, "a pattern strategy: one of " + ", ".join(KINDS))
    kind, vals = KINDS[base], {}
    for part in parts:
        key, eq, raw = part.partition("=")
        if not eq or key not in _KEYS[kind]:
            raise InputError(SOURCE, f"{name}: {key or part!r}", f"key=value with a key of {base}: "
                             + ", ".join(sorted(_KEYS[kind])))
        if key == "conditions":
            if raw not in pt.CONDITIONS:
                raise InputError(SOURCE, f"{base}: conditions", "one of " + ", ".join(pt.CONDITIONS), raw)
            vals[key] = raw
            continue
        try:
            v = int(raw) if key in _INT_KEYS else float(raw)
        except ValueError:
            raise InputError(SOURCE, f"{base}: {key}", "an integer" if key in _INT_KEYS else "a number",
                             raw) from None
        if not math.isfinite(v):
            raise InputError(SOURCE, f"{base}: {key}", "a finite number", raw)
        if key in ("spacing_m", "leg_m", "radius_m") and v <= 0:
            raise InputError(SOURCE, f"{base}: {key}", "a length > 0 (m)", raw)
        if key == "nav_error_m" and v < 0:
            raise InputError(SOURCE, f"{base}: {key}", "a length >= 0 (m)", raw)
        if key in _INT_KEYS and v < 1:
            raise InputError(SOURCE, f"{base}: {key}", "a count >= 1", raw)
        if key == "csp_lat" and not -90.0 <= v <= 90.0:
            raise InputError(SOURCE, f"{base}: {key}", "a latitude in [-90, 90]", raw)
        vals[key] = v
    if ("csp_lon" in vals) != ("csp_lat" in vals):
        raise InputError(SOURCE, f"{base}: {'csp_lat' if 'csp_lon' in vals else 'csp_lon'}",
                         "csp_lon and csp_lat together, or neither")
    return Options(kind, **vals)


def entry(name: str) -> StrategyInfo:
    """The registry entry of a pattern strategy's name (options checked here, early)."""
    o = parse(name)
    label = LABELS[o.kind] + (f" [{name.split(':', 1)[1]}]" if ":" in name else "")
    impl = IMPLS.get(o.kind, "Pattern")
    return StrategyInfo(name, label, COLOURS[o.kind], f"tisearch.search.strategies.patterns:{impl}", "planned",
                        default=False)


# --- the label-frame layout of each pattern ---------------------------------------------------------------


def _snake_fleet(corner, leg_bearing: float, advance_bearing: float, leg_m: float, spacing_m: float, legs) -> list:
    """Adjacent snakes, one per aircraft, advancing from ``corner`` + S/2: aircraft i's block after i - 1's."""
    w = pt.bearing_vector(advance_bearing)
    out, offset = [], 0
    for m in legs:
        start = np.asarray(corner, float) + (offset + 0.5) * spacing_m * w
        out.append(pt.snake(start, leg_bearing, advance_bearing, leg_m, spacing_m, m))
        offset += m
    return out


def side_by_side(paths, centre, bearing_deg: float, gap_m: float) -> list:
    """Offsets (2,) (m) that move patterns laid about the origin (SS, VS) to discs side by side along
    ``bearing_deg``: the first about ``centre``, the others alternately ahead and behind, each disc (the pattern's
    farthest vertex from the origin) ``gap_m`` clear of its neighbour's, so no two aircraft start at one point
    and none flies within ``gap_m`` of another."""
    u = pt.bearing_vector(bearing_deg)
    radius = [float(np.hypot(*np.asarray(p, float).T).max()) if len(p) else 0.0 for p in paths]
    c = np.asarray(centre, float)
    out, ends = [c.copy()] if radius else [], {1: radius[0], -1: radius[0]} if radius else {}  # edge on each side
    for i, r in enumerate(radius[1:], start=1):
        side = 1 if i % 2 else -1
        at = ends[side] + gap_m + r
        out.append(c + side * at * u)
        ends[side] = at + r
    return out


def layout(o: Options, lengths_m, shape: pt.DensityShape, spacing_m: float, csp=None, own_csps=None) -> list:
    """Each aircraft's label-frame pattern (m), built to ``lengths_m[i]`` (explicit counts built exactly).

    Every aircraft has its own CSP: SS and VS side by side along the orientation about the CSP
    (:func:`side_by_side`), PS, CS and TS in blocks of legs side by side across it.

    Parameters
    ----------
    o : Options
    lengths_m : (n,) sequence
        Each aircraft's build length (m).
    shape : tisearch.search.patterns.DensityShape
        The density's datum, axes and spread (the defaults).
    spacing_m : float
        Track spacing S (m).
    csp : (2,) array, optional
        The commence search point (m); default the datum (SS, VS) or the corner centring the area (PS, CS, TS).
    own_csps : (n,) sequence of (2,) arrays or None, optional
        An aircraft's own CSP (its group's ``[[aircraft]] csp_lon_deg``, ``csp_lat_deg``; m): its pattern starts
        there; None: laid with the others from ``csp``.
    """
    lengths = [float(v) for v in lengths_m]
    n, s = len(lengths), float(spacing_m)
    own = list(own_csps) if own_csps is not None else [None] * n
    bearing = shape.major_bearing_deg if o.orientation_deg is None else float(o.orientation_deg)
    datum = np.asarray(shape.datum, float)
    if o.kind in ("ss", "vs"):
        c = datum if csp is None else np.asarray(csp, float)
        if o.kind == "ss":
            paths = [pt.expanding_square((0.0, 0.0), s, bearing, None if o.legs else lengths[i], o.legs)
                     for i in range(n)]
        else:
            paths = [pt.sector((0.0, 0.0), o.radius_m or max(s, lengths[i] / 18.0), bearing,
                               None if o.patterns else lengths[i], o.patterns) for i in range(n)]
        fleet = [i for i in range(n) if own[i] is None]
        at = dict(zip(fleet, side_by_side([paths[i] for i in fleet], c, bearing, s), strict=True))
        return [p + (at[i] if own[i] is None else np.asarray(own[i], float)) for i, p in enumerate(paths)]
    aspect = min(ASPECT_MAX, shape.sigma_major_m / max(shape.sigma_minor_m, 1e-9)) if shape.sigma_minor_m > 0 \
        else ASPECT_MAX
    area = s * sum(lengths)
    if o.kind == "ps":
        leg_b, adv_b, leg = bearing, bearing + 90.0, o.leg_m or math.sqrt(area * aspect)
    elif o.kind == "cs":
        leg_b, adv_b, leg = bearing + 90.0, bearing, o.leg_m or math.sqrt(area / aspect)
    elif o.kind == "ts":
        leg_b, adv_b, leg = bearing, bearing + 90.0, o.leg_m or max(s, TS_SIGMAS * shape.sigma_major_m)
    else:
        raise ValueError(f"layout: no pattern {o.kind!r}")
    legs = [o.legs or pt.legs_for_length(L, leg, s) for L in lengths]
    u, w = pt.bearing_vector(leg_b), pt.bearing_vector(adv_b)
    fleet = [i for i in range(n) if own[i] is None]
    block = sum(legs[i] for i in fleet)
    if csp is None:
        corner = datum - 0.5 * leg * u - 0.5 * block * s * w
    else:
        corner = np.asarray(csp, float) - 0.5 * s * w
    blocks = iter(_snake_fleet(corner, leg_b, adv_b, leg, s, [legs[i] for i in fleet]))
    paths = []
    for i in range(n):
        if own[i] is None:
            paths.append(next(blocks))
        else:
            p = pt.snake((0.0, 0.0), leg_b, adv_b, leg, s, legs[i])
            paths.append(p + np.asarray(own[i], float))
    return paths if o.legs else [pt.cut_at_length(p, L) for p, L in zip(paths, lengths, strict=True)]


def explicit(o: Options) -> bool:
    """Whether the options give the pattern's CSP, orientation or size (laid by :func:`layout`)."""
    return any(getattr(o, k) is not None for k in _GEOMETRY_KEYS)


def in_sub_area(kind: str, sub: pt.SubArea, flight_m: float, sweep_width_m: float,
                spacing_m: float | None = None, orientation_deg: float | None = None, leg_m: float | None = None,
                csp=None) -> np.ndarray:
    """One aircraft's label-frame pattern ``kind`` in its sub-area (m), at most ``flight_m`` long: PS and CS over
    the sub-area's box, TS along its principal line, SS and VS about its mode (:mod:`tisearch.search.patterns`),
    clipped to the sub-area's cell of the plane S/2 inside its cuts (so two aircraft fly at least S apart).

    The spacing is ``spacing_m`` or the one that sweeps the box with the flight (at most W). An aircraft's own
    keys (its group's ``[[aircraft]]``): ``orientation_deg`` turns the box to that bearing, ``leg_m`` sets the
    PS and CS legs and the TS track, ``csp`` (2,) (m) moves the pattern to start there, unclipped.
    """
    if not flight_m > 0:
        return np.empty((0, 2))
    if orientation_deg is not None:
        sub = sub.turned(orientation_deg)
    s = spacing_m or pt.sub_spacing(sub, flight_m, sweep_width_m)
    if kind == "ss":
        s = spacing_m or pt.sub_spacing(sub, flight_m, sweep_width_m, (2.0 * sub.radius_m) ** 2)

    def build(length):
        if kind == "ss":
            return pt.square_about_mode(sub, length, sweep_width_m, sub.axis_deg, spacing_m)
        if kind == "vs":
            return pt.sector_about_mode(sub, length, sweep_width_m, sub.axis_deg)
        if kind in ("ps", "cs"):
            return pt.box_sweep(sub, length, s, across_legs=kind == "cs", leg_m=leg_m,
                                on_axis=orientation_deg is not None)
        if kind == "ts":
            return pt.track_line(sub, length, s, leg_m=leg_m)
        raise ValueError(f"in_sub_area: no pattern {kind!r}")

    if csp is not None:
        path = build(flight_m)
        return pt.cut_at_length(path + (np.asarray(csp, float) - path[0]), flight_m)
    margin = 0.5 * (sweep_width_m if kind == "vs" else s)
    length, path = flight_m, np.empty((0, 2))
    for _ in range(CLIP_ITERATIONS):  # what the clip takes off is flown as more pattern, as far as the box holds
        path = pt.clip_to(build(length), sub, margin)
        got = pt.polyline_length(path)
        if got >= flight_m * (1.0 - 1e-3) or got <= 0.0:
            break
        length *= min(flight_m / got, 4.0)
    return pt.cut_at_length(path, flight_m)


CLIP_ITERATIONS = 4


def sub_layout(kinds, p, x, y, flights_m, sweep_width_m: float, spacing_m: float | None = None, own=None):
    """Each aircraft's pattern in its own sub-area of the density ``p`` (ny, nx) on cell centres ``x``, ``y`` (m).

    The densest region the fleet's effort sweeps at coverage 1 (at most ``CONTAINMENT_MAX`` of the mass) is
    split into one sub-area per aircraft in proportion to its flight (:func:`tisearch.search.patterns.sub_areas`);
    ``kinds`` is one pattern name for every aircraft, or a callable ``kinds(i, sub) -> name``; ``own`` gives
    each aircraft's own keys (``spacing_m``, ``orientation_deg``, ``leg_m``, ``csp``; :func:`in_sub_area`), a
    dict per aircraft. Returns the label paths and the sub-areas.
    """
    flights = np.asarray(flights_m, float)
    subs = pt.sub_areas(p, x, y, np.maximum(flights, 0.0), area_m2=float(np.maximum(flights, 0).sum()) * sweep_width_m)
    own = own or [{}] * flights.size
    paths = []
    for i, (sub, L) in enumerate(zip(subs, flights, strict=True)):
        keys = dict(own[i])
        keys.setdefault("spacing_m", spacing_m)
        paths.append(in_sub_area(kinds(i, sub) if callable(kinds) else kinds, sub, float(L), sweep_width_m, **keys))
    return paths, subs


def own_keys(setup, n: int) -> list[dict]:
    """The first ``n`` aircraft's own pattern keys from their groups (``setup.sorties``'s ``pattern``: NM and
    degrees), as :func:`in_sub_area` takes them (m, plane metres); ``{}`` for an aircraft without."""
    from tisearch.search.sensors.tables import NM_M  # the search layer's own constant: config sits above it

    out = []
    for i in range(n):
        g = dict(getattr(setup.sorties[i], "pattern", ()) or ()) if setup.sorties and i < len(setup.sorties) else {}
        k = {}
        if g.get("spacing_nm") is not None:
            k["spacing_m"] = g["spacing_nm"] * NM_M
        if g.get("leg_nm") is not None:
            k["leg_m"] = g["leg_nm"] * NM_M
        if g.get("orientation_deg") is not None:
            k["orientation_deg"] = float(g["orientation_deg"])
        if g.get("csp_lon_deg") is not None:
            cx, cy = setup.plane.forward(np.array([g["csp_lon_deg"]]), np.array([g["csp_lat_deg"]]))
            k["csp"] = (float(np.asarray(cx)[0]), float(np.asarray(cy)[0]))
        out.append(k)
    return out


def hand_layout(plan: pt.HandPlan, datum, bearing_deg: float, lengths_m) -> list:
    """The hand method's square of side 2R about the datum (2,) (m), cut across ``bearing_deg`` into one rectangle
    per unit (its area the unit's share), each swept by legs along the bearing S apart, the first S/2 inside."""
    side, s = 2.0 * plan.radius_m, plan.spacing_m
    u, w = pt.bearing_vector(bearing_deg), pt.bearing_vector(bearing_deg + 90.0)
    corner = np.asarray(datum, float) - 0.5 * side * (u + w)
    out, offset = [], 0.0
    for a, L in zip(plan.unit_areas_m2, lengths_m, strict=True):
        width = a / side
        legs = max(1, int(round(width / s)))
        start = corner + (offset + 0.5 * s) * w
        out.append(pt.cut_at_length(pt.snake(start, bearing_deg, bearing_deg + 90.0, side, s, legs), L))
        offset += width
    return out


DATUM_PARTICLES = 200  # leeway draws of the datum's objects drifted from the LKP: their mean, left and right sides
DATUM_STREAM = 300  # the datum's leeway draws: a random stream of its own (the engine's are 0-4, 100 + day)


def incident_datums(setup) -> list:
    """The datum hypotheses (``kind = "datum"``) of the setup's mixture prior, heaviest first; [] for a case
    without. The prior is the one whose ``leeway`` drawer the setup holds, as
    :func:`tisearch.search.transitions.attach_for` reads it."""
    prior = getattr(setup.leeway, "__self__", None)
    comps = getattr(prior, "components", ()) or ()
    return sorted((c for c in comps if getattr(c, "kind", None) == "datum"), key=lambda c: -float(c.weight))


def drifted_datum(setup, comp, t_s: float, nav_error_m: float = pt.NAV_ERROR_M) -> pt.Datum:
    """IAMSAR's datum of a datum hypothesis ``comp`` (:class:`tisearch.search.prior.Component`) at ``t_s`` (s since
    the splash): its LKP drifted from the middle of its distress window by the currents and its objects' leeway
    (no random walk: the total drift; :func:`tisearch.search.patterns.incident_datum`).

    The datum is the drifted draws' mean, the divergence distance the separation of the means of the draws
    going left and right of the wind."""
    from tisearch.search.drift import OUTSIDE, Particles
    from tisearch.search.prior import apportion
    from tisearch.search.seeding import realization_rng

    x0, y0 = setup.plane.forward(np.array([comp.lon]), np.array([comp.lat]))
    lkp = np.array([float(np.asarray(x0)[0]), float(np.asarray(y0)[0])])
    rng = realization_rng(setup.seed, 0, DATUM_STREAM)
    coefs, signs = [], []
    for (draw, _), k in zip(comp.objects, apportion([f for _, f in comp.objects], DATUM_PARTICLES), strict=True):
        coef, sign = (np.zeros((int(k), 5)), np.ones(int(k), np.int8)) if draw is None else draw(int(k), rng)
        coefs.append(coef)
        signs.append(sign)
    sign, coef = np.concatenate(signs), np.concatenate(coefs)
    side = np.sign(coef[:, 2] * sign)  # the crosswind slope's side: + right of downwind, - left
    p = Particles(np.full(sign.size, lkp[0]), np.full(sign.size, lkp[1]), coef=coef, sign=sign,
                  key=np.arange(sign.size, dtype=np.uint32))
    t0 = 0.5 * (float(comp.t0_s) + float(comp.t1_s))
    if t_s > t0:
        Drifter(setup.flow, "rk4", setup.drift_dt_s, wind=setup.wind).advance(p, t0, float(t_s))
    ok = p.state != OUTSIDE
    if not ok.any():
        ok[:] = True
    xy = np.column_stack([p.x, p.y]).astype(np.float64)
    left, right = ok & (side < 0), ok & (side > 0)
    div = float(np.hypot(*(xy[left].mean(axis=0) - xy[right].mean(axis=0)))) if left.any() and right.any() else 0.0
    return pt.incident_datum(lkp, xy[ok].mean(axis=0), 0.5 * (comp.sigma_major_m + comp.sigma_minor_m),
                             nav_error_m, div)


def check_fit(name: str, o: Options, paths, flights_m, speeds_ms) -> None:
    """Refuse a pattern with given counts that is longer than its aircraft can fly on station."""
    if not (o.legs or o.patterns):
        return
    for i, (p, L, v) in enumerate(zip(paths, flights_m, speeds_ms, strict=True)):
        need = pt.polyline_length(p)
        if need > L * (1.0 + FIT_TOL):
            key = "patterns" if o.patterns else "legs"
            raise InputError(SOURCE, f"{name}: {key}", f"a pattern aircraft {i} can fly on station: "
                             f"{L / 1e3:.1f} km ({L / v / 3600:.2f} h at {v * 3.6:.0f} km/h)",
                             f"{need / 1e3:.1f} km")


def lay_in_flow(label_paths, speeds_ms, flights_m, flow_map, starts_s=None) -> list:
    """Fly label paths through the flow map (each vertex where its water is when the aircraft passes) and end
    each ground path at its aircraft's flight (m). Returns (K, 2) ground paths."""
    keep = [i for i, p in enumerate(label_paths) if len(p) >= 2]
    out = [np.empty((0, 2)) for _ in label_paths]
    if not keep:
        return out
    starts = None if starts_s is None else [starts_s[i] for i in keep]
    ground = pl.drift_paths([label_paths[i] for i in keep], [speeds_ms[i] for i in keep], flow_map, starts_s=starts)
    for i, (xy, _) in zip(keep, ground, strict=True):
        out[i] = pt.cut_at_length(xy, flights_m[i])
    return out


def fleet_flights(setup, window, speeds_ms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times on station (start, end; s from the window's start) and flights on station (m) of the window's
    aircraft at their search speeds ``speeds_ms`` (m/s): the fleet's sorties, or the whole window."""
    n = window.aircraft
    speeds = np.asarray(speeds_ms, float)[:n]
    starts, ends = np.zeros(n), np.full(n, window.duration_s)
    if setup.aircraft_on_station_s:
        starts, ends = (np.minimum(np.asarray(v, float), window.duration_s) for v in
                        np.asarray(setup.aircraft_on_station_s[:n], float).T)
    return starts, ends, speeds * np.maximum(ends - starts, 0.0)


def check_legs(name: str, o: Options, setup, speeds_ms) -> None:
    """Refuse a given leg (``leg_m``) longer than an aircraft of any window can fly on station (InputError)."""
    if o.leg_m is None:
        return
    for window in setup.windows:
        starts, ends, flights = fleet_flights(setup, window, speeds_ms)
        for i, L in enumerate(flights):
            if o.leg_m > L * (1.0 + FIT_TOL):
                v = float(np.asarray(speeds_ms)[i])
                raise InputError(SOURCE, f"{name}: leg_m", f"a leg aircraft {i} can fly on station on day "
                                 f"{window.day}: at most {L / 1e3:.1f} km ({(ends[i] - starts[i]) / 3600:.2f} h at "
                                 f"{v * 3.6:.0f} km/h)", f"{o.leg_m / 1e3:.1f} km")


def scenario_flights_m(sc) -> list[tuple[int, float, float]]:
    """Each aircraft's (index, flight on station (m), search speed (m/s)) of a scenario
    (:class:`tisearch.config.scenario.Scenario`): its sorties, or the daily window at the fleet's speeds."""
    if sc.aircraft:
        return [(f.index, f.search_ms * max(f.on_station_s, 0.0), f.search_ms) for f in sc.fleet()]
    h0, m0 = map(int, sc.search.window_start_utc.split(":"))
    h1, m1 = map(int, sc.search.window_end_utc.split(":"))
    t = 3600.0 * (h1 - h0) + 60.0 * (m1 - m0)
    n = max(sc.search.aircraft or (1,))
    speeds = list(sc.search.aircraft_speeds_kmh) or [sc.search.speed_kmh]
    return [(i, speeds[min(i, len(speeds) - 1)] / 3.6 * t, speeds[min(i, len(speeds) - 1)] / 3.6) for i in range(n)]


def check_scenario(sc) -> None:
    """Refuse, before a run starts, a pattern strategy of ``search.strategies`` whose given leg (``leg_m``) is longer
    than an aircraft of the scenario can fly on station (InputError naming ``--strategies``, the name and leg_m)."""
    for name in sc.search.strategies:
        if not is_pattern(name) or parse(name).leg_m is None:
            continue
        leg = parse(name).leg_m
        for i, flight, v in scenario_flights_m(sc):
            if leg > flight * (1.0 + FIT_TOL):
                raise InputError(SOURCE, f"{name}: leg_m", f"a leg aircraft {i} can fly on station: at most "
                                 f"{flight / 1e3:.1f} km ({flight / v / 3600:.2f} h at {v * 3.6:.0f} km/h)",
                                 f"{leg / 1e3:.1f} km")


class Pattern(Planned):
    """Fly an IAMSAR pattern (the kind and options in the strategy's name) each window, in the drifting frame."""

    def __init__(self, name: str, ctx: Context):
        super().__init__(name, ctx)
        self.options = parse(name)
        check_legs(name, self.options, ctx.setup, self.agents.speed[0])
        self.last_labels: list = []
        self.last_subs: list = []

    def fleet(self, window):
        """Speeds (m/s), times on station (start, end; s from the window start) and flights (m) of its aircraft."""
        speeds = np.asarray(self.agents.speed[0, :window.aircraft], dtype=np.float64)
        return (speeds, *fleet_flights(self.ctx.setup, window, speeds))

    def labels(self, window, view, shape, speeds, flights):
        o = self.options
        s = self.ctx.setup
        csp = None
        if o.csp_lon is not None:
            x, y = s.plane.forward(np.array([o.csp_lon]), np.array([o.csp_lat]))
            csp = (float(np.asarray(x)[0]), float(np.asarray(y)[0]))
        if not explicit(o):
            g = s.grid
            paths, self.last_subs = sub_layout(self.kind_of, view.density.p, g.x, g.y, flights * (1.0 + BUILD_MARGIN),
                                               self.ctx.sweep_width_m, o.spacing_m, self.own(len(flights)))
            return paths
        spacing = o.spacing_m or self.ctx.sweep_width_m
        own = [k.get("csp") for k in own_keys(s, len(flights))]
        paths = layout(o, flights * (1.0 + BUILD_MARGIN), shape, spacing, csp, own)
        check_fit(self.name, o, paths, flights, speeds)
        return paths

    def own(self, n: int) -> list[dict]:
        """Each aircraft's keys in its sub-area: its group's (:func:`own_keys`), else the name's orientation and leg."""
        out = own_keys(self.ctx.setup, n)
        for k in out:
            if self.options.orientation_deg is not None:
                k.setdefault("orientation_deg", float(self.options.orientation_deg))
            if self.options.leg_m is not None:
                k.setdefault("leg_m", float(self.options.leg_m))
        return out

    def kind_of(self, i: int, sub: pt.SubArea) -> str:
        """The pattern aircraft ``i`` flies in its sub-area: the strategy's own."""
        return self.options.kind

    def plan(self, window, view):
        s, g = self.ctx.setup, self.ctx.setup.grid
        self._fleet = self.fleet(window)
        speeds, starts, _, flights = self._fleet
        try:
            shape = pt.density_shape(view.density.p, g.x, g.y)
        except ValueError:
            return [], {}
        self.last_labels = self.labels(window, view, shape, speeds, flights)
        fmap = pl.flow_map_from_drifter(Drifter(s.flow, "rk4", FLOW_MAP_DT_S), window.start_s, window.duration_s)
        return lay_in_flow(self.last_labels, speeds, flights, fmap, starts), {}


class Hand(Pattern):
    """IAMSAR's hand method: a square of side 2 f_s E about the datum, parallel tracks S = W / C apart.

    The datum is the incident's where the case has one: the heaviest datum hypothesis' LKP drifted to the window's
    start by the total drift, E from its position error, the search craft's navigational error (``nav_error_m``,
    default :data:`tisearch.search.patterns.NAV_ERROR_M`) and the drift error (:func:`drifted_datum`). A case
    without a datum hypothesis (a splash area, a line, an area) takes the density's mode or its centroid, E the
    radius about it holding half the density (:func:`tisearch.search.patterns.mode_datum`,
    :func:`~tisearch.search.patterns.centroid_datum`), whichever's square expects the more of the density found
    (its mass in the square times the POD at the plan's coverage). ``datum`` holds the last window's, its
    ``source`` saying which.
    """

    def labels(self, window, view, shape, speeds, flights):
        o = self.options
        _, starts, ends, _ = self.fleet(window)
        datums = incident_datums(self.ctx.setup)
        if datums:
            nav = pt.NAV_ERROR_M if o.nav_error_m is None else float(o.nav_error_m)
            self.datum = drifted_datum(self.ctx.setup, datums[0], window.start_s, nav)
        bearing = shape.major_bearing_deg if o.orientation_deg is None else float(o.orientation_deg)
        w = self.ctx.sweep_width_m
        if datums:
            self.hand = pt.hand_method(self.datum.probable_error_m, speeds, ends - starts, w, o.conditions)
        else:  # the mode or the centroid, whichever's square expects more of the density found
            g, best = self.ctx.setup.grid, None
            for d in (pt.mode_datum(view.density.p, g.x, g.y), pt.centroid_datum(shape)):
                plan = pt.hand_method(d.probable_error_m, speeds, ends - starts, w, o.conditions)
                got = pt.square_mass(view.density.p, g.x, g.y, d.xy, plan.radius_m, bearing) * pt.pod(
                    plan.coverage, o.conditions)
                if best is None or got > best[0]:
                    best = (got, d, plan)
            _, self.datum, self.hand = best
        return hand_layout(self.hand, self.datum.xy, bearing, flights * (1.0 + BUILD_MARGIN))


class Mixed(Pattern):
    """Patterns by sub-area: each aircraft's sub-area of the density flown with the pattern its group names
    (``[[aircraft]] pattern``) or that suits its shape (:func:`tisearch.search.patterns.suited_pattern`: a long
    thin one TS, a small compact one SS, else PS)."""

    def kind_of(self, i: int, sub: pt.SubArea) -> str:
        """The group's ``pattern`` when it gives one, else the one the sub-area suits."""
        s = self.ctx.setup
        given = dict(getattr(s.sorties[i], "pattern", ()) or ()).get("pattern") if s.sorties and i < len(
            s.sorties) else None
        if given:
            return given
        _, _, _, flights = self._fleet
        return pt.suited_pattern(sub, float(flights[i]), self.ctx.sweep_width_m)
