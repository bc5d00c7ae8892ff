"""Lagrangian advection kernels: the drift equation of Ivic et al. (eq. 1), dX/dt = u(X, t).

The flow map T^{t0,t1} of eq. 1 is what :func:`advance_fixed` (Euler, RK4) and
:func:`advance_rk45` (Dormand-Prince 5(4)) compute for every particle. Velocities are
bilinear in space and linear in time between two snapshots (a at the start, b at the end
of the current interval); times inside a kernel are relative to the interval start, so
float32 keeps sub-second resolution however long the drift.

Two layouts of the velocity grid, chosen at compile time by the template flag ``geo``:

* ``geo = 0`` (plane): positions and velocities in plane metres; the grid's nodes are the
  cell centres of a uniform plane grid (analytic and idealised fields).
* ``geo = 1`` (the currents' own grid): velocities are eastward / northward (m/s) on the
  file's uniform lon/lat grid. A particle's plane position (x, y) is mapped to (lon, lat) on
  the sphere of radius R by the inverse Lambert azimuthal equal-area projection (closed form,
  Snyder 1987 eq. 24-2, 25-1, 25-3: the same formulas PROJ uses for ``+proj=laea +R=...``),
  once per ``Drifter.advance`` (in float64, by the first launch or :func:`to_lonlat`),
  integrated there as dlon/dt = u / (R cos lat), dlat/dt = v / R through every interval of
  the call, and mapped back by the forward projection (Snyder eq. 24-13 to 24-15) by the last
  launch or :func:`to_xy`. Sampling is on the file's own nodes and the metric is the sphere's:
  there is no regridding, and no Jacobian to approximate. Between the mappings a position is
  its offset (lon - lam0, lat - phi0) from the plane's centre, in radians: in float32 runs
  that keeps ~1e-8 rad (0.1 m) across a drift's area where an absolute longitude would keep
  1.2e-7 rad (0.8 m), so the fixed-step kernel computes in the run's precision (``float``:
  f32 positions, velocities and trigonometry in f32 runs); RK45 is float64 throughout.

Grid parameters, in both layouts: ``a0, b0`` the first node (plane m, or the lon/lat offsets
in radians), ``ia, ib`` the inverse node spacing (1/m or 1/rad), ``na, nb`` node counts; the
arrays are (nb, na[, 4]).

Particle states: 0 = adrift, 1 = beached (the step would end where the nearest node is land:
the grid cell around a land node of the file's own mask), 2 = would leave the band the nodes
span. Either way the step is not taken: the particle stops at its last wet position inside
(the step's start), so no particle rests on a land cell.
"""

import taichi as ti

ADRIFT = 0
BEACHED = 1
OUTSIDE = 2
# Particles one thread advances together. A particle's RK4 is one chain of dependent stages (each
# stage's cell lookup waits on the last stage's velocity), so one particle a thread leaves the core
# waiting on latencies; two independent chains interleaved fill them: 1.27-1.32x in float32 and
# 1.09-1.30x in float64 against one (benchmarks/bench_drift_before_after.py --before d112513, 1e4-1e6
# particles; on the later AVX-512 CPU, with the clamps below, 1.60-1.64x and 1.40-1.46x), within 0.11 m
# (f32) and 2e-9 m (f64) of one lane's end points after 48 h, which LLVM arranges otherwise. Every lane
# must round alike, or a result would depend on a particle's index and so on the batch: with IEEE
# arithmetic (below) both lanes round alike (tests/test_drift.py: a particle one index later, in the
# other lane, drifts bit for bit alike in every compiled variant). 4 lanes passed those tests on the earlier
# CPU (at a stop before that LLVM vectorised them unevenly under fast-math and the batch moved the bits) but ran
# no faster (1.22x and 1.27x at 1e5 and 1e6 in float32) and take 8 times as long to compile.
LANES = 2
# These kernels compile without Taichi's fast-math (tisearch.search.launch.ieee_arithmetic; the search
# kernels keep it): under fast-math LLVM may reassociate, and where it vectorises the lanes only in part
# it associates each lane's sums its own way. On an AVX-512 machine the float64 kernel on the sphere
# summed the RK4 stages one way in one lane and another way in the other (one particle in a thousand
# moved by an ulp at each step), where the earlier stops' machine had kept both alike. With IEEE
# arithmetic every lane computes what the source writes, whatever the vectoriser chooses.
IEEE = True


@ti.func
def inside(fa, fb, na, nb) -> ti.i32:
    """1 if fractional node coordinates (fa, fb) lie in the band the nodes span (bilinear defined)."""
    return ti.cast((fa >= 0.0) and (fa <= na - 1.0) and (fb >= 0.0) and (fb <= nb - 1.0), ti.i32)


@ti.func
def on_land(land: ti.template(), fa, fb, na, nb) -> ti.i32:
    """1 if the node nearest to (fa, fb) is land (the cell centred on it)."""
    i = ti.min(ti.max(ti.cast(ti.floor(fa + 0.5), ti.i32), 0), na - 1)
    j = ti.min(ti.max(ti.cast(ti.floor(fb + 0.5), ti.i32), 0), nb - 1)
    return ti.cast(land[j, i] != 0, ti.i32)


@ti.func
def bilinear_cell(fa, fb, na, nb):
    """The cell (i, j) of fractional node coordinates (fa, fb), clamped to the nodes, and its corners' weights
    (w00, w10, w01, w11): what :func:`sample` and :func:`sample_slot` share."""
    # clamped by selects: NaNs are defined here (these kernels are IEEE, and Taichi's fast-math keeps NaNs too),
    # so ti.min / ti.max compile to IEEE minNum / maxNum, three instructions more each on x86 than a compare and
    # a blend (1.04-1.07x the kernel in float32, measured under fast-math, the same values); a NaN coordinate
    # goes to node 0 here
    fa = ti.select(fa > 0.0, fa, 0.0)
    fa = ti.select(fa < na - 1.0, fa, na - 1.0)
    fb = ti.select(fb > 0.0, fb, 0.0)
    fb = ti.select(fb < nb - 1.0, fb, nb - 1.0)
    # fa, fb >= 0 after the clamp, so the cast's truncation is the floor: one rounding less on a stage's
    # dependency chain (a particle's RK4 stages wait on each other), 1.04x the whole kernel in float32
    # (bench_drift_before_after.py --before 99f70cb), the same bits. The integer max is a guard that costs
    # one cycle.
    i = ti.max(ti.min(ti.cast(fa, ti.i32), na - 2), 0)
    j = ti.max(ti.min(ti.cast(fb, ti.i32), nb - 2), 0)
    ax = fa - i
    ay = fb - j
    w00 = (1.0 - ax) * (1.0 - ay)
    w10 = ax * (1.0 - ay)
    w01 = (1.0 - ax) * ay
    w11 = ax * ay
    return i, j, w00, w10, w01, w11


@ti.func
def sample(uv: ti.template(), fa, fb, w, na, nb):
    """Bilinear in space at fractional node coordinates (fa, fb), linear in time with weight w.

    ``uv`` is (nb, na, 4): the two components at the interval's start snapshot, then at
    its end one, interleaved so that each bilinear corner is one cache line; the cell and
    weights are found once and shared by the four values. Clamped at the edges.
    """
    i, j, w00, w10, w01, w11 = bilinear_cell(fa, fb, na, nb)
    ua = w00 * uv[j, i, 0] + w10 * uv[j, i + 1, 0] + w01 * uv[j + 1, i, 0] + w11 * uv[j + 1, i + 1, 0]
    va = w00 * uv[j, i, 1] + w10 * uv[j, i + 1, 1] + w01 * uv[j + 1, i, 1] + w11 * uv[j + 1, i + 1, 1]
    ub = w00 * uv[j, i, 2] + w10 * uv[j, i + 1, 2] + w01 * uv[j + 1, i, 2] + w11 * uv[j + 1, i + 1, 2]
    vb = w00 * uv[j, i, 3] + w10 * uv[j, i + 1, 3] + w01 * uv[j + 1, i, 3] + w11 * uv[j + 1, i + 1, 3]
    return (1.0 - w) * ua + w * ub, (1.0 - w) * va + w * vb


@ti.func
def sample_slot(uv: ti.template(), fa, fb, w, na, nb):
    """:func:`sample` from a slot (:func:`load_slot`): a 4-vector field whose first (nb, na) nodes hold the interval.

    Taichi compiles a field's address and strides into the kernel, where an ndarray's are reloaded
    from the launch context at every access (Taichi 1.7 gives LLVM no alias information): 1.08-1.18x
    (:mod:`tisearch.search.slots`). The same corners, weights and blend as :func:`sample`.
    """
    i, j, w00, w10, w01, w11 = bilinear_cell(fa, fb, na, nb)
    c = w00 * uv[j, i] + w10 * uv[j, i + 1] + w01 * uv[j + 1, i] + w11 * uv[j + 1, i + 1]
    return (1.0 - w) * c[0] + w * c[2], (1.0 - w) * c[1] + w * c[3]


@ti.kernel
def load_slot(slot: ti.template(), uv: ti.types.ndarray(ndim=3)):
    """Copy an interval's (nb, na, 4) velocities into the first (nb, na) nodes of ``slot`` (its dtype)."""
    for j, i in ti.ndrange(uv.shape[0], uv.shape[1]):
        slot[j, i] = ti.Vector([uv[j, i, 0], uv[j, i, 1], uv[j, i, 2], uv[j, i, 3]])


@ti.func
def rate(uv: ti.template(), a, b, bref, t, span, a0, b0, ia, ib, na, nb, R, geo: ti.template()):
    """Eq. 1's right-hand side at (a, b) and interval time t, in float64: (da/dt, db/dt).

    Plane: the velocity itself (m/s). Geo: (u / (R cos lat), v / R) in rad/s, lat = b + bref.
    """
    w = ti.cast(0.0, ti.f64)
    if span > 0.0:
        w = ti.min(ti.max(t / span, 0.0), 1.0)
    u, v = sample(uv, (a - a0) * ia, (b - b0) * ib, w, na, nb)
    ra = ti.cast(u, ti.f64)
    rb = ti.cast(v, ti.f64)
    if ti.static(geo):
        ra = ra / (R * ti.cos(b + bref))
        rb = rb / R
    return ra, rb


@ti.func
def to_sphere(x, y, lam0, sp0, cp0, R):
    """Inverse spherical LAEA: plane (x, y) m -> (lon, lat) rad (Snyder eq. 24-2, 25-1, 25-3).

    With s = rho / 2R, c = 2 asin(s): sin c = (rho / R) sqrt(1 - s^2) and cos c = 1 - 2 s^2,
    so rho cancels and the centre needs no special case.
    """
    s2 = (x * x + y * y) / (4.0 * R * R)
    q = ti.sqrt(ti.max(1.0 - s2, 0.0))
    cc = 1.0 - 2.0 * s2
    lat = ti.asin(ti.min(ti.max(cc * sp0 + y * q * cp0 / R, -1.0), 1.0))
    lon = lam0 + ti.atan2(x * q / R, cp0 * cc - y * sp0 * q / R)
    return lon, lat


@ti.func
def to_plane(lon, lat, lam0, sp0, cp0, R):
    """Forward spherical LAEA: (lon, lat) rad -> plane (x, y) m (Snyder eq. 24-13 to 24-15)."""
    sl = ti.sin(lat)
    cl = ti.cos(lat)
    sd = ti.sin(lon - lam0)
    cd = ti.cos(lon - lam0)
    k = ti.sqrt(2.0 / (1.0 + sp0 * sl + cp0 * cl * cd))
    return R * k * cl * sd, R * k * (cp0 * sl - sp0 * cl * cd)


@ti.func
def _mix(x):
    """A 32-bit integer hash (lowbias32, C. Wellons): the counter-based generator's round."""
    x ^= x >> ti.u32(16)
    x *= ti.u32(0x7FEB352D)
    x ^= x >> ti.u32(15)
    x *= ti.u32(0x846CA68B)
    x ^= x >> ti.u32(16)
    return x


@ti.func
def uniform(key, n, stream):
    """A uniform number in (0, 1) from (particle key, step counter, stream): counter-based.

    The same particle key and counter give the same number whatever the thread or the
    batch, so a realization's random walk does not depend on what else is drifted with it.
    """
    h = _mix(ti.cast(key, ti.u32) ^ _mix(ti.cast(n, ti.u32) * ti.u32(4) + ti.cast(stream, ti.u32)
                                          + ti.u32(0x9E3779B9)))
    h2 = _mix(h ^ ti.u32(0x85EBCA6B))
    # 53 random bits: 32 from h, 21 from h2
    return (ti.cast(h, ti.f64) * 2097152.0 + ti.cast(h2 >> ti.u32(11), ti.f64) + 0.5) / 9007199254740992.0


@ti.func
def normal_pair(key, n):
    """Two independent standard normal numbers (Box-Muller) for step counter n."""
    r = ti.sqrt(-2.0 * ti.log(uniform(key, n, 0)))
    th = 6.283185307179586 * uniform(key, n, 1)
    return r * ti.cos(th), r * ti.sin(th)


@ti.func
def leeway(we, wn, cd, od, cc, ce, oc, sg):
    """Leeway velocity (m/s) of an object in 10 m wind (we, wn) (m/s), same axes as the wind.

    Downwind ``cd * W + od`` along the wind, crosswind ``(sg * cc + ce) * W + oc`` to the right of
    downwind; W the wind speed. ``cc`` is the class's crosswind slope, whose sign ``sg`` (+1 or
    -1) a jibe flips; ``ce`` the particle's own slope perturbation and ``oc`` its offset keep
    theirs (OpenDrift's Leeway model jibes the same way). Written so that a windage-only object
    (od = cc = ce = oc = 0) gets exactly cd times the wind vector.
    """
    w = ti.sqrt(we * we + wn * wn)
    de = 0.0
    dn = 0.0
    if w > 0.0:
        de = we / w
        dn = wn / w
    cs = sg * cc + ce
    le = cd * we + cs * wn + (od * de + oc * dn)
    ln = cd * wn - cs * we + (od * dn - oc * de)
    return le, ln


@ti.func
def stage_cos(b, cb, sb, bs):
    """cos(lat + bs - b) from cb = cos(lat), sb = sin(lat): the angle-sum formula to second order in d = bs - b.

    Within a step d is what the particle moves north in a fraction of it (1 m/s for an hour: 6e-4
    rad); the omitted term, sb d^3 / 6, is below 4e-11 of the cosine, far under float32's and float64's
    rounding of a step's displacement; so each step pays one sine and one cosine, not four cosines.
    """
    d = bs - b
    return cb * (1.0 - 0.5 * d * d) - sb * d


@ti.func
def turn(cb, sb, d):
    """(cos, sin) of lat + d from cb = cos(lat), sb = sin(lat): a rotation by d, the step's move north (rad).

    cos d and sin d from their Taylor series to d^4 and d^5, whose first omitted terms (d^6 / 720,
    d^7 / 5040) are below 2e-21 for |d| <= 1e-3 rad (6 km, a step of 1.8 m/s for an hour); moves over
    0.01 rad take the trigonometric functions themselves. Each turn rounds like a product or two, so
    the carried pair stays within a few float64 ulps of cos and sin over thousands of steps.
    """
    d2 = d * d
    cd = 1.0 - 0.5 * d2 * (1.0 - d2 / 12.0)
    sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0))
    if ti.abs(d) > 0.01:
        cd = ti.cos(d)
        sd = ti.sin(d)
    return cb * cd - sb * sd, sb * cd + cb * sd


@ti.func
def rate_fixed(uv: ti.template(), wuv: ti.template(), a, b, cb, t, span, a0, b0, ia, ib, na, nb, R,
               wspan, tw_off, wa0, wb0, wia, wib, wna, wnb, cd, od, cc, ce, oc, sg, geo: ti.template(), wind):
    """Eq. 1's right-hand side, in the run's precision: the current plus (``wind``) the leeway of the 10 m wind.

    ``cb`` is cos(lat) at (a, b) (geo only). Plane: m/s. Geo: (u / (R cos lat), v / R) in rad/s of
    the summed east/north velocity. The wind is sampled on its own nodes and times.
    """
    w = 0.0
    if span > 0.0:
        w = ti.min(ti.max(t / span, 0.0), 1.0)
    u, v = sample_slot(uv, (a - a0) * ia, (b - b0) * ib, w, na, nb)
    ra = ti.cast(u, float)
    rb = ti.cast(v, float)
    if wind != 0:
        ww = 0.0
        if wspan > 0.0:
            ww = ti.min(ti.max((t + tw_off) / wspan, 0.0), 1.0)
        we, wn = sample(wuv, (a - wa0) * wia, (b - wb0) * wib, ww, wna, wnb)
        le, ln = leeway(ti.cast(we, float), ti.cast(wn, float), cd, od, cc, ce, oc, sg)
        ra += le
        rb += ln
    if ti.static(geo):
        ra = ra / (R * cb)
        rb = rb / R
    return ra, rb


@ti.func
def _settle(state: ti.template(), p, an, bn, land: ti.template(), a0, b0, ia, ib, na, nb) -> ti.i32:
    """Judge a step's end: 0 go on, 1 beached (its nearest node is land), 2 outside the nodes.

    Either way but 0 the caller keeps the step's start, the particle's last wet position, so no
    particle ever rests on a land cell (issue 13).
    """
    fa = (an - a0) * ia
    fb = (bn - b0) * ib
    res = 0
    if inside(fa, fb, na, nb) == 0:
        state[p] = OUTSIDE
        res = 2
    elif on_land(land, fa, fb, na, nb) == 1:
        state[p] = BEACHED
        res = 1
    return res


@ti.func
def _record(rec_a: ti.template(), rec_b: ti.template(), rec_s: ti.template(), j, g, n, a, b, sv):
    """Row ``j`` of :func:`advance_fixed`'s records: the positions ``a, b`` and states ``sv`` of group ``g``'s lanes."""
    for q in ti.static(range(LANES)):
        if g * LANES + q < n:
            rec_a[j, g * LANES + q] = a[q]
            rec_b[j, g * LANES + q] = b[q]
            rec_s[j, g * LANES + q] = ti.cast(sv[q], ti.i8)


@ti.kernel
def to_lonlat(
    px: ti.types.ndarray(ndim=1),
    py: ti.types.ndarray(ndim=1),
    state: ti.types.ndarray(ndim=1),
    pa: ti.types.ndarray(ndim=1),
    pb: ti.types.ndarray(ndim=1),
    sp0: ti.f64,
    cp0: ti.f64,
    phi0: ti.f64,
    R: ti.f64,
):
    """Each adrift particle's plane (x, y) m -> (lon - lam0, lat - phi0) rad, computed in float64.

    Offsets from the plane's centre (lam0, phi0) keep float32 positions to ~1e-8 rad (under 0.1 m)
    across a drift's area, where absolute longitudes would round to 0.8 m.
    """
    for p in px:
        if state[p] == ADRIFT:
            lon, lat = to_sphere(ti.cast(px[p], ti.f64), ti.cast(py[p], ti.f64), ti.cast(0.0, ti.f64), sp0, cp0, R)
            pa[p] = lon
            pb[p] = lat - phi0


@ti.kernel
def to_xy(
    pa: ti.types.ndarray(ndim=1),
    pb: ti.types.ndarray(ndim=1),
    moved: ti.types.ndarray(ndim=1),
    px: ti.types.ndarray(ndim=1),
    py: ti.types.ndarray(ndim=1),
    sp0: ti.f64,
    cp0: ti.f64,
    phi0: ti.f64,
    R: ti.f64,
):
    """The inverse of :func:`to_lonlat` for the particles with ``moved[p] == 0`` (adrift when it ran), in float64."""
    for p in px:
        if moved[p] == ADRIFT:
            x, y = to_plane(ti.cast(pa[p], ti.f64), ti.cast(pb[p], ti.f64) + phi0, ti.cast(0.0, ti.f64), sp0, cp0, R)
            px[p] = x
            py[p] = y


@ti.kernel
def advance_fixed(
    px: ti.types.ndarray(ndim=1),
    py: ti.types.ndarray(ndim=1),
    pa: ti.types.ndarray(ndim=1),
    pb: ti.types.ndarray(ndim=1),
    state: ti.types.ndarray(ndim=1),
    moved: ti.types.ndarray(ndim=1),
    map_in: ti.i32,
    map_out: ti.i32,
    sp0: ti.f64,
    cp0: ti.f64,
    phi0: ti.f64,
    r64: ti.f64,
    uv: ti.template(),
    land: ti.types.ndarray(ndim=2),
    a0: float,
    b0: float,
    ia: float,
    ib: float,
    na: ti.i32,
    nb: ti.i32,
    bref: float,
    R: float,
    span: float,
    t_start: float,
    dt: float,
    nsteps: ti.i32,
    wuv: ti.types.ndarray(ndim=3),
    wa0: float,
    wb0: float,
    wia: float,
    wib: float,
    wna: ti.i32,
    wnb: ti.i32,
    wspan: float,
    tw_off: float,
    coef: ti.types.ndarray(ndim=2),
    sign: ti.types.ndarray(ndim=1),
    key: ti.types.ndarray(ndim=1),
    counter: ti.i64,
    sigma_m: float,
    jibe_p: float,
    wind: ti.i32,
    trig_c: ti.types.ndarray(ndim=1),
    trig_s: ti.types.ndarray(ndim=1),
    trig_in: ti.i32,
    trig_out: ti.i32,
    rec_a: ti.types.ndarray(ndim=2),
    rec_b: ti.types.ndarray(ndim=2),
    rec_s: ti.types.ndarray(ndim=2),
    rec_at: ti.types.ndarray(ndim=1),
    nrec: ti.i32,
    order: ti.template(),
    geo: ti.template(),
    carry: ti.template(),
    record: ti.template(),
):
    """Advance every adrift particle ``nsteps`` steps of ``dt`` from ``t_start`` (s, interval time).

    Positions ``pa, pb``: plane metres (plane layout) or (lon - lam0, lat - phi0) in radians (geo,
    see :func:`to_lonlat`), with the nodes ``a0, b0`` in the same frame and ``bref`` = phi0. On the
    geo layout a call that is the first of a ``Drifter.advance`` (``map_in``) reads the plane
    positions ``px, py`` instead and maps them as :func:`to_lonlat` does, and the last one
    (``map_out``) writes them back as :func:`to_xy` does, for every particle adrift when the advance
    began (``moved[p] == 0``): a one-interval advance is one launch. The currents ``uv`` are the
    interval's velocity slot (:func:`load_slot`, :mod:`tisearch.search.slots`), the wind an array. The
    arithmetic is the run's precision (``default_fp``): float32 positions, velocities and
    trigonometry in f32 runs. ``order`` 1 is forward Euler, 4 the classical Runge-Kutta (all four
    stages at their proper times, the last one a full step ahead); on the sphere each step takes
    one sine and cosine of its start latitude and the stages' cosines from them (:func:`stage_cos`).

    Drift = current + leeway + diffusion. With ``wind``, each stage adds the leeway of
    the 10 m wind ``wuv`` (sampled on its own nodes ``wa0 .. wnb``, same frame, linear in time over its
    interval of length ``wspan``; wind time = t + tw_off) with the particle's coefficients
    ``coef[p] = (cd, od, cc, ce, oc)`` (see :func:`leeway`)
    and crosswind sign ``sign[p]``. After each step: a random walk of ``sigma_m`` =
    sqrt(2 K dt) metres per axis (K the horizontal diffusivity), and a jibe (the crosswind
    sign flips) with probability ``jibe_p``. Random numbers come from the particle's ``key``
    and the step counter ``counter + k`` (see :func:`uniform`). A step whose end is on land
    or outside the nodes is not taken: the particle stays at its start (beached or outside).
    ``carry`` (compile time, geo only; the float64 runs): each particle's cos and sin of latitude
    are computed once per launch and carried from step to step by :func:`turn` instead of taken at
    every step (``benchmarks/bench_drift_before_after.py --precision f64``: 1.11-1.19x in one call, 1.20-1.31x
    in hourly calls on the sphere; in float32 the functions are cheap and the turn costs as much, 0.97-1.03x,
    so those runs keep the per-step functions and their bits).
    With ``trig_in`` the launch starts from the pair ``trig_c, trig_s`` an earlier launch left there
    (``trig_out``), so a drift on the sphere in one-step launches (the ``drift`` job's hourly outputs)
    takes no trigonometric function per step either.
    ``record`` (compile time; launches that neither map in nor out): after step ``rec_at[j]`` (counted from
    1, increasing, ``nrec`` of them) every particle's position and state are written to row j of
    ``rec_a, rec_b, rec_s``, those it does not move included: one launch serves several output times
    of the ``drift`` job (``Drifter.advance_recording``), where hourly outputs at dt = 1 h would otherwise
    pay a launch's reads and writes of every particle at every step.
    ``order`` is a compile-time switch, ``wind`` a runtime one: one compiled kernel for both, so
    that a drift with zero wind and zero K runs the very same arithmetic as the current-only one
    (bit for bit; two compiled variants could differ in rounding under fast-math).
    """
    n = pa.shape[0]
    h = 0.5 * dt
    for g in range((n + LANES - 1) // LANES):
        a = ti.Vector([0.0] * LANES)
        b = ti.Vector([0.0] * LANES)
        act = ti.Vector([0] * LANES)  # lane adrift
        cd = ti.Vector([0.0] * LANES)
        od = ti.Vector([0.0] * LANES)
        cc = ti.Vector([0.0] * LANES)
        ce = ti.Vector([0.0] * LANES)
        oc = ti.Vector([0.0] * LANES)
        sg = ti.Vector([1.0] * LANES)
        kp = ti.Vector([0] * LANES, dt=ti.i64)
        mine = ti.Vector([0] * LANES)  # adrift when the advance began: mapped back by map_out
        sv = ti.Vector([0] * LANES)  # state, for the records
        for q in ti.static(range(LANES)):
            p = g * LANES + q
            if p < n:
                if ti.static(record):  # every particle's position and state go into the records
                    a[q] = ti.cast(pa[p], float)
                    b[q] = ti.cast(pb[p], float)
                    sv[q] = ti.cast(state[p], ti.i32)
                if moved[p] == ADRIFT:
                    mine[q] = 1
                    if ti.static(geo):
                        if map_in != 0:
                            lon, lat = to_sphere(ti.cast(px[p], ti.f64), ti.cast(py[p], ti.f64),
                                                 ti.cast(0.0, ti.f64), sp0, cp0, r64)
                            a[q] = ti.cast(lon, float)
                            b[q] = ti.cast(lat - phi0, float)
                        else:
                            a[q] = ti.cast(pa[p], float)
                            b[q] = ti.cast(pb[p], float)
                    else:
                        a[q] = ti.cast(pa[p], float)
                        b[q] = ti.cast(pb[p], float)
                if state[p] == ADRIFT:
                    act[q] = 1
                    # each particle's leeway, sign and key only where the drift uses them: a launch of one step
                    # (the drift job's hourly outputs) spends as much on its particles' reads and writes as on the step
                    if wind != 0:
                        cd[q] = ti.cast(coef[p, 0], float)
                        od[q] = ti.cast(coef[p, 1], float)
                        cc[q] = ti.cast(coef[p, 2], float)
                        ce[q] = ti.cast(coef[p, 3], float)
                        oc[q] = ti.cast(coef[p, 4], float)
                    if wind != 0 or jibe_p > 0.0:
                        sg[q] = ti.cast(sign[p], float)
                    if sigma_m > 0.0 or jibe_p > 0.0:
                        kp[q] = ti.cast(key[p], ti.i64)
        started = act
        cb = ti.Vector([1.0] * LANES)
        sb = ti.Vector([0.0] * LANES)
        if ti.static(geo and carry):  # cos and sin of each particle's latitude, carried by turn()
            for q in ti.static(range(LANES)):
                if act[q] == 1:
                    if trig_in != 0:
                        cb[q] = ti.cast(trig_c[g * LANES + q], float)
                        sb[q] = ti.cast(trig_s[g * LANES + q], float)
                    else:
                        cb[q] = ti.cos(b[q] + bref)
                        sb[q] = ti.sin(b[q] + bref)
        t = t_start
        j = 0  # the next record
        nxt = -1  # its step
        if ti.static(record):
            if nrec > 0:
                nxt = rec_at[0]
        for k in range(nsteps):
            if act.sum() == 0:
                break
            if ti.static(geo and not carry):
                for q in ti.static(range(LANES)):
                    cb[q] = ti.cos(b[q] + bref)
                    sb[q] = ti.sin(b[q] + bref)
            u1 = ti.Vector([0.0] * LANES)
            v1 = ti.Vector([0.0] * LANES)
            for q in ti.static(range(LANES)):
                u1[q], v1[q] = rate_fixed(uv, wuv, a[q], b[q], cb[q], t, span, a0, b0, ia, ib, na, nb, R, wspan,
                                          tw_off, wa0, wb0, wia, wib, wna, wnb, cd[q], od[q], cc[q], ce[q], oc[q],
                                          sg[q], geo, wind)
            an = a + dt * u1
            bn = b + dt * v1
            if ti.static(order != 1):
                u2 = ti.Vector([0.0] * LANES)
                v2 = ti.Vector([0.0] * LANES)
                u3 = ti.Vector([0.0] * LANES)
                v3 = ti.Vector([0.0] * LANES)
                u4 = ti.Vector([0.0] * LANES)
                v4 = ti.Vector([0.0] * LANES)
                for q in ti.static(range(LANES)):
                    b2 = b[q] + h * v1[q]
                    u2[q], v2[q] = rate_fixed(uv, wuv, a[q] + h * u1[q], b2, stage_cos(b[q], cb[q], sb[q], b2),
                                              t + h, span, a0, b0, ia, ib, na, nb, R, wspan, tw_off, wa0, wb0,
                                              wia, wib, wna, wnb, cd[q], od[q], cc[q], ce[q], oc[q], sg[q], geo, wind)
                for q in ti.static(range(LANES)):
                    b3 = b[q] + h * v2[q]
                    u3[q], v3[q] = rate_fixed(uv, wuv, a[q] + h * u2[q], b3, stage_cos(b[q], cb[q], sb[q], b3),
                                              t + h, span, a0, b0, ia, ib, na, nb, R, wspan, tw_off, wa0, wb0,
                                              wia, wib, wna, wnb, cd[q], od[q], cc[q], ce[q], oc[q], sg[q], geo, wind)
                for q in ti.static(range(LANES)):
                    b4 = b[q] + dt * v3[q]
                    u4[q], v4[q] = rate_fixed(uv, wuv, a[q] + dt * u3[q], b4, stage_cos(b[q], cb[q], sb[q], b4),
                                              t + dt, span, a0, b0, ia, ib, na, nb, R, wspan, tw_off, wa0, wb0,
                                              wia, wib, wna, wnb, cd[q], od[q], cc[q], ce[q], oc[q], sg[q], geo, wind)
                an = a + dt * (u1 + 2.0 * u2 + 2.0 * u3 + u4) / 6.0
                bn = b + dt * (v1 + 2.0 * v2 + 2.0 * v3 + v4) / 6.0
            m = counter + k
            for q in ti.static(range(LANES)):
                if act[q] == 1:
                    x = an[q]
                    y = bn[q]
                    if sigma_m > 0.0:
                        g1, g2 = normal_pair(kp[q], m)
                        if ti.static(geo and carry):
                            x += sigma_m * ti.cast(g1, float) / (R * stage_cos(b[q], cb[q], sb[q], y))
                            y += sigma_m * ti.cast(g2, float) / R
                        elif ti.static(geo):
                            x += sigma_m * ti.cast(g1, float) / (R * ti.cos(y + bref))
                            y += sigma_m * ti.cast(g2, float) / R
                        else:
                            x += sigma_m * ti.cast(g1, float)
                            y += sigma_m * ti.cast(g2, float)
                    if jibe_p > 0.0:
                        if uniform(kp[q], m, 2) < jibe_p:
                            sg[q] = -sg[q]
                    r = _settle(state, g * LANES + q, x, y, land, a0, b0, ia, ib, na, nb)
                    if r != 0:
                        act[q] = 0
                        if ti.static(record):
                            sv[q] = r
                    else:
                        if ti.static(geo and carry):
                            cb[q], sb[q] = turn(cb[q], sb[q], y - b[q])
                        a[q] = x
                        b[q] = y
            t += dt
            if ti.static(record):
                if k + 1 == nxt:
                    _record(rec_a, rec_b, rec_s, j, g, n, a, b, sv)
                    j += 1
                    nxt = -1
                    if j < nrec:
                        nxt = rec_at[j]
        if ti.static(record):  # the records after the last lane stopped (positions and states final)
            while j < nrec:
                _record(rec_a, rec_b, rec_s, j, g, n, a, b, sv)
                j += 1
        for q in ti.static(range(LANES)):
            p = g * LANES + q
            if started[q] == 1:
                if wind != 0 or jibe_p > 0.0:
                    sign[p] = ti.cast(sg[q], ti.i8)
                if ti.static(geo and carry):
                    if trig_out != 0:
                        trig_c[p] = cb[q]
                        trig_s[p] = sb[q]
            if mine[q] == 1:
                if ti.static(geo):
                    if map_out != 0:
                        x, y = to_plane(ti.cast(a[q], ti.f64), ti.cast(b[q], ti.f64) + phi0, ti.cast(0.0, ti.f64),
                                        sp0, cp0, r64)
                        px[p] = x
                        py[p] = y
                    else:
                        pa[p] = a[q]
                        pb[p] = b[q]
                else:
                    pa[p] = a[q]
                    pb[p] = b[q]


@ti.kernel
def advance_rk45(
    pa: ti.types.ndarray(ndim=1),
    pb: ti.types.ndarray(ndim=1),
    state: ti.types.ndarray(ndim=1),
    hstep: ti.types.ndarray(ndim=1),
    uv: ti.types.ndarray(ndim=3),
    land: ti.types.ndarray(ndim=2),
    a0: ti.f64,
    b0: ti.f64,
    ia: ti.f64,
    ib: ti.f64,
    na: ti.i32,
    nb: ti.i32,
    bref: ti.f64,
    R: ti.f64,
    span: ti.f64,
    t_start: ti.f64,
    t_end: ti.f64,
    h_max: ti.f64,
    tol: ti.f64,
    max_steps: ti.i32,
    geo: ti.template(),
):
    """Adaptive Dormand-Prince 5(4) from t_start to t_end, per-particle step in ``hstep`` (s), in float64.

    Positions as :func:`advance_fixed` takes them. The local error estimate (metres, the
    difference of the 5th- and 4th-order solutions; on the sphere converted with R cos lat and
    R) is kept below ``tol``; the 5th-order solution is taken (local extrapolation). The step is
    carried over between calls in ``hstep``. A step that would end on land or outside is not
    taken (the particle stays at its start, beached or outside).
    """
    for p in pa:
        if state[p] == ADRIFT:
            a = ti.cast(pa[p], ti.f64)
            b = ti.cast(pb[p], ti.f64)
            t = t_start
            te = t_end
            h = ti.cast(ti.min(ti.max(hstep[p], 1.0), h_max), ti.f64)
            n = 0
            while t < te - 1e-9 * ti.abs(te) - 1e-6 and n < max_steps:
                n += 1
                hh = ti.min(h, te - t)
                k1u, k1v = rate(uv, a, b, bref, t, span, a0, b0, ia, ib, na, nb, R, geo)
                k2u, k2v = rate(uv, a + hh * (k1u / 5.0), b + hh * (k1v / 5.0), bref, t + hh / 5.0,
                                span, a0, b0, ia, ib, na, nb, R, geo)
                k3u, k3v = rate(uv, a + hh * (3.0 / 40.0 * k1u + 9.0 / 40.0 * k2u),
                                b + hh * (3.0 / 40.0 * k1v + 9.0 / 40.0 * k2v), bref,
                                t + 0.3 * hh, span, a0, b0, ia, ib, na, nb, R, geo)
                k4u, k4v = rate(uv, a + hh * (44.0 / 45.0 * k1u - 56.0 / 15.0 * k2u + 32.0 / 9.0 * k3u),
                                b + hh * (44.0 / 45.0 * k1v - 56.0 / 15.0 * k2v + 32.0 / 9.0 * k3v), bref,
                                t + 0.8 * hh, span, a0, b0, ia, ib, na, nb, R, geo)
                k5u, k5v = rate(uv, a + hh * (19372.0 / 6561.0 * k1u - 25360.0 / 2187.0 * k2u
                                              + 64448.0 / 6561.0 * k3u - 212.0 / 729.0 * k4u),
                                b + hh * (19372.0 / 6561.0 * k1v - 25360.0 / 2187.0 * k2v
                                          + 64448.0 / 6561.0 * k3v - 212.0 / 729.0 * k4v), bref,
                                t + 8.0 / 9.0 * hh, span, a0, b0, ia, ib, na, nb, R, geo)
                k6u, k6v = rate(uv, a + hh * (9017.0 / 3168.0 * k1u - 355.0 / 33.0 * k2u
                                              + 46732.0 / 5247.0 * k3u + 49.0 / 176.0 * k4u
                                              - 5103.0 / 18656.0 * k5u),
                                b + hh * (9017.0 / 3168.0 * k1v - 355.0 / 33.0 * k2v
                                          + 46732.0 / 5247.0 * k3v + 49.0 / 176.0 * k4v
                                          - 5103.0 / 18656.0 * k5v), bref,
                                t + hh, span, a0, b0, ia, ib, na, nb, R, geo)
                an = a + hh * (35.0 / 384.0 * k1u + 500.0 / 1113.0 * k3u + 125.0 / 192.0 * k4u
                               - 2187.0 / 6784.0 * k5u + 11.0 / 84.0 * k6u)
                bn = b + hh * (35.0 / 384.0 * k1v + 500.0 / 1113.0 * k3v + 125.0 / 192.0 * k4v
                               - 2187.0 / 6784.0 * k5v + 11.0 / 84.0 * k6v)
                k7u, k7v = rate(uv, an, bn, bref, t + hh, span, a0, b0, ia, ib, na, nb, R, geo)
                # 5th minus embedded 4th order solution (Dormand-Prince error coefficients)
                ex = hh * (71.0 / 57600.0 * k1u - 71.0 / 16695.0 * k3u + 71.0 / 1920.0 * k4u
                           - 17253.0 / 339200.0 * k5u + 22.0 / 525.0 * k6u - 1.0 / 40.0 * k7u)
                ey = hh * (71.0 / 57600.0 * k1v - 71.0 / 16695.0 * k3v + 71.0 / 1920.0 * k4v
                           - 17253.0 / 339200.0 * k5v + 22.0 / 525.0 * k6v - 1.0 / 40.0 * k7v)
                if ti.static(geo):
                    ex = ex * R * ti.cos(b + bref)
                    ey = ey * R
                err = ti.sqrt(ex * ex + ey * ey)
                if err <= tol or hh <= 1.0:
                    if _settle(state, p, an, bn, land, a0, b0, ia, ib, na, nb) != 0:
                        break
                    a = an
                    b = bn
                    t += hh
                fac = ti.cast(5.0, ti.f64)
                if err > 0.0:
                    fac = ti.min(5.0, ti.max(0.2, 0.9 * ti.pow(tol / err, 0.2)))
                h = ti.min(ti.max(hh * fac, 1.0), h_max)
            hstep[p] = h
            pa[p] = a
            pb[p] = b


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
