"""Speed statistics of the embedded synthetic ocean against the real CMEMS files, same box.

    python benchmarks/ocean_stats.py [--shared ../shared/data]

The CMEMS files are 1 degree, 5-day means, so the synthetic field is compared both raw and
block-averaged the same way (tisearch.ocean.synth.coarsen_like_cmems). Box 85-110 E, 42-18 S.
"""

import argparse
from pathlib import Path

import numpy as np
import xarray as xr

from tisearch.ocean import synth
from tisearch.ocean.currents import open_currents

BOX = (85.0, 110.0, -42.0, -18.0)


def row(name, u, v):
    s = synth.speed_stats(np.asarray(u), np.asarray(v))
    print(f"{name:38s} {s['mean']:6.3f} {s['median']:6.3f} {s['p90']:6.3f} {s['p99']:6.3f} {s['max']:6.3f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    args = ap.parse_args()
    path = synth.ensure_default()
    print(f"{'field (m/s)':38s} {'mean':>6s} {'median':>6s} {'p90':>6s} {'p99':>6s} {'max':>6s}")
    with xr.open_dataset(path) as ds:
        sub = ds.sel(lon=slice(BOX[0], BOX[1]), lat=slice(BOX[2], BOX[3]))
        row("synthetic, raw (1/12 deg, 3-hourly)", sub.water_u.values, sub.water_v.values)
        cu, cv = synth.coarsen_like_cmems(sub.load())
        row("synthetic, 1 deg / 5-day means", cu.values, cv.values)
    for f in sorted(Path(args.shared).glob("cmems_glo_cur_*.nc")):
        c = open_currents(f, box=BOX)
        us, vs = zip(*(c.snapshot(i) for i in range(c.times.size)), strict=True)
        inside = ((c.lon >= BOX[0]) & (c.lon <= BOX[1]))[None, :] & ((c.lat >= BOX[2]) & (c.lat <= BOX[3]))[:, None]
        row(f"CMEMS {f.stem.split('_')[3]}", np.stack(us)[:, inside], np.stack(vs)[:, inside])


if __name__ == "__main__":
    main()
