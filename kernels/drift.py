"""Lagrangian advection kernels: bilinear-in-space, linear-in-time velocity sampling.

Velocities live on a uniform plane grid (cell centres, arrays (ny, nx)); two
snapshots (a at the start, b at the end of the current interval) are held at a time.
Times inside a kernel are relative to the interval start, so float32 keeps sub-second
resolution however long the drift.

Particle states: 0 = adrift, 1 = beached (reached a land cell, stopped there),
2 = left the velocity grid (stopped at its last position inside).
"""

import taichi as ti

ADRIFT = 0
BEACHED = 1
OUTSIDE = 2


@ti.func
def _cell(x, y, x0, y0, dx, nx, ny):
    """Fractional cell-centre coordinates (fx, fy) of a point."""
    return (x - x0) / dx - 0.5, (y - y0) / dx - 0.5


@ti.func
def inside(x, y, x0, y0, dx, nx, ny) -> ti.i32:
    """1 if (x, y) lies within the band spanned by the cell centres (where bilinear is defined)."""
    fx, fy = _cell(x, y, x0, y0, dx, nx, ny)
    return ti.cast((fx >= 0.0) and (fx <= nx - 1.0) and (fy >= 0.0) and (fy <= ny - 1.0), ti.i32)


@ti.func
def bilinear(f: ti.template(), x, y, x0, y0, dx, nx, ny):
    """Bilinear interpolation of f (ny, nx) at (x, y); clamped at the edges."""
    fx, fy = _cell(x, y, x0, y0, dx, nx, ny)
    fx = ti.min(ti.max(fx, 0.0), nx - 1.0)
    fy = ti.min(ti.max(fy, 0.0), ny - 1.0)
    i = ti.min(ti.cast(ti.floor(fx), ti.i32), nx - 2)
    j = ti.min(ti.cast(ti.floor(fy), ti.i32), ny - 2)
    i = ti.max(i, 0)
    j = ti.max(j, 0)
    ax = fx - i
    ay = fy - j
    return (
        (1.0 - ax) * (1.0 - ay) * f[j, i]
        + ax * (1.0 - ay) * f[j, i + 1]
        + (1.0 - ax) * ay * f[j + 1, i]
        + ax * ay * f[j + 1, i + 1]
    )


@ti.func
def on_land(land: ti.template(), x, y, x0, y0, dx, nx, ny) -> ti.i32:
    """1 if the cell containing (x, y) is land."""
    i = ti.cast(ti.floor((x - x0) / dx), ti.i32)
    j = ti.cast(ti.floor((y - y0) / dx), ti.i32)
    i = ti.min(ti.max(i, 0), nx - 1)
    j = ti.min(ti.max(j, 0), ny - 1)
    return ti.cast(land[j, i] != 0, ti.i32)


@ti.func
def velocity(uv: ti.template(), x, y, t, span, x0, y0, dx, nx, ny):
    """Velocity (m/s) at (x, y) and time t in [0, span] of the interval (linear in time).

    ``uv`` is (ny, nx, 4): u and v of the interval's start snapshot, then of its end one,
    interleaved so that each bilinear corner is one cache line. The cell and weights are
    found once and shared by the four values.
    """
    w = 0.0
    if span > 0.0:
        w = ti.min(ti.max(t / span, 0.0), 1.0)
    fx, fy = _cell(x, y, x0, y0, dx, nx, ny)
    fx = ti.min(ti.max(fx, 0.0), nx - 1.0)
    fy = ti.min(ti.max(fy, 0.0), ny - 1.0)
    i = ti.max(ti.min(ti.cast(ti.floor(fx), ti.i32), nx - 2), 0)
    j = ti.max(ti.min(ti.cast(ti.floor(fy), ti.i32), ny - 2), 0)
    ax = fx - i
    ay = fy - j
    w00 = (1.0 - ax) * (1.0 - ay)
    w10 = ax * (1.0 - ay)
    w01 = (1.0 - ax) * ay
    w11 = ax * ay
    ua = w00 * uv[j, i, 0] + w10 * uv[j, i + 1, 0] + w01 * uv[j + 1, i, 0] + w11 * uv[j + 1, i + 1, 0]
    va = w00 * uv[j, i, 1] + w10 * uv[j, i + 1, 1] + w01 * uv[j + 1, i, 1] + w11 * uv[j + 1, i + 1, 1]
    ub = w00 * uv[j, i, 2] + w10 * uv[j, i + 1, 2] + w01 * uv[j + 1, i, 2] + w11 * uv[j + 1, i + 1, 2]
    vb = w00 * uv[j, i, 3] + w10 * uv[j, i + 1, 3] + w01 * uv[j + 1, i, 3] + w11 * uv[j + 1, i + 1, 3]
    return (1.0 - w) * ua + w * ub, (1.0 - w) * va + w * vb


@ti.func
def _settle(px: ti.template(), py: ti.template(), state: ti.template(), p, x, y, xn, yn,
            land: ti.template(), x0, y0, dx, nx, ny) -> ti.i32:
    """Apply one accepted step: returns 1 if the particle stopped (beached or outside)."""
    stopped = 0
    if inside(xn, yn, x0, y0, dx, nx, ny) == 0:
        state[p] = OUTSIDE
        px[p] = x
        py[p] = y
        stopped = 1
    elif on_land(land, xn, yn, x0, y0, dx, nx, ny) == 1:
        state[p] = BEACHED
        px[p] = xn
        py[p] = yn
        stopped = 1
    return stopped


@ti.kernel
def advance_fixed(
    px: ti.types.ndarray(ndim=1),
    py: ti.types.ndarray(ndim=1),
    state: ti.types.ndarray(ndim=1),
    uv: ti.types.ndarray(ndim=3),
    land: ti.types.ndarray(ndim=2),
    x0: float,
    y0: float,
    dx: float,
    nx: ti.i32,
    ny: ti.i32,
    span: float,
    t_start: float,
    dt: float,
    nsteps: ti.i32,
    order: ti.i32,
):
    """Advance every adrift particle ``nsteps`` steps of ``dt`` from ``t_start`` (s, interval time).

    order 1 is forward Euler, order 4 the classical Runge-Kutta (all four stages at
    their proper times, the last one a full step ahead).
    """
    for p in px:
        if state[p] == ADRIFT:
            x = px[p]
            y = py[p]
            t = t_start
            for _ in range(nsteps):
                xn = x
                yn = y
                if order == 1:
                    u1, v1 = velocity(uv, x, y, t, span, x0, y0, dx, nx, ny)
                    xn = x + dt * u1
                    yn = y + dt * v1
                else:
                    h = 0.5 * dt
                    u1, v1 = velocity(uv, x, y, t, span, x0, y0, dx, nx, ny)
                    u2, v2 = velocity(uv, x + h * u1, y + h * v1, t + h, span, x0, y0, dx, nx, ny)
                    u3, v3 = velocity(uv, x + h * u2, y + h * v2, t + h, span, x0, y0, dx, nx, ny)
                    u4, v4 = velocity(uv, x + dt * u3, y + dt * v3, t + dt, span, x0, y0, dx, nx, ny)
                    xn = x + dt * (u1 + 2.0 * u2 + 2.0 * u3 + u4) / 6.0
                    yn = y + dt * (v1 + 2.0 * v2 + 2.0 * v3 + v4) / 6.0
                if _settle(px, py, state, p, x, y, xn, yn, land, x0, y0, dx, nx, ny) == 1:
                    break
                x = xn
                y = yn
                t += dt
            if state[p] == ADRIFT:
                px[p] = x
                py[p] = y


@ti.kernel
def advance_rk45(
    px: ti.types.ndarray(ndim=1),
    py: ti.types.ndarray(ndim=1),
    state: ti.types.ndarray(ndim=1),
    hstep: ti.types.ndarray(ndim=1),
    uv: ti.types.ndarray(ndim=3),
    land: ti.types.ndarray(ndim=2),
    x0: float,
    y0: float,
    dx: float,
    nx: ti.i32,
    ny: ti.i32,
    span: float,
    t_start: float,
    t_end: float,
    h_max: float,
    tol: float,
    max_steps: ti.i32,
):
    """Adaptive Dormand-Prince 5(4) from t_start to t_end, per-particle step in ``hstep`` (s).

    The local error estimate (metres, the difference of the 5th- and 4th-order
    solutions) is kept below ``tol``; the 5th-order solution is taken (local
    extrapolation). The step is carried over between calls in ``hstep``.
    """
    for p in px:
        if state[p] == ADRIFT:
            x = px[p]
            y = py[p]
            t = t_start
            h = ti.min(ti.max(hstep[p], 1.0), h_max)
            n = 0
            while t < t_end - 1e-9 * ti.abs(t_end) - 1e-6 and n < max_steps:
                n += 1
                hh = ti.min(h, t_end - t)
                k1u, k1v = velocity(uv, x, y, t, span, x0, y0, dx, nx, ny)
                k2u, k2v = velocity(
                    uv, x + hh * (k1u / 5.0), y + hh * (k1v / 5.0), t + hh / 5.0,
                    span, x0, y0, dx, nx, ny)
                k3u, k3v = velocity(
                    uv,
                    x + hh * (3.0 / 40.0 * k1u + 9.0 / 40.0 * k2u),
                    y + hh * (3.0 / 40.0 * k1v + 9.0 / 40.0 * k2v),
                    t + 0.3 * hh, span, x0, y0, dx, nx, ny)
                k4u, k4v = velocity(
                    uv,
                    x + hh * (44.0 / 45.0 * k1u - 56.0 / 15.0 * k2u + 32.0 / 9.0 * k3u),
                    y + hh * (44.0 / 45.0 * k1v - 56.0 / 15.0 * k2v + 32.0 / 9.0 * k3v),
                    t + 0.8 * hh, span, x0, y0, dx, nx, ny)
                k5u, k5v = velocity(
                    uv,
                    x + hh * (19372.0 / 6561.0 * k1u - 25360.0 / 2187.0 * k2u
                              + 64448.0 / 6561.0 * k3u - 212.0 / 729.0 * k4u),
                    y + hh * (19372.0 / 6561.0 * k1v - 25360.0 / 2187.0 * k2v
                              + 64448.0 / 6561.0 * k3v - 212.0 / 729.0 * k4v),
                    t + 8.0 / 9.0 * hh, span, x0, y0, dx, nx, ny)
                k6u, k6v = velocity(
                    uv,
                    x + hh * (9017.0 / 3168.0 * k1u - 355.0 / 33.0 * k2u + 46732.0 / 5247.0 * k3u
                              + 49.0 / 176.0 * k4u - 5103.0 / 18656.0 * k5u),
                    y + hh * (9017.0 / 3168.0 * k1v - 355.0 / 33.0 * k2v + 46732.0 / 5247.0 * k3v
                              + 49.0 / 176.0 * k4v - 5103.0 / 18656.0 * k5v),
                    t + hh, span, x0, y0, dx, nx, ny)
                xn = x + hh * (35.0 / 384.0 * k1u + 500.0 / 1113.0 * k3u + 125.0 / 192.0 * k4u
                               - 2187.0 / 6784.0 * k5u + 11.0 / 84.0 * k6u)
                yn = y + hh * (35.0 / 384.0 * k1v + 500.0 / 1113.0 * k3v + 125.0 / 192.0 * k4v
                               - 2187.0 / 6784.0 * k5v + 11.0 / 84.0 * k6v)
                k7u, k7v = velocity(uv, xn, yn, t + hh, span, x0, y0, dx, nx, ny)
                # 5th minus embedded 4th order solution (Dormand-Prince error coefficients)
                ex = hh * (71.0 / 57600.0 * k1u - 71.0 / 16695.0 * k3u + 71.0 / 1920.0 * k4u
                           - 17253.0 / 339200.0 * k5u + 22.0 / 525.0 * k6u - 1.0 / 40.0 * k7u)
                ey = hh * (71.0 / 57600.0 * k1v - 71.0 / 16695.0 * k3v + 71.0 / 1920.0 * k4v
                           - 17253.0 / 339200.0 * k5v + 22.0 / 525.0 * k6v - 1.0 / 40.0 * k7v)
                err = ti.sqrt(ex * ex + ey * ey)
                if err <= tol or hh <= 1.0:
                    if _settle(px, py, state, p, x, y, xn, yn, land, x0, y0, dx, nx, ny) == 1:
                        break
                    x = xn
                    y = yn
                    t += hh
                fac = 5.0
                if err > 0.0:
                    fac = ti.min(5.0, ti.max(0.2, 0.9 * ti.pow(tol / err, 0.2)))
                h = ti.min(ti.max(hh * fac, 1.0), h_max)
            hstep[p] = h
            if state[p] == ADRIFT:
                px[p] = x
                py[p] = y


@ti.kernel
def histogram(
    px: ti.types.ndarray(ndim=1),
    py: ti.types.ndarray(ndim=1),
    state: ti.types.ndarray(ndim=1),
    counts: ti.types.ndarray(ndim=2),
    x0: float,
    y0: float,
    dx: float,
    nx: ti.i32,
    ny: ti.i32,
):
    """Add each particle that has not left the currents to the count of its cell.

    Integer atomics: the result is the same whatever the thread order.
    """
    for p in px:
        if state[p] != OUTSIDE:
            i = ti.cast(ti.floor((px[p] - x0) / dx), ti.i32)
            j = ti.cast(ti.floor((py[p] - y0) / dx), ti.i32)
            if 0 <= i < nx and 0 <= j < ny:
                ti.atomic_add(counts[j, i], 1)
