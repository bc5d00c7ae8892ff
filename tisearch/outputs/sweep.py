"""A sweep's outputs: sweep.nc (CF), sweep.png (success against each swept key) and sweep.md (the table).

The Dataset comes from :func:`tisearch.jobs.sweep.run_sweep`: ``success_first_day`` and
``success_final`` with one dimension per swept key (each a coordinate whose ``tisearch_key``
attribute is the dotted scenario key), then ``strategy`` and ``realization``. Means and standard
errors are over realizations (sample standard deviation, ``ddof=1``, over sqrt(R)); differences
between settings are *paired*: every cell ran the same realizations with the same seeds, so a
difference is taken realization by realization before it is averaged.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import xarray as xr

from tisearch.outputs import style
from tisearch.outputs.atomic import atomic_output
from tisearch.outputs.cf import write_netcdf
from tisearch.outputs.report import window_success

VARIABLES = (("success_first_day", "first day"), ("success_final", "final"))
_STYLES = ("-", "--", ":", "-.")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def first_and_final(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(strategy, realization) success at the end of the first and of the last window of a results Dataset."""
    names = [str(s) for s in ds["strategy"].values]
    w = np.stack([window_success(ds, n) for n in names])  # (strategy, realization, day)
    return w[:, :, 0], w[:, :, -1]


def swept_dims(ds: xr.Dataset) -> list[str]:
    """The setting dimensions of a sweep Dataset, in order."""
    return [d for d in ds["success_final"].dims if d not in ("strategy", "realization")]


def key_of(ds: xr.Dataset, dim: str) -> str:
    """The dotted scenario key of a setting dimension."""
    return str(ds[dim].attrs.get("tisearch_key", dim))


def mean_sem(a: np.ndarray, axis: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error of the mean over ``axis`` (NaN error with one sample)."""
    a = np.asarray(a, np.float64)
    n = a.shape[axis]
    sem = a.std(axis=axis, ddof=1) / math.sqrt(n) if n > 1 else np.full(np.delete(a.shape, axis), np.nan)
    return a.mean(axis=axis), sem


def _value_text(ds: xr.Dataset, dim: str, i: int) -> str:
    v = ds[dim].values[i]
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)


def _pct(v) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{100 * v:.1f}"


def table_lines(ds: xr.Dataset) -> list[str]:
    """The markdown table: one row per cell and strategy; paired differences against each key's first value."""
    dims = swept_dims(ds)
    names = [str(s) for s in ds["strategy"].values]
    head = [key_of(ds, d) + (f" ({ds[d].attrs['units']})" if ds[d].attrs.get("units", "1") != "1" else "")
            for d in dims]
    cols = head + ["strategy", "first day (%)", "final (%)"]
    cols += [f"first day - {key_of(ds, d)} = {_value_text(ds, d, 0)} (points, paired)" for d in dims]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    first = ds["success_first_day"].values
    final = ds["success_final"].values
    for idx in itertools.product(*(range(ds.sizes[d]) for d in dims)):
        for s, name in enumerate(names):
            f_m, f_e = mean_sem(first[idx + (s,)])
            z_m, z_e = mean_sem(final[idx + (s,)])
            row = [_value_text(ds, d, i) for d, i in zip(dims, idx, strict=True)] + [style.label(name)]
            row += [f"{_pct(f_m)} ({_pct(f_e)})", f"{_pct(z_m)} ({_pct(z_e)})"]
            for k in range(len(dims)):
                if idx[k] == 0:
                    row.append("-")
                    continue
                ref = idx[:k] + (0,) + idx[k + 1:]
                d_m, d_e = mean_sem(first[idx + (s,)] - first[ref + (s,)])
                row.append(f"{100 * d_m:+.1f} ({_pct(d_e)})")
            out.append("| " + " | ".join(row) + " |")
    return out


def write_markdown(ds: xr.Dataset, path, command: str | None = None) -> Path:
    """sweep.md: what was swept, then the table (mean over realizations, standard error in brackets)."""
    dims = swept_dims(ds)
    lines = [f"# Sweep of {ds.attrs.get('scenario', '')}", ""]
    if command:
        lines += ["```", command, "```", ""]
    lines += ["- swept: " + ", ".join(f"`{key_of(ds, d)}` = " + ", ".join(_value_text(ds, d, i)
                                                                           for i in range(ds.sizes[d]))
                                         for d in dims),
              f"- fixed: {ds.attrs.get('fixed_settings', 'none')}",
              f"- {ds.sizes['realization']} realizations per cell, seed {ds.attrs.get('seed')}, the same in every "
              "cell (paired); backend " + str(ds.attrs.get("backend", "")) + f", {ds.attrs.get('precision', '')}",
              f"- wall time {ds.attrs.get('runtime_s', float('nan')):.0f} s", "",
              "Success: mean over realizations (standard error in brackets), in percent. The difference "
              "columns are taken realization by realization against the same cell with that key at its "
              "first value (mean and standard error of the differences, in points).", ""]
    lines += table_lines(ds)
    with atomic_output(path, ".md") as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return Path(path)


def plot(ds: xr.Dataset, path) -> Path:
    """sweep.png: success against each swept key (columns), first day and final (rows).

    One line per strategy (its registry colour) and per combination of the other keys (line style
    and marker); mean over realizations with standard-error bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dims = swept_dims(ds)
    names = [str(s) for s in ds["strategy"].values]
    rows = VARIABLES
    if np.array_equal(ds["success_first_day"].values, ds["success_final"].values):  # one search window
        rows = (("success_first_day", "first day = final"),)
    fig, axs = plt.subplots(len(rows), len(dims), figsize=(4.6 * len(dims) + 1.0, 3.6 * len(rows)),
                            squeeze=False, constrained_layout=True)
    for col, dim in enumerate(dims):
        others = [d for d in dims if d != dim]
        x = ds[dim].values
        numeric = x.dtype.kind in "fiu"
        xs = x if numeric else np.arange(x.size)
        for row, (var, what) in enumerate(rows):
            ax = axs[row, col]
            da = ds[var].transpose(*others, dim, "strategy", "realization")
            for k, combo in enumerate(itertools.product(*(range(ds.sizes[d]) for d in others))):
                sub = da.values[combo] if others else da.values
                for s, name in enumerate(names):
                    m, e = mean_sem(sub[:, s, :])
                    extra = ", ".join(f"{key_of(ds, d)} {_value_text(ds, d, i)}"
                                      for d, i in zip(others, combo, strict=True))
                    ax.errorbar(xs, 100 * m, yerr=None if not np.isfinite(e).all() else 100 * e,
                                color=style.colour(name), ls=_STYLES[k % len(_STYLES)],
                                marker=_MARKERS[k % len(_MARKERS)], ms=4, capsize=3, lw=1.4,
                                label=style.label(name) + (f" ({extra})" if extra else ""))
            units = ds[dim].attrs.get("units")
            ax.set_xlabel(key_of(ds, dim) + (f" [{units}]" if units and units != "1" else ""))
            if not numeric:
                ax.set_xticks(xs, [str(v) for v in x], rotation=20)
            ax.set_ylabel(f"success, {what} (%)")
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{ds.attrs.get('scenario', '')}: success against each swept setting "
                 f"({ds.sizes['realization']} realizations, mean and standard error)", fontsize=10)
    with atomic_output(path, ".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


def write_all(ds: xr.Dataset, out_dir, command: str | None = None) -> None:
    """sweep.nc, sweep.png and sweep.md into ``out_dir``, each written atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_netcdf(ds, out_dir / "sweep.nc", history=command or "tisearch sweep")
    plot(ds, out_dir / "sweep.png")
    write_markdown(ds, out_dir / "sweep.md", command=command)
