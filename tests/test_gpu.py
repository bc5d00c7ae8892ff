"""The GPU path against the CPU, for the day a GPU is at hand (``pytest -m gpu``).

Each comparison runs the GPU and the CPU in separate processes (Taichi holds one architecture per
process). Skipped where no CUDA or Vulkan device is found; ``benchmarks/gpu_check.sh`` runs these
with the GPU benchmarks.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import xarray as xr

pytestmark = pytest.mark.gpu


def _gpu_available() -> bool:
    code = "from tisearch import backend; import sys; sys.exit(0 if backend.init('gpu').is_gpu else 1)"
    try:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120).returncode == 0
    except subprocess.TimeoutExpired:
        return False


@pytest.fixture(scope="module", autouse=True)
def _need_gpu():
    if not _gpu_available():
        pytest.skip("no CUDA or Vulkan device")


def _python(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         check=True, env={**os.environ, "TISEARCH_QUIET": "1"})
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_dct_on_gpu_matches_scipy():
    got = _python("""
        import json, numpy as np, scipy.fft
        from tisearch import backend
        backend.init('gpu', 'f32')
        from tisearch.search.dct_taichi import TaichiDCT2
        a = np.random.default_rng(0).standard_normal((3, 256, 512)).astype(np.float32)
        d = TaichiDCT2(3, 256, 512, dtype=np.float32)
        ref = scipy.fft.dctn(a, type=2, norm='ortho', axes=(1, 2))
        err = float(np.abs(d.forward(a) - ref).max() / np.abs(ref).max())
        print(json.dumps({'err': err}))
    """)
    assert got["err"] < 1e-5


@pytest.mark.parametrize("precision,tol_m", [("f64", 1e-3), ("f32", 5.0)])
def test_drift_on_gpu_matches_cpu(tmp_path, precision, tol_m):
    pts = tmp_path / "pts.csv"
    rng = np.random.default_rng(3)
    np.savetxt(pts, np.column_stack([rng.uniform(96, 100, 2000), rng.uniform(-36, -32, 2000)]), delimiter=",",
               header="lon,lat", comments="", fmt="%.5f")
    from tisearch.ocean import synth

    ocean = str(synth.ensure_default())
    ends = {}
    for b in ("cpu", "gpu"):
        out = tmp_path / f"{b}.nc"
        subprocess.run([sys.executable, "-m", "tisearch", "drift", "--currents", ocean, "--points", str(pts),
                        "--start", "2014-03-08T00:00", "--until", "2014-03-12T00:00", "--backend", b,
                        "--precision", precision, "--out", str(out)], check=True, capture_output=True)
        with xr.open_dataset(out) as ds:
            ends[b] = np.column_stack([ds["lon"].values[:, -1], ds["lat"].values[:, -1]])
    dlon = (ends["gpu"][:, 0] - ends["cpu"][:, 0]) * 111e3 * np.cos(np.radians(ends["cpu"][:, 1]))
    dlat = (ends["gpu"][:, 1] - ends["cpu"][:, 1]) * 111e3
    assert np.nanmax(np.hypot(dlon, dlat)) < tol_m


def test_search_on_gpu_finds_what_cpu_finds(tmp_path):
    success = {}
    for b in ("cpu", "gpu"):
        out = tmp_path / b
        subprocess.run([sys.executable, "-m", "tisearch", "run", "demo", "--realizations", "2", "--no-progress",
                        "--backend", b, "--out", str(out)], check=True, capture_output=True)
        with xr.open_dataset(out / "results.nc") as ds:
            success[b] = ds["success"].values[:, :, -1].mean(axis=1)
    # the same targets and thresholds; only floating-point paths differ (power-of-two grid, Taichi DCT)
    np.testing.assert_allclose(success["gpu"], success["cpu"], atol=0.05)
