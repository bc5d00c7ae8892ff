"""The pattern table: each IAMSAR pattern's success and fraction of the optimum beside the planner and the matched
lawnmower.

    python benchmarks/studies/pattern_table.py [--cases demo,yacht-perth,datum,a,b,p] [--realizations 4]
        [--big-realizations 1] [--chunk 3]
    python benchmarks/studies/pattern_table.py --cases a-all,b-all,p-all --big-realizations 1 --chunk 9

Runs ``python -m tisearch run CASE --strategies ... --realizations R --workers 1 --optimum`` on the demo, the mixed
incident yacht-perth (a datum and a route), a plain datum case (``datum``: yacht-perth's datum hypothesis alone, a
scenario in a temporary folder that ``extends`` it), and the first search day of mh370-area-a, -b and -p (scenarios
that ``extend`` the shipped ones with their first day, fleet and reported area only, so that a run stays within a
few minutes on two cores) or their whole search (``a-all``, ``b-all``, ``p-all``; area P's search without
delay), a few strategies per run (the
same seed: the same targets for every strategy). Reads each strategy's mean final success and standard error from
report.md and the whole search's optimum from the results (``optimal_pos``, the upper estimate;
``optimal_pos_lower`` where the file has it): a strategy's fraction of the optimum is its mean final success over
the optimum by the last window's end. Writes the record ``benchmarks/results/studies/pattern_table`` with figures
``<case>_<strategy>_success`` and ``_sem`` (percent), ``<case>_<strategy>_fraction`` (and ``_fraction_lower``) and
``<case>_optimum`` (``_optimum_lower``). ``latest_table`` turns the records into the patterns how-to's table; the
docs build loads this file by path for it, so its imports at the top are the standard library's.
"""

import argparse
import importlib.util
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import tomllib

REPO = Path(__file__).resolve().parents[2]
STRATEGIES = ("planner", "lawnmower-matched", "patterns-mixed", "pattern-ps", "pattern-cs", "pattern-ts",
              "pattern-ss", "pattern-vs", "iamsar-hand")
BIG = {"a": "mh370-area-a", "b": "mh370-area-b", "p": "mh370-area-p"}
WHOLE = {f"{k}-all": v for k, v in BIG.items()}  # the shipped area's whole search, every day (minutes a run)
# column heads of the docs' table, by the record's case key (the label with - as _)
HEADS = {"demo": "demo", "yacht_perth": "yacht-perth", "yacht_perth_datum": "datum",
         **{f"{v}_day1".replace("-", "_"): f"{k.upper()}, day 1" for k, v in BIG.items()},
         **{v.replace("-", "_"): f"{k[0].upper()}, whole search" for k, v in WHOLE.items()}}
ROW = re.compile(r"^\| ([\w:.=-]+) \| ([0-9.]+) \| [^|]* \| [^|]* \| [^|]* \| ([0-9.–-]+) \|")


def first_day(name: str, folder: Path) -> Path:
    """A scenario extending the shipped ``name`` with its first search day only (fleet and reported area)."""
    d = tomllib.loads((REPO / "scenarios" / f"{name}.toml").read_text())
    day = d["search"]["days"][0]
    lines = [f'extends = "{name}"', f'name = "{name}-day1"', "", "[search]", f"days = [{day.isoformat()}]",
             f"aircraft = [{d['search']['aircraft'][0]}]", "delays_days = [0]"]
    for r in d.get("reported_areas", []):
        if r["day"] == day:
            lines += ["", "[[reported_areas]]", f"day = {day.isoformat()}", f'source = "{r.get("source", "")}"',
                      f"polygon = {[[float(a), float(b)] for a, b in r['polygon']]}"]
    path = folder / f"{name}-day1.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def datum_case(folder: Path) -> Path:
    """A plain datum case: yacht-perth with its datum hypothesis alone (its last reported position, weight 1)."""
    d = tomllib.loads((REPO / "scenarios" / "yacht-perth.toml").read_text())
    h = next(x for x in d["hypotheses"] if x["kind"] == "datum")
    lines = ['extends = "yacht-perth"', 'name = "yacht-perth-datum"',
             'description = "yacht-perth with its datum hypothesis alone"', "", "[[hypotheses]]"]
    for k, v in h.items():
        if k == "weight":
            v = 1.0
        lines.append(f"{k} = " + (v.strftime("%Y-%m-%dT%H:%M:%SZ") if hasattr(v, "strftime") else
                                  f'"{v}"' if isinstance(v, str) else repr(v)))
    path = folder / "yacht-perth-datum.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def optimum(out: Path) -> tuple[float, float | None]:
    """The whole search's optimum by the last window's end from a run's results: the upper estimate
    (``optimal_pos``) and the lower one (``optimal_pos_lower``, None where the file has none)."""
    import numpy as np
    import xarray as xr

    with xr.open_dataset(out / "results.nc") as ds:
        upper = float(np.asarray(ds["optimal_pos"].values, float)[-1])
        lower = float(np.asarray(ds["optimal_pos_lower"].values, float)[-1]) if "optimal_pos_lower" in ds else None
    return upper, lower


def run(scenario: str, strategies, realizations: int, out: Path) -> tuple[dict, tuple]:
    """Mean final success and its standard error (percent) of each strategy, from the run's report.md, and the
    whole search's optimum (:func:`optimum`)."""
    cmd = [sys.executable, "-m", "tisearch", "run", scenario, "--strategies", ",".join(strategies),
           "--realizations", str(realizations), "--workers", "1", "--out", str(out), "--no-progress", "--overwrite",
           "--optimum"]
    print(" ".join(cmd[1:]), flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)
    if not (out / "results.nc").exists():  # a scenario of several delays (area P): the search without one
        out = out / "delay-00d"
    got = {}
    for line in (out / "report.md").read_text().splitlines():
        m = ROW.match(line)
        if m and m.group(1) in strategies and m.group(1) not in got:
            sem = m.group(3)
            got[m.group(1)] = (float(m.group(2)), float(sem) if re.fullmatch(r"[0-9.]+", sem) else None)
    return got, optimum(out)


def main():
    import _benchmarks  # noqa: F401  (puts benchmarks/ on the path, for records)
    from records import this_command, write_record

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="demo,yacht-perth,datum,a,b,p")
    ap.add_argument("--realizations", type=int, default=4, help="demo, yacht-perth and the datum case")
    ap.add_argument("--big-realizations", type=int, default=1, help="areas A, B, P (first day or whole search)")
    ap.add_argument("--chunk", type=int, default=3, help="strategies per run")
    ap.add_argument("--strategies", default=",".join(STRATEGIES))
    args = ap.parse_args()
    names = args.strategies.split(",")
    figures, units, table = {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for case in args.cases.split(","):
            scen = (str(first_day(BIG[case], tmp)) if case in BIG else str(datum_case(tmp)) if case == "datum"
                    else WHOLE.get(case, case))
            reals = args.big_realizations if case in BIG or case in WHOLE else args.realizations
            label = (BIG[case] + "-day1" if case in BIG else "yacht-perth-datum" if case == "datum"
                     else WHOLE.get(case, case))
            for k in range(0, len(names), args.chunk):
                got, (upper, lower) = run(scen, names[k:k + args.chunk], reals, tmp / f"{case}-{k}")
                key0 = label.replace("-", "_")
                figures[f"{key0}_optimum"], units[f"{key0}_optimum"] = 100.0 * upper, "%"
                if lower is not None:
                    figures[f"{key0}_optimum_lower"], units[f"{key0}_optimum_lower"] = 100.0 * lower, "%"
                for s, (mean, sem) in got.items():
                    key = f"{label}_{s}".replace("-", "_")
                    figures[f"{key}_success"], figures[f"{key}_sem"] = mean, sem
                    units[f"{key}_success"] = units[f"{key}_sem"] = "%"
                    frac = mean / (100.0 * upper) if upper > 0 else None
                    frac_lo = mean / (100.0 * lower) if lower else None
                    figures[f"{key}_fraction"], units[f"{key}_fraction"] = frac, "1"
                    if lower is not None:
                        figures[f"{key}_fraction_lower"], units[f"{key}_fraction_lower"] = frac_lo, "1"
                    table.setdefault(label, {})[s] = (mean, sem, reals, frac, frac_lo)
    print(f"{'case':24s}" + "".join(f"{s:>22s}" for s in names))
    for label, row in table.items():
        print(f"{label:24s}" + "".join(f"{row[s][0]:14.1f} ({row[s][3]:.3f})" if s in row and row[s][3] is not None
                                       else f"{'':22s}" for s in names))
    write_record("pattern_table", "studies", this_command(), figures, units=units,
                 notes=f"mean final success over {args.realizations} realizations (demo, yacht-perth, the datum "
                       f"case) and {args.big_realizations} (the first search day of areas A, B, P); sem: its "
                       "standard error (None for one realization); fraction: mean final success over the whole "
                       "search's optimum by the last window's end (run --optimum: optimal_pos, the upper estimate; "
                       "_lower: over optimal_pos_lower where the results have it); run --workers 1")


def _realizations(command: str, case: str) -> int:
    """The realizations a record's command gave ``case`` (the script's defaults where it names none)."""
    big = case.startswith("mh370_area")
    m = re.search(r"--big-realizations[ =](\d+)" if big else r"--realizations[ =](\d+)", command)
    return int(m.group(1)) if m else (1 if big else 4)


def latest_table(root=None) -> str:
    """The docs' pattern table: for each case (column) the latest ``pattern_table`` record that holds it (records
    under ``root``, by default benchmarks/results), each strategy's mean final success ± its standard error and,
    in brackets, its fraction of the optimum; or a line saying there is none."""
    spec = importlib.util.spec_from_file_location("tisearch_benchmark_records", Path(__file__).parent.parent
                                                  / "records.py")
    records = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(records)
    recs = sorted((r for r in records.load_records("studies", root=root) if r["name"] == "pattern_table"),
                  key=lambda r: r.get("date") or "")
    source = {}
    for r in recs:
        for case in HEADS:
            if f"{case}_optimum" in r["figures"]:
                source[case] = r
    if not source:
        return "*No pattern_table record is stored under `benchmarks/results/studies/` yet.*"
    cases = list(source)
    head = [f"{HEADS[c]} ({_realizations(source[c].get('command', ''), c)})" for c in cases]
    rows = ["| strategy | " + " | ".join(head) + " |", "|---" * (len(cases) + 1) + "|",
            "| optimum (%) | " + " | ".join(f"{source[c]['figures'][f'{c}_optimum']:.1f}" for c in cases) + " |"]
    for s in STRATEGIES:
        key = s.replace("-", "_")
        cells = []
        for c in cases:
            f = source[c]["figures"]
            mean, sem, frac = f.get(f"{c}_{key}_success"), f.get(f"{c}_{key}_sem"), f.get(f"{c}_{key}_fraction")
            if mean is None:
                cells.append("-")
                continue
            cell = f"{mean:.1f}" + (f" ± {sem:.1f}" if sem is not None else "")
            cells.append(cell + (f" ({frac:.2f})" if frac is not None else ""))
        if any(c != "-" for c in cells):
            rows.append(f"| `{s}` | " + " | ".join(cells) + " |")
    commands = sorted({f"`{r.get('command', '')}` ({(r.get('machine') or {}).get('cpu_model', '')})"
                       for r in source.values()})
    return "\n".join(rows + ["", "From " + "; ".join(commands) + "."])


if __name__ == "__main__":
    main()
