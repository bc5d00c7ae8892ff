"""Drift throughput: Taichi RK4 against a plain numpy RK4, side by side, on the synthetic ocean.

    python benchmarks/bench_drift.py [--tracers 100000,1000000] [--hours 48] [--backend cpu] [--precision f32]

Both integrate the same particles through the same snapshots over the same period (RK4,
dt = 1 h): tisearch samples the currents on their own lon/lat grid (bilinear in lon/lat,
linear in time) with particles on the search plane, mapped to the sphere and back inside the
kernel; the numpy version is the obvious vectorised RK4 in lon/lat on the same sphere. Prints
particle-steps per second, the ratio, and the largest distance between the two end positions
(they must agree to rounding: f64 ~1e-6 m, f32 ~ a metre).

A second line per size gives the cost of the rest of the drift equation: the same drift with
the embedded synthetic 10 m wind, an aircraft-debris leeway (jibing) and K = 10 m^2/s.
"""

import argparse
import time

import numpy as np

from tisearch import backend

R = 6371007.181


def numpy_rk4_lonlat(flow, lon, lat, t0, t1, dt):
    """Vectorised numpy RK4 in lon/lat (degrees) with the same sampling as kernels/drift.py (no beaching)."""
    nd = flow.nodes
    lon0, dlon = np.rad2deg(nd.a0), np.rad2deg(1.0 / nd.ia)
    lat0, dlat = np.rad2deg(nd.b0), np.rad2deg(1.0 / nd.ib)

    def bil(f, lo, la):
        fx = np.clip((lo - lon0) / dlon, 0, nd.na - 1)
        fy = np.clip((la - lat0) / dlat, 0, nd.nb - 1)
        i = np.clip(np.floor(fx).astype(np.int64), 0, nd.na - 2)
        j = np.clip(np.floor(fy).astype(np.int64), 0, nd.nb - 2)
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

        def vel(lo, la, t, ua=ua, va=va, ub=ub, vb=vb, span=span):
            w = t / span
            u = (1 - w) * bil(ua, lo, la) + w * bil(ub, lo, la)
            v = (1 - w) * bil(va, lo, la) + w * bil(vb, lo, la)
            return np.rad2deg(u / (R * np.cos(np.deg2rad(la)))), np.rad2deg(v / R)

        for _ in range(n):
            k1 = vel(lon, lat, t)
            k2 = vel(lon + 0.5 * h * k1[0], lat + 0.5 * h * k1[1], t + 0.5 * h)
            k3 = vel(lon + 0.5 * h * k2[0], lat + 0.5 * h * k2[1], t + 0.5 * h)
            k4 = vel(lon + h * k3[0], lat + h * k3[1], t + h)
            lon = lon + h * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6
            lat = lat + h * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6
            t += h
    return lon, lat


def _wind_for(flow, currents, t_end, plane):
    """The embedded synthetic 10 m wind over the currents' box, as the leeway variant of area A reads it."""
    from tisearch.config import scenario as scn
    from tisearch.config.assemble import scenario_wind

    s = scn.load_scenario("mh370-area-a-leeway")
    wind, _, _ = scenario_wind(s, plane, flow, currents, np.datetime64(s.splash.time, "ns"), t_end)
    return wind, "the synthetic 10 m wind (hourly steps split at its 3-hourly times)"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracers", default="100000,1000000")
    ap.add_argument("--hours", type=float, default=48.0)
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--precision", default="f64")
    ap.add_argument("--no-wind", action="store_true", help="skip the wind + leeway + diffusion line")
    args = ap.parse_args()
    info = backend.init(args.backend, args.precision)
    import shapely

    from tisearch.config import scenario as scn
    from tisearch.config.assemble import prepare_drift
    from tisearch.ocean.leeway import classes, draw_leeway
    from tisearch.search.drift import Drifter, Particles
    from tisearch.search.seeding import uniform_in_polygon

    s = scn.load_scenario("mh370-area-a")
    t_end = np.datetime64(s.splash.time, "ns") + np.timedelta64(int(args.hours * 3600), "s")
    plane, flow, splash, currents, _ = prepare_drift(s, t_end)
    area = shapely.box(*splash.buffer(100e3).bounds)
    nd = flow.nodes
    print(f"machine: {info.arch} backend, {info.precision}; currents on their own grid {nd.na}x{nd.nb} "
          f"(lon x lat); {args.hours:g} h at dt = 1 h; {currents.describe()}")
    wind, wlabel = (None, "") if args.no_wind else _wind_for(flow, currents, t_end, plane)
    print(f"{'tracers':>9s} {'taichi Mps/s':>13s} {'numpy Mps/s':>12s} {'ratio':>6s} {'max |dx| m':>10s}")
    for n in (int(v) for v in args.tracers.split(",")):
        xy = uniform_in_polygon(area, n, np.random.default_rng(0))
        dr = Drifter(flow, "rk4", 3600.0)
        warm = Particles(xy[:1000, 0], xy[:1000, 1])
        dr.advance(warm, 0.0, 7200.0)  # compile and read the first snapshots outside the timing
        p = Particles(xy[:, 0], xy[:, 1])
        t = time.perf_counter()
        dr.advance(p, 0.0, args.hours * 3600)
        t_ti = time.perf_counter() - t
        steps = n * int(args.hours)
        lon0, lat0 = plane.inverse(xy[:, 0], xy[:, 1])
        t = time.perf_counter()
        elon, elat = numpy_rk4_lonlat(flow, lon0, lat0, 0.0, args.hours * 3600, 3600.0)
        t_np = time.perf_counter() - t
        ex, ey = plane.forward(elon, elat)
        dmax = float(np.max(np.hypot(ex - p.x, ey - p.y)))
        print(f"{n:9d} {steps / t_ti / 1e6:13.1f} {steps / t_np / 1e6:12.2f} {t_np / t_ti:6.1f} {dmax:10.2e}",
              flush=True)
        if wind is not None:
            coef, sign = draw_leeway(classes()["aircraft-debris"], n, np.random.default_rng(1))
            dw = Drifter(flow, "rk4", 3600.0, wind=wind, diffusivity_m2s=10.0, jibe_per_hour=0.04)
            dw.advance(Particles(xy[:1000, 0], xy[:1000, 1], coef=coef[:1000], sign=sign[:1000]), 0.0, 7200.0)
            q = Particles(xy[:, 0], xy[:, 1], coef=coef, sign=sign)
            t = time.perf_counter()
            dw.advance(q, 0.0, args.hours * 3600)
            t_w = time.perf_counter() - t
            print(f"{'':9s} {steps / t_w / 1e6:13.1f}  "
                  f"<- with {wlabel}, aircraft-debris leeway, K = 10 m2/s ({t_w / t_ti:.2f} x the time)",
                  flush=True)


if __name__ == "__main__":
    main()
