"""``tisearch plan`` refuses bad input before writing anything (issue 35 item 8), and a plan folder is
written whole or not at all: one line naming the file, the key and what was expected, exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest

GROUP = """
[[aircraft]]
name = "P-3"
base_lon_deg = 116.015
base_lat_deg = -31.66778
cruise_speed_kmh = 610.0
search_speed_kmh = 380.0
endurance_h = 12.0
window_start_utc = "14:00"
window_end_utc = "15:00"
"""

VISUAL = 'sensor = "visual-table"\nobject_class = "person-in-water"\n'
BAD = [
    ("reserve_h = 12.5", "aircraft[0].reserve_h", "a reserve shorter than the endurance"),
    ("reserve_h = 12.0", "aircraft[0].reserve_h", "a reserve shorter than the endurance"),
    (VISUAL + "altitude_ft = 5000.0\nvisibility_nm = 10.0", "aircraft[0].altitude_ft", "3000"),
    (VISUAL + "altitude_ft = 500.0\nvisibility_nm = 50.0", "aircraft[0].visibility_nm", "30"),
    ('sensor = "radar"', "aircraft[0].sensor", "'inverse-cube'"),
]


def _variant(root: Path, keys: str) -> Path:
    p = root / "bad.toml"
    p.write_text(f'extends = "demo"\nname = "demo-bad"\n\n[search]\naircraft = [1, 1]\n{GROUP}{keys}\n')
    return p


@pytest.mark.parametrize("keys, field, expected", BAD, ids=["reserve-over", "reserve-equal", "altitude",
                                                            "visibility", "sensor"])
def test_a_bad_aircraft_group_stops_plan_before_anything_is_written(tmp_path, capsys, cpu_env, keys, field,
                                                                     expected):
    from conftest import check

    root = tmp_path / "w"
    root.mkdir()
    p = _variant(root, keys)
    check(capsys, root, ["plan", p, "--out", root / "out"], str(p), field, expected)


@pytest.mark.parametrize("value", ["1", "0", "-5"])
def test_fewer_than_two_waypoints_is_refused(tmp_path, capsys, cpu_env, value):
    from conftest import check

    check(capsys, tmp_path, ["plan", "demo", "--out", tmp_path / "out", "--max-waypoints", value], "command line",
          "--max-waypoints", "at least 2")


@pytest.mark.parametrize("argv, field, expected", [
    (["--state", "STATE_FILE"], "--state", "a folder"),
    (["--state", "STATES", "--strategy", "lawnmower"], "--strategy", "planner"),
    (["--state", "STATES", "--day", "2014-01-01"], "--day", "search days"),
], ids=["state-is-a-file", "strategy", "day"])
def test_a_bad_option_with_state_is_refused_before_a_state_is_built(tmp_path, capsys, cpu_env, argv, field,
                                                                     expected):
    """With ``--state`` a bad option still stops plan before anything (a state file included) is written."""
    from conftest import check

    (tmp_path / "state.npz").write_bytes(b"not a folder")
    argv = [str(tmp_path / "state.npz") if a == "STATE_FILE" else str(tmp_path / "states") if a == "STATES" else a
            for a in argv]
    check(capsys, tmp_path, ["plan", "demo", "--out", tmp_path / "out", *argv], "command line", field, expected)


def test_the_route_functions_refuse_fewer_than_two_waypoints():
    import numpy as np

    from tisearch.search import planner as pl

    xy = np.array([[0.0, 0.0], [1e3, 0.0], [1e3, 1e3]])
    for f in (pl.simplify_indices, pl.waypoint_indices):
        with pytest.raises(pl.PlannerInputError, match="at least 2"):
            f(xy, 1)
    with pytest.raises(pl.PlannerInputError, match="at least 2"):
        pl.simplify_fleet([], 1)


@pytest.fixture(scope="module")
def demo_plan(cpu_f32_module):
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs.plan import plan_window

    return plan_window(load_scenario("demo"), log=lambda *a: None)


@pytest.mark.slow
@pytest.mark.parametrize("earlier", [False, True])
def test_an_error_mid_write_leaves_no_folder_and_an_earlier_plan_as_it_was(demo_plan, tmp_path, monkeypatch,
                                                                           earlier):
    from conftest import tree

    from tisearch.jobs.plan import write_plan
    from tisearch.outputs import plan_export as pe

    out = tmp_path / "plan"
    if earlier:
        write_plan(demo_plan, out)
    before = tree(tmp_path)
    written = []

    def failing_gpx(path, *a, **k):  # plan.geojson and plan.kml are written by then
        written.extend(sorted(p.name for p in Path(path).parent.iterdir()))
        raise OSError("disk full")

    monkeypatch.setattr(pe, "write_gpx", failing_gpx)
    with pytest.raises(OSError, match="disk full"):
        write_plan(demo_plan, out)
    assert {"plan.geojson", "plan.kml"} <= set(written)
    assert tree(tmp_path) == before  # no folder (or the earlier plan, byte for byte), no temporary folder left
