"""A forcing ensemble in the search: tracers and targets shared among the members, each through its own flow."""

from dataclasses import replace

import numpy as np
import pytest

from tisearch.ocean.flow import FlowField
from tisearch.ocean.plane import Grid
from tisearch.search.engine import Simulation
from tisearch.search.forcing import Member
from tisearch.search.prior import apportion

U = 0.2  # m/s: east for the first member, north for the second
WEIGHTS = (0.7, 0.3)


def _uniform(u, v, half_m=800e3):
    g = Grid(-half_m, -half_m, 2 * half_m / 64, 64, 64)
    shape = (2, g.ny, g.nx)
    return FlowField.from_arrays(g, (0.0, 10 * 86400.0), np.full(shape, float(u)), np.full(shape, float(v)))


def _setup(members, diffusivity_m2s=0.0, sigma_m=30e3):
    """Two daily 1 h windows of the idealised Gaussian problem (``sigma_m``), its particles drifted by ``members``."""
    from tisearch.config.idealized import static_setup

    s = static_setup("gaussian", strategies=("lawnmower-hull",), realizations=3, aircraft=1, window_h=1.0, days=2,
                     grid_cells=64, targets=101, tracers=1003, step_s=120.0, sigma_m=sigma_m)
    k = int(np.argmax([m.weight for m in members]))
    return replace(s, flow=members[k].flow, forcing=tuple(members), diffusivity_m2s=diffusivity_m2s)


class _Kept(Simulation):
    """The engine, keeping its batch at the last window's end (the tracers and targets drifted there)."""

    def close_window(self, b, w):
        super().close_window(b, w)
        self.kept = b


@pytest.mark.usefixtures("cpu_f64")
def test_run_drifts_each_share_through_its_member():
    east, north = Member(_uniform(U, 0.0), weight=WEIGHTS[0]), Member(_uniform(0.0, U), weight=WEIGHTS[1])
    s = _setup((east, north))
    sim = _Kept(s)
    sim.run()
    b, t_end = sim.kept, s.windows[-1].end_s
    assert b.tracers.t_s == t_end and b.targets.t_s == t_end
    tr0 = s.initial_tracers_xy
    tg0, _ = sim.initial_targets(np.asarray(s.realizations))
    for p, x0, y0, n, sets in [(b.tracer_particles, tr0[:, 0], tr0[:, 1], s.tracers, 1),
                               (b.target_particles, tg0.x, tg0.y, s.targets, len(s.realizations))]:
        member = sim.members(n, sets)[0]
        counts = apportion(WEIGHTS, n)
        assert np.array_equal(np.bincount(member.reshape(sets, n)[0], minlength=2), counts)  # largest remainder
        assert np.array_equal(np.bincount(member, minlength=2), sets * counts)
        d = np.stack([p.x - x0, p.y - y0], axis=1)
        # every particle moved by exactly its member's u t, so the mean is the share-weighted mean
        expect = np.where(member[:, None] == 0, [U * t_end, 0.0], [0.0, U * t_end])
        assert np.allclose(d, expect, rtol=0, atol=1e-6)
        weighted = (counts[0] * np.array([U, 0.0]) + counts[1] * np.array([0.0, U])) / n * t_end
        assert np.allclose(d.mean(axis=0), weighted, rtol=1e-12, atol=1e-6)


@pytest.mark.usefixtures("cpu_f64")
def test_ensemble_containment_is_larger_than_either_members():
    """Diverging members: the ensemble's 90 % area holds both lobes, each member alone one."""
    from tisearch.search.containment import Cloud

    east, north = Member(_uniform(U, 0.0), weight=1.0), Member(_uniform(0.0, U), weight=1.0)
    areas = {}
    for name, members in [("ensemble", (east, north)), ("east", (east,)), ("north", (north,))]:
        sim = Simulation(_setup(members, diffusivity_m2s=20.0, sigma_m=3e3))
        tr = sim.initial_tracers()
        sim.drift_tracers(tr, 0.0, 86400.0)
        areas[name] = Cloud(np.stack([tr.x, tr.y], axis=1)).area_m2(0.9)
    assert areas["ensemble"] > 1.5 * max(areas["east"], areas["north"]), areas


def _tiny(tmp_path, nc, forcing: str, name="case.toml"):
    from conftest import scenario_text

    path = tmp_path / name
    path.write_text(scenario_text(nc, **{"targets.count": "30", "search.strategies": '["mdsmc", "lawnmower-hull"]'})
                    + forcing)
    return path


ONE = '\n[[forcing]]\nsource = "{nc}"\nweight = 1.0\n'
TWO = ONE + '\n[[forcing]]\nsource = "{nc2}"\nweight = 0.5\nscale = 1.3\noffset_ms = [0.0, 0.1]\n'


def _values(path):
    from conftest import load_nc

    ds = load_nc(path)
    return {k: ds[k].values for k in ds.variables}


@pytest.mark.usefixtures("cpu_env")
def test_one_member_ensemble_is_the_plain_scenario_bit_for_bit(tmp_path, tiny_ocean_nc):
    from tisearch import cli

    plain, one = _tiny(tmp_path, tiny_ocean_nc, "", "plain.toml"), _tiny(tmp_path, tiny_ocean_nc,
                                                                        ONE.format(nc=tiny_ocean_nc), "one.toml")
    for p in (plain, one):
        assert cli.main(["run", str(p), "--out", str(tmp_path / p.stem), "--no-progress"]) == 0
    a, b = _values(tmp_path / "plain" / "results.nc"), _values(tmp_path / "one" / "results.nc")
    assert set(a) == set(b)
    for k in a:
        x, y = a[k], b[k]
        assert x.dtype == y.dtype and x.shape == y.shape, k
        if x.dtype.kind in "mM":
            x, y = x.view("int64"), y.view("int64")
        if x.dtype.kind == "f":
            assert np.array_equal(x.view(f"u{x.itemsize}"), y.view(f"u{y.itemsize}")), k
        else:
            assert np.array_equal(x, y), k


@pytest.mark.usefixtures("cpu_env")
def test_commands_take_an_ensemble(tmp_path, tiny_ocean_nc):
    from conftest import load_nc

    from tisearch import cli

    path = _tiny(tmp_path, tiny_ocean_nc, TWO.format(nc=tiny_ocean_nc, nc2=tiny_ocean_nc))
    assert cli.main(["run", str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert (tmp_path / "run" / "results.nc").exists()
    assert cli.main(["plan", str(path), "--out", str(tmp_path / "plan")]) == 0
    assert any((tmp_path / "plan").iterdir())
    first = _tiny(tmp_path, tiny_ocean_nc, ONE.format(nc=tiny_ocean_nc), "first.toml")
    for p, out in [(path, "drift"), (first, "first")]:
        assert cli.main(["drift", str(p), "--until", "2014-03-10T00:00", "--out", str(tmp_path / out)]) == 0
    a, b = (load_nc(tmp_path / out / "density.nc") for out in ("drift", "first"))
    # the second member's third of the tracers drifts elsewhere (its offset: about 12 km north by then)
    ya = float((a["density"].sum(("time", "x")) * a["y"]).sum() / a["density"].sum())
    yb = float((b["density"].sum(("time", "x")) * b["y"]).sum() / b["density"].sum())
    assert ya - yb > 2e3, (ya, yb)


@pytest.mark.parametrize("change, key", [
    (("weight = 0.5", "weight = 0.0"), "forcing[1].weight"),
    (("weight = 1.0", "weight = -1.0"), "forcing[0].weight"),
    (('weight = 0.5', 'weight = 0.5\nwind = "no-such-wind.nc"'), "forcing[1].wind"),
    (("SOURCE1", "no/such/ocean.nc"), "forcing[1].source"),
])
@pytest.mark.parametrize("command", ["run", "plan", "drift"])
def test_bad_member_is_one_line_exit_2(change, key, command, tmp_path, tiny_ocean_nc, capsys):
    from conftest import check

    text = TWO.format(nc=tiny_ocean_nc, nc2="SOURCE1")
    bad = text.replace(*change, 1).replace("SOURCE1", str(tiny_ocean_nc))
    assert change[0] in text
    path = _tiny(tmp_path, tiny_ocean_nc, bad)
    argv = {"run": ["run", path, "--out", tmp_path / "out", "--no-progress"],
            "plan": ["plan", path, "--out", tmp_path / "out"],
            "drift": ["drift", path, "--until", "2014-03-10T00:00", "--out", tmp_path / "out"]}[command]
    check(capsys, tmp_path, argv, "case.toml", key)
    assert not (tmp_path / "out").exists()


@pytest.mark.usefixtures("cpu_f64")
def test_hypotheses_release_each_share_through_its_member(tmp_path):
    """Before the splash time each cloud drifts from its distress time through its particles' members."""
    from conftest import currents_ds, write_nc

    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.search.forcing import member_of

    times = np.arange(np.datetime64("2014-03-07T00", "ns"), np.datetime64("2014-03-12T03", "ns"),
                      np.timedelta64(3, "h"))
    nc = write_nc(tmp_path / "ocean.nc", currents_ds(times=times))
    datum = ('\n[[hypotheses]]\nkind = "datum"\nlon_deg = 98.0\nlat_deg = -30.7\nerror_km = 5.0\n'
             'time_start = 2014-03-07T12:00:00Z\ntime_end = 2014-03-08T00:00:00Z\n')
    two = f'\n[[forcing]]\nsource = "{nc}"\n\n[[forcing]]\nsource = "{nc}"\noffset_ms = [0.0, 0.1]\n'
    plain, ens = (_tiny(tmp_path, nc, datum + extra, name) for extra, name in [("", "plain.toml"),
                                                                                (two, "two.toml")])
    a, _ = build_setup(load_scenario(str(plain)))
    b, _ = build_setup(load_scenario(str(ens)))
    ta, tb = (s.target_sampler(np.random.default_rng(5), 400)[0] for s in (a, b))
    for xa, xb in [(a.initial_tracers_xy, b.initial_tracers_xy), (ta, tb)]:
        member = member_of([1.0, 1.0], xa.shape[0])
        # no random walk: the first member's share drifts exactly as the plain scenario's particles
        assert np.array_equal(xa[member == 0], xb[member == 0])
        dy = xb[member == 1, 1] - xa[member == 1, 1]
        # the second's moved north by its offset over its time in the water before the splash (0.5 to 12.5 h)
        assert 0.1 * 0.5 * 3600 * 0.5 < dy.mean() < 0.1 * 12.5 * 3600 * 1.2, dy.mean()


def test_report_names_every_member_of_the_ensemble():
    """report.md's currents line of a forcing scenario lists each member's source and weight, not one source."""
    import xarray as xr

    from tisearch.outputs.report import _currents_source

    toml = ('[currents]\nsource = "synthetic"\n\n[[forcing]]\nsource = "a.nc"\nweight = 2.0\n\n'
            '[[forcing]]\nsource = "b.nc"\nweight = 0.5\n')
    assert _currents_source(xr.Dataset(attrs={"scenario_toml": toml})) == "a.nc (weight 2); b.nc (weight 0.5)"
    assert _currents_source(xr.Dataset(attrs={"scenario_toml": '[currents]\nsource = "x.nc"\n'})) == "x.nc"
