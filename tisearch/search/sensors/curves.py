"""Lateral range curves: the chance p(x) that one straight pass at lateral offset x (m) detects a target.

Three laws, each with its sweep width W = integral of p(x) dx:

- ``paper-exposure``: the paper's exposure law (eq. 2-5), detection at rate 1 / T within radius r
  (:func:`tisearch.search.sensor.pass_detection_probability`);
- ``definite-range`` (cookie cutter): p = 1 for |x| <= W / 2, else 0;
- ``inverse-cube`` (Koopman): p = 1 - exp(-W^2 / (4 pi x^2)), the lateral range curve of a detection rate
  that falls off as the inverse cube of the range. The engine cuts it off at ``INVERSE_CUBE_REACH`` sweep
  widths and rescales it so that the truncated curve keeps the sweep width W (:func:`inverse_cube_scale`).

Coverage C = W x track length / area. Random search finds with POD = 1 - exp(-C) under any law;
parallel sweep at spacing S = W / C finds min(C, 1) under definite range and erf(sqrt(pi) C / 2) under the
inverse cube (:func:`parallel_sweep_pod`).
"""

from __future__ import annotations

import functools

import numpy as np

LAWS = ("paper-exposure", "definite-range", "inverse-cube", "visual-table")
# the inverse cube's cutoff (sweep widths): the parallel sweep of the rescaled truncated curve is within
# 0.6 points of erf(sqrt(pi) C / 2) at every C (tests/test_sensors.py)
INVERSE_CUBE_REACH = 12.0


def definite_range_curve(offset_m, sweep_width_m: float):
    """p(x) of the definite-range law: 1 within W / 2 of the track, else 0 (dimensionless)."""
    return np.where(np.abs(np.asarray(offset_m, float)) <= 0.5 * sweep_width_m, 1.0, 0.0)


def inverse_cube_curve(offset_m, sweep_width_m: float):
    """p(x) of Koopman's inverse-cube law, 1 - exp(-W^2 / (4 pi x^2)), untruncated (dimensionless)."""
    x2 = np.maximum(np.asarray(offset_m, float) ** 2, 1e-300)
    return 1.0 - np.exp(-(sweep_width_m**2) / (4.0 * np.pi * x2))


def inverse_cube_exposure(offset_m, scale_m2: float, reach_m: float):
    """The exposure E(x) (dimensionless) of one straight pass at offset x under the engine's truncated inverse cube.

    The detection rate along the pass falls as 1 / rho^3 (rho: the range), counted while rho < ``reach_m``:
    E(x) = a sqrt(R^2 - x^2) / (R x^2), a = ``scale_m2`` (m^2), R = ``reach_m``; for R -> infinity a / x^2.
    """
    x = np.abs(np.asarray(offset_m, float))
    lim = np.sqrt(np.clip(reach_m**2 - x**2, 0.0, None))
    with np.errstate(divide="ignore"):
        return np.where(x < reach_m, scale_m2 * lim / (reach_m * np.maximum(x, 1e-300) ** 2), 0.0)


def truncated_inverse_cube_curve(offset_m, scale_m2: float, reach_m: float):
    """p(x) = 1 - exp(-E(x)) of the engine's truncated inverse cube (:func:`inverse_cube_exposure`)."""
    return 1.0 - np.exp(-inverse_cube_exposure(offset_m, scale_m2, reach_m))


@functools.lru_cache(maxsize=64)  # quadratures: once per sweep width, not per aircraft
def inverse_cube_scale(sweep_width_m: float, reach_sweeps: float = INVERSE_CUBE_REACH) -> tuple[float, float]:
    """(a, R): the engine's inverse-cube scale a (m^2) and cutoff R (m) for sweep width W (m).

    R = ``reach_sweeps`` W; a is the one whose truncated curve has sweep width W exactly (for R -> infinity
    a -> W^2 / 4 pi: the truncation loses the tail's 2 a / R of sweep width, which a larger a gives back).
    """
    from scipy.integrate import quad  # scipy's import costs seconds: only a law that needs the quadrature
    from scipy.optimize import brentq

    W = float(sweep_width_m)
    R = reach_sweeps * W

    def width(a):
        f = lambda x: truncated_inverse_cube_curve(x, a, R)  # noqa: E731
        return 2.0 * quad(f, 0.0, R, limit=400, points=[1e-3 * W, W])[0]

    a0 = W * W / (4.0 * np.pi)
    a = brentq(lambda a: width(a) - W, 0.5 * a0, 2.0 * a0, xtol=1e-12 * a0)
    return float(a), float(R)


def random_search_pod(coverage):
    """POD of random search at coverage C: 1 - exp(-C), under every law."""
    return 1.0 - np.exp(-np.asarray(coverage, float))


def parallel_sweep_pod(law: str, coverage):
    """POD of parallel sweep at coverage C (track spacing S = W / C): definite range min(C, 1), inverse cube
    erf(sqrt(pi) C / 2)."""
    c = np.asarray(coverage, float)
    if law == "definite-range":
        return np.minimum(c, 1.0)
    if law == "inverse-cube":
        from scipy.special import erf

        return erf(0.5 * np.sqrt(np.pi) * c)
    raise ValueError(f"parallel sweep POD: no closed form for {law!r}")


def parallel_sweep_pod_curve(curve, sweep_width_m: float, coverage: float, reach_m: float, n: int = 4000) -> float:
    """POD of parallel sweep at coverage C for any lateral range curve ``curve(x)`` of sweep width W and reach R:
    the mean over one spacing of 1 - prod_k (1 - p(x - k S))."""
    S = sweep_width_m / coverage
    x = (np.arange(n) + 0.5) / n * S
    k = int(np.ceil(reach_m / S)) + 1
    miss = np.ones(n)
    for j in range(-k, k + 1):
        miss *= 1.0 - curve(x - j * S)
    return float(np.mean(1.0 - miss))
