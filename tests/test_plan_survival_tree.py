"""What flown tracks leave (`searched_survival` on a still ocean) does not depend on the tree that finds the points."""

import numpy as np
from scipy.spatial import cKDTree

from tisearch.search.planner import posterior


def test_the_unbalanced_tree_finds_the_same_survival_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(5)
    x = y = np.arange(120) * 1000.0
    xy = np.cumsum(rng.normal(0.0, 3000.0, (60, 2)), axis=0) + 60e3
    tracks = [(xy, np.cumsum(np.r_[0.0, np.hypot(*np.diff(xy, axis=0).T) / 80.0]))]
    t0 = tracks[0][1][-1]
    fast = posterior.searched_survival(x, y, tracks, t0, 1500.0, 2.0)
    monkeypatch.setattr(posterior, "cKDTree", lambda q, **k: cKDTree(q))  # the median-split tree
    balanced = posterior.searched_survival(x, y, tracks, t0, 1500.0, 2.0)
    assert np.array_equal(fast, balanced)
    assert fast.min() < 0.5 and fast.max() == 1.0  # the track found something, and left water unsearched
