"""Calibrated containment on the real CMEMS files: how often the truth falls inside the forecast's areas.

    python benchmarks/accuracy/containment_calibration.py [--shared ../shared/data] [--points 60] [--starts 3]
        [--tracers 1000] [--k 300,1000,3000,10000]

The twin experiment of ``tisearch calibrate`` (tisearch.jobs.calibrate.calibrate_files): the truth (one
drifter per case) drifts through the January 2024 file, the forecast (``--tracers`` tracers with a random
walk of diffusivity K) through the January 2021 file relabelled to 2024, from ``--points`` ocean points of
the southern Indian Ocean (60-120 E, 45-15 S) at ``--starts`` start times. Records the containment rate at
50, 90 and 95 % after 1, 3 and 7 days before the fit (K = 10 m2/s, the shipped leeway scenario's), at the
fitted K (all horizons), at each horizon's own fitted K, and with the schedule K(age) through those (the
calibration a scenario takes, judged by its own drift), the fitted diffusivities and the schedule's points.
``latest_table`` turns the latest record into the how-to page's table (horizon x level, one K against
the schedule); the docs build loads this file by path for it, so its imports at the top are the
standard library's.
"""

import argparse
import importlib.util
from pathlib import Path

BOX = (60.0, -45.0, 120.0, -15.0)
HERE = Path(__file__).resolve().parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(Path(__file__).resolve().parents[3] / "shared" / "data"))
    ap.add_argument("--points", type=int, default=60)
    ap.add_argument("--starts", type=int, default=3)
    ap.add_argument("--tracers", type=int, default=1000)
    ap.add_argument("--k", default="300,1000,3000,10000")
    a = ap.parse_args()
    import _benchmarks  # noqa: F401
    from records import this_command, write_record

    from tisearch import backend

    backend.init("cpu", "f32")
    from tisearch.jobs.calibrate import calibrate_files, report

    shared = Path(a.shared)
    res = calibrate_files(shared / "cmems_glo_cur_2024-01_1deg_5day.nc", shared / "cmems_glo_cur_2021-01_1deg_5day.nc",
                          BOX, points=a.points, starts=a.starts, tracers=a.tracers,
                          k_values=[float(v) for v in a.k.split(",")], before_k_m2s=10.0)
    print(report(res))
    figures, units = {"k_fit": res["fit"]["k_m2s"]}, {"k_fit": "m2/s"}
    for h, k in zip(res["horizons_days"], res["fit"]["k_by_horizon_m2s"], strict=True):
        figures[f"k_fit_{h:g}d"], units[f"k_fit_{h:g}d"] = k, "m2/s"
    for i, (age, k) in enumerate(res["schedule"]):
        figures[f"schedule_{i}_age"], units[f"schedule_{i}_age"] = age / 86400.0, "d"
        figures[f"schedule_{i}_k"], units[f"schedule_{i}_k"] = k, "m2/s"
    for key in ("before", "after", "after_by_horizon", "after_schedule"):
        for h, row in zip(res["horizons_days"], res[key], strict=True):
            for q, r in zip(res["levels"], row, strict=True):
                name = f"{key}_{h:g}d_{round(100 * q)}"
                figures[name], units[name] = 100.0 * r, "%"
    figures["cases"] = min(res["cases"])
    write_record("containment_calibration", "accuracy", this_command(), figures, units,
                 notes=f"twin: truth through CMEMS 2024-01, forecast through CMEMS 2021-01 shifted "
                       f"{res['forecast_shift_days']:g} d (1 degree, 5-day means); {a.points} points in 60-120 E, "
                       f"45-15 S x {a.starts} starts, {a.tracers} tracers; rates in % of cases inside the HDR; "
                       f"before: K = 10 m2/s; after: the one fitted K; after_by_horizon: each horizon at its own K; "
                       f"after_schedule: the schedule K(age) through the per-horizon K (schedule_i_age, _k)")


def latest_table(root=None) -> str:
    """:func:`table_markdown` of the latest ``containment_calibration`` record on any machine (records under
    ``root``, by default benchmarks/results), or a line saying there is none."""
    spec = importlib.util.spec_from_file_location("tisearch_benchmark_records", HERE.parent / "records.py")
    records = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(records)
    recs = [r for r in records.load_records("accuracy", root=root) if r["name"] == "containment_calibration"]
    if not recs:
        return "*No containment_calibration record is stored under `benchmarks/results/accuracy/` yet.*"
    return table_markdown(max(recs, key=lambda r: r.get("date") or ""))


def table_markdown(record: dict) -> str:
    """The record's rates as a Markdown table: one row per horizon, for 50 and 90 % the one fitted K and the
    schedule, in % of cases inside, and the schedule's points below."""
    f = record["figures"]
    hz = sorted({float(k.split("_")[1][:-1]) for k in f if k.startswith("after_") and k.endswith("d_50")
                 and not k.startswith(("after_by", "after_schedule"))})
    rows = ["| horizon | one K, 50 % | schedule, 50 % | one K, 90 % | schedule, 90 % | one K, 95 % | schedule, 95 % |",
            "|---|---:|---:|---:|---:|---:|---:|"]
    for h in hz:
        cells = [f"{f[name]:.0f}" if name in f else "-" for q in (50, 90, 95)
                 for name in (f"after_{h:g}d_{q}", f"after_schedule_{h:g}d_{q}")]
        rows.append(f"| {h:g} d | " + " | ".join(cells) + " |")
    pts = []
    i = 0
    while f"schedule_{i}_age" in f:
        pts.append(f"({f[f'schedule_{i}_age']:g} d, {f[f'schedule_{i}_k']:.0f} m²/s)")
        i += 1
    machine = (record.get("machine") or {}).get("cpu_model", "")
    through = f"; the schedule through {', '.join(pts)}" if pts else ""
    return "\n".join(rows + ["", f"One K = {f['k_fit']:.0f} m²/s{through}; {f['cases']:.0f} cases a horizon "
                              f"({machine}, `{record.get('command', '')}`)."])


if __name__ == "__main__":
    main()
