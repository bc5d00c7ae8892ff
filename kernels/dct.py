"""Batched 2-D DCT-II / DCT-III through an iterative radix-2 FFT (Taichi code only).

The cosine-series potential of the search (Sobolev weights Lambda_k) needs a DCT-II,
a scaling and a DCT-III of every grid in a batch. On a GPU these kernels keep the
grids on the device; on the CPU scipy.fft is faster and is the default.

Route (Makhoul 1980): a length-N DCT-II is an N-point complex FFT of the reordered
sequence v[n] = x[2n], v[N-1-n] = x[2n+1], followed by the twiddle exp(-i pi k / 2N).
Two real sequences share one complex FFT (one in the real part, one in the imaginary
part) and are separated afterwards by conjugate symmetry, so every pass runs over
B*H*W/2 complex values.

Layout of the complex scratch: flat arrays indexed as (p, n, m) -> (p*N + n)*M + m,
the transform running along n.

- Along rows (axis 2, length W): P = B*H/2, N = W, M = 1; slot p = b*(H/2) + i packs
  row i (real part) with row i + H/2 (imaginary part).
- Along columns (axis 1, length H): P = B, N = H, M = W/2; slot m packs column m
  (real part) with column m + W/2 (imaginary part).

M innermost keeps neighbouring threads on neighbouring addresses along columns, so
no transpose is needed.
"""

import taichi as ti


@ti.func
def grid_index(axis: ti.template(), p, n, m, which, log_h2, log_w2):
    """(b, i, j) of the real grid behind scratch slot (p, n, m), part ``which`` (0 real, 1 imag).

    ``log_h2``, ``log_w2`` are log2(H/2), log2(W/2). Every size but B is a power of two, so
    indices are split with shifts and masks: integer division by a runtime value cost
    more than the memory traffic of these loops on the CPU.
    """
    b, i, j = 0, 0, 0
    if ti.static(axis == 2):
        b = p >> log_h2
        i = (p & ((1 << log_h2) - 1)) + (which << log_h2)
        j = n
    else:
        b = p
        i = n
        j = m + (which << log_w2)
    return b, i, j


@ti.func
def split_flat(t, log_n, log_m):
    """(p, n, m) of the flat scratch index t = (p*N + n)*M + m."""
    m = t & ((1 << log_m) - 1)
    n = (t >> log_m) & ((1 << log_n) - 1)
    p = t >> (log_m + log_n)
    return p, n, m


@ti.func
def makhoul_source(n, length):
    """Index into x of the reordered v[n]: x[2n] for n < N/2, x[2N-1-2n] after."""
    src = n << 1
    if n >= (length >> 1):
        src = (length << 1) - 1 - (n << 1)
    return src


@ti.func
def makhoul_target(c, length):
    """Index into v of x[c]: the inverse of :func:`makhoul_source`."""
    src = c >> 1
    if (c & 1) == 1:
        src = length - 1 - (c >> 1)
    return src


@ti.kernel
def pack_forward(
    x: ti.types.ndarray(ndim=3),
    z_re: ti.types.ndarray(ndim=1),
    z_im: ti.types.ndarray(ndim=1),
    axis: ti.template(),
    total: ti.i32,
    log_n: ti.i32,
    log_m: ti.i32,
    log_h2: ti.i32,
    log_w2: ti.i32,
):
    """Reorder two real sequences per slot into one complex input of the FFT."""
    length = 1 << log_n
    for t in range(total):
        p, n, m = split_flat(t, log_n, log_m)
        src = makhoul_source(n, length)
        b0, i0, j0 = grid_index(axis, p, src, m, 0, log_h2, log_w2)
        b1, i1, j1 = grid_index(axis, p, src, m, 1, log_h2, log_w2)
        z_re[t] = x[b0, i0, j0]
        z_im[t] = x[b1, i1, j1]


@ti.kernel
def fft_stage(
    in_re: ti.types.ndarray(ndim=1),
    in_im: ti.types.ndarray(ndim=1),
    out_re: ti.types.ndarray(ndim=1),
    out_im: ti.types.ndarray(ndim=1),
    tw_re: ti.types.ndarray(ndim=1),
    tw_im: ti.types.ndarray(ndim=1),
    total_half: ti.i32,
    log_half: ti.i32,
    log_m: ti.i32,
    stage: ti.i32,
    sign: ti.i32,
):
    """One radix-2 Stockham stage over every sequence of the batch.

    Stockham (autosort) needs no bit reversal: after log2(N) stages, ping-ponging
    between two buffers, the output is in natural order. Stage s combines sub-
    transforms of length ns = 2**s. ``tw`` holds exp(-2 pi i t / N), t < N/2;
    ``sign`` = -1 conjugates it for the inverse transform (unscaled). One thread per
    butterfly: ``total_half`` = P*(N/2)*M.
    """
    ns = 1 << stage
    for t in range(total_half):
        p, j, m = split_flat(t, log_half, log_m)
        k = j & (ns - 1)
        tw = k << (log_half - stage)
        wr = tw_re[tw]
        wi = tw_im[tw] * sign
        base = p << (log_half + 1 + log_m)
        ia = base + (j << log_m) + m
        ib = ia + (1 << (log_half + log_m))
        ar = in_re[ia]
        ai = in_im[ia]
        br0 = in_re[ib]
        bi0 = in_im[ib]
        br = br0 * wr - bi0 * wi
        bi = br0 * wi + bi0 * wr
        d = ((j >> stage) << (stage + 1)) + k
        oa = base + (d << log_m) + m
        ob = oa + (ns << log_m)
        out_re[oa] = ar + br
        out_im[oa] = ai + bi
        out_re[ob] = ar - br
        out_im[ob] = ai - bi


@ti.kernel
def unpack_forward(
    z_re: ti.types.ndarray(ndim=1),
    z_im: ti.types.ndarray(ndim=1),
    f_re: ti.types.ndarray(ndim=1),
    f_im: ti.types.ndarray(ndim=1),
    y: ti.types.ndarray(ndim=3),
    axis: ti.template(),
    total: ti.i32,
    log_n: ti.i32,
    log_m: ti.i32,
    log_h2: ti.i32,
    log_w2: ti.i32,
):
    """Split the packed FFT into its two real inputs' spectra and finish the DCT-II.

    With Z = FFT(a + i b): A[k] = (Z[k] + conj Z[N-k]) / 2, B[k] = (Z[k] - conj Z[N-k]) / 2i,
    and the orthonormal DCT-II is y[k] = Re(f_k V[k]) with f_k = s_k exp(-i pi k / 2N),
    s_0 = sqrt(1/N), s_k = sqrt(2/N).
    """
    length = 1 << log_n
    for t in range(total):
        p, k, m = split_flat(t, log_n, log_m)
        kc = (length - k) & (length - 1)
        fc = t + ((kc - k) << log_m)
        zr = z_re[t]
        zi = z_im[t]
        cr = z_re[fc]
        ci = -z_im[fc]
        fr = f_re[k]
        fi = f_im[k]
        ya = 0.5 * (fr * (zr + cr) - fi * (zi + ci))
        yb = 0.5 * (fr * (zi - ci) + fi * (zr - cr))
        b0, i0, j0 = grid_index(axis, p, k, m, 0, log_h2, log_w2)
        b1, i1, j1 = grid_index(axis, p, k, m, 1, log_h2, log_w2)
        y[b0, i0, j0] = ya
        y[b1, i1, j1] = yb


@ti.kernel
def pack_inverse(
    y: ti.types.ndarray(ndim=3),
    g_re: ti.types.ndarray(ndim=1),
    g_im: ti.types.ndarray(ndim=1),
    inv_s: ti.types.ndarray(ndim=1),
    z_re: ti.types.ndarray(ndim=1),
    z_im: ti.types.ndarray(ndim=1),
    axis: ti.template(),
    total: ti.i32,
    log_n: ti.i32,
    log_m: ti.i32,
    log_h2: ti.i32,
    log_w2: ti.i32,
):
    """Rebuild the spectra of two real sequences from their DCT-II and pack them.

    Inverting y[k] = Re(s_k w_k V[k]): w_k V[k] = C[k] - i C[N-k] with C = y / s and
    C[N] = 0, so V[k] = g_k (C[k] - i C[N-k]) with g_k = conj(w_k) / N (the 1/N of
    the inverse FFT folded in). The two spectra go in as Z = A + i B.
    """
    length = 1 << log_n
    for t in range(total):
        p, k, m = split_flat(t, log_n, log_m)
        kc = (length - k) & (length - 1)
        b0, i0, j0 = grid_index(axis, p, k, m, 0, log_h2, log_w2)
        b1, i1, j1 = grid_index(axis, p, k, m, 1, log_h2, log_w2)
        ca = y[b0, i0, j0] * inv_s[k]
        cb = y[b1, i1, j1] * inv_s[k]
        ca2 = ca * 0.0
        cb2 = cb * 0.0
        if k > 0:
            c0, c1, c2 = grid_index(axis, p, kc, m, 0, log_h2, log_w2)
            d0, d1, d2 = grid_index(axis, p, kc, m, 1, log_h2, log_w2)
            ca2 = y[c0, c1, c2] * inv_s[kc]
            cb2 = y[d0, d1, d2] * inv_s[kc]
        gr = g_re[k]
        gi = g_im[k]
        z_re[t] = gr * ca + gi * ca2 - gi * cb + gr * cb2
        z_im[t] = gi * ca - gr * ca2 + gr * cb + gi * cb2


@ti.kernel
def unpack_inverse(
    z_re: ti.types.ndarray(ndim=1),
    z_im: ti.types.ndarray(ndim=1),
    x: ti.types.ndarray(ndim=3),
    axis: ti.template(),
    total: ti.i32,
    log_n: ti.i32,
    log_m: ti.i32,
    log_h2: ti.i32,
    log_w2: ti.i32,
):
    """Undo Makhoul's reordering: x[2n] = v[n], x[2n+1] = v[N-1-n], both packed sequences."""
    length = 1 << log_n
    for t in range(total):
        p, c, m = split_flat(t, log_n, log_m)
        n = makhoul_target(c, length)
        flat = t + ((n - c) << log_m)
        b0, i0, j0 = grid_index(axis, p, c, m, 0, log_h2, log_w2)
        b1, i1, j1 = grid_index(axis, p, c, m, 1, log_h2, log_w2)
        x[b0, i0, j0] = z_re[flat]
        x[b1, i1, j1] = z_im[flat]


@ti.kernel
def scale_modes(coeffs: ti.types.ndarray(ndim=3), weights: ti.types.ndarray(ndim=2)):
    """coeffs[b, k1, k2] *= weights[k1, k2] (the Sobolev weights Lambda_k), in place."""
    for b, i, j in coeffs:
        coeffs[b, i, j] *= weights[i, j]
