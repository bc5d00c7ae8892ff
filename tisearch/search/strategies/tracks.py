"""Fly given tracks (``tracks:FILE``): an exported plan or flown GPX, judged against drifting targets.

The strategy's name carries the file: ``tracks:plan.geojson`` (any file
:func:`tisearch.search.trackfile.read_tracks` reads). Each track is one aircraft; inside a search
window an aircraft is where its track puts it at that time (linear between timed vertices), and
active only between its first and last time, so the file's own timing is what is judged. Every
track must lie inside the scenario's windows.
"""

from __future__ import annotations

import numpy as np

from tisearch.errors import InputError
from tisearch.search.strategies.base import Context, Step, StepView
from tisearch.search.strategies.lawnmowers import Planned
from tisearch.search.strategies.registry import StrategyInfo
from tisearch.search.trackfile import read_tracks

PREFIX = "tracks:"
_TOL_S = 1.0  # vertex times are exported to the second


def entry(name: str) -> StrategyInfo:
    """The registry entry of ``tracks:FILE`` (the file is read, so a bad one fails here, early)."""
    read_tracks(name[len(PREFIX):])
    return StrategyInfo(name, f"tracks ({name[len(PREFIX):].rsplit('/', 1)[-1]})", "#111111",
                        "tisearch.search.strategies.tracks:Tracks", "planned")


class Tracks(Planned):
    """Fly the tracks of the file named by the strategy's name, on their times."""

    def __init__(self, name: str, ctx: Context):
        super().__init__(name, ctx)
        path = name[len(PREFIX):]
        s = ctx.setup
        if s.flow.t_ref is None:
            raise InputError(path, "time", "a scenario with dated windows (the tracks carry UTC times)")
        t_ref = np.datetime64(s.flow.t_ref, "s")
        self.tracks = []
        for a in read_tracks(path):
            t = (a["time"].astype("datetime64[ms]") - t_ref.astype("datetime64[ms]")).astype(np.int64) / 1000.0
            inside = [w for w in s.windows if w.start_s - _TOL_S <= t[0] and t[-1] <= w.end_s + _TOL_S]
            if not inside:
                span = ", ".join(f"{t_ref + np.timedelta64(int(w.start_s), 's')}Z.."
                                 f"{t_ref + np.timedelta64(int(w.end_s), 's')}Z" for w in s.windows)
                raise InputError(path, f"{a['name']}: time", f"times inside one search window ({span})",
                                 f"{a['time'][0]}Z .. {a['time'][-1]}Z")
            x, y = s.plane.forward(a["lon"], a["lat"])
            self.tracks.append((inside[0].day, np.stack([x, y], axis=1), t))
        self._window = None
        self._mine: list = []

    def plan(self, window, view):
        self._window = window
        self._mine = [(xy, t) for day, xy, t in self.tracks if day == window.day][: self.agents.px.shape[1]]
        return [xy for xy, _ in self._mine], {}

    def step(self, now: Step, view: StepView) -> None:
        with self.ctx.timer("agents"):
            ag = self.agents
            ag.ax[:], ag.ay[:] = ag.px, ag.py
            t = now.t_s + now.dt_s
            for a, (xy, ts) in enumerate(self._mine):
                ag.px[:, a] = np.interp(t, ts, xy[:, 0])
                ag.py[:, a] = np.interp(t, ts, xy[:, 1])
                # flying from its first time to its last; before it waits at its start, inactive
                on = ts[0] - _TOL_S <= t and now.t_s <= ts[-1]
                ag.active[:, a] = 1 if on else 0
                if not on:
                    ag.ax[:, a], ag.ay[:, a] = ag.px[:, a], ag.py[:, a]
