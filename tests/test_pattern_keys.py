"""A group's own pattern keys (``[[aircraft]] pattern, csp_lon_deg, csp_lat_deg, spacing_nm, orientation_deg,
leg_nm``): loaded, carried to each aircraft's sortie, laid by the pattern strategies, and bad values refused with
one line, exit 2 and nothing written."""

import math

import numpy as np
import pytest

from tisearch.config.fleet import NM_M
from tisearch.search import patterns as pt
from tisearch.search.strategies import patterns as sp

GROUP = """extends = "demo"
name = "demo-groups"

[[aircraft]]
name = "P-8A"
base_lon_deg = 116.015
base_lat_deg = -31.66778
cruise_speed_kmh = 815.0
search_speed_kmh = 380.0
endurance_h = 10.0
count = 3
"""


def _scenario(tmp_path, keys: str):
    p = tmp_path / "s.toml"
    p.write_text(GROUP + keys)
    return p


def test_group_keys_reach_each_aircraft_in_metres(tmp_path):
    from tisearch.config import scenario as scn

    s = scn.load_scenario(str(_scenario(tmp_path, 'pattern = "ts"\nspacing_nm = 1.5\nleg_nm = 20.0\n'
                                                  'orientation_deg = 45.0\ncsp_lon_deg = 98.0\ncsp_lat_deg = -30.6\n')))
    fleet = s.fleet()
    assert len(fleet) == 3 and all(dict(f.pattern)["pattern"] == "ts" for f in fleet)

    class Setup:
        sorties = tuple(fleet)

        class plane:
            @staticmethod
            def forward(lon, lat):
                return (lon - 98.0) * 1e5, (lat + 30.6) * 1e5

    keys = sp.own_keys(Setup, 3)
    assert keys[0]["spacing_m"] == pytest.approx(1.5 * NM_M) and keys[0]["leg_m"] == pytest.approx(20 * NM_M)
    assert keys[0]["orientation_deg"] == 45.0
    np.testing.assert_allclose(keys[0]["csp"], (0.0, 0.0), atol=1e-6)


def _sub():
    return pt.SubArea(0.0, -30e3, 30e3, -10e3, 10e3, (0.0, 0.0), (0.0, 0.0), 8e3,
                      np.array([[0.0, -30e3], [0.0, 30e3]]), 1.0, 1.2e9)


def test_own_spacing_orientation_leg_and_csp_lay_the_pattern():
    w, s, leg = 3000.0, 2000.0, 25e3
    path = sp.in_sub_area("ps", _sub(), 200e3, w, spacing_m=s, orientation_deg=60.0, leg_m=leg, csp=(5e3, 7e3))
    np.testing.assert_allclose(path[0], (5e3, 7e3))  # starts at its CSP
    d = np.diff(path, axis=0)
    lengths = np.hypot(*d.T)
    legs = lengths > 1.5 * s
    np.testing.assert_allclose(lengths[legs][:-1], leg, rtol=1e-9)  # the given leg (the last one cut at the flight)
    bearings = np.degrees(np.arctan2(d[legs, 0], d[legs, 1])) % 180.0
    np.testing.assert_allclose(bearings, 60.0, atol=1e-6)  # on the given bearing
    np.testing.assert_allclose(lengths[~legs][:-1], s, rtol=1e-9)  # S between legs
    assert pt.polyline_length(path) == pytest.approx(200e3)
    # SS from a given CSP: the datum is the CSP, legs S, S, 2S, 2S
    sq = sp.in_sub_area("ss", _sub(), 40e3, w, spacing_m=s, csp=(1e3, -2e3))
    np.testing.assert_allclose(sq[0], (1e3, -2e3))
    k = np.arange(6)
    np.testing.assert_allclose(np.hypot(*np.diff(sq, axis=0).T)[:6], s * (k // 2 + 1), rtol=1e-9)
    assert math.isclose(pt.polyline_length(sq), 40e3)


@pytest.mark.parametrize("keys, field", [
    ("leg_nm = 5000.0\n", "aircraft[0].leg_nm"),
    ("spacing_nm = 0.0\n", "aircraft[0].spacing_nm"),
    ("spacing_nm = -1.0\n", "aircraft[0].spacing_nm"),
    ('pattern = "zz"\n', "aircraft[0].pattern"),
    ("csp_lon_deg = 98.0\n", "aircraft[0].csp_lat_deg"),
    ("orientation_deg = 400.0\n", "aircraft[0].orientation_deg"),
])
def test_bad_group_pattern_keys_one_line_exit_2_nothing_written(tmp_path, capsys, keys, field):
    from tisearch import cli

    out = tmp_path / "o"
    rc = cli.main(["run", str(_scenario(tmp_path, keys)), "--strategies", "patterns-mixed", "--out", str(out),
                   "--no-progress", "--realizations", "1", "--workers", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and field in err[0] and "Traceback" not in err[0], err
    assert not out.exists()


def test_a_given_leg_longer_than_the_time_on_station_is_refused_before_the_run(tmp_path, capsys):
    from tisearch import cli

    out = tmp_path / "o"
    rc = cli.main(["run", "demo", "--strategies", "pattern-ts:leg_m=400000", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "leg_m" in err[0] and "380.0 km" in err[0], err
    assert not out.exists()
