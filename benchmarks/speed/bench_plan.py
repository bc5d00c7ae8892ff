"""``plan_window`` stage by stage for the shipped scenarios, optionally beside an earlier commit's code.

    python benchmarks/speed/bench_plan.py [--scenarios demo,mh370-area-b] [--before COMMIT] [--after COMMIT]
                                          [--repeat 1] [--exports]

Each plan is made in a fresh process, as the ``plan`` command makes it (Taichi compiles its kernels
there too), on the CPU backend with one worker thread per core. The stages are the inclusive wall
times of the functions doing them, wrapped in that process:

- ``setup``: ``build_setup`` (the scenario's currents, search grid and windows);
- ``candidates``: the planner's layouts (rings, strips) and the mass each sweeps (``window._candidates``);
- ``flow_map``: the chosen layout flown through the flow map (``window._fly``);
- ``scoring``: the detection model's expected POS (``planner.expected_pos``, each time ``plan_window`` asks);
- ``routes``: the flyable routes of at most 100 waypoints (``planner.simplify_fleet``, or per aircraft
  ``planner.simplify_plan``, whichever the plan job calls);
- ``posterior``: what the routes leave unfound (``planner.searched_survival``);
- ``density``: the rest of ``plan_window`` (the tracers drifted to the window start, their density, the
  endurance checks, the optimum);
- ``exports``: ``write_plan`` into a temporary folder (with ``--exports``).

``plan`` is ``plan_window`` in all, ``imports`` the import of the plan job and the backend's start,
``planning`` the planner's own share (candidates + flow_map). ``--before COMMIT`` times that commit's
``tisearch``, ``kernels`` and ``scenarios`` (read with ``git archive``) the same way, alternated with
today's (or ``--after COMMIT``'s) process by process so the machine's load meets both alike; the fastest of
``--repeat`` is kept.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import _benchmarks  # noqa: F401
from records import this_command, write_record

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHIPPED = ("demo", "mh370-area-a", "mh370-area-b", "mh370-area-p", "mh370-area-a-leeway", "mh370-area-a-bases",
           "mh370-area-a-hycom", "yacht-perth")
STAGES = ("setup", "density", "candidates", "flow_map", "scoring", "routes", "posterior", "exports")
TAG = "BENCH_PLAN "


def _use_tree(root: pathlib.Path) -> None:
    """Import ``tisearch`` from the tree at ``root``, its ``kernels`` and ``scenarios`` folders as the
    subpackages the install maps them to (pyproject's package-dir)."""
    import importlib.util

    sys.path.insert(0, str(root))
    for sub, folder in (("tisearch.kernels", "kernels"), ("tisearch.scenarios", "scenarios")):
        spec = importlib.util.spec_from_file_location(sub, root / folder / "__init__.py",
                                                      submodule_search_locations=[str(root / folder)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[sub] = mod
        spec.loader.exec_module(mod)


def _wrap(times: dict, module, attr: str, stage: str) -> None:
    """Time every call of ``module.attr`` into ``times[stage]`` (s); absent attributes are left alone."""
    fn = getattr(module, attr, None)
    if fn is None:
        return

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            times[stage] = times.get(stage, 0.0) + time.perf_counter() - t0

    setattr(module, attr, timed)


def worker(root: pathlib.Path, scenario: str, exports: bool) -> dict:
    """One plan of ``scenario``'s first window, in this process, stage by stage (s) with its figures."""
    t0 = time.perf_counter()
    _use_tree(root)
    from tisearch import backend

    backend.init("cpu", "f32")
    import tisearch.config.assemble as asm
    import tisearch.search.planner as pl
    import tisearch.search.planner.window as win
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs import plan as job

    out = {"imports": time.perf_counter() - t0}
    times: dict = {}
    _wrap(times, asm, "build_setup", "setup")
    _wrap(times, win, "_candidates", "candidates")
    _wrap(times, win, "_fly", "flow_map")
    _wrap(times, pl, "expected_pos", "scoring")
    _wrap(times, pl, "fleet_exposures", "scoring")
    _wrap(times, pl, "simplify_plan", "routes")
    _wrap(times, pl, "simplify_fleet", "routes")
    _wrap(times, pl, "searched_survival", "posterior")
    sc = load_scenario(scenario)
    t1 = time.perf_counter()
    res = job.plan_window(sc, log=lambda *a: None)
    out["plan"] = time.perf_counter() - t1
    times["density"] = out["plan"] - sum(times.get(s, 0.0) for s in STAGES if s != "density")
    if exports:
        with tempfile.TemporaryDirectory() as tmp:
            t2 = time.perf_counter()
            job.write_plan(res, pathlib.Path(tmp) / "plan")
            times["exports"] = time.perf_counter() - t2
    out.update(times)
    out["planning"] = times.get("candidates", 0.0) + times.get("flow_map", 0.0)
    out["expected_pos"] = float(res.plan.expected_pos)
    out["route_pos"] = float(res.route_pos)
    out["fraction_of_bound"] = float(res.plan.fraction_of_bound)
    out["method"] = res.plan.info.get("method", "")
    return out


def _run_worker(root: pathlib.Path, scenario: str, exports: bool) -> dict:
    cmd = [sys.executable, __file__, "--worker", str(root), "--scenarios", scenario] + (["--exports"] if exports
                                                                                          else [])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root)] + [p for p in [os.environ.get("PYTHONPATH")]
                                                                     if p]))
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(root))
    for line in done.stdout.splitlines():
        if line.startswith(TAG):
            return json.loads(line[len(TAG):])
    # a scenario whose inputs are not on this machine (a forcing file left out of the checkout) is skipped
    print(f"{scenario} ({root}) skipped: {(done.stderr.strip().splitlines() or ['no output'])[-1]}", flush=True)
    return None


def _tree_of(commit: str, tmp: str) -> pathlib.Path:
    """``commit``'s tisearch, kernels and scenarios folders unpacked under ``tmp``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "tisearch", "kernels", "scenarios"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
    return pathlib.Path(tmp)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default=",".join(SHIPPED))
    ap.add_argument("--before", default=None, help="an earlier commit timed beside today's code")
    ap.add_argument("--after", default=None, help="a commit timed in place of the working tree")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--exports", action="store_true", help="also time write_plan")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(TAG + json.dumps(worker(pathlib.Path(args.worker), args.scenarios, args.exports)), flush=True)
        return
    names = [s for s in args.scenarios.split(",") if s]
    with tempfile.TemporaryDirectory() as tmp:
        after = ROOT
        if args.after:
            os.makedirs(os.path.join(tmp, "after"))
            after = _tree_of(args.after, os.path.join(tmp, "after"))
        sides = {"after": after}
        if args.before:
            os.makedirs(os.path.join(tmp, "before"))
            sides = {"before": _tree_of(args.before, os.path.join(tmp, "before")), "after": after}
        best: dict = {}
        for name in names:
            for _ in range(args.repeat):
                for side, root in sides.items():
                    r = _run_worker(root, name, args.exports)
                    if r is not None and ((name, side) not in best or r["plan"] < best[name, side]["plan"]):
                        best[name, side] = r
    cols = ("imports", "plan", "planning") + STAGES
    print(f"{'scenario':22s} {'side':6s} " + " ".join(f"{c[:10]:>10s}" for c in cols) + "  fraction  route POS")
    figures, units = {}, {}
    for (name, side), r in best.items():
        print(f"{name:22s} {side:6s} " + " ".join(f"{r.get(c, float('nan')):10.2f}" for c in cols)
              + f"  {r['fraction_of_bound']:8.3f}  {r['route_pos']:9.3f}", flush=True)
        key = f"{name.replace('-', '_')}_{side}"
        for c in cols:
            if c in r:
                figures[f"{key}_{c}_s"], units[f"{key}_{c}_s"] = r[c], "s"
        for c in ("expected_pos", "route_pos", "fraction_of_bound", "method"):
            figures[f"{key}_{c}"] = r[c]
    write_record("bench_plan", "speed", this_command(), figures, units,
                 notes=f"CPU, f32, one fresh process per plan (Taichi compiles in it); the fastest of {args.repeat}; "
                       f"before: {args.before or 'none'}; after: {args.after or 'the working tree'}; stages as the "
                       "script's docstring defines them")


if __name__ == "__main__":
    main()
