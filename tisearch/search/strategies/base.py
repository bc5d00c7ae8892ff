"""The strategy protocol: what the engine asks of a search strategy, and what it hands it.

A strategy is a class named in :mod:`.registry` (``impl = "module:Class"``). The engine builds
one per registered name for each batch, ``Class(name, ctx)``, and then, for every window:

1. ``spawn(window, view) -> dict``
   At the window's start (tracers and the strategy's coverage already drifted there). Place the
   window's aircraft: set ``self.agents`` positions ``px, py`` (and ``ax, ay`` = the same),
   headings, and ``active`` (1 for the ``window.aircraft`` first aircraft that fly, else 0).
   ``view`` is a :class:`WindowView` (the density p, the tracers, their hull, the reported area).
   Returns polygons worth keeping in the results file, by key (``{"matched": geometry}``; the
   results file stores ``"matched"``), or ``{}``.
2. ``step(now, view)``, once per search step of the window, in registry order.
   Move the aircraft over ``[now.t_s, now.t_s + now.dt_s]``: on return ``ax, ay`` hold the
   positions at the step's start and ``px, py`` at its end (segments are straight), ``active``
   marks who flew. Deposit the step into the strategy's own coverage, if it keeps one.
   ``now`` is a :class:`Step`, ``view`` a :class:`StepView` (the current density).
3. ``coverages`` (attribute, a tuple of :class:`tisearch.search.coverage.Coverage`)
   The drifting coverages the strategy keeps; the engine drifts their samples with the tracers
   and rebuilds their grids every ``coverage_remap_s`` and at every window start. ``()`` if none.

The engine itself, never the strategy, drifts particles, detects targets on the segments
``a -> p`` of ``agents`` (exposure accrues while a target is within the sensor radius), records
the tracks (``px, py`` of active aircraft, every ``TRACK_EVERY_S``) and, at the window's end,
grounds every aircraft (``active = 0``).

Rules: a strategy reads ``ctx.setup`` but never changes it; randomness comes from
``realization_rng(ctx.setup.seed, r, stream)`` per realization ``r`` of ``ctx.realizations``
(streams 0-2 are the engine's, 100 + day the steered starts), so a realization is the same alone
or in a batch. Per-realization arrays have a leading axis of ``len(ctx.realizations)``.

Adding a strategy: a module with a subclass of :class:`Strategy`, and one line in
:data:`.registry.REGISTRY` (or, for a test, :func:`.registry.registered`). Two family bases
do most of the work: :class:`.steered.Steered` (write ``mismatch(density)`` into ``s_grid``; the
potential, the steering and the coverage are done) and :class:`.lawnmowers.Planned` (write
``plan(window, view) -> (waypoints per aircraft, polygons)``; ``follow`` flies the waypoints at
each aircraft's speed, ``after_step(now)`` is a hook for bookkeeping such as the strategy's own
coverage).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry.base import BaseGeometry

from tisearch.search.arrays import ArrayLayout
from tisearch.search.drift import Particles
from tisearch.search.koopman import KoopmanBalance
from tisearch.search.setup import SimulationSetup, Window


@dataclass
class Agents:
    """The aircraft of one strategy for a batch: arrays (R, A), positions in plane metres.

    ``px, py``: position now (the step's end); ``ax, ay``: position at the step's start;
    ``hx, hy``: unit heading; ``speed``: m/s; ``active``: 1 while flying (int32).
    ``plans``: planned strategies' waypoints per aircraft, (n, 2) arrays (the same in every
    realization).
    """

    px: np.ndarray
    py: np.ndarray
    hx: np.ndarray
    hy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    speed: np.ndarray
    active: np.ndarray
    plans: tuple = ()

    @classmethod
    def grounded(cls, setup: SimulationSetup, n_realizations: int, dtype) -> Agents:
        """``setup.max_aircraft`` aircraft per realization, at the origin, inactive, at their speeds."""
        shape = (n_realizations, setup.max_aircraft)
        speed = np.full(shape, setup.speed_ms, dtype)
        if setup.aircraft_speeds_ms:
            speed[:, :] = np.asarray(setup.aircraft_speeds_ms, dtype)[: shape[1]]
        z = [np.zeros(shape, dtype) for _ in range(6)]
        return cls(px=z[0], py=z[1], hx=z[2], hy=z[3], ax=z[4], ay=z[5], speed=speed,
                   active=np.zeros(shape, np.int32))

    def first(self) -> Agents:
        """A view of realization 0 (planned tracks are the same in every realization)."""
        return Agents(px=self.px[:1], py=self.py[:1], hx=self.hx[:1], hy=self.hy[:1], ax=self.ax[:1],
                      ay=self.ay[:1], speed=self.speed[:1], active=self.active[:1], plans=self.plans)


@dataclass(frozen=True)
class Context:
    """What a strategy may read for a whole batch (built once per :meth:`Simulation.run`).

    setup: the frozen setup; realizations: (R,) realization numbers of the batch; layout: where
    grids live; land: (ny, nx) uint8 land mask of the search grid, in kernel form; capacity:
    coverage samples per realization (aircraft x steps + 1); sweep_width_m: the detection model's
    sweep width (m); timer: ``timer(stage)`` is a context manager adding the time spent to the
    engine's stage timings.
    """

    setup: SimulationSetup
    realizations: np.ndarray
    layout: ArrayLayout
    land: Any
    capacity: int
    sweep_width_m: float
    timer: Callable[[str], AbstractContextManager]

    @property
    def n_realizations(self) -> int:
        return int(self.realizations.size)


@dataclass(frozen=True)
class Density:
    """The target density p at one moment, in the forms the steering kernels read.

    p: (ny, nx) host array (m^-2); p_kernel, lnp, mask: p, ln p (0 where p = 0) and p > 0 as
    uint8, in kernel form (device arrays in the device layout); balance: Koopman's balance
    (eq. 8) on ln p, None when p is 0 everywhere.
    """

    p: np.ndarray
    p_kernel: Any
    lnp: Any
    mask: Any
    balance: KoopmanBalance | None


@dataclass(frozen=True)
class WindowView:
    """What a strategy sees at a window's start: the density, the tracers, hull and reported area."""

    density: Density
    tracers: Particles
    hull: BaseGeometry | None
    reported: BaseGeometry | None


@dataclass(frozen=True)
class Step:
    """One search step: ``t_s`` its start (s since the splash), ``t_rel_s`` the same from the
    window's start, ``dt_s`` its length (s)."""

    t_s: float
    t_rel_s: float
    dt_s: float


@dataclass(frozen=True)
class StepView:
    """What a strategy sees in a step: the current density and tracers."""

    density: Density
    tracers: Particles


class Strategy:
    """Base of the search strategies (see the module docstring for the protocol).

    Subclasses set ``agents`` (by default :meth:`Agents.grounded`) and ``coverages`` and implement
    :meth:`spawn` and :meth:`step`.
    """

    def __init__(self, name: str, ctx: Context):
        self.name, self.ctx = name, ctx
        self.agents = Agents.grounded(ctx.setup, ctx.n_realizations, ctx.layout.dtype)
        self.coverages: tuple = ()

    def spawn(self, window: Window, view: WindowView) -> Mapping[str, BaseGeometry | None]:
        raise NotImplementedError

    def step(self, now: Step, view: StepView) -> None:
        raise NotImplementedError
