"""Forcing ensembles: several currents-and-wind sources in one case, each driving its share of the particles.

A scenario's ``[[forcing]]`` tables (:class:`tisearch.config.scenario.ForcingTable`: ``source``, ``wind``,
``weight``, and a perturbation ``scale`` / ``offset_ms`` of the currents) name the members
(:func:`tisearch.config.assemble.forcing_members` opens them); :func:`member_of` apportions a set of particles
(tracers, or one realization's targets) among them by weight, deterministically (largest remainder,
:func:`tisearch.search.prior.apportion`, interleaved along the set), and :class:`EnsembleDrifter` drifts
each member's share through its own flow with its own :class:`tisearch.search.drift.Drifter`. The density
is that of the whole set, the union of the shares, so the members' spread shows in it and in the
containment.

The search (:class:`tisearch.search.engine.Simulation`) drifts its tracers and targets so; what needs one
flow (the aircraft's drifting coverage, the planner's flow map of drift-corrected routes, the land raster)
takes the heaviest member's (:func:`heaviest`).

A particle's random walk depends only on its key and its step counter (:mod:`tisearch.search.drift`),
so a share drifts exactly as it would alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tisearch.ocean.flow import FlowField
from tisearch.search.drift import Drifter, Particles
from tisearch.search.prior import apportion

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def member_of(weights, n: int) -> np.ndarray:
    """Which member drives each of ``n`` particles: (n,) int, shares by weight (largest remainder), interleaved.

    Member k takes ``apportion(weights, n)[k]`` particles: those whose rank in frac(i phi) (i = 1 .. n, phi
    the golden ratio's fraction) falls in its block of ranks. frac(i phi) is equidistributed over any run of
    consecutive i, so every contiguous block of the set (a hypothesis' tracers, an object class within it,
    a prefix of Halton points) is shared by weight too, within a few particles; contiguous shares would
    give a whole hypothesis to one member.

    Parameters
    ----------
    weights : sequence of float
        The members' weights (> 0).
    n : int
        Particles to share.
    """
    w = np.asarray(weights, float)
    if w.ndim != 1 or w.size == 0 or not np.all(w > 0.0):
        raise ValueError(f"weights must be > 0, got {weights!r}")
    n = int(n)
    order = np.argsort(np.mod(np.arange(1, n + 1) * _GOLDEN, 1.0), kind="stable")
    out = np.empty(n, np.int64)
    out[order] = np.repeat(np.arange(w.size), apportion(w, n))
    return out


def heaviest(weights) -> int:
    """The index of the member of largest weight (the first of equals): the ensemble's one flow where one is needed."""
    return int(np.argmax(np.asarray(weights, float)))


@dataclass(frozen=True)
class Member:
    """One forcing: the current, the wind (None: none) and the weight, all flows on one plane and time base."""

    flow: FlowField
    wind: FlowField | None = None
    weight: float = 1.0


def _take(p: Particles, idx: np.ndarray) -> Particles:
    return Particles(p.x[idx], p.y[idx], p.state[idx], p.h[idx], p.coef[idx], p.sign[idx], p.key[idx], p.steps,
                     release_s=None if p.release_s is None else p.release_s[idx])


class EnsembleDrifter:
    """Advance particles, each through its member's flow (one :class:`Drifter` per member).

    Parameters
    ----------
    members : sequence of Member
    method, dt_s, tolerance_m, diffusivity_m2s, jibe_per_hour
        As :class:`tisearch.search.drift.Drifter`, the same for every member.
    """

    def __init__(self, members, method: str = "rk4", dt_s: float = 3600.0, tolerance_m: float = 1.0,
                 diffusivity_m2s: float = 0.0, jibe_per_hour: float = 0.0):
        self.members = tuple(members)
        if not self.members:
            raise ValueError("a forcing ensemble needs at least one member")
        self.drifters = [Drifter(m.flow, method, dt_s, tolerance_m, wind=m.wind, diffusivity_m2s=diffusivity_m2s,
                                 jibe_per_hour=jibe_per_hour) for m in self.members]

    @property
    def weights(self) -> tuple[float, ...]:
        return tuple(m.weight for m in self.members)

    def member_of(self, n: int) -> np.ndarray:
        """The member of each of ``n`` particles (:func:`member_of` on the weights)."""
        return member_of(self.weights, n)

    def advance_all(self, particles: Particles, t0_s: float, t1_s: float) -> Particles:
        """:meth:`advance` of a whole set in its own order (members :meth:`member_of` its size): the
        :class:`Drifter` interface, for a set that is never split (a drift job's tracers)."""
        return self.advance(particles, self.member_of(particles.n), t0_s, t1_s)

    def advance(self, particles: Particles, member: np.ndarray, t0_s: float, t1_s: float) -> Particles:
        """Drift ``particles`` in place from t0_s to t1_s, particle i through member ``member[i]``'s flow.

        Each share is drifted by its member's :meth:`Drifter.advance` and written back; the step counter
        (the random streams') becomes the largest a share reached, so later steps draw fresh numbers.
        """
        member = np.asarray(member)
        if member.shape != (particles.n,):
            raise ValueError(f"member must be ({particles.n},), got {member.shape}")
        if particles.sphere is not None:
            raise ValueError("an ensemble drift takes particles on the plane (sphere is None)")
        steps = particles.steps
        if particles.release_s is None and any(d.schedule is not None for d in self.drifters):
            particles.release_s = np.full(particles.n, float(t0_s))  # as Drifter.advance: ages from here on
        for k, dr in enumerate(self.drifters):
            idx = np.flatnonzero(member == k)
            if idx.size == 0:
                continue
            share = dr.advance(_take(particles, idx), t0_s, t1_s)
            particles.x[idx], particles.y[idx] = share.x, share.y
            particles.state[idx], particles.h[idx], particles.sign[idx] = share.state, share.h, share.sign
            steps = max(steps, share.steps)
        particles.steps = steps
        return particles


def drifter_for(flow: FlowField, members, method: str = "rk4", dt_s: float = 3600.0, tolerance_m: float = 1.0,
                wind: FlowField | None = None, diffusivity_m2s: float = 0.0, jibe_per_hour: float = 0.0):
    """What drifts a whole particle set: ``advance(particles, t0_s, t1_s)``.

    Without ``members`` (a scenario without ``[[forcing]]``) the :class:`Drifter` of ``flow`` and ``wind``;
    with them, :meth:`EnsembleDrifter.advance_all` of an ensemble of the members (``flow`` and ``wind``
    unused), the other arguments as :class:`Drifter`'s.
    """
    kw = {"diffusivity_m2s": diffusivity_m2s, "jibe_per_hour": jibe_per_hour}
    if not members:
        return Drifter(flow, method, dt_s, tolerance_m, wind=wind, **kw)
    return WholeSets(EnsembleDrifter(members, method, dt_s, tolerance_m, **kw))


class WholeSets:
    """An :class:`EnsembleDrifter` behind the :class:`Drifter` interface ``advance(particles, t0_s, t1_s)``,
    every set shared among the members in its own order (:meth:`EnsembleDrifter.advance_all`)."""

    def __init__(self, ensemble: EnsembleDrifter):
        self.ensemble = ensemble

    def advance(self, particles: Particles, t0_s: float, t1_s: float) -> Particles:
        return self.ensemble.advance_all(particles, t0_s, t1_s)
