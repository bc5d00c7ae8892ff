"""The benchmarks' common timer: the fastest of a few rounds, so that a busy moment of the machine does not count."""

import time

import numpy as np


def best_seconds(fn, rounds: int = 5, calls: int = 5) -> float:
    """The fastest of ``rounds`` rounds of ``calls`` calls of ``fn`` (after one warm-up call), seconds per call."""
    fn()
    best = np.inf
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t) / calls)
    return best
