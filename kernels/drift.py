"""Lagrangian advection kernels: the drift equation of Ivic et al. (eq. 1), dX/dt = u(X, t).

The flow map T^{t0,t1} of eq. 1 is what :func:`advance_fixed` (Euler, RK4) and
:func:`advance_rk45` (Dormand-Prince 5(4)) compute for every particle. Velocities are
bilinear in space and linear in time between two snapshots (a at the start, b at the end
of the current interval); times inside a kernel are relative to the interval start, so
float32 keeps sub-second resolution however long the drift.

The fixed-step kernel is a chain of processes, one ``ti.func`` each: the stage rates of eq. 1
(:func:`rate_fixed`: the current, :func:`current`, plus the leeway of the wind, :func:`windage`), the
RK4 combination (:func:`rk_step`), the random walk (:func:`diffuse`), the jibes (:func:`jibe`), the
beaching and leaving (:func:`settle`) and the records (:func:`record_row`). Its scalar parameters come in
groups, each a float64 array whose members :data:`CURRENTS`, :data:`WIND`, :data:`SPHERE` and
:data:`STEPS` name in order (:func:`tisearch.search.drift.pack` fills them), read into a ``ti.Struct``
once a launch. A further process (say Stokes drift) is one function, added to :func:`rate_fixed` or
after the step, behind one compile-time switch (``if ti.static(...)``), and, where it has parameters,
one group.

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

The float64 transcendental functions are :mod:`tisearch.kernels.f64math`'s: Taichi's own on the CPU
and CUDA, float64 evaluations of their own on the SPIR-V backends (Vulkan, Metal), which have none.
"""

import taichi as ti

from . import f64math as fm

ADRIFT = 0
BEACHED = 1
OUTSIDE = 2
# Particles one thread advances together. A particle's RK4 is one chain of dependent stages (each stage's
# cell lookup waits on the last stage's velocity), so one particle a thread leaves the core waiting on
# latencies; two independent chains interleaved fill them (benchmarks/speed/bench_drift_before_after.py).
# Every lane must round alike, or a result would depend on a particle's index and so on the batch: with IEEE
# arithmetic (below) they do (tests/test_drift.py: a particle one index later, in the other lane, drifts bit
# for bit alike). More lanes ran no faster there and take longer to compile.
LANES = 2
# These kernels compile without Taichi's fast-math (tisearch.search.launch.ieee_arithmetic): under
# reassociation LLVM, vectorising the lanes only in part, may associate each lane's sums its own way, and a
# particle's bits would depend on its lane. With IEEE arithmetic every lane computes what the source writes.
IEEE = True

# The members of the parameter groups, in their arrays' order (float64 arrays; counts and flags as whole
# numbers). The currents' grid in the kernel's frame, bref = phi0 on the sphere, span the interval (s):
CURRENTS = ("a0", "b0", "ia", "ib", "na", "nb", "bref", "R", "span")
# The wind's grid, the length of its interval (s), the wind time's offset from the currents' (s), on (0 or 1):
WIND = ("a0", "b0", "ia", "ib", "na", "nb", "span", "t_off", "on")
# The plane's centre (sin, cos of its latitude, the latitude) and radius (m); map in / out (0 or 1):
SPHERE = ("sp0", "cp0", "phi0", "R", "map_in", "map_out")
# A fixed-step launch: its start (interval time, s), step (s) and step count, the random streams' counter,
# the random walk's step (m), the jibe probability a step, the (cos, sin) pair in / out (0 or 1), records,
# the field time (s) of interval time 0 (the particles' ages count from their release times in field time):
STEPS = ("t_start", "dt", "nsteps", "counter", "sigma_m", "jibe_p", "trig_in", "trig_out", "nrec", "t_field")
# A diffusivity schedule's rows (kernels' ``sched``, float64, rows ascending in age): the age (s), K there
# (m^2/s), and the integral of K from age 0 to that age (m^2):
SCHEDULE = ("age_s", "k_m2s", "integral_m2")
# An adaptive launch: start and end (interval time, s), the largest step (s), the tolerance (m), most steps:
ADAPTIVE = ("t_start", "t_end", "h_max", "tol", "max_steps")


@ti.func
def currents_of(c: ti.template(), fp: ti.template()):
    """The :data:`CURRENTS` group of array ``c`` as a struct, its reals in type ``fp``."""
    return ti.Struct(a0=ti.cast(c[0], fp), b0=ti.cast(c[1], fp), ia=ti.cast(c[2], fp), ib=ti.cast(c[3], fp),
                     na=ti.cast(c[4], ti.i32), nb=ti.cast(c[5], ti.i32), bref=ti.cast(c[6], fp),
                     R=ti.cast(c[7], fp), span=ti.cast(c[8], fp))


@ti.func
def wind_of(w: ti.template()):
    """The :data:`WIND` group of array ``w`` as a struct, in the run's precision."""
    return ti.Struct(a0=ti.cast(w[0], float), b0=ti.cast(w[1], float), ia=ti.cast(w[2], float),
                     ib=ti.cast(w[3], float), na=ti.cast(w[4], ti.i32), nb=ti.cast(w[5], ti.i32),
                     span=ti.cast(w[6], float), t_off=ti.cast(w[7], float), on=ti.cast(w[8], ti.i32))


@ti.func
def sphere_of(s: ti.template()):
    """The :data:`SPHERE` group of array ``s`` as a struct, in float64."""
    return ti.Struct(sp0=s[0], cp0=s[1], phi0=s[2], R=s[3], map_in=ti.cast(s[4], ti.i32),
                     map_out=ti.cast(s[5], ti.i32))


@ti.func
def steps_of(s: ti.template()):
    """The :data:`STEPS` group of array ``s`` as a struct, in the run's precision."""
    return ti.Struct(t_start=ti.cast(s[0], float), dt=ti.cast(s[1], float), nsteps=ti.cast(s[2], ti.i32),
                     counter=ti.cast(s[3], ti.i64), sigma_m=ti.cast(s[4], float), jibe_p=ti.cast(s[5], float),
                     trig_in=ti.cast(s[6], ti.i32), trig_out=ti.cast(s[7], ti.i32), nrec=ti.cast(s[8], ti.i32))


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
    # clamped by selects: NaNs are defined here, so ti.min / ti.max would compile to IEEE minNum / maxNum,
    # longer on x86 than a compare and a blend (benchmarks/speed/bench_drift_before_after.py); a NaN
    # coordinate goes to node 0 here
    fa = ti.select(fa > 0.0, fa, 0.0)
    fa = ti.select(fa < na - 1.0, fa, na - 1.0)
    fb = ti.select(fb > 0.0, fb, 0.0)
    fb = ti.select(fb < nb - 1.0, fb, nb - 1.0)
    # fa, fb >= 0 after the clamp, so the cast's truncation is the floor: one rounding less on a stage's
    # dependency chain, the same bits (benchmarks/speed/bench_drift_before_after.py); the integer max is a guard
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
    from the launch context at every access (Taichi 1.7 gives LLVM no alias information; see
    :mod:`tisearch.search.slots`). The same corners, weights and blend as :func:`sample`.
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
def rate(uv: ti.template(), a, b, t, C, geo: ti.template()):
    """Eq. 1: its right-hand side at (a, b) and interval time t, in float64: (da/dt, db/dt).

    ``C``: the currents' group (:data:`CURRENTS`, float64). Plane: the velocity itself (m/s). Geo:
    (u / (R cos lat), v / R) in rad/s, lat = b + bref.
    """
    w = ti.cast(0.0, ti.f64)
    if C.span > 0.0:
        w = ti.min(ti.max(t / C.span, 0.0), 1.0)
    u, v = sample(uv, (a - C.a0) * C.ia, (b - C.b0) * C.ib, w, C.na, C.nb)
    ra = ti.cast(u, ti.f64)
    rb = ti.cast(v, ti.f64)
    if ti.static(geo):
        ra = ra / (C.R * fm.cos(b + C.bref))
        rb = rb / C.R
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
    lat = fm.asin(ti.min(ti.max(cc * sp0 + y * q * cp0 / R, -1.0), 1.0))
    lon = lam0 + fm.atan2(x * q / R, cp0 * cc - y * sp0 * q / R)
    return lon, lat


@ti.func
def to_plane(lon, lat, lam0, sp0, cp0, R):
    """Forward spherical LAEA: (lon, lat) rad -> plane (x, y) m (Snyder eq. 24-13 to 24-15)."""
    sl = fm.sin(lat)
    cl = fm.cos(lat)
    sd = fm.sin(lon - lam0)
    cd = fm.cos(lon - lam0)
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
    r = ti.sqrt(-2.0 * fm.log(uniform(key, n, 0)))
    th = 6.283185307179586 * uniform(key, n, 1)
    return r * fm.cos(th), r * fm.sin(th)


@ti.func
def leeway(we, wn, c, sg):
    """Leeway velocity (m/s) of an object in 10 m wind (we, wn) (m/s), same axes as the wind.

    ``c`` = (cd, od, cc, ce, oc): downwind ``cd * W + od`` along the wind, crosswind
    ``(sg * cc + ce) * W + oc`` to the right of downwind; W the wind speed. ``cc`` is the class's
    crosswind slope, whose sign ``sg`` (+1 or -1) a jibe flips; ``ce`` the particle's own slope
    perturbation and ``oc`` its offset keep theirs (OpenDrift's Leeway model jibes the same way).
    Written so that a windage-only object (od = cc = ce = oc = 0) gets exactly cd times the wind vector.
    """
    w = ti.sqrt(we * we + wn * wn)
    de = 0.0
    dn = 0.0
    if w > 0.0:
        de = we / w
        dn = wn / w
    cs = sg * c[2] + c[3]
    le = c[0] * we + cs * wn + (c[1] * de + c[4] * dn)
    ln = c[0] * wn - cs * we + (c[1] * dn - c[4] * de)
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
        cd = fm.cos(d)
        sd = fm.sin(d)
    return cb * cd - sb * sd, sb * cd + cb * sd


@ti.func
def current(uv: ti.template(), a, b, t, C):
    """The current (east, north or plane x, y; m/s) at (a, b) and interval time t, in the run's precision."""
    w = 0.0
    if C.span > 0.0:
        w = ti.min(ti.max(t / C.span, 0.0), 1.0)
    u, v = sample_slot(uv, (a - C.a0) * C.ia, (b - C.b0) * C.ib, w, C.na, C.nb)
    return ti.cast(u, float), ti.cast(v, float)


@ti.func
def windage(wuv: ti.template(), a, b, t, W, c, sg):
    """The leeway (m/s, :func:`leeway`) of coefficients ``c`` and sign ``sg`` in the 10 m wind at (a, b), time t.

    The wind is sampled on its own nodes and times (``W``, :data:`WIND`; wind time = t + t_off).
    """
    ww = 0.0
    if W.span > 0.0:
        ww = ti.min(ti.max((t + W.t_off) / W.span, 0.0), 1.0)
    we, wn = sample(wuv, (a - W.a0) * W.ia, (b - W.b0) * W.ib, ww, W.na, W.nb)
    return leeway(ti.cast(we, float), ti.cast(wn, float), c, sg)


@ti.func
def rate_fixed(uv: ti.template(), wuv: ti.template(), a, b, cb, t, C, W, c, sg, geo: ti.template(),
               physics: ti.template()):
    """Eq. 1: its right-hand side in the run's precision, the current plus (``W.on``) the wind's leeway.

    ``cb`` is cos(lat) at (a, b) (geo only). Plane: m/s. Geo: (u / (R cos lat), v / R) in rad/s of
    the summed east/north velocity. ``physics`` 0 (compile time): the current alone, no wind compiled in.
    """
    ra, rb = current(uv, a, b, t, C)
    if ti.static(physics):
        if W.on != 0:
            le, ln = windage(wuv, a, b, t, W, c, sg)
            ra += le
            rb += ln
    if ti.static(geo):
        ra = ra / (C.R * cb)
        rb = rb / C.R
    return ra, rb


@ti.func
def lane_rates(uv: ti.template(), wuv: ti.template(), a, b, cb, sb, du, dv, f, t, C, W, lc, sg, geo: ti.template(),
               physics: ti.template()):
    """Each lane's stage rate (:func:`rate_fixed`) at (a + f du, b + f dv), time t: RK4's stages 2 to 4.

    The stage's cosine of latitude from the step's (cb, sb) by :func:`stage_cos`.
    """
    u = ti.Vector([0.0] * LANES)
    v = ti.Vector([0.0] * LANES)
    for q in ti.static(range(LANES)):
        bs = b[q] + f * dv[q]
        u[q], v[q] = rate_fixed(uv, wuv, a[q] + f * du[q], bs, stage_cos(b[q], cb[q], sb[q], bs), t, C, W,
                                _row(lc, q), sg[q], geo, physics)
    return u, v


@ti.func
def _row(lc, q: ti.template()):
    """Lane q's leeway coefficients (cd, od, cc, ce, oc): row q of ``lc``."""
    return ti.Vector([lc[q, 0], lc[q, 1], lc[q, 2], lc[q, 3], lc[q, 4]])


@ti.func
def rk_step(uv: ti.template(), wuv: ti.template(), a, b, cb, sb, t, dt, C, W, lc, sg, order: ti.template(),
            geo: ti.template(), physics: ti.template()):
    """Every lane's step end (an, bn) from (a, b) at time t: forward Euler (``order`` 1) or classical RK4.

    RK4's four stages at their proper times, the last one a full step ahead; on the sphere the step's
    start latitude gives (cb, sb) and the stages' cosines come from them (:func:`stage_cos`).
    """
    h = 0.5 * dt
    u1 = ti.Vector([0.0] * LANES)
    v1 = ti.Vector([0.0] * LANES)
    for q in ti.static(range(LANES)):
        u1[q], v1[q] = rate_fixed(uv, wuv, a[q], b[q], cb[q], t, C, W, _row(lc, q), sg[q], geo, physics)
    an = a + dt * u1
    bn = b + dt * v1
    if ti.static(order != 1):
        u2, v2 = lane_rates(uv, wuv, a, b, cb, sb, u1, v1, h, t + h, C, W, lc, sg, geo, physics)
        u3, v3 = lane_rates(uv, wuv, a, b, cb, sb, u2, v2, h, t + h, C, W, lc, sg, geo, physics)
        u4, v4 = lane_rates(uv, wuv, a, b, cb, sb, u3, v3, dt, t + dt, C, W, lc, sg, geo, physics)
        an = a + dt * (u1 + 2.0 * u2 + 2.0 * u3 + u4) / 6.0
        bn = b + dt * (v1 + 2.0 * v2 + 2.0 * v3 + v4) / 6.0
    return an, bn


@ti.func
def diffuse(x, y, b, cb, sb, key, m, sigma_m, C, geo: ti.template(), carry: ti.template()):
    """A step end (x, y) plus the random walk of ``sigma_m`` = sqrt(2 K dt) metres per axis (K the diffusivity).

    Its normal numbers from the particle's ``key`` and step counter ``m`` (:func:`normal_pair`); on the
    sphere converted to radians at the step end's latitude (from the step start's ``b``, cos ``cb`` and
    sin ``sb`` where they are carried).
    """
    if sigma_m > 0.0:
        g1, g2 = normal_pair(key, m)
        if ti.static(geo and carry):
            x += sigma_m * ti.cast(g1, float) / (C.R * stage_cos(b, cb, sb, y))
            y += sigma_m * ti.cast(g2, float) / C.R
        elif ti.static(geo):
            x += sigma_m * ti.cast(g1, float) / (C.R * fm.cos(y + C.bref))
            y += sigma_m * ti.cast(g2, float) / C.R
        else:
            x += sigma_m * ti.cast(g1, float)
            y += sigma_m * ti.cast(g2, float)
    return x, y


@ti.func
def schedule_at(sched: ti.template(), age):
    """The piecewise-linear diffusivity K(age) of schedule ``sched`` (:data:`SCHEDULE` rows) and its segment.

    Returns (K (m^2/s), j, I): j the last row whose age is at most ``age`` (-1 before the first), I the
    integral of K from age 0 to ``age`` (m^2, ``age`` >= 0). K is linear between rows and constant beyond
    the first and the last, so each segment's integral is its trapezoid.
    """
    m = sched.shape[0]
    j = -1
    for i in range(m):
        if sched[i, 0] <= age:
            j = i
    k = sched[0, 1]
    big_i = sched[0, 1] * age
    if j >= 0:
        k = sched[j, 1]
        if j < m - 1:
            k = sched[j, 1] + (sched[j + 1, 1] - sched[j, 1]) * ((age - sched[j, 0]) / (sched[j + 1, 0] - sched[j, 0]))
        big_i = sched[j, 2] + (age - sched[j, 0]) * (0.5 * (sched[j, 1] + k))
    return k, j, big_i


@ti.func
def walk_sigma(sched: ti.template(), release, t, dt):
    """The random walk's step (m per axis) of a particle released at field time ``release`` (s), over the step
    [t, t + dt] (field time, s; dt < 0 backward): sqrt of the variance the diffusivity schedule adds.

    With the age a = t - release (release - t backward; 0 before the release) the variance added per axis
    over the step is 2 * integral of K(a) da over the step's ages, so over [0, t] a particle's walk adds
    2 * integral_0^t K(a) da. Within one segment of the schedule that is |dt| (K(a0) + K(a1)) (the
    trapezoid, exact for a linear K), which for a constant K is 2 K |dt|, bit for bit the scalar walk's
    sqrt(2 K dt); a step across a row takes the difference of the integrals. In float64.
    """
    sgn = ti.select(dt < 0.0, -1.0, 1.0)
    a0 = sgn * (t - release)
    a1 = sgn * (t + dt - release)
    k0, j0, i0 = schedule_at(sched, ti.max(a0, 0.0))
    k1, j1, i1 = schedule_at(sched, ti.max(a1, 0.0))
    var = ti.abs(dt) * (k0 + k1)
    if j0 != j1 or a0 < 0.0:
        var = 2.0 * ti.abs(i1 - i0)
    return ti.sqrt(ti.max(var, 0.0))


@ti.func
def jibe(sg, key, m, jibe_p):
    """The crosswind sign after a step: flipped with probability ``jibe_p`` (stream 2 of key, counter m)."""
    if jibe_p > 0.0:
        if uniform(key, m, 2) < jibe_p:
            sg = -sg
    return sg


@ti.func
def settle(state: ti.template(), p, an, bn, land: ti.template(), C) -> ti.i32:
    """Judge a step's end: 0 go on, 1 beached (its nearest node is land), 2 outside the nodes.

    Either way but 0 the caller keeps the step's start, the particle's last wet position, so no
    particle ever rests on a land cell (issue 13).
    """
    fa = (an - C.a0) * C.ia
    fb = (bn - C.b0) * C.ib
    res = 0
    if inside(fa, fb, C.na, C.nb) == 0:
        state[p] = OUTSIDE
        res = 2
    elif on_land(land, fa, fb, C.na, C.nb) == 1:
        state[p] = BEACHED
        res = 1
    return res


@ti.func
def record_row(rec_ab: ti.template(), rec_s: ti.template(), j, g, n, a, b, sv):
    """Row ``j`` of :func:`advance_fixed`'s records: the positions ``a, b`` and states ``sv`` of group ``g``'s lanes."""
    for q in ti.static(range(LANES)):
        if g * LANES + q < n:
            rec_ab[0, j, g * LANES + q] = a[q]
            rec_ab[1, j, g * LANES + q] = b[q]
            rec_s[j, g * LANES + q] = ti.cast(sv[q], ti.i8)


@ti.func
def end_step(state: ti.template(), land: ti.template(), g, an, bn, a, b, cb, sb, act, sv, sg, kp, m, sig, C, S,
             geo: ti.template(), carry: ti.template(), record: ti.template(), aged: ti.template(),
             physics: ti.template()):
    """Each adrift lane's step from (a, b) to its end (an, bn): :func:`diffuse`, :func:`jibe`, then
    :func:`settle`; the step is taken (and the carried pair turned) unless the lane beached or left, which
    stops it (its state into ``sv`` for the records). The walk's step is the launch's ``S.sigma_m``, or with
    ``aged`` each lane's own ``sig`` (:func:`walk_sigma`); ``physics`` 0 (compile time): no walk and no jibes
    compiled in. Returns the lanes' (a, b, cb, sb, act, sv, sg)."""
    for q in ti.static(range(LANES)):
        if act[q] == 1:
            x, y = an[q], bn[q]
            if ti.static(physics):
                s = S.sigma_m
                if ti.static(aged):
                    s = sig[q]
                x, y = diffuse(an[q], bn[q], b[q], cb[q], sb[q], kp[q], m, s, C, geo, carry)
                sg[q] = jibe(sg[q], kp[q], m, S.jibe_p)
            r = settle(state, g * LANES + q, x, y, land, C)
            if r != 0:
                act[q] = 0
                if ti.static(record):
                    sv[q] = r
            else:
                if ti.static(geo and carry):
                    cb[q], sb[q] = turn(cb[q], sb[q], y - b[q])
                a[q] = x
                b[q] = y
    return a, b, cb, sb, act, sv, sg


@ti.func
def load_lanes(px: ti.template(), py: ti.template(), pa: ti.template(), pb: ti.template(), state: ti.template(),
               moved: ti.template(), g, n, M, geo: ti.template(), record: ti.template()):
    """Group g's positions (a, b), which lanes are adrift (act), adrift when the advance began (mine), states.

    Positions in the kernel's frame (geo: mapped from the plane's ``px, py`` where ``M.map_in``, as
    :func:`to_lonlat` maps them); with ``record`` every particle's, those it does not move included.
    """
    a = ti.Vector([0.0] * LANES)
    b = ti.Vector([0.0] * LANES)
    act = ti.Vector([0] * LANES)
    mine = ti.Vector([0] * LANES)
    sv = ti.Vector([0] * LANES)
    for q in ti.static(range(LANES)):
        p = g * LANES + q
        if p < n:
            if ti.static(record):
                a[q] = ti.cast(pa[p], float)
                b[q] = ti.cast(pb[p], float)
                sv[q] = ti.cast(state[p], ti.i32)
            if moved[p] == ADRIFT:
                mine[q] = 1
                if ti.static(geo):
                    if M.map_in != 0:
                        lon, lat = to_sphere(ti.cast(px[p], ti.f64), ti.cast(py[p], ti.f64), ti.cast(0.0, ti.f64),
                                             M.sp0, M.cp0, M.R)
                        a[q] = ti.cast(lon, float)
                        b[q] = ti.cast(lat - M.phi0, float)
                    else:
                        a[q] = ti.cast(pa[p], float)
                        b[q] = ti.cast(pb[p], float)
                else:
                    a[q] = ti.cast(pa[p], float)
                    b[q] = ti.cast(pb[p], float)
            if state[p] == ADRIFT:
                act[q] = 1
    return a, b, act, mine, sv


@ti.func
def load_leeway(coef: ti.template(), sign: ti.template(), key: ti.template(), g, act, W, S, aged: ti.template(),
                physics: ti.template()):
    """The adrift lanes' leeway coefficients (rows of lc), crosswind signs and random keys (``aged``: the walk
    of a diffusivity schedule, whose keys are always read).

    Read only where the drift uses them: a launch of one step (the drift job's hourly outputs)
    spends as much on its particles' reads and writes as on the step.
    """
    lc = ti.Matrix([[0.0] * 5] * LANES)
    sg = ti.Vector([1.0] * LANES)
    kp = ti.Vector([0] * LANES, dt=ti.i64)
    for q in ti.static(range(LANES)):
        p = g * LANES + q
        if ti.static(physics):
            if act[q] == 1:
                if W.on != 0:
                    for i in ti.static(range(5)):
                        lc[q, i] = ti.cast(coef[p, i], float)
                if W.on != 0 or S.jibe_p > 0.0:
                    sg[q] = ti.cast(sign[p], float)
                if ti.static(aged):
                    kp[q] = ti.cast(key[p], ti.i64)
                elif S.sigma_m > 0.0 or S.jibe_p > 0.0:
                    kp[q] = ti.cast(key[p], ti.i64)
    return lc, sg, kp


@ti.func
def lat_trig(trig: ti.template(), g, act, b, C, S, start: ti.template()):
    """Each lane's (cos, sin) of latitude: from ``trig`` where an earlier launch left them (``S.trig_in``
    and ``start``), else the functions themselves (geo only; padding lanes keep (1, 0))."""
    cb = ti.Vector([1.0] * LANES)
    sb = ti.Vector([0.0] * LANES)
    for q in ti.static(range(LANES)):
        if act[q] == 1:
            if ti.static(start):
                if S.trig_in != 0:
                    cb[q] = ti.cast(trig[0, g * LANES + q], float)
                    sb[q] = ti.cast(trig[1, g * LANES + q], float)
                else:
                    cb[q] = fm.cos(b[q] + C.bref)
                    sb[q] = fm.sin(b[q] + C.bref)
            else:
                cb[q] = fm.cos(b[q] + C.bref)
                sb[q] = fm.sin(b[q] + C.bref)
    return cb, sb


@ti.func
def store_lanes(px: ti.template(), py: ti.template(), pa: ti.template(), pb: ti.template(), sign: ti.template(),
                trig: ti.template(), g, a, b, cb, sb, sg, started, mine, W, S, M, geo: ti.template(),
                carry: ti.template(), physics: ti.template()):
    """Write group g's lanes back: crosswind signs and the carried (cos, sin) pair of those that started
    adrift; the positions of those adrift when the advance began (mapped to the plane where ``M.map_out``,
    as :func:`to_xy` maps them)."""
    for q in ti.static(range(LANES)):
        p = g * LANES + q
        if started[q] == 1:
            if ti.static(physics):
                if W.on != 0 or S.jibe_p > 0.0:
                    sign[p] = ti.cast(sg[q], ti.i8)
            if ti.static(geo and carry):
                if S.trig_out != 0:
                    trig[0, p] = cb[q]
                    trig[1, p] = sb[q]
        if mine[q] == 1:
            if ti.static(geo):
                if M.map_out != 0:
                    x, y = to_plane(ti.cast(a[q], ti.f64), ti.cast(b[q], ti.f64) + M.phi0, ti.cast(0.0, ti.f64),
                                    M.sp0, M.cp0, M.R)
                    px[p] = x
                    py[p] = y
                else:
                    pa[p] = a[q]
                    pb[p] = b[q]
            else:
                pa[p] = a[q]
                pb[p] = b[q]


@ti.kernel
def to_lonlat(px: ti.types.ndarray(ndim=1), py: ti.types.ndarray(ndim=1), state: ti.types.ndarray(ndim=1),
              pa: ti.types.ndarray(ndim=1), pb: ti.types.ndarray(ndim=1), sph: ti.types.ndarray(ndim=1)):
    """Each adrift particle's plane (x, y) m -> (lon - lam0, lat - phi0) rad, computed in float64.

    ``sph``: the :data:`SPHERE` group. Offsets from the plane's centre (lam0, phi0) keep float32
    positions to ~1e-8 rad (under 0.1 m) across a drift's area, where absolute longitudes would round
    to 0.8 m.
    """
    M = sphere_of(sph)
    for p in px:
        if state[p] == ADRIFT:
            lon, lat = to_sphere(ti.cast(px[p], ti.f64), ti.cast(py[p], ti.f64), ti.cast(0.0, ti.f64), M.sp0, M.cp0,
                                 M.R)
            pa[p] = lon
            pb[p] = lat - M.phi0


@ti.kernel
def to_xy(pa: ti.types.ndarray(ndim=1), pb: ti.types.ndarray(ndim=1), moved: ti.types.ndarray(ndim=1),
          px: ti.types.ndarray(ndim=1), py: ti.types.ndarray(ndim=1), sph: ti.types.ndarray(ndim=1)):
    """The inverse of :func:`to_lonlat` for the particles with ``moved[p] == 0`` (adrift when it ran), in float64."""
    M = sphere_of(sph)
    for p in px:
        if moved[p] == ADRIFT:
            x, y = to_plane(ti.cast(pa[p], ti.f64), ti.cast(pb[p], ti.f64) + M.phi0, ti.cast(0.0, ti.f64), M.sp0,
                            M.cp0, M.R)
            px[p] = x
            py[p] = y


@ti.kernel
def advance_fixed(px: ti.types.ndarray(ndim=1), py: ti.types.ndarray(ndim=1), pa: ti.types.ndarray(ndim=1),
                  pb: ti.types.ndarray(ndim=1), state: ti.types.ndarray(ndim=1), moved: ti.types.ndarray(ndim=1),
                  coef: ti.types.ndarray(ndim=2), sign: ti.types.ndarray(ndim=1), key: ti.types.ndarray(ndim=1),
                  trig: ti.types.ndarray(ndim=2), uv: ti.template(), land: ti.types.ndarray(ndim=2),
                  wuv: ti.types.ndarray(ndim=3), cur: ti.types.ndarray(ndim=1), wnd: ti.types.ndarray(ndim=1),
                  sph: ti.types.ndarray(ndim=1), stp: ti.types.ndarray(ndim=1), rec_ab: ti.types.ndarray(ndim=3),
                  rec_s: ti.types.ndarray(ndim=2), rec_at: ti.types.ndarray(ndim=1), rel: ti.types.ndarray(ndim=1),
                  sched: ti.types.ndarray(ndim=2), order: ti.template(), geo: ti.template(), carry: ti.template(),
                  record: ti.template(), aged: ti.template(), physics: ti.template()):
    """Advance every adrift particle ``nsteps`` steps of ``dt`` from ``t_start`` (the :data:`STEPS` group ``stp``).

    Positions ``pa, pb`` in the kernel's frame (plane m, or sphere offsets in rad, :func:`to_lonlat`);
    the plane's ``px, py`` where the launch maps in or out (``sph``, :data:`SPHERE`), for the particles
    adrift when the advance began (``moved[p] == 0``). The currents: slot ``uv`` (:func:`load_slot`) on
    grid ``cur`` (:data:`CURRENTS`); the wind ``wuv`` on ``wnd`` (:data:`WIND`) with each particle's
    leeway ``coef[p]`` = (cd, od, cc, ce, oc), sign ``sign[p]`` and random ``key[p]``. In the run's
    precision; ``order`` 1 is forward Euler, 4 RK4. Each step is :func:`rk_step` then :func:`end_step`.

    ``carry`` (compile time, geo only; the float64 runs): each particle's cos and sin of latitude are
    taken once a launch and carried from step to step by :func:`turn` (in float32 the functions cost as
    much as the turn, so those runs keep them; benchmarks/speed/bench_drift_before_after.py
    --precision f64); ``trig`` (2, n) holds the pair between launches (``trig_in``, ``trig_out``).
    ``record`` (compile time; launches that neither map in nor out): after step ``rec_at[j]`` (counted
    from 1, ``nrec`` of them) every particle's position and state go to row j of ``rec_ab`` (2, rows, n)
    and ``rec_s``: one launch serves several output times (``Drifter.advance_recording``). ``physics``
    (compile time): 0 compiles the current alone (no wind, walk or jibes: half the frontend's work in every
    process, ``benchmarks/speed/bench_drift_plan.py``); 1 compiles them, each a runtime switch, so that any
    mix of wind, walk and jibes shares one kernel, and a drift with all three off is the current alone's.
    ``aged`` (compile time): the random walk's diffusivity depends on each particle's age, the time since
    its release ``rel[p]`` (field time, s; ``S.t_field`` is the field time of interval time 0), by the
    schedule ``sched`` (:data:`SCHEDULE` rows): :func:`walk_sigma` each step, in place of ``sigma_m``.
    """
    n = pa.shape[0]
    # the groups are read once a launch: read for every group of lanes they slow the one-step launches of hourly
    # calls (benchmarks/speed/bench_drift_before_after.py --output-every 1)
    C, W, S, M = currents_of(cur, float), wind_of(wnd), steps_of(stp), sphere_of(sph)
    t0_field = stp[9] + stp[0]  # the launch's start in field time (s, float64), for the particles' ages
    dt64 = stp[1]
    for g in range(ti.raw_div(n + LANES - 1, LANES)):  # C division: SPIR-V has no integer floor division
        a, b, act, mine, sv = load_lanes(px, py, pa, pb, state, moved, g, n, M, geo, record)
        lc, sg, kp = load_leeway(coef, sign, key, g, act, W, S, aged, physics)
        started = act
        cb = ti.Vector([1.0] * LANES)
        sb = ti.Vector([0.0] * LANES)
        if ti.static(geo and carry):
            cb, sb = lat_trig(trig, g, act, b, C, S, True)
        t = S.t_start
        j = 0  # the next record
        nxt = -1  # its step
        if ti.static(record):
            if S.nrec > 0:
                nxt = rec_at[0]
        for k in range(S.nsteps):
            if act.sum() == 0:
                break
            if ti.static(geo and not carry):
                cb, sb = lat_trig(trig, g, ti.Vector([1] * LANES), b, C, S, False)
            an, bn = rk_step(uv, wuv, a, b, cb, sb, t, S.dt, C, W, lc, sg, order, geo, physics)
            sig = ti.Vector([0.0] * LANES)
            if ti.static(aged):
                for q in ti.static(range(LANES)):
                    if act[q] == 1:
                        sig[q] = ti.cast(walk_sigma(sched, rel[g * LANES + q], t0_field + k * dt64, dt64), float)
            a, b, cb, sb, act, sv, sg = end_step(state, land, g, an, bn, a, b, cb, sb, act, sv, sg, kp, S.counter + k,
                                                 sig, C, S, geo, carry, record, aged, physics)
            t += S.dt
            if ti.static(record):
                if k + 1 == nxt:
                    record_row(rec_ab, rec_s, j, g, n, a, b, sv)
                    j += 1
                    nxt = -1
                    if j < S.nrec:
                        nxt = rec_at[j]
        if ti.static(record):  # the records after the last lane stopped (positions and states final)
            while j < S.nrec:
                record_row(rec_ab, rec_s, j, g, n, a, b, sv)
                j += 1
        store_lanes(px, py, pa, pb, sign, trig, g, a, b, cb, sb, sg, started, mine, W, S, M, geo, carry, physics)


@ti.func
def dopri_step(uv: ti.template(), a, b, t, hh, C, geo: ti.template()):
    """One Dormand-Prince 5(4) step of length hh from (a, b) at time t: the 5th-order end (an, bn) and the
    difference (ex, ey) of the 5th- and the embedded 4th-order solutions (in position units)."""
    k1u, k1v = rate(uv, a, b, t, C, geo)
    k2u, k2v = rate(uv, a + hh * (k1u / 5.0), b + hh * (k1v / 5.0), t + hh / 5.0, C, geo)
    k3u, k3v = rate(uv, a + hh * (3.0 / 40.0 * k1u + 9.0 / 40.0 * k2u),
                    b + hh * (3.0 / 40.0 * k1v + 9.0 / 40.0 * k2v), t + 0.3 * hh, C, geo)
    k4u, k4v = rate(uv, a + hh * (44.0 / 45.0 * k1u - 56.0 / 15.0 * k2u + 32.0 / 9.0 * k3u),
                    b + hh * (44.0 / 45.0 * k1v - 56.0 / 15.0 * k2v + 32.0 / 9.0 * k3v), t + 0.8 * hh, C, geo)
    k5u, k5v = rate(uv, a + hh * (19372.0 / 6561.0 * k1u - 25360.0 / 2187.0 * k2u
                                  + 64448.0 / 6561.0 * k3u - 212.0 / 729.0 * k4u),
                    b + hh * (19372.0 / 6561.0 * k1v - 25360.0 / 2187.0 * k2v
                              + 64448.0 / 6561.0 * k3v - 212.0 / 729.0 * k4v), t + 8.0 / 9.0 * hh, C, geo)
    k6u, k6v = rate(uv, a + hh * (9017.0 / 3168.0 * k1u - 355.0 / 33.0 * k2u
                                  + 46732.0 / 5247.0 * k3u + 49.0 / 176.0 * k4u
                                  - 5103.0 / 18656.0 * k5u),
                    b + hh * (9017.0 / 3168.0 * k1v - 355.0 / 33.0 * k2v
                              + 46732.0 / 5247.0 * k3v + 49.0 / 176.0 * k4v
                              - 5103.0 / 18656.0 * k5v), t + hh, C, geo)
    an = a + hh * (35.0 / 384.0 * k1u + 500.0 / 1113.0 * k3u + 125.0 / 192.0 * k4u
                   - 2187.0 / 6784.0 * k5u + 11.0 / 84.0 * k6u)
    bn = b + hh * (35.0 / 384.0 * k1v + 500.0 / 1113.0 * k3v + 125.0 / 192.0 * k4v
                   - 2187.0 / 6784.0 * k5v + 11.0 / 84.0 * k6v)
    k7u, k7v = rate(uv, an, bn, t + hh, C, geo)
    ex = hh * (71.0 / 57600.0 * k1u - 71.0 / 16695.0 * k3u + 71.0 / 1920.0 * k4u
               - 17253.0 / 339200.0 * k5u + 22.0 / 525.0 * k6u - 1.0 / 40.0 * k7u)
    ey = hh * (71.0 / 57600.0 * k1v - 71.0 / 16695.0 * k3v + 71.0 / 1920.0 * k4v
               - 17253.0 / 339200.0 * k5v + 22.0 / 525.0 * k6v - 1.0 / 40.0 * k7v)
    return an, bn, ex, ey


@ti.func
def step_error(ex, ey, b, C, geo: ti.template()):
    """The local error estimate (m) of a step from latitude offset b: on the sphere (ex, ey) times R cos lat, R."""
    if ti.static(geo):
        ex = ex * C.R * fm.cos(b + C.bref)
        ey = ey * C.R
    return ti.sqrt(ex * ex + ey * ey)


@ti.kernel
def advance_rk45(pa: ti.types.ndarray(ndim=1), pb: ti.types.ndarray(ndim=1), state: ti.types.ndarray(ndim=1),
                 hstep: ti.types.ndarray(ndim=1), uv: ti.types.ndarray(ndim=3), land: ti.types.ndarray(ndim=2),
                 cur: ti.types.ndarray(ndim=1), ada: ti.types.ndarray(ndim=1), geo: ti.template()):
    """Adaptive Dormand-Prince 5(4) from t_start to t_end (``ada``, :data:`ADAPTIVE`), per-particle step in
    ``hstep`` (s), in float64.

    Positions as :func:`advance_fixed` takes them, the grid ``cur`` (:data:`CURRENTS`). The local error
    estimate (:func:`step_error`) is kept below ``tol``; the 5th-order solution is taken (local
    extrapolation). The step is carried over between calls in ``hstep``. A step that would end on land
    or outside is not taken (the particle stays at its start, beached or outside).
    """
    C = currents_of(cur, ti.f64)
    te, h_max, tol, most = ada[1], ada[2], ada[3], ti.cast(ada[4], ti.i32)
    for p in pa:
        if state[p] == ADRIFT:
            a = ti.cast(pa[p], ti.f64)
            b = ti.cast(pb[p], ti.f64)
            t = ada[0]
            h = ti.cast(ti.min(ti.max(hstep[p], 1.0), h_max), ti.f64)
            n = 0
            while t < te - 1e-9 * ti.abs(te) - 1e-6 and n < most:
                n += 1
                hh = ti.min(h, te - t)
                an, bn, ex, ey = dopri_step(uv, a, b, t, hh, C, geo)
                err = step_error(ex, ey, b, C, geo)
                if err <= tol or hh <= 1.0:
                    if settle(state, p, an, bn, land, C) != 0:
                        break
                    a = an
                    b = bn
                    t += hh
                fac = ti.cast(5.0, ti.f64)
                if err > 0.0:
                    fac = ti.min(5.0, ti.max(0.2, 0.9 * fm.pow(tol / err, 0.2)))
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
