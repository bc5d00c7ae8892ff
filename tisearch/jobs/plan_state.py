"""The start state of a plan's window, kept between the plans of one case.

A plan (:func:`tisearch.jobs.plan.plan_window`) starts from the setup of its window (the currents, the search
grid), the tracers drifted from the splash to the window start, their density and the flow map. Tracks flown
(``--searched``) change none of these: they only weigh the density. `WindowState` holds them as one object;
a plan given one skips their build and makes, bit for bit, the plan it would have made without it.

A state is keyed (`state_key`) by the resolved scenario text, each forcing file's path, size and modification
time, the day, the tisearch version and the compute backend, so an edited case or new currents never reuse a
stale one. The web application's plan jobs keep states in their process (`cached_state`) and in the case's
folder (`save_state`, `load_state`: a NumPy ``.npz`` of plain arrays, written whole or not at all; a file
that is corrupt, of another format or of another key is ignored and rebuilt).
"""

from __future__ import annotations

import glob
import hashlib
import os
import time
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, is_dataclass, replace
from pathlib import Path

import numpy as np

STATE_FORMAT = 1  # the layout of a state file; a file of another is rebuilt
FLOW_DT_S = 600.0  # the flow map's and the posterior's RK4 step (s)
MEMORY_STATES = 4  # states one process keeps (a case's next few days)
PARTICLE_ARRAYS = ("x", "y", "state", "h", "coef", "sign", "key")

_MEMORY: OrderedDict = OrderedDict()  # (folder, day) -> WindowState, the most recently used last


@dataclass(frozen=True)
class WindowState:
    """What a plan of one window starts from, before the tracks flown weigh it.

    Attributes
    ----------
    key : str
        `state_key` of the scenario and day it was built for.
    scenario : Scenario
        The scenario cut to the window planned (`tisearch.jobs.plan.plan_window`'s).
    setup : SimulationSetup
        Its setup on the search grid sized from the tracers.
    t_splash : numpy.datetime64
        The splash time (s): the time base of the setup's seconds.
    tracers : tisearch.search.drift.Particles
        The tracers at the window start (plane m); not changed by a plan.
    density : numpy.ndarray
        (ny, nx) their density on the search grid (m-2).
    land : numpy.ndarray
        (ny, nx) land on the search grid (bool).
    build_s : float
        Seconds its build took (s).
    """

    key: str
    scenario: object
    setup: object
    t_splash: np.datetime64
    tracers: object
    density: np.ndarray
    land: np.ndarray
    build_s: float = 0.0

    @property
    def window(self):
        """The window planned (`tisearch.search.setup.Window`, seconds since the splash)."""
        return self.setup.windows[0]

    def drifter(self):
        """The RK4 drifter of the window's flow that the posterior and the flow map drift with."""
        from tisearch.search.drift import Drifter

        return Drifter(self.setup.flow, "rk4", FLOW_DT_S)

    def flow_map(self):
        """The flow map over the window, from its start (`tisearch.search.planner.flow_map_from_drifter`); a
        fresh one per plan (it keeps the positions it last drifted)."""
        from tisearch.search import planner as pl

        w = self.window
        return pl.flow_map_from_drifter(self.drifter(), w.start_s, w.duration_s)


def _day_of(sc, day) -> str:
    """The planned day as YYYY-MM-DD (None: the scenario's first search day; `InputError` for a day that is
    not one of ``search.days``)."""
    from tisearch.jobs.plan import day_index

    return str(np.datetime64(sc.search.days[day_index(sc, day)], "D"))


def forcing_files(sc) -> list[tuple[str, int, int]]:
    """Every file the scenario's settings name (currents, wind, forcing members, calibration, polygon CSV):
    (absolute path, size in bytes, modification time in ns); a path naming no file is listed with -1, -1."""
    from tisearch.config import scenario as scn
    from tisearch.config.settings import _PathStr, _Source, _specs

    def named(obj) -> list[str]:
        out = []
        for f in _specs(obj):
            kind, v = f.metadata.get("kind"), getattr(obj, f.name)
            if isinstance(kind, (_Source, _PathStr)) and v is not None:
                out += [v] if isinstance(v, str) else list(v)
        return out

    paths = []
    for name in scn._SECTIONS:
        paths += named(getattr(sc, name))
    for table in (sc.reported_areas, sc.aircraft, sc.hypotheses, sc.forcing):
        for item in table:
            if is_dataclass(item):
                paths += named(item)
    out = []
    for p in sorted(set(p for p in paths if p != "synthetic")):
        for f in sorted(glob.glob(p)) if glob.has_magic(p) else [p]:
            try:
                st = os.stat(f)
                out.append((os.path.abspath(f), int(st.st_size), int(st.st_mtime_ns)))
            except OSError:
                out.append((os.path.abspath(f), -1, -1))
    return out


def state_key(sc, day=None) -> str:
    """The key of a window's state: a SHA-256 of what it depends on (hex).

    The resolved scenario text (`tisearch.config.scenario.to_toml`), the forcing files' paths, sizes and
    modification times (`forcing_files`), the day, the tisearch version, the backend (its architecture, device
    and float type: the drift's numbers depend on them) and `STATE_FORMAT`.
    """
    import tisearch
    from tisearch import backend
    from tisearch.config import scenario as scn

    h = hashlib.sha256()
    info = backend.current()
    for part in (scn.to_toml(sc), _day_of(sc, day), repr(forcing_files(sc)), tisearch.__version__,
                 f"{info.arch}|{info.device}|{info.precision}", str(STATE_FORMAT)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def build_state(sc, day=None, key: str | None = None) -> WindowState:
    """The start state of the window of ``day`` (`tisearch.jobs.plan.plan_window`'s first steps): the setup,
    the tracers drifted from the splash to the window start, the search grid sized from them, their density
    and the land on it."""
    from tisearch.config.assemble import build_setup, search_grid_for
    from tisearch.jobs import plan as jp
    from tisearch.search.engine import Simulation

    t0 = time.perf_counter()
    sc1, _ = jp._window_scenario(sc, day)
    setup, meta = build_setup(sc1, strategies=("planner",), grid="provisional" if jp.TRACERS_GRID else None)
    w = setup.windows[0]
    sim = Simulation(setup)
    tracers = sim.initial_tracers()
    sim.drift_tracers(tracers, 0.0, w.start_s)  # a forcing ensemble's members each drift their share
    if jp.TRACERS_GRID:  # the grid build_setup's probe drift would find
        setup = jp._tracers_grid(sc1, sim, tracers) if jp._drift_as_probe(setup, tracers) else \
            replace(setup, grid=search_grid_for(sc1, setup))
        sim = Simulation(setup)
    return WindowState(key=key or state_key(sc, day), scenario=sc1, setup=setup,
                       t_splash=np.datetime64(meta["t_splash"], "s"), tracers=tracers, density=sim._density(tracers).p,
                       land=sim._search_land().astype(bool), build_s=time.perf_counter() - t0)


def state_path(folder, sc, day=None) -> Path:
    """The state file of ``day``'s window in ``folder``."""
    return Path(folder) / f"window-{_day_of(sc, day)}.npz"


def save_state(state: WindowState, path) -> Path:
    """Write ``state``'s arrays to ``path`` (``.npz``), whole or not at all (a temporary file renamed)."""
    g, t = state.setup.grid, state.tracers
    arrays = {"format": np.array(STATE_FORMAT), "key": np.array(state.key),
              "grid_origin": np.array([g.x0, g.y0, g.dx], np.float64), "grid_shape": np.array([g.nx, g.ny]),
              "t_splash": np.array(state.t_splash.astype("datetime64[s]").astype(np.int64)),
              "density": state.density, "land": state.land, "steps": np.array(int(t.steps)),
              **{f"tracers_{a}": getattr(t, a) for a in PARTICLE_ARRAYS}}
    if t.release_s is not None:
        arrays["tracers_release_s"] = t.release_s
    from tisearch.outputs.atomic import atomic_output

    path = Path(path)
    with atomic_output(path, ".npz") as tmp:
        np.savez(tmp, **arrays)
    return path


def load_state(path, sc, day=None, key: str | None = None) -> WindowState | None:
    """The state kept in ``path`` for ``sc`` and ``day``, or None where the file is missing, unreadable, of
    another `STATE_FORMAT` or of another key (a stale state: the case or its forcing changed since).

    The setup is built again on the kept grid (`tisearch.config.assemble.build_setup` skips its probe then:
    the same setup); the tracers, their density and the land are read back as they were written.
    """
    from tisearch.config.assemble import build_setup
    from tisearch.jobs import plan as jp
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import Particles

    key = key or state_key(sc, day)
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["format"]) != STATE_FORMAT or str(z["key"]) != key:
                return None
            kept = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    t0 = time.perf_counter()
    x0, y0, dx = (float(v) for v in kept["grid_origin"])
    nx, ny = (int(v) for v in kept["grid_shape"])
    sc1, _ = jp._window_scenario(sc, day)
    setup, _ = build_setup(sc1, strategies=("planner",), grid=Grid(x0, y0, dx, nx, ny))
    tracers = Particles(*(kept[f"tracers_{a}"] for a in PARTICLE_ARRAYS[:2]),
                        **{a: kept[f"tracers_{a}"] for a in PARTICLE_ARRAYS[2:]}, steps=int(kept["steps"]),
                        release_s=kept.get("tracers_release_s"))
    if tracers.x.dtype != kept["tracers_x"].dtype or kept["density"].shape != (ny, nx):
        return None
    return WindowState(key=key, scenario=sc1, setup=setup,
                       t_splash=np.datetime64(int(kept["t_splash"]), "s"), tracers=tracers,
                       density=kept["density"], land=kept["land"].astype(bool), build_s=time.perf_counter() - t0)


def cached_state(sc, day=None, folder=None, log=None) -> WindowState:
    """The start state of ``day``'s window: the one this process keeps, else the one kept in ``folder``,
    else built (and then kept in both); only a state of the same `state_key` is taken.

    Parameters
    ----------
    sc : Scenario
    day : str, optional
        The search day (YYYY-MM-DD); default the first.
    folder : path, optional
        Where state files are kept (a case's folder); None: this process's memory only.
    log : callable, optional
        Told where the state came from.
    """
    log = log or (lambda m: None)
    key = state_key(sc, day)
    slot = (str(folder), _day_of(sc, day))
    st = _MEMORY.get(slot)
    if st is not None and st.key == key:
        _MEMORY.move_to_end(slot)
        log(f"window state of {slot[1]} kept in memory")
        return st
    path = state_path(folder, sc, day) if folder is not None else None
    st = load_state(path, sc, day, key) if path is not None and path.exists() else None
    if st is not None:
        log(f"window state of {slot[1]} read from {path.name} in {st.build_s:.1f} s")
    else:
        st = build_state(sc, day, key)
        log(f"window state of {slot[1]} built in {st.build_s:.1f} s")
        if path is not None:
            save_state(st, path)
    _MEMORY[slot] = st
    _MEMORY.move_to_end(slot)
    while len(_MEMORY) > MEMORY_STATES:
        _MEMORY.popitem(last=False)
    return st


def forget_states() -> None:
    """Drop the states this process keeps."""
    _MEMORY.clear()
