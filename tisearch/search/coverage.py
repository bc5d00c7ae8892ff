"""Drifting coverage c_sigma (paper eq. 2-5): a grid and the Lagrangian samples it is rebuilt from.

Every search step lays one segment per active aircraft into the grid (the line integral of the
RBF footprint, eq. 4) and keeps the segment's two ends as particles. The engine drifts those
particles with the currents (the flow map T of eq. 2) and, every ``coverage.remap_s``, the grid
is rebuilt from them: the footprint moves with the water without the blur a grid remap adds,
and its total, sum(c) dA = N t (eq. 3 and 5), is kept exactly.
"""

from __future__ import annotations

import numpy as np

from tisearch.search.arrays import ArrayLayout
from tisearch.search.drift import ADRIFT, OUTSIDE, Particles
from tisearch.search.sensor import RBF_SUPPORT


class Coverage:
    """The coverage of one strategy, for a batch of realizations.

    Parameters
    ----------
    grid : Grid
        The search grid.
    rate_m2s : float
        Exposure deposited per second by one aircraft at ``nominal_speed_ms`` (m^2/s); an aircraft
        at speed v deposits ``rate * v / nominal_speed`` (the same exposure per metre of track).
    nominal_speed_ms : float
        Speed (m/s) the rate refers to.
    sigma_m : float
        RBF footprint scale (m).
    n_realizations : int
        Rows of the batch (each its own grid and samples).
    capacity : int
        Samples kept per realization: at least aircraft x search steps.
    layout : ArrayLayout
        Where the grid lives.

    Attributes
    ----------
    cov : (R, ny, nx) grid
        c_sigma (exposure, dimensionless).
    deposited : (R,) array
        sum(c) dA per realization (m^2): the coverage spent so far (the first term of eq. 8).
    particles : tuple of Particles
        Segment starts and ends: what the engine drifts.
    t_s : float
        Time (s since the splash) the samples have drifted to (the engine drifts them and sets it).
    """

    def __init__(self, grid, rate_m2s: float, nominal_speed_ms: float, sigma_m: float, n_realizations: int,
                 capacity: int, layout: ArrayLayout):
        self.grid, self.rate, self.nominal_speed_ms, self.sigma_m = grid, rate_m2s, nominal_speed_ms, sigma_m
        self.layout = layout
        from tisearch.kernels import search as ks  # Taichi: imported when a simulation is built, not on import

        self._ks = ks
        nR, cap = n_realizations, capacity
        self.capacity = cap
        self.cov = layout.grid((nR, grid.ny, grid.nx))
        self.deposited = np.zeros(nR, layout.dtype)

        def buf():
            return Particles(np.zeros(nR * cap), np.zeros(nR * cap), np.full(nR * cap, OUTSIDE, np.int8))

        self.starts, self.ends = buf(), buf()
        self.weights = np.zeros((nR, cap), layout.dtype)
        self.count = np.zeros(nR, np.int32)
        self.t_s = 0.0

    @property
    def particles(self) -> tuple[Particles, Particles]:
        return (self.starts, self.ends)

    def host(self) -> np.ndarray:
        """c_sigma as a numpy array (R, ny, nx)."""
        return self.layout.host(self.cov)

    def deposit(self, agents, dt_s: float) -> None:
        """Lay the step's segments (agents' a -> p over ``dt_s`` seconds) and keep them as samples.

        ``agents``: arrays (R, A) ``ax, ay`` (step start), ``px, py`` (step end), ``speed`` (m/s),
        ``active``.
        """
        g, ag = self.grid, agents
        w = np.where(ag.active != 0, self.rate / self.nominal_speed_ms * ag.speed * dt_s, 0.0)
        w = w.astype(self.layout.dtype)
        count = np.full(ag.active.shape[0], ag.active.shape[1], np.int32)
        self._ks.splat_samples(self.cov, ag.ax, ag.ay, ag.px, ag.py, w, count, self.deposited, *g.params(),
                         self.sigma_m, RBF_SUPPORT)
        self._append(ag, w)

    def _append(self, ag, w: np.ndarray) -> None:
        nR, _ = ag.active.shape
        cap = self.capacity
        sx, sy = self.starts.x.reshape(nR, cap), self.starts.y.reshape(nR, cap)
        bx, by = self.ends.x.reshape(nR, cap), self.ends.y.reshape(nR, cap)
        ss, sb = self.starts.state.reshape(nR, cap), self.ends.state.reshape(nR, cap)
        if nR == 1 or (np.all(ag.active == ag.active[:1]) and np.all(self.count == self.count[0])):
            # the usual case: the same aircraft fly in every realization, so all rows append alike
            rows, acts = [slice(None)], [np.flatnonzero(ag.active[0] != 0)]
            n0s = [int(self.count[0])]
        else:
            rows = list(range(nR))
            acts = [np.flatnonzero(ag.active[i] != 0) for i in rows]
            n0s = [int(self.count[i]) for i in rows]
        for i, act, n0 in zip(rows, acts, n0s, strict=True):
            sl = slice(n0, n0 + act.size)
            sx[i, sl], sy[i, sl] = ag.ax[i, act], ag.ay[i, act]
            bx[i, sl], by[i, sl] = ag.px[i, act], ag.py[i, act]
            ss[i, sl] = ADRIFT
            sb[i, sl] = ADRIFT
            self.weights[i, sl] = w[i, act]
            self.count[i] = n0 + act.size

    def rebuild(self) -> None:
        """The grid again from the (drifted) samples, in the order they were laid."""
        g = self.grid
        nR, cap = self.weights.shape
        self.cov.fill(0.0)
        self.deposited[:] = 0.0
        self._ks.splat_samples(self.cov, self.starts.x.reshape(nR, cap), self.starts.y.reshape(nR, cap),
                         self.ends.x.reshape(nR, cap), self.ends.y.reshape(nR, cap), self.weights,
                         self.count, self.deposited, *g.params(), self.sigma_m, RBF_SUPPORT)
