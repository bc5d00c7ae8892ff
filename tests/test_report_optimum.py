"""report.md's fraction of the optimum and its accounting by hypothesis, on a hand-made results Dataset.

The run stores the optima and the hypotheses' target counts (tisearch.jobs.run); the report only reads them.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

from tisearch.jobs import run
from tisearch.outputs import report

T0 = np.datetime64("2014-03-20T00:00:00", "ns")
H = np.timedelta64(3600, "s")
DAYS = np.array([T0 + 10 * H, T0 + 34 * H])
ENDS = DAYS + 2 * H
TOML = """name = "x"
[[hypotheses]]
kind = "datum"
label = "datum"
weight = 3.0
[[hypotheses]]
kind = "line"
weight = 1.0
"""


def _ds(det):
    """Two days, one strategy, 2 realizations of 8 targets: 6 of the datum, 2 of the line (weights 3:1)."""
    time = np.arange(DAYS[0] - H, ENDS[-1] + H + np.timedelta64(1, "s"), np.timedelta64(300, "s"))
    det = np.asarray(det, "datetime64[ns]")[None]  # (1, R, M)
    success = np.stack([[(~np.isnat(d) & (d[None, :] <= time[:, None])).mean(axis=1) for d in det[0]]])
    n, dx = 10, 1000.0
    p = np.full((2, n, n), 1.0 / (n * n * dx * dx))  # uniform on 100 km2
    ds = xr.Dataset(
        {"success": (("strategy", "realization", "time"), success.astype(np.float32)),
         "detection_time": (("strategy", "realization", "target"), det),
         "window_end": (("day",), ENDS), "density_day": (("day", "y", "x"), p),
         "effort": (("day",), np.array([50e6, 100e6]))},
        coords={"strategy": ["planner"], "time": time, "day": DAYS, "x": np.arange(n) * dx, "y": np.arange(n) * dx},
        attrs={"dx_m": dx, "scenario_toml": TOML})
    hyps = [SimpleNamespace(kind="datum", label="datum", weight=3.0), SimpleNamespace(kind="line", label=None,
                                                                                      weight=1.0)]
    return run._with_hypothesis_targets(ds, SimpleNamespace(hypotheses=hyps))


NAT = np.datetime64("NaT", "ns")
D0, D1 = DAYS[0] + H, DAYS[1] + H
DET = [[D0, D0, D0, NAT, NAT, NAT, D1, NAT],  # datum: 3 on day 0; line: 1 on day 1
       [D0, D1, NAT, NAT, NAT, NAT, D0, D0]]  # datum: 1 + 1; line: 2 on day 0


def test_the_run_stores_the_hypotheses_target_counts():
    ds = _ds(DET)
    assert ds["hypothesis"].values.tolist() == ["datum", "line"]
    assert ds["hypothesis_targets"].values.tolist() == [6, 2]  # 8 targets at weights 3:1
    labels, idx = report.target_hypotheses(ds)
    assert labels == ["datum", "line"] and idx.tolist() == [0] * 6 + [1] * 2


def test_hypothesis_accounting_by_bayes():
    acc = report.hypothesis_accounting(_ds(DET))
    assert acc["labels"] == ["datum", "line"]
    assert np.allclose(acc["weights"], [0.75, 0.25])
    a = acc["strategies"]["planner"]
    pos = np.array([[4 / 12, 5 / 12], [2 / 4, 3 / 4]])
    assert np.allclose(a["pos"], pos)
    left = np.array([0.75 * (1 - 4 / 12), 0.25 * (1 - 2 / 4)])
    assert np.allclose(a["poc"][:, 0], [0.75, 0.25])
    assert np.allclose(a["poc"][:, 1], left / left.sum())
    assert np.allclose(a["pod"][:, 1], (pos[:, 1] - pos[:, 0]) / (1 - pos[:, 0]))
    # the search's POS is what the success curve says at each window's end
    assert np.allclose(acc["weights"] @ a["pos"], report.window_success(_ds(DET), "planner").mean(axis=0))


def test_optimum_fraction_is_the_final_success_over_the_stored_optimum():
    ds = _ds(DET)
    assert report.optimum_fractions(ds) is None
    ds["optimal_pos"] = (("day",), np.array([0.4, 0.8]), {"law": "definite"})
    res = report.optimum_fractions(ds)
    assert res["law"] == "definite"
    whole = res["rows"][0]["search_mean"]
    assert whole == pytest.approx(report.window_success(ds, "planner")[:, -1].mean() / 0.8)


def test_optimum_bracket_gives_the_fractions_of_both_estimates_by_day(tmp_path):
    ds = _ds(DET)
    ds["optimal_pos"] = (("day",), np.array([0.5, 0.9]), {"law": "definite", "sets": 4, "tracers_per_set": 10})
    ds["optimal_pos_se"] = (("day",), np.array([0.01, 0.01]))
    ds["optimal_pos_lower"] = (("day",), np.array([0.4, 0.8]))
    ds["optimal_pos_lower_se"] = (("day",), np.array([0.02, 0.02]))
    res = report.optimum_fractions(ds)
    w = report.window_success(ds, "planner")
    row = res["rows"][0]
    assert row["search_mean"] == pytest.approx(w[:, -1].mean() / 0.9)
    assert row["lower_mean"] == pytest.approx(w[:, -1].mean() / 0.8)
    assert np.allclose(row["day_mean"], w.mean(axis=0) / [0.5, 0.9])
    assert np.allclose(row["day_lower_mean"], w.mean(axis=0) / [0.4, 0.8])
    assert row["search_mean"] < row["lower_mean"]  # the true fraction lies between them
    ds.attrs["scenario"] = "x"
    text = report.write_report(ds, tmp_path / "report.md").read_text().split("## Fraction of the optimum")[1]
    assert "upper estimate" in text and "lower estimate" in text and "4 disjoint sets of 10" in text


def test_day_bound_fraction_is_the_gain_over_the_strategys_bound():
    ds = _ds(DET)
    assert report.bound_fractions(ds) is None
    ds["day_bound"] = (("strategy", "day"), np.array([[0.5, 0.25]]))
    row = report.bound_fractions(ds)[0]
    w = report.window_success(ds, "planner")
    gain = np.diff(np.concatenate([np.zeros((2, 1)), w], axis=1), axis=1)
    assert np.allclose(row["mean"], (gain / [0.5, 0.25]).mean(axis=0))
    assert np.allclose(row["sem"], (gain / [0.5, 0.25]).std(axis=0, ddof=1) / np.sqrt(2))
    assert not row["all_left"].any()
    left = 1.0 - w[:, 0].mean()  # what the strategy had not found by day 1's start
    ds["day_bound"] = (("strategy", "day"), np.array([[1.0, left]]))
    assert report.bound_fractions(ds)[0]["all_left"].tolist() == [True, True]


def test_report_has_the_sections(tmp_path):
    ds = _ds(DET)
    ds.attrs["scenario"] = "x"
    text = report.write_report(ds, tmp_path / "report.md").read_text()
    assert "## Fraction of the optimum" in text and "## Accounting by hypothesis" in text
    assert "| datum (0.75) | 75.0 / 33.3 / 33.3 |" in text


def test_report_of_a_file_without_the_stored_optima_says_not_recorded(tmp_path):
    ds = _ds(DET).drop_vars(["hypothesis_targets", "hypothesis_weight", "hypothesis"])
    ds.attrs["scenario"] = "x"
    assert report.optimum_fractions(ds) is None and report.hypothesis_accounting(ds) is None
    text = report.write_report(ds, tmp_path / "report.md").read_text()
    fraction = text.split("## Fraction of the optimum", 1)[1]
    assert fraction.split("##")[0].strip().startswith("Not recorded")
    bound = text.split("## Fraction of the day's bound", 1)[1]
    assert bound.split("##")[0].strip().startswith("Not recorded")
    accounting = text.split("## Accounting by hypothesis", 1)[1]
    assert accounting.split("##")[0].strip().startswith("Not recorded")
