"""The cost of mDSMC's local refresh of the potential against its halo (issue 12).

    python benchmarks/bench_refresh.py [--halos 16,12,8] [--realizations 50] [--aircraft 10]

Times one refresh's two parts on area A's grid (432 x 512 cells): the mismatch's change on each
aircraft's box (``mdsmc_box_change``) and its potential on the aircraft's 6 x 6 patch
(``LocalRefresh.correct``), for each halo, alternated over five repeats (the fastest kept), on random
grids (the cost does not depend on the values). Prints ms per realization and the ratio to the first
halo. One thread, as a refresh's share of the realizations runs.
"""

import argparse
import time

import numpy as np

from tisearch.search.potential import sobolev_weights
from tisearch.search.potential_refresh import LocalRefresh
from tisearch.search.strategies.steered import mdsmc_box_change


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--halos", default="16,12,8")
    ap.add_argument("--realizations", type=int, default=50)
    ap.add_argument("--aircraft", type=int, default=10)
    args = ap.parse_args()
    ny, nx, dx, n_r, n_a = 432, 512, 1836.0, args.realizations, args.aircraft
    weights = sobolev_weights(ny, nx, nx * dx, ny * dx, -0.5).astype(np.float32)
    rng = np.random.default_rng(0)
    lnp = rng.standard_normal((ny, nx)).astype(np.float32)
    cov, s0 = rng.random((n_r, ny, nx), np.float32), rng.random((n_r, ny, nx), np.float32)
    alpha = rng.random(n_r).astype(np.float32)
    oi, oj = rng.integers(40, nx - 80, (n_r, n_a)), rng.integers(40, ny - 80, (n_r, n_a))
    refs = {h: LocalRefresh(weights, 6, h, np.float32) for h in map(int, args.halos.split(","))}
    best = {h: np.inf for h in refs}
    for _ in range(5):
        for h, ref in refs.items():
            t = time.perf_counter()
            for _ in range(5):
                ref.correct(mdsmc_box_change(lnp, alpha, cov, s0, oi - h, oj - h, ref.box))
            best[h] = min(best[h], (time.perf_counter() - t) / 5 / n_r * 1e3)
    first = next(iter(best.values()))
    print(f"{n_r} realizations x {n_a} aircraft, grid {ny} x {nx}: ms per realization (fastest of 5)")
    for h, ms in best.items():
        print(f"  halo {h:3d} cells (box {refs[h].box:3d}): {ms:7.4f} ms  {ms / first:5.2f}x")


if __name__ == "__main__":
    main()
