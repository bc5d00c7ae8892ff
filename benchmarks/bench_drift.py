"""Drift throughput: Taichi RK4 against a plain numpy RK4, side by side, on the synthetic ocean.

    python benchmarks/bench_drift.py [--tracers 100000,1000000] [--hours 48] [--backend cpu]

Both integrate the same particles through the same regridded snapshots (bilinear in
space, linear in time, dt = 1 h) over the same period; the numpy version is the obvious
vectorised one. Prints particle-steps per second and the ratio, and the largest
difference between the two end positions (they must agree to rounding).
"""

import argparse
import time

import numpy as np

from tisearch import backend


def numpy_rk4(flow, x, y, t0, t1, dt):
    """Vectorised numpy RK4 with the same sampling as kernels/drift.py (no beaching)."""
    g = flow.grid

    def bil(f, x, y):
        fx = np.clip((x - g.x0) / g.dx - 0.5, 0, g.nx - 1)
        fy = np.clip((y - g.y0) / g.dx - 0.5, 0, g.ny - 1)
        i = np.clip(np.floor(fx).astype(np.int64), 0, g.nx - 2)
        j = np.clip(np.floor(fy).astype(np.int64), 0, g.ny - 2)
        ax, ay = fx - i, fy - j
        return ((1 - ax) * (1 - ay) * f[j, i] + ax * (1 - ay) * f[j, i + 1] + (1 - ax) * ay * f[j + 1, i]
                + ax * ay * f[j + 1, i + 1])

    for k, a, b in flow.intervals(t0, t1):
        ua, va = flow.snapshot(k)
        ub, vb = flow.snapshot(k + 1)
        span = flow.times_s[k + 1] - flow.times_s[k]
        n = max(1, int(np.ceil((b - a) / dt - 1e-9)))
        h = (b - a) / n
        t = a - flow.times_s[k]

        def vel(x, y, t, ua=ua, va=va, ub=ub, vb=vb, span=span):
            w = t / span
            return ((1 - w) * bil(ua, x, y) + w * bil(ub, x, y), (1 - w) * bil(va, x, y) + w * bil(vb, x, y))

        for _ in range(n):
            k1 = vel(x, y, t)
            k2 = vel(x + 0.5 * h * k1[0], y + 0.5 * h * k1[1], t + 0.5 * h)
            k3 = vel(x + 0.5 * h * k2[0], y + 0.5 * h * k2[1], t + 0.5 * h)
            k4 = vel(x + h * k3[0], y + h * k3[1], t + h)
            x = x + h * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6
            y = y + h * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6
            t += h
    return x, y


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracers", default="100000,1000000")
    ap.add_argument("--hours", type=float, default=48.0)
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--precision", default="f64")
    args = ap.parse_args()
    info = backend.init(args.backend, args.precision)
    import shapely

    from tisearch.config import scenario as scn
    from tisearch.config.assemble import prepare_drift
    from tisearch.search.drift import Drifter, Particles
    from tisearch.search.seeding import uniform_in_polygon

    s = scn.load_scenario("mh370-area-a")
    t_end = np.datetime64(s.splash.time, "ns") + np.timedelta64(int(args.hours * 3600), "s")
    plane, flow, splash, currents, _ = prepare_drift(s, t_end)
    # regrid the snapshots once, outside the timing: both integrators then read the same arrays
    from tisearch.ocean.flow import FlowField

    nk = int(np.searchsorted(flow.times_s, args.hours * 3600)) + 1
    snaps = [flow.snapshot(k) for k in range(nk)]
    flow = FlowField.from_arrays(flow.grid, flow.times_s[:nk], [u for u, _ in snaps], [v for _, v in snaps],
                                 land=flow.land, dtype=flow.dtype)
    area = shapely.box(*splash.buffer(100e3).bounds)
    print(f"machine: {info.arch} backend, {info.precision}; flow grid {flow.grid.nx}x{flow.grid.ny}; "
          f"{args.hours:g} h at dt = 1 h; {currents.describe()}")
    print(f"{'tracers':>9s} {'taichi Mps/s':>13s} {'numpy Mps/s':>12s} {'ratio':>6s} {'max |dx| m':>10s}")
    for n in (int(v) for v in args.tracers.split(",")):
        xy = uniform_in_polygon(area, n, np.random.default_rng(0))
        dr = Drifter(flow, "rk4", 3600.0)
        warm = Particles(xy[:1000, 0], xy[:1000, 1])
        dr.advance(warm, 0.0, 7200.0)  # compile outside the timing
        p = Particles(xy[:, 0], xy[:, 1])
        t = time.perf_counter()
        dr.advance(p, 0.0, args.hours * 3600)
        t_ti = time.perf_counter() - t
        steps = n * int(args.hours)
        t = time.perf_counter()
        nx, ny = numpy_rk4(flow, xy[:, 0].astype(np.float64), xy[:, 1].astype(np.float64), 0.0, args.hours * 3600,
                           3600.0)
        t_np = time.perf_counter() - t
        dmax = float(np.max(np.hypot(nx - p.x, ny - p.y)))
        print(f"{n:9d} {steps / t_ti / 1e6:13.1f} {steps / t_np / 1e6:12.2f} {t_np / t_ti:6.1f} {dmax:10.2e}",
              flush=True)


if __name__ == "__main__":
    main()
