"""The pattern table: each IAMSAR pattern's success beside the planner and the matched lawnmower.

    python benchmarks/studies/pattern_table.py [--cases demo,yacht-perth,a,b,p] [--realizations 4]
        [--big-realizations 1] [--chunk 3]

Runs ``python -m tisearch run CASE --strategies ... --realizations R --workers 1`` on the demo, the datum case
yacht-perth, and the first search day of mh370-area-a, -b and -p (a scenario in a temporary folder that
``extends`` the shipped one with its first day, fleet and reported area only, so that a run stays within a few
minutes on two cores), a few strategies per run (the same seed: the same targets for every strategy), and reads
each strategy's mean final success and standard error from report.md. Writes the record
``benchmarks/results/studies/pattern_table`` with figures ``<case>_<strategy>_success`` (percent) and ``_sem``.
"""

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import _benchmarks  # noqa: F401
import tomllib
from records import this_command, write_record

REPO = Path(__file__).resolve().parents[2]
STRATEGIES = ("planner", "lawnmower-matched", "patterns-mixed", "pattern-ps", "pattern-cs", "pattern-ts",
              "pattern-ss", "pattern-vs", "iamsar-hand")
BIG = {"a": "mh370-area-a", "b": "mh370-area-b", "p": "mh370-area-p"}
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


def run(scenario: str, strategies, realizations: int, out: Path) -> dict:
    """Mean final success and its standard error (percent) of each strategy, from the run's report.md."""
    cmd = [sys.executable, "-m", "tisearch", "run", scenario, "--strategies", ",".join(strategies),
           "--realizations", str(realizations), "--workers", "1", "--out", str(out), "--no-progress", "--overwrite"]
    print(" ".join(cmd[1:]), flush=True)
    subprocess.run(cmd, check=True, cwd=REPO)
    got = {}
    for line in (out / "report.md").read_text().splitlines():
        m = ROW.match(line)
        if m and m.group(1) in strategies and m.group(1) not in got:
            sem = m.group(3)
            got[m.group(1)] = (float(m.group(2)), float(sem) if re.fullmatch(r"[0-9.]+", sem) else None)
    return got


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="demo,yacht-perth,a,b,p")
    ap.add_argument("--realizations", type=int, default=4, help="demo and yacht-perth")
    ap.add_argument("--big-realizations", type=int, default=1, help="the first day of areas A, B, P")
    ap.add_argument("--chunk", type=int, default=3, help="strategies per run")
    ap.add_argument("--strategies", default=",".join(STRATEGIES))
    args = ap.parse_args()
    names = args.strategies.split(",")
    figures, table = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for case in args.cases.split(","):
            scen = str(first_day(BIG[case], tmp)) if case in BIG else case
            reals = args.big_realizations if case in BIG else args.realizations
            label = BIG.get(case, case) + ("-day1" if case in BIG else "")
            for k in range(0, len(names), args.chunk):
                got = run(scen, names[k:k + args.chunk], reals, tmp / f"{case}-{k}")
                for s, (mean, sem) in got.items():
                    key = f"{label}_{s}".replace("-", "_")
                    figures[f"{key}_success"], figures[f"{key}_sem"] = mean, sem
                    table.setdefault(label, {})[s] = (mean, sem, reals)
    print(f"{'case':22s}" + "".join(f"{s:>20s}" for s in names))
    for label, row in table.items():
        print(f"{label:22s}" + "".join(f"{row[s][0]:20.1f}" if s in row else f"{'':20s}" for s in names))
    write_record("pattern_table", "studies", this_command(), figures,
                 units={k: "%" for k in figures},
                 notes=f"mean final success over {args.realizations} realizations (demo, yacht-perth) and "
                       f"{args.big_realizations} (the first search day of areas A, B, P); sem: its standard error "
                       "(None for one realization); run --workers 1")


if __name__ == "__main__":
    main()
