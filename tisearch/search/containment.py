"""Containment areas of a forecast cloud: the highest-density region (HDR) holding a fraction q of its tracers.

The area of level q is the smallest set holding q of the forecast's probability: the region where the
cloud's density exceeds the threshold that q of the tracers exceed (Hyndman 1996, "Computing and graphing
highest density regions"). The density is a Gaussian kernel density estimate with Scott's full-covariance
bandwidth, so an elongated (sheared) cloud keeps its shape and a cloud split by a front keeps both parts,
which a Mahalanobis ellipse of the whole cloud would merge into one.

A truth point (a drifter) is inside the area of level q when the cloud's density there is at least the
threshold. The tracers' own densities leave their own kernel out, so that a truth drawn from the same law
as the tracers falls inside with probability q exactly (it is then one more exchangeable draw).
"""

from __future__ import annotations

import numpy as np

LEVELS = (0.5, 0.9, 0.95)  # the containment levels reported (fraction of the forecast's probability)
_ROWS = 512  # rows of the pairwise kernel evaluated at once (bounds the memory at _ROWS x n floats)


def gaussian_hdr_area(sigma_m: float, level: float) -> float:
    """Area (m^2) of the highest-density region of level q of an isotropic 2-D Gaussian.

    The region is the disc of radius r with 1 - exp(-r^2 / (2 sigma^2)) = q, so its area is
    pi r^2 = -2 ln(1 - q) pi sigma^2.

    Parameters
    ----------
    sigma_m : float
        Standard deviation of each coordinate (m).
    level : float
        q, in (0, 1).
    """
    return float(-2.0 * np.log1p(-level) * np.pi * sigma_m**2)


def gaussian_rate(k_forecast: float, k_truth: float, level: float) -> float:
    """Containment rate of the level-q disc of a random walk of diffusivity K for a truth walking with K0.

    Both start at one point in the same flow: the forecast is Gaussian of variance 2 K t per axis and
    its level-q area is the disc of radius^2 = -2 ln(1 - q) 2 K t; the truth, Gaussian of variance
    2 K0 t, lies inside with probability 1 - (1 - q)^(K / K0), whatever t.

    Parameters
    ----------
    k_forecast, k_truth : float
        K and K0 (m^2/s), K0 > 0.
    level : float
        q, in (0, 1).
    """
    return float(1.0 - (1.0 - level) ** (k_forecast / k_truth))


class Cloud:
    """The kernel density estimate of a forecast cloud and its HDR thresholds.

    Parameters
    ----------
    xy : ndarray (n, 2)
        Tracer positions (m), n >= 3.
    floor_m : float
        Smallest kernel width (m), added in quadrature to Scott's bandwidth, so that a cloud
        with no spread (no diffusion, a uniform flow) still has a density.
    """

    def __init__(self, xy, floor_m: float = 10.0):
        xy = np.asarray(xy, np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 3:
            raise ValueError("a cloud needs an (n, 2) array of at least 3 positions")
        n = xy.shape[0]
        self.n = n
        self.mean = xy.mean(axis=0)
        cov = np.cov(xy.T)
        # Scott's rule in 2-D: bandwidth matrix n^(-2/(d+4)) Sigma = n^(-1/3) Sigma
        h = n ** (-1.0 / 3.0) * cov + floor_m**2 * np.eye(2)
        self.chol = np.linalg.cholesky(h)
        self._z = self._white(xy)
        own = self._kernel_sums(self._z)
        self.tracer_density = (own - 1.0) / (n - 1)  # leave-one-out, in units of the kernel's peak
        self.kernel_area_m2 = float(2.0 * np.pi * np.prod(np.diag(self.chol)))  # the kernel's 1 / peak

    def _white(self, pts) -> np.ndarray:
        d = np.asarray(pts, np.float64) - self.mean
        return np.linalg.solve(self.chol, d.T).T

    def _kernel_sums(self, z) -> np.ndarray:
        out = np.empty(z.shape[0])
        zc = self._z
        for i in range(0, z.shape[0], _ROWS):
            a = z[i:i + _ROWS]
            d2 = (a[:, :1] - zc[:, 0]) ** 2 + (a[:, 1:] - zc[:, 1]) ** 2
            out[i:i + _ROWS] = np.exp(-0.5 * d2).sum(axis=1)
        return out

    def density(self, pts) -> np.ndarray:
        """The cloud's density at ``pts`` (m, (m, 2)), in units of the kernel's peak (multiply by
        1 / kernel_area_m2 for m^-2)."""
        return self._kernel_sums(self._white(np.atleast_2d(pts))) / self.n

    def threshold(self, level) -> np.ndarray:
        """The density a fraction ``level`` of the tracers reach or exceed (the HDR's boundary)."""
        return np.quantile(self.tracer_density, 1.0 - np.asarray(level, np.float64))

    def contains(self, pts, levels=LEVELS) -> np.ndarray:
        """Whether each point lies inside the area of each level: bool (len(levels), m)."""
        return self.density(pts)[None, :] >= self.threshold(levels)[:, None]

    def area_estimate_m2(self, levels=LEVELS) -> np.ndarray:
        """Area (m^2) of the HDR of each level from the tracers alone: the mean over tracers of
        1[f_i >= threshold] / f_i, f_i the density (m^-2) at tracer i, an importance-sampling estimate
        of the region's area (the tracers are draws of the density). No grid: the calibration's cases
        take it; :meth:`area_m2` is the grid count."""
        f = self.tracer_density / self.kernel_area_m2
        c = self.threshold(levels) / self.kernel_area_m2
        with np.errstate(divide="ignore"):
            inv = np.where(f > 0, 1.0 / f, 0.0)
        return np.array([(inv * (f >= ci)).mean() for ci in np.atleast_1d(c)])

    def area_m2(self, level: float, cells: int = 200) -> float:
        """Area (m^2) of the HDR of ``level``: cells of a grid over the cloud (plus four kernel widths)
        whose centre's density reaches the threshold."""
        corners = self._z.min(axis=0) - 4.0, self._z.max(axis=0) + 4.0
        # in whitened coordinates a cell's area is its own times det(chol)
        side = float(max(corners[1] - corners[0])) / cells
        ga = np.arange(corners[0][0] + side / 2, corners[1][0], side)
        gb = np.arange(corners[0][1] + side / 2, corners[1][1], side)
        za, zb = np.meshgrid(ga, gb)
        z = np.column_stack([za.ravel(), zb.ravel()])
        inside = self._kernel_sums(z) / self.n >= self.threshold(level)
        return float(inside.sum() * side * side * abs(np.linalg.det(self.chol)))


def hit_rates(hits) -> np.ndarray:
    """Fraction of cases inside: ``hits`` bool (..., cases) -> (...), NaN where there are no cases."""
    hits = np.asarray(hits, bool)
    with np.errstate(invalid="ignore"):
        return hits.sum(axis=-1) / hits.shape[-1] if hits.shape[-1] else np.full(hits.shape[:-1], np.nan)


def schedule_through(horizons_s, k_by_horizon_m2s):
    """The diffusivity schedule K(age) whose walk has, at each horizon, the variance of that horizon's own K.

    A horizon h fitted alone with a constant K_h is honest with the variance 2 K_h h per axis; the schedule
    is made to add the same, 2 * integral_0^h K(a) da = 2 K_h h at every h. Its points are at age 0 and at
    the horizons, K flat over the first horizon (K(0) = K(h_1) = K_1) and, segment by segment, the K at
    h_i that makes the trapezoid of [h_(i-1), h_i] hold K_i h_i - K_(i-1) h_(i-1). Where that would be
    negative (an integral that should shrink) K is 0 there and the variance stays above the target.

    Parameters
    ----------
    horizons_s : sequence of float
        Horizons (s), positive and ascending.
    k_by_horizon_m2s : sequence of float
        Each horizon's own K (m^2/s), >= 0.

    Returns
    -------
    tisearch.search.drift.DiffusivitySchedule
    """
    from tisearch.search.drift import DiffusivitySchedule

    h = np.asarray(horizons_s, np.float64)
    kh = np.asarray(k_by_horizon_m2s, np.float64)
    if h.ndim != 1 or h.size < 1 or h.size != kh.size or np.any(h <= 0) or np.any(np.diff(h) <= 0):
        raise ValueError("horizons_s: expected positive, ascending horizons, one K each")
    ages, ks = [0.0, float(h[0])], [float(kh[0]), float(kh[0])]
    done = kh[0] * h[0]  # integral_0^h K(a) da so far (m^2)
    for i in range(1, h.size):
        want = kh[i] * h[i] - done
        k = max(0.0, 2.0 * want / (h[i] - h[i - 1]) - ks[-1])
        ages.append(float(h[i]))
        ks.append(float(k))
        done += 0.5 * (h[i] - h[i - 1]) * (ks[-2] + k)
    return DiffusivitySchedule(tuple(ages), tuple(ks))


def read_schedule(path):
    """The diffusivity schedule of a calibration file (``tisearch calibrate --out``): its ``[drift]
    diffusivity_schedule``, pairs of (age_s, K_m2s).

    Raises
    ------
    ValueError
        The file is missing, is not TOML, or holds no valid schedule (the message says which).
    """
    import tomllib

    from tisearch.search.drift import DiffusivitySchedule

    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise ValueError(f"no readable calibration file ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"not TOML ({e})") from None
    pts = doc.get("drift", {}).get("diffusivity_schedule") if isinstance(doc.get("drift"), dict) else None
    if pts is None:
        raise ValueError("no [drift] diffusivity_schedule in the calibration file")
    return DiffusivitySchedule.from_points(pts)


def fit_diffusivity(k_values, rates, levels=LEVELS, fit_levels=(0.5, 0.9), points: int = 400) -> dict:
    """The diffusivity whose containment rates are nearest the nominal levels.

    Rates are interpolated linearly in log K between the scanned values; the fit minimises the sum
    over horizons and ``fit_levels`` of (rate - level)^2, over all horizons together and per horizon.

    Parameters
    ----------
    k_values : array (nk,)
        Scanned diffusivities (m^2/s), positive, ascending.
    rates : array (nk, nh, nl)
        Containment rate at each K, horizon and level of ``levels``.
    levels : sequence of float
        The levels of the rates' last axis.
    fit_levels : sequence of float
        The levels the fit makes nominal (a subset of ``levels``).

    Returns
    -------
    dict
        ``k_m2s`` (all horizons), ``k_by_horizon_m2s`` (list, one per horizon), ``at_edge`` (True when
        the all-horizon fit is the smallest or largest K scanned: widen the scan).
    """
    k = np.asarray(k_values, np.float64)
    r = np.asarray(rates, np.float64)
    if k.ndim != 1 or k.size < 2 or np.any(k <= 0) or np.any(np.diff(k) <= 0):
        raise ValueError("k_values: expected at least two positive, ascending diffusivities")
    cols = [list(levels).index(q) for q in fit_levels]
    lk = np.log(k)
    grid = np.linspace(lk[0], lk[-1], points)
    target = np.asarray(fit_levels)
    dev = np.empty((points, r.shape[1]))
    for h in range(r.shape[1]):
        interp = np.stack([np.interp(grid, lk, r[:, h, c]) for c in cols], axis=1)
        dev[:, h] = np.nansum((interp - target) ** 2, axis=1)
    best = int(np.argmin(dev.sum(axis=1)))
    per = [float(np.exp(grid[int(np.argmin(dev[:, h]))])) for h in range(r.shape[1])]
    return {"k_m2s": float(np.exp(grid[best])), "k_by_horizon_m2s": per,
            "at_edge": best in (0, points - 1)}
