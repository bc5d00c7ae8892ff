"""The plan's drift of its tracers to the window start, cold, one fresh process per scenario.

    python benchmarks/speed/bench_drift_plan.py [--scenarios mh370-area-b,mh370-area-a] [--before COMMIT]
                                                [--repeat 1] [--threads 0]

What ``plan`` does first (``tisearch/jobs/plan.py``): ``build_setup`` of the scenario's first window, a
:class:`Simulation`, its initial tracers, and ``sim.drift_tracers(tracers, 0.0, w.start_s)``, the call
``run`` makes too. Each scenario runs in a process of its own on the CPU backend in float32, so the
drift pays what a plan pays: Taichi's frontend for the drift kernels (its offline cache keeps only the
compiled code), the currents' snapshots read from the file, and the launches. Columns: ``drift`` the
call's wall seconds, ``cpu`` its CPU seconds (every thread of the process: on a shared machine the
steadier figure), ``first`` the seconds of its first launch (the frontend and the cache's load),
``setup`` the seconds before it, and ``bits`` a digest of the tracers' positions and states after it.

``--before COMMIT`` runs that commit's ``tisearch``, ``kernels`` and ``scenarios`` (``git archive``) the
same way, alternated with the working tree's process by process so that the machine's load meets both
alike; the fastest of ``--repeat`` is kept, and ``same`` says whether the two drifts end bit for bit
alike. ``--threads`` (0: Taichi's default, a thread per core) sets ``cpu_max_num_threads``.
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
PLANNED = ("mh370-area-a", "mh370-area-b", "mh370-area-p", "mh370-area-a-leeway", "mh370-area-a-bases")
TAG = "BENCH_DRIFT_PLAN "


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


def worker(root: pathlib.Path, scenario: str, threads: int) -> dict:
    """The plan's tracer drift of ``scenario``'s first window, in this process: its seconds and its bits."""
    import hashlib

    t0 = time.perf_counter()
    _use_tree(root)
    from tisearch import backend

    backend.init("cpu", "f32", **({"threads": threads} if threads else {}))
    from tisearch.config.assemble import build_setup
    from tisearch.config.scenario import load_scenario
    from tisearch.jobs import plan as job
    from tisearch.search import launch
    from tisearch.search.engine import Simulation

    first: dict = {}
    call = launch.BoundKernel._call_and_bind

    def timed_first(self, args):  # the kernels' first calls: Taichi's frontend and the offline cache's load
        t = time.perf_counter()
        try:
            return call(self, args)
        finally:
            first[self.__name__] = first.get(self.__name__, 0.0) + time.perf_counter() - t

    launch.BoundKernel._call_and_bind = timed_first
    sc1, _ = job._window_scenario(load_scenario(scenario), None)
    setup, _ = build_setup(sc1, strategies=("planner",), grid="provisional" if job.TRACERS_GRID else None)
    w = setup.windows[0]
    sim = Simulation(setup)
    tracers = sim.initial_tracers()
    t1, c1 = time.perf_counter(), time.process_time()
    sim.drift_tracers(tracers, 0.0, w.start_s)
    t2, c2 = time.perf_counter(), time.process_time()
    digest = hashlib.sha256()
    for a in (tracers.x, tracers.y, tracers.state):
        digest.update(a.tobytes())
    return {"setup": t1 - t0, "drift": t2 - t1, "cpu": c2 - c1, "first": sum(first.values()),
            "tracers": int(tracers.n), "hours": float(w.start_s) / 3600.0,
            "particle_steps": int(sim.drifter.particle_steps), "bits": digest.hexdigest()[:16],
            **{f"n_{k}": v for k, v in tracers.counts().items()}}


def _run_worker(root: pathlib.Path, scenario: str, threads: int) -> dict | None:
    cmd = [sys.executable, __file__, "--worker", str(root), "--scenarios", scenario, "--threads", str(threads)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root)] + [p for p in [os.environ.get("PYTHONPATH")]
                                                                     if p]))
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(root))
    for line in done.stdout.splitlines():
        if line.startswith(TAG):
            return json.loads(line[len(TAG):])
    print(f"{scenario} ({root}) failed: {(done.stderr.strip().splitlines() or ['no output'])[-1]}", flush=True)
    return None


def _tree_of(commit: str, tmp: str) -> pathlib.Path:
    """``commit``'s tisearch, kernels and scenarios folders unpacked under ``tmp``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "tisearch", "kernels", "scenarios"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
    return pathlib.Path(tmp)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default=",".join(PLANNED))
    ap.add_argument("--before", default=None, help="an earlier commit timed beside the working tree")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0, help="Taichi's CPU threads (0: one per core)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(TAG + json.dumps(worker(pathlib.Path(args.worker), args.scenarios, args.threads)), flush=True)
        return
    names = [s for s in args.scenarios.split(",") if s]
    best: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        sides = {"after": ROOT}
        if args.before:
            os.makedirs(os.path.join(tmp, "before"))
            sides = {"before": _tree_of(args.before, os.path.join(tmp, "before")), "after": ROOT}
        for name in names:
            for _ in range(args.repeat):
                for side, root in sides.items():
                    r = _run_worker(root, name, args.threads)
                    if r is not None and ((name, side) not in best or r["drift"] < best[name, side]["drift"]):
                        best[name, side] = r
    print(f"{'scenario':22s} {'side':6s} {'drift':>7s} {'cpu':>7s} {'first':>7s} {'setup':>7s} {'tracers':>8s} "
          f"{'hours':>7s} {'Mp-steps':>9s}  bits")
    figures, units = {}, {}
    for (name, side), r in best.items():
        print(f"{name:22s} {side:6s} {r['drift']:7.2f} {r['cpu']:7.2f} {r['first']:7.2f} {r['setup']:7.2f} "
              f"{r['tracers']:8d} {r['hours']:7.1f} {r['particle_steps'] / 1e6:9.1f}  {r['bits']}", flush=True)
        key = f"{name.replace('-', '_')}_{side}"
        for c in ("drift", "cpu", "first", "setup"):
            figures[f"{key}_{c}_s"], units[f"{key}_{c}_s"] = round(r[c], 3), "s"
        figures[f"{key}_particle_steps"] = r["particle_steps"]
        figures[f"{key}_bits"] = r["bits"]
    for name in names:
        if (name, "before") in best and (name, "after") in best:
            key = name.replace("-", "_")
            b, a = best[name, "before"], best[name, "after"]
            figures[f"{key}_same"] = b["bits"] == a["bits"]
            figures[f"{key}_speedup"], units[f"{key}_speedup"] = round(b["drift"] / a["drift"], 2), "x"
            print(f"{name:22s} before/after {b['drift'] / a['drift']:.2f}x  same bits: {b['bits'] == a['bits']}")
    write_record("bench_drift_plan", "speed", this_command(), figures, units,
                 notes=f"CPU, f32, one fresh process per drift (Taichi's frontend and offline cache in it); the "
                       f"fastest of {args.repeat}; before: {args.before or 'none'}; after: the working tree; "
                       f"threads: {args.threads or 'one per core'}")


if __name__ == "__main__":
    main()
