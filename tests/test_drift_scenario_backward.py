"""`drift SCENARIO --backward`: a scenario's sightings and debris finds drifted back to a time.

Oracle: origins drifted forward five days without diffusion to where the finds are, then the finds' clouds (of a
1 m error) drifted back by the job, land within 10 m of the origins; two finds of different times join the
backward drift at their own times. Bad input is one line naming the key, exit 2, nothing written.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import check

pytestmark = pytest.mark.usefixtures("cpu_f64")

HEAD = """
name = "finds"
[currents]
source = "synthetic"
[splash]
time = 2014-03-08T00:30:00Z
[drift]
tracers = 200
diffusivity_m2s = 0.0
[search]
days = [2014-03-14]
aircraft = [1]
strategies = ["mdsmc"]
[[hypotheses]]
kind = "sightings"
time_start = 2014-03-08T00:30:00Z
polygon = [[97.0, -31.5], [99.0, -31.5], [99.0, -29.8], [97.0, -29.8]]
candidates = 200
"""

FIND = "[[hypotheses.finds]]\nlon_deg = {lon!r}\nlat_deg = {lat!r}\ntime = {time}\nerror_km = 0.001\n"
ORIGINS = ((98.0, -30.7), (98.3, -30.5))
TIMES = ("2014-03-13T00:30:00Z", "2014-03-12T06:30:00Z")  # five days after splash.time, and 4 days 6 h


def _forward_finds(sc_head):
    """Where each origin (at splash.time) drifts, current only, to its find's time: the finds' (lon, lat)."""
    from tisearch.config.assemble import prepare_drift
    from tisearch.search.drift import Drifter, Particles

    plane, flow, *_ = prepare_drift(sc_head, np.datetime64("2014-03-13T01:00:00", "ns"))
    out = []
    for (lon, lat), t in zip(ORIGINS, TIMES, strict=True):
        x, y = plane.forward(np.array([lon]), np.array([lat]))
        p = Particles(x, y)
        t_s = float((np.datetime64(t[:-1], "ns") - np.datetime64(sc_head.splash.time, "ns")) / np.timedelta64(1, "s"))
        Drifter(flow, "rk4", 3600.0).advance(p, 0.0, t_s)
        lo, la = plane.inverse(p.x, p.y)
        out.append((float(lo[0]), float(la[0])))
    return out


def _scenario(tmp_path, finds, times=TIMES, extra=""):
    text = HEAD + extra + "".join(FIND.format(lon=lo, lat=la, time=t) for (lo, la), t in zip(finds, times,
                                                                                              strict=True))
    p = tmp_path / "finds.toml"
    p.write_text(text)
    return p


def test_forward_then_backward_returns_the_finds_to_their_origins_within_10_m(tmp_path):
    import xarray as xr

    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.drift import drift_scenario_backward

    first = load_scenario(_scenario(tmp_path, ORIGINS))  # the finds' clouds are one plane either way
    finds = _forward_finds(first)
    moved = [np.hypot(a - lo, b - la) * 111e3 for (a, b), (lo, la) in zip(finds, ORIGINS, strict=True)]
    assert min(moved) > 2e4, moved  # they did drift
    sc = load_scenario(_scenario(tmp_path, finds))
    res = drift_scenario_backward(sc, np.datetime64("2014-03-08T00:30:00", "ns"), tmp_path / "out", log=lambda m: None)
    lon, lat = res["lonlat"]
    for j, (lo, la) in enumerate(ORIGINS):  # 100 tracers per find, in the finds' order
        d_m = np.hypot((lon[100 * j:100 * (j + 1)] - lo) * np.cos(np.radians(la)), lat[100 * j:100 * (j + 1)] - la)
        d_m = d_m * np.pi / 180.0 * 6371e3
        print(f"find {j}: back to its origin within {d_m.max():.2f} m")
        assert d_m.max() < 10.0, d_m.max()
    ds = xr.open_dataset(res["density"])
    assert ds.attrs["direction"] == "backward" and ds.attrs["finds"] == 2 and ds.attrs["tracers_adrift"] == 200
    dA = float(ds.x[1] - ds.x[0]) ** 2
    assert float(ds.density.sum()) * dA == pytest.approx(1.0, abs=1e-6)  # every tracer inside the grid
    assert (tmp_path / "out" / "density.png").exists()


@pytest.mark.usefixtures("cpu_env")
@pytest.mark.parametrize("until, extra, field, expected", [
    ("2014-03-12T12:00:00Z", "", "until", "before the earliest find"),
    ("2014-03-08T00:30:00Z", '[drift]\nmethod = "rk45"\n', "drift.method", "euler or rk4"),
])
def test_bad_backward_scenario_drift_one_line_exit_2(capsys, tmp_path, until, extra, field, expected):
    text = HEAD.replace("[drift]\ntracers = 200", "[drift]\ntracers = 200\n" + extra.split("\n", 1)[1]
                        if extra else "[drift]\ntracers = 200")
    p = tmp_path / "finds.toml"
    p.write_text(text + "".join(FIND.format(lon=lo, lat=la, time=t) for (lo, la), t in zip(ORIGINS, TIMES,
                                                                                           strict=True)))
    check(capsys, tmp_path, ["drift", p, "--until", until, "--out", tmp_path / "out", "--backward"],
          "finds.toml" if field != "until" else "--until", field, expected)
    assert not (tmp_path / "out").exists()


@pytest.mark.usefixtures("cpu_env")
def test_a_scenario_without_finds_is_refused(capsys, tmp_path):
    check(capsys, tmp_path, ["drift", "demo", "--until", "2014-03-08T00:00:00Z", "--out", tmp_path / "out",
                             "--backward"], "demo", "hypotheses", "sightings")
