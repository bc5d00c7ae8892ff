"""Drift: advect particles through a :class:`FlowField` with Taichi kernels.

The launcher walks the snapshot intervals of the field, holding two snapshots at a
time, and hands each interval to one kernel launch (Euler, RK4 or adaptive RK45).
Steps never straddle a snapshot time: the step is shortened to divide each interval
exactly, so the linear-in-time interpolation is exact within a step's stages.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tisearch import backend
from tisearch.ocean.flow import FlowField

METHODS = ("euler", "rk4", "rk45")
ADRIFT, BEACHED, OUTSIDE = 0, 1, 2


@dataclass
class Particles:
    """Positions (plane metres) and states of a set of particles.

    ``state``: 0 adrift, 1 beached, 2 left the currents grid. ``h`` holds the
    adaptive RK45 step of each particle (s) between calls.
    """

    x: np.ndarray
    y: np.ndarray
    state: np.ndarray = field(default=None)
    h: np.ndarray = field(default=None)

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

    @property
    def n(self) -> int:
        return int(self.x.size)

    def counts(self) -> dict:
        """Numbers of particles adrift, beached and outside."""
        s = self.state
        return {"adrift": int((s == ADRIFT).sum()), "beached": int((s == BEACHED).sum()),
                "outside": int((s == OUTSIDE).sum())}

    def copy(self) -> Particles:
        return Particles(self.x.copy(), self.y.copy(), self.state.copy(), self.h.copy())

    def xy(self) -> np.ndarray:
        return np.stack([self.x, self.y], axis=-1)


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
    """

    def __init__(self, flow: FlowField, method: str = "rk4", dt_s: float = 3600.0, tolerance_m: float = 1.0):
        if method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
        if dt_s < 0:
            raise ValueError("dt_s must not be negative")
        self.flow, self.method, self.dt_s, self.tolerance_m = flow, method, float(dt_s), float(tolerance_m)
        from tisearch.kernels import drift as k

        self._k = k
        self.particle_steps = 0  # particle-steps done (for throughput figures)

    def advance(self, particles: Particles, t0_s: float, t1_s: float) -> Particles:
        """Drift ``particles`` in place from t0_s to t1_s (s in the field's time base) and return them."""
        if t1_s < t0_s:
            raise ValueError("backward drift is not supported: t1_s < t0_s")
        if t1_s == t0_s or self.dt_s == 0.0 or particles.n == 0:
            return particles
        flow = self.flow
        if not flow.covers(t0_s, t1_s):
            raise ValueError(
                f"the currents cover {flow.start_s:.0f}..{flow.end_s:.0f} s, not {t0_s:.0f}..{t1_s:.0f} s")
        g = flow.grid
        steady = flow.times_s.size == 1
        for i, a, b in flow.intervals(t0_s, t1_s):
            uv = flow.interval(i)
            t_base = a if steady else flow.times_s[i]
            span = 0.0 if steady else float(flow.times_s[i + 1] - flow.times_s[i])
            if self.method == "rk45":
                self._k.advance_rk45(particles.x, particles.y, particles.state, particles.h,
                                     uv, flow.land, g.x0, g.y0, g.dx, g.nx, g.ny,
                                     span, a - t_base, b - t_base, self.dt_s, self.tolerance_m, 100000)
                self.particle_steps += particles.n
            else:
                nsteps = max(1, int(np.ceil((b - a) / self.dt_s - 1e-9)))
                dt = (b - a) / nsteps
                self._k.advance_fixed(particles.x, particles.y, particles.state,
                                      uv, flow.land, g.x0, g.y0, g.dx, g.nx, g.ny,
                                      span, a - t_base, dt, nsteps, 1 if self.method == "euler" else 4)
                self.particle_steps += particles.n * nsteps
        return particles


def density(particles: Particles, grid, n_total: int | None = None, smooth_cells: float = 0.0) -> np.ndarray:
    """Tracer density p (m-2) on ``grid``: counts / (n_total * cell area).

    Integer counts make it independent of thread order. ``sum(p) * dA`` is the fraction
    of the ``n_total`` tracers inside the grid (mass conservation); optional Gaussian
    smoothing (``smooth_cells`` standard deviations, reflecting edges) keeps that sum.
    """
    from tisearch.kernels import drift as k

    counts = np.zeros((grid.ny, grid.nx), np.int32)
    k.histogram(particles.x, particles.y, particles.state, counts, grid.x0, grid.y0, grid.dx, grid.nx, grid.ny)
    n_total = particles.n if n_total is None else n_total
    p = counts.astype(np.float64) / (max(n_total, 1) * grid.cell_area)
    if smooth_cells > 0:
        from scipy.ndimage import gaussian_filter

        p = gaussian_filter(p, smooth_cells, mode="reflect", truncate=3.0)
    return p
