"""Summary statistics, report.md and the static figures, on tiny hand-made results Datasets.

Figures are checked where they could be wrong: pixels of the saved PNG at data positions mapped
through the axes' transData (a found target's hollow green ring, a track drawn over it, a success
line's final mean, the density's peak and its empty corner), the squeezed nights of the success
axis, the kernel density's bandwidth against a convolution's exact variance, and the numbers the
delayed-start bars carry.
"""

from __future__ import annotations

import matplotlib.dates as mdates
import matplotlib.image as mpimg
import numpy as np
import pytest
import xarray as xr

from tisearch.errors import InputError
from tisearch.outputs import figures, report, style

T0 = np.datetime64("2014-03-28T00:00:00", "ns")
H = np.timedelta64(3600, "s")
DAYS = np.array([T0 + 14 * H, T0 + 38 * H])  # two windows, 14:00-17:00 UTC on consecutive days
ENDS = DAYS + 3 * H
X = np.arange(-97.5e3, 100e3, 5e3)  # 40 cell centres, m
Y = np.arange(-72.5e3, 75e3, 5e3)  # 30 cell centres, m
DX = 5e3
BLOB = (20e3, -10e3)  # m: density centre, off-centre so a flipped axis shows
TARGET_T = T0 + 12 * H + np.arange(11) * 3 * H  # every 3 h, 12:00 on day 0 to 18:00 on day 1
DETECT = T0 + 15 * H + np.timedelta64(40, "m")  # mdsmc, realization 0 finds target 0 at 15:40 (between samples)
M = 6  # targets per realization


def target0(t) -> np.ndarray:
    """Target 0 waits at (-80, 20) km, drifts 30 km east and 10 km north from 15:00 to 18:00 on day 0
    (two stored samples), then waits again: positions between samples are linear in time."""
    f = np.clip((np.asarray(t, "datetime64[ns]") - TARGET_T[1]) / (TARGET_T[2] - TARGET_T[1]), 0.0, 1.0)
    return np.stack([-80e3 + 30e3 * f, 20e3 + 10e3 * f], axis=-1)


def time_axis() -> np.ndarray:
    return np.arange(DAYS[0] - H, ENDS[-1] + H + np.timedelta64(1, "s"), np.timedelta64(300, "s"))


def ramp(time: np.ndarray, first_frac: float) -> np.ndarray:
    """Success shape (0 .. 1): rises linearly in each window to first_frac, then to 1."""
    t = time.astype(np.int64).astype(float)
    d, e = DAYS.astype(np.int64).astype(float), ENDS.astype(np.int64).astype(float)
    r = first_frac * np.clip((t - d[0]) / (e[0] - d[0]), 0, 1)
    return r + (1 - first_frac) * np.clip((t - d[1]) / (e[1] - d[1]), 0, 1)


def make_ds(finals, strategies=("mdsmc", "dsmc", "lawnmower-hull"), scenario="mh370-area-a",
            first_frac=0.4, density=None) -> xr.Dataset:
    """A results Dataset following the results.nc layout; success = finals * ramp(time)."""
    finals = np.asarray(finals, np.float64)
    S, R = finals.shape
    time = time_axis()
    success = (finals[:, :, None] * ramp(time, first_frac)[None, None, :]).astype(np.float32)
    track = np.concatenate([d + np.arange(181) * np.timedelta64(60, "s") for d in DAYS])
    K = track.size
    ax = np.full((S, R, K, 2), np.nan, np.float32)
    ay = np.full((S, R, K, 2), np.nan, np.float32)
    for k, t in enumerate(track):
        d = 0 if t < DAYS[1] else 1
        m = (t - DAYS[d]) / np.timedelta64(1, "s")
        ax[:, :, k, 0] = -90e3 + 15.0 * m
        ay[:, :, k, 0] = -40e3 + 30e3 * np.arange(S)[:, None]
        if d == 1:
            ax[:, :, k, 1] = 50e3 * np.cos(m / 1800.0)
            ay[:, :, k, 1] = 50e3 * np.sin(m / 1800.0)
    det = np.full((S, R, M), np.datetime64("NaT"), "datetime64[ns]")
    det[0, 0, 0] = DETECT
    det[0, 0, 1] = T0 + 39 * H  # a day-1 find of target 1
    tx = np.empty((1, TARGET_T.size, M), np.float32)
    ty = np.empty((1, TARGET_T.size, M), np.float32)
    tx[0, :, 0], ty[0, :, 0] = target0(TARGET_T).T
    for j in range(1, M):
        tx[0, :, j] = -60e3 + 25e3 * j
        ty[0, :, j] = 50e3
    xx, yy = np.meshgrid(X, Y)
    r2 = (xx - BLOB[0]) ** 2 + (yy - BLOB[1]) ** 2
    if density is None:
        density = np.where(r2 < (40e3) ** 2, np.exp(-r2 / (2 * (15e3) ** 2)), 0.0)
        density /= density.sum() * DX * DX
    lon = 95.0 + xx / (111.32e3 * np.cos(np.radians(30.0)))
    lat = -30.0 + yy / 110.57e3
    sq = "POLYGON ((-90000 -70000, -45000 -70000, -45000 -25000, -90000 -25000, -90000 -70000))"
    hull = "POLYGON ((-15000 -45000, 55000 -45000, 55000 25000, -15000 25000, -15000 -45000))"
    return xr.Dataset(
        data_vars={
            "success": (("strategy", "realization", "time"), success, {"units": "1"}),
            "detection_time": (("strategy", "realization", "target"), det),
            "agent_x": (("strategy", "realization", "track_time", "agent"), ax),
            "agent_y": (("strategy", "realization", "track_time", "agent"), ay),
            "target_x": (("tracked", "target_time", "target"), tx),
            "target_y": (("tracked", "target_time", "target"), ty),
            "density": (("density_time", "y", "x"), np.repeat(density[None], TARGET_T.size, 0).astype(np.float32)),
            "density_day": (("day", "y", "x"), np.stack([density, density]).astype(np.float32)),
            "window_end": (("day",), ENDS),
            "aircraft": (("day",), np.array([2, 2], np.int32)),
            "reported_polygon": (("day",), np.array([sq, ""], object)),
            "hull_polygon": (("day",), np.array([hull, hull], object)),
            "matched_polygon": (("day",), np.array(["", ""], object)),
        },
        coords={
            "strategy": ("strategy", np.array(list(strategies), object)),
            "realization": ("realization", np.arange(R, dtype=np.int32)),
            "time": ("time", time),
            "target": ("target", np.arange(M, dtype=np.int32)),
            "agent": ("agent", np.arange(2, dtype=np.int32)),
            "track_time": ("track_time", track),
            "tracked": ("tracked", np.array([0], np.int32)),
            "target_time": ("target_time", TARGET_T),
            "density_time": ("density_time", TARGET_T),
            "day": ("day", DAYS),
            "x": ("x", X),
            "y": ("y", Y),
            "lon": (("y", "x"), lon),
            "lat": (("y", "x"), lat),
        },
        attrs={"title": "tisearch search simulation", "Conventions": "CF-1.8", "scenario": scenario,
               "scenario_toml": 'name = "x"\n[currents]\nsource = "synthetic"\n', "realizations": R,
               "splash_polygon": "POLYGON ((0 -60000, 40000 -20000, 0 20000, -40000 -20000, 0 -60000))",
               "backend": "cpu (x64)", "precision": "f32", "tisearch_version": "0.1.0",
               "taichi_version": "1.7.4", "numpy_version": np.__version__, "dx_m": DX},
    )


def pixel_of(fig, ax, xy) -> tuple[int, int]:
    """(row, column) in the saved PNG of a data point (the PNG is saved at fig.dpi, no tight bbox)."""
    px, py = ax.transData.transform(xy)
    return int(round(fig.bbox.height - py)), int(round(px))


def patch(img, rc, half=2) -> np.ndarray:
    r, c = rc
    return (255 * img[r - half:r + half + 1, c - half:c + half + 1, :3]).reshape(-1, 3)


def any_green(px) -> bool:
    return bool(np.any((px[:, 1] > 150) & (px[:, 0] < 100) & (px[:, 2] < 100)))


def ring_at(img, rc, reach=5) -> bool:
    """A hollow green marker centred on rc: green around it, none on its centre pixel."""
    return any_green(patch(img, rc, reach)) and not any_green(patch(img, rc, 0))


def any_near(px, rgb, tol=35) -> bool:
    return bool(np.any(np.all(np.abs(px - np.asarray(rgb, float)) < tol, axis=1)))


# --- summary_table ------------------------------------------------------------------------------


RNG = np.random.default_rng(7)
FINALS = np.clip(np.stack([0.6 + 0.1 * RNG.standard_normal(9), 0.5 + 0.1 * RNG.standard_normal(9),
                           0.4 + 0.05 * RNG.standard_normal(9)]), 0, 1)


def test_summary_table_statistics_match_numpy():
    ds = make_ds(FINALS)
    rows = report.summary_table(ds)
    f = ds["success"].values[:, :, -1].astype(np.float64)  # the float32 values actually stored
    assert [r["strategy"] for r in rows] == ["mdsmc", "dsmc", "lawnmower-hull"]
    for s, r in enumerate(rows):
        assert r["mean"] == pytest.approx(np.mean(f[s]), abs=1e-12)
        assert r["std"] == pytest.approx(np.std(f[s], ddof=1), abs=1e-12)
        assert r["sem"] == pytest.approx(np.std(f[s], ddof=1) / 3.0, abs=1e-12)
        assert (r["p5"], r["p95"]) == pytest.approx(tuple(np.percentile(f[s], [5, 95])), abs=1e-12)
        assert r["first_day_mean"] == pytest.approx(0.4 * np.mean(f[s]), abs=1e-6)
    assert rows[0]["diff_mdsmc_mean"] is None
    for s in (1, 2):
        d = f[s] - f[0]
        assert rows[s]["diff_mdsmc_mean"] == pytest.approx(d.mean(), abs=1e-12)
        assert rows[s]["diff_mdsmc_sem"] == pytest.approx(d.std(ddof=1) / 3.0, abs=1e-12)


def test_first_day_success_is_the_value_at_the_first_window_end():
    ds = make_ds(FINALS)
    t = ds["time"].values
    k = int(np.nonzero(t == ENDS[0])[0][0])
    s = ds["success"].values.copy()
    s[:, :, k] = 0.123  # exactly at the window end
    s[:, :, k + 1:] = np.maximum(s[:, :, k + 1:], 0.9)  # later samples differ: must not be picked
    s[:, :, k - 1] = 0.05
    ds["success"].values = s
    assert report.window_success(ds, "dsmc")[:, 0] == pytest.approx(0.123)
    assert report.summary_table(ds)[1]["first_day_mean"] == pytest.approx(0.123)
    # A window end between samples: the next sample holds it (nothing is found after the end).
    ds2 = ds.assign(window_end=("day", ENDS + np.timedelta64(120, "s")))
    assert report.window_success(ds2, "dsmc")[:, 0] == pytest.approx(s[1, :, k + 1])


def test_area_poc_counts_the_cells_inside_the_polygon():
    p = np.full((Y.size, X.size), 1.0 / (X.size * Y.size * DX * DX))
    ds = make_ds(FINALS, strategies=("mdsmc", "dsmc", "lawnmower-hull"), density=p)
    # hull edges at -15, 55 km (x) and -45, 25 km (y) lie between cell centres: 14 x 14 cells inside.
    inside = ((X > -15e3) & (X < 55e3)).sum() * ((Y > -45e3) & (Y < 25e3)).sum()
    assert inside == 14 * 14
    assert report.area_poc(ds, "hull_polygon", 0) == pytest.approx(inside / p.size, rel=1e-6)
    assert report.summary_table(ds)[2]["poc_day0"] == pytest.approx(inside / p.size, rel=1e-6)
    assert report.area_poc(ds, "reported_polygon", 1) is None


# --- write_report -------------------------------------------------------------------------------


def table_row(text: str, strategy: str) -> list[str]:
    line = next(ln for ln in text.splitlines() if ln.startswith(f"| {strategy} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_report_table_and_ordering_holds(tmp_path):
    finals = np.array([[0.6, 0.7, 0.5], [0.5, 0.55, 0.45], [0.4, 0.35, 0.3], [0.3, 0.2, 0.4]])
    ds = make_ds(finals, strategies=("mdsmc", "dsmc", "lawnmower-hull", "lawnmower-reported"))
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "success.png").write_bytes(b"\x89PNG")
    out = report.write_report(ds, tmp_path, runtime_s=75.0, command="tisearch run mh370-area-a")
    assert out == tmp_path / "report.md"
    text = out.read_text()
    f = ds["success"].values[:, :, -1].astype(np.float64)
    row = table_row(text, "dsmc")
    d = f[1] - f[0]
    assert row[1] == f"{100 * f[1].mean():.1f}" == "50.0"
    assert row[2] == f"{100 * f[1].std(ddof=1):.1f}"
    assert row[3] == f"{100 * np.percentile(f[1], 5):.1f}"
    assert row[4] == f"{100 * np.percentile(f[1], 95):.1f}"
    assert row[6] == f"{40 * f[1].mean():.1f}"
    assert row[7] == f"{100 * d.mean():+.1f} ± {100 * d.std(ddof=1) / np.sqrt(3):.2f}"
    assert "**yes**" in text and "mDSMC 60.0 % > DSMC 50.0 % > best lawnmower (lawnmower-hull) 35.0 %" in text
    assert "33.7 %" in text and "43.8 %" in text  # area A: the paper's lawnmower figures
    assert "synthetic ocean" in text
    assert "[figures/success.png](figures/success.png)" in text
    assert "`tisearch run mh370-area-a`" in text and "75.0 s" in text


def test_report_ordering_fails_and_other_scenarios_have_no_paper_numbers(tmp_path):
    finals = np.array([[0.6, 0.6], [0.7, 0.7], [0.4, 0.4]])  # DSMC above mDSMC
    text = report.write_report(make_ds(finals, scenario="demo"), tmp_path / "r.md").read_text()
    assert "**no**" in text and "mDSMC 60.0 % is not above DSMC 70.0 %" in text
    assert "33.7" not in text and "no figures for scenario `demo`" in text
    # Lawnmower beating mDSMC also breaks it.
    finals = np.array([[0.5, 0.5], [0.4, 0.4], [0.55, 0.55]])
    holds, sentence = report.ordering(report.summary_table(make_ds(finals)))
    assert holds is False and "DSMC 40.0 % is not above best lawnmower (lawnmower-hull) 55.0 %" in sentence


@pytest.mark.parametrize("fracs, rises", [((0.2, 0.3, 0.4), True), ((0.4, 0.3, 0.35), False)])
def test_report_delay_effect(tmp_path, fracs, rises):
    finals = np.full((1, 4), 0.8)
    delayed = {f"{d} days": make_ds(finals, strategies=("mdsmc",), scenario="mh370-area-p", first_frac=q)
               for d, q in zip((10, 0, 5), (fracs[2], fracs[0], fracs[1]), strict=True)}  # unordered on purpose
    rows, got = report.delay_effect(delayed)
    assert [r["label"] for r in rows] == ["0 days", "5 days", "10 days"]
    assert [r["first_day_mean"] for r in rows] == pytest.approx([0.8 * q for q in fracs], abs=1e-6)
    assert got is rises
    text = report.write_report(delayed["0 days"], tmp_path, delayed=delayed).read_text()
    assert f"| 5 days | {80 * fracs[1]:.1f} ± 0.00 |" in text
    assert ("rise with the delay? **yes**" in text) is rises
    assert "a later start" in text  # area P: the paper's delay claim is stated


# --- figures ------------------------------------------------------------------------------------


def test_plot_paths_rings_found_target_at_its_detection_time_position(tmp_path):
    ds = make_ds(np.full((2, 2), 0.5), strategies=("mdsmc", "dsmc"))
    png = figures.plot_paths(ds, tmp_path / "paths.png", realization=0)
    img = mpimg.imread(png)
    fig = figures._paths_figure(ds, 0, None)
    fig.canvas.draw()
    ax_m, ax_d = fig.axes[:2]
    at_detect = target0(DETECT) / 1e3
    at_before, at_after = target0(TARGET_T[1]) / 1e3, target0(TARGET_T[2]) / 1e3  # the samples around it
    assert img.shape[0] == round(fig.bbox.height)
    assert ring_at(img, pixel_of(fig, ax_m, at_detect))
    assert not any_green(patch(img, pixel_of(fig, ax_m, at_before), 4))  # interpolated, not a stored sample
    assert not any_green(patch(img, pixel_of(fig, ax_m, at_after), 4))  # (nor the end position)
    assert not any_green(patch(img, pixel_of(fig, ax_d, at_detect), 4))  # dsmc did not find it
    # Target 1 was found on day 1 (at 15:00 of that day): a ring at its fixed position.
    assert ring_at(img, pixel_of(fig, ax_m, (-35.0, 50.0)))
    # Only day 1: target 0 (found on day 0) is gone; target 1's ring stays.
    img1 = mpimg.imread(figures.plot_paths(ds, tmp_path / "paths1.png", realization=0, day=1))
    assert not any_green(patch(img1, pixel_of(fig, ax_m, at_detect), 4))
    assert ring_at(img1, pixel_of(fig, ax_m, (-35.0, 50.0)))
    # The key fills the empty fourth... (two panels: none empty) -- with three strategies, a 1 x 3
    # grid, no slot either; the key then sits below the panels as a figure legend.
    assert fig.legends and "target found" in [t.get_text() for t in fig.legends[0].get_texts()]
    with pytest.raises(InputError, match="realization"):
        figures.plot_paths(ds, tmp_path / "bad.png", realization=7)


def test_plot_success_line_ends_at_the_mean_not_the_median(tmp_path):
    finals = np.array([[0.1, 0.1, 0.1, 0.1, 0.9], [0.5, 0.5, 0.5, 0.5, 0.0]])
    ds = make_ds(finals, strategies=("mdsmc", "dsmc"))
    img = mpimg.imread(figures.plot_success(ds, tmp_path / "s.png"))
    fig = figures._success_figure(ds)
    fig.canvas.draw()
    ax = fig.axes[0]
    x = mdates.date2num(ds["time"].values[-3])
    red, orange = (235, 70, 70), (255, 150, 40)
    assert any_near(patch(img, pixel_of(fig, ax, (x, 26.0)), 1), red)
    assert not any_near(patch(img, pixel_of(fig, ax, (x, 10.0)), 1), red)  # the median
    assert any_near(patch(img, pixel_of(fig, ax, (x, 40.0)), 1), orange)
    assert not any_near(patch(img, pixel_of(fig, ax, (x, 50.0)), 1), orange)


def test_plot_density_peak_coloured_and_empty_cells_left_blank(tmp_path):
    ds = make_ds(np.full((1, 2), 0.5), strategies=("mdsmc",))
    img = mpimg.imread(figures.plot_density(ds, tmp_path / "d.png", day=0))
    fig = figures._density_figure(ds, 0, None)
    fig.canvas.draw()
    ax = fig.axes[0]
    peak = patch(img, pixel_of(fig, ax, (BLOB[0] / 1e3, BLOB[1] / 1e3)), 1)
    assert np.all((peak[:, 0] > 200) & (peak[:, 1] > 200) & (peak[:, 2] < 100))  # viridis top: yellow
    empty = patch(img, pixel_of(fig, ax, (-85.0, 60.0)), 1)  # zero density (and outside every polygon)
    assert np.all(empty.max(axis=1) - empty.min(axis=1) < 10)  # white/grey, no colour-map colour
    with pytest.raises(InputError, match="day"):
        figures.plot_density(ds, tmp_path / "bad.png", day=2)


def test_plot_delayed_bars_are_daily_gains_and_x_is_days_since_start(tmp_path):
    delayed = {"0 days": make_ds(np.array([[0.5, 0.7]]), strategies=("mdsmc",), first_frac=0.3),
               "5 days": make_ds(np.array([[0.6, 0.8]]), strategies=("mdsmc",), first_frac=0.6)}
    assert figures.plot_delayed(delayed, tmp_path / "delay.png").stat().st_size > 0
    fig = figures._delayed_figure(delayed, "mdsmc")
    ax_a, ax_b = fig.axes[:2]
    heights = [p.get_height() for p in ax_b.patches]
    expect = []
    for ds in delayed.values():
        f = ds["success"].values[0].astype(float)
        k0 = int(np.nonzero(ds["time"].values == ENDS[0])[0][0])
        k1 = int(np.nonzero(ds["time"].values == ENDS[1])[0][0])
        expect += [100 * f[:, k0].mean(), 100 * (f[:, k1] - f[:, k0]).mean()]
    assert heights == pytest.approx(expect, abs=1e-4)
    assert ax_a.lines[0].get_xdata()[0] == pytest.approx(-1.0 / 24.0)  # an hour before the start
    with pytest.raises(InputError, match="strategy"):
        figures.plot_delayed(delayed, tmp_path / "bad.png", strategy="dsmc")


def test_histogram_one_row_per_strategy_on_common_bins_and_make_all(tmp_path):
    ds = make_ds(FINALS)
    fig = figures._histogram_figure(ds)
    rows = fig.axes[:3]
    for s, ax in enumerate(rows):
        bars = ax.patches
        assert sum(p.get_height() for p in bars) == FINALS.shape[1]  # every realization, once
        assert [p.get_x() for p in bars] == pytest.approx([p.get_x() for p in rows[0].patches])
        assert all(p.get_facecolor()[:3] == pytest.approx(
            tuple(int(style.colour(ds.strategy.values[s]).lstrip("#")[i:i + 2], 16) / 255 for i in (0, 2, 4)))
            for p in bars)
    assert rows[0].get_shared_x_axes().joined(rows[0], rows[2])
    paths = figures.make_all(ds, tmp_path / "figs")
    assert [p.name for p in paths] == ["density_day0.png", "paths.png", "success.png", "histogram.png"]
    h, w = mpimg.imread(paths[2]).shape[:2]
    assert (w, h) == (900, 480)  # saved at the figure's dpi, untrimmed: pixel tests rely on it


def test_half_mass_area():
    """A density uniform on 40 cells of 2 km x 2 km holds half its mass on 20 of them: 80 km2."""
    import xarray as xr

    from tisearch.outputs.report import half_mass_area_km2

    p = np.zeros((1, 10, 10))
    p[0, 2:6, 0:10] = 1.0 / (40 * 4e6)
    ds = xr.Dataset({"density_day": (("day", "y", "x"), p)},
                    coords={"x": np.arange(10) * 2000.0, "y": np.arange(10) * 2000.0}, attrs={"dx_m": 2000.0})
    assert half_mass_area_km2(ds) == pytest.approx(80.0, abs=4.0)  # 20 cells, one more on a rounding tie
    # a concentrated density holds half its mass on less area
    q = p.copy()
    q[0, 2, 1] += 10.0 / (40 * 4e6)
    assert half_mass_area_km2(ds.assign(density_day=(("day", "y", "x"), q))) < 80.0


def test_effort_poc():
    """10 aircraft for 1 h at 380 km/h sweep Z = 10 * 380 km * W; on a density with two levels the
    POC of the densest Z equals the hand count."""
    import xarray as xr

    from tisearch.outputs.report import effort_poc
    from tisearch.search.sensor import sweep_width_detection

    w = sweep_width_detection(1500.0, 380 / 3.6, 2.0)
    z = 10 * 380e3 * w  # m2: what tisearch run stores as the window's effort
    dx = 5000.0
    n_dense = int(z / dx**2)  # dense cells one day's effort covers
    p = np.zeros((1, 40, 40))
    p[0].flat[: 2 * n_dense] = 1.0  # low level
    p[0].flat[: n_dense // 2] = 3.0  # high level on the first half of the covered cells
    t0 = np.datetime64("2014-03-10T14:00", "ns")
    ds = xr.Dataset({"density_day": (("day", "y", "x"), p), "window_end": (("day",), [t0 + np.timedelta64(1, "h")]),
                     "aircraft": (("day",), [10]), "effort": (("day",), [z])},
                    coords={"day": [t0], "x": np.arange(40) * dx, "y": np.arange(40) * dx},
                    attrs={"dx_m": dx, "speed_kmh": 380.0, "sensor_radius_m": 1500.0, "detection_time_s": 2.0})
    h = n_dense // 2
    expected = (3.0 * h + 1.0 * (n_dense - h)) / (3.0 * h + 1.0 * (2 * n_dense - h))
    assert effort_poc(ds) == pytest.approx(expected)


def test_effort_is_stored_by_build_dataset():
    """results.nc's effort: sweep width x (sum of the day's aircraft speeds) x window length."""
    from types import SimpleNamespace

    from tisearch.outputs.results import _effort_m2

    wins = [SimpleNamespace(aircraft=3, start_s=0.0, end_s=3600.0), SimpleNamespace(aircraft=2, start_s=9e4,
                                                                                    end_s=9e4 + 7200.0)]
    setup = SimpleNamespace(windows=wins, speed_ms=100.0, aircraft_speeds_ms=None)
    np.testing.assert_allclose(_effort_m2(setup, 3000.0), [3000.0 * 300.0 * 3600, 3000.0 * 200.0 * 7200])
    setup = SimpleNamespace(windows=wins, speed_ms=100.0, aircraft_speeds_ms=(100.0, 50.0, 150.0))
    np.testing.assert_allclose(_effort_m2(setup, 3000.0), [3000.0 * 300.0 * 3600, 3000.0 * 150.0 * 7200])
    assert np.isnan(_effort_m2(setup, None)).all()


def test_success_axis_squeezes_nights_and_labels_dates():
    ds = make_ds(np.full((1, 2), 0.5), strategies=("mdsmc",))
    fig = figures._success_figure(ds)
    fig.canvas.draw()
    ax = fig.axes[0]

    def px(t):
        return ax.transData.transform((mdates.date2num(t), 0.0))[0]

    window = px(ENDS[0]) - px(DAYS[0])  # 3 h of search
    night = px(DAYS[1]) - px(ENDS[0])  # 21 h of night
    assert night < 0.2 * window  # the night takes a sliver, the windows the width
    assert px(DAYS[0] + H) - px(DAYS[0]) == pytest.approx(px(DAYS[1] + H) - px(DAYS[1]), rel=1e-3)
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels[:2] == ["28 Mar\n14:00", "29 Mar\n14:00"]


def test_kde_bandwidth_follows_scotts_rule_and_adds_its_variance():
    """Gaussian smoothing adds h^2 to a cloud's variance along each axis, keeps its mass, and h
    shrinks as n^(-1/6) with the tracer count."""
    dx = 1000.0
    p = np.zeros((201, 201))
    yy, xx = np.indices(p.shape)
    sigma = 10.0  # cells
    p[:] = np.exp(-((xx - 100) ** 2 + (yy - 100) ** 2) / (2 * sigma**2))
    p /= p.sum() * dx * dx
    est, h = figures.kde_density(p, dx, 4096)
    assert h == pytest.approx(4096 ** (-1 / 6) * sigma * dx, rel=1e-3)
    w = est / est.sum()
    var_x = (w * (xx - 100) ** 2).sum() * dx**2
    assert var_x == pytest.approx((sigma * dx) ** 2 + h**2, rel=0.01)
    assert est.sum() * dx * dx == pytest.approx(1.0, abs=1e-6)
    _, h2 = figures.kde_density(p, dx, 4096 * 64)
    assert h2 == pytest.approx(h / 2, rel=1e-6)


def test_drift_density_png_is_the_kde_and_time_stamped(tmp_path):
    x = (np.arange(80) - 39.5) * 500.0
    rng = np.random.default_rng(3)
    pts = rng.normal(0.0, 5000.0, size=(2000, 2))
    hist, _, _ = np.histogram2d(pts[:, 1], pts[:, 0], bins=[np.append(x - 250, x[-1] + 250)] * 2)
    ds = xr.Dataset({"density": (("time", "y", "x"), (hist / (2000 * 500.0**2))[None])},
                    coords={"time": [np.datetime64("2014-03-10T14:00", "ns")], "x": x, "y": x},
                    attrs={"tracers": 2000, "tracers_adrift": 2000, "title": "drifted density of t",
                           "crs_proj4": "+proj=laea +lat_0=-30 +lon_0=98 +x_0=0 +y_0=0 +R=6371007.181 +units=m",
                           "splash_polygon": "POLYGON ((-1000 -1000, 1000 -1000, 1000 1000, -1000 -1000))"})
    png = figures.plot_drift_density(ds, tmp_path / "density.png")
    img = mpimg.imread(png)
    assert img.shape[2] >= 3
    est, h = figures.kde_density(hist / (2000 * 500.0**2), 500.0, 2000)
    assert h == pytest.approx(2000 ** (-1 / 6) * 5000.0, rel=0.08)
    # the noisy histogram (cells of 0-4 tracers) becomes smooth: neighbouring cells differ little
    core = est[30:50, 30:50]
    assert np.abs(np.diff(core, axis=1)).max() < 0.1 * core.max()


def test_paths_tracks_over_targets_and_key_in_the_empty_slot():
    names = ("mdsmc", "dsmc", "lawnmower-reported", "lawnmower-hull", "lawnmower-matched")
    ds = make_ds(np.full((5, 2), 0.5), strategies=names)
    fig = figures._paths_figure(ds, 0, None)
    ax = fig.axes[0]
    tracks = [ln for ln in ax.lines if ln.get_color() == style.colour("mdsmc")]
    rings = [ln for ln in ax.lines if ln.get_marker() == "o" and ln.get_markerfacecolor() == "none"]
    assert tracks and rings and min(t.get_zorder() for t in tracks) > max(r.get_zorder() for r in rings)
    key = fig.axes[5]  # the sixth slot of the 2 x 3 grid
    assert key.get_visible() and key.get_legend() is not None
    assert key.get_legend().get_title().get_text() == "key"
    texts = [t.get_text() for t in key.get_legend().get_texts()]
    assert "target found" in texts and any(style.label("dsmc") in t for t in texts)
    # panels zoomed to what they show: the map box is far smaller than the grid
    x0, x1 = ax.get_xlim()
    assert x1 - x0 < (X[-1] - X[0] + DX) / 1e3
