"""The optimal search as a reference: Stone's allocation and Brown's forward-and-backward algorithm.

The effort is relaxed to a coverage field phi (dimensionless: sweep width x track length per unit
area, so that the integral of phi over the plane is the effort area E, m2) that may be placed
anywhere, at any time: aircraft kinematics (speed, turns, transits, continuous tracks) are
ignored, so what these functions return is an upper bound of what a flyable search of the same
effort can expect *under the same detection law*.

Detection laws (``law``):

``exponential``
    b(phi) = 1 - exp(-phi), the random-search (Koopman) law: coverage spread as independent passes.
    Stone's optimum for a static density is phi = max(0, ln(p / lambda)), and for a moving target
    Brown's forward-and-backward algorithm finds the global optimum (the probability of missing is
    convex in phi). Parallel tracks of a near definite-range sensor detect more than this law says
    (one sweep at spacing W finds nearly all it covers, not 1 - 1/e of it), so a flown strategy can
    exceed the exponential optimum: its fraction of it may be above 1.
``definite``
    b(phi) = min(phi, 1): the densest area E covered once, the mass in it found
    (:func:`tisearch.search.planner.effort_bound`). Since a pass of lateral range curve p(d) with
    integral W detects at most min(1, sum of p) where passes overlap, this is an upper bound of any
    one-day search of effort E whatever its sensor. For a moving target the forward-and-backward
    algorithm takes it too (``forward_backward(..., law="definite")``: each step's allocation a
    fractional knapsack), but ends at a local optimum of the cell chain, no bound; the bound of a
    multi-step search under this law is :func:`path_bound`, a linear programme of the tracers' paths.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

LAWS = ("exponential", "definite")


def stone_allocation(mass, cell_area_m2: float, effort_m2: float, law: str = "exponential"):
    """Stone's optimal allocation of an effort to a static density (Stone 1975, Theory of Optimal Search).

    Exponential law: phi(x) = max(0, ln(p(x) / lambda)) with lambda such that
    sum phi dA = E; definite-range law: phi = 1 on the densest cells until E is spent (the last cell
    in part). The probability of detection is POD* = sum m (1 - exp(-phi)) (exponential) or
    sum m min(phi, 1) (definite range).

    Parameters
    ----------
    mass : array_like
        Probability in each cell (a probability, any shape; not necessarily summing to 1: the weights
        of the forward-and-backward algorithm are not).
    cell_area_m2 : float
        Area of one cell (m2).
    effort_m2 : float
        Effort area E (m2): sweep width x track length.
    law : str
        ``exponential`` or ``definite`` (see the module).

    Returns
    -------
    phi : numpy.ndarray
        Optimal coverage per cell (dimensionless), the shape of ``mass``.
    pod : float
        Probability of detection sum m b(phi) (a probability).
    """
    if law not in LAWS:
        raise ValueError(f"law: one of {', '.join(LAWS)}, got {law!r}")
    m = np.asarray(mass, np.float64)
    flat = np.where(np.isfinite(m.ravel()) & (m.ravel() > 0), m.ravel(), 0.0)
    phi = np.zeros(flat.size)
    budget = float(effort_m2) / float(cell_area_m2)  # effort in cells' worth of coverage
    order = np.argsort(-flat, kind="stable")
    srt = flat[order]
    n = int(np.count_nonzero(srt))
    if n == 0 or budget <= 0:
        return phi.reshape(m.shape), 0.0
    srt = srt[:n]
    if law == "definite":
        full = int(min(np.floor(budget), n))
        phi[order[:full]] = 1.0
        if full < n:
            phi[order[full]] = budget - full
        return phi.reshape(m.shape), float(np.sum(flat * phi))
    ln = np.log(srt)
    cum = np.cumsum(ln)
    k = np.arange(1, n + 1)
    # effort needed to bring the k densest cells down to the k-th's level: increasing in k
    need = cum - k * ln
    kk = int(np.searchsorted(need, budget, side="right"))  # cells with phi > 0
    ln_lambda = (cum[kk - 1] - budget) / kk
    phi[order[:kk]] = ln[:kk] - ln_lambda
    pod = float(np.sum(flat * -np.expm1(-phi)))
    return phi.reshape(m.shape), pod


def uniform_pod(effort_m2: float, area_m2: float) -> float:
    """POD* of the exponential law on a uniform density over an area A (m2): 1 - exp(-E / A)."""
    return float(-np.expm1(-effort_m2 / area_m2))


def gaussian_pod(effort_m2: float, sigma_m: float) -> float:
    """POD* of the exponential law on a circular normal density of standard deviation sigma (m).

    With u = sqrt(E / (pi sigma^2)) the optimal coverage is u - r^2 / (2 sigma^2) inside the radius
    sigma sqrt(2 u), and POD* = 1 - (1 + u) exp(-u) (Koopman 1956; Stone 1975, example 2.2.8).
    """
    u = np.sqrt(effort_m2 / (np.pi * sigma_m**2))
    return float(1.0 - (1.0 + u) * np.exp(-u))


def transition_from_cells(c0, c1, n_cells: int):
    """The target's Markov chain between two steps from tracers' cells: a sparse (n, n) matrix.

    Row i holds, of the tracers in cell i at the first step, the share in each cell j at the next;
    tracers that leave the grid (cell -1 at the next step) make the row sum less than 1 (that mass
    is never found again). A cell without tracers keeps its mass (it has none to move).

    Parameters
    ----------
    c0, c1 : array of int
        Flat cell index of each tracer at the two steps (-1: off the grid or gone).
    n_cells : int
    """
    from scipy import sparse

    c0, c1 = np.asarray(c0, np.int64), np.asarray(c1, np.int64)
    on = c0 >= 0
    count = np.bincount(c0[on], minlength=n_cells).astype(np.float64)
    stay = on & (c1 >= 0)
    P = sparse.csr_matrix((1.0 / count[c0[stay]], (c0[stay], c1[stay])), shape=(n_cells, n_cells))
    empty = np.flatnonzero(count == 0)
    P = P + sparse.csr_matrix((np.ones(empty.size), (empty, empty)), shape=(n_cells, n_cells))
    return P.tocsr()


@dataclass
class OptimalSearch:
    """The optimal allocation of a multi-step search (:func:`forward_backward`).

    phi: (T, n) coverage per step and cell; pos: its probability of success (a probability);
    pos_steps: (T,) what each step finds; iterations: forward-and-backward sweeps made; converged.
    """

    phi: np.ndarray
    pos: float
    pos_steps: np.ndarray
    iterations: int
    converged: bool

    def cumulative(self) -> np.ndarray:
        """(T,) POS by the end of each step."""
        return np.cumsum(self.pos_steps)


def survival(phi, law: str = "exponential") -> np.ndarray:
    """1 - b(phi): the share of a cell's mass a coverage phi misses, by detection law (see the module)."""
    phi = np.asarray(phi, np.float64)
    if law == "definite":
        return np.clip(1.0 - phi, 0.0, 1.0)
    return np.exp(-phi)


def _forward(p0, transitions, phi, law: str = "exponential"):
    """alpha_t (mass not yet detected at step t, before it is searched) and what each step finds."""
    T = phi.shape[0]
    alpha = np.empty_like(phi)
    a = np.asarray(p0, np.float64)
    for t in range(T):
        alpha[t] = a
        if t < T - 1:
            a = transitions[t].T @ (a * survival(phi[t], law))
    found = np.sum(alpha * (-np.expm1(-phi) if law == "exponential" else 1.0 - survival(phi, law)), axis=1)
    return alpha, found


def _chain(transitions, T):
    if not isinstance(transitions, (list, tuple)):
        return [transitions] * (T - 1)
    if len(transitions) != T - 1:
        raise ValueError(f"transitions: {T - 1} matrices (one between each two steps), got {len(transitions)}")
    return list(transitions)


def forward_backward(p0, transitions, effort_m2, cell_area_m2: float, tol: float = 1e-7,
                     max_iter: int = 200, law: str = "exponential") -> OptimalSearch:
    """The optimal search for a Markov target (Brown 1980, "Optimal search for a moving target in
    discrete time and space", Oper. Res. 28; Washburn, Search and Detection).

    Step t searches the target where it is at t with coverage phi_t; then it moves by the chain
    P_t (row i: where the mass of cell i goes). The probability of missing it is
    Q = sum_i alpha_t(i) exp(-phi_t(i)) beta_t(i) + (mass gone before t), with the forward alpha_t
    (not detected before t, at i) and the backward beta_t(i) (not detected after t, from i):
    beta_{T-1} = 1, beta_t = P_t (exp(-phi_{t+1}) beta_{t+1}) + (1 - P_t 1). With the other steps
    fixed, Q is least for Stone's allocation of step t's effort to alpha_t beta_t; the algorithm
    makes that choice step by step until the POS no longer changes. Under the exponential law Q is
    convex in phi, so the fixed point is the optimum. Under the definite-range law (``law="definite"``,
    exp(-phi) read as 1 - min(phi, 1)) Q is linear in each step's b(phi_t), so each step's choice is a
    fractional knapsack (the cells of highest alpha_t beta_t covered once, the last in part); Q is then
    multilinear, not convex, and the sweeps (each never worse than the one before) end at an allocation
    no single step can better (tests/test_optimal.py checks it against enumeration on two steps).

    Parameters
    ----------
    p0 : array_like
        (n,) probability in each cell at the first step.
    transitions : sparse matrix or list of them
        The chain between steps: one (n, n) matrix for all, or T - 1 of them.
    effort_m2 : array_like
        (T,) effort area of each step (m2); 0 for a step without search.
    cell_area_m2 : float
    tol : float
        Convergence: change of the POS over one sweep.
    max_iter : int
    law : str
        ``exponential`` or ``definite`` (see the module).

    Returns
    -------
    OptimalSearch
    """
    if law not in LAWS:
        raise ValueError(f"law: one of {', '.join(LAWS)}, got {law!r}")
    E = np.atleast_1d(np.asarray(effort_m2, np.float64))
    p0 = np.asarray(p0, np.float64).ravel()
    T, n = E.size, p0.size
    P = _chain(transitions, T)
    lost = [1.0 - np.asarray(m.sum(axis=1)).ravel() for m in P]
    phi = np.zeros((T, n))
    pos, it, converged = 0.0, 0, False
    while it < max_iter:
        it += 1
        beta = np.empty((T, n))
        beta[T - 1] = 1.0
        for t in range(T - 2, -1, -1):
            beta[t] = P[t] @ (survival(phi[t + 1], law) * beta[t + 1]) + lost[t]
        a = p0
        for t in range(T):
            if t > 0:
                a = P[t - 1].T @ (a * survival(phi[t - 1], law))
            phi[t] = stone_allocation(a * beta[t], cell_area_m2, E[t], law)[0] if E[t] > 0 else 0.0
        _, found = _forward(p0, P, phi, law)
        new = float(found.sum())
        if abs(new - pos) <= tol:
            pos, converged = new, True
            break
        pos = new
    _, found = _forward(p0, P, phi, law)
    return OptimalSearch(phi=phi, pos=float(found.sum()), pos_steps=found, iterations=it, converged=converged)


def allocation_pos(p0, transitions, phi, law: str = "exponential") -> np.ndarray:
    """(T,) what each step of a given allocation phi (T, n) finds of a Markov target under ``law``."""
    phi = np.asarray(phi, np.float64)
    return _forward(np.asarray(p0, np.float64).ravel(), _chain(transitions, phi.shape[0]), phi, law)[1]


# --- the definite-range optimum of the tracers' paths: a linear programme ---------------------------

# tracers whose paths the linear programme takes: a subsample only raises it, and the interior point solver
# takes this many in seconds a day (benchmarks/studies/optimum_fraction.py)
PATH_BOUND_TRACERS = 50000


@dataclass
class PathBound:
    """The definite-range bound of a multi-step search (:func:`path_bound`).

    pos: the bound (a probability); pos_by_day: (days,) the bound of the search up to each day's end,
    cumulative; z: (T, n) the coverage of the last programme (cells of the grid); status: the solver's.
    """

    pos: float
    pos_by_day: np.ndarray
    z: np.ndarray
    status: str


def _path_lp(cells, mass, effort_m2, cell_area_m2: float, n_cells: int | None = None):
    """max sum_k m_k y_k, y_k <= min(1, sum_t z_t(c_t(k))), sum_i z_t(i) a <= E_t, 0 <= z <= 1; z (T, n_cells)
    (default: the cells' largest number + 1)."""
    from scipy import sparse
    from scipy.optimize import linprog

    T, K = cells.shape
    # tracers on the same cells at every step are one path of their summed mass
    paths, inv = np.unique(cells.T, axis=0, return_inverse=True)
    m = np.bincount(inv.ravel(), weights=mass, minlength=paths.shape[0])
    t_idx, k_idx = np.nonzero(paths.T >= 0)
    cell = paths.T[t_idx, k_idx]
    key, zi = np.unique(t_idx * (int(cells.max()) + 1) + cell, return_inverse=True)  # one z per (step, cell) used
    nz, ny = key.size, paths.shape[0]
    # rows: y_k - sum_t z_t(c_t(k)) <= 0 (one a path), then sum_i z_t(i) <= E_t / a (one a step)
    a_paths = sparse.csr_matrix((np.concatenate([np.ones(ny), -np.ones(zi.size)]),
                                 (np.concatenate([np.arange(ny), k_idx]), np.concatenate([nz + np.arange(ny), zi]))),
                                shape=(ny, nz + ny))
    step_of = key // (int(cells.max()) + 1)
    a_steps = sparse.csr_matrix((np.ones(nz), (step_of, np.arange(nz))), shape=(T, nz + ny))
    c = np.concatenate([np.zeros(nz), -m])
    b = np.concatenate([np.zeros(ny), np.asarray(effort_m2, np.float64) / cell_area_m2])
    res = linprog(c, A_ub=sparse.vstack([a_paths, a_steps]).tocsr(), b_ub=b, bounds=(0.0, 1.0), method="highs-ipm")
    z = np.zeros((T, max(int(cells.max()) + 1, n_cells or 0)))
    if res.x is not None:
        z[step_of, key % (int(cells.max()) + 1)] = res.x[:nz]
    return (-float(res.fun) if res.x is not None else float("nan")), z, str(res.message)


def path_bound(cells, mass, effort_m2, cell_area_m2: float, day=None) -> PathBound:
    """An upper bound of the probability of success of any multi-step search, definite-range law.

    Each tracer k follows its path of cells c_t(k) (the target's possible paths, as the drift gives
    them); step t spreads its effort as coverage z_t (cells' worth, at most 1 a cell, sum z_t a = E_t).
    Under the definite-range law a target is found at most with probability min(1, sum_t z_t(c_t(k))):
    a pass finds at most what it covers, and passes over the same water add at most their coverage. The
    largest sum_k m_k min(1, sum_t z_t(c_t(k))) is a linear programme (solved by HiGHS), and no search of
    the steps' efforts, with any sensor of that sweep width, can expect to find more of a target whose
    paths the tracers sample. For a static target it is the densest area of the total effort (Stone's
    definite-range allocation); the forward-and-backward algorithm under that law (:func:`forward_backward`
    with ``law="definite"``) gives an allocation below it.

    Parameters
    ----------
    cells : array of int
        (T, K) flat cell of each tracer at each step (-1: off the grid, where nothing is found).
    mass : array_like
        (K,) each tracer's probability.
    effort_m2 : array_like
        (T,) effort area of each step (m2).
    cell_area_m2 : float
    day : array of int, optional
        (T,) the day of each step: ``pos_by_day`` then holds the bound of the search up to each day's end
        (one programme a day); without it, one day.

    Returns
    -------
    PathBound
    """
    cells = np.asarray(cells, np.int64)
    mass = np.asarray(mass, np.float64)
    E = np.asarray(effort_m2, np.float64)
    day = np.zeros(cells.shape[0], np.int64) if day is None else np.asarray(day, np.int64)
    by_day, z, status = [], None, ""
    for d in range(int(day.max()) + 1):
        T = int(np.searchsorted(day, d, side="right"))
        pos, z, status = _path_lp(cells[:T], mass, E[:T], cell_area_m2)
        by_day.append(pos)
    return PathBound(pos=by_day[-1], pos_by_day=np.asarray(by_day), z=z, status=status)


def path_value(cells, mass, z) -> np.ndarray:
    """Each tracer's probability of being found by a coverage z under the definite-range law:
    min(1, sum_t z_t(c_t(k))), the objective of :func:`path_bound` for a given z.

    Parameters
    ----------
    cells : array of int
        (T, K) flat cell of each tracer at each step (-1: off the grid, never found there).
    mass : array_like
        (K,) each tracer's probability (returned times it).
    z : array_like
        (T', n) coverage per step and cell (cells' worth, dimensionless); steps past T' and cells past n are
        uncovered.

    Returns
    -------
    ndarray
        (K,) m_k min(1, sum_t z_t(c_t(k))) (probabilities).
    """
    cells = np.asarray(cells, np.int64)
    z = np.asarray(z, np.float64)
    cover = np.zeros(cells.shape[1])
    for t in range(min(cells.shape[0], z.shape[0])):
        c = cells[t]
        on = (c >= 0) & (c < z.shape[1])
        cover[on] += z[t, c[on]]
    return np.asarray(mass, np.float64) * np.minimum(cover, 1.0)


@dataclass
class PathBracket:
    """The sample-average-approximation bracket of the definite-range optimum (:func:`path_bracket`).

    upper, upper_se: (days,) the mean of the programme's value over independent tracer sets, cumulative by
    each day's end, and its standard error: an upper estimate of the optimum. lower, lower_se: (days,) each
    set's coverage judged on the tracers outside it, averaged, and its standard error: a lower estimate
    (what a feasible relaxed search finds). sets, tracers_per_set: M and N.
    """

    upper: np.ndarray
    upper_se: np.ndarray
    lower: np.ndarray
    lower_se: np.ndarray
    sets: int
    tracers_per_set: int


def path_bracket(cells, effort_m2, cell_area_m2: float, day=None, sets: int = 4, max_per_set: int | None = None,
                 seed: int = 0, pool: int = 1) -> PathBracket:
    """The definite-range optimum of a multi-step search bracketed from tracer samples (Mak, Morton & Wood
    1999, "Monte Carlo bounding techniques for determining solution quality in stochastic programs", Oper.
    Res. Lett. 24).

    The programme of :func:`path_bound` on a sample of N equally weighted tracers is a sample-average
    approximation of the relaxed optimum v* of the target's path distribution. Its value v_N errs high (the
    programme fits the sample: with fewer tracers than cells each gets its own cell's coverage), and its
    expectation is an upper bound: E[v_N] >= v*, falling to v* as N grows. The tracers are cut at random into
    ``sets`` disjoint sets of N: the mean of their values estimates E[v_N] (``upper``, with the standard error
    of the mean over sets); with ``pool`` > 1, the programmes of ``pool`` sets together (N ``pool`` tracers, a
    lower E[v]) give it instead, its standard error the sets' scaled. A coverage computed from some tracers, a
    feasible relaxed search, judged on others (:func:`path_value`) estimates its true value, at most v*
    (``lower``): for each set, the mean of the other sets' coverages (feasible, and since min(1, .) is
    concave at least as good as their average value) judged on that set and the tracers in no set. Both
    converge to v* as N grows; the gap is the sampling error of the reference itself.

    Parameters
    ----------
    cells : array of int
        (T, K) flat cell of each tracer at each step (-1: off the grid).
    effort_m2 : array_like
        (T,) effort area of each step (m2).
    cell_area_m2 : float
    day : array of int, optional
        (T,) the day of each step: one bracket of the search up to each day's end.
    sets : int
        M, at least 2.
    max_per_set : int, optional
        N at most this (default: K // M).
    seed : int
        The random cut of the tracers into sets.
    pool : int
        Sets whose tracers one programme of the upper estimate takes together (1: each set alone).

    Returns
    -------
    PathBracket
    """
    from scipy import sparse

    cells = np.asarray(cells, np.int64)
    E = np.asarray(effort_m2, np.float64)
    day = np.zeros(cells.shape[0], np.int64) if day is None else np.asarray(day, np.int64)
    if sets < 2:
        raise ValueError(f"sets: at least 2 (the lower estimate judges a set on the others), got {sets}")
    K = cells.shape[1]
    N = K // sets if max_per_set is None else min(K // sets, int(max_per_set))
    if N < 1:
        raise ValueError(f"{K} tracers cannot make {sets} sets")
    perm = np.random.default_rng(seed).permutation(K)
    n_cells = int(cells.max()) + 1 if cells.size else 1
    D = int(day.max()) + 1
    ends = [int(np.searchsorted(day, d, side="right")) for d in range(D)]
    groups = [perm[j * N:(j + 1) * N] for j in range(sets)]
    spare = perm[sets * N:]  # tracers in no set: judged by every fold

    def value(members, T):
        if members.size == 0:
            return 1.0, np.zeros((T, n_cells))
        return _path_lp(cells[:T][:, members], np.full(members.size, 1.0 / members.size), E[:T], cell_area_m2,
                        n_cells)[:2]

    up = np.zeros((sets, D))
    total = [np.zeros((T, n_cells)) for T in ends]  # the sets' coverages summed, by day
    zs = []
    for j, inside in enumerate(groups):
        z_j, z = [], None
        for d, T in enumerate(ends):
            if d == 0 or up[j, d - 1] < 1.0 - 1e-9:
                up[j, d], z = value(inside, T)
            else:  # the sample is all found by an earlier day: so it stays, and that day's coverage still serves
                up[j, d], z = up[j, d - 1], np.pad(z, ((0, T - z.shape[0]), (0, 0)))
            total[d] += z
            z_j.append(sparse.csr_matrix(z))
        zs.append(z_j)
    upper = up.mean(axis=0)
    if pool > 1:  # the programme of pooled sets: a larger N, a lower E[v_N]
        pooled = np.zeros((sets // pool, D))
        for g in range(sets // pool):
            members = np.concatenate(groups[g * pool:(g + 1) * pool])
            for d, T in enumerate(ends):
                pooled[g, d] = value(members, T)[0] if d == 0 or pooled[g, d - 1] < 1.0 - 1e-9 else pooled[g, d - 1]
        upper = pooled.mean(axis=0)
    # the spread of v_N over the sets, scaled to the mean of M of them (or one of M N pooled tracers)
    upper_se = up.std(axis=0, ddof=1) / np.sqrt(sets)
    # cross-fitted lower estimate: the mean of the other sets' coverages (feasible, and by the concavity of
    # min(1, .) at least as good as their average value) judged on this set and the spare tracers
    low, low_var = np.zeros((sets, D)), np.zeros((sets, D))
    for j, inside in enumerate(groups):
        judge = np.concatenate([inside, spare])
        for d, T in enumerate(ends):
            z = (total[d] - zs[j][d].toarray()) / (sets - 1)
            found = path_value(cells[:T][:, judge], np.ones(judge.size), z)
            low[j, d] = found.mean()
            low_var[j, d] = found.var(ddof=1) / judge.size if judge.size > 1 else 0.0
    lower = low.mean(axis=0)
    lower_se = np.sqrt(low.var(axis=0, ddof=1) / sets + low_var.mean(axis=0) / sets)
    return PathBracket(upper=upper, upper_se=upper_se, lower=lower, lower_se=lower_se, sets=int(sets),
                       tracers_per_set=int(N))


def top_area_bracket(x, y, area_m2: float, cell_m: float, seed: int = 0) -> tuple[float, float]:
    """The densest ``area_m2`` of equally weighted point samples on square cells, bracketed: (upper, lower).

    Upper: the mass of the sample's own densest cells (:func:`tisearch.search.planner.density.top_area_mass`),
    which errs high (the cells picked drew more samples than their share). Lower: the densest cells of one
    random half judged on the other half, both ways, averaged: the true mass of cells chosen apart from the
    sample that judges them, at most the densest cells' (Mak, Morton & Wood's bracket for a single step).

    Parameters
    ----------
    x, y : array_like
        Sample positions (plane m; NaN: none).
    area_m2 : float
        Effort area (m^2).
    cell_m : float
        Cell side (m), on multiples of it from the plane's origin.
    seed : int
        The random halves.
    """
    from tisearch.search.planner.density import top_area_mass

    x, y = np.asarray(x, np.float64).ravel(), np.asarray(y, np.float64).ravel()
    n = x.size
    ok = np.isfinite(x) & np.isfinite(y)
    upper = top_area_mass(x[ok], y[ok], 1.0 / n, area_m2, cell_m)
    key = np.where(ok, np.floor(np.where(ok, x, 0) / cell_m) * 2.0**26 + np.floor(np.where(ok, y, 0) / cell_m), np.nan)
    half = np.random.default_rng(seed).permutation(n) < n // 2
    k = float(area_m2) / float(cell_m) ** 2
    lows = []
    for pick, judge in ((half, ~half), (~half, half)):
        cells, count = np.unique(key[pick & ok], return_counts=True)
        order = np.argsort(-count, kind="stable")
        whole = min(int(k), order.size)
        chosen = cells[order[:whole]]
        mass = np.isin(key[judge & ok], chosen).sum() / judge.sum()
        if whole < order.size:  # the last cell in part
            mass += (k - whole) * np.sum(key[judge & ok] == cells[order[whole]]) / judge.sum()
        lows.append(float(mass))
    return float(upper), float(np.mean(lows))


# --- the target's chain of a setup ---------------------------------------------------------------


def cells_of(particles, grid) -> np.ndarray:
    """Flat cell index (j * nx + i) of each particle on ``grid``; -1 off the grid or off the currents."""
    from tisearch.search.drift import OUTSIDE

    i = np.floor((np.asarray(particles.x, np.float64) - grid.x0) / grid.dx).astype(np.int64)
    j = np.floor((np.asarray(particles.y, np.float64) - grid.y0) / grid.dx).astype(np.int64)
    ok = (i >= 0) & (i < grid.nx) & (j >= 0) & (j < grid.ny) & (np.asarray(particles.state) != OUTSIDE)
    return np.where(ok, j * grid.nx + i, -1)


@dataclass
class SearchChain:
    """A setup's search as steps of a Markov target: the tracers' cells drive the chain.

    p0: (n,) mass per cell at the first step; transitions: T - 1 sparse matrices; effort_m2: (T,);
    day: (T,) the window of each step; t_s: (T,) each step's time (s since the splash);
    cell_area_m2.
    """

    p0: np.ndarray
    transitions: list
    effort_m2: np.ndarray
    day: np.ndarray
    t_s: np.ndarray
    cell_area_m2: float
    cells: np.ndarray | None = None  # (T, K) each tracer's flat cell at each step (-1: off the grid)

    def optimum(self, **kw) -> OptimalSearch:
        return forward_backward(self.p0, self.transitions, self.effort_m2, self.cell_area_m2, **kw)

    def path_bound(self, max_tracers: int = PATH_BOUND_TRACERS, seed: int = 0) -> PathBound:
        """:func:`path_bound` of the tracers' paths (at most ``max_tracers`` of them, drawn with ``seed``)."""
        c = self.cells
        if c.shape[1] > max_tracers:
            c = c[:, np.sort(np.random.default_rng(seed).choice(c.shape[1], max_tracers, replace=False))]
        return path_bound(c, np.full(c.shape[1], 1.0 / c.shape[1]), self.effort_m2, self.cell_area_m2, self.day)

    def by_day(self, found: np.ndarray) -> np.ndarray:
        """(days,) what the steps of each window find."""
        return np.bincount(self.day, weights=found, minlength=int(self.day.max()) + 1)


def search_chain(setup, effort_m2, steps_per_window: int = 6, tracers=None) -> SearchChain:
    """The Markov chain of a setup's search: its tracers drifted through every window, cut in steps.

    Each window is cut in ``steps_per_window`` equal steps, each searched at its middle with that share
    of the window's effort; between steps (and over the nights) the chain is the tracers' cell-to-cell
    moves (:func:`transition_from_cells`). The tracers stand for the target as the density does.

    Parameters
    ----------
    setup : SimulationSetup
    effort_m2 : array_like
        (windows,) effort area of each window (m2), as the results' ``effort``.
    steps_per_window : int
    tracers : Particles, optional
        The tracers at the splash (default: the setup's, as the engine seeds them); drifted in place.
    """
    from tisearch.search.drift import Particles, density
    from tisearch.search.engine import Simulation
    from tisearch.search.recorder import DENSITY_SMOOTH_CELLS

    sim = Simulation(setup)
    tr = sim.initial_tracers() if tracers is None else tracers
    g, n = setup.grid, setup.grid.nx * setup.grid.ny
    t_now, cells, times, days, efforts = 0.0, [], [], [], []
    for w, e in zip(setup.windows, np.asarray(effort_m2, np.float64), strict=True):
        dt = w.duration_s / steps_per_window
        for k in range(steps_per_window):
            t = w.start_s + (k + 0.5) * dt
            sim.drift_tracers(tr, t_now, t)  # as the run drifts them (a forcing ensemble's members, state changes)
            t_now = t
            cells.append(cells_of(tr, g))
            if len(cells) == 1:
                first = Particles(tr.x.copy(), tr.y.copy(), state=tr.state.copy())
            times.append(t)
            days.append(w.day)
            efforts.append(e / steps_per_window)
    # the first step's mass as the engine's p (smoothed): the raw histogram of the tracers is spikier than
    # the density they sample, and would flatter the optimum
    p0 = density(first, g, tr.n, DENSITY_SMOOTH_CELLS, land=sim._search_land()).ravel() * g.cell_area
    P = [transition_from_cells(a, b, n) for a, b in zip(cells[:-1], cells[1:], strict=True)]
    return SearchChain(p0=p0, transitions=P, effort_m2=np.asarray(efforts), day=np.asarray(days, np.int64),
                       t_s=np.asarray(times), cell_area_m2=g.cell_area, cells=np.stack(cells))


def step_times(setup, steps_per_window: int = 6) -> np.ndarray:
    """(T,) the middles of each window's ``steps_per_window`` equal steps (s since the splash)."""
    return np.asarray([w.start_s + (k + 0.5) * w.duration_s / steps_per_window for w in setup.windows
                       for k in range(steps_per_window)], np.float64)


def lattice_paths(setup, effort_m2, cell_m: float, steps_per_window: int = 6, positions=None) -> tuple:
    """Every tracer's path of cells of a square lattice of ``cell_m`` (about the sweep width) through the
    setup's windows, cut in steps as :func:`search_chain` cuts them.

    Parameters
    ----------
    setup : SimulationSetup
    effort_m2 : array_like
        (windows,) effort area of each window (m2).
    cell_m : float
        Lattice cell side (m).
    steps_per_window : int
    positions : ndarray, optional
        (T, 2, K) the tracers at :func:`step_times` (plane m, NaN off the currents), as
        :func:`tracer_posterior` keeps them; None: drifted here.

    Returns
    -------
    cells : ndarray of int
        (T, K) each tracer's cell at each step, numbered from 0 over the cells any tracer visits (-1: off
        the currents).
    effort : ndarray
        (T,) each step's share of its window's effort (m2).
    day : ndarray of int
        (T,) each step's window.
    """
    from tisearch.search.drift import OUTSIDE
    from tisearch.search.engine import Simulation

    if positions is None:
        sim = Simulation(setup)
        tr, t_now, positions = sim.initial_tracers(), 0.0, []
        for t in step_times(setup, steps_per_window):
            sim.drift_tracers(tr, t_now, t)
            t_now = t
            off = np.asarray(tr.state) == OUTSIDE
            positions.append([np.where(off, np.nan, np.asarray(tr.x, np.float64)),
                              np.where(off, np.nan, np.asarray(tr.y, np.float64))])
    positions = np.asarray(positions, np.float64)
    ij, days, efforts = [], [], []
    for w, e in zip(setup.windows, np.asarray(effort_m2, np.float64), strict=True):
        for _ in range(steps_per_window):
            x, y = positions[len(ij), 0], positions[len(ij), 1]
            ok = np.isfinite(x) & np.isfinite(y)
            i = np.where(ok, np.floor(np.where(ok, x, 0.0) / cell_m), 0).astype(np.int64)
            j = np.where(ok, np.floor(np.where(ok, y, 0.0) / cell_m), 0).astype(np.int64)
            ij.append(np.where(ok, (i + 2**20) * 2**21 + (j + 2**20), -1))
            days.append(w.day)
            efforts.append(e / steps_per_window)
    ij = np.stack(ij)
    on = ij >= 0
    _, num = np.unique(ij[on], return_inverse=True)
    cells = np.full(ij.shape, -1, np.int64)
    cells[on] = num.ravel()
    return cells, np.asarray(efforts), np.asarray(days, np.int64)


# --- the day's bound on each strategy's own posterior ----------------------------------------------


@dataclass
class WindowTargets:
    """A run's targets at one window's start and end: x0, y0, x1, y1 (R * M,) plane m, realization by
    realization as the engine draws them; drift_ms: the fastest target's speed over ground in the window
    (m/s, from its moves over steps of about ``target_keyframe_s``)."""

    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    drift_ms: float


def window_targets(setup, realizations) -> list[WindowTargets]:
    """The run's Monte-Carlo targets carried to every window's start and end.

    The targets are drawn as the engine draws them (:meth:`Simulation.initial_targets`, the same seeds)
    and drifted by the setup's drift (its method, wind, leeway and diffusion); inside a window in steps
    of about ``target_keyframe_s``, each step's move giving the targets' speed over ground.

    Parameters
    ----------
    setup : SimulationSetup
    realizations : array of int
        The realization numbers of the run.

    Returns
    -------
    list of WindowTargets
        One per window.
    """
    from tisearch.search.engine import Simulation

    sim = Simulation(setup)
    tg, _ = sim.initial_targets(np.asarray(realizations))
    t_now, out = 0.0, []
    for w in setup.windows:
        sim.drift_realizations(tg, t_now, w.start_s)
        x0, y0 = np.array(tg.x, np.float64), np.array(tg.y, np.float64)
        n = int(min(48, max(1, np.ceil(w.duration_s / max(setup.target_keyframe_s, setup.step_s, 1.0) - 1e-9))))
        speed, t_now = 0.0, w.start_s
        for k in range(1, n + 1):
            t = w.start_s + k * w.duration_s / n
            xa, ya = np.array(tg.x, np.float64), np.array(tg.y, np.float64)
            sim.drift_realizations(tg, t_now, t)
            step = np.hypot(np.asarray(tg.x, np.float64) - xa, np.asarray(tg.y, np.float64) - ya)
            step = step[np.isfinite(step)]
            speed = max(speed, float(step.max()) / (t - t_now) if step.size else 0.0)
            t_now = t
        out.append(WindowTargets(x0, y0, np.array(tg.x, np.float64), np.array(tg.y, np.float64), speed))
    return out


def day_bounds(targets, det_abs_s: dict, windows, area_m2, cell_m: float) -> dict:
    """Each strategy's day bound on its own posterior: the most day d's effort could find of the targets
    it has not found by the window's start.

    The targets not yet found by strategy s (detection time after the window's start, or never), each
    weighing 1 / (R M) as in the POS, are carried to the window's start and end; the bound is the mass
    of the densest ``area_m2`` of them in the drifting frame
    (:func:`tisearch.search.planner.density.drifting_bound`, histograms of ``cell_m`` cells). A
    strategy's success gained in the window, averaged over the realizations, is below it up to its
    Monte-Carlo error.

    Parameters
    ----------
    targets : list of WindowTargets
        :func:`window_targets` of the run's realizations.
    det_abs_s : dict of str to ndarray
        Per strategy, (R, M) detection times (s since the splash; NaN: never found).
    windows : sequence of Window
    area_m2 : array_like
        (windows,) effort area relative to the water (m^2,
        :func:`tisearch.search.planner.density.relative_area_m2`).
    cell_m : float
        Histogram cell side (m): about the sweep width.

    Returns
    -------
    dict of str to ndarray
        Per strategy, (windows,) bounds (probabilities); NaN where the area is not a number.
    """
    from tisearch.search.planner.density import drifting_bound

    area = np.asarray(area_m2, np.float64)
    out = {}
    for name, det in det_abs_s.items():
        det = np.asarray(det, np.float64)
        weight = 1.0 / det.size
        row = np.full(len(windows), np.nan)
        for d, (w, tw) in enumerate(zip(windows, targets, strict=True)):
            if not np.isfinite(area[d]):
                continue
            left = ~(det.ravel() <= w.start_s)  # NaN (never found) stays
            row[d] = drifting_bound((tw.x0[left], tw.y0[left]), (tw.x1[left], tw.y1[left]), weight, area[d],
                                    float(cell_m))
        out[name] = row
    return out


# --- the day's bound on each strategy's posterior from the tracers ----------------------------------

POSTERIOR_CHUNK_S = 300.0  # the tracers stand still over a chunk while the tracks' samples meet them
POSTERIOR_SAMPLE_S = 2.0  # tracks resampled this often: the paper's T, a few samples across the sensor's disc


@dataclass
class TracerPosterior:
    """The setup's tracers through a run's windows with each track set's survival.

    x0, y0, x1, y1: (windows, K) the tracers at each window's start and end (plane m; NaN off the currents);
    survival: per track-set key, (windows, K) the probability each tracer's target escaped the set's tracks
    flown before the window's start (1 on the first window).
    """

    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    survival: dict
    marks: np.ndarray | None = None  # (n, 2, K) the tracers at the ``marks_s`` asked for (NaN off the currents)


def _track_samples_in(xy, t_s, a_s: float, b_s: float, step_s: float) -> np.ndarray:
    """(n, 2) positions of every aircraft of ``xy`` (track_time, agent, 2) at times in [a_s, b_s) every step_s,
    interpolated between the recorded positions; none where the aircraft is not recorded (NaN)."""
    tq = np.arange(a_s, b_s, step_s) + 0.5 * step_s
    inside = (tq >= t_s[0]) & (tq <= t_s[-1])
    tq = tq[inside]
    if tq.size == 0:
        return np.empty((0, 2))
    k = np.clip(np.searchsorted(t_s, tq, side="right") - 1, 0, t_s.size - 2)
    f = ((tq - t_s[k]) / np.maximum(t_s[k + 1] - t_s[k], 1e-9))[:, None]
    pts = xy[k] * (1.0 - f[..., None]) + xy[k + 1] * f[..., None]  # (n, agent, 2): NaN where an end is NaN
    pts = pts.reshape(-1, 2)
    return pts[np.all(np.isfinite(pts), axis=1)]


def tracer_posterior(setup, tracks: dict, track_t_s, radius_m: float, rate_per_s: float,
                     chunk_s: float = POSTERIOR_CHUNK_S, sample_s: float = POSTERIOR_SAMPLE_S,
                     marks_s=()) -> TracerPosterior:
    """The setup's tracers carried through its windows, weighted by what each set of tracks missed.

    The tracers (:meth:`Simulation.initial_tracers`, drifted as the run drifts them) stand for the target.
    Inside each window, chunk by chunk (``chunk_s``), every track set's aircraft positions every ``sample_s``
    meet the tracers where they are at the chunk's middle: a tracer within ``radius_m`` of a position gains
    exposure ``rate_per_s * sample_s`` (the paper's law, kernels/search.py ``detect``: 1 / T a second inside
    the sensor's disc; ``rate_per_s`` infinite: found outright, the definite-range law), and its survival is
    exp(-exposure).

    Parameters
    ----------
    setup : SimulationSetup
    tracks : dict of hashable to ndarray
        Per track set, (track_time, agent, 2) aircraft positions (plane m; NaN: not flying).
    track_t_s : array_like
        (track_time,) the positions' times (s since the splash), ascending.
    radius_m : float
        Sensor radius (m).
    rate_per_s : float
        Exposure a second inside the radius (1/s).
    chunk_s, sample_s : float
        Chunk of the tracers' drift (s) and the tracks' sampling step (s).
    marks_s : sequence of float
        Times inside the windows (s since the splash, ascending) at which the tracers' positions are also
        kept (``marks``): the same drift serves :func:`lattice_paths`.

    Returns
    -------
    TracerPosterior
    """
    from scipy.spatial import cKDTree

    from tisearch.search.drift import OUTSIDE
    from tisearch.search.engine import Simulation

    sim = Simulation(setup)
    tr = sim.initial_tracers()
    t_s = np.asarray(track_t_s, np.float64)
    W, K = len(setup.windows), tr.n
    exposure = {key: np.zeros(K) for key in tracks}
    surv = {key: np.ones((W, K)) for key in tracks}
    pos = np.full((4, W, K), np.nan)
    marks = np.asarray(marks_s, np.float64)
    kept, mark = np.full((marks.size, 2, K), np.nan), 0
    t_now = 0.0

    def where():
        x, y = np.array(tr.x, np.float64), np.array(tr.y, np.float64)
        off = np.asarray(tr.state) == OUTSIDE
        return np.where(off, np.nan, x), np.where(off, np.nan, y)

    for d, w in enumerate(setup.windows):
        sim.drift_tracers(tr, t_now, w.start_s)
        t_now = w.start_s
        pos[0, d], pos[1, d] = where()
        for key in tracks:
            surv[key][d] = np.exp(-exposure[key])
        n = max(1, int(np.ceil(w.duration_s / chunk_s - 1e-9)))
        for c in range(n):
            a, b = w.start_s + c * w.duration_s / n, w.start_s + (c + 1) * w.duration_s / n
            while mark < marks.size and marks[mark] <= 0.5 * (a + b):
                sim.drift_tracers(tr, t_now, marks[mark])
                t_now = marks[mark]
                kept[mark] = where()
                mark += 1
            sim.drift_tracers(tr, t_now, 0.5 * (a + b))
            t_now = 0.5 * (a + b)
            x, y = where()
            ok = np.isfinite(x) & np.isfinite(y)
            if not ok.any():
                continue
            tree, where_ok = cKDTree(np.stack([x[ok], y[ok]], axis=1)), np.flatnonzero(ok)
            for key, xy in tracks.items():
                pts = _track_samples_in(np.asarray(xy, np.float64), t_s, a, b, sample_s)
                if pts.size == 0:
                    continue
                # each tracer's count of the samples within the radius: the tracers' tree asked once per sample,
                # the answers counted together
                near = tree.query_ball_point(pts, radius_m)
                hit = np.bincount(where_ok[np.fromiter(itertools.chain.from_iterable(near), np.int64)],
                                  minlength=K).astype(np.float64)
                exposure[key] += np.where(hit > 0, hit * rate_per_s * sample_s, 0.0) if np.isfinite(rate_per_s) \
                    else np.where(hit > 0, np.inf, 0.0)
        while mark < marks.size and marks[mark] <= w.end_s:
            sim.drift_tracers(tr, t_now, marks[mark])
            t_now = marks[mark]
            kept[mark] = where()
            mark += 1
        sim.drift_tracers(tr, t_now, w.end_s)
        t_now = w.end_s
        pos[2, d], pos[3, d] = where()
    return TracerPosterior(*pos, survival=surv, marks=kept if marks.size else None)


def posterior_day_bounds(post: TracerPosterior, key, area_m2, cell_m: float) -> np.ndarray:
    """(windows,) the day's bound of a track set's posterior, normalised: of the mass not yet found, the share
    the window's effort could find at most.

    The tracers weighted by the set's survival at the window's start (:func:`tracer_posterior`) and
    normalised; the mass of the densest ``area_m2`` (the effort relative to the water) of their histogram at
    ``cell_m`` cells, the larger at the window's start and end
    (:func:`tisearch.search.planner.density.drifting_bound`). NaN where the area is not a number or nothing
    is left.
    """
    from tisearch.search.planner.density import drifting_bound

    area = np.asarray(area_m2, np.float64)
    out = np.full(area.size, np.nan)
    for d in range(area.size):
        s = post.survival[key][d]
        ok = np.isfinite(post.x0[d]) & np.isfinite(post.x1[d]) & (s > 0)
        if not np.isfinite(area[d]) or s[ok].sum() <= 0:
            continue
        wgt = s[ok] / s[ok].sum()
        out[d] = drifting_bound((post.x0[d][ok], post.y0[d][ok]), (post.x1[d][ok], post.y1[d][ok]), wgt, area[d],
                                float(cell_m))
    return out
