"""The origin density given sightings or debris finds, by importance sampling.

Candidate origins are drawn from the prior (uniform in the hypothesis' polygon and window), each
drifted forward from its own time to every find's time (current, the find's leeway, the random walk),
and weighted by the likelihood of the finds: the product over finds of a circular normal kernel of the
find's position error around the candidate's drifted position,

    w_i  proportional to  prod_j exp(-|X_ij - x_j|^2 / (2 sigma_j^2)),

every find being its own object released at the same origin. The weighted candidates are the origin
density; the search's particles are drawn from them by weight (inverse-CDF of the weights, from the
prior's quasi-random or pseudo-random numbers) and then drift from their origins as every other
hypothesis' do. The effective sample size ``1 / sum(w_i^2)`` (weights normalised) says how many
independent origins the weighted set is worth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# realization_rng stream (realization 0) of the sightings' candidate origins, their leeway and random walks:
# one shared origin density, as the tracers' (tisearch.search.engine's streams are 1 to 4, the starts' from 100)
SIGHTINGS_STREAM = 50


@dataclass(frozen=True)
class OriginPool:
    """Weighted candidate origins: positions (n, 2) plane m, times (n,) s since the common start, weights (n,)
    summing to 1."""

    xy: np.ndarray
    t_s: np.ndarray
    weights: np.ndarray

    @property
    def ess(self) -> float:
        """The effective sample size 1 / sum(w^2) (1 .. n)."""
        return float(1.0 / np.sum(self.weights ** 2))

    def pick(self, u: np.ndarray) -> np.ndarray:
        """Indices of the candidates at the points ``u`` in (0, 1) of the weights' cumulative distribution."""
        cdf = np.cumsum(self.weights)
        return np.minimum(np.searchsorted(cdf, np.asarray(u, float) * cdf[-1], side="right"), cdf.size - 1)


def mixture_draw(objects):
    """One leeway ``draw(n, rng) -> (coef, sign)`` of a mixture of object classes ((draw or None, fraction), ...):
    the classes' shares by :func:`tisearch.search.prior.apportion`, shuffled; None for current only."""
    if all(d is None for d, _ in objects):
        return None
    from tisearch.search.prior import apportion

    def draw(n, rng):
        coefs, signs = [], []
        for (d, _), k in zip(objects, apportion([f for _, f in objects], n), strict=True):
            c, s = (np.zeros((int(k), 5)), np.ones(int(k), np.int8)) if d is None else d(int(k), rng)
            coefs.append(c)
            signs.append(s)
        order = rng.permutation(n)
        return np.concatenate(coefs)[order], np.concatenate(signs)[order]

    return draw


def drift_to(drifter, xy: np.ndarray, t_s: np.ndarray, t_end_s: float, streams: dict, step_s: float) -> np.ndarray:
    """Positions (n, 2) at ``t_end_s`` of particles released at ``t_s`` (<= t_end_s) from ``xy``.

    Release times are rounded to the nearest multiple of ``step_s`` before ``t_end_s`` (as
    :func:`tisearch.search.prior.release_at_start` does for the common start), the released particles
    drifting one step at a time.
    """
    from tisearch.search.drift import Particles

    out = np.array(xy, float, copy=True)
    slot = np.rint((t_end_s - np.asarray(t_s, float)) / step_s).astype(np.int64)
    steps = 0
    for k in range(int(slot.max(initial=0)), 0, -1):
        idx = np.flatnonzero(slot >= k)
        p = Particles(out[idx, 0], out[idx, 1], coef=streams["coef"][idx], sign=streams["sign"][idx],
                      key=streams["key"][idx], steps=steps, release_s=t_end_s - slot[idx] * float(step_s))
        drifter.advance(p, t_end_s - k * step_s, t_end_s - (k - 1) * step_s)
        steps = p.steps
        out[idx, 0], out[idx, 1] = p.x, p.y
        gone = p.state != 0  # beached or left: the find cannot be this candidate's object drifting on
        out[idx[gone]] = np.nan
    return out


def log_likelihood(drifted_xy: np.ndarray, find_xy, sigma_m: float) -> np.ndarray:
    """log of the circular normal kernel of ``sigma_m`` (m) around each drifted position at the find, up to a
    constant; -inf where the candidate beached or left (NaN position)."""
    d2 = np.sum((np.asarray(drifted_xy, float) - np.asarray(find_xy, float)) ** 2, axis=1)
    return np.where(np.isfinite(d2), -0.5 * d2 / sigma_m ** 2, -np.inf)


def origin_pool(prior_xy: np.ndarray, prior_t_s: np.ndarray, finds, drifter, step_s: float, rng,
                members=()) -> OriginPool:
    """The weighted origins given the finds.

    With a forcing ensemble (``members``) the finds are those of one object in one ocean, which the members
    stand for with their weights: w_i proportional to sum_k W_k prod_j L_ijk, each member k drifting the
    candidates with the same leeway and random-walk streams.

    Parameters
    ----------
    prior_xy : (n, 2) array
        Candidate origins drawn from the prior (plane m).
    prior_t_s : (n,) array
        Their times (s since the common start).
    finds : sequence of (x_m, y_m, t_s, sigma_m, draw)
        Each find: its position (plane m), time (s, after every candidate's), position error (m, 1 sigma)
        and leeway ``draw(n, rng) -> (coef, sign)`` of what was found (None: current only).
    drifter : tisearch.search.drift.Drifter
    step_s : float
        The release grid (s): the drift's step.
    rng : numpy.random.Generator
        The candidates' leeway and random walks.
    members : sequence of (Drifter, float), optional
        A forcing ensemble's drifters and weights (> 0); empty: ``drifter`` alone.
    """
    from tisearch.search.drift import leeway_streams

    n = prior_xy.shape[0]
    drifters = [(drifter, 1.0)] if not members else [(d, float(w)) for d, w in members]
    logw_k = np.zeros((len(drifters), n))
    for x, y, t, sigma, draw in finds:
        streams = leeway_streams(n, draw, rng)  # one draw for every member: their likelihoods differ by the flow
        for k, (d, _) in enumerate(drifters):
            logw_k[k] += log_likelihood(drift_to(d, prior_xy, prior_t_s, t, streams, step_s), (x, y), sigma)
    logw = logw_k[0] if len(drifters) == 1 else _log_mixture(logw_k, [w for _, w in drifters])
    if not np.isfinite(logw.max(initial=-np.inf)):
        raise ValueError("no candidate origin drifts to the finds (every one beached or left the currents)")
    w = np.exp(logw - logw.max())
    return OriginPool(np.asarray(prior_xy, float), np.asarray(prior_t_s, float), w / w.sum())


def _log_mixture(logw_k: np.ndarray, weights) -> np.ndarray:
    """log sum_k W_k exp(logw_k[k]) per candidate (W normalised), -inf where every member's is."""
    w = np.asarray(weights, float)
    lw = logw_k + np.log(w / w.sum())[:, None]
    top = lw.max(axis=0)
    safe = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        return np.where(np.isfinite(top), safe + np.log(np.exp(lw - safe).sum(axis=0)), -np.inf)


def with_pools(components, plane, drifter, step_s: float, rng, members=()) -> tuple:
    """``components`` with each sightings component's weighted origins (``pool``) drawn and drifted.

    Candidates uniform in the component's polygon (plane m) and window, from ``rng``; ``members``: a forcing
    ensemble's (drifter, weight) pairs, weighing the origins through every member (:func:`origin_pool`).
    """
    from dataclasses import replace

    from tisearch.search.seeding import uniform_in_polygon

    out = []
    for c in components:
        if c.kind == "sightings" and c.pool is None:
            xy = uniform_in_polygon(c.polygon_plane, c.candidates, rng)
            t = c.t0_s + rng.random(c.candidates) * (c.t1_s - c.t0_s)
            finds = []
            for lon, lat, t_s, sigma_m, draw in c.finds:
                x, y = plane.forward(np.array([lon]), np.array([lat]))
                finds.append((float(x[0]), float(y[0]), t_s, sigma_m, draw))
            c = replace(c, pool=origin_pool(xy, t, finds, drifter, step_s, rng, members))
        out.append(c)
    return tuple(out)
