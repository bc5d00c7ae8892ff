"""Particles released before the splash carry their release times into the search, where a diffusivity
schedule counts their age from (tisearch.search.drift.DiffusivitySchedule)."""

import numpy as np
import pytest


def _scenario(tmp_path, extra=""):
    from conftest import currents_ds, scenario_text, write_nc

    times = np.arange(np.datetime64("2014-03-07T00", "ns"), np.datetime64("2014-03-12T03", "ns"),
                      np.timedelta64(3, "h"))
    nc = write_nc(tmp_path / "ocean.nc", currents_ds(times=times))
    datum = ('\n[[hypotheses]]\nkind = "datum"\nlon_deg = 98.0\nlat_deg = -30.7\nerror_km = 5.0\n'
             'time_start = 2014-03-07T12:00:00Z\ntime_end = 2014-03-08T00:00:00Z\n')
    path = tmp_path / "case.toml"
    path.write_text(scenario_text(nc, **{"targets.count": "40", "search.strategies": '["lawnmower-hull"]'})
                    + extra + datum)
    return path


@pytest.mark.usefixtures("cpu_f64")
def test_release_times_reach_the_engines_particles(tmp_path):
    """The tracers' and targets' release times are their distress times on the drift's step grid, before the
    splash, and the engine's initial particles hold them (not the splash, which would reset their age)."""
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.search.engine import Simulation

    sc = load_scenario(str(_scenario(tmp_path)))
    setup, meta = build_setup(sc)
    step = sc.drift.dt_s
    t0 = (np.datetime64("2014-03-07T12:00") - np.datetime64(meta["t_splash"], "m")) / np.timedelta64(1, "s")
    t1 = (np.datetime64("2014-03-08T00:00") - np.datetime64(meta["t_splash"], "m")) / np.timedelta64(1, "s")
    rel = np.asarray(setup.initial_tracers_release_s)
    assert rel.shape == (sc.drift.tracers,)
    assert np.allclose(rel / step, np.rint(rel / step))  # on the step grid
    # uniform in the window, each rounded to the nearest step (at most half a step outside)
    assert rel.min() >= min(t0, 0.0) - step / 2 and rel.max() <= min(t1, 0.0) + step / 2
    assert np.unique(rel).size > 3
    sim = Simulation(setup)
    tr = sim.initial_tracers()
    assert np.array_equal(tr.release_s, rel)
    reals = setup.realizations[:2]
    targets, _ = sim.initial_targets(reals)
    assert targets.release_s is not None and targets.release_s.shape == (len(reals) * setup.targets,)
    assert targets.release_s.max() <= 0.0 and np.unique(targets.release_s).size > 3


@pytest.mark.usefixtures("cpu_f64")
def test_ensemble_share_keeps_release_times():
    """A forcing ensemble drifts each share with its particles' own release times (their ages)."""
    from tisearch.ocean.flow import FlowField
    from tisearch.ocean.plane import Grid
    from tisearch.search.drift import DiffusivitySchedule, Particles
    from tisearch.search.forcing import EnsembleDrifter, Member

    g = Grid(-500e3, -500e3, 1000e3 / 32, 32, 32)
    still = FlowField.from_arrays(g, (0.0, 4 * 86400.0), np.zeros((2, 32, 32)), np.zeros((2, 32, 32)))
    # K is 0 before an age of 1 day and large after: a particle released a day before the drift walks at once
    sched = DiffusivitySchedule([0.0, 86399.0, 86400.0, 10 * 86400.0], [0.0, 0.0, 500.0, 500.0])
    n = 4000
    p = Particles(np.zeros(n), np.zeros(n), key=np.arange(n, dtype=np.uint32),
                  release_s=np.where(np.arange(n) % 2 == 0, -86400.0, 0.0))
    ens = EnsembleDrifter([Member(still, weight=1.0), Member(still, weight=1.0)], "rk4", 3600.0,
                          diffusivity_m2s=sched)
    ens.advance_all(p, 0.0, 6 * 3600.0)
    old = np.arange(n) % 2 == 0
    assert np.all(p.x[~old] == 0.0) and np.all(p.y[~old] == 0.0)  # age < 1 day throughout: no walk
    var = np.var(np.concatenate([p.x[old], p.y[old]]))
    expected = 2.0 * 500.0 * 6 * 3600.0  # 2 K t per axis
    assert abs(var / expected - 1.0) < 0.1, var / expected
