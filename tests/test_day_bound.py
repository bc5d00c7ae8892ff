"""The day's bound on each strategy's own posterior: the densest area of the effort relative to the water
in the drifting frame, of the targets not yet found (search.optimal.day_bounds) or of the tracers weighted by
what the strategy missed (search.optimal.posterior_day_bounds, as `run` stores it; planner.density).

Analytic: a uniform disc of targets gives A_eff / disc area; convergence in the window raises the bound
to the end's; found targets leave it. End to end on demo: no strategy's gain in a window exceeds its
bound beyond its Monte-Carlo error.
"""

import math
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

from tisearch.search import optimal as op
from tisearch.search.planner import density as dn

R_M, W_M = 40e3, 3e3
SPACING = W_M / 8  # a lattice of targets: every whole cell holds 64, so the histogram has no noise


def _disc(scale=1.0):
    """Targets on a square lattice in a disc of radius R_M * scale, off every cell edge; (x, y, disc area)
    where the disc area is the lattice's own (targets x spacing^2)."""
    s = SPACING * scale
    k = np.arange(-int(R_M * scale / s) - 1, int(R_M * scale / s) + 1) + 0.5
    x, y = np.meshgrid(k * s, k * s)
    inside = np.hypot(x, y) <= R_M * scale
    return x[inside], y[inside], inside.sum() * s * s


@pytest.mark.parametrize("share", [0.1, 0.3, 0.6])
def test_uniform_disc_bound_is_the_effort_area_over_the_disc_area(share):
    x, y, disc = _disc()
    assert disc == pytest.approx(math.pi * R_M**2, rel=2e-3)
    area = share * disc
    assert dn.top_area_mass(x, y, 1.0 / x.size, area, W_M) == pytest.approx(share, rel=1e-9)
    assert dn.top_area_mass(x, y, 1.0 / x.size, 2 * disc, W_M) == pytest.approx(1.0, abs=1e-12)


def test_relative_area_adds_the_drift_to_each_aircraft_speed():
    v, D, u, n = 100.0, 3600.0, 0.8, 3
    effort = n * v * D * W_M
    assert dn.relative_area_m2(effort, n * D, W_M, u) == pytest.approx(n * (v + u) * D * W_M, rel=1e-12)
    assert dn.relative_area_m2(effort, n * D, W_M, 0.0) == effort


def test_window_bound_of_a_translated_disc_takes_the_drift_into_the_area():
    """A disc carried 7.2 km east over a 2 h window (1 m/s): the area grows by W x 1 m/s x time on
    station, and the histograms at start and end hold the same mass."""
    x, y, disc = _disc()
    v, D, n = 100.0, 7200.0, 2
    effort = n * v * D * W_M
    got = dn.window_bound((x, y), (x + 7200.0, y), 1.0 / x.size, effort, n * D, W_M, D)
    assert got == pytest.approx(n * (v + 1.0) * D * W_M / disc, rel=1e-9)


def test_converging_targets_take_the_end_of_the_window():
    x, y, disc = _disc()
    xe, ye, _ = _disc(0.5)  # the same targets, the disc shrunk to a quarter of its area
    assert xe.size == x.size
    area, w = 0.05 * disc, 1.0 / x.size
    start = dn.top_area_mass(x, y, w, area, W_M)
    end = dn.top_area_mass(xe, ye, w, area, W_M)
    assert start == pytest.approx(0.05, rel=1e-9) and end == pytest.approx(0.2, rel=1e-9)
    assert dn.drifting_bound((x, y), (xe, ye), w, area, W_M) == end
    assert dn.drifting_bound((xe, ye), (x, y), w, area, W_M) == end


def test_day_bounds_take_only_the_targets_not_yet_found():
    """Two windows, a static disc of targets in 2 realizations; one strategy found the east half's targets
    in window 0, the other none: window 1's bounds are A / disc for both while A fits in the west half,
    and the west half's mass when A exceeds it."""
    x, y, disc = _disc()
    x, y = x[: x.size // 2 * 2], y[: y.size // 2 * 2]
    R, M = 2, x.size // 2
    win = [SimpleNamespace(start_s=0.0, end_s=3600.0), SimpleNamespace(start_s=86400.0, end_s=90000.0)]
    tw = [op.WindowTargets(x, y, x, y, 0.0)] * 2
    east = np.where(x > 0, 1800.0, np.nan).reshape(R, M)
    area = np.array([0.3, 0.3]) * x.size * SPACING**2
    b = op.day_bounds(tw, {"east": east, "none": np.full((R, M), np.nan)}, win, area, W_M)
    assert b["none"] == pytest.approx([0.3, 0.3], rel=1e-9)
    assert b["east"] == pytest.approx([0.3, 0.3], rel=1e-9)  # found in window 0: still there at its start
    big = np.array([0.8, 0.8]) * disc
    b = op.day_bounds(tw, {"east": east}, win, big, W_M)
    assert b["east"][1] == pytest.approx(np.mean(x <= 0), abs=1e-12)  # every target left fits


@pytest.mark.slow
def test_no_strategy_exceeds_its_day_bound_on_demo(tmp_path):
    """planner, lawnmower-matched, a plan's tracks and mdsmc on demo: each day's mean gain over the
    strategy's own bound is at most 1 plus two standard errors."""
    env = {**os.environ, "TISEARCH_BACKEND": "cpu", "TISEARCH_QUIET": "1"}
    subprocess.run([sys.executable, "-m", "tisearch", "plan", "demo", "--out", str(tmp_path / "plan")], check=True,
                   env=env, capture_output=True)
    tracks = f"tracks:{tmp_path / 'plan' / 'plan.geojson'}"
    subprocess.run([sys.executable, "-m", "tisearch", "run", "demo", "--realizations", "4", "--no-progress",
                    "--optimum", "--strategies", f"planner,lawnmower-matched,{tracks},mdsmc",
                    "--out", str(tmp_path / "run")],
                   check=True, env=env, capture_output=True)
    from tisearch.outputs import report

    with xr.open_dataset(tmp_path / "run" / "results.nc") as ds:
        rows = report.bound_fractions(ds)
        assert [r["strategy"] for r in rows] == ["planner", "lawnmower-matched", tracks, "mdsmc"]
        for r in rows:
            assert np.all(np.isfinite(r["bound"])) and np.all(r["bound"] <= 1.0 + 1e-12)
            assert np.all(r["mean"] <= 1.0 + 2.0 * np.nan_to_num(r["sem"]) + 1e-9), r["strategy"]
        # the bound moves with the strategy: what each leaves after day 1 differs
        after = [r["bound"][1] for r in rows]
        found = [report.window_success(ds, r["strategy"])[:, 0].mean() for r in rows]
        assert np.all(np.asarray(after) <= 1.0 - np.asarray(found) + 1e-6)  # success is float32


def test_posterior_bound_of_a_half_searched_disc_is_the_area_over_the_half():
    """Tracers on a uniform disc whose east half was swept (survival 0): the normalised posterior is the west
    half, so an effort area of a fifth of the disc finds at most 0.4 of what is left; past the half, all."""
    x, y, disc = _disc()
    surv = np.stack([np.ones(x.size), np.where(x > 0, 0.0, 1.0)])
    post = op.TracerPosterior(np.stack([x, x]), np.stack([y, y]), np.stack([x, x]), np.stack([y, y]),
                              survival={0: surv})
    west = np.sum(x <= 0) * SPACING**2
    q = op.posterior_day_bounds(post, 0, np.array([0.2, 0.2]) * disc, W_M)
    assert q[0] == pytest.approx(0.2, rel=1e-9)
    assert q[1] == pytest.approx(0.2 * disc / west, rel=1e-9)
    assert op.posterior_day_bounds(post, 0, np.array([0.2, 0.6]) * disc, W_M)[1] == pytest.approx(1.0, abs=1e-12)


def test_tracks_sampled_inside_a_chunk_skip_the_gaps():
    """Two recorded positions 60 s apart, the second aircraft not flying: samples every 2 s on the first's
    segment only."""
    xy = np.array([[[0.0, 0.0], [np.nan, np.nan]], [[600.0, 0.0], [np.nan, np.nan]]])
    pts = op._track_samples_in(xy, np.array([0.0, 60.0]), 0.0, 60.0, 2.0)
    assert pts.shape == (30, 2)
    assert np.allclose(pts[:, 0], 10.0 * (np.arange(30) * 2.0 + 1.0)) and np.all(pts[:, 1] == 0)
