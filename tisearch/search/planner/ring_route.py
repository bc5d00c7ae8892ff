"""The rings' route: their order (cheapest insertion), the rings that do not pay for their transit
dropped, and the route shared among the aircraft."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from tisearch.search.planner.paths import along, length


def ring_route(rings, values=None, lam: float = 0.0, width: float = 0.0):
    """Chain rings into one route: items ``("loop", pts)`` and ``("jump", pts)`` (straight transits) in flight order.

    The order is built by cheapest insertion, longest ring first: each ring goes where it adds the
    least transit (a small ring next to its neighbour, not at the end of a nearest-first chain,
    where the leftovers lie far apart). A closed ring is entered at its vertex nearest the aircraft
    and flown round once; a ring cut by the grid's edge is flown end to end.

    ``values`` (mean density along each ring, m-2) and ``lam`` (the density at the region's edge)
    prune the rings that do not pay for their transit: a ring is dropped when reaching it costs more
    than a sweep width and its mass (about value x length x W) is below what its length plus its
    transit would sweep at the region's edge (lam x (length + transit) x W); the flight saved
    grows the region instead (the caller's bisection).
    """
    if not rings:
        return []
    rings = [np.asarray(r, float) for r in rings]
    closed = [bool(np.allclose(r[0], r[-1])) for r in rings]
    trees = [cKDTree(r) for r in rings]
    lens = np.array([length(r) for r in rings])
    seq = _insertion_order(rings, closed, trees, lens)
    items, entries = _ring_walk(rings, closed, trees, seq)
    for _ in range(2 if values is not None else 0):
        if len(seq) < 3:
            break
        drop = _unpaid(seq, entries, values, lens, lam, width)
        if not drop.any():
            break
        seq = [i for i, dr in zip(seq, drop, strict=True) if not dr]
        items, entries = _ring_walk(rings, closed, trees, seq)
    seq, children = _splice(rings, closed, trees, seq)
    if children:
        items, _ = _ring_walk(rings, closed, trees, seq, children)
    return items


SPLICE_PARENTS = 8  # the rings a detour may start from: those whose boxes lie nearest


def _splice(rings, closed, trees, seq):
    """Closed rings flown as detours from a closed ring near them where that is the shorter transit.

    A closed ring is left where it was entered, so a ring beside another (the inner rings of a thin,
    winding region) costs, in the sequence, the transits to and from wherever its neighbours in the
    order lie; flown from the other ring's nearest vertex and back, it costs twice the gap between
    the two. Smallest first, each closed ring is moved out of the sequence into the closed ring of the
    sequence nearest it (of the ``SPLICE_PARENTS`` nearest by box; its own detours with it) when twice
    the gap is below what its place in the sequence costs. Returns the sequence left and the detours:
    {ring: [(its vertex, detour ring, the detour ring's vertex)]}.
    """
    children: dict = {}
    if len(seq) < 2:
        return list(seq), children
    seq = list(seq)
    lo = np.array([r.min(axis=0) for r in rings])
    hi = np.array([r.max(axis=0) for r in rings])
    parent_ok = np.zeros(len(rings), bool)  # closed rings of the sequence: where a detour can start
    parent_ok[[i for i in seq if closed[i]]] = True
    # where each ring of the sequence is entered (`_ring_walk`; detours leave a ring where they start)
    walk = _Walk(rings, closed, trees, seq)
    for c in sorted([i for i in seq if closed[i]], key=lambda i: length(rings[i])):
        k = seq.index(c)
        e_in, e_out = walk.entry(k), walk.exit(k)
        saving = 0.0
        if k > 0:
            saving += float(np.hypot(*(walk.exit(k - 1) - e_in)))
        if k + 1 < len(seq):
            saving += float(np.hypot(*(walk.entry(k + 1) - e_out)))
        if 0 < k < len(seq) - 1:
            saving -= float(np.hypot(*(walk.entry(k + 1) - walk.exit(k - 1))))
        if saving <= 0.0:
            continue
        best = (0.5 * saving, None, 0, 0)  # a detour must cost less than the place it leaves
        # the nearest boxes first: the best gap shrinks soonest, and boxes farther apart than it are skipped
        box_gap = np.hypot(*np.maximum(np.maximum(lo - hi[c], lo[c] - hi), 0.0).T)
        box_gap[~parent_ok] = np.inf
        box_gap[c] = np.inf
        for par in np.argsort(box_gap, kind="stable")[:SPLICE_PARENTS]:
            if box_gap[par] >= best[0]:
                break
            # only c's vertices in par's box grown by the best gap can be nearer than it
            near = np.flatnonzero(np.all((rings[c] >= lo[par] - best[0]) & (rings[c] <= hi[par] + best[0]), axis=1))
            if near.size == 0:
                continue
            d, pv, ci = _nearest_vertex(trees[par], rings[c], near, best[0])
            if d < best[0]:
                best = (d, int(par), pv, ci)
        if best[1] is not None:
            seq.remove(c)
            walk.remove(k)
            parent_ok[c] = False
            children.setdefault(best[1], []).append((best[2], c, best[3]))
    return seq, children


SPLICE_SAMPLES = 64  # a long ring's vertices first asked about this many at a time along it


def _nearest_vertex(tree, ring, idx, bound: float):
    """The vertex of ``ring`` among ``idx`` nearest the ``tree``'s: (distance (m), the tree's vertex, the ring's).

    A long ring is asked about ``SPLICE_SAMPLES`` vertices spread along it and then about the vertices
    between the nearest one's neighbours: the nearest point of a ring beside another moves slowly along it,
    and a ring of the level sets has a vertex per grid cell it crosses (benchmarks/speed/bench_plan.py)."""
    step = -(-len(idx) // SPLICE_SAMPLES)
    if step > 1:
        d, pv = tree.query(ring[idx[::step]], distance_upper_bound=bound)
        k = int(np.argmin(d))
        if not d[k] < bound:
            return float("inf"), 0, 0
        idx = idx[max(k - 1, 0) * step: (k + 1) * step + 1]
    d, pv = tree.query(ring[idx], distance_upper_bound=bound)
    k = int(np.argmin(d))
    return float(d[k]), int(pv[k]), int(idx[k])


class _Walk:
    """The vertex where each ring of a sequence is entered, as `_ring_walk` flies it, kept up to date as
    rings leave the sequence: a closed ring is entered at its vertex nearest where the previous ring is
    left (the first at its vertex 0), an open ring at its start."""

    def __init__(self, rings, closed, trees, seq):
        self.rings, self.closed, self.trees, self.seq = rings, closed, trees, list(seq)
        self.q = [0] * len(self.seq)
        self._update(0, stop=False)

    def entry(self, k: int):
        r = self.rings[self.seq[k]]
        return r[self.q[k]] if self.closed[self.seq[k]] else r[0]

    def exit(self, k: int):
        r = self.rings[self.seq[k]]
        return r[self.q[k]] if self.closed[self.seq[k]] and self.q[k] > 0 else r[-1]

    def remove(self, k: int) -> None:
        del self.seq[k], self.q[k]
        self._update(k, stop=True)

    def _update(self, k: int, stop: bool) -> None:
        """Entries from position k on; with ``stop``, only until one is as before (the rest then are too)."""
        for j in range(k, len(self.seq)):
            i = self.seq[j]
            if not self.closed[i]:  # entered at its start whatever came before
                if stop:
                    return
                continue
            q = 0 if j == 0 else int(self.trees[i].query(self.exit(j - 1))[1])
            if stop and q == self.q[j]:
                return
            self.q[j] = q


def _insertion_order(rings, closed, trees, lens) -> list[int]:
    """The rings' flight order by cheapest insertion, longest first; an open ring in ``rings`` is
    reversed in place where the other direction is cheaper."""
    by_len = [int(k) for k in np.argsort(-lens, kind="stable")]
    seq = [by_len[0]]
    p_in = [rings[by_len[0]][0]]  # where each ring of the sequence is entered ...
    p_out = [rings[by_len[0]][0] if closed[by_len[0]] else rings[by_len[0]][-1]]  # ... and left
    for i in by_len[1:]:
        P_out, P_in = np.asarray(p_out), np.asarray(p_in)
        if closed[i]:
            d, q = trees[i].query(P_out)  # entered (and left) nearest where the previous ring is left
            qi = qo = rings[i][q]
        else:  # fixed orientation, the better one of the two
            rr = rings[i] if lens[i] == 0 or _open_cost(rings[i], P_out) <= _open_cost(rings[i][::-1], P_out) \
                else rings[i][::-1]
            rings[i] = rr
            d = np.hypot(*(P_out - rr[0]).T)
            qi, qo = np.repeat(rr[:1], len(seq), 0), np.repeat(rr[-1:], len(seq), 0)
        # after sequence item k (k = -1: before the first)
        nxt = np.hypot(*(qo[:-1] - P_in[1:]).T) - np.hypot(*(P_out[:-1] - P_in[1:]).T)
        cost = np.concatenate([d[:-1] + nxt, [d[-1]]])
        d_first = float(np.hypot(*(rings[i][-1] - P_in[0])))
        if closed[i]:
            d_first, q0 = trees[i].query(P_in[0])
        k = int(np.argmin(cost))
        if d_first < cost[k]:
            if closed[i]:
                qi = qo = np.repeat(rings[i][q0][None], len(seq), 0)
            seq.insert(0, i)
            p_in.insert(0, qi[0])
            p_out.insert(0, qo[0])
        else:
            seq.insert(k + 1, i)
            p_in.insert(k + 1, qi[k])
            p_out.insert(k + 1, qo[k])
    return seq


def _unpaid(seq, entries, values, lens, lam: float, width: float) -> np.ndarray:
    """Which rings of the route ``seq`` do not pay for their transit (see `ring_route`)."""
    # each ring's transit in this route: the detour it adds over going straight past it
    e = np.asarray([en[0] for en in entries])
    x_ = np.asarray([en[1] for en in entries])
    detour = np.zeros(len(seq))
    detour[1:-1] = (np.hypot(*(e[1:-1] - x_[:-2]).T) + np.hypot(*(e[2:] - x_[1:-1]).T)
                    - np.hypot(*(e[2:] - x_[:-2]).T))
    detour[0] = np.hypot(*(e[1] - x_[0]))
    detour[-1] = np.hypot(*(e[-1] - x_[-2]))
    v = np.asarray([values[i] for i in seq])
    L = lens[seq]
    return (detour > width) & (v * L < lam * (L + detour))


def _open_cost(r, pts):
    return float(np.min(np.hypot(*(pts - r[0]).T)))


def _ring_walk(rings, closed, trees, seq, children=None):
    """Fly the rings in the order ``seq``: items, and each ring's (entry, exit) points. ``children``
    (`_splice`): the detours flown from a closed ring's vertices, out and back."""
    items, entries, cur = [], [], None
    for i in seq:
        r = rings[i]
        q = 0
        if closed[i] and cur is not None:
            _, q = trees[i].query(cur)
            q = int(q)
        loop = _rotated(r, q) if closed[i] else r
        if cur is not None:
            items.append(("jump", np.array([cur, loop[0]])))
        if children and i in children:
            items.extend(_with_detours(rings, children, i, loop, q))
        else:
            items.append(("loop", loop))
        entries.append((loop[0], loop[-1]))
        cur = loop[-1]
    return items, entries


def _rotated(r, q: int):
    """Closed ring ``r`` (first vertex repeated last) flown from its vertex ``q``."""
    return np.concatenate([r[q:], r[1: q + 1]]) if q > 0 else r


def _with_detours(rings, children, ring: int, loop, q: int):
    """The items of closed ring ``ring`` flown from its vertex ``q`` (``loop``: it rotated there) with
    each of its detours (`_splice`) flown out and back from its vertex, theirs within them."""
    n = len(loop) - 1
    out, at = [], 0
    for v, c, cv in sorted(children[ring], key=lambda t: (t[0] - q) % n):
        pos = (v - q) % n
        if pos > at:
            out.append(("loop", loop[at: pos + 1]))
            at = pos
        sub = _rotated(rings[c], cv)
        inner = _with_detours(rings, children, c, sub, cv) if c in children else [("loop", sub)]
        out += [("jump", np.array([loop[pos], sub[0]])), *inner, ("jump", np.array([sub[-1], loop[pos]]))]
    out.append(("loop", loop[at:]))
    return out


class _Packer:
    """Pieces of a route for aircraft in order: the current one's points and its flight left (m)."""

    def __init__(self, flights):
        self.flights = flights
        self.pieces, self.cur = [], []
        self.k, self.cap = 0, float(flights[0])

    @property
    def out_of_aircraft(self) -> bool:
        return self.k >= len(self.flights)

    def close(self):
        """End the current aircraft's piece; the next aircraft starts with its whole flight."""
        self.pieces.append(np.concatenate(self.cur) if self.cur else np.empty((0, 2)))
        self.cur = []
        self.k += 1
        self.cap = float(self.flights[self.k]) if self.k < len(self.flights) else 0.0

    def loop(self, pts) -> bool:
        """Fly a ring, cut where an aircraft's flight ends; False when the aircraft run out."""
        L = length(pts)
        while L > 0:
            if L <= self.cap:
                self.cur.append(pts)
                self.cap -= L
                return True
            sp = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
            cut = along(pts, sp, self.cap)
            self.cur.append(np.concatenate([pts[sp < self.cap], cut[None]]))
            pts = np.concatenate([cut[None], pts[sp > self.cap]])
            L = length(pts)
            self.close()
            if self.out_of_aircraft:
                return False
        return True


def pack(items, flights):
    """Share a route among aircraft in order, each up to its flight (m); None if it does not fit.

    A fresh aircraft starts on station where it is needed, so a transit is flown only by an
    aircraft that has more flight left than the transit is long; otherwise that aircraft ends
    there and the next one starts at the far side.
    """
    pk = _Packer(flights)
    for kind, pts in items:
        if kind == "loop":
            if not pk.loop(pts):
                return None
        elif pk.cur:
            L = length(pts)
            if L <= pk.cap:
                pk.cur.append(pts)
                pk.cap -= L
                continue
            pk.close()
            if pk.out_of_aircraft:
                return None
    if pk.cur:
        pk.close()
    while len(pk.pieces) < len(flights):
        pk.pieces.append(np.empty((0, 2)))
    return pk.pieces[: len(flights)]
