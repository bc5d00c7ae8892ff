"""``case new``: flags -> scenario TOML -> load_scenario gives back what was asked; bad flags; case to plan."""

from __future__ import annotations

import shlex
import subprocess
import sys

import numpy as np
import pytest

from tisearch.cli import main
from tisearch.config.scenario import load_scenario
from tisearch.jobs.case import KN_KMH

BASE = ("--datum 106.5,-31.0 --error-nm 5 --from 2014-03-20T02:00 --to 2014-03-20T08:00Z "
        "--search-start 2014-03-20T14:00")
FLEET = ["--aircraft", "2 x P-8A from 116.015,-31.668", "--aircraft", "1 x P-3 from 115.0,-20.0"]


def _new(tmp_path, extra, fleet=FLEET, name="case.toml"):
    out = tmp_path / name
    rc = main(["case", "new", "--out", str(out), *shlex.split(BASE), *fleet, *extra])
    return rc, out


def test_flags_round_trip_through_the_loader(tmp_path):
    rc, out = _new(tmp_path, ["--object", "life-raft-4-14:0.6,person-in-water:0.4", "--days", "3",
                              "--tracers", "800"])
    assert rc == 0
    s = load_scenario(out)
    (h,) = s.hypotheses
    assert (h.kind, h.lon_deg, h.lat_deg, h.error_nm, h.error_km) == ("datum", 106.5, -31.0, 5.0, None)
    assert h.time_start == np.datetime64("2014-03-20T02:00") and h.time_end == np.datetime64("2014-03-20T08:00")
    assert s.splash.time == h.time_end  # the common start is the window's close
    assert h.object.replace(" ", "") == "life-raft-4-14:0.6,person-in-water:0.4"
    assert [(g.name, g.count, g.base_lon_deg, g.base_lat_deg) for g in s.aircraft] == [
        ("P-8A", 2, 116.015, -31.668), ("P-3", 1, 115.0, -20.0)]
    assert s.aircraft[1].cruise_speed_kmh == 610.0 and s.aircraft[1].endurance_h == 12.0
    assert s.search.days == tuple(np.datetime64("2014-03-20") + np.timedelta64(i, "D") for i in range(3))
    assert s.search.aircraft == (3, 3, 3)
    assert (s.search.window_start_utc, s.search.window_end_utc) == ("14:00", "15:00")
    assert s.drift.tracers == 800
    assert all(g.window_start_utc is None for g in s.aircraft)  # on station: endurance less the transits
    assert s.currents.source == "synthetic" and s.wind.source == "synthetic"


def test_simple_fleet_form_and_error_km(tmp_path):
    out = tmp_path / "simple.toml"
    argv = ["case", "new", "--out", str(out), "--datum", "100,-25", "--error-km", "7.5", "--from",
            "2014-03-10T00:00", "--to", "2014-03-10T00:00", "--base", "114.0,-22.0", "--aircraft", "4",
            "--speed-kn", "250", "--endurance-h", "9", "--search-start", "2014-03-11T06:30", "--on-station-h", "2"]
    assert main(argv) == 0
    s = load_scenario(out)
    assert (s.hypotheses[0].error_km, s.hypotheses[0].error_nm) == (7.5, None)
    (g,) = s.aircraft
    assert g.count == 4 and (g.base_lon_deg, g.base_lat_deg) == (114.0, -22.0) and g.endurance_h == 9.0
    assert g.cruise_speed_kmh == pytest.approx(250 * 1.852) == g.search_speed_kmh
    assert KN_KMH == 1.852
    assert (g.window_start_utc, g.window_end_utc) == ("06:30", "08:30")


@pytest.mark.parametrize("extra, fleet, flag", [
    (["--datum", "50,-31"], FLEET, "--datum: expected a point inside the embedded ocean's box lon 85..110"),
    (["--datum", "abc"], FLEET, "--datum: expected LON,LAT"),
    (["--error-km", "3"], FLEET, "--error-nm: expected one of --error-nm or --error-km"),
    (["--to", "2014-03-19T00:00"], FLEET, "--to: expected a time at or after --from"),
    (["--search-start", "2014-03-20T05:00"], FLEET, "--search-start: expected a time after --to"),
    (["--object", "raft:1"], FLEET, "--object: expected a case the scenario accepts"),
    (["--days", "0"], FLEET, "--days: expected a number of search days"),
    (["--search-start", "2014-04-28T14:00", "--days", "3"], FLEET,
     "--days: expected times inside the embedded ocean's span 2014-03-08T00:00:00Z"),
    (["--from", "2014-03-01T00:00"], FLEET, "--from: expected times inside the embedded ocean's span"),
    ([], ["--aircraft", "2 x B747 from 116,-31"], "--aircraft: expected a type among P-8A, P-3"),
    ([], ["--aircraft", "2"], "--aircraft: expected with a bare count N, also --base"),
    (["--cases", "store", "--name", "a b"], FLEET, "--name: expected a case name"),
    (["--on-station-h", "11"], FLEET, "--on-station-h: expected a window that closes before midnight UTC"),
    (["--on-station-h", "9"], FLEET, "--aircraft: expected a case the scenario accepts"),
    ([], ["--aircraft", "1 x P-8A from 100.0,-30.0"], "--aircraft: expected a case the scenario accepts"),
])
def test_bad_flag_is_one_line_exit_2_nothing_written(tmp_path, capsys, extra, fleet, flag):
    rc, out = _new(tmp_path, extra, fleet=fleet)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and f"command line: {flag}" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_a_refused_case_leaves_the_old_file(tmp_path, capsys):
    out = tmp_path / "case.toml"
    out.write_text("kept\n")
    rc, _ = _new(tmp_path, ["--object", "raft:1"])
    assert rc == 2 and out.read_text() == "kept\n" and [p.name for p in tmp_path.iterdir()] == ["case.toml"]


def test_case_added_to_the_web_store(tmp_path):
    from tisearch.web.store import CaseStore

    store = tmp_path / "cases"
    rc, out = _new(tmp_path, ["--name", "yacht-b", "--cases", str(store)])
    assert rc == 0
    (c,) = CaseStore(store).list_cases()
    assert c["name"] == "yacht-b" and CaseStore(store).scenario_path(c["id"]).read_text() == out.read_text()


@pytest.mark.slow
def test_case_new_then_plan_end_to_end(tmp_path):
    """The coordinator's path, timed from ``case new`` to plan.md (goal: under a minute on two cores)."""
    out, plan = tmp_path / "my.toml", tmp_path / "plan"
    new = [sys.executable, "-m", "tisearch", "case", "new", "--out", str(out), *shlex.split(BASE),
           "--object", "life-raft-4-14:0.6,person-in-water:0.4", "--aircraft", "2 x P-8A from 116.015,-31.668"]
    subprocess.run(new, check=True, capture_output=True)
    subprocess.run([sys.executable, "-m", "tisearch", "plan", str(out), "--out", str(plan)], check=True,
                   capture_output=True)
    md = (plan / "plan.md").read_text()
    assert "my" in md and "2014-03-20" in md
