"""The planner strategy: tisearch's best plan of each window, flown and judged like the others.

At each window's start it plans on the posterior p exp(-c), c the exposure its own earlier tracks gave the
targets by the detection model, carried by the currents to the window start
(:func:`tisearch.search.planner.searched_survival`, as ``tisearch plan --searched`` weighs tracks flown), with
:func:`tisearch.search.planner.plan_search`: strips of one sweep width over
the densest ground, laid in the window-start (Lagrangian) frame and flown where the flow carries
them by the time the aircraft passes, Dubins turns between tracks, one balanced piece of the
route per aircraft. The aircraft fly the drifted vertices at constant ground speed (the plan's
vertex times are the arc length over the speed, so :meth:`Planned.follow` flies them on time).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from tisearch.search import planner as pl
from tisearch.search.drift import Drifter
from tisearch.search.strategies.base import Context, Step
from tisearch.search.strategies.lawnmowers import Planned

# the flow map of a plan's vertices: RK4 steps (s) through the currents (the targets drift with the
# engine's RK4 at step_s; the flow is smooth over 10 minutes, the two differ by metres)
FLOW_MAP_DT_S = 600.0


def plan_sensors(setup, n: int):
    """The sensors of a setup's first ``n`` aircraft for the expected POS, or None under the paper's law."""
    return None if setup.paper_detection else setup.detection.sensors[:n]


class Planner(Planned):
    """Plan each window with :func:`tisearch.search.planner.plan_search` on the posterior.

    ``last_plan`` keeps the latest :class:`tisearch.search.planner.Plan` (its bound, and the mass its paths
    sweep as its expected POS). ``judged``: True also judges each plan on the window-start tracers with
    the detection model (:func:`tisearch.search.planner.expected_pos`, as the ``plan`` command does), which
    the simulation itself does not need (its cost: benchmarks/speed/bench_planner.py).
    ``drifting_frame``: False flies the label paths as they are, fixed on the ground (a test's
    control: what planning in the drifting frame gains).
    """

    drifting_frame: ClassVar[bool] = True
    judged: ClassVar[bool] = False

    def __init__(self, name: str, ctx: Context):
        super().__init__(name, ctx)
        self.plans_made: list = []
        # what the planner has flown (one realization's: the plan is shared), each aircraft's stretches on
        # station as (xy (K, 2) m, t_s (K,) s): the exposure its next plan's posterior discounts. A smoothed
        # coverage (mDSMC's c) would leave 1/e of the mass inside a lane swept whole, where the sensor leaves
        # almost none, and send the next window back over it.
        self.flown: list[tuple[np.ndarray, np.ndarray]] = []
        self._open: dict[int, tuple[list, list]] = {}
        # the stretches of earlier windows as the currents left them at ``_carried_s`` (pl.carry_tracks): each
        # window carries them on once and adds what was flown since, instead of carrying every day again
        self._carried: list = []
        self._carried_s = 0.0
        self._taken = 0  # how many of ``flown`` are in ``_carried``

    def survival(self, t0_s: float) -> np.ndarray:
        """exp(-c) on the search grid at ``t0_s`` of what the planner has flown (ones before its first track).
        Times never go back: each call carries on from the last."""
        s, g = self.ctx.setup, self.ctx.setup.grid
        self._close_all()
        drifter = Drifter(s.flow, "rk4", FLOW_MAP_DT_S)
        lines = pl.carry_on(self._carried, self._carried_s, t0_s, drifter)
        new = self.flown[self._taken:]
        if new:
            lines += pl.carry_tracks(new, t0_s, drifter)
        self._carried, self._carried_s, self._taken = lines, t0_s, len(self.flown)
        return pl.carried_survival(g.x, g.y, lines, s.radius_m, s.t_detect_s)

    @property
    def last_plan(self):
        return self.plans_made[-1] if self.plans_made else None

    def plan(self, window, view):
        s, g = self.ctx.setup, self.ctx.setup.grid
        survival = self.survival(window.start_s)
        dens = view.density.p * survival
        n = window.aircraft
        speeds = np.asarray(self.agents.speed[0, :n], dtype=np.float64)
        fmap = None
        if self.drifting_frame:
            fmap = pl.flow_map_from_drifter(Drifter(s.flow, "rk4", FLOW_MAP_DT_S), window.start_s, window.duration_s)
        starts, ends = np.zeros(n), np.full(n, window.duration_s)
        if s.aircraft_on_station_s:  # transits from the bases: each aircraft's own time on station
            starts, ends = np.asarray(s.aircraft_on_station_s[:n], float).T
        judge = {}
        if self.judged:
            judge = {"radius_m": s.radius_m, "t_detect_s": s.t_detect_s,
                     "samples": pl.tracer_samples(view.tracers, survival, g), "sensors": plan_sensors(s, n)}
        plan = pl.plan_search(dens, g.x, g.y, speeds, ends - starts, self.ctx.sweep_width_m,
                              flow_map=fmap, starts_s=starts, **judge)
        self.plans_made.append(plan)
        return [a.xy for a in plan.aircraft], {}

    def after_step(self, now: Step) -> None:
        ag = self.agents.first()
        for a in range(ag.active.shape[1]):
            if ag.active[0, a] == 0:
                self._close(a)
                continue
            xy, t = self._open.setdefault(a, ([], []))
            if not t:
                xy.append((float(ag.ax[0, a]), float(ag.ay[0, a])))
                t.append(float(now.t_s))
            xy.append((float(ag.px[0, a]), float(ag.py[0, a])))
            t.append(float(now.t_s + now.dt_s))

    def _close(self, a: int) -> None:
        xy, t = self._open.pop(a, ([], []))
        if len(t) >= 2:
            self.flown.append((np.array(xy), np.array(t)))

    def _close_all(self) -> None:
        for a in list(self._open):
            self._close(a)
