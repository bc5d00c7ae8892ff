"""Summary statistics of a results file and the markdown report beside it (report.md).

Success rates are fractions in [0, 1] in every returned value; only the markdown shows percent.
Statistics over realizations use the sample standard deviation (``ddof=1``); the standard
error of a mean is that divided by sqrt(R). Strategies are compared *paired*: every strategy
meets the same targets in a given realization, so the difference to mDSMC is taken realization
by realization before averaging, which removes the realization-to-realization spread they share.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import shapely
import shapely.wkt
import xarray as xr

from tisearch.errors import InputError
from tisearch.outputs.atomic import atomic_output
from tisearch.outputs.results import ns as _ns
from tisearch.outputs.results import source as _source
from tisearch.outputs.results import text as _str

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

REFERENCE = "mdsmc"
LAWNMOWER_PAPER = ("lawnmower-reported", "lawnmower-hull")  # the paper's lawnmower scenarios 1 and 2
_AREA_VARIABLE = {"lawnmower-reported": "reported_polygon", "lawnmower-hull": "hull_polygon",
                  "lawnmower-matched": "matched_polygon"}
_MEDIA = (".png", ".svg", ".pdf", ".mp4", ".gif", ".webm")


# --- numbers -----------------------------------------------------------------------------------


def window_success(ds: xr.Dataset, strategy: str) -> np.ndarray:
    """Success of one strategy at the end of every search window.

    Detections happen only inside windows, so the first ``time`` sample at or after a window's
    end holds exactly the success at that end (a sample just before it could miss the last
    minutes).

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    strategy : str
        A value of the ``strategy`` coordinate.

    Returns
    -------
    numpy.ndarray
        (realization, day) float64 fractions.
    """
    src = _source(ds)
    names = [str(s) for s in ds["strategy"].values]
    if strategy not in names:
        raise InputError(src, "strategy", f"one of {names}", strategy)
    t = _ns(ds["time"].values)
    ends = _ns(ds["window_end"].values)
    idx = np.clip(np.searchsorted(t, ends, side="left"), 0, t.size - 1)
    s = np.asarray(ds["success"].values[names.index(strategy)], np.float64)
    return s[:, idx]


def area_poc(ds: xr.Dataset, variable: str = "hull_polygon", day: int = 0) -> float | None:
    """Probability of containment of a search area: the density's mass inside the polygon.

    POC = sum over the cells whose centre lies inside the polygon of p * dx * dy. When every
    tracer is on the grid (sum of p dx dy = 1) this is also the fraction of the density's mass.

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    variable : str
        A per-day WKT variable: ``hull_polygon``, ``reported_polygon`` or ``matched_polygon``.
    day : int
        Search-day index.

    Returns
    -------
    float or None
        POC in [0, 1]; None when that day has no such polygon.
    """
    src = _source(ds)
    if variable not in ds or "density_day" not in ds:
        return None
    if not 0 <= int(day) < ds.sizes["day"]:
        raise InputError(src, "day", f"a search-day index 0..{ds.sizes['day'] - 1}", day)
    wkt = _str(ds[variable].values[int(day)])
    if not wkt.strip():
        return None
    try:
        geom = shapely.wkt.loads(wkt)
    except shapely.errors.ShapelyError as exc:
        raise InputError(src, variable, "a WKT polygon in plane metres", wkt[:60]) from exc
    x = np.asarray(ds["x"].values, np.float64)
    y = np.asarray(ds["y"].values, np.float64)
    dx = x[1] - x[0] if x.size > 1 else float(ds.attrs.get("dx_m", 1.0))
    dy = y[1] - y[0] if y.size > 1 else dx
    xx, yy = np.meshgrid(x, y)
    inside = shapely.contains_xy(geom, xx, yy)
    p = np.asarray(ds["density_day"].values[int(day)], np.float64)
    return float(np.nansum(p[inside]) * dx * dy)


def summary_table(ds: xr.Dataset) -> list[dict]:
    """Per-strategy statistics of the final success over realizations.

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.

    Returns
    -------
    list of dict
        One dict per strategy, in file order, with the keys ``strategy``; ``mean``, ``std``,
        ``p5``, ``p95`` and ``sem`` of the final success; ``first_day_mean`` (success at the end
        of the first window); ``diff_mdsmc_mean`` and ``diff_mdsmc_sem`` (mean and standard error
        of the per-realization difference strategy - mdsmc; None for mdsmc itself or when mdsmc
        was not run); ``poc_day0`` (POC of the area a lawnmower strategy searched on day 0; None
        for the others); ``realizations``. ``std`` and the standard errors are NaN with one
        realization.
    """
    src = _source(ds)
    for name in ("strategy", "success", "time", "window_end"):
        if name not in ds.variables:
            raise InputError(src, name, "a results Dataset as written by `tisearch run`", "absent")
    names = [str(s) for s in ds["strategy"].values]
    final = np.asarray(ds["success"].values[:, :, -1], np.float64)  # (S, R)
    n = final.shape[1]
    ref = final[names.index(REFERENCE)] if REFERENCE in names else None
    rows = []
    for si, name in enumerate(names):
        f = final[si]
        diff = None if ref is None or name == REFERENCE else f - ref
        rows.append({
            "strategy": name,
            "realizations": n,
            "mean": float(f.mean()),
            "std": _std(f),
            "p5": float(np.percentile(f, 5.0)),
            "p95": float(np.percentile(f, 95.0)),
            "sem": _std(f) / math.sqrt(n),
            "first_day_mean": float(window_success(ds, name)[:, 0].mean()),
            "diff_mdsmc_mean": None if diff is None else float(diff.mean()),
            "diff_mdsmc_sem": None if diff is None else _std(diff) / math.sqrt(n),
            "poc_day0": area_poc(ds, _AREA_VARIABLE[name], 0) if name in _AREA_VARIABLE else None,
        })
    return rows


def ordering(rows: list[dict]) -> tuple[bool | None, str]:
    """Does mean final success order as the paper's mDSMC > DSMC > best of lawnmower 1 and 2?

    Parameters
    ----------
    rows : list of dict
        :func:`summary_table` output.

    Returns
    -------
    (bool or None, str)
        Whether it holds (None when the strategies to compare were not run) and a sentence with
        the numbers.
    """
    by = {r["strategy"]: r["mean"] for r in rows}
    lawn = [(by[k], k) for k in LAWNMOWER_PAPER if k in by]
    if REFERENCE not in by or not lawn:
        return None, "cannot be checked: it needs mdsmc and lawnmower-reported or lawnmower-hull."
    best, best_name = max(lawn)
    chain = [("mDSMC", by[REFERENCE])]
    if "dsmc" in by:
        chain.append(("DSMC", by["dsmc"]))
    chain.append((f"best lawnmower ({best_name})", best))
    holds = all(a[1] > b[1] for a, b in zip(chain[:-1], chain[1:], strict=True))
    text = " > ".join(f"{k} {_pct(v)} %" for k, v in chain)
    if holds:
        return True, f"**yes**: {text}."
    broken = [f"{a[0]} {_pct(a[1])} % is not above {b[0]} {_pct(b[1])} %"
              for a, b in zip(chain[:-1], chain[1:], strict=True) if not a[1] > b[1]]
    extra = "" if "dsmc" in by else " (DSMC was not run)"
    return False, f"**no**: {'; '.join(broken)}{extra}."


def bound_fractions(ds: xr.Dataset) -> list[dict] | None:
    """Every strategy's fraction of its day's bound, day by day.

    The bound of strategy s on day d (``day_bound``, recorded by ``run``) is computed on s's own
    posterior: the probability held by the targets s has not found by the window's start in the
    densest area of the window's effort relative to the water, in the drifting frame
    (:func:`tisearch.search.optimal.day_bounds`). No search of that effort can expect to find more that
    day. A strategy's fraction on day d is the success it gains in window d (success at its end less
    success at the previous window's end, per realization) over its bound.

    Returns
    -------
    list of dict or None
        Per strategy: ``strategy``, ``bound`` (days,), ``mean`` and ``sem`` (arrays over days; NaN where
        the bound is 0 or not finite, sem NaN with one realization), ``all_left`` (days,): the bound is
        every target not yet found (they fit in the effort's area at sweep-width cells, so the sample
        says no more than that); None when the file has no ``day_bound``.
    """
    if "day_bound" not in ds:
        return None
    names = [str(v) for v in ds["strategy"].values]
    rows = []
    for si, name in enumerate(names):
        bound = np.asarray(ds["day_bound"].values[si], np.float64)
        ok = np.isfinite(bound) & (bound > 0)
        w = window_success(ds, name)
        gain = np.diff(np.concatenate([np.zeros((w.shape[0], 1)), w], axis=1), axis=1)
        frac = np.where(ok, gain / np.where(ok, bound, 1.0), np.nan)
        n = frac.shape[0]
        sem = frac.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(frac.shape[1], np.nan)
        left = 1.0 - np.concatenate([[0.0], w.mean(axis=0)[:-1]])  # not found by each window's start
        if "day_bound_posterior" in ds:  # the tracers' posterior: what is left fits in the effort's area
            q = np.asarray(ds["day_bound_posterior"].values[si], np.float64)
            all_left = np.isfinite(q) & (q >= 1.0 - 1e-3)
        else:
            all_left = np.isfinite(bound) & (bound >= left - 1e-6)
        rows.append({"strategy": name, "bound": bound, "mean": frac.mean(axis=0), "sem": sem,
                     "all_left": all_left})
    return rows


def _bound_lines(ds: xr.Dataset) -> list[str]:
    rows = bound_fractions(ds)
    head = "## Fraction of the day's bound"
    if rows is None:
        return [head, "", "Not recorded in this results file (no `day_bound`: `run --optimum` computes it).", ""]
    days = [np.datetime_as_string(np.datetime64(d, "D")) for d in ds["day"].values]
    out = [head, "",
           "Bound: for each strategy and day, the probability of the targets it has not found by the window's "
           "start that lies in the densest area of the window's effort relative to the water (sweep width x "
           "(speed + the targets' drift speed) x time on station), in the drifting frame: histograms of the "
           "tracers weighted by what the strategy's tracks missed, at sweep-width cells at the window's start "
           "and end, the larger taken. No search of that "
           "effort can expect to find more that day. Fraction: success gained in the window over the bound, "
           "mean ± standard error over realizations; the bound in percent beside it.", "",
           "| strategy | " + " | ".join(days) + " |", "|---|" + "---|" * len(days)]
    for r in rows:
        cells = [_frac(m, e) + f" ({_pct(b)} %{'*' if a else ''})"
                 for m, e, b, a in zip(r["mean"], r["sem"], r["bound"], r["all_left"], strict=True)]
        out.append(f"| {r['strategy']} | " + " | ".join(cells) + " |")
    if any(r["all_left"].any() for r in rows):
        out += ["", "\\* what the strategy had not yet found fits in the effort's area at sweep-width cells "
                "(its posterior's mass there is at least 99.9 %): the bound is all that is left."]
    return out + [""]


def optimum_fractions(ds: xr.Dataset) -> dict | None:
    """Every strategy's fraction of the optimal search, over the whole search and by each day's end.

    The optimum is read from the results (stored by ``run --optimum``), cumulative by each window's end: the
    linear programme of the tracers' paths of each window's effort relative to the water, under the
    definite-range law b = min(coverage, 1), bracketed over disjoint tracer sets
    (:func:`tisearch.search.optimal.path_bracket`): ``optimal_pos`` its upper estimate, ``optimal_pos_lower``
    its lower one (files without it hold the upper estimate only; a ``law`` attribute other than
    ``definite``: the exponential law's forward-and-backward optimum). A strategy's fraction is its success by
    a day's end over the optimum by then: of the upper estimate, a fraction the true one is at least; of the
    lower estimate, one it is at most.

    Returns
    -------
    dict or None
        ``search_optimum`` (days,) the upper estimate, ``search_optimum_se``, ``search_optimum_lower`` and
        ``search_optimum_lower_se`` (days,; NaN where not stored), ``law``, and ``rows``: per strategy
        ``strategy``, ``search_mean`` and ``search_sem`` (the whole search's fraction of the upper estimate,
        floats or None), ``lower_mean`` and ``lower_sem`` (of the lower estimate), ``day_mean`` and
        ``day_lower_mean`` (days,) the fractions by each day's end; None when the file has no ``optimal_pos``.
    """
    if "optimal_pos" not in ds:
        return None
    search = np.asarray(ds["optimal_pos"].values, np.float64)
    nan = np.full(search.size, np.nan)

    def stored(key):
        return np.asarray(ds[key].values, np.float64) if key in ds else nan

    lower = stored("optimal_pos_lower")
    law = str(ds["optimal_pos"].attrs.get("law", "exponential"))
    rows = []
    for name in (str(v) for v in ds["strategy"].values):
        w = window_success(ds, name)
        row = {"strategy": name, "search_mean": None, "search_sem": None, "lower_mean": None, "lower_sem": None}
        for key, opt in (("search", search), ("lower", lower)):
            ok = np.isfinite(opt) & (opt > 0)
            row[f"{'day' if key == 'search' else 'day_lower'}_mean"] = np.where(
                ok, w.mean(axis=0) / np.where(ok, opt, 1.0), np.nan)
            if ok[-1]:
                f = w[:, -1] / opt[-1]
                row[f"{key}_mean"], row[f"{key}_sem"] = float(f.mean()), _std(f) / math.sqrt(f.size)
        rows.append(row)
    return {"search_optimum": search, "search_optimum_se": stored("optimal_pos_se"), "search_optimum_lower": lower,
            "search_optimum_lower_se": stored("optimal_pos_lower_se"), "law": law, "rows": rows}


def _optimum_lines(ds: xr.Dataset) -> list[str]:
    res = optimum_fractions(ds)
    head = ["## Fraction of the optimum", ""]
    if res is None:
        return head + ["Not recorded in this results file (no `optimal_pos`; `tisearch run --optimum` stores "
                       "it).", ""]
    search, lower = res["search_optimum"], res["search_optimum_lower"]
    law = ("definite-range law b = min(coverage, 1), an upper bound of every search of that effort"
           if res["law"] == "definite" else
           "random-search law b = 1 - exp(-coverage), which tracks side by side can exceed")
    bracket = np.isfinite(lower[-1])
    attrs = ds["optimal_pos"].attrs
    out = head + [
        "Optimum: the moving target's best search of the windows' efforts (relative to the water) over the "
        f"whole search, the effort placed anywhere, at any time, {law} (docs: "
        "explanation, optimal search)."
        + (f" It is estimated from {attrs.get('sets', '?')} disjoint sets of {attrs.get('tracers_per_set', '?')} "
           "tracers: the upper estimate is the mean of the sets' linear programmes (each errs high, fitting its "
           "sample), the lower estimate each set's coverage judged on the other tracers (a search that can be "
           "placed); the optimum lies between them, up to their standard errors." if bracket else "")
        + " Fraction: final success over the optimum by the last window's end, mean ± standard error over "
        "realizations" + (": of the upper estimate (the true fraction is at least this) and of the lower one "
                          "(at most this)." if bracket else "."), ""]
    if bracket:
        se, lse = res["search_optimum_se"], res["search_optimum_lower_se"]
        out += ["| strategy | fraction of the upper estimate | fraction of the lower estimate |", "|---|---|---|",
                f"| upper estimate (%) | {_pct(search[-1])} ± {_pct(se[-1])} | |",
                f"| lower estimate (%) | | {_pct(lower[-1])} ± {_pct(lse[-1])} |"]
        for r in res["rows"]:
            up = "–" if r["search_mean"] is None else _frac(r["search_mean"], r["search_sem"])
            lo = "–" if r["lower_mean"] is None else _frac(r["lower_mean"], r["lower_sem"])
            out.append(f"| {r['strategy']} | {up} | {lo} |")
        if search.size > 1:
            days = [np.datetime_as_string(np.datetime64(d, "D")) for d in ds["day"].values]
            out += ["", "By each day's end: the optimum's lower to upper estimate (%), and each strategy's success "
                    "by then over them (of the upper estimate – of the lower).", "",
                    "| | " + " | ".join(days) + " |", "|---|" + "---|" * len(days),
                    "| optimum (%) | " + " | ".join(f"{_pct(a)} – {_pct(b)}" for a, b in zip(lower, search,
                                                                                          strict=True)) + " |"]
            for r in res["rows"]:
                out.append(f"| {r['strategy']} | " + " | ".join(
                    f"{_frac(a, None)} – {_frac(b, None)}" for a, b in zip(r["day_mean"], r["day_lower_mean"],
                                                                          strict=True)) + " |")
    else:
        out += ["| strategy | fraction of the optimum |", "|---|---|", f"| optimum (%) | {_pct(search[-1])} |"]
        for r in res["rows"]:
            whole = "–" if r["search_mean"] is None else _frac(r["search_mean"], r["search_sem"])
            out.append(f"| {r['strategy']} | {whole} |")
    if np.isfinite(search[-1]) and search[-1] >= 1.0 - 1e-6 and (not bracket or lower[-1] >= 1.0 - 1e-3):
        out += ["", "The efforts could cover the tracers' whole density at sweep-width cells: the optimum is "
                "certainty, and a fraction of it is the success itself."]
    return out + [""]


def _frac(m, e) -> str:
    if m is None or not np.isfinite(m):
        return "–"
    return f"{m:.3f}" + (f" ± {e:.3f}" if e is not None and np.isfinite(e) else "")


def target_hypotheses(ds: xr.Dataset) -> tuple[list[str], np.ndarray] | None:
    """The hypothesis of every target of a results file: (labels, (target,) index), or None.

    The targets of a ``[[hypotheses]]`` scenario are drawn in blocks, hypothesis by hypothesis, the
    same counts in every realization: the file's ``hypothesis_targets`` (hypothesis,), labelled by its
    ``hypothesis`` coordinate. None where the file does not record them.
    """
    if "hypothesis_targets" not in ds or "target" not in ds.dims:
        return None
    counts = np.asarray(ds["hypothesis_targets"].values, np.int64)
    if counts.sum() != ds.sizes["target"]:
        return None
    labels = [str(v) for v in ds["hypothesis"].values]
    return labels, np.repeat(np.arange(len(labels)), counts)


def _has_hypotheses(ds: xr.Dataset) -> bool:
    """Whether the file's scenario (``scenario_toml``) has ``[[hypotheses]]``."""
    try:
        return bool(tomllib.loads(str(ds.attrs.get("scenario_toml", ""))).get("hypotheses"))
    except tomllib.TOMLDecodeError:
        return False


def hypothesis_accounting(ds: xr.Dataset) -> dict | None:
    """POC, POD and POS of every hypothesis, day by day and cumulative, per strategy.

    With POS_h(d) the fraction of hypothesis h's targets found by window d's end (mean over
    realizations) and w_h its share of the targets: POC_h(d) = w_h (1 - POS_h(d-1)) / sum_k w_k (1 -
    POS_k(d-1)) is the probability that the target is h's given that nothing was found before day d
    (Bayes; POC_h(0) = w_h); POD_h(d) = (POS_h(d) - POS_h(d-1)) / (1 - POS_h(d-1)) what day d finds of
    h's targets still missing; the cumulative POS of the search is sum_h w_h POS_h(d).

    Returns
    -------
    dict or None
        ``labels``, ``weights`` (H,), and ``strategies``: name -> {``poc``, ``pod``, ``pos``} arrays
        (H, days) (``pos`` cumulative); None without hypotheses.
    """
    hyp = target_hypotheses(ds)
    if hyp is None or "detection_time" not in ds:
        return None
    labels, idx = hyp
    H = len(labels)
    w = np.bincount(idx, minlength=H) / idx.size
    ends = np.asarray(ds["window_end"].values).astype("datetime64[ns]")
    det = np.asarray(ds["detection_time"].values).astype("datetime64[ns]")  # (S, R, M), NaT: not found
    out = {}
    for si, name in enumerate(str(v) for v in ds["strategy"].values):
        found = ~np.isnat(det[si])[:, :, None] & (det[si][:, :, None] <= ends[None, None, :])  # (R, M, days)
        pos = np.stack([found[:, idx == h].mean(axis=(0, 1)) if np.any(idx == h) else np.zeros(ends.size)
                        for h in range(H)])  # (H, days)
        before = np.concatenate([np.zeros((H, 1)), pos[:, :-1]], axis=1)
        left = w[:, None] * (1 - before)
        poc = left / np.where(left.sum(axis=0) > 0, left.sum(axis=0), 1.0)
        pod = np.where(before < 1, (pos - before) / np.where(before < 1, 1 - before, 1.0), 0.0)
        out[name] = {"poc": poc, "pod": pod, "pos": pos}
    return {"labels": labels, "weights": w, "strategies": out}


def _hypothesis_lines(ds: xr.Dataset) -> list[str]:
    acc = hypothesis_accounting(ds)
    if acc is None:
        if _has_hypotheses(ds) and "hypothesis_targets" not in ds:
            return ["## Accounting by hypothesis", "",
                    "Not recorded in this results file (no `hypothesis_targets`).", ""]
        return []
    days = [np.datetime_as_string(np.datetime64(d, "D")) for d in ds["day"].values]
    out = ["## Accounting by hypothesis", "",
           "Per hypothesis and day: POC, the probability that the target is that hypothesis' given that nothing "
           "was found before the day (its weight updated by Bayes on the searches that failed); POD, what the "
           "day's search finds of that hypothesis' targets still missing; POS, the fraction of its targets found "
           "by the day's end (cumulative), all in percent, mean over realizations. The search's POS is the sum "
           "of weight x POS.", ""]
    for name, a in acc["strategies"].items():
        out += [f"{name}:", "", "| hypothesis (weight) | " + " | ".join(f"{d}: POC / POD / POS" for d in days)
                + " |", "|---|" + "---|" * len(days)]
        for h, lab in enumerate(acc["labels"]):
            cells = [f"{_pct(a['poc'][h, d])} / {_pct(a['pod'][h, d])} / {_pct(a['pos'][h, d])}"
                     for d in range(len(days))]
            out.append(f"| {lab} ({acc['weights'][h]:.2f}) | " + " | ".join(cells) + " |")
        total = acc["weights"] @ a["pos"]
        out.append("| **search** | " + " | ".join(f"POS {_pct(v)}" for v in total) + " |")
        out.append("")
    return out


def half_mass_area_km2(ds: xr.Dataset, day: int = 0) -> float:
    """Area (km2) of the densest cells that hold half of the density on a search day.

    A planner's measure of how concentrated the targets are: convergence zones shrink it,
    stretching and dispersion grow it.
    """
    p = np.sort(np.asarray(ds["density_day"].isel(day=day).values, dtype=np.float64).ravel())[::-1]
    dA = float(ds.attrs.get("dx_m", abs(float(ds.x[1] - ds.x[0])))) ** 2
    mass = np.cumsum(p) * dA
    if mass.size == 0 or mass[-1] <= 0:
        return float("nan")
    k = int(np.searchsorted(mass, 0.5 * mass[-1])) + 1
    return k * dA / 1e6


def effort_poc(ds: xr.Dataset, day: int = 0) -> float:
    """POC of the densest area one day's effort can sweep: the planner's best possible day.

    Effort Z = sweep width x track length flown that day (the results file's ``effort``, m2);
    the fraction of the density held by the Z m2 of densest cells. Convergence raises it;
    dispersion lowers it. NaN for a file without ``effort`` (or with a NaN one).
    """
    if "effort" not in ds or "density_day" not in ds:
        return float("nan")
    z = float(ds["effort"].values[day])
    if not np.isfinite(z):
        return float("nan")
    p = np.sort(np.asarray(ds["density_day"].isel(day=day).values, dtype=np.float64).ravel())[::-1]
    dA = float(ds.attrs.get("dx_m", abs(float(ds.x[1] - ds.x[0])))) ** 2
    if p.sum() <= 0:
        return float("nan")
    return float(p[: int(z / dA)].sum() / p.sum())


def delay_effect(delayed: dict[str, xr.Dataset], strategy: str = REFERENCE) -> tuple[list[dict], bool | None]:
    """First-day success (and after five days) per delayed start, and whether it rises with the delay.

    Parameters
    ----------
    delayed : dict of str to xarray.Dataset
        Delay label (e.g. "5 days") to the results of that run; labels with numbers are ordered.
    strategy : str
        The strategy compared (the paper: mDSMC).

    Returns
    -------
    (list of dict, bool or None)
        Rows with ``label``, ``first_day_mean``, ``first_day_sem``, ``day5_mean`` (None with fewer
        than five days) in delay order; True when the first-day mean rises strictly with the
        delay (None with fewer than two delays).
    """
    rows = []
    for label in order_delays(delayed):
        w = window_success(delayed[label], strategy)
        rows.append({"label": label, "first_day_mean": float(w[:, 0].mean()),
                     "first_day_sem": _std(w[:, 0]) / math.sqrt(w.shape[0]),
                     "day5_mean": float(w[:, 4].mean()) if w.shape[1] >= 5 else None,
                     "half_area_km2": half_mass_area_km2(delayed[label]),
                     "effort_poc": effort_poc(delayed[label])})
    if len(rows) < 2:
        return rows, None
    firsts = [r["first_day_mean"] for r in rows]
    return rows, all(b > a for a, b in zip(firsts[:-1], firsts[1:], strict=True))


# --- the report --------------------------------------------------------------------------------


def write_report(ds: xr.Dataset, path, runtime_s: float | None = None, command: str | None = None,
                 delayed: dict[str, xr.Dataset] | None = None, notes=None) -> Path:
    """Write report.md: settings, summary table, comparison with the paper, figures, provenance.

    Parameters
    ----------
    ds : xarray.Dataset
        A results Dataset.
    path : str or Path
        The markdown file, or a folder (then ``report.md`` inside it). Figures and videos found
        under its folder are linked relative to it.
    runtime_s : float, optional
        Wall time of the run (s).
    command : str, optional
        The command line that produced the results.
    delayed : dict of str to xarray.Dataset, optional
        Area P runs by delay label, for the delayed-start comparison.
    notes : str or list of str, optional
        Extra lines for a "Notes" section.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "report.md"
    rows = summary_table(ds)
    a = ds.attrs
    scenario = str(a.get("scenario", "unnamed scenario"))
    out = [f"# {a.get('title', 'tisearch search simulation')}: {scenario}", ""]
    out += _settings(ds)
    out += ["", "## Success over realizations", "", *_table(rows), ""]
    out += ["Final success: at the last sample (after the last window). First day: at the end of the "
            "first window. Paired difference: per-realization (strategy - mDSMC), mean ± standard error, "
            "in percentage points. POC: density mass inside the area that lawnmower searched on day 0.",
            ""]
    hull = area_poc(ds, "hull_polygon", 0)
    if hull is not None:
        out += [f"Planner figure: POC of the convex hull on day 0 = {_pct(hull)} %.", ""]
    out += _bound_lines(ds)
    out += _optimum_lines(ds)
    out += _hypothesis_lines(ds)
    out += _paper_section(ds, rows, scenario, delayed)
    out += ["", "## Figures", ""]
    media = sorted(p for p in path.parent.rglob("*") if p.suffix.lower() in _MEDIA and p.is_file()
                   and not any(part.startswith(".") for part in p.relative_to(path.parent).parts))
    if media:
        out += [f"- [{p.relative_to(path.parent).as_posix()}]({p.relative_to(path.parent).as_posix()})"
                for p in media]
    else:
        out += ["No figures were found beside this report."]
    out += ["", "## Provenance", ""]
    out += [f"Command: `{command}`" if command else "Command: not recorded."]
    if runtime_s is not None:
        out += ["", f"Runtime: {float(runtime_s):.1f} s ({_hms(float(runtime_s))})."]
    if a.get("history"):
        out += ["", f"History: {a['history']}"]
    if notes:
        out += ["", "## Notes", ""]
        out += [f"- {n}" for n in ([notes] if isinstance(notes, str) else list(notes))]
    with atomic_output(path, ".md") as tmp:
        Path(tmp).write_text("\n".join(out) + "\n", encoding="utf-8")
    return path


def _settings(ds: xr.Dataset) -> list[str]:
    a = ds.attrs
    n = a.get("realizations", ds.sizes.get("realization"))
    days = np.asarray(ds["day"].values).astype("datetime64[m]") if "day" in ds.coords else np.array([])
    lines = [f"- Scenario: `{a.get('scenario', '?')}`",
             f"- Realizations: {n}; strategies: {', '.join(str(s) for s in ds['strategy'].values)}"]
    if days.size:
        fleet = ""
        if "aircraft" in ds:
            fleet = f"; aircraft per day: {', '.join(str(int(v)) for v in ds['aircraft'].values)}"
        last = np.datetime64(ds["window_end"].values[-1], "m") if "window_end" in ds else days[-1]
        lines.append(f"- Search days: {days.size}, first window opens {np.datetime_as_string(days[0])}, "
                     f"last closes {np.datetime_as_string(last)} UTC{fleet}")
    if "splash_time" in a:
        lines.append(f"- Splash time: {a['splash_time']}")
    keys = ("sensor_radius_m", "detection_time_s", "speed_kmh", "sweep_width_m", "dx_m", "seed")
    phys = [f"{k} = {a[k]:.1f}" if k == "sweep_width_m" else f"{k} = {a[k]}" for k in keys
            if k in a and not (k == "sweep_width_m" and not np.isfinite(a[k]))]
    if phys:
        lines.append(f"- Settings: {', '.join(phys)}")
    if "effort" in ds and np.isfinite(ds["effort"].values).all():
        lines.append("- Effort per window (sweep width x track flown, km2): "
                     + ", ".join(f"{v / 1e6:,.0f}" for v in ds["effort"].values))
    lines.append(f"- Backend: {a.get('backend', '?')}, precision {a.get('precision', '?')}")
    vers = [f"{k.removesuffix('_version')} {a[k]}" for k in
            ("tisearch_version", "taichi_version", "numpy_version", "xarray_version") if k in a]
    lines.append(f"- Versions: {', '.join(vers) if vers else 'not recorded'}")
    lines.append(f"- Currents: {_currents_source(ds) or 'not recorded'}")
    return lines


def _table(rows: list[dict]) -> list[str]:
    head = ("| strategy | mean final (%) | std (%) | 5 % (%) | 95 % (%) | SEM (%) | first day (%) "
            "| vs mDSMC (pp, paired) | POC day 0 (%) |")
    out = [head, "|" + "---|" * 9]
    for r in rows:
        d = "–"
        if r["diff_mdsmc_mean"] is not None:
            d = f"{_signed(r['diff_mdsmc_mean'])} ± {_err(r['diff_mdsmc_sem'])}"
        out.append(f"| {r['strategy']} | {_pct(r['mean'])} | {_pct(r['std'])} | {_pct(r['p5'])} | "
                   f"{_pct(r['p95'])} | {_err(r['sem'])} | {_pct(r['first_day_mean'])} | {d} | "
                   f"{_pct(r['poc_day0'])} |")
    return out


def _paper_section(ds, rows, scenario: str, delayed) -> list[str]:
    by = {r["strategy"]: r for r in rows}
    area = _area(scenario)
    out = ["## Comparison with the paper", ""]
    src = _currents_source(ds)
    if src is None or src == "synthetic":
        lead = ("This run used tisearch's synthetic ocean" if src == "synthetic" else
                "The currents source is not recorded; the default run uses tisearch's synthetic ocean")
        out += [f"{lead}, not the HYCOM 2014 currents of the paper, so the drifted shapes, and therefore "
                "the absolute success rates, differ from the paper's: compare orderings and effects, "
                "not the digits.", ""]
    else:
        out += [f"Currents: {src}. The paper used HYCOM 2014 surface currents; absolute success rates "
                "match the paper's only as far as these currents and the rest of the set-up do.", ""]
    holds, text = ordering(rows)
    if area == "a":
        out += ["Paper (area A): lawnmower on the reported areas (scenario 1) 33.7 %, lawnmower on the "
                "drift-model hull (scenario 2) 43.8 %; mDSMC captures about 50 % of the targets on the "
                "first day; ordering mDSMC > DSMC > lawnmower.", "",
                "| figure | paper | ours |", "|---|---|---|",
                f"| lawnmower-reported, final | 33.7 % | {_pct_of(by, 'lawnmower-reported', 'mean')} |",
                f"| lawnmower-hull, final | 43.8 % | {_pct_of(by, 'lawnmower-hull', 'mean')} |",
                f"| mDSMC, first day | about 50 % | {_pct_of(by, 'mdsmc', 'first_day_mean')} |", ""]
    elif area == "b":
        out += ["Paper (area B): ordering mDSMC > DSMC > lawnmower; there the reported-area lawnmower "
                "(scenario 1) was not worse than the hull lawnmower (scenario 2).", ""]
        if "lawnmower-reported" in by and "lawnmower-hull" in by:
            rep, hul = by["lawnmower-reported"]["mean"], by["lawnmower-hull"]["mean"]
            out += [f"Ours: lawnmower-reported {_pct(rep)} % vs lawnmower-hull {_pct(hul)} %: reported "
                    f"{'is not worse' if rep >= hul else 'is worse'}.", ""]
    elif area == "p":
        out += ["Paper (area P, Fig. 10): with mDSMC, a later start (5 or 10 days after the splash) "
                "raises the first-day success; a 5-day search finds more when started later.", ""]
    else:
        out += [f"The paper reports no figures for scenario `{scenario}`; only our own ordering is given.",
                ""]
    out += [f"Ordering of our mean final success (mDSMC > DSMC > best lawnmower): {text}", ""]
    out += _matched_lines(by)
    if delayed:
        out += _delay_lines(delayed, area)
    elif area == "p":
        out += ["", "The delayed-start runs were not given, so the delay effect is not checked here."]
    return out


def _matched_lines(by: dict) -> list[str]:
    m = by.get("lawnmower-matched")
    if m is None:
        return ["Lawnmower-matched (a lawnmower over the highest-probability region the fleet's effort "
                "can cover, a strong baseline the paper did not run) was not run."]
    if REFERENCE not in by:
        return [f"Lawnmower-matched: {_pct(m['mean'])} % (mDSMC was not run, so no comparison)."]
    d, e = m["diff_mdsmc_mean"], m["diff_mdsmc_sem"]
    if not np.isfinite(e):
        verdict = "one realization, so no standard error"
    elif abs(d) <= 2.0 * e:
        verdict = "within two standard errors: not distinguishable from mDSMC"
    else:
        verdict = f"{'above' if d > 0 else 'below'} mDSMC by more than two standard errors"
    return [f"Lawnmower-matched (the strong baseline the paper did not run): {_pct(m['mean'])} % against "
            f"mDSMC {_pct(by[REFERENCE]['mean'])} %, paired difference {_signed(d)} ± {_err(e)} pp; "
            f"{verdict}."]


def _delay_lines(delayed: dict, area: str) -> list[str]:
    first = next(iter(delayed.values()))
    names = [str(s) for s in first["strategy"].values]
    strategy = REFERENCE if REFERENCE in names else names[0]
    rows, rises = delay_effect(delayed, strategy)
    out = ["", f"Delayed start ({strategy}):", "",
           "| delay | first day (%) | after 5 days (%) | area holding half of p on day 1 (km2) "
           "| POC of the densest area day 1's effort sweeps (%) |",
           "|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['label']} | {_pct(r['first_day_mean'])} ± {_err(r['first_day_sem'])} | "
                   f"{_pct(r['day5_mean'])} | {r['half_area_km2']:,.0f} | {_pct(r['effort_poc'])} |")
    out.append("")
    if rises is None:
        out.append("Only one delay was run, so the effect of the delay cannot be judged.")
    else:
        seq = " < ".join(f"{_pct(r['first_day_mean'])} %" for r in rows) if rises else \
            ", ".join(f"{r['label']}: {_pct(r['first_day_mean'])} %" for r in rows)
        out.append(f"Does the first-day success rise with the delay? **{'yes' if rises else 'no'}** ({seq})"
                   + ("; the paper found that it does." if area == "p" else "."))
    return out


def order_delays(results: dict) -> list[str]:
    """Delay labels in order of their number ("0 days" < "5 days" < "10 days"); as given otherwise.

    Parameters
    ----------
    results : dict
        Delay label to anything.

    Returns
    -------
    list of str
    """
    labels = list(results)
    nums = [re.search(r"-?\d+(?:\.\d+)?", str(k)) for k in labels]
    if all(m is not None for m in nums):
        keyed = sorted(zip((float(m.group()) for m in nums), range(len(labels)), labels, strict=True))
        return [k for _, _, k in keyed]
    return labels


# --- helpers ------------------------------------------------------------------------------------


def _area(scenario: str) -> str | None:
    m = re.search(r"area[-_ ]?([abp])\b", scenario.lower())
    return m.group(1) if m else None


def _currents_source(ds: xr.Dataset) -> str | None:
    text = ds.attrs.get("scenario_toml")
    if not text:
        return None
    try:
        doc = tomllib.loads(str(text))
    except tomllib.TOMLDecodeError:
        return None
    if doc.get("forcing"):  # a forcing ensemble: every member's source with its weight
        return "; ".join(f"{m.get('source', 'synthetic')} (weight {float(m.get('weight', 1.0)):g})"
                         for m in doc["forcing"])
    src = doc.get("currents", {}).get("source")
    if src is None:
        return None
    return src if isinstance(src, str) else ", ".join(str(s) for s in src)


def _std(v: np.ndarray) -> float:
    v = np.asarray(v, np.float64)
    return float(v.std(ddof=1)) if v.size > 1 else float("nan")


def _pct(v) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    return f"{100.0 * v:.1f}"


def _err(v) -> str:
    """A standard error in percentage points: two decimals, since they are often below 0.1."""
    if v is None or not np.isfinite(v):
        return "–"
    return f"{100.0 * v:.2f}"


def _signed(v) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    return f"{100.0 * v:+.1f}"


def _pct_of(by: dict, name: str, key: str) -> str:
    return f"{_pct(by[name][key])} %" if name in by else "not run"


def _hms(s: float) -> str:
    h, rem = divmod(int(round(s)), 3600)
    m, sec = divmod(rem, 60)
    return f"{h} h {m} min {sec} s" if h else f"{m} min {sec} s"
