"""Numerical safety: a NaN or infinity in any stage of a search step stops the run, named.

:class:`GuardedSimulation` is the engine with a check after each process of the time loop
(the night's drift, the window's opening, the density update, the targets' drift, each
strategy's step of its aircraft): the velocities the drift loads, the particles' positions, the
density p and the aircraft positions must be finite. The first non-finite value raises :class:`NumericalError` with the
simulated time and the stage, before anything of that batch is kept or written; a second net,
:func:`check_results`, refuses a results Dataset holding an infinity or a NaN where there must
be a number. The checks cost a few ``isfinite`` reductions a step (the grids are small next to
the kernels' work).
"""

from __future__ import annotations

import numpy as np

from tisearch.errors import NumericalError
from tisearch.search.drift import OUTSIDE
from tisearch.search.engine import Simulation


def _host(a) -> np.ndarray:
    """A host copy/view of a numpy array or a Taichi device array."""
    return a.to_numpy() if hasattr(a, "to_numpy") else np.asarray(a)


def _bad(a) -> int:
    a = _host(a)
    return int(a.size - np.count_nonzero(np.isfinite(a))) if a.dtype.kind == "f" else 0


class GuardedSimulation(Simulation):
    """:class:`tisearch.search.engine.Simulation` that checks every stage's state for NaN/inf.

    Parameters
    ----------
    setup : SimulationSetup
    t_ref : numpy.datetime64
        The splash time, so that errors say the simulated date and time.
    """

    def __init__(self, setup, t_ref=None):
        super().__init__(setup)
        self.t_ref = None if t_ref is None else np.datetime64(t_ref, "s")
        # the drift kernels take a particle meeting a NaN velocity out of the drift (as if it
        # left the currents): the NaN would vanish unreported, so each velocity interval is
        # checked as the drift loads it (once per interval: it is cached)
        self._now = (0.0, "drift (to the first window)")  # (time, stage) the loop is in
        flow = setup.flow
        load, checked = flow.interval, set()

        def interval(i):
            uv = load(i)
            if i not in checked:
                n = _bad(uv)
                if n:
                    t_s, stage = self._now
                    self._fail(t_s, stage, f"velocities in the currents' interval {flow.times_s[i]:.0f} .. "
                               f"{flow.times_s[min(i + 1, flow.times_s.size - 1)]:.0f} s", n)
                checked.add(i)
            return uv

        flow.interval = interval

    def _fail(self, t_s: float, stage: str, what: str, n: int):
        when = f"t = {t_s:.0f} s after the splash"
        if self.t_ref is not None:
            when = f"{self.t_ref + np.timedelta64(int(round(t_s)), 's')} UTC ({when})"
        raise NumericalError(when, stage, what, n)

    def _check_particles(self, b, t_s: float, stage: str) -> None:
        for label, p in (("tracer", b.tracer_particles), ("target", b.target_particles)):
            keep = _host(p.state) != OUTSIDE
            n = _bad(_host(p.x)[keep]) + _bad(_host(p.y)[keep])
            if n:
                self._fail(t_s, stage, f"{label} positions", n)

    def _check_density(self, b, t_s: float, stage: str) -> None:
        if b.density is not None and _bad(b.density.p):
            self._fail(t_s, stage, "the density p", _bad(b.density.p))

    # the processes of Simulation.run, each followed by its check
    def night(self, b, w) -> None:
        self._now = (w.start_s, "drift (night)")
        super().night(b, w)
        self._check_particles(b, w.start_s, "drift (night)")

    def open_window(self, b, w) -> None:
        self._now = (w.start_s, "window opening")
        super().open_window(b, w)
        self._check_density(b, w.start_s, "density (window opening)")
        self._now = (w.start_s, "search step")

    def update_density(self, b, now) -> None:
        self._now = (now.t_s, "drift (tracers)")
        super().update_density(b, now)
        self._check_particles(b, now.t_s, "drift (tracers)")
        self._check_density(b, now.t_s, "density")

    def drift_targets(self, b, now):
        self._now = (now.t_s, "drift (targets)")
        out = super().drift_targets(b, now)
        self._check_particles(b, now.t_s, "drift (targets)")
        return out

    def remap_coverage(self, b, now) -> None:
        self._now = (now.t_s, "drift (coverage)")
        super().remap_coverage(b, now)

    def detect(self, b, name: str, move, now) -> None:
        self._now = (now.t_s, f"{name} detection")
        ag = b.strategies[name].agents  # the strategy's step has just moved them
        active = _host(ag.active).astype(bool)
        n = _bad(_host(ag.px)[active]) + _bad(_host(ag.py)[active])
        if n:
            self._fail(now.t_s, f"{name} step (aircraft)", "aircraft positions", n)
        super().detect(b, name, move, now)
        if _bad(b.detections[name].exposure):
            self._fail(now.t_s, f"{name} detection", "target exposure", _bad(b.detections[name].exposure))


#: results variables that are numbers everywhere (NaN elsewhere means "not flying" or "not found")
_FINITE = ("success", "density", "density_day")


def check_results(ds) -> None:
    """Raise :class:`NumericalError` if a results Dataset holds an infinity, or NaN where none may be."""
    for name, var in ds.data_vars.items():
        a = np.asarray(var.values)
        if a.dtype.kind != "f":
            continue
        if np.isinf(a).any():
            raise NumericalError("results", name, "values (infinity found)", int(np.isinf(a).sum()))
        if name in _FINITE and np.isnan(a).any():
            raise NumericalError("results", name, "values (NaN found)", int(np.isnan(a).sum()))
