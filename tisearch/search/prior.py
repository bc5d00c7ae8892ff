"""The mixture prior: where and when the object went into the water, as SAROPS / OpenDrift Leeway seed it.

A case is a list of hypotheses (scenario ``[[hypotheses]]``), each a weighted component of one
mixture: a datum point with an elliptical normal position error, a datum line (or a voyage along
waypoints at a speed) with a normal cross-track error, a line of bearing with a normal bearing
error and a range uniform between limits, or an area (a polygon, uniform). Each has its own time
window (the distress time is uniform in it) and its own object classes (a leeway mixture).

Particles are split among the hypotheses by weight and, within one, among its object classes by
fraction, with the largest-remainder rule (:func:`apportion`): a stratified draw, the same counts
for the same ``n``, in block order (hypothesis by hypothesis, class by class). The tracers are
quasi-random (Halton radical inverses in bases 2, 3 and 5, from index 1: position, position and
time), the targets pseudo-random from the realization's stream.

Distances on the sphere of the plane's radius (:data:`tisearch.ocean.plane.EARTH_RADIUS_M`), so
that a position error of ``sigma`` km is ``sigma`` km on the plane's earth; azimuths in degrees
clockwise from north.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tisearch.ocean.plane import EARTH_RADIUS_M

KINDS = ("datum", "line", "bearing", "area", "sightings")


def _geod():
    import pyproj

    return pyproj.Geod(a=EARTH_RADIUS_M, b=EARTH_RADIUS_M)


def apportion(weights, n: int) -> np.ndarray:
    """``n`` split in proportion to ``weights`` (largest remainder; ties to the earlier entry).

    Parameters
    ----------
    weights : sequence of float
        Non-negative, summing to more than 0.
    n : int
        Items to share.

    Returns
    -------
    ndarray of int
        Counts summing to ``n``; each within 1 of ``n * w / sum(w)``.
    """
    w = np.asarray(weights, float)
    q = int(n) * w / w.sum()
    counts = np.floor(q).astype(np.int64)
    left = int(n) - int(counts.sum())
    order = np.argsort(-(q - counts), kind="stable")
    counts[order[:left]] += 1
    return counts


def radical_inverse(index: np.ndarray, base: int) -> np.ndarray:
    """The van der Corput radical inverse of each integer ``index`` (>= 1) in ``base``: points in (0, 1)."""
    i = np.asarray(index, np.int64).copy()
    out = np.zeros(i.shape)
    f = 1.0 / base
    while (i > 0).any():
        out += f * (i % base)
        i //= base
        f /= base
    return out


@dataclass(frozen=True)
class Component:
    """One hypothesis, in the prior's units.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    weight : float
        Its weight in the mixture (>= 0).
    t0_s, t1_s : float
        Its distress-time window (s since the common start; ``t0_s <= t1_s <= 0``). A voyage
        (a line with ``speed_ms``) takes its time from its position instead.
    objects : tuple of (draw or None, float)
        Its object classes: ``draw(n, rng) -> (coef, sign)`` (None: current only) and fraction.
    lon, lat : float
        Datum point, or the bearing's origin (deg).
    sigma_major_m, sigma_minor_m, orientation_deg : float
        Datum: standard deviations along the ellipse's axes (m), the major axis' azimuth (deg).
    points : tuple of (lon, lat)
        Line: its waypoints; area: its polygon (deg).
    cross_track_m : float
        Line: standard deviation across the track (m).
    speed_ms : float or None
        Line: a voyage from the first waypoint at ``t0_s`` at this speed (m/s); None: a datum line.
    bearing_deg, bearing_sigma_deg, range_min_m, range_max_m : float
        Line of bearing: the bearing from the origin, its standard deviation (deg), the range limits (m).
    polygon_plane : shapely Polygon or None
        Area: the polygon on the plane (m).
    object_names : tuple of str
        The leeway class name of each entry of ``objects`` ("" where it has none): what
        ``transitions`` match.
    transitions : tuple of tisearch.search.transitions.Rule
        Its state changes (a class that becomes another).
    finds, candidates, pool
        Sightings (:mod:`tisearch.search.sightings`): the finds ((lon, lat, t_s, sigma_m, draw), ...), the
        candidate origins to draw, and their weighted :class:`~tisearch.search.sightings.OriginPool` once
        drifted (the particles are drawn from it).
    """

    kind: str
    weight: float
    t0_s: float = 0.0
    t1_s: float = 0.0
    objects: tuple = ((None, 1.0),)
    lon: float = 0.0
    lat: float = 0.0
    sigma_major_m: float = 0.0
    sigma_minor_m: float = 0.0
    orientation_deg: float = 0.0
    points: tuple = ()
    cross_track_m: float = 0.0
    speed_ms: float | None = None
    bearing_deg: float = 0.0
    bearing_sigma_deg: float = 0.0
    range_min_m: float = 0.0
    range_max_m: float = 0.0
    polygon_plane: object = field(default=None, compare=False)
    finds: tuple = field(default=(), compare=False)
    candidates: int = 0
    pool: object = field(default=None, compare=False)
    object_names: tuple = ()
    transitions: tuple = ()

    def line_legs(self) -> tuple[np.ndarray, np.ndarray]:
        """A line's legs: forward azimuths at each leg's start (deg) and cumulative lengths (m, from 0)."""
        lon, lat = np.asarray(self.points, float).T
        az, _, dist = _geod().inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
        return np.atleast_1d(az), np.concatenate([[0.0], np.cumsum(dist)])

    def place(self, u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Positions (lon, lat in deg) of points ``u1, u2`` of the unit square; a voyage's times too (s).

        Datum, line and bearing only (an area samples its polygon itself).
        """
        from scipy.special import ndtri

        g = _geod()
        if self.kind == "datum":
            a, b = ndtri(u1) * self.sigma_major_m, ndtri(u2) * self.sigma_minor_m
            th = np.deg2rad(self.orientation_deg)
            east, north = a * np.sin(th) + b * np.cos(th), a * np.cos(th) - b * np.sin(th)
            lon, lat, _ = g.fwd(np.full(u1.size, self.lon), np.full(u1.size, self.lat),
                                np.rad2deg(np.arctan2(east, north)), np.hypot(east, north))
            return np.asarray(lon), np.asarray(lat), None
        if self.kind == "bearing":
            brg = self.bearing_deg + ndtri(u1) * self.bearing_sigma_deg
            rng_m = self.range_min_m + u2 * (self.range_max_m - self.range_min_m)
            lon, lat, _ = g.fwd(np.full(u1.size, self.lon), np.full(u1.size, self.lat), brg, rng_m)
            return np.asarray(lon), np.asarray(lat), None
        if self.kind == "line":
            az, cum = self.line_legs()
            s = u1 * cum[-1]
            leg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, az.size - 1)
            plon, plat = np.asarray(self.points, float)[leg].T
            lon, lat, back = g.fwd(plon, plat, az[leg], s - cum[leg])
            cross = ndtri(u2) * self.cross_track_m
            side = np.where(cross >= 0.0, 90.0, -90.0)
            lon, lat, _ = g.fwd(lon, lat, np.asarray(back) + 180.0 + side, np.abs(cross))
            t = None if self.speed_ms is None else self.t0_s + s / self.speed_ms
            return np.asarray(lon), np.asarray(lat), t
        raise ValueError(f"no placement for kind {self.kind!r}")

    def voyage_end_s(self) -> float:
        """A voyage's arrival at its last waypoint (s since the common start)."""
        return self.t0_s + self.line_legs()[1][-1] / self.speed_ms


class MixturePrior:
    """The mixture of :class:`Component` s on one plane.

    Parameters
    ----------
    components : sequence of Component
    plane : tisearch.ocean.plane.Plane
    """

    def __init__(self, components, plane):
        self.components, self.plane = tuple(components), plane
        self.weights = np.array([c.weight for c in self.components], float)

    def counts(self, n: int) -> np.ndarray:
        """Particles of each hypothesis out of ``n``."""
        return apportion(self.weights, n)

    def _block(self, c: Component, m: int, u: np.ndarray, area_xy) -> tuple[np.ndarray, np.ndarray]:
        """``m`` positions (plane m, (m, 2)) and release times (s) of component ``c`` from ``u`` (m, 3)."""
        if c.kind == "area":
            xy = area_xy(c.polygon_plane, m)
            t = None
        elif c.kind == "sightings":  # drawn from the weighted origins by the first number
            idx = c.pool.pick(u[:, 0])
            return c.pool.xy[idx], c.pool.t_s[idx]
        else:
            lon, lat, t = c.place(u[:, 0], u[:, 1])
            x, y = self.plane.forward(lon, lat)
            xy = np.stack([x, y], axis=1)
        if t is None:
            t = c.t0_s + u[:, 2] * (c.t1_s - c.t0_s)
        return xy, np.asarray(t, float)

    def tracers(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The quasi-random tracers: positions (n, 2) in plane m, release times (n,) in s, hypothesis (n,)."""
        from tisearch.search.seeding import halton_in_polygon

        out = []
        for h, (c, m) in enumerate(zip(self.components, self.counts(n), strict=True)):
            idx = np.arange(1, m + 1)
            u = np.stack([radical_inverse(idx, 2), radical_inverse(idx, 3), radical_inverse(idx, 5)], axis=1)
            xy, t = self._block(c, int(m), u, halton_in_polygon)
            out.append((xy, t, np.full(m, h)))
        return tuple(np.concatenate(a) for a in zip(*out, strict=True))

    def targets(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Independent targets from ``rng``: positions (n, 2) in plane m, release times (n,) in s, hypothesis."""
        from tisearch.search.seeding import uniform_in_polygon

        out = []
        for h, (c, m) in enumerate(zip(self.components, self.counts(n), strict=True)):
            if c.kind == "area":  # the positions first: one area at the splash time draws as a splash polygon
                xy = uniform_in_polygon(c.polygon_plane, int(m), rng)
                t = c.t0_s + rng.random(int(m)) * (c.t1_s - c.t0_s)
            else:
                xy, t = self._block(c, int(m), rng.random((int(m), 3)), None)
            out.append((xy, t, np.full(m, h)))
        return tuple(np.concatenate(a) for a in zip(*out, strict=True))

    def leeway(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Leeway coefficients of ``n`` particles in block order (as :meth:`tracers`, :meth:`targets` give them).

        The ``draw(n, rng) -> (coef, sign)`` of :class:`tisearch.search.setup.SimulationSetup`.leeway.
        """
        coefs, signs = [], []
        for c, m in zip(self.components, self.counts(n), strict=True):
            for (draw, _), k in zip(c.objects, apportion([f for _, f in c.objects], int(m)), strict=True):
                if draw is None:
                    coef, sign = np.zeros((int(k), 5)), np.ones(int(k), np.int8)
                else:
                    coef, sign = draw(int(k), rng)
                coefs.append(coef)
                signs.append(sign)
        return np.concatenate(coefs), np.concatenate(signs)

    def blocks(self, n: int) -> list[tuple[int, int, tuple, str]]:
        """The class blocks of ``n`` particles in block order: (first row, rows, the hypothesis' state changes,
        the class name, "" where it has none), as :meth:`leeway` draws them."""
        out, start = [], 0
        for c, m in zip(self.components, self.counts(n), strict=True):
            names = c.object_names or ("",) * len(c.objects)
            for name, k in zip(names, apportion([f for _, f in c.objects], int(m)), strict=True):
                out.append((start, int(k), c.transitions, name))
                start += int(k)
        return out

    @property
    def has_transitions(self) -> bool:
        """Whether any hypothesis has state changes."""
        return any(c.transitions for c in self.components)

    def state_changes(self, key: np.ndarray, n: int):
        """The :class:`tisearch.search.transitions.Schedule` of a set of ``key.size`` particles that is
        ``key.size // n`` copies of ``n`` particles in block order (one per realization), or None."""
        from tisearch.ocean import leeway
        from tisearch.search import transitions

        if not self.has_transitions or n <= 0:
            return None
        copies = int(np.asarray(key).size) // int(n)
        blocks = [(start + r * n, m, rules, name) for r in range(copies) for start, m, rules, name in self.blocks(n)]

        def draw_class(name):
            cls = leeway.leeway_class(name)
            return lambda k, rng: leeway.draw_leeway(cls, k, rng)

        return transitions.schedule(key, blocks, draw_class)

    @property
    def has_release_window(self) -> bool:
        """Whether any hypothesis' particles go into the water before the common start."""
        return any(min(c.t0_s, c.t1_s) < 0.0 for c in self.components)


def release_at_start(xy: np.ndarray, t_s: np.ndarray, streams: dict, drifter, step_s: float,
                     changes=None) -> np.ndarray:
    """Positions (n, 2) at the common start (t = 0) of particles that go into the water at ``t_s`` (<= 0).

    The drift releases all its particles at once, so each cloud is drifted from its own time to
    the common start: release times are rounded to the nearest multiple of ``step_s`` before the
    start (an error of at most ``step_s / 2`` in time), and the particles released so far drift
    one interval at a time.

    Parameters
    ----------
    xy : (n, 2) array
        Positions at release (plane m).
    t_s : (n,) array
        Release times (s since the common start, <= 0).
    streams : dict
        The particles' ``coef``, ``sign`` and ``key`` (:func:`tisearch.search.drift.leeway_streams`).
    drifter : tisearch.search.drift.Drifter
    step_s : float
        The release grid (s): the drift's step.
    changes : tisearch.search.transitions.Schedule, optional
        The particles' state changes (:meth:`MixturePrior.state_changes` of ``streams["key"]``): a row whose
        switch time has come drifts with its new class from the next step on (not changed: the caller's).
    """
    from tisearch.search.drift import Particles

    out = np.array(xy, float, copy=True)
    slot = np.rint(-np.asarray(t_s, float) / step_s).astype(np.int64)  # intervals before the start
    # the walk before the start draws from streams of its own, not the first ones the run draws again
    key = (np.asarray(streams["key"], np.uint32) ^ np.uint32(0x9E3779B9)).astype(np.uint32)
    coef, sign = streams["coef"], streams["sign"]
    if changes is not None:
        coef, sign, done = np.array(coef, copy=True), np.array(sign, copy=True), changes.done.copy()
    steps = 0
    for k in range(int(slot.max(initial=0)), 0, -1):
        if changes is not None:  # the rows whose time has come by this step's start
            due = ~done & (changes.at_s <= -k * step_s)
            coef[due], sign[due], done[due] = changes.coef[due], changes.sign[due], True
        idx = np.flatnonzero(slot >= k)
        p = Particles(out[idx, 0], out[idx, 1], coef=coef[idx], sign=sign[idx],
                      key=key[idx], steps=steps, release_s=-slot[idx] * float(step_s))
        drifter.advance(p, -k * step_s, -(k - 1) * step_s)
        steps = p.steps
        out[idx, 0], out[idx, 1] = p.x, p.y
    return out


def support_lonlat(c: Component, sigmas: float = 3.0, n: int = 48) -> np.ndarray:
    """Points (m, 2) of lon/lat whose hull holds the component within ``sigmas`` standard deviations."""
    g = _geod()
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    if c.kind in ("area", "sightings"):
        return np.asarray(c.points, float)
    if c.kind == "datum":
        a, b = sigmas * c.sigma_major_m * np.cos(ang), sigmas * c.sigma_minor_m * np.sin(ang)
        th = np.deg2rad(c.orientation_deg)
        east, north = a * np.sin(th) + b * np.cos(th), a * np.cos(th) - b * np.sin(th)
        lon, lat, _ = g.fwd(np.full(n, c.lon), np.full(n, c.lat), np.rad2deg(np.arctan2(east, north)),
                            np.maximum(np.hypot(east, north), 1.0))
        return np.stack([lon, lat], axis=1)
    if c.kind == "bearing":
        brg = c.bearing_deg + np.linspace(-sigmas, sigmas, n) * c.bearing_sigma_deg
        pts = [g.fwd(np.full(n, c.lon), np.full(n, c.lat), brg, np.full(n, max(r, 1.0)))[:2]
               for r in (c.range_min_m, c.range_max_m)]
        return np.concatenate([np.stack(p, axis=1) for p in pts])
    u = np.linspace(1e-9, 1.0 - 1e-9, n)
    pts = []
    for z in (-sigmas, sigmas):
        from scipy.special import ndtr

        lon, lat, _ = c.place(u, np.full(n, ndtr(z)) if c.cross_track_m > 0 else np.full(n, 0.5))
        pts.append(np.stack([lon, lat], axis=1))
    return np.concatenate(pts + [np.asarray(c.points, float)])


def tracer_hypothesis(weights, n: int) -> np.ndarray:
    """The hypothesis of each of ``n`` tracers in block order (:meth:`MixturePrior.tracers`): (n,) int."""
    return np.repeat(np.arange(len(weights)), apportion(weights, n))


def plan_pos_by_hypothesis(hyps, tracers, weight_grid, grid, judge, routes, radius_m: float, t_detect_s: float,
                           sensors=None) -> list[dict]:
    """A plan's expected POS by hypothesis, from the tracers' shares at the window start.

    The tracers are the plan's samples (:func:`tisearch.search.planner.tracer_samples`: the adrift ones,
    each ``1 / n`` times ``weight_grid`` at its cell, the posterior factor of what was searched); those of
    hypothesis k (block order) are judged alone by Eq. 6 (:func:`tisearch.search.planner.expected_pos`), so
    the contributions add up to the plan's expected POS.

    Parameters
    ----------
    hyps : sequence of tisearch.config.hypotheses.Hypothesis
        The scenario's ``[[hypotheses]]`` (their ``weight`` split the tracers).
    tracers : tisearch.search.drift.Particles
        The tracers at the window start, in seeding order.
    weight_grid : (ny, nx) array or None
        The posterior factor of each cell of ``grid`` (1: nothing searched).
    grid : tisearch.ocean.plane.Grid
    judge : tuple
        ``(density, x, y)`` that ``expected_pos`` takes.
    routes : sequence of tisearch.search.planner.AircraftPlan
    radius_m, t_detect_s : float
        The sensor's radius (m) and detection time (s).
    sensors : sequence of tisearch.search.sensors.Sensor, optional

    Returns
    -------
    list of dict
        Per hypothesis: ``label``, ``weight`` (as given), ``share`` (its probability adrift and not yet found at
        the window start, 1; the shares sum to less than 1 where tracers beached or were searched), ``pos``
        (expected POS if it is the true one and still findable, 1) and ``contribution`` (``share`` x ``pos``, its
        part of the plan's expected POS, 1).
    """
    from types import SimpleNamespace

    from tisearch.search import planner as pl
    from tisearch.search.drift import ADRIFT

    h_of = tracer_hypothesis([h.weight for h in hyps], tracers.n)
    found, mass = [], []
    for k in range(len(hyps)):
        mine = SimpleNamespace(x=tracers.x, y=tracers.y, n=tracers.n,
                               state=np.where(h_of == k, tracers.state, ADRIFT + 1).astype(np.int8))
        xy, w = pl.tracer_samples(mine, weight_grid, grid)
        mass.append(float(w.sum()))
        found.append(pl.expected_pos(*judge, routes, radius_m, t_detect_s, (xy, w), sensors)[0] if w.size else 0.0)
    return [{"label": str(h.label or h.kind), "weight": float(h.weight), "share": m, "pos": f / m if m > 0 else 0.0,
             "contribution": f} for h, m, f in zip(hyps, mass, found, strict=True)]


def hypothesis_lines(rows: list[dict]) -> list[str]:
    """The markdown section of :func:`plan_pos_by_hypothesis`'s rows (none: no lines)."""
    if not rows:
        return []
    out = ["## Expected success by hypothesis", "",
           "Each hypothesis' share of the probability at the window start (its tracers adrift, after what was "
           "searched), the plan's expected POS if it is the true one, and its part of the plan's expected POS "
           "(share x POS; the parts add up to the plan's).", "",
           "| hypothesis | weight | share | expected POS if true | part of the plan's POS |", "|---|---|---|---|---|"]
    out += [f"| {r['label']} | {r['weight']:g} | {r['share']:.4f} | {r['pos']:.4f} | {r['contribution']:.4f} |"
            for r in rows]
    out += [f"| **all** | | {sum(r['share'] for r in rows):.4f} | | **{sum(r['contribution'] for r in rows):.4f}** |",
            ""]
    return out
