"""The Sobolev-norm potential: the steering minimises the norm Phi = ||s|| of the mismatch (paper
eq. 10), the series Phi = sum_k Lambda_k s_k of eq. 12, by flying along grad u.

u = sum_k Lambda_k s_k f_k with Lambda_k = (1 + |k|^2)^beta (eq. 12), f_k the cosine basis of the
rectangle (Neumann modes), s_k the coefficients of the mismatch s. On a grid of cell
centres the cosine basis is exactly the orthonormal DCT-II, so u is a DCT, a scaling
and an inverse DCT.

What |k| is measured in changes the search. The physical wavenumber of mode
(k_y, k_x) is (pi k_y / L_y, pi k_x / L_x) rad/m; ``length_m`` makes it dimensionless:
|k|^2 = length^2 * ((pi k_x / L_x)^2 + (pi k_y / L_y)^2). ``length_m = 0`` takes the
integer mode indices themselves (|k|^2 = k_x^2 + k_y^2, "domain units", as in Mathew &
Mezic's papers on a unit square).
"""

from __future__ import annotations

import numpy as np
import scipy.fft


def sobolev_weights(ny: int, nx: int, width_m: float, height_m: float, beta: float, length_m: float = 0.0,
                    dtype=np.float64) -> np.ndarray:
    """Lambda_k = (1 + |k|^2)^beta (eq. 12) on the (ny, nx) DCT index grid; beta < 0 (dimensionless)."""
    ky = np.arange(ny, dtype=np.float64)[:, None]
    kx = np.arange(nx, dtype=np.float64)[None, :]
    if length_m > 0:
        k2 = (length_m * np.pi) ** 2 * ((kx / width_m) ** 2 + (ky / height_m) ** 2)
    else:
        k2 = kx**2 + ky**2
    return ((1.0 + k2) ** beta).astype(dtype)


class SobolevPotential:
    """u = IDCT(Lambda * DCT(s)) for a batch of mismatch grids (R, ny, nx).

    On the CPU the transforms are scipy.fft (about 10x faster there than a Taichi DCT);
    on a GPU the Taichi FFT-based DCT keeps every grid on the device.
    """

    def __init__(self, weights: np.ndarray, use_taichi: bool = False, batch: int = 1, workers: int | None = None):
        self.weights = np.ascontiguousarray(weights)
        self.use_taichi = use_taichi
        self.workers = workers if workers is not None else max(1, min(2, _cpu_count()))
        self._ti = None
        if use_taichi:
            import taichi as ti

            from tisearch.search.dct_taichi import TaichiDCT2

            ny, nx = weights.shape
            self._ti = TaichiDCT2(batch, ny, nx, dtype=weights.dtype)
            # the weights live on the device too: uploaded once
            self._w = ti.ndarray(ti.f32 if weights.dtype == np.float32 else ti.f64, weights.shape)
            self._w.from_numpy(self.weights)

    def __call__(self, s: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The potential of mismatch s (R, ny, nx); written into ``out`` if given."""
        if self._ti is not None:
            out = np.empty_like(s) if out is None else out
            self._ti.filter(s, self._w, out)
            return out
        return sobolev_potential(s, self.weights, out=out, workers=self.workers)


def sobolev_potential(s: np.ndarray, weights: np.ndarray, out: np.ndarray | None = None,
                      workers: int = 1) -> np.ndarray:
    """u = sum_k Lambda_k s_k f_k, the cosine series of eq. 12, via scipy.fft (orthonormal DCT-II / DCT-III
    over the last two axes); ``s`` and ``u`` have the mismatch's units."""
    axes = (-2, -1)
    coef = scipy.fft.dctn(s, type=2, norm="ortho", axes=axes, workers=workers)
    coef *= weights
    u = scipy.fft.idctn(coef, type=2, norm="ortho", axes=axes, workers=workers, overwrite_x=True)
    if u.dtype != s.dtype:
        u = u.astype(s.dtype)
    if out is not None:
        out[...] = u
        return out
    return u


def _cpu_count() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
