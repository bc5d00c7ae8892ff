"""benchmarks/records.py: records written, read back, and the latest one per machine and benchmark tabled."""

import importlib.util
import json
import pathlib

import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "records.py"
_spec = importlib.util.spec_from_file_location("bench_records", _PATH)
records = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(records)

EPYC = {"cpu_model": "AMD EPYC", "cores": 2}
XEON = {"cpu_model": "Intel Xeon", "cores": 16}
SHA = {"hash": "0123456789abcdef0123456789abcdef01234567", "dirty": False}


def _write(root, date, mach, value, name="bench_x", purpose="speed"):
    return records.write_record(name, purpose, f"python benchmarks/speed/{name}.py", {"rate": value},
                                {"rate": "M/s"}, date=date, machine_info=mach, commit_info=SHA, root=root)


def test_round_trip_keeps_every_field(tmp_path):
    p = records.write_record("bench_x", "accuracy", "python x.py --n 3", {"median": 0.304, "p90": 1.11, "ok": "yes"},
                             {"median": "km", "p90": "km"}, notes="n", root=tmp_path)
    assert p.parent == tmp_path / "accuracy" / "bench_x" and p.suffix == ".json"
    assert not list(p.parent.glob(".tmp_*"))
    (rec,) = records.load_records("accuracy", root=tmp_path)
    assert rec["figures"] == {"median": 0.304, "p90": 1.11, "ok": "yes"}
    assert rec["units"] == {"median": "km", "p90": "km"}
    assert rec["command"] == "python x.py --n 3" and rec["notes"] == "n" and rec["purpose"] == "accuracy"
    assert rec["date"].endswith("Z") and rec["date"][4] == "-"
    assert isinstance(rec["machine"]["cores"], int) and rec["machine"]["cpu_model"]
    assert set(rec["versions"]) == {"python", "taichi", "numpy"}
    assert set(rec["commit"]) == {"hash", "dirty"}
    assert records.load_records("speed", root=tmp_path) == []
    assert json.loads(p.read_text())["name"] == "bench_x"


def test_results_root_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(records.ENV_ROOT, str(tmp_path / "elsewhere"))
    p = records.write_record("bench_y", "diagnostics", "c", {"n": 1})
    assert p.is_relative_to(tmp_path / "elsewhere")
    assert [r["name"] for r in records.load_records()] == ["bench_y"]


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ValueError, match="purpose"):
        records.write_record("b", "speedy", "c", {"n": 1}, root=tmp_path)
    with pytest.raises(ValueError, match="units"):
        records.write_record("b", "speed", "c", {"n": 1}, {"m": "s"}, root=tmp_path)
    with pytest.raises(ValueError, match="name"):
        records.write_record("../b", "speed", "c", {"n": 1}, root=tmp_path)
    import numpy as np

    q = records.write_record("b", "speed", "c", {"nan": float("nan"), "f32": np.float32(0.5), "i": np.int64(3)},
                             root=tmp_path)
    assert json.loads(q.read_text())["figures"] == {"nan": None, "f32": 0.5, "i": 3}
    (tmp_path / "speed" / "b").mkdir(parents=True, exist_ok=True)
    (tmp_path / "speed" / "b" / "x.json").write_text("{")
    with pytest.raises(ValueError, match="x.json"):
        records.load_records("speed", root=tmp_path)


def test_tables_take_the_latest_record_per_machine_and_benchmark(tmp_path):
    _write(tmp_path, "2026-12-24T10:00:00Z", EPYC, 1.5)
    _write(tmp_path, "2026-12-24T16:30:00Z", EPYC, 2.5)
    _write(tmp_path, "2026-12-23T09:00:00Z", EPYC, 0.5)
    _write(tmp_path, "2026-12-25T08:00:00Z", XEON, 7.25)
    _write(tmp_path, "2026-12-20T08:00:00Z", XEON, 6.0)
    _write(tmp_path, "2026-12-26T08:00:00Z", XEON, 99.0, purpose="accuracy")
    latest = records.latest_per_machine(records.load_records("speed", root=tmp_path))
    assert latest[("AMD EPYC", 2)]["bench_x"]["figures"]["rate"] == 2.5
    assert latest[("Intel Xeon", 16)]["bench_x"]["figures"]["rate"] == 7.25
    md = records.markdown_tables("speed", root=tmp_path)
    assert md.count("### ") == 2 and "### AMD EPYC, 2 cores" in md and "### Intel Xeon, 16 cores" in md
    epyc, xeon = md.split("### Intel Xeon")
    assert "| 2.5 | M/s | 2026-12-24T16:30:00Z | 0123456 |" in epyc
    assert "1.5" not in epyc and "0.5" not in epyc and "7.25" not in epyc
    assert "7.25" in xeon and "| 6 |" not in xeon and "99" not in xeon
    assert md.count("| bench_x |") == 2
    assert records.markdown_tables("studies", root=tmp_path) == ""


def test_size_tag_names_counts_exactly():
    assert [records.size_tag(n) for n in (10000, 1e5, 10**6, 250000, 12345, 500, 2)] == \
        ["1e4", "1e5", "1e6", "2.5e5", "1.2345e4", "500", "2"]


# scripts that measure nothing of their own: run_peer.py is the peers' worker in the side venv (its figures
# go to its callers' records); bench_mismatch_routes.py is another owner's and does not write one yet
_NO_RECORD = {"run_peer.py"}


def test_every_benchmark_script_writes_its_record_under_its_name_and_folder():
    import ast

    bench = _PATH.parent
    scripts = [p for folder in records.PURPOSES for p in sorted((bench / folder).rglob("*.py"))
               if not p.name.startswith("_") and p.name not in _NO_RECORD]
    assert len(scripts) > 25
    for p in scripts:
        calls = [n for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, ast.Call)
                 and getattr(n.func, "id", getattr(n.func, "attr", None)) == "write_record"]
        assert calls, f"{p.relative_to(bench)} writes no record"
        purpose = p.relative_to(bench).parts[0]
        for c in calls:
            name, purp = (a.value if isinstance(a, ast.Constant) else None for a in c.args[:2])
            if isinstance(c.args[0], ast.Name):  # a name chosen at run time: every string the script assigns it
                name = {n.value.body.value for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, ast.Assign)
                        and getattr(n.targets[0], "id", None) == c.args[0].id and isinstance(n.value, ast.IfExp)}
                name |= {n.value.orelse.value for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, ast.Assign)
                         and getattr(n.targets[0], "id", None) == c.args[0].id and isinstance(n.value, ast.IfExp)}
                assert name and all(v == p.stem or v.startswith(p.stem + "_") for v in name), (p, name)
                name = p.stem
            assert name == p.stem, f"{p.relative_to(bench)}: record named {name!r}"
            # bench_peers measures speed and accuracy at once: its throughputs go to speed/
            assert purp == purpose or (purp is None and p.stem == "bench_peers"), f"{p.relative_to(bench)}: {purp!r}"


def test_records_of_the_same_second_are_kept_in_order(tmp_path):
    paths = [_write(tmp_path, "2026-12-24T10:00:00Z", EPYC, v) for v in (1.0, 2.0, 3.0)]
    assert len(set(paths)) == 3 and [p.name for p in paths][1:] == [
        "20261224T100000Z_amd-epyc-2c.1.json", "20261224T100000Z_amd-epyc-2c.2.json"]
    assert not list(paths[0].parent.glob(".tmp_*"))
    assert [r["figures"]["rate"] for r in records.load_records("speed", root=tmp_path)] == [1.0, 2.0, 3.0]
    latest = records.latest_per_machine(records.load_records("speed", root=tmp_path))
    assert latest[("AMD EPYC", 2)]["bench_x"]["figures"]["rate"] == 3.0


def test_a_devices_records_make_their_own_table_beside_the_cpus(tmp_path):
    _write(tmp_path, "2026-12-24T10:00:00Z", EPYC, 12.5)
    dev = "gpu (vulkan: llvmpipe (LLVM 15.0.6, 256 bits), software)"
    records.write_record("bench_x", "speed", "python benchmarks/speed/bench_x.py --backend gpu", {"rate": 0.9},
                         {"rate": "M/s"}, date="2026-12-24T11:00:00Z", machine_info=EPYC, commit_info=SHA,
                         root=tmp_path, device=dev)
    latest = records.latest_per_machine(records.load_records("speed", root=tmp_path))
    assert latest[("AMD EPYC", 2)]["bench_x"]["figures"]["rate"] == 12.5  # the later device record does not replace it
    assert latest[(f"AMD EPYC, device {dev}", 2)]["bench_x"]["figures"]["rate"] == 0.9
    md = records.markdown_tables("speed", root=tmp_path)
    assert md.count("### ") == 2 and f"### AMD EPYC, device {dev}, 2 cores" in md


def test_pattern_table_takes_each_case_from_the_latest_record_holding_it(tmp_path):
    """The patterns how-to's table: a later record of other cases adds columns and leaves the earlier ones; a
    later record of the same case replaces it; fractions and standard errors as the record holds them."""
    path = _PATH.parent / "studies" / "pattern_table.py"
    spec = importlib.util.spec_from_file_location("bench_pattern_table", path)
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)

    def write(date, command, figures):
        records.write_record("pattern_table", "studies", command, figures, {}, date=date, machine_info=EPYC,
                             commit_info=SHA, root=tmp_path)

    write("2026-01-01T00:00:00Z", "python pattern_table.py --realizations 4",
          {"demo_optimum": 100.0, "demo_planner_success": 90.0, "demo_planner_sem": 1.0,
           "demo_planner_fraction": 0.9})
    write("2026-01-02T00:00:00Z", "python pattern_table.py --cases a --big-realizations 2",
          {"mh370_area_a_day1_optimum": 80.0, "mh370_area_a_day1_planner_success": 60.0,
           "mh370_area_a_day1_planner_sem": None, "mh370_area_a_day1_planner_fraction": 0.75})
    text = table.latest_table(root=tmp_path)
    assert "| strategy | demo (4) | A, day 1 (2) |" in text
    assert "| `planner` | 90.0 ± 1.0 (0.90) | 60.0 (0.75) |" in text
    assert "pattern-cs" not in text  # a strategy no record holds has no row
    write("2026-01-03T00:00:00Z", "python pattern_table.py --realizations 8",
          {"demo_optimum": 100.0, "demo_planner_success": 95.0, "demo_planner_sem": 0.5,
           "demo_planner_fraction": 0.95})
    text = table.latest_table(root=tmp_path)
    assert "| `planner` | 95.0 ± 0.5 (0.95) | 60.0 (0.75) |" in text and "demo (8)" in text
    assert table.latest_table(root=tmp_path / "none").startswith("*No pattern_table record")
