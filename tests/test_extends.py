"""Scenario inheritance (``extends``): merge semantics, chains, cycles, missing parents, shipped variants.

The shipped variants are checked against a second, independent construction of their written-out
form: the parent loaded on its own, then every setting the variant's file states applied with
:func:`tisearch.config.scenario.with_overrides` (which sets keys one by one on a resolved scenario).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tisearch.config import scenario as sc
from tisearch.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
SHIPPED_DIR = REPO / "scenarios"

BASE = """\
name = "base"
description = "the parent"

[splash]
time = 2014-03-08T00:30:00Z
polygon = [[97.0, -30.195], [98.5, -31.695], [97.0, -33.195], [95.5, -31.695]]

[search]
days = [2014-03-10, 2014-03-11]
aircraft = [3, 3]
speed_kmh = 300.0
step_s = 15.0
strategies = ["mdsmc", "dsmc", "lawnmower-hull"]

[sensor]
radius_m = 1200.0

[[reported_areas]]
day = 2014-03-10
source = "parent box"
polygon = [[97.0, -31.0], [98.0, -31.0], [98.0, -30.0], [97.0, -30.0]]

[[reported_areas]]
day = 2014-03-11
source = "parent box"
polygon = [[97.0, -31.0], [98.0, -31.0], [98.0, -30.0], [97.0, -30.0]]
"""


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _one_line(e: InputError, file: Path) -> str:
    msg = str(e)
    assert "\n" not in msg
    assert msg.startswith(f"{file}: extends: expected "), msg
    return msg


# --------------------------------------------------------------------------------------------
# Merge semantics
# --------------------------------------------------------------------------------------------
def test_child_key_replaces_parents_and_the_rest_of_the_table_is_kept(tmp_path):
    _write(tmp_path / "base.toml", BASE)
    child = _write(tmp_path / "child.toml", 'extends = "base.toml"\nname = "child"\n\n[search]\nspeed_kmh = 420.0\n')
    s = sc.load_scenario(child)
    assert s.name == "child" and s.description == "the parent"
    assert s.search.speed_kmh == 420.0  # the child's key
    assert s.search.step_s == 15.0  # the parent's key beside it, kept
    assert s.search.aircraft == (3, 3)
    assert s.sensor.radius_m == 1200.0  # a table the child does not name, kept whole
    assert s.path == str(child)


def test_lists_and_arrays_of_tables_replace_whole(tmp_path):
    _write(tmp_path / "base.toml", BASE)
    child = _write(tmp_path / "child.toml", """\
extends = "base.toml"
name = "child"

[search]
strategies = ["mdsmc"]

[[reported_areas]]
day = 2014-03-11
source = "child box"
polygon = [[97.5, -31.0], [98.0, -31.0], [98.0, -30.5], [97.5, -30.5]]
""")
    s = sc.load_scenario(child)
    assert s.search.strategies == ("mdsmc",)
    assert [r.source for r in s.reported_areas] == ["child box"]


def test_a_childs_polygon_csv_replaces_the_parents_polygon(tmp_path):
    _write(tmp_path / "base.toml", BASE)
    _write(tmp_path / "poly.csv", "lat_deg,lon_deg\n-30.0,97.0\n-30.0,98.0\n-31.0,98.0\n-31.0,97.0\n")
    child = _write(tmp_path / "child.toml",
                   'extends = "base.toml"\nname = "child"\n[splash]\npolygon_csv = "poly.csv"\n')
    s = sc.load_scenario(child)
    assert s.splash.polygon == ((97.0, -30.0), (98.0, -30.0), (98.0, -31.0), (97.0, -31.0))
    assert s.splash.time == sc.load_scenario(tmp_path / "base.toml").splash.time


def test_parent_paths_stay_relative_to_the_parents_folder(tmp_path):
    """A parent in another folder: its relative paths mean what they meant there, not in the child's."""
    text = BASE.replace('polygon = [[97.0, -30.195], [98.5, -31.695], [97.0, -33.195], [95.5, -31.695]]',
                        'polygon_csv = "poly.csv"')
    _write(tmp_path / "a" / "base.toml", text)
    _write(tmp_path / "a" / "poly.csv", "lat_deg,lon_deg\n-30.0,97.0\n-30.0,98.0\n-31.0,98.0\n")
    child = _write(tmp_path / "b" / "child.toml", 'extends = "../a/base.toml"\nname = "child"\n')
    s = sc.load_scenario(child)
    assert s.splash.polygon_csv == str(tmp_path / "a" / "poly.csv")
    assert len(s.splash.polygon) == 3


def test_a_chain_of_three(tmp_path):
    _write(tmp_path / "base.toml", BASE)
    _write(tmp_path / "mid.toml", 'extends = "base.toml"\nname = "mid"\n[search]\nstep_s = 20.0\n[sensor]\n'
           "detection_time_s = 4.0\n")
    child = _write(tmp_path / "child.toml", 'extends = "mid.toml"\nname = "child"\n[search]\nspeed_kmh = 500.0\n')
    s = sc.load_scenario(child)
    assert (s.name, s.search.speed_kmh, s.search.step_s) == ("child", 500.0, 20.0)
    assert (s.sensor.radius_m, s.sensor.detection_time_s) == (1200.0, 4.0)  # grandparent's, then parent's


def test_extending_a_shipped_scenario_by_name(tmp_path):
    child = _write(tmp_path / "mine.toml", 'extends = "demo"\nname = "mine"\n[ensemble]\nrealizations = 7\n')
    s = sc.load_scenario(child)
    assert s == sc.with_overrides(sc.load_scenario("demo"), name="mine", **{"ensemble.realizations": 7})


# --------------------------------------------------------------------------------------------
# Errors: one line naming the file and the extends field
# --------------------------------------------------------------------------------------------
def test_a_cycle_is_an_error_naming_the_file_that_closes_it(tmp_path):
    a = _write(tmp_path / "a.toml", 'extends = "b.toml"\nname = "a"\n')
    b = _write(tmp_path / "b.toml", 'extends = "a.toml"\nname = "b"\n')
    with pytest.raises(InputError) as e:
        sc.load_scenario(a)
    assert "cycle" in _one_line(e.value, b)


def test_a_file_extending_itself_is_a_cycle(tmp_path):
    a = _write(tmp_path / "a.toml", 'extends = "a.toml"\nname = "a"\n')
    with pytest.raises(InputError) as e:
        sc.load_scenario(a)
    assert "cycle" in _one_line(e.value, a)


@pytest.mark.parametrize("ref", ['"missing.toml"', '"not-a-shipped-name"', "3", '""'])
def test_a_missing_or_malformed_parent_names_file_and_field(tmp_path, ref):
    child = _write(tmp_path / "child.toml", f"extends = {ref}\nname = \"child\"\n")
    with pytest.raises(InputError) as e:
        sc.load_scenario(child)
    msg = _one_line(e.value, child)
    assert "shipped scenario" in msg


def test_cli_reports_a_missing_parent_in_one_line_and_exits_non_zero(tmp_path):
    child = _write(tmp_path / "child.toml", 'extends = "gone.toml"\nname = "child"\n')
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", TISEARCH_BACKEND="cpu")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    proc = subprocess.run([sys.executable, "-m", "tisearch", "show", str(child)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(child) in lines[0] and "extends" in lines[0] and "gone.toml" in lines[0]


# --------------------------------------------------------------------------------------------
# The shipped variants equal their fully written-out form
# --------------------------------------------------------------------------------------------
def _variants() -> list[str]:
    return [n for n in sc.SHIPPED if "extends" in tomllib.loads((SHIPPED_DIR / f"{n}.toml").read_text())]


def _written_out(name: str) -> sc.Scenario:
    """The variant built without the extends machinery: its parent, then each stated setting set on it."""
    raw = tomllib.loads((SHIPPED_DIR / f"{name}.toml").read_text())
    parent = sc.load_scenario(raw.pop("extends"))
    changes = {}
    for key, value in raw.items():
        if isinstance(value, dict):
            changes.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            changes[key] = value
    return sc.with_overrides(parent, **changes)


def test_the_area_a_variants_extend_area_a():
    assert set(_variants()) == {"mh370-area-a-leeway", "mh370-area-a-bases", "mh370-area-a-hycom", "demo-forcing"}


@pytest.mark.parametrize("name", ["mh370-area-a-leeway", "mh370-area-a-bases",  # hycom: a relative source
                                  "demo-forcing"])
def test_every_shipped_variant_equals_its_written_out_form(name):
    s = sc.load_scenario(name)
    full = _written_out(name)
    assert s == full
    assert sc.to_toml(s) == sc.to_toml(full).replace(full.path, s.path)
    # and the resolved text loads back, without extends, to the same scenario
    assert sc._build(tomllib.loads(sc.to_toml(s)), s.path, None) == s


def test_the_variants_differ_from_area_a_only_where_they_say():
    a = sc.load_scenario("mh370-area-a")
    for name in _variants():
        raw = tomllib.loads((SHIPPED_DIR / f"{name}.toml").read_text())
        if raw["extends"] != "mh370-area-a":
            continue
        stated = {f"{k}.{kk}" for k, v in raw.items() if isinstance(v, dict) for kk in v}
        stated |= {k for k, v in raw.items() if not isinstance(v, dict)}
        s = sc.load_scenario(name)
        differ = {f"{sec}.{f}" for sec in sc._SECTIONS for f in vars(getattr(s, sec))
                  if getattr(getattr(s, sec), f) != getattr(getattr(a, sec), f)}
        differ |= {k for k in ("name", "description", "reported_areas", "aircraft") if getattr(s, k) != getattr(a, k)}
        assert differ <= stated, (name, differ - stated)
        assert s.reported_areas == a.reported_areas and s.splash == a.splash
