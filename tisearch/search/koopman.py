"""Koopman's optimal search (paper eq. 7-8), solved exactly.

The optimal coverage for a stationary density p and total effort E is
c_opt = max(ln p - alpha, 0) with alpha fixed by  sum max(ln p - alpha, 0) dA = E.
The left side is a convex, piecewise-linear, decreasing function of alpha with kinks
at the values of ln p, so sorting ln p once gives alpha in closed form for any E:
on the piece where the k largest values are above alpha,
f(alpha) = dA * (S_k - k * alpha), S_k the sum of the k largest ln p.
The density is shared by every realization; only E differs, so one sort serves the
whole batch.
"""

from __future__ import annotations

import numpy as np


class KoopmanBalance:
    """Eq. 8 prepared for one density: alpha for any batch of efforts.

    Parameters
    ----------
    lnp : array
        ln p at the cells (any shape); cells with p = 0 must be excluded beforehand
        (pass only the finite values) or are dropped here if -inf/NaN.
    cell_area : float
        dA (m^2).
    """

    def __init__(self, lnp, cell_area: float):
        v = np.asarray(lnp, dtype=np.float64).ravel()
        v = v[np.isfinite(v)]
        if v.size == 0:
            raise ValueError("Koopman balance needs at least one cell with p > 0")
        self.values = np.sort(v)[::-1]  # descending
        self.cell_area = float(cell_area)
        k = np.arange(1, self.values.size + 1, dtype=np.float64)
        self.prefix = np.cumsum(self.values)
        # f at each kink alpha = values[k-1] (k largest cells strictly above it: k-1 of them)
        self.f_at_kink = self.cell_area * (self.prefix - k * self.values)

    def alpha(self, effort) -> np.ndarray:
        """alpha (eq. 8) for efforts E (m^2 x exposure), array-like; exact up to rounding."""
        e = np.atleast_1d(np.asarray(effort, dtype=np.float64))
        if np.any(e < 0):
            raise ValueError("effort must not be negative")
        # number of cells above alpha: the largest k with f(values[k-1]) <= E
        k = np.searchsorted(self.f_at_kink, e, side="right")
        k = np.clip(k, 1, self.values.size)
        return (self.prefix[k - 1] - e / self.cell_area) / k

    def alpha_after(self, covered_m2, fleet, rate_m2s: float, window_s: float) -> np.ndarray:
        """Eq. 8: alpha for the coverage spent so far plus the fleet's effort over the next window.

        int_S c_sigma dx + N_1 Delta t = int_S max(ln p - alpha, 0) dx, with the left side
        assembled here: E = covered + fleet * rate * Delta t.

        Parameters
        ----------
        covered_m2 : array (R,)
            int_S c_sigma dx per realization (m^2 x exposure): the coverage spent so far.
        fleet : array (R,)
            N_1, the aircraft flying, in aircraft at the nominal speed (faster ones count more).
        rate_m2s : float
            Coverage rate of one aircraft at the nominal speed (m^2/s).
        window_s : float
            Delta t, the Koopman window (s).
        """
        effort = np.asarray(covered_m2).astype(np.float64) + np.asarray(fleet, np.float64) * rate_m2s * window_s
        return self.alpha(effort)

    def optimal_coverage(self, lnp, effort: float) -> np.ndarray:
        """Eq. 7: c_opt = max(ln p - alpha, 0) on the given ln p values (0 where p = 0)."""
        a = float(self.alpha(effort)[0])
        lnp = np.asarray(lnp, dtype=np.float64)
        out = np.where(np.isfinite(lnp), lnp - a, 0.0)
        return np.maximum(out, 0.0)


def optimal_detection_gaussian(effort: float, sigma_m: float) -> float:
    """Closed form of Koopman's optimal POD for a circular normal density of st. dev. sigma.

    With p = exp(-r^2 / 2 s^2) / (2 pi s^2) the optimal coverage is
    c = (R^2 - r^2) / (2 s^2) inside the disc of radius R; the effort is
    E = pi R^4 / (4 s^2), and POD = 1 - (1 + R^2 / 2 s^2) exp(-R^2 / 2 s^2).
    """
    R2 = np.sqrt(4.0 * sigma_m**2 * effort / np.pi)
    z = R2 / (2.0 * sigma_m**2)
    return float(1.0 - (1.0 + z) * np.exp(-z))
