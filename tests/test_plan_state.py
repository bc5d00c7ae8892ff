"""The window's start state kept between plans (`tisearch.jobs.plan_state`): a plan from a kept state is the
fresh plan bit for bit, and an edited scenario, a changed forcing file or a damaged file is never reused."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tisearch.jobs import plan_state as ps

pytestmark = pytest.mark.slow


def _same_plan(a, b) -> None:
    """Two plans equal bit for bit: densities, dense paths, routes and their expected POS."""
    assert a.setup.grid == b.setup.grid
    for k in ("prior_raw", "prior", "after", "land"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.plan.expected_pos == b.plan.expected_pos and a.route_pos == b.route_pos
    assert len(a.routes) == len(b.routes) and a.not_needed == b.not_needed
    for ra, rb, da, db in zip(a.routes, b.routes, a.plan.aircraft, b.plan.aircraft, strict=True):
        assert np.array_equal(ra.xy, rb.xy) and np.array_equal(ra.t_s, rb.t_s)
        assert np.array_equal(da.xy, db.xy) and ra.expected_pos == rb.expected_pos


@pytest.fixture(scope="module")
def demo_days(tmp_path_factory, cpu_f32_module):
    """The demo, its first day's plan written as flown, and a fresh plan of the second day on what it left."""
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import plan_window, write_plan

    sc = load_scenario("demo")
    d1 = tmp_path_factory.mktemp("day1")
    write_plan(plan_window(sc, log=lambda *a: None), d1)
    day2 = str(sc.search.days[1])
    fresh = plan_window(sc, day=day2, searched=[d1 / "plan.gpx"], log=lambda *a: None)
    return sc, day2, d1 / "plan.gpx", fresh


def test_a_plan_from_a_kept_state_is_the_fresh_plan(demo_days, tmp_path):
    from tisearch.jobs.plan import plan_window

    sc, day2, flown, fresh = demo_days
    ps.forget_states()
    state = ps.cached_state(sc, day2, folder=tmp_path)
    assert ps.state_path(tmp_path, sc, day2).exists()
    for _ in range(2):  # the state is not changed by the plan made on it
        _same_plan(plan_window(sc, day=day2, searched=[flown], log=lambda *a: None, state=state), fresh)
    ps.forget_states()
    said = []
    read = ps.cached_state(sc, day2, folder=tmp_path, log=said.append)
    assert read is not state and "read from" in said[0]
    _same_plan(plan_window(sc, day=day2, searched=[flown], log=lambda *a: None, state=read), fresh)


def test_an_edited_scenario_is_not_given_the_old_state(demo_days, tmp_path):
    from tisearch.config import scenario as scn

    sc, day2, _, _ = demo_days
    ps.forget_states()
    kept = ps.cached_state(sc, day2, folder=tmp_path)
    edited = scn.with_overrides(sc, **{"sensor.radius_m": sc.sensor.radius_m + 100.0})
    assert ps.state_key(edited, day2) != kept.key
    assert ps.load_state(ps.state_path(tmp_path, sc, day2), edited, day2) is None
    said = []
    new = ps.cached_state(edited, day2, folder=tmp_path, log=said.append)
    assert "built" in said[0] and new.key == ps.state_key(edited, day2)
    assert ps.state_key(sc, str(sc.search.days[0])) != kept.key  # another day, another state


def test_a_changed_forcing_file_changes_the_key(tmp_path):
    from tisearch.config.scenario import load_scenario

    nc = tmp_path / "currents.nc"
    nc.write_bytes(b"CDF\x01" + bytes(60))
    toml = tmp_path / "case.toml"
    toml.write_text(f'extends = "demo"\n\n[currents]\nsource = "{nc}"\n')
    sc = load_scenario(toml)
    assert (str(nc), 64) in [(p, s) for p, s, _ in ps.forcing_files(sc)]
    key = ps.state_key(sc)
    assert ps.state_key(load_scenario(toml)) == key  # the same files: the same key
    st = os.stat(nc)
    os.utime(nc, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert ps.state_key(sc) != key
    touched = ps.state_key(sc)
    nc.write_bytes(b"CDF\x01" + bytes(61))
    os.utime(nc, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert ps.state_key(sc) not in (key, touched)


def test_a_truncated_state_file_is_rebuilt(demo_days, tmp_path):
    sc, day2, _, fresh = demo_days
    ps.forget_states()
    ps.cached_state(sc, day2, folder=tmp_path)
    path = ps.state_path(tmp_path, sc, day2)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert ps.load_state(path, sc, day2) is None
    ps.forget_states()
    said = []
    st = ps.cached_state(sc, day2, folder=tmp_path, log=said.append)
    assert "built" in said[0]
    assert np.array_equal(st.density, fresh.prior_raw)
    assert ps.load_state(path, sc, day2) is not None  # written again, whole
    path.write_bytes(b"not a state")
    assert ps.load_state(path, sc, day2) is None


def test_plan_state_option_reads_back_the_state_and_writes_the_same_plan(tmp_path, cpu_env, capsys):
    """``tisearch plan --state DIR``: the first plan builds the window's state and keeps it in DIR, the second
    reads it there; both write the plan a plan without ``--state`` writes, byte for byte."""
    from tisearch import cli

    base = ["plan", "demo", "--day", "2014-03-11"]
    assert cli.main(base + ["--out", str(tmp_path / "plain")]) == 0
    said = []
    for k in (1, 2):
        ps.forget_states()  # each command a process of its own: nothing kept in memory between them
        capsys.readouterr()
        assert cli.main(base + ["--out", str(tmp_path / f"kept{k}"), "--state", str(tmp_path / "states")]) == 0
        said.append(capsys.readouterr())
    assert "built" in "".join(said[0]) and "read from window-2014-03-11.npz" in "".join(said[1])
    assert [p.name for p in (tmp_path / "states").iterdir()] == ["window-2014-03-11.npz"]
    for name in ("plan.geojson", "waypoints.csv", "plan.gpx"):
        plain = (tmp_path / "plain" / name).read_bytes()
        assert (tmp_path / "kept1" / name).read_bytes() == plain == (tmp_path / "kept2" / name).read_bytes(), name
