"""Fixtures and builders shared by the test files.

Backend
    ``cpu_f32``, ``cpu_f64``: Taichi started on the CPU in that precision before each test of a module that says
    ``pytestmark = pytest.mark.usefixtures("cpu_f64")``; ``cpu_f32_module``, ``cpu_f64_module``: the same once,
    for a module-scoped fixture that launches kernels.
Environment
    ``cpu_env``: ``TISEARCH_BACKEND=cpu`` for commands run in this process through ``tisearch.cli.main``;
    ``child_env()``: the environment of a ``python -m tisearch`` child process on this source tree;
    ``cache_dir``: ``TISEARCH_CACHE`` pointed at an empty folder of the test's own.
Tiny scenarios
    ``currents_ds``, ``write_nc``, ``scenario_text``: a small CMEMS-layout ocean and a scenario over it, one
    setting replaceable at a time (``from conftest import scenario_text``); ``tiny_ocean_nc``: that ocean
    written once a session; ``resume_scenario``, ``resume_reference_run``, ``resume_reference``: a 3-batch
    scenario and its uninterrupted run, what resumed and distributed runs are compared with.
Field diagnostics
    ``rms``, ``div_vort`` (divergence and vorticity on the sphere), ``grid``: for the synthetic ocean's tests.
The bad-input contract
    ``one_line``, ``check``, ``tree``: exit status 2, one line naming file and field, nothing written.
CI
    A test marked ``ci_required`` that skips (a missing tool, another numerical stack) fails instead where
    ``TISEARCH_CI=1`` (``.ci/run`` sets it), so CI cannot pass without running it.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

REPO = Path(__file__).resolve().parents[1]
SPLASH = [[97.79, -30.88], [98.21, -30.88], [98.21, -30.52], [97.79, -30.52]]
TIMES = np.arange(np.datetime64("2014-03-08T00", "ns"), np.datetime64("2014-03-12T03", "ns"),
                  np.timedelta64(3, "h"))


# ----------------------------------------------------------------------------- CI


def _in_ci() -> bool:
    return os.environ.get("TISEARCH_CI", "").strip() not in ("", "0")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.skipped and _in_ci() and item.get_closest_marker("ci_required") is not None:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"TISEARCH_CI=1: this test must run in CI, it skipped: {reason}"


# ----------------------------------------------------------------------------- backend


def _init(precision: str):
    from tisearch import backend

    return backend.init("cpu", precision)


@pytest.fixture
def cpu_f32():
    """Taichi on the CPU, float32 positions and grids."""
    return _init("f32")


@pytest.fixture
def cpu_f64():
    """Taichi on the CPU, float64 positions and grids."""
    return _init("f64")


@pytest.fixture(scope="module")
def cpu_f32_module():
    """:func:`cpu_f32` once for a module-scoped fixture."""
    return _init("f32")


@pytest.fixture(scope="module")
def cpu_f64_module():
    """:func:`cpu_f64` once for a module-scoped fixture."""
    return _init("f64")


# ----------------------------------------------------------------------------- environment


@pytest.fixture
def cpu_env(monkeypatch):
    """The CPU backend for commands run in this process (``tisearch.cli.main``)."""
    monkeypatch.setenv("TISEARCH_BACKEND", "cpu")
    monkeypatch.setenv("TI_SKIP_VERSION_CHECK", "ON")


def child_env(**extra: str) -> dict[str, str]:
    """The environment of a ``python -m tisearch`` child: this source tree first on its path, the CPU backend."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", TISEARCH_BACKEND="cpu", **extra)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    return env


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    """``TISEARCH_CACHE`` pointed at ``tmp_path / "cache"`` (not made: the code under test makes it)."""
    path = tmp_path / "cache"
    monkeypatch.setenv("TISEARCH_CACHE", str(path))
    return path


# ----------------------------------------------------------------------------- tiny scenarios


def currents_ds(times=TIMES, lon=None, lat=None, units="m/s", fill=None, dims=("time", "lat", "lon")) -> xr.Dataset:
    """A small CMEMS-layout ocean (uo/vo) over 95-101 E, 34-28 S: a slow gyre, m/s."""
    lon = np.arange(95.0, 101.01, 0.25) if lon is None else np.asarray(lon, float)
    lat = np.arange(-34.0, -27.99, 0.25) if lat is None else np.asarray(lat, float)
    t = np.asarray(times)
    X, Y = np.meshgrid(np.radians(lon - 98.0), np.radians(lat + 31.0))
    u = 0.2 * np.sin(2 * Y) * np.ones((t.size, 1, 1))
    v = -0.2 * np.sin(2 * X) * np.ones((t.size, 1, 1))
    if fill is not None:
        u, v = fill(lon, lat, u), fill(lon, lat, v)
    coords = {"time": ("time", t), "lat": ("lat", lat, {"units": "degrees_north"}),
              "lon": ("lon", lon, {"units": "degrees_east"})}
    sel = tuple(slice(None) if d in dims else 0 for d in ("time", "lat", "lon"))
    uo = (dims, u[sel].astype(np.float32), {"units": units, "standard_name": "eastward_sea_water_velocity"})
    vo = (dims, v[sel].astype(np.float32), {"units": units, "standard_name": "northward_sea_water_velocity"})
    return xr.Dataset({"uo": uo, "vo": vo}, coords={k: c for k, c in coords.items() if k in dims})


def write_nc(path: Path, ds: xr.Dataset) -> Path:
    ds.to_netcdf(path)
    return path


def polygon(poly) -> str:
    return "[" + ", ".join(f"[{lon}, {lat}]" for lon, lat in poly) + "]"


def scenario_text(currents, splash=SPLASH, **over) -> str:
    """A tiny scenario; ``over`` replaces one line: key 'section.name' -> TOML text (None drops it)."""
    lines = {
        "name": '"tiny"', "description": '"bad-input test scenario"',
        "currents.source": json.dumps(str(currents)),
        "splash.time": "2014-03-08T00:30:00Z", "splash.polygon": polygon(splash),
        "drift.tracers": "500", "drift.dt_s": "3600.0", "drift.margin_deg": "1.0",
        "search.days": "[2014-03-10, 2014-03-11]", "search.aircraft": "[2, 2]",
        "search.window_start_utc": '"14:00"', "search.window_end_utc": '"14:20"',
        "search.speed_kmh": "380.0", "search.step_s": "60.0", "search.grid_cells": "32",
        "search.strategies": '["mdsmc"]', "search.domain_margin_km": "30.0",
        "sensor.radius_m": "1500.0", "targets.count": "20",
        "ensemble.realizations": "1", "ensemble.seed": "7",
    }
    extra = {k: v for k, v in over.items() if k not in lines}
    lines.update({k: v for k, v in over.items() if k in lines})
    lines.update(extra)
    top = [f"{k} = {v}" for k, v in lines.items() if "." not in k and v is not None]
    sections: dict[str, list[str]] = {}
    for k, v in lines.items():
        if "." in k and v is not None:
            sec, key = k.split(".", 1)
            sections.setdefault(sec, []).append(f"{key} = {v}")
    return "\n".join(top) + "\n" + "".join(f"\n[{s}]\n" + "\n".join(kv) + "\n" for s, kv in sections.items())


def incident_head(wind: bool = True, strategies: bool = True) -> str:
    """The top of a one-day incident scenario on the synthetic ocean, up to its ``[[hypotheses]]`` tables.

    The bad-input tests of every incident kind append one hypothesis table (or several) to it.
    """
    return ('name = "bad"\n[currents]\nsource = "synthetic"\n' + ('[wind]\nsource = "synthetic"\n' if wind else "")
            + "[splash]\ntime = 2014-03-20T08:00:00Z\n[search]\ndays = [2014-03-20]\naircraft = [1]\n"
            + ('strategies = ["mdsmc"]\n' if strategies else ""))


def demo_sightings(candidates: int = 3000, error_km: float = 10.0) -> str:
    """The demo with one debris find 47.5 h after its splash time, as a sightings hypothesis of ``candidates``
    origins over the splash region (scenario text)."""
    return f"""
extends = "demo"
name = "demo-sightings"
description = "the demo with one debris find"
[drift]
tracers = 400
[[hypotheses]]
kind = "sightings"
time_start = 2014-03-08T00:30:00Z
polygon = [[97.0, -31.5], [99.0, -31.5], [99.0, -29.8], [97.0, -29.8]]
candidates = {candidates}
[[hypotheses.finds]]
lon_deg = 98.1
lat_deg = -30.7
time = 2014-03-10T00:00:00Z
error_km = {error_km!r}
"""


@pytest.fixture(scope="session")
def tiny_ocean_nc(tmp_path_factory) -> Path:
    """:func:`currents_ds` written once a session (read only: a test that changes it writes its own)."""
    return write_nc(tmp_path_factory.mktemp("tiny-ocean") / "ocean.nc", currents_ds())


@pytest.fixture(scope="module")
def resume_scenario(tmp_path_factory) -> Path:
    """3 realizations in 3 batches, two strategies: a run that can be stopped between batches."""
    d = tmp_path_factory.mktemp("resume")
    nc = write_nc(d / "ocean.nc", currents_ds())
    p = d / "tiny.toml"
    p.write_text(scenario_text(nc, **{"ensemble.realizations": "3", "ensemble.batch": "1",
                                      "search.strategies": '["mdsmc", "lawnmower-hull"]',
                                      "search.window_end_utc": '"14:30"', "targets.count": "50"}))
    return p


@pytest.fixture(scope="module")
def resume_reference_run(resume_scenario, tmp_path_factory) -> Path:
    """The uninterrupted run's output folder (one process)."""
    from tisearch import cli

    out = tmp_path_factory.mktemp("ref") / "out"
    assert cli.main(["run", str(resume_scenario), "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def resume_reference(resume_reference_run) -> xr.Dataset:
    return load_nc(resume_reference_run / "results.nc")


VOLATILE = {"runtime_s", "history"}  # attributes that differ between any two runs


def load_nc(path) -> xr.Dataset:
    """A NetCDF file read whole into memory (the file closed)."""
    with xr.open_dataset(path) as ds:
        return ds.load()


def assert_identical(a: xr.Dataset, b: xr.Dataset) -> None:
    """Same variables, coordinates and attributes, every array bit for bit."""
    assert set(a.variables) == set(b.variables)
    for name in a.variables:
        x, y = a[name].values, b[name].values
        assert x.dtype == y.dtype and x.shape == y.shape, name
        if x.dtype.kind in "mM":
            x, y = x.view("int64"), y.view("int64")
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
            assert np.array_equal(x.view(f"u{x.itemsize}"), y.view(f"u{y.itemsize}")), f"{name}: not bit for bit"
        else:
            assert np.array_equal(x, y), name
    # compared as text: NaN attributes equal each other there
    assert {k: repr(v) for k, v in a.attrs.items() if k not in VOLATILE} == \
        {k: repr(v) for k, v in b.attrs.items() if k not in VOLATILE}


# ----------------------------------------------------------------------------- field diagnostics


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def div_vort(u, v, lon, lat):
    """Centred-difference divergence and vorticity on the sphere (1/s), interior points only."""
    from tisearch.ocean.synth import EARTH_RADIUS_M as R

    lam, phi = np.radians(lon), np.radians(lat)
    c = np.cos(phi)[:, None]
    div = (np.gradient(u, lam, axis=1) + np.gradient(v * c, phi, axis=0)) / (R * c)
    vort = (np.gradient(v, lam, axis=1) - np.gradient(u * c, phi, axis=0)) / (R * c)
    return div[1:-1, 1:-1], vort[1:-1, 1:-1]


def grid(lon0, lon1, lat0, lat1, res):
    """1-D longitudes and latitudes (deg) at ``res`` deg and their 2-D mesh."""
    lon, lat = np.arange(lon0, lon1, res), np.arange(lat0, lat1, res)
    return lon, lat, *np.meshgrid(lon, lat)


# ----------------------------------------------------------------------------- the bad-input contract


def tree(root: Path) -> dict:
    """Every file under root with its content hash: to prove nothing was written or changed."""
    out = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
    return out


def one_line(rc: int, out: str, err: str) -> str:
    assert rc == 2, f"exit {rc}\nstdout:\n{out}\nstderr:\n{err}"
    assert "Traceback" not in out + err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("tisearch: error: "), lines[0]
    return lines[0][len("tisearch: error: "):]


def check(capsys, root: Path, argv, file: str, field: str, expected: str | None = None) -> str:
    """Run the CLI in-process and check the bad-input contract; returns the message."""
    from tisearch import cli

    earlier = root / "earlier"
    earlier.mkdir(exist_ok=True)
    (earlier / "results.nc").write_bytes(b"earlier results")
    before = tree(root)
    capsys.readouterr()
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    msg = one_line(rc, out, err)
    parts = msg.split(": ")
    assert file in parts[0], msg
    assert field in parts[1], msg
    assert "expected" in msg, msg
    if expected is not None:
        assert expected in msg, msg
    assert tree(root) == before, "files were written or changed"
    return msg
