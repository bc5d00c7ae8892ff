"""Bad input of every incident kind through the CLI: one line naming the file and key, exit 2, nothing written;
and a fetch interrupted by the user (Ctrl-C between chunks): exit 130, the finished chunks kept, no half-written
file, the rerun resumes.

The kinds' other faults (weights, windows, finds' times, transitions) are in test_hypotheses.py,
test_reverse_drift.py and test_transitions.py.
"""

from __future__ import annotations

import pytest
from conftest import check, incident_head

BASE = incident_head() + "\n[[hypotheses]]\n"

DATUM = 'kind = "datum"\nlon_deg = 106.5\nlat_deg = -31.0\n'
BEARING = 'kind = "bearing"\nlon_deg = 106\nlat_deg = -31\nbearing_deg = 40\n'
SIGHTINGS = ('kind = "sightings"\ntime_start = 2014-03-20T01:00:00Z\npolygon = [[106, -31], [107, -31], [107, -30]]\n'
             "[[hypotheses.finds]]\nlat_deg = -30.5\ntime = 2014-03-20T05:00:00Z\nerror_km = 5\n")
TRANSITION = (DATUM + 'error_km = 5.0\nobject = "small-boat"\n[[hypotheses.transitions]]\nfrom_class = "small-boat"\n'
              'to_class = "person-in-water"\n')


@pytest.mark.usefixtures("cpu_env")
@pytest.mark.parametrize("table, field, expected", [
    (DATUM + "error_km = 5.0\nweight = nan", "hypotheses[0].weight", "finite"),
    (DATUM + "error_major_km = 5.0\nerror_minor_km = 6.0", "hypotheses[0].error_minor_km", "no longer than"),
    (DATUM + "error_km = 5.0\nerror_major_km = 5.0\nerror_minor_km = 4.0", "hypotheses[0].error_major_km",
     "not both"),
    ('kind = "line"\npoints = [[106, -31], [105, -95]]\ncross_track_km = 1', "hypotheses[0].points", "latitudes"),
    ('kind = "line"\npoints = [[106, -31], [400, -30]]\ncross_track_km = 1', "hypotheses[0].points", "longitudes"),
    ('kind = "line"\npoints = [[106, -31], [106, -31]]\ncross_track_km = 1', "hypotheses[0].points", "two places"),
    (BEARING + "bearing_error_deg = 95\nrange_max_km = 50", "hypotheses[0].bearing_error_deg", "(0, 90)"),
    (BEARING.replace("-31", "-91") + "bearing_error_deg = 2\nrange_max_km = 50", "hypotheses[0].lat_deg",
     "latitude"),
    (BEARING + "bearing_error_deg = 2\nrange_max_nm = 12000", "hypotheses[0].range_max_nm", "half the globe"),
    ('kind = "area"\npolygon = [[106, -31], [107, -31], [107, -95]]', "hypotheses[0].polygon", "latitudes"),
    ('kind = "area"\npolygon = [[106, -31], [107, -30], [107, -31], [106, -30]]', "hypotheses[0].polygon",
     "not self-intersecting), got Self-intersection"),
    (SIGHTINGS.replace("lat_deg", "lon_deg = 500\nlat_deg"), "hypotheses[0].finds[0].lon_deg", "longitude"),
    (SIGHTINGS, "hypotheses[0].finds[0].lon_deg", "(required)"),
    (SIGHTINGS.replace("lat_deg", "lon_deg = 106.5\nlat_deg").replace("error_km = 5", "error_km = 5\nsize = 3"),
     "hypotheses[0].finds[0].size", "known keys"),
    (TRANSITION + 'at = "tomorrow"', "hypotheses[0].transitions[0].at", "date-time"),
    (TRANSITION.replace('from_class = "small-boat"\n', "") + "after_h = 1", "hypotheses[0].transitions[0].from_class",
     "(required)"),
])
def test_bad_incident_one_line_exit_2_nothing_written(capsys, tmp_path, table, field, expected):
    p = tmp_path / "bad.toml"
    p.write_text(BASE + table + "\n")
    check(capsys, tmp_path, ["run", p, "--out", tmp_path / "out", "--no-progress"], "bad.toml", field, expected)
    assert not (tmp_path / "out").exists()


def test_a_fetch_interrupted_between_chunks_keeps_them_and_resumes(tmp_path, capsys, monkeypatch):
    from test_fetch import ARGS, _hycom_file, _Server

    from tisearch import cli

    out = tmp_path / "hycom.nc"
    s = _Server(_hycom_file(tmp_path / "served.nc"), tmp_path / "serve.log")
    try:
        lines = []

        def interrupt(msg):  # the user's Ctrl-C once the second chunk is in
            lines.append(msg)
            if sum("MB in" in m for m in lines) == 2:
                raise KeyboardInterrupt

        monkeypatch.setattr(cli, "_log", interrupt)
        assert cli.main(["fetch", "hycom", "--url", s.url, *ARGS, "--out", str(out)]) == 130
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "run the same command again" in err, err
        (parts,) = tmp_path.glob(".hycom.nc.parts-*")
        assert len(list(parts.glob("*.nc"))) == 2 and not list(tmp_path.rglob(".*tmp*")) and not out.exists()
        monkeypatch.setattr(cli, "_log", lines.append)
        before = len(s.data_requests())
        assert cli.main(["fetch", "hycom", "--url", s.url, *ARGS, "--out", str(out)]) == 0
        assert len(s.data_requests()) - before == 3 * 2  # the three missing chunks of (u, v) only
    finally:
        s.close()
    assert out.exists() and not list(tmp_path.glob(".hycom.nc.parts-*"))
