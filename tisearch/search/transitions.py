"""State changes: an object class that becomes another at a time, after a delay or at a rate.

A hypothesis' ``[[hypotheses.transitions]]`` (e.g. a fishing vessel that sinks, leaving 70 % of its
particles as life rafts and 30 % as persons in the water) is a :class:`Rule`. At seeding each particle
of the rule's ``from`` class gets a switch time from its own random-stream key (``Particles.key``,
through a counter-based hash, so it depends on nothing else seeded with it): the same time for all
(``at``), a fixed delay after the hypothesis' window opens (``after``), or an exponential delay from
then (``rate``). A second number of the key picks its new class from the ``to`` mixture, whose
leeway coefficients are drawn then. The drift applies them between steps (:func:`pieces`,
:func:`advance`): a drift is cut at the switch times rounded up to its step grid (multiples of
``dt_s`` from the common start), so a particle takes its new class at the first step boundary at
or after its switch time; at step resolution, not within a step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SCHEDULE_ATTR = "state_changes"  # the Particles attribute :func:`attach` sets
COEF_STREAM = 0x5EED  # the SeedSequence stream of the new classes' coefficients


@dataclass(frozen=True)
class Rule:
    """One state change of one hypothesis, in the drift's units.

    Parameters
    ----------
    source : str
        The leeway class that changes (a class name of :mod:`tisearch.ocean.leeway`).
    targets : tuple of (str, float)
        The classes it becomes and their fractions (summing to 1).
    at_s : float or None
        Every particle switches at this time (s since the common start).
    after_s : float or None
        Every particle switches this long (s) after ``origin_s``.
    rate_per_s : float or None
        Switches at this rate (1/s) from ``origin_s``: exponential delays of mean ``1 / rate_per_s``.
    origin_s : float
        When the clock of ``after_s`` and ``rate_per_s`` starts: the hypothesis' window opens (s since the
        common start).
    """

    source: str
    targets: tuple
    at_s: float | None = None
    after_s: float | None = None
    rate_per_s: float | None = None
    origin_s: float = 0.0

    def __post_init__(self):
        given = [v is not None for v in (self.at_s, self.after_s, self.rate_per_s)]
        if sum(given) != 1:
            raise ValueError("a rule takes exactly one of at_s, after_s, rate_per_s")
        if self.rate_per_s is not None and not self.rate_per_s > 0.0:
            raise ValueError(f"rate_per_s must be > 0, got {self.rate_per_s!r}")
        if self.after_s is not None and not self.after_s >= 0.0:
            raise ValueError(f"after_s must be >= 0, got {self.after_s!r}")

    def switch_times(self, key: np.ndarray, salt: int = 0) -> np.ndarray:
        """Each particle's switch time (s since the common start) from its key (uint32, (n,))."""
        key = np.asarray(key, np.uint32)
        if self.at_s is not None:
            return np.full(key.size, float(self.at_s))
        if self.after_s is not None:
            return np.full(key.size, self.origin_s + float(self.after_s))
        u = key_uniform(key, 2 * salt)
        return self.origin_s - np.log1p(-u) / self.rate_per_s  # inverse CDF of the exponential law

    def new_class(self, key: np.ndarray, salt: int = 0) -> np.ndarray:
        """Index into ``targets`` of each particle's new class, by the fractions, from its key."""
        u = key_uniform(np.asarray(key, np.uint32), 2 * salt + 1)
        edges = np.cumsum([f for _, f in self.targets])
        return np.minimum(np.searchsorted(edges, u, side="right"), len(self.targets) - 1)


def key_uniform(key: np.ndarray, counter: int) -> np.ndarray:
    """A uniform number in [0, 1) per key (uint32, (n,)) and ``counter``: splitmix64 of the pair.

    Counter-based: a particle's number depends on its key and the counter only.
    """
    z = (np.asarray(key, np.uint64) << np.uint64(32)) | np.uint64(int(counter) & 0xFFFFFFFF)
    with np.errstate(over="ignore"):
        z = z + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


@dataclass
class Schedule:
    """The state changes of one particle set: row i of the set switches at ``at_s[i]`` to ``coef[i]``, ``sign[i]``.

    ``at_s`` (n,) s since the common start (inf: never), ``coef`` (n, 5) and ``sign`` (n,) the new class'
    leeway coefficients (``Particles.coef``, ``Particles.sign``), ``done`` (n,) the rows switched.
    """

    at_s: np.ndarray
    coef: np.ndarray
    sign: np.ndarray
    done: np.ndarray

    def take(self, idx) -> Schedule:
        """The rows ``idx`` (indices or a mask) of this schedule, a copy (a share of the set)."""
        return Schedule(self.at_s[idx], self.coef[idx], self.sign[idx], self.done[idx])

    def next_after(self, t_s: float) -> float:
        """The earliest switch still to come after ``t_s`` (s; inf: none)."""
        pending = self.at_s[~self.done]
        later = pending[pending > t_s]
        return float(later.min()) if later.size else np.inf

    def apply(self, particles, t_s: float) -> int:
        """Give the rows whose time has come (``at_s <= t_s``) their new class; returns how many switched now."""
        due = np.flatnonzero(~self.done & (self.at_s <= t_s))
        if due.size:
            particles.coef[due] = self.coef[due]
            particles.sign[due] = self.sign[due]
            self.done[due] = True
        return int(due.size)


def schedule(key: np.ndarray, blocks, draw_class) -> Schedule | None:
    """The :class:`Schedule` of a particle set whose rows come in ``blocks``.

    Parameters
    ----------
    key : (n,) uint32
        The particles' keys (``Particles.key``).
    blocks : sequence of (int, int, tuple of Rule, str)
        (first row, rows, the hypothesis' rules, the rows' class name) covering the set.
    draw_class : callable
        ``draw_class(name)`` -> ``draw(n, rng) -> (coef, sign)`` of a leeway class.

    Returns
    -------
    Schedule or None
        None when no row has a rule.
    """
    key = np.asarray(key, np.uint32)
    n = key.size
    at_s = np.full(n, np.inf)
    coef, sign = np.zeros((n, 5)), np.ones(n, np.int8)
    any_rule = False
    for start, m, rules, name in blocks:
        for r, rule in enumerate(rules):
            if rule.source != name or m == 0:
                continue
            any_rule = True
            rows = np.arange(start, start + m)
            at_s[rows] = rule.switch_times(key[rows], r)
            pick = rule.new_class(key[rows], r)
            for j, (to, _) in enumerate(rule.targets):
                sel = rows[pick == j]
                if sel.size:  # the coefficients from the rows' own keys: the same set, the same numbers
                    rng = np.random.default_rng(np.random.SeedSequence([COEF_STREAM, r, j, *key[sel].tolist()]))
                    coef[sel], sign[sel] = draw_class(to)(sel.size, rng)
    if not any_rule:
        return None
    return Schedule(at_s, coef, sign, np.zeros(n, bool))


def attach(particles, sched: Schedule | None, t_s: float = 0.0):
    """Keep ``sched`` with ``particles`` (for :func:`advance`) and apply what is due by ``t_s``; returns them."""
    if sched is not None:
        if sched.at_s.shape != (particles.n,):
            raise ValueError(f"a schedule of {sched.at_s.size} rows for {particles.n} particles")
        setattr(particles, SCHEDULE_ATTR, sched)
        sched.apply(particles, t_s)
    return particles


def attach_for(particles, leeway, n: int, t_s: float = 0.0):
    """:func:`attach` the state changes of the mixture prior whose ``leeway`` drawer seeded ``particles``
    (``SimulationSetup.leeway``: :meth:`tisearch.search.prior.MixturePrior.leeway`), a set of copies of ``n``
    particles in block order (one per realization); nothing for another drawer or a prior without any.
    Returns ``particles``."""
    prior = getattr(leeway, "__self__", None)  # the bound method's prior
    changes = getattr(prior, "state_changes", None)
    return attach(particles, changes(particles.key, n) if changes is not None else None, t_s)


def schedule_of(particles) -> Schedule | None:
    """The :class:`Schedule` :func:`attach` kept with ``particles`` (None: none)."""
    return getattr(particles, SCHEDULE_ATTR, None)


def cut_times(sets, t0_s: float, t1_s: float, step_s: float) -> list[float]:
    """The times a forward drift of ``sets`` from t0_s to t1_s stops at: each switch time inside, rounded up
    to the step grid (multiples of ``step_s`` from 0), then t1_s."""
    out = set()
    for p in sets:
        s = schedule_of(p)
        if s is None:
            continue
        pending = s.at_s[~s.done]
        inside = pending[(pending > t0_s) & (pending < t1_s)]
        if inside.size:
            grid = np.ceil(inside / step_s) * step_s if step_s > 0 else inside
            out.update(float(t) for t in np.unique(grid) if t0_s < t < t1_s)
    return sorted(out) + [float(t1_s)]


def pieces(sets, t0_s: float, t1_s: float, step_s: float):
    """The pieces ``(a, b)`` a forward drift of ``sets`` from t0_s to t1_s is cut into by their state changes.

    A generator: the caller drifts every set from ``a`` to ``b``, then asks for the next piece, and the rows
    due by ``b`` take their new class in between. Sets without a schedule, or a drift with no switch inside,
    give the one piece (t0_s, t1_s): the caller's drift unchanged, bit for bit. Otherwise the pieces end at
    the switch times rounded up to the step grid (:func:`cut_times`). A backward drift (t1_s < t0_s) is one
    piece and changes no state.
    """
    sets = list(sets)
    if t1_s <= t0_s or not any(schedule_of(p) is not None for p in sets):
        yield float(t0_s), float(t1_s)
        return
    t = float(t0_s)
    for stop in cut_times(sets, t0_s, t1_s, step_s):
        yield t, stop
        for p in sets:
            s = schedule_of(p)
            if s is not None:
                s.apply(p, stop)
        t = stop


def advance(drifter, sets, t0_s: float, t1_s: float) -> None:
    """Drift the particle sets ``sets`` from t0_s to t1_s with ``drifter.advance_many``, their state changes
    applied between the :func:`pieces` (at the drifter's step resolution)."""
    sets = list(sets)
    for a, b in pieces(sets, t0_s, t1_s, drifter.dt_s):
        drifter.advance_many(sets, a, b)
