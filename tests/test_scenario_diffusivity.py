"""A scenario's diffusivity schedule: [drift] diffusivity_schedule and diffusivity_from, and their bad input.

A schedule given in the scenario or read from a calibration file reaches ``DriftConfig.diffusivity`` (what
the drift's Drifters take) with its points; the resolved TOML loads back to the same scenario; a schedule
not ascending in age, a negative K, a missing or schedule-less calibration file, or two diffusivities at
once are refused in one line naming the key, exit 2, nothing written.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import check, scenario_text

pytestmark = pytest.mark.usefixtures("cpu_env")

DAY = 86400.0


def _calibration(path, points):
    from tisearch.jobs.calibrate import write_calibration

    rates = np.full((2, 3), 0.5)
    res = {"fit": {"k_m2s": 900.0, "k_by_horizon_m2s": [500.0, 1500.0], "at_edge": False}, "cases": [10, 10],
           "horizons_days": [1.0, 3.0], "levels": [0.5, 0.9, 0.95], "before_k_m2s": 10.0, "before": rates,
           "after": rates, "schedule": points, "after_schedule": rates}
    return write_calibration(res, path)


def test_schedule_in_the_scenario_reaches_the_drift(tmp_path, tiny_ocean_nc):
    """[drift] diffusivity_schedule: DriftConfig.diffusivity is that schedule, and the resolved TOML loads back
    to the same scenario; without one the diffusivity is diffusivity_m2s."""
    from tisearch.config.scenario import load_scenario, to_toml
    from tisearch.search.drift import DiffusivitySchedule

    p = tmp_path / "s.toml"
    p.write_text(scenario_text(tiny_ocean_nc, **{"drift.diffusivity_schedule": "[[0, 100], [86400, 300.5]]"}))
    sc = load_scenario(p)
    d = sc.drift.diffusivity
    assert isinstance(d, DiffusivitySchedule) and d.points == ((0.0, 100.0), (DAY, 300.5))
    again = tmp_path / "again.toml"
    again.write_text(to_toml(sc))
    assert load_scenario(again).drift == sc.drift
    p.write_text(scenario_text(tiny_ocean_nc, **{"drift.diffusivity_m2s": "25.0"}))
    assert load_scenario(p).drift.diffusivity == 25.0


def test_diffusivity_from_reads_the_calibration_file(tmp_path, tiny_ocean_nc):
    """[drift] diffusivity_from, relative to the scenario: the schedule calibrate --out wrote."""
    from tisearch.config.scenario import load_scenario

    pts = [[0.0, 500.0], [DAY, 500.0], [3 * DAY, 2000.0]]
    _calibration(tmp_path / "cal" / "k.toml", pts)
    p = tmp_path / "s.toml"
    p.write_text(scenario_text(tiny_ocean_nc, **{"drift.diffusivity_from": json.dumps("cal/k.toml")}))
    assert load_scenario(p).drift.diffusivity.points == tuple(map(tuple, pts))


@pytest.mark.parametrize("over,key,expected", [
    ({"drift.diffusivity_schedule": "[[86400, 100], [0, 300]]"}, "drift.diffusivity_schedule", "ascending"),
    ({"drift.diffusivity_schedule": "[[0, 100], [0, 300]]"}, "drift.diffusivity_schedule", "ascending"),
    ({"drift.diffusivity_schedule": "[[0, -5]]"}, "drift.diffusivity_schedule", "K >= 0"),
    ({"drift.diffusivity_schedule": "[[0, 100, 3]]"}, "drift.diffusivity_schedule", "pairs"),
    ({"drift.diffusivity_from": '"absent.toml"'}, "drift.diffusivity_from", "calibration file"),
    ({"drift.diffusivity_m2s": "10.0", "drift.diffusivity_schedule": "[[0, 100]]"}, "drift.diffusivity_schedule",
     "one diffusivity"),
    ({"drift.method": '"rk45"', "drift.diffusivity_schedule": "[[0, 100]]"}, "drift.method", "euler or rk4"),
])
def test_bad_schedules_are_one_line(tmp_path, capsys, tiny_ocean_nc, over, key, expected):
    """Each fault: exit 2, one line naming the scenario file and the key, nothing written."""
    p = tmp_path / "bad.toml"
    p.write_text(scenario_text(tiny_ocean_nc, **over))
    check(capsys, tmp_path, ["run", p, "--out", tmp_path / "out", "--no-progress"], "bad.toml", key, expected)


def test_a_calibration_file_without_a_schedule_is_one_line(tmp_path, capsys, tiny_ocean_nc):
    """A TOML file that calibrate did not write (no [drift] diffusivity_schedule): refused naming the key."""
    (tmp_path / "k.toml").write_text("[drift]\ndiffusivity_m2s = 5.0\n")
    p = tmp_path / "bad.toml"
    p.write_text(scenario_text(tiny_ocean_nc, **{"drift.diffusivity_from": '"k.toml"'}))
    msg = check(capsys, tmp_path, ["show", p], "bad.toml", "drift.diffusivity_from", "calibration file")
    assert "diffusivity_schedule" in msg


def test_a_run_with_a_constant_schedule_is_the_scalar_run_bit_for_bit(tmp_path, tiny_ocean_nc):
    """End to end: the search run's targets, densities and success with diffusivity_schedule = [[0, 50], [1 d, 50]]
    are those of diffusivity_m2s = 50 bit for bit, and a schedule rising to 500 m2/s moves the targets."""
    import xarray as xr

    from tisearch.cli import main

    out = {}
    for name, over in (("scalar", {"drift.diffusivity_m2s": "50.0"}),
                       ("flat", {"drift.diffusivity_schedule": "[[0, 50], [86400, 50]]"}),
                       ("rising", {"drift.diffusivity_schedule": "[[0, 50], [86400, 500]]"})):
        p = tmp_path / f"{name}.toml"
        p.write_text(scenario_text(tiny_ocean_nc, **over))
        assert main(["run", str(p), "--out", str(tmp_path / name), "--no-progress"]) == 0
        with xr.open_dataset(tmp_path / name / "results.nc") as ds:
            out[name] = {v: ds[v].values for v in ("target_x", "target_y", "density", "success")}
    for v, a in out["scalar"].items():
        np.testing.assert_array_equal(out["flat"][v], a, err_msg=v)
    assert not np.array_equal(out["rising"]["target_x"], out["scalar"]["target_x"], equal_nan=True)
