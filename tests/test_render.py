"""The headless video renderer: frame timing, what a frame shows where, and the mp4 it writes."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import xarray as xr

from tisearch.errors import InputError
from tisearch.outputs import render

T0 = np.datetime64("2014-03-18T00:00:00", "ns")
WINDOWS = [("01:00", "01:20"), ("03:00", "03:20")]  # two short windows and a night between
CRS = "+proj=laea +lat_0=-38 +lon_0=88 +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
DX = 1000.0
DRIFT = (1000.0 / 3600.0, 250.0 / 3600.0)  # m/s: targets drift east-north-east, linearly
BLOB0 = np.array([6000.0, -5000.0])  # m: the density's centre at T0, off-centre to catch flips
TARGET0 = np.array([[4000.0, 8000.0], [-2000.0, 9000.0], [9000.0, -9000.0],
                    [0.0, 0.0], [-9000.0, 3000.0], [6000.0, 2000.0]])


def at(hhmm: str, extra_s: float = 0.0) -> np.datetime64:
    h, m = (int(v) for v in hhmm.split(":"))
    return T0 + np.timedelta64(int(round((3600 * h + 60 * m + extra_s) * 1e9)), "ns")


def sec(t) -> float:
    return float((np.datetime64(t, "ns") - T0) / np.timedelta64(1, "s"))


def target_pos(j: int, t) -> np.ndarray:
    return TARGET0[j] + np.array(DRIFT) * sec(t)


def agent_pos(s: int, a: int, t) -> np.ndarray:
    """Analytic tracks: agent 0 flies east at 1.2 km/min; agent 1 flies only on day 2."""
    ts = sec(t)
    day = 0 if ts < sec(at("02:00")) else 1
    m = (ts - sec(at(WINDOWS[day][0]))) / 60.0
    if a == 0:
        return np.array([-12000.0 + 1200.0 * m, -6000.0 if s == 0 else 6000.0])
    if day == 0:
        return np.array([np.nan, np.nan])
    return np.array([8000.0 * math.cos(m / 5), 8000.0 * math.sin(m / 5)])


# Found times: strategy 0 finds target 0 on day 1 and target 1 on day 2; strategy 1 finds target 2.
DETECT = {(0, 0): at("01:05"), (0, 1): at("03:05"), (1, 2): at("01:10")}


def make_results(strategies=("mdsmc", "lawnmower-hull"), n_agents=2) -> xr.Dataset:
    ns, nr, nt = len(strategies), 2, len(TARGET0)
    day = np.array([at(a) for a, _ in WINDOWS])
    wend = np.array([at(b) for _, b in WINDOWS])
    time = T0 + np.arange(0, 4 * 3600 + 20 * 60 + 1, 300).astype("timedelta64[s]")
    track = np.concatenate([d + np.arange(21).astype("timedelta64[m]") for d in day])
    ttime = np.array([T0, at("01:00"), at("01:10"), at("01:20"), at("03:00"), at("03:10"),
                      at("03:20"), at("04:20")])
    x = (np.arange(32) - 15.5) * DX
    y = (np.arange(32) - 15.5) * DX

    det = np.full((ns, nr, nt), np.datetime64("NaT"), "datetime64[ns]")
    for (s, j), t in DETECT.items():
        if s < ns:
            det[s, 0, j] = t
    det[:, 1, :] = det[:, 0, :]
    succ = np.array([[[(det[s, r] <= t).sum() / nt for t in time] for r in range(nr)] for s in range(ns)])

    ax = np.full((ns, nr, track.size, n_agents), np.nan, np.float32)
    ay = np.full_like(ax, np.nan)
    for s in range(ns):
        for i, t in enumerate(track):
            for a in range(n_agents):
                ax[s, :, i, a], ay[s, :, i, a] = agent_pos(s % 2, a % 2, t)
    tx = np.array([[target_pos(j, t)[0] for j in range(nt)] for t in ttime], np.float32)[None]
    ty = np.array([[target_pos(j, t)[1] for j in range(nt)] for t in ttime], np.float32)[None]

    xx, yy = np.meshgrid(x, y)
    dens = []
    for t in ttime:
        cx, cy = BLOB0 + np.array(DRIFT) * sec(t)
        g = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 5000.0**2))
        dens.append(g / (g.sum() * DX * DX))
    dens = np.array(dens, np.float32)
    square = "POLYGON ((-8000 -8000, 8000 -8000, 8000 8000, -8000 8000, -8000 -8000))"
    hull = "POLYGON ((-12000 -11000, 12000 -11000, 12000 11000, -12000 11000, -12000 -11000))"
    lon, lat = np.meshgrid(88 + x / 88000.0, -38 + y / 111000.0)
    return xr.Dataset(
        {
            "window_end": ("day", wend),
            "success": (("strategy", "realization", "time"), succ.astype(np.float32)),
            "detection_time": (("strategy", "realization", "target"), det),
            "agent_x": (("strategy", "realization", "track_time", "agent"), ax),
            "agent_y": (("strategy", "realization", "track_time", "agent"), ay),
            "target_x": (("tracked", "target_time", "target"), tx),
            "target_y": (("tracked", "target_time", "target"), ty),
            "density": (("density_time", "y", "x"), dens),
            "density_day": (("day", "y", "x"), dens[[1, 4]]),
            "reported_polygon": ("day", np.array([square, square], object)),
            "hull_polygon": ("day", np.array([hull, hull], object)),
            "matched_polygon": ("day", np.array(["", ""], object)),
            "aircraft": ("day", np.array([1, 2])),
        },
        coords={
            "strategy": list(strategies), "realization": [0, 1], "time": time, "track_time": track,
            "target_time": ttime, "density_time": ttime, "tracked": [0], "day": day, "x": x, "y": y,
            "lon": (("y", "x"), lon), "lat": (("y", "x"), lat),
        },
        attrs={"crs_proj4": CRS, "scenario": "tiny", "Conventions": "CF-1.8", "dx_m": DX,
               "splash_time": "2014-03-08T00:19:00"},
    )


@pytest.fixture(scope="module")
def ds():
    return make_results()


def is_colour(img, colour):
    return np.all(img == np.array(colour, np.uint8), axis=-1)


def blobs(mask) -> int:
    n, _ = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return n - 1


def panel_box(ds, size, k, cache):
    """Pixel box (rows, cols slices) of panel k's map, from the transform of the grid's corners."""
    f = render.panel_transform(ds, size, k, cache)
    x, y = ds.x.values, ds.y.values
    c0, r0 = f(x[0] - DX / 2, y[-1] + DX / 2)
    c1, r1 = f(x[-1] + DX / 2, y[0] - DX / 2)
    return slice(int(np.rint(r0)), int(np.rint(r1)) + 1), slice(int(np.rint(c0)), int(np.rint(c1)) + 1)


# --- frame timing ---------------------------------------------------------------------------------


def test_frame_times_follow_speed_in_windows_and_squeeze_gaps(ds):
    fps, speed, night = 10, 120.0, 1.5
    t = render.frame_times(ds, fps, speed, night)
    s = (t - T0) / np.timedelta64(1, "s")
    w = [(sec(at(a)), sec(at(b))) for a, b in WINDOWS]
    n_fast = round(night * fps)
    per_window = math.ceil((w[0][1] - w[0][0]) / (speed / fps))
    assert t.size == 2 * per_window + 2 * n_fast + 1
    assert s[0] == 0.0 and s[-1] == w[-1][1]
    assert np.all(np.diff(s) >= 0)
    for a, b in w:
        inside = s[(s >= a) & (s < b)]
        assert inside.size == per_window
        np.testing.assert_allclose(np.diff(inside), speed / fps)
    # The lead-in (1 h) and the night (1 h 40 min) each take night * fps frames, evenly spread.
    lead = s[s < w[0][0]]
    gap = s[(s >= w[0][1]) & (s < w[1][0])]
    assert lead.size == gap.size == n_fast
    np.testing.assert_allclose(np.diff(gap), (w[1][0] - w[0][1]) / n_fast)
    assert render.frame_times(ds, fps, speed, 0.0).size == 2 * per_window + 1
    with pytest.raises(InputError):
        render.frame_times(ds, 0, speed)


# --- what a frame shows -------------------------------------------------------------------------


SIZE = (800, 600)


def test_found_targets_are_green_crosses_where_the_drift_puts_them(ds):
    cache: dict = {}
    t = at("01:12")  # after target 0 is found by strategy 0; between target samples 01:10 and 01:20
    img = render.render_frame(ds, t, 0, SIZE, cache)
    assert img.shape == (SIZE[1], SIZE[0], 3) and img.dtype == np.uint8
    green = is_colour(img, render.FOUND_COLOUR)
    x, y = target_pos(0, t)  # analytic drift, not the stored samples
    for k, want in ((0, True), (1, False)):
        c, r = (int(np.rint(v)) for v in render.panel_transform(ds, SIZE, k, cache)(x, y))
        assert green[r - 1:r + 2, c - 1:c + 2].any() == want
        if not want:  # still adrift in that strategy: a small dot, not a cross
            assert is_colour(img[r - 1:r + 2, c - 1:c + 2], render.TARGET_COLOUR).any()
    # One cross per found target in each panel, and none outside the maps.
    b0, b1 = panel_box(ds, SIZE, 0, cache), panel_box(ds, SIZE, 1, cache)
    assert blobs(green[b0]) == 1 and blobs(green[b1]) == 1
    assert green.sum() == green[b0].sum() + green[b1].sum()
    # Crosses are at least 5 px across.
    rows, cols = np.nonzero(green[b0])
    assert np.ptp(rows) >= 5 and np.ptp(cols) >= 5
    # At night, 50 min from the nearest stored target positions, the cross is where the drift is.
    night = render.render_frame(ds, at("02:10"), 0, SIZE, cache)
    c, r = (int(np.rint(v)) for v in render.panel_transform(ds, SIZE, 0, cache)(*target_pos(0, at("02:10"))))
    assert is_colour(night[r - 1:r + 2, c - 1:c + 2], render.FOUND_COLOUR).any()
    # Before its detection time the same target is not green.
    early = render.render_frame(ds, at("01:03"), 0, SIZE, cache)
    c, r = (int(np.rint(v)) for v in render.panel_transform(ds, SIZE, 0, cache)(*target_pos(0, at("01:03"))))
    assert not is_colour(early[r - 1:r + 2, c - 1:c + 2], render.FOUND_COLOUR).any()


def test_agents_drawn_at_interpolated_track_positions(ds):
    cache: dict = {}
    t = at("01:07", 30.0)  # half-way between the 01:07 and 01:08 samples
    img = render.render_frame(ds, t, 0, SIZE, cache)
    agent = is_colour(img, render.AGENT_COLOUR)
    for k in (0, 1):
        f = render.panel_transform(ds, SIZE, k, cache)
        c, r = (int(np.rint(v)) for v in f(*agent_pos(k, 0, t)))
        assert agent[r, c]
        # ...and not at the previous sample, 0.6 km behind.
        c0, r0 = (int(np.rint(v)) for v in f(*agent_pos(k, 0, at("01:07"))))
        assert not agent[r0, c0]
        # Agent 1 does not fly on day 1 (NaN track): one agent in the panel.
        assert blobs(agent[panel_box(ds, SIZE, k, cache)]) == 1
    day2 = is_colour(render.render_frame(ds, at("03:04"), 0, SIZE, cache), render.AGENT_COLOUR)
    assert blobs(day2[panel_box(ds, SIZE, 0, cache)]) == 2


def test_night_frames_show_no_agents(ds):
    cache: dict = {}
    for t in (at("00:30"), at("01:20", 61.0), at("02:10"), at("03:50")):
        img = render.render_frame(ds, t, 0, SIZE, cache)
        assert not is_colour(img, render.AGENT_COLOUR).any()
        assert not is_colour(img, render.TRAIL_COLOUR).any()
    # The drawn density follows the drift: the pixels in the top 4% of the colour scale (read
    # back through the colour map) are centred on the drifted blob's centre.
    img = render.render_frame(ds, at("02:10"), 0, SIZE, cache)
    box = panel_box(ds, SIZE, 0, cache)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], render.COLORMAP)[:, 0].astype(int)
    px = img[box].astype(int)
    top = np.zeros(px.shape[:2], bool)
    for colour in lut[245:]:
        top |= np.abs(px - colour).sum(-1) <= 3
    rows, cols = np.nonzero(top)
    assert rows.size > 100
    ce, re_ = render.panel_transform(ds, SIZE, 0, cache)(*(BLOB0 + np.array(DRIFT) * sec(at("02:10"))))
    assert cols.mean() + box[1].start == pytest.approx(ce, abs=6)
    assert rows.mean() + box[0].start == pytest.approx(re_, abs=6)


def test_panel_transform_is_north_up_and_equal_scale(ds):
    f = render.panel_transform(ds, SIZE, "lawnmower-hull")
    c0, r0 = f(0.0, 0.0)
    ce, re_ = f(10e3, 0.0)
    cn, rn = f(0.0, 10e3)
    assert ce - c0 > 0 and re_ == pytest.approx(r0)  # east is right
    assert r0 - rn > 0 and cn == pytest.approx(c0)  # north is up
    assert ce - c0 == pytest.approx(r0 - rn, rel=0.02)  # one scale (within a pixel's rounding)
    # The whole 32 km grid fits in that panel, right of panel 0.
    c_w, _ = f(ds.x.values[0] - DX / 2, 0.0)
    assert c_w > render.panel_transform(ds, SIZE, 0)(ds.x.values[-1] + DX / 2, 0.0)[0]


@pytest.mark.parametrize("n, shape", [(4, (2, 2)), (5, (3, 2))])
def test_panel_grid(n, shape):
    names = ["mdsmc", "dsmc", "lawnmower-reported", "lawnmower-hull", "lawnmower-matched"][:n]
    ds = make_results(names)
    size = (1280, 720)
    cache: dict = {}
    centres = np.array([render.panel_transform(ds, size, k, cache)(0.0, 0.0) for k in range(n)])
    assert len(np.unique(np.rint(centres[:, 0]))) == shape[0]
    assert len(np.unique(np.rint(centres[:, 1]))) == shape[1]
    assert np.all((centres >= 0) & (centres < size))
    # Panels do not overlap: map boxes are disjoint.
    boxes = [panel_box(ds, size, k, cache) for k in range(n)]
    mask = np.zeros(size[::-1], int)
    for rs, cs in boxes:
        mask[rs, cs] += 1
    assert mask.max() == 1
    assert render.render_frame(ds, at("01:10"), 0, size, cache).shape == (720, 1280, 3)


# --- the video ------------------------------------------------------------------------------------


def test_video_frames_size_duration_and_pngs(ds, tmp_path):
    fps, speed, night, size = 10, 120.0, 1.0, (320, 240)
    messages: list[str] = []
    out = tmp_path / "video" / "search.mp4"
    info = render.render_video(ds, out, realization=0, fps=fps, speed=speed, size=size,
                               frames_dir=tmp_path / "frames", log=messages.append, night_seconds=night)
    times = render.frame_times(ds, fps, speed, night)
    assert info["frames"] == times.size == 221
    assert info["codec"] in ("avc1", "mp4v") and any(info["codec"] in m or "H.264" in m for m in messages)
    cap = cv2.VideoCapture(str(out))
    assert cap.isOpened()
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(fps)
    decoded = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        decoded.append(frame)
    cap.release()
    assert len(decoded) == times.size
    assert decoded[0].shape == (240, 320, 3)
    assert len(decoded) / fps == pytest.approx(22.1)
    pngs = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert len(pngs) == times.size
    cache: dict = {}
    for k in (0, 60, times.size - 1):
        png = cv2.imread(str(pngs[k]))
        np.testing.assert_array_equal(png, render.render_frame(ds, times[k], 0, size, cache))
        # The video's frame k is that frame, up to lossy compression.
        assert np.abs(decoded[k].astype(int) - png.astype(int)).mean() < 8
    assert [p.name for p in out.parent.iterdir()] == ["search.mp4"]


def test_reads_results_dir_and_h264_transcode(ds, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    ds.to_netcdf(tmp_path / "results.nc")
    out = tmp_path / "h.mp4"
    info = render.render_video(tmp_path, out, fps=5, speed=1200.0, size="320x240", log=lambda m: None,
                               night_seconds=0.4, transcode_h264=True)
    assert info["codec"] == "avc1" and info["frames"] == 2 * 5 + 2 * 2 + 1  # 240 s a frame in 20-min windows
    cap = cv2.VideoCapture(str(out))
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode().lower()
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert fourcc in ("avc1", "h264") and n == info["frames"]


def test_failed_render_leaves_no_file(ds, tmp_path, monkeypatch):
    out = tmp_path / "v.mp4"
    with pytest.raises(InputError, match="realization"):
        render.render_video(ds, out, realization=1, size=(320, 240), log=lambda m: None)
    with pytest.raises(InputError, match="size"):
        render.render_video(ds, out, size=(321, 240), log=lambda m: None)
    with pytest.raises(InputError, match="results.nc"):
        render.render_video(tmp_path / "nowhere", out, log=lambda m: None)
    assert list(tmp_path.iterdir()) == []
    # A failure part-way keeps an earlier video untouched and leaves no temporary file.
    out.write_bytes(b"old video")
    calls = {"n": 0}
    real = render._Scene.render

    def flaky(self, t):
        calls["n"] += 1
        if calls["n"] > 5:
            raise RuntimeError("disk full")
        return real(self, t)

    monkeypatch.setattr(render._Scene, "render", flaky)
    with pytest.raises(RuntimeError):
        render.render_video(ds, out, size=(320, 240), fps=5, log=lambda m: None)
    assert out.read_bytes() == b"old video"
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]
