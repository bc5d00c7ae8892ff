"""The resource guard (tisearch.jobs.sizes): refusals before anything starts, and an honest estimate."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tisearch.config import scenario as scn
from tisearch.jobs import sizes

#: the bounds the estimate keeps to against the measured peak of a real job (not a wild one either way)
LOW, HIGH = 0.8, 3.0

#: the peak a job's own process reached: VmHWM, the high-water mark of this process image's resident memory.
#: Not ``ru_maxrss``: Linux carries the peak of the process before ``exec`` into it, and a subprocess started
#: by vfork (Python's subprocess does) then reports the parent's peak, pytest's, when that is the higher
#: (test_peak_is_the_childs_own_not_the_parents)
_PEAK = "next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') if l.startswith('VmHWM'))"


#: the command line in a child that, on its way out, writes to the file named by argv[1] whether Taichi was
#: imported: a job refused before it starts never loads the backend
_WATCHED = """
import sys, runpy
mark = sys.argv.pop(1)
sys.argv[0] = "tisearch"
try:
    runpy.run_module("tisearch", run_name="__main__")
finally:
    open(mark, "w").write(str("taichi" in sys.modules))
"""


def _cli(*argv, **env):
    """Run ``python -m tisearch ARGV``: (the completed process, whether the backend was loaded)."""
    import tempfile

    e = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON", **env}
    with tempfile.TemporaryDirectory() as d:
        mark = os.path.join(d, "loaded")
        p = subprocess.run([sys.executable, "-c", _WATCHED, mark, *argv], capture_output=True, text=True, env=e,
                           timeout=120)
        with open(mark) as f:
            return p, f.read() == "True"


def test_billion_realizations_refused_at_once(tmp_path):
    out = tmp_path / "out"
    p, loaded = _cli("run", "demo", "--realizations", "1000000000", "--out", str(out))
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith("tisearch: error: run demo: 1000000000 realizations need about ")
    assert "of memory" in line and "available" in line and "--realizations" in line
    assert not out.exists()
    assert not loaded  # refused before the backend (the kernel took 71 s to kill such a run)


def test_fake_memory_limit_refuses_a_small_run(tmp_path):
    out = tmp_path / "out"
    p, _ = _cli("run", "demo", "--realizations", "2", "--out", str(out), TISEARCH_MEMORY_LIMIT_BYTES="1000000")
    assert p.returncode == 2
    assert "of memory (the machine has 1 MB available)" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_fake_full_disk_refuses(tmp_path):
    out = tmp_path / "out"
    p, _ = _cli("run", "demo", "--realizations", "2", "--out", str(out), TISEARCH_DISK_LIMIT_BYTES="0")
    assert p.returncode == 2
    assert "of disk in" in p.stderr and "(it has 0 B free)" in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()


def test_bad_limit_is_one_line():
    p, _ = _cli("run", "demo", "--out", "/nonexistent-dir/x", TISEARCH_MEMORY_LIMIT_BYTES="lots")
    assert p.returncode == 2
    assert "TISEARCH_MEMORY_LIMIT_BYTES" in p.stderr and "Traceback" not in p.stderr


def test_guard_off(monkeypatch, tmp_path):
    s = scn.with_overrides(scn.load_scenario("demo"), **{"ensemble.realizations": 10**9})
    est = sizes.estimate_run(s)
    monkeypatch.setenv("TISEARCH_MEMORY_LIMIT_BYTES", "1")
    with pytest.raises(sizes.ResourceError):
        sizes.check(est, tmp_path)
    monkeypatch.setenv("TISEARCH_GUARD", "0")
    sizes.check(est, tmp_path)  # the expert's override: nothing raised


def test_estimate_scales_with_batch_and_workers():
    s = scn.with_overrides(scn.load_scenario("demo"), **{"ensemble.realizations": 1000})
    full = sizes.estimate_run(s)
    batched = sizes.estimate_run(scn.with_overrides(s, **{"ensemble.batch": 10}))
    # a batch holds a hundredth of the realizations' state; the results of all stay
    assert batched.parts["batch"] * 100 == full.parts["batch"]
    assert batched.parts["results"] == full.parts["results"]
    assert batched.memory_bytes < full.memory_bytes
    # every worker is a process of its own, with its own share of the batches
    two = sizes.estimate_run(s, workers=2)
    assert two.parts["workers"] > 2 * sizes.WORKER_PROCESS_BYTES
    # ten times the realizations: ten times the parts that grow with them
    ten = sizes.estimate_run(scn.with_overrides(s, **{"ensemble.realizations": 10000}))
    assert ten.parts["results"] == 10 * full.parts["results"]
    assert ten.disk_bytes > 9 * (full.disk_bytes - sizes.RUN_FILES_FIXED_BYTES)


def test_success_interval_matches_results():
    from tisearch.outputs.results import SUCCESS_EVERY_S

    assert sizes.SUCCESS_EVERY_S == SUCCESS_EVERY_S


def test_memory_available_reads_the_machine(monkeypatch):
    monkeypatch.delenv("TISEARCH_MEMORY_LIMIT_BYTES", raising=False)
    mem = sizes.memory_available()
    assert mem is None or 0 < mem < 2**50


_MEASURE = r"""
import json, sys
from tisearch.config import scenario as scn
from tisearch.jobs import sizes
ch = json.loads(sys.argv[2])
s = scn.with_overrides(scn.load_scenario("demo"), **{k: tuple(v) if isinstance(v, list) else v for k, v in ch.items()})
est = sizes.estimate_run(s)
base = next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith("VmRSS"))
from tisearch import backend
backend.init("cpu", "f32")
from tisearch.jobs.run import run_scenario
run_scenario(s, sys.argv[1], log=lambda *a: None, show_progress=False, overwrite=True)
peak = PEAK
print(json.dumps({"estimate": est.memory_bytes, "measured": peak - base}))
""".replace("PEAK", _PEAK)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_estimate_against_measured_peak(tmp_path):
    """The estimate of a real run (from the moment the CLI checks, before the backend) against the peak resident
    memory the run added, measured in a subprocess; a grid of 256 cells so that the realizations' grids count."""
    changes = {"ensemble.realizations": 48, "search.grid_cells": 256,
               "search.strategies": ["mdsmc", "dsmc", "lawnmower-hull"]}
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON", "TISEARCH_THREADS": "1"}
    # a first run fills Taichi's offline cache and the ocean's: compiling the kernels (LLVM) and building the
    # synthetic ocean are one-off peaks of a cold cache, not the job's memory, which the second run measures
    for out in ("warm", "out"):
        p = subprocess.run([sys.executable, "-c", _MEASURE, str(tmp_path / out), json.dumps(changes)],
                           capture_output=True, text=True, timeout=600, env=env)
        assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    ratio = r["estimate"] / r["measured"]
    assert LOW <= ratio <= HIGH, (r, ratio)


def _refused(p, out, job: str):
    line = p.stderr.strip()
    assert p.returncode == 2, p.stderr
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(f"tisearch: error: {job}") and "need about " in line and "(the machine has 1 B" in line
    assert not out.exists()


def test_plan_refused_under_a_tiny_limit(tmp_path):
    out = tmp_path / "plan"
    p, loaded = _cli("plan", "demo", "--out", str(out), TISEARCH_MEMORY_LIMIT_BYTES="1")
    _refused(p, out, "plan demo: ")
    assert not loaded


def test_render_refused_under_a_tiny_limit(tmp_path):
    out, frames = tmp_path / "v" / "search.mp4", tmp_path / "frames"
    p, loaded = _cli("render", str(tmp_path / "results"), "--out", str(out), "--frames", str(frames),
                   TISEARCH_MEMORY_LIMIT_BYTES="1")
    _refused(p, out.parent, "render: ")
    assert not frames.exists() and not loaded


def test_points_refused_under_a_tiny_limit(tmp_path):
    csv = tmp_path / "points.csv"
    csv.write_text("lon,lat\n" + "".join(f"{95 + i * 0.01},-30\n" for i in range(10)))
    out = tmp_path / "o" / "traj.nc"
    p, loaded = _cli("drift", "--currents", str(tmp_path / "none.nc"), "--points", str(csv), "--start",
                   "2014-03-08T00:00", "--until", "2014-03-10T00:00", "--out", str(out),
                   TISEARCH_MEMORY_LIMIT_BYTES="1")
    _refused(p, out.parent, "drift --points: 10 points at 49 output times")
    assert not loaded


def test_new_estimates_pass_the_real_limits(monkeypatch, tmp_path):
    monkeypatch.delenv("TISEARCH_MEMORY_LIMIT_BYTES", raising=False)
    monkeypatch.delenv("TISEARCH_DISK_LIMIT_BYTES", raising=False)
    s = scn.load_scenario("demo")
    plan = sizes.estimate_plan(s)
    render = sizes.estimate_render(500, 1280, 720, True)
    csv = tmp_path / "p.csv"
    csv.write_text("lon,lat\n1,2\n3,4\n")
    z = sizes.points_sizes(csv, "2014-03-08T00:00", "2014-03-09T00:00", 3600.0, None)
    assert z == (2, 25)  # two data lines; hourly times over a day, both ends
    for est in (plan, render, sizes.estimate_points(*z)):
        sizes.check(est, tmp_path)  # nothing raised on this machine
    # the render's disk: the video's share of the raw frames, plus the PNGs' with --frames
    assert render.disk_bytes == int(500 * 1280 * 720 * 3 * (sizes.VIDEO_FACTOR + sizes.PNG_FACTOR))
    assert plan.parts["grids"] == len(s.search.days) * sizes.PLAN_GRIDS * s.search.grid_cells ** 2 * 8


# ---- measured peaks of plan, render and drift --points ----------------------------------------------------
#: a CLI command in this process: the resident memory after the CLI's imports (what the guard sees when it
#: estimates), and the peak the command reached
_CLI_PEAK = r"""
import json, sys
from tisearch import cli
base = next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') if l.startswith('VmRSS'))
rc = cli.main(json.loads(sys.argv[1]))
print(json.dumps({"rc": rc, "measured": PEAK - base}))
""".replace("PEAK", _PEAK)


def _cli_peak(*argv) -> int:
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON", "TISEARCH_THREADS": "1", "TISEARCH_GUARD": "0"}
    p = subprocess.run([sys.executable, "-c", _CLI_PEAK, json.dumps([str(a) for a in argv])], capture_output=True,
                       text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["rc"] == 0, p.stderr[-2000:]
    return r["measured"]


def _within(est: sizes.Estimate, measured: int, what: str) -> None:
    ratio = est.memory_bytes / measured
    assert LOW <= ratio <= HIGH, (what, sizes.human(est.memory_bytes), sizes.human(measured), ratio)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_peak_is_the_childs_own_not_the_parents():
    """A child of a parent holding 300 MB: ru_maxrss reports the parent's peak, VmHWM the child's own."""
    code = ("import json, resource; print(json.dumps([resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "
            + _PEAK + "]))")
    big = bytearray(300 * 2**20)
    big[::4096] = b"\x01" * len(big[::4096])  # resident, not just reserved
    maxrss, hwm = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                            timeout=60).stdout)
    del big
    assert hwm < 100 * 2**20  # an interpreter alone
    assert maxrss > 300 * 2**20 or maxrss == hwm  # the parent's peak, where the kernel carries it over exec


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_points_estimate_against_measured_peaks(tmp_path):
    """drift --points of 200 and of 100 000 points on a synthetic ocean: the estimate within the band of each."""
    from tisearch.ocean.synth import synthesize

    nc = synthesize(tmp_path / "ocean.nc", box=(91.0, 105.0, -37.0, -24.0), start="2014-03-08T00:00",
                    end="2014-03-10T00:00", step_h=3.0, res_deg=0.25)
    rng = np.random.default_rng(0)
    start, until = "2014-03-08T00:00", "2014-03-09T12:00"
    for i, n in enumerate((200, 200, 100_000)):  # the first fills Taichi's offline cache (a one-off peak)
        csv = tmp_path / f"p{n}.csv"
        lon, lat = rng.uniform(95, 100, n), rng.uniform(-32, -28, n)
        csv.write_text("lon,lat\n" + "".join(f"{a:.4f},{b:.4f}\n" for a, b in zip(lon, lat, strict=True)))
        measured = _cli_peak("drift", "--currents", nc, "--points", csv, "--start", start, "--until", until,
                             "--out", tmp_path / f"t{i}.nc")
        if i:
            z = sizes.points_sizes(csv, np.datetime64(start), np.datetime64(until), 3600.0, None)
            _within(sizes.estimate_points(*z), measured, f"drift --points {n}")


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_plan_estimate_against_measured_peaks(tmp_path):
    """plan demo as shipped and with a 256-cell grid and 10^6 tracers: the estimate within the band of each."""
    big = tmp_path / "big.toml"
    big.write_text('extends = "demo"\n[search]\ngrid_cells = 256\n[drift]\ntracers = 1000000\n')
    for i, sc in enumerate(("demo", "demo", big)):
        measured = _cli_peak("plan", sc, "--out", tmp_path / f"plan{i}")
        if i:
            _within(sizes.estimate_plan(scn.load_scenario(sc)), measured, f"plan {sc}")


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_render_estimate_against_measured_peaks(tmp_path):
    """render of a demo run at 320x180 and at 1280x720: the estimate within the band of each."""
    run = tmp_path / "run"
    _cli_peak("run", "demo", "--realizations", "2", "--workers", "1", "--no-progress", "--out", run)
    for size in ("320x180", "1280x720"):
        measured = _cli_peak("render", run, "--out", tmp_path / f"{size}.mp4", "--size", size, "--fps", "6")
        w, h = (int(v) for v in size.split("x"))
        _within(sizes.estimate_render(sizes.render_frames(run, 6.0, 600.0) or 0, w, h, False), measured,
                f"render {size}")


# ---- the device's memory ----------------------------------------------------------------------------------
def test_device_estimate_counts_the_fields_per_particle_and_cell():
    s = scn.load_scenario("demo")
    a = sizes.estimate_run(scn.with_overrides(s, **{"ensemble.realizations": 10}))
    b = sizes.estimate_run(scn.with_overrides(s, **{"ensemble.realizations": 20}))
    more = sizes.estimate_run(scn.with_overrides(s, **{"ensemble.realizations": 10, "drift.tracers": 10005000}))
    # a batch's state grows with its realizations; the tracers' fields with the tracers
    assert b.device_bytes - a.device_bytes == a.parts["batch"]
    assert more.device_bytes - a.device_bytes == 10**7 * sizes.TRACER_BYTES
    assert 0 < a.device_bytes < a.memory_bytes
    p = sizes.estimate_plan(s)
    assert p.device_bytes >= s.drift.tracers * sizes.TRACER_BYTES + s.search.grid_cells ** 2 * 8
    assert sizes.estimate_points(1000, 10).device_bytes == 1000 * sizes.TRACER_BYTES


def test_gpu_run_refused_when_the_device_has_less(monkeypatch, tmp_path):
    s = scn.with_overrides(scn.load_scenario("demo"), **{"ensemble.realizations": 1000})
    est = sizes.estimate_run(s)
    monkeypatch.delenv("TISEARCH_MEMORY_LIMIT_BYTES", raising=False)
    monkeypatch.delenv("TISEARCH_DISK_LIMIT_BYTES", raising=False)
    monkeypatch.setenv("TISEARCH_DEVICE_MEMORY_LIMIT_BYTES", str(est.device_bytes - 1))
    with pytest.raises(sizes.ResourceError, match="of GPU memory .the device has .* free.*--backend cpu"):
        sizes.check(est, tmp_path, backend="gpu")
    sizes.check(est, tmp_path, backend="cpu")  # the device's memory is not the CPU backend's concern
    monkeypatch.setenv("TISEARCH_DEVICE_MEMORY_LIMIT_BYTES", str(est.device_bytes))
    sizes.check(est, tmp_path, backend="gpu")  # just fits


def test_gpu_run_refused_on_the_command_line(tmp_path):
    out = tmp_path / "out"
    p, loaded = _cli("run", "demo", "--realizations", "100", "--backend", "gpu", "--out", str(out),
                   TISEARCH_DEVICE_MEMORY_LIMIT_BYTES="1000")
    line = p.stderr.strip()
    assert p.returncode == 2 and "\n" not in line and "Traceback" not in line, p.stderr
    assert line.startswith("tisearch: error: run demo: 100 realizations need about ") and "of GPU memory" in line
    assert "(the device has 1 kB free)" in line and not out.exists() and not loaded
