"""The steered strategies: aircraft follow the gradient of a Sobolev potential of a mismatch.

mDSMC (the paper's): mismatch s = max(ln p - alpha - c_sigma, 0) (eq. 9) with alpha from
Koopman's effort balance (eq. 8), potential with beta = -1/2. DSMC (Mathew & Mezic): s = p -
c / (N t) (eq. 11), beta = -3/2. Both: u = sum_k Lambda_k s_k f_k (eq. 12), and each aircraft
flies along grad u at its constant speed. The two differ only in :meth:`Steered.mismatch`.
"""

from __future__ import annotations

import numpy as np

from tisearch.ocean.plane import Grid
from tisearch.search.coverage import Coverage
from tisearch.search.drift import ADRIFT
from tisearch.search.potential import SobolevPotential, sobolev_weights
from tisearch.search.seeding import realization_rng
from tisearch.search.sensor import coverage_rate
from tisearch.search.strategies.base import Context, Density, Step, StepView, Strategy, WindowView

START_STREAM = 100  # realization_rng stream of the day-d starts: START_STREAM + d


class Steered(Strategy):
    """Agents steered by the potential of a mismatch; its settings are ``setup.steering[name]``."""

    def __init__(self, name: str, ctx: Context):
        super().__init__(name, ctx)
        s, g, lay = ctx.setup, ctx.setup.grid, ctx.layout
        self.settings = st = s.steering[name]
        rate = coverage_rate(st.coverage_units, s.radius_m, s.speed_ms, s.t_detect_s, st.sigma_m)
        self.coverage = Coverage(g, rate, s.speed_ms, st.sigma_m, ctx.n_realizations, ctx.capacity, lay)
        self.coverages = (self.coverage,)
        # the potential may be solved on a coarser grid (its low modes: a band limit); the mismatch
        # stays on the search grid, where the 3 km coverage footprints are resolved
        self.coarsen = f = potential_coarsening(g, st.potential_cells)
        if s.use_taichi_dct or lay.device:  # the Taichi DCT takes power-of-two grids: keep f one too
            self.coarsen = f = 1 << int(round(np.log2(f)))
        pg = Grid(g.x0, g.y0, g.dx * f, -(-g.nx // f), -(-g.ny // f))
        weights = sobolev_weights(pg.ny, pg.nx, pg.width, pg.height, st.beta, st.wavenumber_length_m,
                                  dtype=lay.dtype)
        self.potential = SobolevPotential(weights, use_taichi=s.use_taichi_dct or lay.device,
                                          batch=ctx.n_realizations)
        # the mismatch s (eq. 9 or 11) on the search grid; not kept by a strategy that writes its block
        # average straight onto a coarser potential grid (fuses_coarsening)
        fine = f == 1 or not self.fuses_coarsening
        self.s_grid = lay.grid((ctx.n_realizations, g.ny, g.nx)) if fine else None
        # s block-averaged onto the potential's grid (None: that grid is the search grid)
        self.s_coarse = lay.grid((ctx.n_realizations, pg.ny, pg.nx)) if f > 1 else None
        self.u_grid = lay.grid((ctx.n_realizations, pg.ny, pg.nx))  # its potential u (eq. 12)
        self.last_potential_s = -1e300
        from tisearch.kernels import search as ks  # Taichi: imported when a simulation is built

        self._ks = ks

    def spawn(self, window, view: WindowView) -> dict:
        """Aircraft enter at seeded random positions: on adrift tracers ('density') or uniformly."""
        s, g, ag, tr = self.ctx.setup, self.ctx.setup.grid, self.agents, view.tracers
        ag.active[:] = 0
        ag.active[:, : window.aircraft] = 1
        adrift = np.flatnonzero((tr.state == ADRIFT) & (tr.x > g.x0) & (tr.x < g.x0 + g.width)
                                & (tr.y > g.y0) & (tr.y < g.y0 + g.height))
        A = ag.px.shape[1]
        for i, r in enumerate(self.ctx.realizations):
            rng = realization_rng(s.seed, int(r), START_STREAM + window.day)
            if s.agent_start == "uniform" or adrift.size == 0:
                ag.px[i, :] = rng.uniform(g.x0, g.x0 + g.width, A)
                ag.py[i, :] = rng.uniform(g.y0, g.y0 + g.height, A)
            else:
                pick = adrift[rng.integers(0, adrift.size, A)]
                ag.px[i, :] = tr.x[pick]
                ag.py[i, :] = tr.y[pick]
            ang = rng.uniform(0.0, 2.0 * np.pi, A)
            ag.hx[i, :], ag.hy[i, :] = np.cos(ang), np.sin(ang)
        ag.ax[:], ag.ay[:] = ag.px, ag.py
        return {}

    def step(self, now: Step, view: StepView) -> None:
        """Update the potential when due, fly along its gradient, lay the step's coverage."""
        ag, g, timer = self.agents, self.ctx.setup.grid, self.ctx.timer
        if now.t_s - self.last_potential_s >= self.settings.potential_update_s - 1e-6:
            self.update_potential(view.density)
            self.last_potential_s = now.t_s
        with timer("agents"):
            self._ks.steer_agents(self.u_grid, self.ctx.land, ag.px, ag.py, ag.hx, ag.hy, ag.speed, ag.active,
                                  ag.ax, ag.ay, now.dt_s, *g.params(), self.coarsen)
        with timer("splat"):
            self.coverage.deposit(ag, now.dt_s)

    fuses_coarsening = False  # True: potential_source writes s_coarse without the fine s_grid

    def update_potential(self, density: Density) -> None:
        """s from the mismatch of this strategy, then u = its Sobolev potential (eq. 12)."""
        with self.ctx.timer("mismatch"):
            s = self.potential_source(density)
        with self.ctx.timer("dct"):
            if self.ctx.layout.device:
                self.potential(s, out=self.u_grid)  # device to device
            else:
                self.u_grid = self.potential(s)  # a fresh array: no copy into the old one

    def potential_source(self, density: Density):
        """The grid the potential is solved on: the mismatch, block-averaged when the potential's grid is coarser."""
        self.mismatch(density)
        if self.s_coarse is None:
            return self.s_grid
        self._ks.coarsen_mean(self.s_grid, self.s_coarse, self.coarsen)
        return self.s_coarse

    def mismatch(self, density: Density) -> None:
        """Write the mismatch ``s_grid`` (R, ny, nx) of the current density and coverage."""
        raise NotImplementedError


def potential_coarsening(grid: Grid, potential_cells: int) -> int:
    """The whole factor f by which the potential's grid is coarser than the search grid.

    ``potential_cells`` (cells along the long side, 0 = the search grid) is rounded to the nearest
    whole fraction of the search grid's long side; f = 1 keeps the search grid.
    """
    if potential_cells <= 0:
        return 1
    return max(1, int(round(max(grid.nx, grid.ny) / potential_cells)))


class MDSMC(Steered):
    """The paper's mDSMC: eq. 9 with alpha from eq. 8 over the next ``koopman_window_s``."""

    _sea: tuple = (None, None)  # (the density's mask it was made from, that mask as 0/1 floats)

    def mismatch(self, density: Density) -> None:
        cov, ag = self.coverage, self.agents
        nR = self.ctx.n_realizations
        if density.balance is None:
            alpha = np.zeros(nR)
        else:
            # the fleet in aircraft at the nominal speed: the rate scales with each aircraft's speed
            fleet = ((ag.active != 0) * ag.speed).sum(axis=1).astype(np.float64) / self.ctx.setup.speed_ms
            alpha = density.balance.alpha_after(cov.deposited, fleet, cov.rate, self.settings.koopman_window_s)
        alpha = np.ascontiguousarray(alpha, self.ctx.layout.dtype)
        if self.ctx.layout.device:
            self._ks.mdsmc_mismatch(density.lnp, density.mask, alpha, cov.cov, self.s_grid)
            return
        if self._sea[0] is not density.mask:
            self._sea = (density.mask, density.mask.astype(self.ctx.layout.dtype))
        mdsmc_mismatch_host(density.lnp, self._sea[1], alpha, cov.cov, self.s_grid)


def mdsmc_mismatch_host(lnp: np.ndarray, sea: np.ndarray, alpha: np.ndarray, cov: np.ndarray,
                        out: np.ndarray) -> None:
    """Eq. 9 on the host, bit for bit the kernel ``mdsmc_mismatch``: s = max(ln p - (alpha + c_sigma), 0) where p > 0.

    ``sea`` is 1 where p > 0 and 0 elsewhere, in the grids' float type; ``lnp`` (ny, nx) is 0 where p = 0,
    ``alpha`` (R,), ``cov`` and ``out`` (R, ny, nx), all dimensionless. numpy's vectorised passes over one
    realization at a time (its grid stays in the cache) take about 0.6 of the Taichi kernel's time
    on the CPU (benchmarks/bench_search_step.py); the sum is grouped as the kernel's compiled code groups
    it, so the two give the same bits (tests/test_search.py).
    """
    for r in range(out.shape[0]):
        o = out[r]
        np.add(cov[r], alpha[r], out=o)
        np.subtract(lnp, o, out=o)
        np.maximum(o, 0.0, out=o)
        np.multiply(o, sea, out=o)


class DSMC(Steered):
    """Mathew & Mezic's DSMC: eq. 11, the coverage normalised to unit integral."""

    fuses_coarsening = True

    def _inv_total(self) -> np.ndarray:
        """1 / (N t) per realization (m^-2), the coverage's normalisation; 0 before any is laid."""
        tot = self.coverage.deposited.astype(np.float64)
        inv = np.where(tot > 0, 1.0 / np.where(tot > 0, tot, 1.0), 0.0)
        return np.ascontiguousarray(inv, self.ctx.layout.dtype)

    def mismatch(self, density: Density) -> None:
        self._ks.dsmc_mismatch(density.p_kernel, self.coverage.cov, self._inv_total(), self.s_grid)

    def potential_source(self, density: Density):
        """Eq. 11 block-averaged straight onto the coarser potential grid (one pass), else the fine mismatch."""
        if self.s_coarse is None:
            return super().potential_source(density)
        self._ks.dsmc_mismatch_coarse(density.p_kernel, self.coverage.cov, self._inv_total(), self.s_coarse,
                                      self.coarsen)
        return self.s_coarse
