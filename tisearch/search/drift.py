"""Drift: advect particles through a :class:`FlowField` with Taichi kernels.

The launcher walks the snapshot intervals of the field, reading its snapshots a few at a
time (FlowField keeps them), and hands each interval to one kernel launch (Euler, RK4 or
adaptive RK45).
Steps never straddle a snapshot time: the step is shortened to divide each interval
exactly, so the linear-in-time interpolation is exact within a step's stages.

Drift = current + leeway + diffusion (the fixed-step methods): with a 10 m ``wind`` field
(on its own grid and times; the intervals of both time axes are merged so that no step
straddles either), each particle moves with the current plus its leeway (per-particle
coefficients ``Particles.coef`` and crosswind sign ``Particles.sign``, see
:mod:`tisearch.ocean.leeway`) and a random walk of diffusivity K; random numbers are
counter-based on ``Particles.key`` and ``Particles.steps``, so a particle's path depends
only on its key, never on what else is drifted with it.

The diffusivity is one K (m^2/s) or a :class:`DiffusivitySchedule`, K as a function of each particle's
age (the time since its own release, ``Particles.release_s``): the gap between a forecast's currents
and the truth's grows faster than a constant K's random walk spreads, and a schedule fitted by
``tisearch calibrate`` keeps the containment areas honest at every horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tisearch import backend
from tisearch.ocean.flow import FlowField
from tisearch.search.launch import bound, device_array, device_zeros, to_host
from tisearch.search.slots import slot_for

METHODS = ("euler", "rk4", "rk45")
ADRIFT, BEACHED, OUTSIDE = 0, 1, 2


@dataclass(frozen=True)
class DiffusivitySchedule:
    """A horizontal diffusivity K(a) (m^2/s) that depends on a particle's age a (s since its release).

    K is piecewise linear in age through the points (``ages_s[i]``, ``k_m2s[i]``) and constant before the
    first and after the last. A particle's random walk adds the variance (m^2, per axis)

        sigma^2(t) = 2 * integral_0^t K(a) da

    over its first t seconds adrift (:meth:`variance_m2`), the Einstein relation sigma^2 = 2 K t of a
    constant K generalised to a varying one; each step adds its share (``kernels/drift.py``: walk_sigma).

    Parameters
    ----------
    ages_s : sequence of float
        Ages (s), >= 0, strictly increasing.
    k_m2s : sequence of float
        K at each age (m^2/s), >= 0.
    """

    ages_s: tuple
    k_m2s: tuple

    def __post_init__(self):
        a = tuple(float(x) for x in np.atleast_1d(np.asarray(self.ages_s, np.float64)))
        k = tuple(float(x) for x in np.atleast_1d(np.asarray(self.k_m2s, np.float64)))
        object.__setattr__(self, "ages_s", a)
        object.__setattr__(self, "k_m2s", k)
        if not a or len(a) != len(k):
            raise ValueError("a diffusivity schedule needs one K per age, at least one point")
        if not all(np.isfinite(a)) or a[0] < 0.0 or any(y <= x for x, y in zip(a[:-1], a[1:], strict=True)):
            raise ValueError(f"diffusivity schedule: ages must be >= 0 s and strictly increasing, got {list(a)}")
        if not all(np.isfinite(k)) or min(k) < 0.0:
            raise ValueError(f"diffusivity schedule: K must be >= 0 m2/s, got {list(k)}")

    @classmethod
    def from_points(cls, points) -> DiffusivitySchedule:
        """The schedule through ``points``, a sequence of (age_s, K_m2s) pairs."""
        pts = np.asarray(points, np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError("a diffusivity schedule is a list of [age_s, K_m2s] pairs")
        return cls(tuple(pts[:, 0]), tuple(pts[:, 1]))

    @property
    def points(self) -> tuple:
        """The (age_s, K_m2s) pairs."""
        return tuple(zip(self.ages_s, self.k_m2s, strict=True))

    def k_at(self, age_s) -> np.ndarray:
        """K (m^2/s) at ``age_s`` (s)."""
        return np.interp(np.asarray(age_s, np.float64), self.ages_s, self.k_m2s)

    def variance_m2(self, age_s) -> np.ndarray:
        """sigma^2 = 2 * integral_0^age K(a) da (m^2 per axis): the variance a walk of this schedule adds
        over a particle's first ``age_s`` seconds (a trapezoid per segment, exact for a linear K)."""
        age = np.asarray(age_s, np.float64)
        a = np.concatenate(([0.0], [x for x in self.ages_s if x > 0.0]))
        ka = self.k_at(a)
        cum = np.concatenate(([0.0], np.cumsum(np.diff(a) * 0.5 * (ka[:-1] + ka[1:]))))
        j = np.clip(np.searchsorted(a, age, side="right") - 1, 0, a.size - 1)
        return 2.0 * (cum[j] + (age - a[j]) * 0.5 * (ka[j] + self.k_at(age)))

    @property
    def walks(self) -> bool:
        """Whether K > 0 anywhere (the particles walk)."""
        return max(self.k_m2s) > 0.0

    def rows(self) -> np.ndarray:
        """The kernels' rows (``kernels/drift.py``: SCHEDULE): (age_s, K_m2s, integral of K from age 0), float64.

        Points that do not change the function (K equal to both neighbours', or to the one neighbour at an
        end) are left out, and a constant schedule is one row at age 0: a step then never crosses a row,
        and the kernel's walk is bit for bit the scalar K's.
        """
        a, k = list(self.ages_s), list(self.k_m2s)
        keep = [i for i in range(len(a))
                if not all(k[j] == k[i] for j in (i - 1, i + 1) if 0 <= j < len(a))]
        if not keep:
            a, k = [0.0], [k[0]]
        else:
            a, k = [a[i] for i in keep], [k[i] for i in keep]
        out = np.empty((len(a), 3))
        out[:, 0], out[:, 1] = a, k
        out[:, 2] = 0.5 * self.variance_m2(out[:, 0])
        return out


def as_diffusivity(value):
    """``value`` as a Drifter takes it: a float K (m^2/s) or a :class:`DiffusivitySchedule` (a schedule, or a
    sequence of (age_s, K_m2s) pairs)."""
    if isinstance(value, DiffusivitySchedule):
        return value
    if isinstance(value, (list, tuple, np.ndarray)):
        return DiffusivitySchedule.from_points(value)
    return float(value)


@dataclass
class Particles:
    """Positions (plane metres) and states of a set of particles.

    ``state``: 0 adrift, 1 beached, 2 left the currents grid. ``h`` holds the
    adaptive RK45 step of each particle (s) between calls. ``coef`` (n, 5): leeway
    downwind slope (1), downwind offset (m/s), crosswind slope (1, the part a jibe reverses),
    crosswind slope perturbation (1), crosswind offset (m/s); zero by default (no leeway);
    ``sign``: the sign of the class's crosswind slope (+1 as drawn, -1 after an odd number of
    jibes); ``key``: each particle's random stream (uint32); ``steps``: steps taken (the
    streams' counter); ``release_s``: each particle's release time (s, the field's time base), from which
    a :class:`DiffusivitySchedule` counts its age (None: the start of its first advance).
    """

    x: np.ndarray
    y: np.ndarray
    state: np.ndarray = field(default=None)
    h: np.ndarray = field(default=None)
    coef: np.ndarray = field(default=None)
    sign: np.ndarray = field(default=None)
    key: np.ndarray = field(default=None)
    steps: int = 0
    # (lon - lam0, lat - phi0) rad, in the run's float type, while the particles live on the sphere
    # (``Drifter.advance(..., on_sphere=True)``); x and y are then stale. None: x, y are current.
    sphere: tuple | None = None
    # (cos, sin) of each particle's latitude, the rows of a (2, n) array, as the float64 kernel left them at
    # its last launch on the sphere (kernels/drift.py: turn), so that the next launch starts from them; None:
    # take cos and sin
    sphere_trig: np.ndarray | None = None
    release_s: np.ndarray | None = None

    def __post_init__(self):
        dtype = backend.current().dtype
        # always a private copy: kernels advance positions in place
        self.x = np.array(self.x, dtype=dtype, copy=True).ravel()
        self.y = np.array(self.y, dtype=dtype, copy=True).ravel()
        if self.x.shape != self.y.shape:
            raise ValueError("x and y must have the same number of particles")
        if self.state is None:
            self.state = np.zeros(self.x.size, np.int8)
        if self.h is None:
            self.h = np.full(self.x.size, 600.0, dtype=dtype)
        n = self.x.size
        self.coef = np.zeros((n, 5), dtype) if self.coef is None else np.ascontiguousarray(self.coef, dtype)
        self.sign = np.ones(n, np.int8) if self.sign is None else np.ascontiguousarray(self.sign, np.int8)
        # default streams: the particle's index (set keys per realization for independent ensembles)
        self.key = np.arange(n, dtype=np.uint32) if self.key is None else np.ascontiguousarray(self.key, np.uint32)
        if self.coef.shape != (n, 5) or self.sign.shape != (n,) or self.key.shape != (n,):
            raise ValueError("coef must be (n, 5), sign and key (n,)")
        if self.release_s is not None:
            self.release_s = np.array(np.broadcast_to(np.asarray(self.release_s, np.float64), (n,)), copy=True)

    @property
    def n(self) -> int:
        return int(self.x.size)

    def counts(self) -> dict:
        """Numbers of particles adrift, beached and outside."""
        s = self.state
        return {"adrift": int((s == ADRIFT).sum()), "beached": int((s == BEACHED).sum()),
                "outside": int((s == OUTSIDE).sum())}

    def copy(self) -> Particles:
        return Particles(self.x.copy(), self.y.copy(), self.state.copy(), self.h.copy(), self.coef.copy(),
                         self.sign.copy(), self.key.copy(), self.steps,
                         release_s=None if self.release_s is None else self.release_s.copy())


class Drifter:
    """Advance particles through a flow field.

    Parameters
    ----------
    flow : FlowField
    method : {"euler", "rk4", "rk45"}
    dt_s : float
        Step (s) for the fixed-step methods; the maximum step for RK45.
    tolerance_m : float
        RK45 local error tolerance (m).
    wind : FlowField, optional
        10 m wind (m/s) in the same layout as ``flow`` (east/north on its own lon/lat grid,
        or plane axes) and the same time base; each particle's leeway is ``Particles.coef``.
    diffusivity_m2s : float or DiffusivitySchedule
        Horizontal diffusivity K (m^2/s): a random walk of sqrt(2 K dt) m per axis and step; or K as a
        function of each particle's age (a :class:`DiffusivitySchedule`, or a sequence of (age_s, K_m2s)
        pairs), a walk that adds 2 * integral of K(a) da over the step's ages.
    jibe_per_hour : float
        Probability per hour that a particle's crosswind leeway changes side (jibes).
    """

    def __init__(self, flow: FlowField, method: str = "rk4", dt_s: float = 3600.0, tolerance_m: float = 1.0,
                 wind: FlowField | None = None, diffusivity_m2s: float | DiffusivitySchedule = 0.0,
                 jibe_per_hour: float = 0.0):
        if method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
        if dt_s < 0:
            raise ValueError("dt_s must not be negative")
        diffusivity_m2s = as_diffusivity(diffusivity_m2s)
        # the schedule's rows, or None: one K, the scalar walk (its own compiled kernel, untouched by schedules)
        self.schedule = diffusivity_m2s if isinstance(diffusivity_m2s, DiffusivitySchedule) else None
        self._sched = _NO_SCHED if self.schedule is None else self.schedule.rows()
        if self.schedule is not None:
            diffusivity_m2s = max(self.schedule.k_m2s)
        if not diffusivity_m2s >= 0.0:
            raise ValueError(f"diffusivity_m2s must be >= 0, got {diffusivity_m2s!r}")
        if not 0.0 <= jibe_per_hour < 1.0:
            raise ValueError(f"jibe_per_hour must be in [0, 1), got {jibe_per_hour!r}")
        if wind is not None and wind.nodes.geo != flow.nodes.geo:
            raise ValueError("wind and currents must be in the same layout (both lon/lat, or both plane)")
        self.physics = wind is not None or diffusivity_m2s > 0.0 or jibe_per_hour > 0.0
        if self.physics and method == "rk45":
            raise ValueError("wind, leeway and diffusion need a fixed-step method (euler or rk4), not rk45")
        self.flow, self.method, self.dt_s, self.tolerance_m = flow, method, float(dt_s), float(tolerance_m)
        self.wind, self.jibe_per_hour = wind, float(jibe_per_hour)
        # the scalar walk's K (m^2/s); with a schedule its largest K, the walk itself being the schedule's
        self.diffusivity_m2s = float(diffusivity_m2s)
        from tisearch.kernels import drift as k

        self._K = k
        self._k = bound(k)
        self.particle_steps = 0  # particle-steps done (for throughput figures)

    def advance(self, particles: Particles, t0_s: float, t1_s: float, on_sphere: bool = False) -> Particles:
        """Drift ``particles`` in place from t0_s to t1_s (s in the field's time base) and return them.

        On the currents' own grid the adrift particles are mapped to the sphere once (float64),
        advanced there through every snapshot interval of [t0_s, t1_s], and mapped back once: the
        fixed-step kernels do it in their first and last launch, so an advance within one snapshot
        interval (the search's steps) is a single launch.

        ``on_sphere`` (fixed-step methods on the currents' own grid): leave the particles on the
        sphere, in ``particles.sphere``, and skip the mapping back; the next such call skips the
        mapping in. A drift that only reports lon/lat (the ``drift`` job, :meth:`lonlat`) pays for the
        projections once instead of at every call: with hourly output at dt = 1 h they cost as much
        as the RK4 step itself. ``x`` and ``y`` are stale while ``particles.sphere`` is set.
        """
        if t1_s == t0_s or self.dt_s == 0.0 or particles.n == 0:
            return particles
        if t1_s < t0_s:
            return self._advance_backward(particles, t0_s, t1_s, on_sphere)
        flow = self.flow
        geo, g, mapping, shift, intervals = self._plan(t0_s, t1_s)
        if self.method == "rk45":
            pa, pb = particles.x, particles.y
            sph = pack(self._K.SPHERE, **mapping, map_in=0, map_out=0)
            if geo:
                pa, pb = np.empty(particles.n), np.empty(particles.n)
                moved = particles.state.copy()  # adrift now: mapped back at the end
                self._k.to_lonlat(particles.x, particles.y, particles.state, pa, pb, sph)
            for i, a, b, t_base, span in intervals:
                cur = pack(self._K.CURRENTS, **g, span=span)
                ada = pack(self._K.ADAPTIVE, t_start=a - t_base, t_end=b - t_base, h_max=self.dt_s,
                           tol=self.tolerance_m, max_steps=100000)
                self._k.advance_rk45(pa, pb, particles.state, particles.h, flow.interval(i),
                                     device_array(flow.node_land), cur, ada, geo)
                self.particle_steps += particles.n
            if geo:
                self._k.to_xy(pa, pb, moved, particles.x, particles.y, sph)
            return particles
        for _ in self._fixed_launches(particles, intervals, on_sphere, g, mapping, shift):
            pass
        return particles

    def _advance_backward(self, particles: Particles, t0_s: float, t1_s: float, on_sphere: bool) -> Particles:
        """Drift ``particles`` backward in time, from t0_s down to t1_s < t0_s (fixed-step methods).

        The forward launches' kernel with negative steps: the snapshot intervals (and the wind's pieces)
        in reverse order, each from its end to its start, so the current and the leeway are integrated
        backward along the same linear-in-time interpolation. The random walk keeps its variance
        ``2 K |dt|`` a step: backward in time the spread of possible origins grows as a forward cloud's.
        """
        if self.method == "rk45":
            raise ValueError("backward drift needs a fixed-step method (euler or rk4), not rk45")
        _, g, mapping, shift, intervals = self._plan(t1_s, t0_s)
        for _ in self._fixed_launches(particles, intervals[::-1], on_sphere, g, mapping, shift, backward=True):
            pass
        return particles

    def advance_many(self, sets, t0_s: float, t1_s: float) -> None:
        """Drift several particle sets from t0_s to t1_s, interval by interval: each set as
        :meth:`advance` would (the same launches, bit for bit), but every set takes its launch on a
        snapshot interval before the next interval is read, so a long drift of tracers and targets
        reads each interval once (the cache keeps only the latest few) instead of once per set."""
        sets = [p for p in sets if p.n]
        if (len(sets) < 2 or self.method == "rk45" or t1_s <= t0_s or self.dt_s == 0.0
                or any(p.sphere is not None for p in sets)):
            for p in sets:
                self.advance(p, t0_s, t1_s)
            return
        _, g, mapping, shift, intervals = self._plan(t0_s, t1_s)
        for _ in zip(*[self._fixed_launches(p, intervals, False, g, mapping, shift) for p in sets], strict=True):
            pass

    def _plan(self, t0_s: float, t1_s: float):
        """What the launches of a drift from t0_s to t1_s share: (geo, grid, sphere, shift, intervals).

        ``grid``: the currents' members of the kernels' CURRENTS group but the span; ``sphere``: SPHERE's but
        the map flags (dicts of name -> value)."""
        flow = self.flow
        if not flow.covers(t0_s, t1_s):
            raise ValueError(
                f"the currents cover {flow.start_s:.0f}..{flow.end_s:.0f} s, not {t0_s:.0f}..{t1_s:.0f} s")
        nd = flow.nodes
        geo = int(nd.geo)
        # on the sphere: positions as offsets (rad) from the plane's centre, so that float32 keeps ~0.1 m
        phi0 = _centre_lat(nd) if geo else 0.0
        shift = (float(nd.lam0), phi0) if geo else (0.0, 0.0)
        g = {"a0": float(nd.a0) - shift[0], "b0": float(nd.b0) - shift[1], "ia": float(nd.ia), "ib": float(nd.ib),
             "na": int(nd.na), "nb": int(nd.nb), "bref": phi0, "R": float(nd.radius_m)}
        mapping = {"sp0": float(nd.sp0), "cp0": float(nd.cp0), "phi0": phi0, "R": float(nd.radius_m)}
        steady = flow.times_s.size == 1
        intervals = [(i, a, b, a if steady else float(flow.times_s[i]),
                      0.0 if steady else float(flow.times_s[i + 1] - flow.times_s[i]))
                     for i, a, b in flow.intervals(t0_s, t1_s)]
        return geo, g, mapping, shift, intervals

    def advance_recording(self, particles: Particles, times_s, on_sphere: bool = False):
        """Drift ``particles`` in place through the output times ``times_s`` (s, monotonic), yielding at each.

        Yields ``(k, a, b, state)`` for k = 1 .. len(times_s) - 1, in order: the positions at
        ``times_s[k]`` in the frame :meth:`advance` leaves them in (the sphere offsets of
        ``particles.sphere`` with ``on_sphere`` on the currents' own grid, see :meth:`lonlat_of`;
        plane metres otherwise) and the states. The arrays are the drifter's buffers: read them
        before the next ``next``. The positions are those of one :meth:`advance` call per output
        time, but the fixed-step methods take every output time of a snapshot interval in one launch
        (the kernel writes them, ``record``): at dt = 1 h with hourly outputs a one-step launch per
        output spends as much on reading and writing every particle as on the step.
        """
        times_s = np.asarray(times_s, np.float64)
        backward = times_s.ndim == 1 and times_s.size > 1 and bool(np.all(np.diff(times_s) < -1e-6))
        if times_s.ndim != 1 or (np.any(np.diff(times_s) <= 1e-6) and not backward):
            raise ValueError("times_s must be a 1-d array of strictly increasing (or decreasing) times (s)")
        geo = bool(self.flow.nodes.geo)
        # a backward drift (decreasing times) takes one advance an output
        fused = (not backward and self.method != "rk45" and self.dt_s > 0 and particles.n > 0 and times_s.size > 1
                 and times_s[-1] > times_s[0] and (on_sphere or not geo))
        if not fused:
            for k in range(1, times_s.size):
                self.advance(particles, times_s[k - 1], times_s[k], on_sphere=on_sphere)
                a, b = particles.sphere if particles.sphere is not None else (particles.x, particles.y)
                yield k, a, b, particles.state
            return
        _, g, mapping, shift, intervals = self._plan(times_s[0], times_s[-1])
        rec, last = {}, 0
        for made in self._fixed_launches(particles, intervals, on_sphere, g, mapping, shift, outputs=times_s,
                                         records=rec):
            for j, k in enumerate(made):
                if k != last + 1:  # every output time is the end of a part of some launch
                    raise AssertionError(f"output {last + 1} not recorded (got {k})")
                last = k
                yield k, rec["a"][j], rec["b"][j], rec["s"][j]

    def lonlat_of(self, a, b) -> tuple[np.ndarray, np.ndarray]:
        """(lon, lat) degrees (float64) of sphere offsets ``a, b`` (rad, see :meth:`lonlat`)."""
        nd = self.flow.nodes
        return np.rad2deg(a.astype(np.float64) + float(nd.lam0)), np.rad2deg(b.astype(np.float64) + _centre_lat(nd))

    def _launch_plan(self, launches, outputs=None, most_records: int = 1 << 30, backward: bool = False):
        """Each launch's (i, t_base, span, piece, c, nsteps, dt, records) from the currents-and-wind pieces.

        Without ``outputs`` a piece [c, d] is one launch of ceil((d - c) / dt_s) even steps, no
        records. With them (:meth:`advance_recording`) a piece is cut at the output times inside it,
        every part gets the steps a call of :meth:`advance` over it would take, and the parts whose
        step lengths agree (to 1e-9) run as one launch that records, after each part ending on an
        output time k, (its step count from the launch's start, k); at most ``most_records`` records a
        launch (its buffers' size). ``backward`` (no outputs): each piece runs from d down to c, its
        steps negative.
        """
        plan = []
        for i, t_base, span, piece in launches:
            c, d = piece[3], piece[4]
            if backward:
                m = max(1, int(np.ceil((d - c) / self.dt_s - 1e-9)))
                plan.append((i, t_base, span, piece, d, m, (c - d) / m, []))
                continue
            # output times within a microsecond of a cut are on it (times are float seconds)
            inner = np.empty(0) if outputs is None else outputs[(outputs > c + 1e-6) & (outputs < d - 1e-6)]
            cuts = np.concatenate(([c], inner, [d]))
            cur = None  # [start, nsteps, dt, records]
            for s0, s1 in zip(cuts[:-1], cuts[1:], strict=True):
                m = max(1, int(np.ceil((s1 - s0) / self.dt_s - 1e-9)))
                dt = (s1 - s0) / m
                if cur is None or abs(dt - cur[2]) > 1e-9 * cur[2] or len(cur[3]) >= most_records:
                    if cur is not None:
                        plan.append((i, t_base, span, piece, *cur))
                    cur = [s0, 0, dt, []]
                cur[1] += m
                if outputs is not None:
                    hit = np.flatnonzero(np.abs(outputs - s1) <= 1e-6)
                    if hit.size:
                        cur[3].append((cur[1], int(hit[0])))
            plan.append((i, t_base, span, piece, *cur))
        return plan

    def _fixed_launches(self, particles, intervals, on_sphere, g, mapping, shift, outputs=None, records=None,
                        backward=False):
        """The fixed-step launches of one :meth:`advance`, made one per ``next``.

        With ``outputs`` (s, increasing; :meth:`advance_recording`, positions on the sphere or the
        plane, no mapping) each ``next`` yields the output indices the launch recorded, their
        positions and states in rows of ``records["a"|"b"|"s"]``. ``backward``: ``intervals`` in reverse
        order, each run from its end to its start (:meth:`_advance_backward`).
        """
        flow = self.flow
        geo = int(flow.nodes.geo)
        # the records of one launch held at once: hourly outputs of daily snapshots at dt = 15 min would be 24 rows
        most = max(1, RECORD_BYTES // max(1, particles.n * (2 * particles.x.dtype.itemsize + 1)))
        launches = self._launch_plan([(i, t_base, span, piece) for i, a, b, t_base, span in intervals
                                      for piece in self._pieces(a, b, t_base, backward)], outputs, most, backward)
        record = outputs is not None
        rec_ab, rec_s, rec_at = _NO_REC
        if record:
            width = max(1, max(len(ln[7]) for ln in launches))
            rec_ab = np.empty((2, width, particles.n), particles.x.dtype)
            records.update(a=rec_ab[0], b=rec_ab[1], s=np.empty((width, particles.n), np.int8))
            rec_s, rec_at = records["s"], np.zeros(width, np.int32)
        on_sphere = bool(on_sphere and geo)
        if particles.sphere is not None and not on_sphere:
            raise ValueError("particles on the sphere: advance them with on_sphere=True or read them with lonlat()")
        if record and geo and not on_sphere:
            raise ValueError("records on the currents' own grid need the particles on the sphere (on_sphere=True)")
        pa, pb, moved, carry, trig, left = self._frame(particles, geo, on_sphere, len(launches), mapping)
        carried = trig is not _NO_TRIG
        K = self._K
        aged = int(self.schedule is not None)
        physics = int(self.physics or aged)  # the kernel's wind, walk and jibes compiled in (kernels/drift.py)
        rel = _NO_REL
        if aged:  # ages count from each particle's release; by default the start of its first advance
            if particles.release_s is None:
                particles.release_s = np.full(particles.n, float(launches[0][4]) if launches else 0.0)
            rel = particles.release_s
        for n, (i, t_base, span, (k, wg, has_wind, _, _), c, nsteps, dt, recs) in enumerate(launches):
            wuv = self.wind.interval(k) if has_wind else _NO_WIND  # read here, in order: two at a time
            # per-step jibe probability of a Poisson process of rate -ln(1 - p_hour) per hour
            # (a backward drift's steps are negative: the walk and the jibes take their length)
            jibe_p = float(-np.expm1(np.log1p(-self.jibe_per_hour) * abs(dt) / 3600.0))
            wnd = pack(K.WIND, **{**wg, "a0": wg["a0"] - shift[0], "b0": wg["b0"] - shift[1]}, on=has_wind)
            sph = pack(K.SPHERE, **mapping, map_in=int(geo and n == 0 and not on_sphere),
                       map_out=int(geo and n == len(launches) - 1 and not on_sphere))
            stp = pack(K.STEPS, t_start=c - t_base, dt=dt, nsteps=nsteps, counter=int(particles.steps),
                       sigma_m=0.0 if aged else float(np.sqrt(2.0 * self.diffusivity_m2s * abs(dt))), jibe_p=jibe_p,
                       trig_in=int(carried and (left or n > 0)), trig_out=int(carried), nrec=len(recs),
                       t_field=t_base)
            for j, (step, _) in enumerate(recs):
                rec_at[j] = step
            self._k.advance_fixed(particles.x, particles.y, pa, pb, particles.state, moved, particles.coef,
                                  particles.sign, particles.key, trig, slot_for(flow.interval(i), self._k),
                                  device_array(flow.node_land), wuv, pack(K.CURRENTS, **g, span=span), wnd, sph, stp,
                                  rec_ab, rec_s, rec_at, rel, self._sched, 1 if self.method == "euler" else 4, geo,
                                  carry, int(record), aged, physics)
            particles.steps += nsteps
            self.particle_steps += particles.n * nsteps
            yield [kk for _, kk in recs] if record else n

    def _frame(self, particles, geo, on_sphere, launches, mapping):
        """Where a fixed-step advance of ``launches`` launches keeps its positions and (cos, sin) pair.

        Returns (pa, pb, moved, carry, trig, left): the positions the kernel advances, the states that
        say which particles the launches write back (adrift when the advance began), the carry flag, the
        pair's array and whether an earlier call on the sphere left it there."""
        if on_sphere:
            if particles.sphere is None:  # every particle mapped once, whatever its state (beached ones keep theirs)
                pa, pb = np.empty_like(particles.x), np.empty_like(particles.y)
                self._k.to_lonlat(particles.x, particles.y, np.zeros_like(particles.state), pa, pb,
                                  pack(self._K.SPHERE, **mapping, map_in=0, map_out=0))
                particles.sphere, particles.sphere_trig = (pa, pb), None
            pa, pb = particles.sphere
            moved = particles.state.copy()  # adrift now: written back to pa, pb by every launch
        elif geo and (launches > 1 or backend.current().is_gpu):
            # on a device Taichi copies each array argument to a buffer of its own and back: pa, pb as px, py
            # would be copied back over the positions the launch mapped out
            pa, pb = np.empty_like(particles.x), np.empty_like(particles.y)
            moved = particles.state.copy()  # adrift now: mapped back by the last launch
        else:  # plane positions in place, or one launch that maps in and out itself
            pa, pb, moved = particles.x, particles.y, particles.state
        # float64 runs carry each particle's cos and sin of latitude through a launch's steps, and on the
        # sphere from one launch to the next (kernels/drift.py: turn); float32 ones take them every step
        carry = int(bool(geo) and particles.x.dtype == np.float64)
        trig, left = _NO_TRIG, False  # left: an earlier call on the sphere left the pair
        if carry and on_sphere:
            left = particles.sphere_trig is not None
            if not left:
                particles.sphere_trig = np.empty((2, particles.n))
            trig = particles.sphere_trig
        elif carry and launches > 1:  # from one launch of this call to the next
            trig = np.empty((2, particles.n))
        return pa, pb, moved, carry, trig, left

    def put_on_sphere(self, particles: Particles, lon_deg, lat_deg) -> Particles:
        """Place particles on the sphere at (lon, lat) degrees, for ``advance(..., on_sphere=True)``.

        The offsets from the plane's centre are taken from lon/lat themselves, not from x, y: the
        plane's pyproj definition rounds its centre to 1e-6 degree (up to 5 cm), which a trip through
        x, y would carry into the positions. Returns ``particles``.
        """
        nd = self.flow.nodes
        if not nd.geo:
            raise ValueError("put_on_sphere needs currents on their own lon/lat grid")
        phi0 = _centre_lat(nd)
        lam = np.deg2rad(np.asarray(lon_deg, np.float64)) - float(nd.lam0)
        lam = np.mod(lam + np.pi, 2.0 * np.pi) - np.pi  # the kernels' window about the centre
        dtype = particles.x.dtype
        particles.sphere_trig = None
        particles.sphere = (np.ascontiguousarray(lam, dtype),
                            np.ascontiguousarray(np.deg2rad(np.asarray(lat_deg, np.float64)) - phi0, dtype))
        return particles

    def lonlat(self, particles: Particles) -> tuple[np.ndarray, np.ndarray]:
        """(lon, lat) in degrees (float64) of particles left on the sphere by ``advance(..., on_sphere=True)``.

        The offsets plus the plane's centre: no projection. Longitudes as the kernels keep them, in a
        window about the plane's centre (they may pass 180).
        """
        if particles.sphere is None:
            raise ValueError("particles are on the plane: lonlat() reads those advanced with on_sphere=True")
        return self.lonlat_of(*particles.sphere)

    def _pieces(self, a, b, t_base, backward):
        """:meth:`_wind_pieces`, in reverse order for a backward drift."""
        pieces = self._wind_pieces(a, b, t_base)
        return list(pieces)[::-1] if backward else pieces

    def _wind_pieces(self, a, b, t_base):
        """The pieces of currents interval [a, b] between the wind's times, each with its wind arguments.

        Yields (k, wind grid, has_wind, c, d) for [c, d], k the wind's interval (read by the caller when it
        gets there), the grid the members of the kernels' WIND group but ``on`` (a dict); one piece without
        wind when there is none.
        """
        wind = self.wind
        if wind is None:
            yield -1, {"a0": 0.0, "b0": 0.0, "ia": 1.0, "ib": 1.0, "na": 2, "nb": 2, "span": 0.0, "t_off": 0.0}, 0, a, b
            return
        if not wind.covers(a, b):
            raise ValueError(f"the wind covers {wind.start_s:.0f}..{wind.end_s:.0f} s, not {a:.0f}..{b:.0f} s")
        wn = wind.nodes
        wg = {"a0": float(wn.a0), "b0": float(wn.b0), "ia": float(wn.ia), "ib": float(wn.ib), "na": int(wn.na),
              "nb": int(wn.nb)}
        wsteady = wind.times_s.size == 1
        for k, c, d in wind.intervals(a, b):
            wspan = 0.0 if wsteady else float(wind.times_s[k + 1] - wind.times_s[k])
            t_off = 0.0 if wsteady else float(t_base - wind.times_s[k])
            yield k, {**wg, "span": wspan, "t_off": t_off}, 1, c, d


def _centre_lat(nodes) -> float:
    """phi0, the plane centre's latitude (rad): the origin of the kernels' latitude offsets."""
    return float(np.arctan2(nodes.sp0, nodes.cp0))


_NO_WIND = np.zeros((2, 2, 4), np.float64)
_NO_TRIG = np.zeros((2, 1), np.float64)  # the kernel's trig when nothing is carried
_NO_REL = np.zeros(1, np.float64)  # the kernel's release times and schedule with one K
_NO_SCHED = np.zeros((1, 3), np.float64)
RECORD_BYTES = 64 << 20  # the most a recording launch's rows of positions and states take (bytes)
# the kernel's rec_ab, rec_s, rec_at when not recording
_NO_REC = (np.zeros((2, 1, 1), np.float64), np.zeros((1, 1), np.int8), np.zeros(1, np.int32))


def pack(names, **values) -> np.ndarray:
    """A parameter group of the drift kernels as they take it: the float64 array of ``values`` in the order of
    ``names`` (``kernels/drift.py``: CURRENTS, WIND, SPHERE, STEPS, ADAPTIVE); every member given, no other."""
    if len(values) != len(names) or any(k not in values for k in names):
        raise TypeError(f"a parameter group of {names} got {sorted(values)}")
    return np.array([values[k] for k in names], np.float64)


def leeway_streams(n: int, leeway, rng: np.random.Generator) -> dict:
    """Each particle's leeway coefficients, crosswind side and random-stream key, from one generator.

    ``leeway``: ``draw(n, rng) -> (coef, sign)`` (see ``config.assemble.leeway_drawer``) or None
    (current only). Returns the keyword arguments of :class:`Particles` (``coef``, ``sign``,
    ``key``); drawn from the caller's per-realization stream, so a realization's targets get the
    same coefficients and random walks alone or in a batch.
    """
    coef, sign = leeway(n, rng) if leeway is not None else (np.zeros((n, 5)), np.ones(n, np.int8))
    return {"coef": coef, "sign": sign, "key": rng.integers(0, 2**32, n, dtype=np.uint32)}


def density(particles: Particles, grid, n_total: int | None = None, smooth_cells: float = 0.0,
            land: np.ndarray | None = None) -> np.ndarray:
    """Tracer density p (m-2) on ``grid``: counts / (n_total * cell area).

    Integer counts make it independent of thread order. ``sum(p) * dA`` is the fraction
    of the ``n_total`` tracers inside the grid (mass conservation); optional Gaussian
    smoothing (``smooth_cells`` standard deviations, reflecting edges) keeps that sum.
    ``land`` (grid.ny, grid.nx), nonzero on land: the density is zero there. The smoothing
    then spreads each cell's mass over the sea cells of its kernel only, p = sea * G(p / G(sea))
    (G symmetric, so the sum is kept exactly), which also moves the mass of a tracer that sits
    in a land cell of the grid (at sea by the currents' nodes, the grids differ at a coast) to
    the sea next to it; without smoothing such mass is dropped.
    """
    from tisearch.kernels import drift as k

    counts = device_zeros((grid.ny, grid.nx), np.int32)  # on a device: kept there, read back once
    k.histogram(particles.x, particles.y, particles.state, counts, grid.x0, grid.y0, grid.dx, grid.nx, grid.ny)
    counts = to_host(counts)
    n_total = particles.n if n_total is None else n_total
    p = counts.astype(np.float64) / (max(n_total, 1) * grid.cell_area)
    sea = None if land is None else (np.asarray(land) == 0).astype(np.float64)
    if smooth_cells > 0:
        from scipy.ndimage import gaussian_filter

        def smooth(f):
            return gaussian_filter(f, smooth_cells, mode="reflect", truncate=3.0)

        if sea is None:
            p = smooth(p)
        else:
            g = smooth(sea)
            p = sea * smooth(np.divide(p, g, out=np.zeros_like(p), where=g > 1e-12))
    elif sea is not None:
        p = p * sea
    return p
